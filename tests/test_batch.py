"""Tests of batch rendering on Dask (mi_quadspot.batch), on one LocalCluster of 2 worker processes.

References: the values of scenes/stage.xml as written in the file (intensities,
fixture presets); rotations worked out by hand (pan 90 degrees turns the beam
onto the light's local +x); the Planckian locus approximation of Kim et al.
(2002) with the sRGB primaries of IEC 61966-2-1; a fresh scene rendered in
this process by Mitsuba (a look rendered after others on a worker must give
the same pixels); the OpenEXR package read directly; Dr.Jit's kernel history;
``fit.fit_profiles`` run here on each file; the operating system's
process table (a killed worker is gone).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot.batch import files, job as jobs, looks
from mi_quadspot.batch.engine import run_batch
from mi_quadspot.batch.job import JobError, parse_job

distributed = pytest.importorskip('distributed')

ROOT = Path(__file__).resolve().parent.parent
STAGE = ROOT / 'scenes' / 'stage.xml'
from references import PHOTOMETRY_DIR as PHOTOMETRY, STAGE_DIR, shared_file  # outside the checkout; tests skip without them
SIZE = [32, 18]
#: scenes/stage.xml as written: <rgb name="intensity"> of each light.
STAGE_INTENSITY = {'key': [230, 195, 150], 'fill': [28, 34, 48]}


@pytest.fixture(scope='module')
def client():
    """One LocalCluster of 2 worker processes (1 thread each) for the whole file."""
    from distributed import Client, LocalCluster
    import logging
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=logging.CRITICAL)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def make_job(looks_, spp=4, **extra):
    return parse_job(dict({'scene': str(STAGE), 'spp': spp, 'resolution': SIZE, 'looks': looks_}, **extra),
                     source='test-job')


def entries(manifest):
    return {e['name']: e for e in manifest['looks']}


def read_exr(path):
    """Pixels and header of an EXR through the OpenEXR package itself."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        header = dict(f.header())
        pixels = np.array(f.channels()['RGB'].pixels)
    return pixels, header


# ---------------------------------------------------------------------------
# Job files: checked before anything renders.
# ---------------------------------------------------------------------------

def test_job_structure_errors_name_the_look_and_the_key():
    cases = [
        ([{'name': 'a', 'set': {'key.field_angle': 20}}, {'name': 'a', 'set': {'key.field_angle': 30}}],
         ["'a'", 'already used']),
        ([{'name': 'a', 'set': {'key.field_angle': 20}}, {'name': 'go', 'fade': ['a', 'nowhere'], 'frames': 4}],
         ["'go'", "'nowhere'"]),
        ([{'name': 'p1', 'set': {'key.field_angle': 'wide'}}], ["'p1'", "'key.field_angle'", 'number']),
        ([{'name': 'p1', 'set': {'key.field_angle': True}}], ["'p1'", "'key.field_angle'"]),
        ([{'name': 'z', 'sweep': {'fill.field_angle': 40}}], ["'z'", "'fill.field_angle'", 'list']),
        ([{'name': 'go', 'fade': ['a', 'b'], 'frames': 0}], ["'go'"]),
        ([{'name': 'manifest', 'set': {'key.field_angle': 20}}], ["'manifest'", 'file name']),
    ]
    for given, words in cases:
        with pytest.raises(JobError) as raised:
            make_job(given)
        for word in words:
            assert word in str(raised.value), (given, str(raised.value))


def test_sweeps_and_fades_expand_to_one_look_per_value_and_frame():
    job = make_job([{'name': 'preset1', 'set': {'key.field_angle': 20}},
                    {'name': 'go', 'fade': ['preset1', 'zoom_2'], 'frames': 4},
                    {'name': 'zoom', 'sweep': {'fill.field_angle': [40, 60, 80]}}])
    names = [look.name for look in job.looks]
    assert names == ['preset1', 'zoom_1', 'zoom_2', 'zoom_3', 'go_1', 'go_2', 'go_3', 'go_4']
    assert [look.changes for look in job.looks[1:4]] == [{'fill.field_angle': v} for v in (40, 60, 80)]
    # Frame k of n at t = k/n: the last frame is the target look itself.
    assert [look.fade for look in job.looks[4:]] == [('preset1', 'zoom_2', k / 4) for k in (1, 2, 3, 4)]


