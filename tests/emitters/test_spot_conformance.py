"""quadspot behaves like a Mitsuba emitter: the equivalent ``linear`` quadspot against Mitsuba's ``spot``, plain Python arguments, updates.

Reference: Mitsuba 3's built-in ``spot`` (its own tests,
``src/emitters/tests/test_spot.py`` and ``src/render/tests/test_emitter.py``,
call it with Python numbers and lists). A ``spot`` with half angles
``cutoff_angle = c`` and ``beam_width = b`` is a ``quadspot`` with
``profile="linear"``, ``beam_angle = c + b`` and ``field_angle = 1.8 c + 0.2 b``
(README); the pairs below include a hard edge (``b = c``) and a cone past the
forward hemisphere (``c = 95``). ``spot`` samples its cone uniformly and
quadspot the profile, so ``sample_ray`` is compared in distribution: the
weight of every quadspot ray is the spot's flux (its stratified mean weight)
and the quadspot's directions follow the spot's intensity.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest


RGB = ['scalar_rgb', 'llvm_ad_rgb']


SPECTRAL = ['scalar_spectral', 'llvm_ad_spectral']


POLARIZED = ['scalar_spectral_polarized', 'llvm_ad_spectral_polarized']


ALL = RGB + SPECTRAL + POLARIZED


#: (cutoff_angle, beam_width) of spot, half angles in degrees: Mitsuba's default, a narrow ramp,
#: a hard edge (b = c) and a spot wider than the forward hemisphere (0.9 c + 0.1 b > 90).
SPOTS = [(20.0, 15.0), (30.0, 10.0), (20.0, 20.0), (95.0, 70.0)]


#: Emitter-to-world transforms of Mitsuba's test_spot.py: (origin, target, up).
LOOKATS = [([0, 1, 0], [0, 0, 0], [1, 0, 0]), ([0, 0, 1], [0, 0, 0], [0, -1, 0])]


def to_world(lookat):
    origin, target, up = lookat
    return mi.ScalarTransform4f().look_at(origin=origin, target=target, up=up)


def spot_and_quadspot(cutoff, beam_width, lookat):
    """Mitsuba's spot and the equivalent linear quadspot (README: beam = c + b, field = 1.8 c + 0.2 b)."""
    spot = mi.load_dict({'type': 'spot', 'cutoff_angle': cutoff, 'beam_width': beam_width,
                         'to_world': to_world(lookat)})
    quad = mi.load_dict({'type': 'quadspot', 'profile': 'linear', 'beam_angle': cutoff + beam_width,
                         'field_angle': 1.8 * cutoff + 0.2 * beam_width, 'to_world': to_world(lookat)})
    return spot, quad


def jit():
    return dr.is_jit_v(mi.Float)


def interaction(points):
    """A SurfaceInteraction3f at the world points ``points`` (list of [x, y, z]), wavelengths set in spectral variants."""
    if jit():
        it = dr.zeros(mi.SurfaceInteraction3f, len(points))
        it.p = mi.Point3f(*[mi.Float([p[k] for p in points]) for k in range(3)])
    else:
        it = mi.SurfaceInteraction3f()
        it.p = points[0]
    if mi.is_spectral:
        it.wavelengths = [450.0, 520.0, 580.0, 640.0]
    it.time = 0.3
    return it


def points_around(cutoff, lookat, n, seed):
    """``n`` world points at angles 0 .. 1.3 cutoff (half, degrees) from the light's axis, distances 1 .. 5."""
    rng = np.random.default_rng(seed)
    theta = np.radians(rng.uniform(0.0, min(1.3 * cutoff, 179.0), n))
    phi = rng.uniform(0.0, 2 * np.pi, n)
    r = rng.uniform(1.0, 5.0, n)
    local = np.stack([r * np.sin(theta) * np.cos(phi), r * np.sin(theta) * np.sin(phi), r * np.cos(theta)], 1)
    m = np.array(to_world(lookat).matrix, dtype=np.float64).reshape(4, 4)
    return (local @ m[:3, :3].T + m[:3, 3]).tolist()


