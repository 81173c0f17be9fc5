"""A stage plot driven by DMX (mi_quadspot.dmx.render): the rendered light against the GDTF and closed forms.

References: the test plot of tests/dmx_files.py, its GDTF values read back
here from the XML with ``zipfile`` and ``xml.etree`` (PhysicalFrom/To,
BeamAngle, FieldAngle, LuminousFlux, the geometry chain's Positions); the
exact direct illuminance of ``mi_quadspot.lux`` (no noise) for ratios and for
the floor's total flux (a midpoint sum over the floor, lm = lx m^2); rotations
about z (pan) and x (tilt) written here; Dr.Jit's kernel history.
"""

import io
import json
import math
import xml.etree.ElementTree as ET
import zipfile

import dmx_files
import numpy as np
import pytest

from mi_quadspot import cli


mi = pytest.importorskip('mitsuba')


dr = pytest.importorskip('drjit')


EFFICACY = 683.0  # lm/W (quadspot's W to lm, as the lux grid counts)


@pytest.fixture(scope='module')
def stage(tmp_path_factory):
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.scene import set_variant
    from mi_quadspot.stage import read_mvr
    path, gdtfs = dmx_files.write_plot(tmp_path_factory.mktemp('dmxrender') / 'plot.mvr')
    set_variant('llvm_ad_rgb')
    return DMXStage.load(read_mvr(path), resolution=(32, 24), spp=2), gdtfs, path


def xml(gdtfs, spec):
    return ET.fromstring(zipfile.ZipFile(io.BytesIO(gdtfs[spec])).read('description.xml'))


def physical(gdtfs, spec, attribute):
    f = next(f for f in xml(gdtfs, spec).iter('ChannelFunction') if f.get('Attribute') == attribute)
    return float(f.get('PhysicalFrom')), float(f.get('PhysicalTo'))


def state(**channels):
    """Universes 1-3, all 0, with ``u<universe>={address: value}`` set; the mover centred (pan/tilt
    16-bit 0x8000) unless given."""
    data = {u: np.zeros(512, dtype=np.uint8) for u in (1, 2, 3)}
    data[1][[0, 2]] = 128
    for key, values in channels.items():
        for address, value in values.items():
            data[int(key[1:])][address - 1] = value
    return {u: bytes(v) for u, v in data.items()}


def floor_lux(stage, region=(-8, -8, 8, 8), spacing=0.1):
    from mi_quadspot import lux
    return lux.lux_grid(stage.scene, lux.parse_plane('z=0'), region, spacing).lux


def test01_dimmer_half_is_half_the_light(stage):
    """Mover dimmer 128 against 255 (zoom 255): every floor point's lux scales by PhysicalFrom + 128/255 (PhysicalTo -
    PhysicalFrom) (GDTF's linear Dimmer), exactly (the lux grid's direct part has no noise)."""
    s, gdtfs, _ = stage
    low, high = physical(gdtfs, 'Test@Mover.gdtf', 'Dimmer')
    s.apply(state(u1={5: 255, 6: 255}))  # zoom 40 degrees: a wide pool
    full = floor_lux(s, spacing=0.5)
    s.apply(state(u1={5: 128, 6: 255}))
    half = floor_lux(s, spacing=0.5)
    lit = full > 1e-3 * full.max()
    assert lit.sum() > 20
    ratio = half[lit] / full[lit]
    expected = (low + 128 / 255 * (high - low)) / (low + (high - low))
    assert np.max(np.abs(ratio - expected)) < 1e-5


def test02_zoom_keeps_the_floor_flux(stage):
    """Mover zoom 0 and 255 (10 and 40 degrees): the floor's total flux sum(E) dA equals the GDTF's
    LuminousFlux within 1% at both, while the axis illuminance changes by more than 8x."""
    s, gdtfs, _ = stage
    flux = float(next(xml(gdtfs, 'Test@Mover.gdtf').iter('Beam')).get('LuminousFlux'))
    totals, peaks = [], []
    for zoom in (0, 255):
        v = s.apply(state(u1={5: 255, 6: zoom}))
        zoom_low, zoom_high = physical(gdtfs, 'Test@Mover.gdtf', 'Zoom')
        assert v['beam_angle'][0] == pytest.approx(zoom_low + zoom / 255 * (zoom_high - zoom_low), abs=1e-9)
        grid = floor_lux(s)
        totals.append(grid.sum() * 0.1 ** 2)
        peaks.append(grid.max())
    assert abs(totals[0] / flux - 1) < 0.01 and abs(totals[1] / flux - 1) < 0.01, totals
    assert peaks[0] / peaks[1] > 8


