"""The emitter's contract (docs/contract.md): either a clean error naming the parameter, or a finite, non-negative result.

References: the issue's rule (an error names the parameter, its value and what
is allowed; a refused update leaves the emitter as it was); float32's largest
number (what Mitsuba renders in); Mitsuba's ``spot`` for the spots the README
says every ``quadspot linear`` covers (a hard edge, a cone past 90 degrees).
Property-based: Hypothesis over emitter parameters and updates.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st


def write_ies(path, peak=1000.0):
    """A rotationally symmetric IES LM-63 file: candela peak, peak/2, 0 at 0, 10, 20 degrees."""
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 10\n'
                    f'0 10 20\n0\n{peak!r} {peak / 2!r} 0\n')
    return path


def load(**params):
    return mi.load_dict({'type': 'quadspot', **params})


def load_error(**params):
    """The message of the error loading ``params`` raises (the test fails if it loads)."""
    with pytest.raises(Exception) as info:
        load(**params)
    return str(info.value)


def ray_weights(emitter, n=64):
    """sample_ray weights (float64, every channel) for n stratified direction samples, and sample_direction weights toward n points."""
    u = (np.arange(n) + 0.5) / n
    _, w_ray = emitter.sample_ray(0.3, 0.5, mi.Point2f(u, u[::-1]), [0.5, 0.5])
    it = dr.zeros(mi.SurfaceInteraction3f, n)
    angle = np.linspace(0.0, np.pi, n)
    it.p = mi.Point3f(np.sin(angle) * 2.0, 0.0 * angle, np.cos(angle) * 2.0)
    _, w_dir = emitter.sample_direction(it, [0.5, 0.5])
    return np.concatenate([np.array(w_ray, dtype=np.float64).ravel(),
                           np.array(w_dir, dtype=np.float64).ravel()])


def test_non_numeric_string_names_the_parameter(variant_llvm):
    """``beam_angle = 'abc'`` names the parameter, not ``could not convert string to float``."""
    for name in ('beam_angle', 'field_angle', 'power'):
        params = {'profile': 'soft', 'field_angle': 30.0}
        params[name] = 'abc'
        if name == 'beam_angle':
            params = {'profile': 'linear', 'beam_angle': 'abc', 'field_angle': 30.0}
        message = load_error(**params)
        assert f"{name} = 'abc' is not a number" in message, message


def test_empty_filename_says_it_is_empty(variant_llvm):
    message = load_error(profile='measured', filename='')
    assert "filename = '' is empty" in message and 'directory' not in message, message


def test_texture_on_measured_is_not_told_to_set_cutoff_angle(variant_llvm, tmp_path):
    """measured has no cutoff_angle: the message says where its outer cone comes from."""
    path = write_ies(tmp_path / 'spot.ies')
    texture = {'type': 'checkerboard'}
    emitter = load(profile='measured', filename=str(path), texture=texture)  # table ends at 20 degrees
    assert np.all(np.isfinite(ray_weights(emitter)))
    wide = tmp_path / 'wide.ies'
    wide.write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1 3 1 1 2 0 0 0\n1 1 10\n'
                    '0 45 90\n0\n100 50 10\n')
    message = load_error(profile='measured', filename=str(wide), texture=texture)
    assert 'texture' in message and 'set cutoff_angle' not in message and 'measured' in message, message


@pytest.mark.parametrize('params, words', [
    (dict(profile='soft', field_angle=30.0, intensity=1e39), ['intensity', '1e+39', '3.403e+38']),
    (dict(profile='soft', field_angle=30.0, intensity={'type': 'rgb', 'value': [1.0, 1e39, 1.0]}),
     ['intensity', '1e+39']),
    (dict(profile='soft', field_angle=30.0, power=1e39), ['power', '1e+39', '3.403e+38']),
    (dict(profile='soft', field_angle=30.0, power=float('inf')), ['power', 'inf']),
    # finite in float32 alone, but the axis intensity power / flux is not: a narrow beam of 3e38 W
    (dict(profile='hard', field_angle=1.0, power=3e38), ['power', 'W/sr', 'single precision']),
    (dict(profile='warn', exponent=1e39), ['exponent', '1e+39', 'single precision']),
    (dict(profile='soft', field_angle=1e-30), ['field_angle', '1e-30', 'single precision']),
    (dict(profile='soft', field_angle=30.0, sampling_weight=-1.0), ['sampling_weight', '-1']),
])
def test_values_finite_in_float64_but_not_float32_are_errors(variant_llvm, params, words):
    """The fuzz campaign's silent-Inf inputs: each refused, naming the parameter, its value and the range."""
    message = load_error(**params)
    for word in words:
        assert word in message, (params, word, message)


