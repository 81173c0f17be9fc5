"""Running a job on the cluster (mi_quadspot.batch.engine, worker): failures, reruns, killed workers, kernels.

References: the values of scenes/stage.xml as written in the file (intensities, fixture
presets); the OpenEXR package read directly; Dr.Jit's kernel history; the operating system's
process table.
"""

import json
import os
import signal

import numpy as np
import pytest

from mi_quadspot.batch.engine import run_batch
from mi_quadspot.batch.job import parse_job
from references import STAGE_DIR, shared_file  # outside the checkout; tests skip without them
from support_batch import SIZE, STAGE, STAGE_INTENSITY, make_job, read_exr
from support_lux import LM_PER_W, SCENE_XML, inverse_square_cosine, strict_json


def entries(manifest):
    return {e['name']: e for e in manifest['looks']}


SHOW = [{'name': 'preset1', 'set': {'key.field_angle': 20}},
        {'name': 'preset2', 'set': {'key.field_angle': 40, 'key.intensity.value': [300, 260, 200]},
         'fixtures': {'fill': {'dimmer': 0.5}}},
        {'name': 'go', 'fade': ['preset1', 'preset2'], 'frames': 2},
        {'name': 'broken', 'set': {'key.field_angle': -5}}]   # valid type, invalid at render


def test_failed_look_is_recorded_and_the_others_render(client, tmp_path, variant_llvm):
    result = run_batch(make_job(SHOW), tmp_path, client, progress=False)
    assert result.exit_code == 1
    manifest = json.loads((tmp_path / 'manifest.json').read_text())
    looks_ = entries(manifest)
    assert sorted(looks_) == ['broken', 'go_1', 'go_2', 'preset1', 'preset2']
    assert looks_['broken']['status'] == 'failed' and 'field_angle = -5' in looks_['broken']['error']
    assert not (tmp_path / 'broken.exr').exists()
    for name in ('preset1', 'preset2', 'go_1', 'go_2'):
        assert looks_[name]['status'] == 'ok' and (tmp_path / f'{name}.exr').is_file(), looks_[name]
        assert (tmp_path / f'{name}.png').is_file() and looks_[name]['worker'] and looks_[name]['seconds'] > 0
    assert (tmp_path / 'contact.png').is_file()
    # The EXR: quadspot render's header plus the look; its pixels those of a fresh scene with the
    # look's values (so nothing leaks from the looks the worker rendered before).
    pixels, header = read_exr(tmp_path / 'preset2.exr')
    assert header['quadspot:look'] == 'preset2' and header['quadspot:spp'] == '4'
    assert json.loads(header['quadspot:look_changes'])['fill@dimmer'] == 0.5
    assert 'quadspot:emitter.key' in header and 'quadspot:mitsuba_version' in header
    from mi_quadspot.scene import load_scene, render_passes
    import mitsuba as mi
    scene = load_scene(STAGE, 'llvm_ad_rgb', {'spp': '4'}, tuple(SIZE))
    params = mi.traverse(scene)
    params['key.field_angle'] = 40.0
    params['key.intensity.value'] = mi.Color3f(300, 260, 200)
    params['fill.intensity.value'] = mi.Color3f(*(0.5 * float(v) for v in STAGE_INTENSITY['fill']))
    params.update()
    reference, _, _ = render_passes(scene, 4, 4)
    assert np.abs(pixels - reference).max() < 1e-4 * max(1.0, reference.max())


def test_rerun_skips_finished_looks_and_renders_what_changed(client, tmp_path):
    show = SHOW[:3]
    first = run_batch(make_job(show), tmp_path, client, progress=False)
    assert first.exit_code == 0 and sorted(first.rendered) == ['go_1', 'go_2', 'preset1', 'preset2']
    stamps = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob('*.exr')}
    (tmp_path / 'go_1.exr').unlink()                        # a lost file is rendered again
    again = run_batch(make_job(show), tmp_path, client, progress=False)
    assert again.rendered == ['go_1'] and sorted(again.skipped) == ['go_2', 'preset1', 'preset2']
    assert all((tmp_path / n).stat().st_mtime_ns == stamps[n] for n in ('preset1.exr', 'preset2.exr', 'go_2.exr'))
    # preset1 changes, and with it the first frame of the fade; the last frame (t = 1) is preset2's values.
    changed = [dict(show[0], set={'key.field_angle': 22})] + show[1:]
    third = run_batch(make_job(changed), tmp_path, client, progress=False)
    assert sorted(third.rendered) == ['go_1', 'preset1'] and sorted(third.skipped) == ['go_2', 'preset2']
    forced = run_batch(make_job(changed), tmp_path, client, force=True, progress=False)
    assert len(forced.rendered) == 4 and not forced.skipped
    manifest = json.loads((tmp_path / 'manifest.json').read_text())
    assert [e['name'] for e in manifest['looks']] == ['preset1', 'preset2', 'go_1', 'go_2']


