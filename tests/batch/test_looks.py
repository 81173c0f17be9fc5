"""Looks and fixture attributes (mi_quadspot.batch.looks): dimmer, zoom, pan/tilt, colour temperature, fades.

References: the values of scenes/stage.xml as written in the file (intensities, fixture
presets); the OpenEXR package read directly; Dr.Jit's kernel history; the operating system's
process table.
Also rotations worked out by hand (pan 90 degrees turns the beam onto the light's local +x)
and the Planckian locus approximation of Kim et al. (2002) with the sRGB primaries of IEC 61966-2-1.
"""

import numpy as np
import pytest

from mi_quadspot.batch import job as jobs, looks
from references import ROOT
from support_batch import SIZE, STAGE, STAGE_INTENSITY, make_job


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


def test_a_gobo_slot_is_set_in_whole_numbers_and_switches_halfway_through_a_fade():
    """A rig's ``gobo_slot`` (an Int32 per fixture, kind ``index``): a look sets whole numbers, 0.5 is a
    LookError naming the key; a fade holds the first look's slots before its middle and the second's after
    (a wheel turns from slot to slot, it does not blend them)."""
    keys = {'rig.gobo_slot': looks.KeyInfo('index', 'Int', np.full(3, -1.0))}
    description = looks.SceneDescription(keys, {})
    a = looks.resolve({'rig.gobo_slot': [0, 1, -1]}, description)
    b = looks.resolve({'rig.gobo_slot': 2}, description)
    assert a['rig.gobo_slot'].tolist() == [0, 1, -1] and b['rig.gobo_slot'].tolist() == [2, 2, 2]
    with pytest.raises(looks.LookError, match=r"'rig\.gobo_slot' = 0\.5: expected whole numbers"):
        looks.resolve({'rig.gobo_slot': 0.5}, description)
    assert looks.interpolate(a, b, 0.25, description)['rig.gobo_slot'].tolist() == [0, 1, -1]
    assert looks.interpolate(a, b, 0.75, description)['rig.gobo_slot'].tolist() == [2, 2, 2]