def test_toml_job_file_reads_like_json(tmp_path):
    (tmp_path / 'show.toml').write_text(
        f'scene = "{STAGE}"\nspp = 4\nresolution = [32, 18]\n'
        '[[looks]]\nname = "preset1"\nset = {"key.field_angle" = 20}\n'
        '[[looks]]\nname = "warm"\nfixtures = {key = {dimmer = 0.5, cct = 3200}}\n')
    job = jobs.load_job(tmp_path / 'show.toml')
    assert [look.changes for look in job.looks] == [{'key.field_angle': 20}, {'key@dimmer': 0.5, 'key@cct': 3200}]


def test_job_rejected_against_the_scene_before_anything_renders(client, tmp_path):
    cases = [
        ({'key.feild_angle': 20}, ["'bad'", "'key.feild_angle'", 'key.field_angle']),  # did you mean
        ({'key.field_angle': [20, 30]}, ["'bad'", "'key.field_angle'"]),
        ({'key.intensity.value': [1, 2]}, ["'bad'", "'key.intensity.value'", '[r, g, b]']),
        ({'key.to_world': [1, 2, 3]}, ["'bad'", "'key.to_world'", '4x4']),
        ({'key@dimmer': 1.5}, ["'bad'", "'key@dimmer'", '[0, 1]']),
        ({'key@brightness': 1}, ["'bad'", "'key@brightness'", 'dimmer']),
        ({'spotlight@pan': 10}, ["'bad'", "'spotlight@pan'", 'key, fill, back, cyc']),
        ({'back@zoom': 140}, ["'bad'", "'back@zoom'", '131.06']),  # wider than a soft beam can be
    ]
    for changes, words in cases:
        job = make_job([{'name': 'ok', 'set': {'key.field_angle': 20}}, {'name': 'bad', 'set': changes}])
        out = tmp_path / 'rejected'
        with pytest.raises(JobError) as raised:
            run_batch(job, out, client, progress=False)
        for word in words:
            assert word in str(raised.value), (changes, str(raised.value))
        assert not list(out.glob('*.exr')) and not (out / 'manifest.json').exists()


# ---------------------------------------------------------------------------
# Fixture attributes and fades, resolved against the loaded scene.
# ---------------------------------------------------------------------------

@pytest.fixture(scope='module')
def stage_description():
    from mi_quadspot.scene import load_scene
    import mitsuba as mi
    scene = load_scene(STAGE, 'llvm_ad_rgb', {'spp': '4'}, tuple(SIZE))
    return looks.describe_scene(scene, mi.traverse(scene))


def test_dimmer_scales_the_intensity_written_in_the_scene(stage_description):
    values = looks.resolve({'key@dimmer': 0.25}, stage_description)
    assert np.allclose(values['key.intensity.value'][:, 0], 0.25 * np.array(STAGE_INTENSITY['key']), rtol=1e-6)
    # After the look's own colour: the dimmer scales what the look set.
    values = looks.resolve({'key.intensity.value': [100, 50, 10], 'key@dimmer': 0.5}, stage_description)
    assert np.allclose(values['key.intensity.value'][:, 0], [50, 25, 5])


def test_zoom_sets_the_beam_angle_of_one_and_two_angle_profiles(stage_description):
    from mi_quadspot import profiles
    # key: source4_26, a hard profile set by its field angle; zoom is the beam angle.
    field = looks.resolve({'key@zoom': 18}, stage_description)['key.field_angle'][0]
    assert abs(profiles.to_float(profiles.make_profile('hard', field_angle=field).beam_angle()) - 18) < 1e-6
    # back: par64_cp62, soft set by its beam angle.
    assert looks.resolve({'back@zoom': 30}, stage_description)['back.beam_angle'][0] == 30
    # A two-angle profile keeps its field/beam ratio (a stand-in adapter of a linear spot at 20/30).
    description = fake_description(profile='linear', width=1, angles={'beam_angle': 20.0, 'field_angle': 30.0})
    zoomed = looks.resolve({'rig@zoom': 10}, description)
    assert zoomed['rig.beam_angle'][0] == 10 and abs(zoomed['rig.field_angle'][0] - 15) < 1e-12


