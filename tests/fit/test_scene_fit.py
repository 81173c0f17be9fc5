"""Fitting scenes by differentiable rendering (mi_quadspot.fit): recovery of known parameters, bounds, targets.

References: targets rendered at known parameters.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from support_fit import SCENE_XML
from support_quadrig import ortho_scene, separated_fixtures


RES = 48


TRUE = dict(field_angle=30.0, intensity=5.0, origin=[0.3, 0.2, 2.5], target=[-0.2, 0.1, 0.0])


def lookat(origin, target):
    return mi.ScalarTransform4f().look_at(origin=origin, target=target, up=[0, 1, 0])


def plane_scene(profile, field_angle, intensity, aim_target, spp, res=RES):
    """A diffuse plane seen from above, lit by a quadspot ``light`` from TRUE['origin'] toward ``aim_target``."""
    return mi.load_dict({
        'type': 'scene',
        'integrator': {'type': 'prb', 'max_depth': 2},
        'sensor': {'type': 'perspective', 'fov': 60, 'to_world': lookat([0, 0, 4], [0, 0, 0]),
                   'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'}},
                   'sampler': {'type': 'independent', 'sample_count': spp}},
        'plane': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(3), 'bsdf': {'type': 'diffuse'}},
        'light': {'type': 'quadspot', 'profile': profile, 'field_angle': field_angle,
                  'intensity': {'type': 'rgb', 'value': intensity},
                  'to_world': lookat(TRUE['origin'], aim_target)},
    })


def angle_between(a, b):
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return math.degrees(2 * math.atan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


@pytest.mark.parametrize('profile', ['soft', 'hard'])
def test_recovery(variant_llvm, profile):
    """From 15 degrees off, the fit recovers field angle (0.1 deg), intensity (1%) and aim (0.2 deg).

    Reference: the target's known parameters (rendered at 256 spp, another seed).
    """
    from mi_quadspot import fit_scene
    target = np.array(mi.render(plane_scene(profile, TRUE['field_angle'], TRUE['intensity'],
                                            TRUE['target'], 256), seed=99))
    start_aim = [0.1, -0.2, 0.0]
    scene = plane_scene(profile, TRUE['field_angle'] + 15, 3.5, start_aim, 8)
    result = fit_scene(scene, target, ['light.field_angle', 'light.intensity.value', 'light.to_world.rotation'],
                       iterations=150, spp=8)
    values = result.values
    true_direction = np.subtract(TRUE['target'], TRUE['origin'])
    angle_err = abs(values['light.field_angle'] - TRUE['field_angle'])
    intensity_err = max(abs(v / TRUE['intensity'] - 1) for v in values['light.intensity.value'])
    aim_err = angle_between(values['light.to_world.rotation']['direction'], true_direction)
    start_aim_err = angle_between(np.subtract(start_aim, TRUE['origin']), true_direction)
    assert angle_err < 0.1 and intensity_err < 0.01 and aim_err < 0.2, (
        f'{profile}: field angle {values["light.field_angle"]:.4f} (true {TRUE["field_angle"]}), '
        f'intensity {values["light.intensity.value"]} (true {TRUE["intensity"]}), aim off by '
        f'{aim_err:.3f} deg (started {start_aim_err:.2f} off)')
    assert np.isfinite(result.loss_history).all() and result.loss < 0.05 * result.loss_history[0], (
        result.loss_history[0], result.loss)
    assert result.image.shape == target.shape


def test_fit_compiles_the_render_once(variant_llvm):
    """During a fit, every iteration reruns the first one's render kernels (Dr.Jit kernel history).

    Reference: Dr.Jit's own record of each kernel launch (hash, ``cache_hit``):
    a kernel as wide as the film with a new hash is a recompiled render.
    """
    from mi_quadspot import fit_scene
    res = 32
    target = np.array(mi.render(plane_scene('soft', 30.0, 5.0, TRUE['target'], 16, res), seed=5))
    scene = plane_scene('soft', 40.0, 3.0, [0.1, -0.2, 0.0], 4, res)
    compiled = []

    def record(iteration, loss, values):
        compiled.append({(e['hash'], e['cache_hit']) for e in dr.kernel_history([dr.KernelType.JIT])
                         if e['size'] >= res * res})

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()  # clears it
        fit_scene(scene, target, ['light.field_angle', 'light.intensity.value', 'light.to_world.rotation'],
                  iterations=8, spp=4, callback=record)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    first = {h for h, _ in compiled[0]}
    assert len(compiled) == 8 and first, compiled
    for i, kernels in enumerate(compiled[1:], 1):
        assert all(hit and h in first for h, hit in kernels), (
            f'iteration {i} ran render-sized kernels {kernels}, not the first iteration\'s {first}')


def test_to_world_variables(variant_llvm):
    """``to_world`` as a rotation vector and translation matches Mitsuba's own rotate/translate.

    Reference: ``mi.ScalarTransform4f().rotate(axis, angle)`` about the light's position.
    """
    from mi_quadspot.fit import ROTATION_UNIT, _Parameter
    scene = plane_scene('soft', 30.0, 5.0, TRUE['target'], 1, 8)
    params = mi.traverse(scene)
    part = _Parameter(scene, params, 'light.to_world')
    w = np.array([10.0, -20.0, 30.0])  # degrees
    shift = np.array([0.1, -0.05, 0.2])
    got = part.scene_value(mi.Float(np.concatenate([w / ROTATION_UNIT, shift / part.length])))
    T0 = lookat(TRUE['origin'], TRUE['target'])
    p = np.array(TRUE['origin'])
    angle = float(np.linalg.norm(w))
    expected = (mi.ScalarTransform4f().translate((p + shift).tolist())
                @ mi.ScalarTransform4f().rotate(axis=(w / angle).tolist(), angle=angle)
                @ mi.ScalarTransform4f().translate((-p).tolist()) @ T0)
    err = np.abs(np.array(got.matrix).reshape(4, 4) - np.array(expected.matrix)).max()
    assert err < 1e-5, f'rotation {w} deg, shift {shift}: matrices differ by {err}'


def test_steps_stay_valid(variant_llvm):
    """A fit pulled toward invalid angles never produces one: every iterate passes check_parameters, no NaN.

    A ``linear`` light is fitted to a target lit by a much narrower ``soft``
    one, which pulls the field angle below the beam angle; reference: the
    emitter's own validation (profiles.check_parameters) on every iterate.
    """
    from mi_quadspot import fit_scene, profiles
    target = np.array(mi.render(plane_scene('soft', 6.0, 40.0, TRUE['target'], 16, 32), seed=5))
    scene = mi.load_dict({
        'type': 'scene', 'integrator': {'type': 'prb', 'max_depth': 2},
        'sensor': {'type': 'perspective', 'fov': 60, 'to_world': lookat([0, 0, 4], [0, 0, 0]),
                   'film': {'type': 'hdrfilm', 'width': 32, 'height': 32, 'rfilter': {'type': 'box'}},
                   'sampler': {'type': 'independent', 'sample_count': 4}},
        'plane': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(3), 'bsdf': {'type': 'diffuse'}},
        'light': {'type': 'quadspot', 'profile': 'linear', 'beam_angle': 30.0, 'field_angle': 34.0,
                  'intensity': {'type': 'rgb', 'value': 5.0}, 'to_world': lookat(TRUE['origin'], TRUE['target'])},
    })
    seen = []
    result = fit_scene(scene, target, ['light.beam_angle', 'light.field_angle'], iterations=60, spp=4, lr=0.3,
                       callback=lambda i, loss, values: seen.append((loss, values)) and False)
    assert len(seen) == 60
    ratio = max(v['light.field_angle'] / v['light.beam_angle'] for _, v in seen)
    assert ratio > 1.79, f'the fit never pressed against the limit field <= 1.8 beam (largest ratio {ratio})'
    for loss, values in seen:
        beam, field = values['light.beam_angle'], values['light.field_angle']
        assert math.isfinite(loss) and math.isfinite(beam) and math.isfinite(field), (loss, values)
        profiles.check_parameters('linear', beam_angle=beam, field_angle=field)  # raises if invalid
    assert np.isfinite(result.image).all()
    assert result.loss < result.loss_history[0], (result.loss_history[0], result.loss)


def test_fit_scene_errors(variant_llvm):
    """An unknown parameter or a target of the wrong size is a clear error."""
    from mi_quadspot import fit_scene
    scene = plane_scene('soft', 30.0, 5.0, TRUE['target'], 1, 16)
    target = np.zeros((16, 16, 3), dtype=np.float32) + 0.1
    with pytest.raises(KeyError, match='light.feild_angle'):
        fit_scene(scene, target, ['light.feild_angle'], iterations=1)
    with pytest.raises(ValueError, match='target is 8x8 pixels, the film 16x16'):
        fit_scene(scene, target[:8, :8], ['light.field_angle'], iterations=1)


def srgb_decode(code, top=255):
    """IEC 61966-2-1: linear value of an sRGB code, written from the standard."""
    c = np.asarray(code, dtype=np.float64) / top
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def srgb_encode8(linear):
    """IEC 61966-2-1 encoding to 8 bits, written from the standard."""
    c = np.clip(linear, 0, 1)
    return np.round(255 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055))


def test_png_target_is_read_as_linear_values(variant_llvm, tmp_path):
    """Reference: the sRGB standard: a PNG holds sRGB codes 0-255; the target is their linear
    value, i.e. the EXR's pixels encoded and decoded by IEC 61966-2-1 (within float32),
    never the codes themselves (read as 0-255 before)."""
    from mi_quadspot import exr
    from mi_quadspot.fit import read_target
    (tmp_path / 'target.xml').write_text(SCENE_XML.replace('$field', '30'))
    linear = np.array(mi.render(mi.load_file(str(tmp_path / 'target.xml')), seed=7, spp=16))
    exr.write_png_preview(tmp_path / 'target.png', linear)
    got = read_target(tmp_path / 'target.png')
    expected = srgb_decode(srgb_encode8(linear[..., :3]))
    assert got.shape == expected.shape, (got.shape, expected.shape)
    assert np.max(np.abs(got - expected)) < 1e-5, np.max(np.abs(got - expected))
    assert 0.01 < float(got.max()) <= 1.0, got.max()


def test_clipped_png_target_is_refused(variant_llvm, tmp_path):
    """Reference: an 8-bit image cannot hold values above 1: a target where 25% of the values
    are 255 (clipped) would be fitted as if they were 1.0, so it is refused, naming the file."""
    from mi_quadspot.fit import read_target
    codes = np.full((8, 8, 3), 100, dtype=np.uint8)
    codes[:4, :4] = 255
    path = tmp_path / 'clipped.png'
    mi.Bitmap(codes, pixel_format=mi.Bitmap.PixelFormat.RGB).write(str(path))
    with pytest.raises(ValueError, match='clipped') as info:
        read_target(path)
    assert str(path) in str(info.value) and '25.0%' in str(info.value), info.value


def test_param_that_is_not_fittable_lists_the_fittable_ones(variant_llvm):
    """Reference: Mitsuba's traverse of this scene has ``sensor.near_clip`` (a sensor with an
    id); it is a parameter, just not one a fit changes: the message says so and lists the
    emitter parameters that can be fitted."""
    from mi_quadspot import fit_scene
    from mi_quadspot.fit import fittable_parameters
    scene = mi.load_string(SCENE_XML.replace('$field', '30').replace(
        '<sensor type="perspective">', '<sensor type="perspective" id="sensor">'))
    assert 'sensor.near_clip' in mi.traverse(scene).keys()
    target = np.zeros((32, 32, 3), dtype=np.float32)
    with pytest.raises(KeyError, match='is a parameter of this scene, but not one a fit can change') as info:
        fit_scene(scene, target, ['sensor.near_clip'], iterations=1)
    message = str(info.value)
    for name in ('light.field_angle', 'light.intensity.value', 'light.to_world.rotation'):
        assert name in message and name in fittable_parameters(scene), (name, message)
    assert 'sensor.near_clip' not in fittable_parameters(scene)
    with pytest.raises(KeyError, match='is not a parameter of this scene'):
        fit_scene(scene, target, ['sensor.nope'], iterations=1)


def test_fit_aim_and_field_angle_of_eight_fixtures(variant_llvm):
    """fit_scene recovers the aim and the field angle of 8 fixtures at once from one synthetic target, each within 0.25 degree.

    Reference: the parameters that rendered the target.
    """
    from mi_quadspot import fit_scene
    from mi_quadspot.emitters.quadrig import rig_dict
    res = 64
    truth = separated_fixtures(8, field=24.0)
    target_scene = mi.load_dict(ortho_scene(rig_dict(truth), 'prb', res, 64))
    target = np.array(mi.render(target_scene, seed=0))
    rng = np.random.default_rng(7)
    start = []
    for row in truth:
        moved = dict(row)
        moved['field_angle'] = row['field_angle'] + float(rng.uniform(-3, 3))
        moved['target'] = (np.array(row['target']) + np.append(rng.uniform(-0.06, 0.06, 2), 0)).tolist()
        start.append(moved)
    scene = mi.load_dict(ortho_scene(rig_dict(start), 'prb', res, 8))
    result = fit_scene(scene, target, ['rig.field_angle', 'rig.to_world.rotation'], iterations=80, spp=8, lr=0.05)
    fitted = np.array(result.values['rig.field_angle'])
    directions = np.array(result.values['rig.to_world.rotation']['direction'])
    want = np.array([r['field_angle'] for r in truth])
    aim_error = []
    for d, row in zip(directions, truth):
        axis = np.array(row['target']) - np.array(row['position'])
        axis /= np.linalg.norm(axis)
        aim_error.append(math.degrees(math.acos(min(1.0, float(d @ axis)))))
    assert np.all(np.abs(fitted - want) < 0.25), f'field angles {fitted} against {want}'
    assert np.all(np.array(aim_error) < 0.25), f'aim errors {aim_error} degrees'