def test_no_recompilation_between_looks(client, tmp_path):
    values = [14, 18, 22, 26, 30, 34, 38, 42]
    job = make_job([{'name': 'zoom', 'sweep': {'key@zoom': values}},
                    {'name': 'warm', 'sweep': {'key.intensity.value': [[100, 80, 60], [50, 40, 30]]}}],
                   spp=3)  # settings of their own: each worker loads the scene afresh for this job
    result = run_batch(job, tmp_path, client, progress=False)
    assert result.exit_code == 0
    by_worker = {}  # each worker's looks in the order it rendered them
    for entry in sorted(result.manifest['looks'], key=lambda e: e['finished']):
        by_worker.setdefault(entry['worker'], []).append(entry)
    # Kernel history: every look ran the same render kernel (the largest); new kernels after a
    # worker's first look are small (the parameter update: the second look of a worker may trace
    # it once, 63 operations, which the first look's render absorbs), and from the third look of
    # the zoom sweep (one key, a new value each time) nothing at all is new or compiled.
    render = {e['render_kernel'] for e in result.manifest['looks']}
    assert len(render) == 1 and None not in render
    assert all(done[0]['kernels_new'] > 0 for done in by_worker.values())  # the history sees the first
    checked = 0
    for worker, done in by_worker.items():
        zooms = [e for e in done if e['name'].startswith('zoom')]
        checked += len(zooms) >= 3  # 8 zooms on 2 workers: at least one has 4
        assert all(e['kernels_new'] == 0 and e['kernels_compiled'] == 0 for e in zooms[2:]), \
            [(e['name'], e['kernels_new'], e['kernels_new_sizes'], e['kernels_compiled']) for e in done]
        assert all(size < e['render_kernel_ops'] / 10 for e in done[1:] for size in e['kernels_new_sizes']), done
    assert checked


def test_a_killed_worker_has_its_looks_rerun_and_every_look_is_done_once(client, tmp_path):
    client.wait_for_workers(2, timeout=60)
    pids = client.run(os.getpid)
    names = [f'cue_{k:02d}' for k in range(1, 11)]
    job = make_job([{'name': 'cue', 'sweep': {'key.field_angle': [16 + 2 * k for k in range(10)]}}], spp=32)
    killed = {}

    def kill_a_busy_worker(entry):
        if killed:
            return
        busy = {address: keys for address, keys in client.processing().items() if keys}
        if not busy:
            return
        address, keys = next(iter(busy.items()))
        killed.update(pid=pids[address], address=address, keys=list(keys))
        os.kill(pids[address], signal.SIGKILL)

    result = run_batch(job, tmp_path, client, progress=False, on_result=kill_a_busy_worker)
    assert killed, 'no worker was busy when the first look came back'
    with pytest.raises(ProcessLookupError):
        os.kill(killed['pid'], 0)  # the process is gone
    manifest = json.loads((tmp_path / 'manifest.json').read_text())
    assert [e['name'] for e in manifest['looks']] == names          # each look once
    assert all(e['status'] == 'ok' for e in manifest['looks']), manifest['looks']
    assert result.exit_code == 0 and sorted(result.rendered) == names
    in_flight = [k for k in killed['keys'] if k.startswith('look-')]
    assert in_flight
    for entry in manifest['looks']:
        pixels, header = read_exr(tmp_path / entry['file'])
        assert header['quadspot:look'] == entry['name'] and np.isfinite(pixels).all()
    # What the dead worker had in hand was finished by another process.
    rerun = [e for e in manifest['looks'] if any(k.startswith(f"look-{e['name']}-") for k in in_flight)]
    assert rerun and all(str(killed['pid']) not in e['worker'].split() for e in rerun), rerun
    client.wait_for_workers(2, timeout=60)  # the nanny starts a fresh one for the next tests