def test_pan_and_tilt_turn_the_beam_about_the_lights_own_axes(stage_description):
    loaded = stage_description.keys['key.to_world'].value[..., 0]
    x, y, z = loaded[:3, 0], loaded[:3, 1], loaded[:3, 2]
    panned = looks.resolve({'key@pan': 90}, stage_description)['key.to_world'][..., 0]
    assert np.allclose(panned[:3, 2], x, atol=1e-12)       # pan +90: the beam onto local +x
    assert np.allclose(panned[:3, 3], loaded[:3, 3])        # the light stays where it hangs
    tilted = looks.resolve({'key@tilt': 90}, stage_description)['key.to_world'][..., 0]
    assert np.allclose(tilted[:3, 2], y, atol=1e-12)       # tilt +90: the beam onto local +y
    both = looks.resolve({'key@pan': 30, 'key@tilt': 20}, stage_description)['key.to_world'][..., 0]
    p, t = np.radians(30), np.radians(20)
    # Tilt after pan: the beam is cos(t) (sin p x + cos p z) + sin(t) y.
    assert np.allclose(both[:3, 2], np.cos(t) * (np.sin(p) * x + np.cos(p) * z) + np.sin(t) * y, atol=1e-12)


def kim_planckian_xy(kelvin):
    """CIE 1931 xy of the Planckian locus, Kim et al. (2002) cubic approximation (1667-25000 K)."""
    T = kelvin
    if T <= 4000:
        x = -0.2661239e9 / T**3 - 0.2343589e6 / T**2 + 0.8776956e3 / T + 0.179910
    else:
        x = -3.0258469e9 / T**3 + 2.1070379e6 / T**2 + 0.2226347e3 / T + 0.240390
    if T <= 2222:
        y = -1.1063814 * x**3 - 1.34811020 * x**2 + 2.18555832 * x - 0.20219683
    elif T <= 4000:
        y = -0.9549476 * x**3 - 1.37418593 * x**2 + 2.09137015 * x - 0.16748867
    else:
        y = 3.0817580 * x**3 - 5.87338670 * x**2 + 3.75112997 * x - 0.37001483
    return x, y


#: Linear sRGB to XYZ (IEC 61966-2-1).
SRGB_TO_XYZ = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])


def test_colour_temperature_is_on_the_planckian_locus(variant_llvm):
    for kelvin in (2700, 3200, 4300, 5600, 6500, 10000):
        rgb = looks.colour_temperature_rgb(kelvin)
        xyz = SRGB_TO_XYZ @ rgb
        x, y = xyz[0] / xyz.sum(), xyz[1] / xyz.sum()
        kx, ky = kim_planckian_xy(kelvin)
        assert abs(x - kx) < 2e-3 and abs(y - ky) < 2e-3, (kelvin, (x, y), (kx, ky))
        assert abs(xyz[1] - 1) < 1e-3, (kelvin, xyz)  # normalised to luminance 1
    assert looks.colour_temperature_rgb(3200)[0] > looks.colour_temperature_rgb(3200)[2]  # tungsten is warm


def test_fade_interpolates_values_linearly_and_rotations_by_angle(stage_description):
    a = looks.resolve({'key.field_angle': 20, 'key@dimmer': 1.0}, stage_description)
    b = looks.resolve({'key.field_angle': 40, 'key@pan': 30, 'key@dimmer': 0.5}, stage_description)
    middle = looks.interpolate(a, b, 0.5, stage_description)
    assert middle['key.field_angle'][0] == 30
    assert np.allclose(middle['key.intensity.value'][:, 0], 0.75 * np.array(STAGE_INTENSITY['key']))
    # The rotation is slerped: half-way through a pan of 30 degrees is a pan of 15.
    pan15 = looks.resolve({'key@pan': 15}, stage_description)['key.to_world']
    assert np.allclose(middle['key.to_world'], pan15, atol=1e-9)