def as_numpy(spectrum):
    return np.array(spectrum, dtype=np.float64).ravel()


def channel0(weight, n):
    """The first channel of a (possibly constant, width 1) weight, as n float64 values; (0, 0) of a Mueller matrix."""
    if mi.is_polarized:
        weight = weight[0, 0]
    values = np.array(weight, dtype=np.float64)
    values = values.reshape(values.shape[0], -1)[0] if values.ndim > 1 else values.ravel()
    return np.broadcast_to(values, (n,))


def weights_toward(emitter, points):
    """sample_direction's (record, weight) toward each point, called with plain Python sample lists; weights as float64 rows."""
    if jit():
        ds, w = emitter.sample_direction(interaction(points), [0.5, 0.5])
        return ds, np.array(w if not mi.is_polarized else w[0, 0], dtype=np.float64).reshape(-1, len(points)).T
    rows, records = [], []
    for p in points:
        ds, w = emitter.sample_direction(interaction([p]), [0.5, 0.5])
        records.append(ds)
        rows.append(as_numpy(w if not mi.is_polarized else w[0, 0]))
    return records, np.array(rows)


@pytest.mark.parametrize('variant', ALL, indirect=True)
@pytest.mark.parametrize('cutoff, beam_width', SPOTS)
@pytest.mark.parametrize('lookat', LOOKATS)
def test_sample_and_eval_direction_match_spot(variant, cutoff, beam_width, lookat):
    """sample_direction and eval_direction toward points inside, on the ramp and outside: spot's values and records."""
    spot, quad = spot_and_quadspot(cutoff, beam_width, lookat)
    points = points_around(cutoff, lookat, 64 if jit() else 12, seed=int(cutoff + beam_width))
    ds_s, w_s = weights_toward(spot, points)
    ds_q, w_q = weights_toward(quad, points)
    err = np.abs(w_q - w_s).max() / np.abs(w_s).max()
    assert err < 1e-5, (variant, cutoff, beam_width, err)  # measured: up to 1.1e-6 (float32 acos in spot)
    records = [(ds_s, ds_q)] if jit() else list(zip(ds_s, ds_q))
    for a, b in records:
        assert dr.allclose(a.d, b.d) and dr.allclose(a.dist, b.dist) and dr.allclose(a.p, b.p)
        assert dr.all(a.pdf == b.pdf, axis=None) and dr.all(b.delta, axis=None)
        assert dr.allclose(b.time, 0.3)
    it = interaction(points)
    ds, w = quad.sample_direction(it, [0.5, 0.5])
    assert type(w) is mi.Spectrum, (variant, type(w))  # a depolarising Mueller matrix in polarized variants
    w_eval = quad.eval_direction(it, ds)
    assert type(w_eval) is mi.Spectrum and dr.allclose(w_eval, w), variant
    assert dr.all(quad.pdf_direction(it, ds) == 0, axis=None)
    assert dr.all(spot.pdf_direction(it, ds) == 0, axis=None)


def square_grid(n):
    """Stratified sample points (cell centres) of the unit square, as two lists."""
    u = (np.arange(n) + 0.5) / n
    x, y = np.meshgrid(u, u)
    return x.ravel().tolist(), y.ravel().tolist()