def rz(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def rx(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def offsets(gdtfs):
    """The mover's Yoke, Head and Lens translations (m) from their Position matrices in the XML."""
    root = xml(gdtfs, 'Test@Mover.gdtf')
    out = {}
    for node in root.iter():
        if node.get('Name') in ('Yoke', 'Head', 'Lens') and node.get('Position'):
            rows = [[float(x) for x in r.split(',')] for r in node.get('Position').strip('{}').split('}{')]
            out[node.get('Name')] = np.array([rows[0][3], rows[1][3], rows[2][3]])
    return out


def test03_pan_tilt_moves_the_beam_by_the_gdtf_chain(stage):
    """Pan 40000/65535, tilt 45000/65535 (16 bit): direction R_z(pan) R_x(tilt) (0, 0, -1) and position
    p + yoke + R_z(pan) (head + R_x(tilt) lens), the angles from PhysicalFrom/To, rotations written
    here; the rig's to_world carries the same (its +z column the direction, its last the position)."""
    s, gdtfs, _ = stage
    pan_lo, pan_hi = physical(gdtfs, 'Test@Mover.gdtf', 'Pan')
    tilt_lo, tilt_hi = physical(gdtfs, 'Test@Mover.gdtf', 'Tilt')
    v = s.apply(state(u1={1: 40000 >> 8, 2: 40000 & 255, 3: 45000 >> 8, 4: 45000 & 255, 5: 255}))
    pan = pan_lo + 40000 / 65535 * (pan_hi - pan_lo)
    tilt = tilt_lo + 45000 / 65535 * (tilt_hi - tilt_lo)
    o = offsets(gdtfs)
    origin = np.array([0.0, 0.0, 6.0])  # the fixture's MVR Matrix (mm) in dmx_files.fixture_xml
    expect_d = rz(pan) @ rx(tilt) @ np.array([0, 0, -1.0])
    expect_p = origin + o['Yoke'] + rz(pan) @ (o['Head'] + rx(tilt) @ o['Lens'])
    assert np.max(np.abs(v['direction'][0] - expect_d)) < 1e-9
    assert np.max(np.abs(v['position_m'][0] - expect_p)) < 1e-9
    m = np.array(s.params['rig.to_world'].matrix)[:, :, 0]
    assert np.max(np.abs(m[:3, 2] - expect_d)) < 1e-5 and np.max(np.abs(m[:3, 3] - expect_p)) < 1e-5


def _frames(s):
    """``frame(u1, u3)``: the JIT kernels (kernel history) of one DMX frame applied and rendered."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)

    def frame(u1, u3, t=0.0):
        dr.kernel_history()
        s.apply(state(u1=u1, u3=u3), t)
        dr.eval(mi.render(s.scene, spp=2))
        return [k for k in dr.kernel_history() if k['type'] == dr.KernelType.JIT]
    return frame


A = ({5: 255, 6: 40, 20: 200, 21: 255, 22: 10, 23: 70, 24: 30, 25: 128},
     {1: 10, 5: 10, 6: 200, 7: 30, 8: 40, 9: 200})


B = ({1: 90, 3: 200, 5: 100, 6: 220, 20: 30, 21: 90, 22: 250, 23: 0, 24: 200, 25: 0},
     {1: 200, 2: 50, 4: 45, 5: 20, 6: 40, 7: 200, 8: 100, 9: 255}, 0.5)


def test04_a_second_frame_renders_with_the_first_frames_kernel(stage):
    """Two DMX frames changing every kind of value (dimmer, zoom, pan/tilt, colour, iris, shutter, gobo
    slot and rotation): writing
    a frame's traverse keys (``DMXStage.set``) runs no kernel at all, and the second frame renders with the
    first frame's render kernel (Dr.Jit's kernel history; the rig's own update kernels: test05)."""
    s, _, _ = stage
    frame = _frames(s)
    first, second = frame(*A), frame(*B)
    dr.kernel_history()
    s.set(state(u1=A[0], u3=A[1]))
    assert [k for k in dr.kernel_history() if k['type'] == dr.KernelType.JIT] == []
    s.params.update()
    render = [max(kernels, key=lambda k: k['operation_count']) for kernels in (first, second)]
    assert render[0]['operation_count'] > 500 and render[0]['hash'] == render[1]['hash']


def test05_a_second_frame_compiles_nothing(stage):
    """The issue's goal: no new kernel at all on a second DMX frame (Dr.Jit's kernel history): every
    kernel the second frame launches (its update and its render) is one the first launched, found in
    the in-memory kernel cache."""
    s, _, _ = stage
    frame = _frames(s)
    first = {k['hash'] for k in frame(*A)}
    second = frame(*B)
    assert {k['hash'] for k in second} <= first, len({k['hash'] for k in second} - first)
    assert all(k['cache_hit'] for k in second), [k['operation_count'] for k in second if not k['cache_hit']]


def test06_list_json_fields_against_the_gdtf(stage, tmp_path, capsys):
    """``quadspot mvr --dmx --list --json``: the mover's power (LuminousFlux / 683 x dimmer), zoomed angles
    (Zoom physical, FieldAngle / BeamAngle kept), its dmx block (universe, address, mode, Pan's DMX and
    physical value); the spot's gobo slot (Dots: its ChannelSet from 10) and its strobe (warned);
    rgb of luminance 1 (Rec. 709); unrendered attributes once per fixture; strict JSON."""
    _, gdtfs, path = stage
    look = tmp_path / 'look.json'
    look.write_text(json.dumps({'1': [128, 0, 128, 0, 128, 255], '3': [0, 0, 0, 0, 12, 0, 0, 80, 255, 0]}))
    assert cli.main(['mvr', str(path), '--dmx', str(look), '--list', '--json']) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out, parse_constant=lambda c: pytest.fail(f'not strict JSON: {c}'))
    root = xml(gdtfs, 'Test@Mover.gdtf')
    beam = next(root.iter('Beam'))
    flux, b0, f0 = (float(beam.get(k)) for k in ('LuminousFlux', 'BeamAngle', 'FieldAngle'))
    mover = out['beams'][0]
    assert mover['dimmer'] == pytest.approx(128 / 255, abs=1e-12)
    assert mover['power_W'] == pytest.approx(flux / EFFICACY * 128 / 255, rel=1e-9)
    zoom_lo, zoom_hi = physical(gdtfs, 'Test@Mover.gdtf', 'Zoom')
    assert mover['beam_angle'] == pytest.approx(zoom_hi, rel=1e-6)
    assert mover['field_angle'] == pytest.approx(zoom_hi * f0 / b0, rel=1e-6)
    pan_lo, pan_hi = physical(gdtfs, 'Test@Mover.gdtf', 'Pan')
    dmx = mover['dmx']
    assert (dmx['universe'], dmx['address'], dmx['mode']) == (1, 1, 'Default')
    assert dmx['channels']['Pan']['dmx'] == 128 * 256
    assert dmx['channels']['Pan']['physical'] == pytest.approx(pan_lo + 32768 / 65535 * (pan_hi - pan_lo))
    assert mover['shutter'] == 'open' and mover['gobo'] is None
    assert np.dot([0.2126, 0.7152, 0.0722], mover['rgb']) == pytest.approx(1.0, abs=1e-3)
    spot = out['beams'][2]
    sets = [s.get('Name') for s in xml(gdtfs, 'Test@Spot.gdtf').iter('ChannelSet')
            if s.get('DMXFrom') == '10/1']
    slot = next(s.get('MediaFileName') for s in xml(gdtfs, 'Test@Spot.gdtf').iter('Slot')
                if s.get('Name') in sets)
    assert spot['gobo'] is not None and slot in spot['gobo']
    assert spot['shutter'] == 'strobe' and 'strob' in captured.err
    spot_fixture = next(f for f in out['fixtures'] if f['fixture'] == 'Spot 1')
    assert {'Prism1', 'Frost1'} <= set(spot_fixture['unrendered'])
    assert 'gobo' not in out['not_rendered']  # rendered: the rig's gobo wheel (test11)


def test07_a_recorded_show_renders_one_image_per_frame_and_an_mp4(stage, tmp_path):
    """``quadspot batch {"scene", "dmx", "fps": 25, "from": 0, "to": 0.2}`` on a Dask cluster: frames at 0, 0.04,
    ... 0.2 s (6), one EXR each, the mover's recorded dimmer ramp (0 to 255 over the show; every other
    fixture dark) brightening frame after frame, and show.mp4 with 6 frames (read back with imageio-ffmpeg's
    own ffmpeg); every frame runs the same render kernel, traced once (the manifest's kernel counts)."""
    import imageio_ffmpeg
    from distributed import Client, LocalCluster

    from mi_quadspot import exr
    from mi_quadspot.batch.engine import run_batch
    from mi_quadspot.batch.job import load_job
    _, _, path = stage
    lines = ['# quadspot-dmx 1']
    for k in range(11):  # every 20 ms: the dimmer at 25.5 k, pan/tilt centred
        channels = np.zeros(8, dtype=np.uint8)
        channels[[0, 2]], channels[4], channels[5] = 128, round(25.5 * k), 255
        lines.append(f'{0.02 * k:.6f} 1 {bytes(channels).hex()}')
    (tmp_path / 'show.dmx').write_text('\n'.join(lines) + '\n')
    job_file = tmp_path / 'show.json'
    job_file.write_text(json.dumps({'scene': str(path), 'dmx': 'show.dmx', 'fps': 25, 'from': 0, 'to': 0.2,
                                    'spp': 4, 'resolution': [48, 36]}))
    job = load_job(job_file)
    assert [look.dmx_t for look in job.looks] == pytest.approx([0, 0.04, 0.08, 0.12, 0.16, 0.2])
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        result = run_batch(job, tmp_path / 'out', client, progress=False)
    assert result.exit_code == 0, result.manifest
    looks = result.manifest['looks']
    means = [float(np.mean(exr.read_exr(tmp_path / 'out' / entry['file'])[0])) for entry in looks]
    assert len(means) == 6 and means[0] == 0 and all(b > a for a, b in zip(means, means[1:])), means
    assert all(entry['render_kernel'] == looks[0]['render_kernel'] for entry in looks)
    # Only the first look rendered traces the render kernel; the others trace at most a few small
    # kernels of their own (a worker's first update of a kind), never the render.
    first = max(looks, key=lambda e: e['kernels_new'])
    later = [size for e in looks if e is not first for size in e['kernels_new_sizes']]
    assert max(later, default=0) < first['render_kernel_ops'] / 2, (later, first['render_kernel_ops'])
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / 'out' / 'show.mp4'))
    assert frames == 6
    assert (tmp_path / 'out' / 'contact.png').is_file()