@pytest.mark.parametrize('peak, efficacy, words', [
    (1e45, 683.0, ['1e+45', 'efficacy = 683', 'single precision']),
    (1000.0, 1e-300, ['efficacy = 1e-300', 'single precision']),
])
def test_measured_scale_beyond_float32_is_an_error(variant_llvm, tmp_path, peak, efficacy, words):
    """A candela table or efficacy that makes intensity_scale overflow float32 is refused, naming both."""
    path = write_ies(tmp_path / 'huge.ies', peak=peak)
    message = load_error(profile='measured', filename=str(path), efficacy=efficacy)
    for word in words:
        assert word in message, (word, message)


def test_measured_intensity_multiplier_beyond_float32_is_an_error(variant_llvm, tmp_path):
    """A table fine alone times an intensity that reaches 1e45 W/sr is refused."""
    path = write_ies(tmp_path / 'big.ies', peak=1e36)  # 1.5e33 W/sr at efficacy 683
    assert np.all(np.isfinite(ray_weights(load(profile='measured', filename=str(path)))))
    message = load_error(profile='measured', filename=str(path), intensity=1e12)
    assert 'intensity' in message and 'single precision' in message, message


@pytest.mark.parametrize('variant', ['llvm_ad_rgb', 'scalar_rgb'], indirect=True)
@pytest.mark.parametrize('cutoff, beam_width', [(20.0, 20.0), (95.0, 70.0), (150.0, 150.0), (180.0, 120.0)])
def test_hard_edged_and_wide_spots_are_linear_quadspots(variant, cutoff, beam_width):
    """beam = c + b, field = 1.8 c + 0.2 b loads at b = c and past 0.9 c + 0.1 b = 90; its values are spot's and its rays weigh spot's flux."""
    spot = mi.load_dict({'type': 'spot', 'cutoff_angle': cutoff, 'beam_width': beam_width})
    quad = load(profile='linear', beam_angle=cutoff + beam_width, field_angle=1.8 * cutoff + 0.2 * beam_width)
    theta = np.radians(np.linspace(0.0, min(cutoff * 1.2, 179.5), 41) + 0.37)  # off the edges
    for t in theta:
        it = dr.zeros(mi.SurfaceInteraction3f) if dr.is_jit_v(mi.Float) else mi.SurfaceInteraction3f()
        it.p = [2 * math.sin(t), 0.0, 2 * math.cos(t)]
        w_s = np.array(spot.sample_direction(it, [0.5, 0.5])[1], dtype=np.float64).ravel()
        w_q = np.array(quad.sample_direction(it, [0.5, 0.5])[1], dtype=np.float64).ravel()
        assert np.all(np.abs(w_q - w_s) < 1e-4 * 0.25 + 1e-3 * np.abs(w_s)), (cutoff, beam_width, t, w_q, w_s)
    # Spot's flux: 2 pi int falloff sin dtheta, stratified in cos theta over its cone (float64).
    n = 200000
    cos_c = math.cos(math.radians(cutoff))
    z = 1 - (np.arange(n) + 0.5) / n * (1 - cos_c)
    ang = np.degrees(np.arccos(z))
    falloff = np.where(ang <= beam_width, 1.0, (cutoff - ang) / max(cutoff - beam_width, 1e-300))
    flux = 2 * math.pi * (1 - cos_c) * np.clip(falloff, 0, 1).mean()
    _, w = quad.sample_ray(0.3, 0.5, [0.3, 0.6], [0.5, 0.5])
    got = np.array(w, dtype=np.float64).ravel()
    assert np.all(np.abs(got / flux - 1) < 1e-4), (cutoff, beam_width, got, flux)


EXTREME = st.sampled_from([0.0, -1.0, -0.0, 1e-300, 1e-45, 1e-30, 1e-7, 1e38, 3.5e38, 1e39, 1e300,
                           math.inf, -math.inf, math.nan, 179.999, 180.0, 180.001, 360.0])


ANGLE = st.one_of(st.floats(1.0, 90.0), st.floats(1.0, 90.0), st.floats(0.01, 200.0), EXTREME)


POSITIVE = st.one_of(st.floats(1e-3, 1e4), EXTREME)


PARAMETERS = st.fixed_dictionaries(
    {'profile': st.sampled_from(['soft', 'hard', 'warn', 'linear', 'smoothstep', 'dual'])},
    optional={'beam_angle': ANGLE, 'field_angle': ANGLE, 'cutoff_angle': ANGLE, 'exponent': POSITIVE,
              'intensity': POSITIVE, 'power': POSITIVE, 'sampling_weight': POSITIVE})