def spot_flux_and_cdf(spot, cutoff, thresholds, n):
    """Mean spot ray weight (its flux, channel 0) over an n x n stratified grid, and the share of it below each half angle (degrees)."""
    xs, ys = square_grid(n)
    if jit():
        ray, w = spot.sample_ray(0.3, 0.5, mi.Point2f(xs, ys), mi.Point2f(xs, ys))
        w = channel0(w, len(xs))
        local = spot.world_transform().inverse() @ ray.d
        z = np.array(local.z, dtype=np.float64)
    else:
        w, z = [], []
        inv = spot.world_transform().inverse()
        for x, y in zip(xs, ys):
            ray, weight = spot.sample_ray(0.3, 0.5, [x, y], [x, y])
            w.append(as_numpy(weight if not mi.is_polarized else weight[0, 0])[0])
            z.append(float((inv @ ray.d).z))
        w, z = np.array(w), np.array(z)
    theta = np.degrees(np.arccos(np.clip(z, -1, 1)))
    return w.mean(), np.array([w[theta < t].sum() / w.sum() for t in thresholds])


@pytest.mark.parametrize('variant', ALL, indirect=True)
@pytest.mark.parametrize('cutoff, beam_width', SPOTS)
def test_sample_ray_matches_spot_in_distribution(variant, cutoff, beam_width):
    """Every quadspot ray weighs the spot's flux, and its directions follow spot's intensity (cdf in angle within 4 sigma)."""
    lookat = LOOKATS[0]
    spot, quad = spot_and_quadspot(cutoff, beam_width, lookat)
    thresholds = [beam_width * 0.5, beam_width, 0.5 * (beam_width + cutoff), 0.999 * cutoff]
    flux, cdf = spot_flux_and_cdf(spot, cutoff, thresholds, 400 if jit() else 60)
    n = 20000 if jit() else 400
    rng = np.random.default_rng(1)
    s2 = rng.random((n, 2))
    if jit():
        ray, w = quad.sample_ray(0.3, 0.5, mi.Point2f(s2[:, 0], s2[:, 1]), [0.5, 0.5])
        w = channel0(w, n)
        z = np.array((quad.world_transform().inverse() @ ray.d).z, dtype=np.float64)
        origins = np.array(ray.o, dtype=np.float64).reshape(3, -1).T
        wavelengths_q, wavelengths_s = ray.wavelengths, spot.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[0].wavelengths
    else:
        w, z, origins = [], [], []
        inv = quad.world_transform().inverse()
        for a, b in s2:
            ray, weight = quad.sample_ray(0.3, 0.5, [a, b], [0.5, 0.5])  # plain Python values
            w.append(as_numpy(weight if not mi.is_polarized else weight[0, 0])[0])
            z.append(float((inv @ ray.d).z))
            origins.append(list(ray.o))
        w, z, origins = np.array(w), np.array(z), np.array(origins)
        wavelengths_q, wavelengths_s = ray.wavelengths, spot.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[0].wavelengths
    assert type(weight if not jit() else quad.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[1]) is mi.Spectrum
    # The flux: stratified quadrature of spot's weights; its error is that of the grid over the ramp's kinks.
    assert np.all(np.abs(w / flux - 1) < 3e-3), (variant, cutoff, beam_width, w.min(), w.max(), flux)
    assert np.allclose(origins, lookat[0], atol=1e-6)
    if mi.is_spectral:  # the same wavelength sample gives the same wavelengths (RGB variants have none)
        assert dr.allclose(wavelengths_q, wavelengths_s), (wavelengths_q, wavelengths_s)
    theta = np.degrees(np.arccos(np.clip(z, -1, 1)))
    for t, expected in zip(thresholds, cdf):
        got = np.mean(theta < t)
        sigma = math.sqrt(max(expected * (1 - expected), 1e-4) / n)
        assert abs(got - expected) < 4 * sigma + 2e-3, (variant, cutoff, beam_width, t, got, expected)