def test_transform_fade_keeps_rotations_rigid_for_any_orientation():
    rng = np.random.default_rng(13)
    description = looks.SceneDescription({'t': looks.KeyInfo('transform', 'AffineTransform4f', None)}, {})
    for k in range(50):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        rotation = q * np.sign(np.linalg.det(q))   # a proper rotation
        if k < 3:  # half turns about x, y, z: the trace is -1, the hard case of quaternion extraction
            rotation = np.diag([1.0, -1, -1])[[k, (k + 1) % 3, (k + 2) % 3]][:, [k, (k + 1) % 3, (k + 2) % 3]]
        a, b = np.eye(4)[..., None].copy(), np.eye(4)[..., None].copy()
        b[:3, :3, 0], b[:3, 3, 0] = 2.0 * rotation, [1, 2, 3]   # rotated and scaled by 2
        end = looks.interpolate({'t': a}, {'t': b}, 1.0, description)['t'][..., 0]
        assert np.allclose(end, b[..., 0], atol=1e-9), (k, end, b[..., 0])
        middle = looks.interpolate({'t': a}, {'t': b}, 0.5, description)['t'][..., 0]
        linear = middle[:3, :3] / 1.5                    # the stretch is half-way: 1.5
        assert np.allclose(linear @ linear.T, np.eye(3), atol=1e-9) and np.linalg.det(linear) > 0, k
        assert np.allclose(middle[:3, 3], [0.5, 1, 1.5])


def fake_description(profile='soft', width=3, angles=None, names=None):
    """A scene description with one rig-like emitter of ``width`` fixtures (per-fixture arrays), as quadrig will have."""
    angles = angles or {'field_angle': 30.0}
    names = names or [f'DS-{i + 1}' for i in range(width)]
    keys = {f'rig.{k}': looks.KeyInfo('float', 'Float', np.full(width, v)) for k, v in angles.items()}
    keys['rig.intensity.value'] = looks.KeyInfo('color', 'Color3f', np.ones((3, width)) * 10)
    keys['rig.to_world'] = looks.KeyInfo('transform', 'AffineTransform4f', np.repeat(np.eye(4)[..., None], width, -1))
    roles = {k: f'rig.{k}' for k in angles}
    roles.update(intensity='rig.intensity.value', to_world='rig.to_world')
    adapter = looks.FixtureAdapter('rig', names, [profile] * width, roles)
    return looks.SceneDescription(keys, {'rig': adapter})


def test_rig_fixtures_are_addressed_by_name_or_index():
    description = fake_description()
    values = looks.resolve({'rig:1@dimmer': 0.5, 'rig:DS-3@pan': 90}, description)
    assert np.allclose(values['rig.intensity.value'], [[10, 5, 10]] * 3)
    beams = values['rig.to_world'][:3, 2, :]
    assert np.allclose(beams[:, 0], [0, 0, 1]) and np.allclose(beams[:, 2], [1, 0, 0], atol=1e-12)
    for address, words in (('rig:DS-9', ['DS-9', 'DS-1, DS-2, DS-3']), ('rig:7', ['7']), ('rig', ['3 fixtures'])):
        with pytest.raises(looks.LookError) as raised:
            looks.resolve({f'{address}@dimmer': 0.5}, description, look='cue1')
        for word in ["'cue1'"] + words:
            assert word in str(raised.value), str(raised.value)


# ---------------------------------------------------------------------------
# Files: atomic writes, resume, failures.
# ---------------------------------------------------------------------------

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


# ---------------------------------------------------------------------------
# A worker dies.
# ---------------------------------------------------------------------------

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


# ---------------------------------------------------------------------------
# The command line and photometric libraries.
# ---------------------------------------------------------------------------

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


