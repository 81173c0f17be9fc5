"""Batch inputs are bounded before the work: looks, samples, names, job files, workers, schedulers, the output folder.

References: the limits as documented (README "Rendering a show on a cluster", docs/contract.md):
Mitsuba's 32-bit sample counts and Dr.Jit's 2^32-lane wavefront; the 255-byte file names of
common file systems; this machine's cores (``os.cpu_count``) and ``/proc/meminfo``; loopback
servers written here that are not Dask schedulers (a silent one and an HTTP one).
"""

import json
import socket
import threading
import time

import pytest

from mi_quadspot.batch import cluster, files
from mi_quadspot.batch.job import MAX_LOOKS, MAX_NAME_LENGTH, MAX_SPP, JobError, load_job, parse_job


def job(**fields):
    return dict({'scene': 'scene.xml', 'looks': [{'name': 'a', 'set': {'key.field_angle': 20}}]}, **fields)


def test_a_fade_of_ten_million_frames_is_refused_before_any_look_is_made():
    """10^7 frames would be gigabytes of looks: refused at once, naming the count and the limit."""
    looks = [{'name': 'a', 'set': {'k.x': 1}}, {'name': 'b', 'set': {'k.x': 2}},
             {'name': 'go', 'fade': ['a', 'b'], 'frames': 10_000_000}]
    start = time.perf_counter()
    with pytest.raises(JobError, match=r'10,000,002 images.*at most 100,000'):
        parse_job(job(looks=looks))
    assert time.perf_counter() - start < 1.0
    looks[2]['frames'] = MAX_LOOKS - 2
    assert len(parse_job(job(looks=looks)).looks) == MAX_LOOKS


@pytest.mark.parametrize('spp, words', [(10 ** 12, ['"spp" = 1000000000000', f'to {MAX_SPP:,}']),
                                        (0, ['"spp" = 0', 'from 1'])])
def test_spp_beyond_a_32_bit_sample_count_is_a_job_error(spp, words):
    """Mitsuba counts samples per pixel in 32 bits: 10^12 is refused by the job check (exit 2),
    not by every look failing later (exit 1)."""
    with pytest.raises(JobError) as error:
        parse_job(job(spp=spp))
    assert all(w in str(error.value) for w in words), error.value


def test_a_pass_wider_than_the_wavefront_is_refused_with_the_resolution():
    """1000 x 1000 pixels at 2^31 samples in 16 passes is 1.3e14 lanes a pass, above Dr.Jit's 2^32."""
    with pytest.raises(JobError, match=r'"resolution" 1000x1000.*2\^32 lanes.*spp 2147483648 in 16 passes'):
        parse_job(job(spp=2 ** 31, resolution=[1000, 1000]))
    assert parse_job(job(spp=4096, resolution=[1000, 1000])).spp == 4096


def test_a_look_name_too_long_for_a_file_name_is_refused():
    """A 240-character name passes the character check but its temporary file name would pass 255 bytes."""
    with pytest.raises(JobError, match=f'240 characters; at most {MAX_NAME_LENGTH}'):
        parse_job(job(looks=[{'name': 'x' * 240, 'set': {'k.x': 1}}]))
    assert parse_job(job(looks=[{'name': 'x' * MAX_NAME_LENGTH, 'set': {'k.x': 1}}])).looks


def test_job_file_errors_name_the_file_and_the_key(tmp_path):
    """Non-UTF-8 bytes, 100000 nested brackets and a 400-digit integer: one JobError each, naming
    the file (and the key for the value), not a Python error."""
    bad = tmp_path / 'latin1.json'
    bad.write_bytes(b'{"scene": "caf\xe9.xml", "looks": []}')
    with pytest.raises(JobError, match=r"latin1.json': the byte at offset 14 is not UTF-8"):
        load_job(bad)
    deep = tmp_path / 'deep.json'
    deep.write_text('[' * 100_000 + ']' * 100_000)
    with pytest.raises(JobError, match=r"deep.json': .*nested too deeply"):
        load_job(deep)
    big = tmp_path / 'big.json'
    big.write_text(json.dumps(job(looks=[{'name': 'a', 'set': {'key.field_angle': 10 ** 400}}])))
    with pytest.raises(JobError) as error:
        load_job(big)
    text = str(error.value)
    assert "look 'a': 'key.field_angle'" in text and 'too large' in text and len(text) < 300, text