@pytest.mark.parametrize('variant', ALL, indirect=True)
def test_methods_take_plain_python_values(variant):
    """Mitsuba's test_emitter.py style: every public method called with numbers and lists, as spot is."""
    spot, quad = spot_and_quadspot(20.0, 15.0, LOOKATS[1])
    it = interaction([[0.1, 0.2, -2.0]])
    for emitter in (spot, quad):
        ray, w = emitter.sample_ray(0.3, 0.7, [0.4, 0.5], [0.4, 0.5])
        assert type(w) is mi.Spectrum and np.all(np.isfinite(np.array(w)))
        ds, w = emitter.sample_direction(it, [0.5, 0.5])
        assert type(w) is mi.Spectrum
        assert type(emitter.eval_direction(it, ds)) is mi.Spectrum
        assert dr.all(emitter.pdf_direction(it, ds) == 0, axis=None)
        ps, w_pos = emitter.sample_position(0.3, [0.5, 0.5])
        assert dr.allclose(ps.p, [0, 0, 1]) and dr.all(ps.delta, axis=None)
        wavelengths, w_wav = emitter.sample_wavelengths(it, 0.7)
        assert type(w_wav) is mi.Spectrum
        assert np.all(np.array(emitter.eval(it)) == 0)
    ps_s, _ = spot.sample_position(0.3, [0.5, 0.5])
    ps_q, _ = quad.sample_position(0.3, [0.5, 0.5])
    assert dr.allclose(ps_s.n, ps_q.n) and dr.allclose(ps_s.uv, ps_q.uv) and dr.allclose(ps_s.time, ps_q.time)
    if mi.is_spectral:
        assert dr.allclose(spot.sample_wavelengths(it, 0.7)[0], quad.sample_wavelengths(it, 0.7)[0])


@pytest.mark.parametrize('variant', ['scalar_rgb', 'llvm_ad_rgb', 'scalar_spectral_polarized'], indirect=True)
def test_traverse_update_round_trip_matches_spot(variant):
    """Both angles, sampling_weight and the intensity updated through mi.traverse, as spot's cutoff_angle/beam_width."""
    lookat = LOOKATS[0]
    spot, quad = spot_and_quadspot(20.0, 15.0, lookat)
    p_spot, p_quad = mi.traverse(spot), mi.traverse(quad)
    for key in ('sampling_weight', 'beam_angle', 'field_angle', 'to_world'):
        assert key in p_quad, (key, list(p_quad.keys()))
    c, b = 40.0, 25.0
    p_spot['cutoff_angle'], p_spot['beam_width'] = c, b
    p_spot['sampling_weight'] = 0.7
    p_spot.update()
    p_quad['beam_angle'], p_quad['field_angle'] = c + b, 1.8 * c + 0.2 * b
    p_quad['sampling_weight'] = 0.7
    p_quad.update()
    assert abs(quad.sampling_weight() - 0.7) < 1e-7 and abs(spot.sampling_weight() - 0.7) < 1e-7
    assert abs(float(p_quad['beam_angle'][0]) - (c + b)) < 1e-5, p_quad['beam_angle']
    points = points_around(c, lookat, 32 if jit() else 8, seed=3)
    _, w_s = weights_toward(spot, points)
    _, w_q = weights_toward(quad, points)
    err = np.abs(w_q - w_s).max() / np.abs(w_s).max()
    assert err < 1e-5, (variant, err)


REFUSED = [  # (emitter parameters, traverse key, refused value)
    (dict(profile='soft', field_angle=30.0), 'field_angle', 200.0),
    (dict(profile='soft', field_angle=30.0), 'field_angle', float('nan')),
    (dict(profile='linear', beam_angle=35.0, field_angle=39.0), 'field_angle', 20.0),
    (dict(profile='hard', field_angle=30.0, power=10.0), 'power', float('inf')),
    (dict(profile='hard', field_angle=30.0, power=10.0), 'power', 1e39),
    (dict(profile='hard', field_angle=30.0, power=10.0), 'power', -1.0),
    (dict(profile='soft', field_angle=30.0), 'intensity.value', -1.0),
    (dict(profile='soft', field_angle=30.0), 'intensity.value', float('nan')),
    (dict(profile='soft', field_angle=30.0), 'intensity.value', float('inf')),
    (dict(profile='soft', field_angle=30.0), 'sampling_weight', float('nan')),
    (dict(profile='soft', field_angle=30.0), 'to_world', 'a translation with a NaN'),
]


