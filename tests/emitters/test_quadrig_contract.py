"""The rig keeps the quadspot's contract: a clean error naming the fixture, or a finite image; a refused update changes nothing.

References: the quadspot's own rules (docs/contract.md: values finite in float32, a cone float32
can resolve, an axis intensity and a flux within float32's largest value, a finite non-negative
sampling_weight); linearity of light (an image scales with the one fixture that lights it); the
rig's traverse values read back after a refused update.
"""

import numpy as np
import pytest

from mi_quadspot.profiles import ProfileError


def _scene(mi, rows, **rig):
    from mi_quadspot.emitters.quadrig import rig_dict
    import mi_quadspot
    scene = mi.load_dict({
        'type': 'scene', 'integrator': {'type': 'path'}, 'rig': dict(rig_dict(rows, rig_id='rig'), **rig),
        'floor': {'type': 'rectangle'},
        'sensor': {'type': 'perspective', 'film': {'type': 'hdrfilm', 'width': 8, 'height': 8, 'pixel_format': 'rgb'},
                   'to_world': mi.ScalarTransform4f().look_at([0, 0, 5], [0, 0, 0], [0, 1, 0])}})
    mi_quadspot.attach_scene(scene)
    return scene


def _rows(**a):
    return [dict(dict(name='a', position=[0, 0, 3], direction=[0, 0, -1], field_angle=30.0, intensity=1.0), **a),
            dict(name='b', position=[1, 0, 3], direction=[0, 0, -1], field_angle=30.0, intensity=5.0)]


def test_a_fixture_near_float32s_largest_intensity_renders_scaled_not_black(variant_llvm):
    """2e38 W/sr is a valid quadspot intensity; in a rig it rendered black (its channels' sum
    overflowed float32 in the selection). Light is linear: with fixture a far brighter than b,
    the image at 2e38 is the image at 1e30 times 2e8."""
    import mitsuba as mi
    low = np.array(mi.render(_scene(mi, _rows(intensity=1e30)), spp=16), dtype=np.float64)
    high = np.array(mi.render(_scene(mi, _rows(intensity=2e38)), spp=16), dtype=np.float64)
    assert np.all(np.isfinite(high)) and np.all(high >= 0)
    assert low.mean() > 0
    ratio = high.mean() / low.mean()
    assert abs(ratio / 2e8 - 1) < 1e-3, ratio


@pytest.mark.parametrize('key, value, words', [
    ('rig.power', 1e37, ["fixture 'a'", 'axis intensity', 'beyond single precision']),
    ('rig.field_angle', 1e-30, ["fixture 'a'", 'single precision cannot render it']),
    ('rig.intensity', np.inf, ["fixture 'a'", 'intensity']),
])
def test_updates_beyond_float32_are_refused_naming_the_fixture_and_change_nothing(variant_llvm, key, value, words):
    """params.update() of a rig applies the quadspot's float32 checks (a power of 1e37 on a 2 degree
    beam, a field angle of 1e-30) by fixture name; the refused values are rolled back."""
    import mitsuba as mi
    rows = _rows(field_angle=2.0, intensity=None, power=10.0) if key == 'rig.power' else _rows()
    rows[0] = {k: v for k, v in rows[0].items() if v is not None}
    scene = _scene(mi, rows)
    params = mi.traverse(scene)
    before = np.array(params[key], dtype=np.float64).copy()
    changed = before.copy()
    if changed.ndim == 1:
        changed[0] = value
    else:
        changed[:, 0] = value
    params[key] = type(params[key])(changed.astype(np.float32))
    with pytest.raises(ProfileError) as error:
        params.update()
    assert all(w in str(error.value) for w in words), error.value
    assert np.array_equal(np.array(mi.traverse(scene)[key], dtype=np.float64), before)
    assert np.all(np.isfinite(np.array(mi.render(scene, spp=1))))


def test_a_singular_fixture_transform_is_refused_and_the_old_one_stays(variant_llvm):
    """A fixture to_world with a singular 3x3 part was a bare LinAlgError and the refused matrix
    stayed; now a ProfileError naming the fixture, and the rig keeps its transforms."""
    import mitsuba as mi
    scene = _scene(mi, _rows())
    params = mi.traverse(scene)
    before = np.array(params['rig.to_world'].matrix, dtype=np.float64).copy()
    singular = before.copy()
    singular[:3, :3, 1] = 0.0
    params['rig.to_world'] = mi.AffineTransform4f(mi.Matrix4f(singular.astype(np.float32)))
    with pytest.raises(ProfileError, match=r"fixture 'b': to_world = .* singular"):
        params.update()
    assert np.array_equal(np.array(mi.traverse(scene)['rig.to_world'].matrix, dtype=np.float64), before)


@pytest.mark.parametrize('weight', [float('inf'), float('nan'), -1.0])
def test_sampling_weight_must_be_finite_and_non_negative(variant_llvm, weight):
    """An infinite sampling_weight rendered black, NaN failed inside Mitsuba naming no emitter."""
    import mitsuba as mi
    with pytest.raises(Exception) as error:
        _scene(mi, _rows(), sampling_weight=weight)
    assert f'sampling_weight = {weight}' in str(error.value) and "quadrig 'rig'" in str(error.value), error.value


def test_a_rig_whose_total_flux_overflows_float32_is_refused(variant_llvm):
    """Each fixture within float32, their sum not: every emitted ray of the rig carries the total."""
    import mitsuba as mi
    rows = [dict(name=f'f{k}', position=[k, 0, 3], direction=[0, 0, -1], field_angle=170.0, intensity=1e38)
            for k in range(3)]
    with pytest.raises(Exception, match=r"quadrig 'rig': its fixtures emit .* W in all, beyond single precision"):
        _scene(mi, rows)


def test_the_polarized_variants_get_a_clear_error(variant_llvm):
    """quadrig in llvm_ad_mono_polarized failed with an internal Dr.Jit TypeError."""
    import mitsuba as mi
    if 'llvm_ad_mono_polarized' not in mi.variants():
        pytest.skip('no llvm_ad_mono_polarized in this build')
    from mi_quadspot.emitters.quadrig import rig_dict
    mi.set_variant('llvm_ad_mono_polarized')
    try:
        with pytest.raises(Exception, match='without polarization.*use separate quadspot emitters'):
            mi.load_dict({'type': 'scene', 'rig': rig_dict(_rows())})
    finally:
        mi.set_variant('llvm_ad_rgb')


def test_a_singular_quadspot_transform_is_refused_too(variant_llvm):
    """The same rule for a standalone quadspot (the one home of the to_world check)."""
    import mitsuba as mi
    with pytest.raises(Exception, match=r'to_world = .* singular'):
        mi.load_dict({'type': 'scene', 'l': {'type': 'quadspot', 'field_angle': 20.0,
                                             'to_world': mi.ScalarTransform4f().scale([1, 0, 1])}})
