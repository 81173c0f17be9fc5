"""``quadspot batch`` and ``quadspot ies DIR`` (mi_quadspot.cli.batch): an embedded cluster, Ctrl-C, one JSON,
bounded options.

References: the values of scenes/stage.xml as written in the file (intensities, fixture
presets); the OpenEXR package read directly; Dr.Jit's kernel history; the operating system's
process table.
Also this machine's cores (``os.cpu_count``) and ``/proc/meminfo``.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np

from mi_quadspot.batch import cluster
from references import ROOT
from references import PHOTOMETRY_DIR as PHOTOMETRY, shared_file  # outside the checkout; tests skip without them
from support_batch import SIZE, STAGE, read_exr
from support_bounds import job


def run_cli(*args, timeout=180):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.run([sys.executable, '-m', 'mi_quadspot', *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def test_cli_batch_runs_an_embedded_cluster_and_rejects_bad_jobs(tmp_path):
    job = {'scene': str(STAGE), 'spp': 2, 'resolution': SIZE,
           'looks': [{'name': 'a', 'set': {'key.field_angle': 20}}, {'name': 'b', 'fixtures': {'key': {'cct': 3200}}}]}
    (tmp_path / 'show.json').write_text(json.dumps(job))
    code, _, err = run_cli('batch', tmp_path / 'show.json', '-o', tmp_path / 'out', '--workers', '2')
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / 'out').iterdir()) == [
        'a.exr', 'a.png', 'b.exr', 'b.png', 'contact.png', 'manifest.json']
    assert 'looks [' in err and '2 rendered' in err
    job['looks'].append({'name': 'c', 'fade': ['a', 'd'], 'frames': 3})
    (tmp_path / 'bad.json').write_text(json.dumps(job))
    code, _, err = run_cli('batch', tmp_path / 'bad.json', '-o', tmp_path / 'out2')
    assert code == 2 and err.startswith('quadspot: error:') and "'c'" in err and "'d'" in err, err
    assert not (tmp_path / 'out2').exists()


def _default_sigint():
    """In the child: SIGINT's default action, so that Python installs its KeyboardInterrupt handler. A
    test run started in the background by a non-interactive shell (``pytest ... &``) has SIGINT ignored,
    every child inherits that, and Python then leaves it ignored: the batch would never see Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_the_job_and_keeps_what_is_done(tmp_path):
    looks = 24
    job = {'scene': str(STAGE), 'spp': 16, 'resolution': [64, 36],
           'looks': [{'name': 'cue', 'sweep': {'key.field_angle': [14 + 0.25 * k for k in range(looks)]}}]}
    (tmp_path / 'show.json').write_text(json.dumps(job))
    out = tmp_path / 'out'
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.Popen([sys.executable, '-m', 'mi_quadspot', 'batch', tmp_path / 'show.json', '-o', out,
                             '--workers', '2', '-q'], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    deadline = time.monotonic() + 120
    while not (out / 'cue_03.exr').exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, f"the batch ended before the signal: {proc.returncode}"
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    manifest = json.loads((out / 'manifest.json').read_text())
    assert proc.returncode == 130, (manifest['counts'], err[-2000:])
    done = [e for e in manifest['looks'] if e['status'] == 'ok']
    assert len(manifest['looks']) == looks and 1 <= len(done) < looks, manifest['counts']
    assert {e['status'] for e in manifest['looks']} <= {'ok', 'cancelled'}
    for entry in done:  # what the manifest calls done is complete on disk
        pixels, header = read_exr(out / entry['file'])
        assert header['quadspot:look'] == entry['name'] and np.isfinite(pixels).all()
    stamps = {e['file']: (out / e['file']).stat().st_mtime_ns for e in done}
    # The rerun renders the rest only, and clears temporaries of writes the interruption cut.
    code, _, err = run_cli('batch', tmp_path / 'show.json', '-o', out, '--workers', '2')
    assert code == 0, err
    manifest = json.loads((out / 'manifest.json').read_text())
    assert manifest['counts'] == {'ok': looks} and f'{len(done)} already done' in err
    assert all((out / name).stat().st_mtime_ns == stamp for name, stamp in stamps.items())
    assert not [p for p in out.iterdir() if '.tmp' in p.name]


def test_cli_ies_directory_prints_one_json(tmp_path):
    shutil.copy(shared_file(PHOTOMETRY, 'parallel_beam.ies'), tmp_path / 'parallel_beam.ies')
    (tmp_path / 'notes.txt').write_text('a note, not a luminaire\n')
    code, out, err = run_cli('ies', tmp_path, '--json', '--workers', '1')
    assert code == 1, err  # a file was skipped
    result = json.loads(out)
    assert list(result['files']) == ['parallel_beam.ies'] and result['files']['parallel_beam.ies']['best']
    assert list(result['skipped']) == ['notes.txt'] and 'skipped notes.txt' in err


def test_workers_and_threads_are_bounded_by_this_machine(tmp_path, capsys):
    """--workers 99999999999 grew until the kernel killed it: now exit 2 naming the most this
    machine runs (4 per core; 0.5 GiB each of the memory available); -o '' is refused too."""
    import os
    from mi_quadspot import cli
    from mi_quadspot.scene import available_memory
    (tmp_path / 'show.json').write_text(json.dumps(job()))
    most = min(4 * os.cpu_count(), max(1, available_memory() // (512 * 2 ** 20)))
    assert cluster.max_workers()[0] == most
    for argv, words in [(['--workers', '99999999999'], f'from 1 to {most} on this machine'),
                        (['--threads-per-worker', '100000'], f'from 1 to {4 * os.cpu_count()}'),
                        (['--workers', '0'], 'from 1 to')]:
        code = cli.main(['batch', str(tmp_path / 'show.json'), '-o', str(tmp_path / 'out'), *argv])
        err = capsys.readouterr().err
        assert code == 2 and words in err and err.count('\n') == 1, err
    code = cli.main(['batch', str(tmp_path / 'show.json'), '-o', ''])
    err = capsys.readouterr().err
    assert code == 2 and "-o '': name the output folder" in err, err
    assert not (tmp_path / 'out').exists()