def test08_lux_and_render_commands_take_the_dmx_state(stage, tmp_path, capsys):
    """``quadspot lux PLOT --dmx`` at dimmer 128 against 255: the grid scales by 128/255 (the GDTF's
    linear dimmer) at every lit point; ``quadspot mvr --dmx -o`` renders with the state in the EXR header;
    --at without --dmx, and --dmx on a Mitsuba XML scene, are one-line errors naming the option (exit 2)."""
    from mi_quadspot import exr
    _, _, path = stage
    peaks = []
    for dimmer in (255, 128):
        look = tmp_path / f'look{dimmer}.json'
        look.write_text(json.dumps({'1': [128, 0, 128, 0, dimmer, 255]}))
        out = tmp_path / f'lux{dimmer}.json'
        assert cli.main(['lux', str(path), '--dmx', str(look), '--grid', '0.5', '--region=-3,-3,3,3',
                         '--json', str(out), '-q']) == 0
        peaks.append(np.array(json.loads(out.read_text())['lux']))
    lit = peaks[0] > 1e-3 * peaks[0].max()
    assert lit.sum() > 20 and np.max(np.abs(peaks[1][lit] / peaks[0][lit] - 128 / 255)) < 1e-5
    image = tmp_path / 'cue.exr'
    assert cli.main(['mvr', str(path), '--dmx', str(tmp_path / 'look255.json'), '-o', str(image), '--spp', '1',
                     '--resolution', '16x12', '-q']) == 0
    _, header = exr.read_exr(image)
    assert header['dmx'].endswith('look255.json')
    assert cli.main(['mvr', str(path), '--list', '--at', '2']) == 2
    assert '--at' in capsys.readouterr().err
    xml_scene = tmp_path / 'scene.xml'
    xml_scene.write_text('<scene version="3.0.0"/>')
    assert cli.main(['lux', str(xml_scene), '--dmx', str(tmp_path / 'look255.json'), '--json']) == 2
    assert '--dmx' in capsys.readouterr().err