def test_a_look_value_beyond_float32_is_named_not_rendered_as_inf():
    """1e39 is finite in float64 but beyond float32's 3.4e38 (numpy.finfo): the job names the look,
    the key and the value instead of a render error about [inf, inf, inf]; 3e38 still passes."""
    for value in (1e39, [1.0, -1e39, 1.0]):
        with pytest.raises(JobError, match=r"look 'a': 'key.intensity' = .*1e\+39.*beyond single precision"):
            parse_job(job(looks=[{'name': 'a', 'set': {'key.intensity': value}}]))
    parse_job(job(looks=[{'name': 'a', 'set': {'key.intensity': 3e38}}]))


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


@pytest.mark.parametrize('address, words', [
    ('inproc://x', "scheme 'inproc://'"), ('ucx://127.0.0.1:1', "scheme 'ucx://'"),
    ('tcp://127.0.0.1:99999', 'port from 1 to 65535'), ('notanaddress', 'tcp://HOST:PORT')])
def test_scheduler_addresses_are_checked_before_connecting(address, words):
    """Schemes another process cannot reach and impossible ports are refused by name, at once."""
    start = time.perf_counter()
    with pytest.raises(cluster.ClusterError) as error:
        cluster.parse_scheduler(address)
    assert words in str(error.value) and repr(address) in str(error.value), error.value
    assert time.perf_counter() - start < 0.5


def _server(reply):
    """A loopback TCP server that accepts and either stays silent (reply None) or answers ``reply``."""
    server = socket.socket()
    server.bind(('127.0.0.1', 0))
    server.listen(4)
    held = []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                try:
                    conn.recv(4096)
                    conn.sendall(reply)
                except OSError:
                    pass
    threading.Thread(target=serve, daemon=True).start()
    return server, held


@pytest.mark.parametrize('reply, words', [
    (None, 'gave no Dask handshake within 1 s'),
    (b'HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok', 'no Dask scheduler answered')])
def test_a_peer_that_is_no_scheduler_is_a_clean_error_in_bounded_time(monkeypatch, reply, words):
    """A silent peer (Dask alone would wait for ever) and an HTTP server (Dask alone: 'Unable to
    allocate 3.07 EiB') both give one ClusterError naming the address within the deadline."""
    monkeypatch.setattr(cluster, 'CONNECT_SECONDS', 1)
    server, held = _server(reply)
    address = f'tcp://127.0.0.1:{server.getsockname()[1]}'
    start = time.perf_counter()
    try:
        with pytest.raises(cluster.ClusterError) as error:
            with cluster.connect(address):
                pass
    finally:
        server.close()
        for conn in held:
            conn.close()
    assert words in str(error.value) and address in str(error.value), error.value
    assert time.perf_counter() - start < 1 + 1 + 2


def test_a_refused_port_is_named_at_once():
    """Nothing listening: the connection is refused, said without waiting for Dask's retries."""
    probe = socket.socket()
    probe.bind(('127.0.0.1', 0))
    port = probe.getsockname()[1]
    probe.close()
    start = time.perf_counter()
    with pytest.raises(cluster.ClusterError, match=f'cannot connect to 127.0.0.1:{port}'):
        cluster._client(f'tcp://127.0.0.1:{port}')
    assert time.perf_counter() - start < 2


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


def test_a_pass_too_wide_for_the_loaded_film_is_a_job_error_before_any_look(variant_llvm):
    """Without a job resolution the film is the scene's (scenes/plane.xml, 64 x 64 by its
    defaults): 2^31 samples in 16 passes is 5.5e11 lanes a pass, so prepare_looks returns the
    error (the client raises it as a JobError, exit 2) and resolves no look."""
    from mi_quadspot.batch.worker import prepare_looks
    from references import ROOT
    parsed = parse_job(job(scene=str(ROOT / 'scenes' / 'plane.xml'), spp=2 ** 31,
                           looks=[{'name': 'a', 'set': {'light.field_angle': 20}}]))
    result = prepare_looks(parsed.settings(), 'bounds-test', [look.to_dict() for look in parsed.looks])
    assert result['values'] == {} and len(result['errors']) == 1, result
    assert 'spp 2147483648 in 16 passes' in result['errors'][0] and '2^32 lanes' in result['errors'][0], result