def refused_value(key, value):
    """``value``, or for to_world the transform it describes (made in the active variant)."""
    if key != 'to_world':
        return value
    matrix = np.array(mi.ScalarTransform4f().translate([1.0, 2.0, 3.0]).matrix, dtype=np.float64)
    matrix[0, 3] = math.nan
    return mi.Transform4f(mi.ScalarTransform4f(matrix)) if jit() else mi.ScalarTransform4f(matrix)


@pytest.mark.parametrize('variant', ['scalar_rgb', 'llvm_ad_rgb'], indirect=True)
@pytest.mark.parametrize('config, key, value', REFUSED, ids=[f'{k}={v}' for _, k, v in REFUSED])
def test_refused_update_leaves_the_emitter_as_it_was(variant, config, key, value):
    """The issue's rule: a refused params.update() changes nothing, in traverse and in what renders use."""
    from mi_quadspot import ProfileError
    quad = mi.load_dict({'type': 'quadspot', 'to_world': to_world(LOOKATS[0]), **config})
    params = mi.traverse(quad)
    before = {k: np.array(params[k], dtype=np.float64).ravel().tolist()
              for k in params.keys() if k != 'to_world'}
    points = points_around(20.0, LOOKATS[0], 8, seed=5)
    _, w_before = weights_toward(quad, points)
    ray_before = quad.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[1]
    weight_before = quad.sampling_weight()
    params[key] = refused_value(key, value)
    with pytest.raises(ProfileError, match=key.split('.')[0]):
        params.update()
    after = {k: np.array(params[k], dtype=np.float64).ravel().tolist() for k in before}
    assert after == before, (key, value, before, after)
    assert np.array_equal(np.array(params['to_world'].matrix), np.array(to_world(LOOKATS[0]).matrix).reshape(
        np.array(params['to_world'].matrix).shape)), key
    _, w_after = weights_toward(quad, points)
    assert np.array_equal(w_after, w_before), (key, value)
    assert dr.all(quad.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[1] == ray_before, axis=None)
    assert quad.sampling_weight() == weight_before
    # ... and a valid update afterwards goes through.
    good = 'beam_angle' if 'beam_angle' in params else 'field_angle'
    params[good] = 31.0
    params.update()
    assert abs(float(params[good][0]) - 31.0) < 1e-5


@pytest.mark.parametrize('variant', ['scalar_rgb', 'llvm_ad_rgb'], indirect=True)
@pytest.mark.parametrize('name', ['beam_angle', 'field_angle', 'cutoff_angle', 'exponent', 'power'])
def test_scalar_and_llvm_parameters_are_writable(variant, name):
    """``params[key] = x; params.update()`` for every float parameter, in scalar variants too (spot's are)."""
    config, new = {'beam_angle': (dict(profile='linear', beam_angle=35.0, field_angle=39.0), 37.0),
                   'field_angle': (dict(profile='soft', field_angle=30.0), 50.0),
                   'cutoff_angle': (dict(profile='soft', field_angle=30.0, cutoff_angle=33.0), 35.0),
                   'exponent': (dict(profile='warn', exponent=10.0), 12.0),
                   'power': (dict(profile='hard', field_angle=30.0, power=10.0), 12.0)}[name]
    quad = mi.load_dict({'type': 'quadspot', **config})
    params = mi.traverse(quad)
    params[name] = new
    params.update()
    assert abs(float(params[name][0]) - new) < 1e-4 * new
    if name != 'power':
        info = quad.profile().describe()
        got = info[name] if name in info else info.get('exponent')
        assert abs(got - new) < 1e-3 * new, (name, info)
    else:
        w = quad.sample_ray(0.3, 0.5, [0.4, 0.5], [0.4, 0.5])[1]
        assert dr.allclose(w, new), (w, new)  # every ray carries the power