def test_mvr_plot_job_dims_a_rig_fixture_by_name(client, tmp_path):
    """A job on an MVR plot: its beams are one quadrig, and ``rig:NAME@dimmer`` scales that fixture.

    Reference: light transport is linear in the emitted power, so a look with the plot's only
    fixture at dimmer 0.5 renders exactly half the full look (same seeds, same samples).
    """
    plot = shared_file(STAGE_DIR, 'basic_fixture.mvr')
    from mi_quadspot.stage import fixture_dicts, read_mvr
    name = fixture_dicts(read_mvr(plot, load_geometry=False))[0]['name']
    job = parse_job({'scene': str(plot), 'spp': 4, 'resolution': [24, 16],
                     'looks': [{'name': 'full', 'set': {f'rig:{name}@dimmer': 1.0}},
                               {'name': 'half', 'set': {f'rig:{name}@dimmer': 0.5}}]}, source='mvr-job')
    result = run_batch(job, tmp_path, client, progress=False)
    assert result.exit_code == 0, result.manifest
    full, header = read_exr(tmp_path / 'full.exr')
    half, _ = read_exr(tmp_path / 'half.exr')
    assert any(key.startswith('quadspot:emitter.rig.') for key in header), sorted(header)
    assert full.max() > 0 and np.abs(half - 0.5 * full).max() <= 1e-5 * full.max()


def test_batch_looks_get_their_lux_grids(variant_llvm, tmp_path):
    """``quadspot batch`` looks with ``"lux": {...}``: each look writes ``lux/<look>.json`` and ``.png`` beside
    its image, and the manifest carries the figures; the point source's ``I cos / d^2``, halved in the look
    that halves its intensity. A bad ``"lux"`` is refused with the job, naming the look and the field."""
    from distributed import Client, LocalCluster
    from mi_quadspot.batch import run_batch
    from mi_quadspot.batch.job import JobError, parse_job
    scene = tmp_path / 'point.xml'
    scene.write_text(SCENE_XML.format(w=1000 / LM_PER_W).replace('<emitter type="point">',
                                                                  '<emitter type="point" id="light">')
                     .replace('</scene>', '<integrator type="direct"/><sensor type="orthographic"><film type="hdrfilm"><integer name="width" '
                              'value="8"/><integer name="height" value="8"/></film></sensor></scene>'))
    lux = {'region': [-3, -2, 3, 2], 'grid': 1.0}
    job = parse_job({'scene': str(scene), 'spp': 2, 'looks': [
        {'name': 'full', 'set': {'light.intensity.value': 1000 / LM_PER_W}, 'lux': lux},
        {'name': 'half', 'set': {'light.intensity.value': 0.5 * 1000 / LM_PER_W}, 'lux': lux},
        {'name': 'plain', 'set': {'light.intensity.value': 1.0}}]}, source='lux-job')
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        result = run_batch(job, tmp_path / 'out', client, progress=False)
    assert result.exit_code == 0, [e.get("error") for e in result.manifest["looks"]]
    entries = {e['name']: e for e in result.manifest['looks']}
    assert 'lux' not in entries['plain'] or entries['plain']['lux'] is None
    for name, scale in (('full', 1.0), ('half', 0.5)):
        doc = strict_json((tmp_path / 'out' / entries[name]['lux']['json']).read_text())
        points = np.array(doc['points'])
        expected = scale * inverse_square_cosine(1000.0, np.array([0.0, 0, 3]), points, np.array([0.0, 0, 1]))
        assert np.max(np.abs(np.array(doc['lux']) - expected) / expected) < 2e-5, name
        assert entries[name]['lux']['max'] == pytest.approx(scale * 1000 / 9, rel=2e-5)
        assert (tmp_path / 'out' / entries[name]['lux']['png']).stat().st_size > 10_000
    with pytest.raises(JobError, match="look 'bad'.*grid"):
        parse_job({'scene': str(scene), 'looks': [{'name': 'bad', 'set': {'light.intensity.value': 1.0},
                                                   'lux': {'grid': 0}}]}, source='lux-job')