@st.composite
def well_formed(draw):
    """Parameters of the right shape for their profile (the angles it takes), values still extreme at times."""
    profile = draw(st.sampled_from(['soft', 'hard', 'warn', 'linear', 'smoothstep', 'dual']))
    if profile in ('linear', 'smoothstep', 'dual'):
        beam = draw(ANGLE)
        params = {'beam_angle': beam, 'field_angle': draw(st.one_of(
            st.floats(1.0, 2.0).map(lambda r: r * beam if math.isfinite(beam) else beam), ANGLE))}
    else:
        name = draw(st.sampled_from(['beam_angle', 'field_angle'] + (['exponent'] if profile == 'warn' else [])))
        params = {name: draw(POSITIVE if name == 'exponent' else ANGLE)}
    if draw(st.booleans()):
        params['cutoff_angle'] = draw(ANGLE)
    emission = draw(st.sampled_from([None, 'intensity', 'power']))
    if emission:
        params[emission] = draw(POSITIVE)
    return {'profile': profile, **params}


def check_contract(params):
    """Load ``params``: a clean error naming one of them, or finite non-negative weights. Returns the emitter or None."""
    try:
        emitter = load(**params)
    except Exception as error:  # the loader wraps the plugin's error in a RuntimeError
        message = str(error)
        assert 'ProfileError' in message or 'MeasuredError' in message, (params, message)
        assert any(name in message for name in params), (params, message)
        return None
    weights = ray_weights(emitter)
    assert np.all(np.isfinite(weights) & (weights >= 0)), (params, weights)
    event('loaded')
    return emitter


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(params=st.one_of(well_formed(), well_formed(), PARAMETERS))
def test_loading_any_parameters_keeps_the_contract(variant_llvm, params):
    check_contract(params)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(profile=st.sampled_from(['soft', 'hard', 'warn', 'linear', 'dual']),
       key=st.sampled_from(['beam_angle', 'field_angle', 'power', 'intensity.value', 'sampling_weight']),
       value=st.one_of(st.floats(allow_nan=True, allow_infinity=True), EXTREME))
def test_any_update_keeps_the_contract_or_changes_nothing(variant_llvm, profile, key, value):
    """An update either renders finite, non-negative weights or is refused leaving traverse and weights exactly as before."""
    from mi_quadspot import ProfileError
    params = {'profile': profile, 'beam_angle': 30.0, 'field_angle': 40.0}
    if profile in ('soft', 'hard', 'warn'):
        del params['beam_angle']
    if key == 'power':
        params['power'] = 10.0
    emitter = load(**params)
    traversed = mi.traverse(emitter)
    if key not in traversed:
        key = 'field_angle'
    before = {k: np.array(traversed[k], dtype=np.float64).ravel().tolist() for k in traversed.keys()
              if k != 'to_world'}
    weights_before = ray_weights(emitter)
    traversed[key] = value
    try:
        traversed.update()
    except ProfileError as error:
        assert key.split('.')[0] in str(error) or 'profile' in str(error), (key, value, str(error))
        after = {k: np.array(traversed[k], dtype=np.float64).ravel().tolist() for k in before}
        assert after == before, (key, value)
        assert np.array_equal(ray_weights(emitter), weights_before), (key, value)
        return
    weights = ray_weights(emitter)
    assert np.all(np.isfinite(weights) & (weights >= 0)), (key, value, weights)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(peak=POSITIVE, efficacy=st.one_of(POSITIVE, st.none()), intensity=st.one_of(POSITIVE, st.none()))
def test_measured_parameters_keep_the_contract(variant_llvm, tmp_path, peak, efficacy, intensity):
    """A measured table of any peak, any efficacy and intensity: a clean error or finite non-negative weights."""
    path = write_ies(tmp_path / 'table.ies', peak=peak)
    params = {'profile': 'measured', 'filename': str(path)}
    if efficacy is not None:
        params['efficacy'] = efficacy
    if intensity is not None:
        params['intensity'] = intensity
    try:
        emitter = load(**params)
    except Exception as error:
        message = str(error)
        assert any(kind in message for kind in ('ProfileError', 'MeasuredError', 'PhotometryError')), message
        assert any(name in message for name in ('efficacy', 'intensity', 'table.ies')), (params, message)
        return
    weights = ray_weights(emitter)
    assert np.all(np.isfinite(weights) & (weights >= 0)), (params, weights)
