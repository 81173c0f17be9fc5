"""The files of a batch (mi_quadspot.batch.files): atomic writes, the manifest a rerun trusts, the folder lock.

References: a child process killed while writing; manifests written here with entries outside the
folder or of the wrong shape; a second holder of the lock in this process.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mi_quadspot.batch import files
from mi_quadspot.batch.job import JobError, parse_job
from references import ROOT
from support_bounds import job


CRASHING_WRITER = """
import os, sys
from mi_quadspot.batch.files import atomic_write
def write(path):
    with open(path, 'wb') as f:
        f.write(b'v\\x2f\\x31\\x01' + b'half an EXR')
        f.flush()
        os._exit(9)  # the process dies in the middle of writing
atomic_write(sys.argv[1], write)
"""


def test_a_crash_mid_write_leaves_no_file_under_the_final_name(tmp_path):
    target = tmp_path / 'cue1.exr'
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-c', CRASHING_WRITER, str(target)], env=env, timeout=60)
    assert proc.returncode == 9
    assert not target.exists()
    left = [p.name for p in tmp_path.iterdir()]
    assert len(left) == 1 and left[0].startswith('.cue1.') and left[0].endswith('.tmp.exr'), left
    assert files.remove_stale_temporaries(tmp_path) == left and not list(tmp_path.iterdir())
    # An old file under the final name survives a writer that fails.
    target.write_bytes(b'the old image')

    def failing(path):
        Path(path).write_bytes(b'partial')
        raise OSError('disk full')

    with pytest.raises(OSError):
        files.atomic_write(target, failing)
    assert target.read_bytes() == b'the old image' and [p.name for p in tmp_path.iterdir()] == ['cue1.exr']


def test_manifest_entries_outside_the_folder_or_of_the_wrong_shape_are_not_trusted(tmp_path):
    """An ``ok`` entry whose files lie outside OUTDIR (absolute or ``../``), or that is not the
    worker's own ``<name>.exr``/``<name>.png``, is not a finished look; entries of the wrong type
    are passed over, not a crash."""
    (tmp_path / 'good.exr').write_bytes(b'x')
    (tmp_path / 'good.png').write_bytes(b'x')
    looks = [{'name': 'good', 'status': 'ok', 'digest': 'd', 'file': 'good.exr', 'png': 'good.png'},
             {'name': 'up', 'status': 'ok', 'digest': 'd', 'file': '../up.exr', 'png': '../up.png'},
             {'name': 'abs', 'status': 'ok', 'digest': 'd', 'file': '/etc/passwd', 'png': '/etc/hosts'},
             {'name': 'other', 'status': 'ok', 'digest': 'd', 'file': 'good.exr', 'png': 'good.png'},
             {'name': 7, 'status': 'ok'}, 'text', None, {'name': 'nodigest', 'status': 'ok', 'digest': 3,
                                                        'file': 'nodigest.exr', 'png': 'nodigest.png'}]
    (tmp_path / files.MANIFEST).write_text(json.dumps({'looks': looks}))
    assert list(files.finished_looks(tmp_path)) == ['good']
    for odd in ({'looks': 5}, {'looks': {'a': 1}}, [1, 2], 'x'):
        (tmp_path / files.MANIFEST).write_text(json.dumps(odd))
        assert files.finished_looks(tmp_path) == {}


def test_a_second_batch_into_a_held_folder_is_refused(tmp_path):
    """The output folder's lock: a second holder gets FolderBusy at once naming the first's pid;
    once released the folder can be taken again; run_batch refuses before touching the cluster."""
    import os
    from mi_quadspot.batch.engine import run_batch
    with files.lock_folder(tmp_path):
        with pytest.raises(files.FolderBusy, match=f'in use by another quadspot batch \\(pid {os.getpid()}\\)'):
            with files.lock_folder(tmp_path):
                pass
        with pytest.raises(JobError, match='in use by another quadspot batch'):
            run_batch(parse_job(job()), tmp_path, client=None)
    assert not (tmp_path / files.LOCK).exists()  # removed on release: OUTDIR holds only the outputs
    with files.lock_folder(tmp_path):
        assert (tmp_path / files.LOCK).read_text() == f'pid {os.getpid()}\n'
    assert not (tmp_path / files.LOCK).exists()