def test09_separate_quadspots_take_the_same_frame_as_the_rig(stage):
    """The plot loaded as one quadspot per beam (``DMXStage.load(rig=False)``: each with the gobo wheel) and
    as the rig, one DMX frame (dimmer, zoom, pan/tilt, colour, iris, the spot's Star gobo turning) set on
    both: the exact lux grids agree to float32 precision (the whole floor, and the spot's pool finely),
    each quadspot set through its own public keys (``<id>.intensity.value``, angles, ``to_world``,
    ``gobo_slot``, ``gobo_rotation``)."""
    from mi_quadspot.dmx.render import DMXStage
    s, _, _ = stage
    separate = DMXStage.load(s.plot, s.decoder.patch, rig=False, resolution=(8, 6), spp=1)
    assert s.rig and not separate.rig and separate.gobos
    frame = state(u1={1: 140, 3: 150, 5: 200, 6: 90, 20: 255, 21: 255, 22: 40, 23: 200, 24: 90, 25: 60},
                  u3={3: 80, 5: 20, 6: 200, 7: 150, 8: 40, 9: 255})
    grids, pools = [], []
    for binding in (s, separate):
        binding.apply(frame, 0.4)
        grids.append(floor_lux(binding, region=(-4, -4, 6, 4), spacing=0.5))
        pools.append(floor_lux(binding, region=(1.0, -1.0, 3.0, 1.0), spacing=0.05))
    assert grids[0].max() > 10 and pools[0].max() > 10
    assert np.max(np.abs(grids[1] - grids[0])) < 1e-4 * grids[0].max()
    assert np.max(np.abs(pools[1] - pools[0])) < 1e-4 * pools[0].max()