def test_ies_directory_fits_every_file_and_skips_unreadable_ones(client, tmp_path):
    from mi_quadspot.fit import fit_profiles
    from mi_quadspot.batch import fit_directory
    chosen = ['dt106_led_track.ies', 'ledvance_floodlight_sym30.ldt']
    for name in chosen:
        shutil.copy(shared_file(PHOTOMETRY, name), tmp_path / name)
    (tmp_path / 'readme.txt').write_text('not a photometric file\n')
    (tmp_path / 'broken.ies').write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1\n')
    result = fit_directory(tmp_path, client)
    assert sorted(result['files']) == chosen
    assert sorted(result['skipped']) == ['broken.ies', 'readme.txt'] and all(result['skipped'].values())
    reference = fit_profiles(PHOTOMETRY / chosen[0])   # today's per-file result, here
    assert json.dumps(result['files'][chosen[0]], sort_keys=True) == json.dumps(reference, sort_keys=True)


def test_ctrl_c_stops_the_job_and_keeps_what_is_done(tmp_path):
    job = {'scene': str(STAGE), 'spp': 16, 'resolution': [64, 36],
           'looks': [{'name': 'cue', 'sweep': {'key.field_angle': list(range(14, 38))}}]}
    (tmp_path / 'show.json').write_text(json.dumps(job))
    out = tmp_path / 'out'
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.Popen([sys.executable, '-m', 'mi_quadspot', 'batch', tmp_path / 'show.json', '-o', out,
                             '--workers', '2', '-q'], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (out / 'cue_03.exr').exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    manifest = json.loads((out / 'manifest.json').read_text())
    done = [e for e in manifest['looks'] if e['status'] == 'ok']
    assert len(manifest['looks']) == 24 and 1 <= len(done) < 24, manifest['counts']
    assert {e['status'] for e in manifest['looks']} <= {'ok', 'cancelled'}
    for entry in done:  # what the manifest calls done is complete on disk
        pixels, header = read_exr(out / entry['file'])
        assert header['quadspot:look'] == entry['name'] and np.isfinite(pixels).all()
    stamps = {e['file']: (out / e['file']).stat().st_mtime_ns for e in done}
    # The rerun renders the rest only, and clears temporaries of writes the interruption cut.
    code, _, err = run_cli('batch', tmp_path / 'show.json', '-o', out, '--workers', '2')
    assert code == 0, err
    manifest = json.loads((out / 'manifest.json').read_text())
    assert manifest['counts'] == {'ok': 24} and f'{len(done)} already done' in err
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


def test_example_show_resolves_against_its_scene(variant_llvm):
    from mi_quadspot.batch.worker import prepare_looks
    job = jobs.load_job(ROOT / 'scenes' / 'stage_show.json')
    assert job.scene == str(STAGE) and len(job.looks) == 2 + 3 + 1 + 3 + 24
    job.resolution = tuple(SIZE)  # resolving needs the scene, not its full size
    prepared = prepare_looks(job.settings(), job.key(), [look.to_dict() for look in job.looks])
    assert prepared['errors'] == [] and list(prepared['values']) == [look.name for look in job.looks]
    # The fade ends on preset2's angle; the loaded intensity is the other end of its colour.
    assert prepared['values']['go_24']['key.field_angle'][0] == 40
    assert np.allclose(prepared['values']['go_12']['key.intensity.value'][:, 0],
                       0.5 * (np.array(STAGE_INTENSITY['key']) + [300, 260, 200]))


def test_a_look_starts_from_the_loaded_scene_not_from_the_look_before(variant_llvm):
    from mi_quadspot.batch import worker
    job = make_job([{'name': 'a', 'set': {'key.field_angle': 20}}], spp=5)
    state = worker._scene(job.settings(), job.key(), None)
    description = state.description
    state.apply(looks.resolve({'key.field_angle': 20, 'fill@dimmer': 0.1, 'key@pan': 40}, description))
    assert abs(state.params['key.field_angle'][0] - 20) < 1e-6
    state.apply(looks.resolve({'back.beam_angle': 30}, description))
    # Back to scenes/stage.xml as written: source4_26 is a 26 degree field, the fill's intensity its own.
    assert abs(state.params['key.field_angle'][0] - 26) < 1e-5
    assert np.allclose(np.array(state.params['fill.intensity.value'])[:, 0], STAGE_INTENSITY['fill'])
    assert np.allclose(np.array(state.params['key.to_world'].matrix), description.keys['key.to_world'].value, atol=1e-6)
    assert abs(state.params['back.beam_angle'][0] - 30) < 1e-6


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