def test10_show_jobs_are_checked_before_anything_renders(stage, tmp_path):
    """A DMX show job: more frames than batch.job.MAX_LOOKS, ``looks`` beside ``dmx``, an XML scene, a negative
    fps and a missing file are each one JobError naming the field; the frames of a snapshot default to one."""
    from mi_quadspot.batch.job import MAX_LOOKS, JobError, parse_job
    _, _, path = stage
    (tmp_path / 'look.json').write_text(json.dumps({'1': [255]}))
    base = {'scene': str(path), 'dmx': 'look.json'}
    assert len(parse_job(base, base=tmp_path).looks) == 1
    for change, match in (({'to': MAX_LOOKS / 25 + 1}, 'split the show'), ({'to': 1e308}, 'split the show'),
                          ({'looks': [{'name': 'a'}]}, '"looks" cannot'), ({'scene': 'x.xml'}, 'MVR plot'),
                          ({'fps': -1}, '"fps"'), ({'dmx': 'none.dmx'}, 'none.dmx')):
        with pytest.raises(JobError, match=match):
            parse_job(dict(base, **change), base=tmp_path)


def _spot_alone(s, t, gobo, speed=0):
    """The spot (universe 3) alone at full, shutter open, Gobo1 at DMX ``gobo`` with Gobo1PosRotate ``speed``
    at time ``t``: its exact floor lux (everything else dark) and the frame's values."""
    v = s.apply(state(u1={1: 0, 3: 0}, u3={5: gobo, 6: speed, 8: 40, 9: 255}), t)
    return floor_lux(s, region=(1.0, -1.0, 3.0, 1.0), spacing=0.025), v


def _quadspot_lux(s, v, png):
    """The exact floor lux of one quadspot with the spot beam's frame values (profile, angles, intensity,
    to_world) and Mitsuba's own ``bitmap`` texture read from the PNG file ``png`` as its gobo."""
    from mi_quadspot import lux
    i = next(k for k, b in enumerate(s.plot.beams) if b.fixture == 'Spot 1')
    beam = s.plot.beams[i]
    spot = {'type': 'quadspot', 'profile': beam.profile,
            'intensity': {'type': 'rgb', 'value': v['intensity'][i].tolist()},
            'to_world': mi.ScalarTransform4f(v['to_world'][i].tolist()),
            'texture': {'type': 'bitmap', 'filename': str(png), 'filter_type': 'bilinear', 'wrap_mode': 'clamp'},
            **{key: float(v['render_angles'][key][i]) for key in beam.angles}}
    scene = mi.load_dict({'type': 'scene', 'spot': spot,
                          'floor': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(20)}})
    return lux.lux_grid(scene, lux.parse_plane('z=0'), (1.0, -1.0, 3.0, 1.0), 0.025).lux


def test11_the_gobo_wheel_projects_the_slot_image_turned_by_gobo_rotate(stage, tmp_path):
    """Gobo1 at DMX 10 and 20 (ChannelSets of slots 'Dots' and 'Star', read from the XML) and Gobo1PosRotate
    at 255 for 0.75 s (PhysicalTo 120 deg/s: 90 degrees): the rig's exact floor lux equals a quadspot's
    with Mitsuba's ``bitmap`` plugin reading the slot's PNG (written by Pillow in tests/dmx_files.py; the
    turned one turned here by np.rot90), and the open slot equals it without a gobo; the images differ, so a
    wrong slot, flip or turn fails (each against the other by more than 10% of the peak)."""
    from PIL import Image
    s, gdtfs, _ = stage
    root = xml(gdtfs, 'Test@Spot.gdtf')
    slot_of = {cs.get('Name'): int(cs.get('DMXFrom').split('/')[0]) for cs in root.iter('ChannelSet')
               if cs.get('WheelSlotIndex') and cs.get('Name') in ('Open', 'Dots', 'Star')}
    media = {sl.get('Name'): sl.get('MediaFileName') for sl in root.iter('Slot')}
    rotate_to = physical(gdtfs, 'Test@Spot.gdtf', 'Gobo1PosRotate')[1]
    open_lux, v = _spot_alone(s, 0.0, slot_of['Open'])
    assert v['gobo'][[b.fixture for b in s.plot.beams].index('Spot 1')] == -1
    files = {}
    for name, turn in (('Dots', 0), ('Star', 0), ('Star', 1)):
        pixels = np.asarray(Image.open(io.BytesIO(zipfile.ZipFile(io.BytesIO(gdtfs['Test@Spot.gdtf'])).read(
            f'wheels/{media[name]}.png'))))
        files[name, turn] = tmp_path / f'{name}{turn}.png'
        Image.fromarray(np.ascontiguousarray(np.rot90(pixels, -turn))).save(files[name, turn])
    got = {}
    for (name, turn), png in files.items():
        t = 90.0 / rotate_to * turn
        got[name, turn], v = _spot_alone(s, t, slot_of[name], 255 if turn else 0)
        expected = _quadspot_lux(s, v, png)
        peak = expected.max()
        assert peak > 1.0 and np.max(np.abs(got[name, turn] - expected)) < 1e-4 * peak, (name, turn)
        assert np.all(got[name, turn] <= open_lux * (1 + 1e-5) + 1e-6)
    for a in got:
        for b in got:
            if a != b:
                assert np.max(np.abs(got[a] - got[b])) > 0.1 * open_lux.max(), (a, b)


def test12_without_the_gobo_wheel_a_gobo_is_listed_not_rendered(stage):
    """A plot loaded without its gobo wheel (``load_stage`` and ``DMXStage(plot, scene)``, the rig, or one
    quadspot per beam) renders the spot open whatever its Gobo1 channel says (the lux grid of slot 'Star'
    equals the open one) and lists ``gobo`` under ``not_rendered`` (the loaded stage lists nothing)."""
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.stage import load_stage
    s, _, _ = stage
    for rig in (True, False):
        bare = DMXStage(s.plot, load_stage(s.plot, rig=rig, resolution=(8, 6), spp=1), s.decoder.patch)
        assert not bare.gobos and 'gobo' in bare.listing(state())['not_rendered']
        grids = [_spot_alone(bare, 0.0, gobo)[0] for gobo in (0, 20)]
        assert grids[0].max() > 1.0 and np.max(np.abs(grids[1] - grids[0])) < 1e-6 * grids[0].max()
    assert s.gobos and s.listing(state())['not_rendered'] == {}


def test13_a_real_plot_without_gobo_images_lists_nothing_as_not_rendered(variant_llvm):
    """basic_fixture.mvr (its LED PAR's GDTF has no wheel images, checked here with ``zipfile``): loaded by
    ``DMXStage.load`` its rig has no gobo wheel, its frames write no gobo keys, and nothing is listed as not
    rendered; the same plot bound by ``DMXStage(plot, scene)`` says the same."""
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.stage import load_stage, read_mvr
    from references import STAGE_DIR, shared_file
    path = shared_file(STAGE_DIR, 'basic_fixture.mvr')
    with zipfile.ZipFile(path) as mvr:
        for name in (n for n in mvr.namelist() if n.endswith('.gdtf')):
            assert not [n for n in zipfile.ZipFile(io.BytesIO(mvr.read(name))).namelist()
                        if n.startswith('wheels/')]
    plot = read_mvr(path, load_geometry=False)
    for stage in (DMXStage.load(plot, resolution=(8, 6), spp=1),
                  DMXStage(plot, load_stage(plot, resolution=(8, 6), spp=1))):
        frame = {1: bytes([255] * 512)}
        assert 'rig.gobo_slot' not in stage.params and 'rig.gobo_slot' not in stage.rig_values(stage.values(frame))
        assert stage.listing(frame)['not_rendered'] == {}


def test14_a_batch_show_worker_sets_the_gobo_slot_and_rotation(stage, tmp_path):
    """A show job's worker (``batch.worker``: the plot loaded by ``DMXStage.load``, each frame's keys through
    the looks' layout) at a frame with the spot's Gobo1 on 'Star' turning at 120 deg/s: its rig's
    ``gobo_slot`` and ``gobo_rotation`` are the frame's (``DMXStage.values``), and its exact floor lux equals
    the module's stage applying the same state at the same time."""
    from mi_quadspot.batch import worker
    from mi_quadspot.batch.job import load_job
    s, _, path = stage
    frame = state(u1={1: 0, 3: 0}, u3={5: 20, 6: 255, 8: 40, 9: 255})
    lines = ['# quadspot-dmx 1'] + [f'0.000000 {u} {data.hex()}' for u, data in frame.items()]
    (tmp_path / 'show.dmx').write_text('\n'.join(lines) + '\n')
    job_file = tmp_path / 'show.json'
    job_file.write_text(json.dumps({'scene': str(path), 'dmx': 'show.dmx', 'fps': 4, 'from': 0, 'to': 0.5,
                                    'spp': 1, 'resolution': [8, 6]}))
    job = load_job(job_file)
    loaded = worker._scene(job.settings(), job.key(), None)
    t = job.looks[-1].dmx_t
    assert t == pytest.approx(0.5)
    loaded.apply(loaded.dmx_values(t))
    expected = s.values(frame, t)
    assert np.array(loaded.params['rig.gobo_slot']).tolist() == expected['gobo'].tolist()
    assert max(expected['gobo']) >= 0
    assert np.allclose(np.array(loaded.params['rig.gobo_rotation']), expected['gobo_rotation'], atol=1e-4)
    s.apply(frame, t)
    from mi_quadspot import lux
    grids = [lux.lux_grid(scene, lux.parse_plane('z=0'), (1.0, -1.0, 3.0, 1.0), 0.05).lux
             for scene in (loaded.scene, s.scene)]
    assert grids[1].max() > 1.0 and np.max(np.abs(grids[0] - grids[1])) < 1e-5 * grids[1].max()
