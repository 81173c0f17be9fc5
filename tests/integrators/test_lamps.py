"""Sub-pixel positions drawn around a lamp's image (``integrators.lamps``), validated against
independent references:

- the warp against its density: for smooth test functions ``f`` (1, x, y, x y, x^2), the mean
  of ``f / pdf`` over the warp's points equals the integral of ``f`` over the pixel, computed in
  closed form, for lamp images inside the pixel, on its edge, at its corner and outside; the
  density the warp reports equals :func:`square_to_lamp_pdf` at the point (but on bin edges,
  under 0.1% of the points, where float32 rounds the angle into the next bin); a bin of
  probability 0 gets no point and density 0;
- the angular table's arc length of a half circle in a cone against counting its points
  (``(w . a) >= cos`` on 20001 angles);
- a lamp's image: the sensor's ray through it passes through the lamp (``Sensor.sample_ray``);
- the render's weights against a glow known in closed form on the image (``1 + a(phi) / s`` around
  each lamp's image, its pixel integral by quadrature): a 2% bias fails;
- the render: with ``lamp_share = 0`` it is Mitsuba's ``SamplingIntegrator.render`` bit for bit
  (box and Gaussian filters, a crop window with the filter's border, independent and
  multijitter samplers, two passes); with lamp samples, the mean over the pixels that hold a lamp's image,
  and over the image, equals the one of uniform positions (Mitsuba's) within 4.5 standard errors
  (that comparison of whole renders is noisy: 12-17% standard error on the lamps' pixels, so it
  catches gross errors only; the known glow above is the precise check).
"""

import math

import numpy as np
import pytest

mi = pytest.importorskip('mitsuba')
dr = pytest.importorskip('drjit')


def _lanes(value, n):
    return mi.Float(np.full(n, value, dtype=np.float32))


#: f and its integral over the unit square.
MOMENTS = [(lambda x, y: np.ones_like(x), 1.0), (lambda x, y: x, 0.5), (lambda x, y: y, 0.5),
           (lambda x, y: x * y, 0.25), (lambda x, y: x * x, 1.0 / 3.0)]


@pytest.mark.parametrize('c', [(0.3, 0.6), (0.999, 0.5), (0.5, 1e-4), (1.0, 0.5), (0.0, 0.0), (1.2, 0.4),
                               (-0.5, 1.7)], ids=str)
def test_square_to_lamp_matches_its_pdf(variant_llvm, c):
    from mi_quadspot.integrators import lamps
    rng = np.random.default_rng(7)
    n = 200000
    cdf = mi.Float(lamps.running_sum(rng.random(lamps.BINS) + 0.3))
    start = dr.zeros(mi.UInt32, n)
    cc = mi.Point2f(_lanes(c[0], n), _lanes(c[1], n))
    p, pdf = lamps.square_to_lamp(mi.Point2f(rng.random(n), rng.random(n)), cc, cdf, start)
    x, y = (np.array(v, dtype=np.float64) for v in p)
    pdf = np.array(pdf, dtype=np.float64)
    assert np.all((x >= 0) & (x <= 1) & (y >= 0) & (y <= 1))
    assert np.all(np.isfinite(pdf)) and np.all(pdf > 0)
    evaluated = np.array(lamps.square_to_lamp_pdf(p, cc, cdf, start), dtype=np.float64)
    far = np.hypot(x - c[0], y - c[1]) > 1e-3  # nearer, float32 rounds the point onto c
    # (on a bin's edge the point's angle may round into the next bin)
    assert np.mean(np.abs(evaluated[far] / pdf[far] - 1) > 1e-3) < 1e-3
    for f, integral in MOMENTS:
        g = f(x, y) / pdf
        mean, se = g.mean(), g.std(ddof=1) / math.sqrt(n)
        assert se < 0.01 * integral and abs(mean - integral) < 4.5 * se, (mean, integral, se)


def test_square_to_lamp_leaves_out_bins_of_probability_zero(variant_llvm):
    """A bin of probability 0 gets no point, and uniform points in its wedge have density 0."""
    from mi_quadspot.integrators import lamps
    rng = np.random.default_rng(8)
    n = 100000
    pmf = np.ones(lamps.BINS)
    pmf[: lamps.BINS // 4] = 0.0  # the first quarter turn, east to south (raster y is down)
    # two tables in one array, this one the second: the offset is honoured
    cdf = mi.Float(np.concatenate([lamps.running_sum(np.ones(lamps.BINS)), lamps.running_sum(pmf)]))
    start = dr.full(mi.UInt32, lamps.BINS + 1, n)
    cc = mi.Point2f(_lanes(0.5, n), _lanes(0.5, n))
    p, pdf = lamps.square_to_lamp(mi.Point2f(rng.random(n), rng.random(n)), cc, cdf, start)
    x, y = (np.array(v) for v in p)
    assert not np.any((x > 0.5 + 1e-6) & (y > 0.5 + 1e-6)) and np.all(np.array(pdf) > 0)
    u = mi.Point2f(rng.random(n), rng.random(n))
    q = np.array(lamps.square_to_lamp_pdf(u, cc, cdf, start))
    ux, uy = (np.array(v) for v in u)
    wedge = (ux > 0.5) & (uy > 0.5)
    assert np.all(q[wedge] == 0) and np.all(q[~wedge] > 0)


def test_arc_in_cone_against_counting():
    from mi_quadspot.integrators.lamps import _arc_in_cone
    rng = np.random.default_rng(9)
    theta = np.linspace(0.0, math.pi, 20001)
    for _ in range(200):
        v = rng.normal(size=3)
        v /= np.linalg.norm(v)
        e = rng.normal(size=3)
        e -= (e @ v) * v
        e /= np.linalg.norm(e)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        cos_cutoff = math.cos(math.radians(rng.choice([1.0, 10.0, 45.0, 89.0, 120.0, 179.0])))
        w = -np.cos(theta)[:, None] * v + np.sin(theta)[:, None] * e
        counted = np.mean(w @ axis >= cos_cutoff) * math.pi
        assert abs(float(_arc_in_cone(v, e, axis, cos_cutoff)) - counted) < 2e-3, (counted, cos_cutoff)


def _hazy(integrator, spp, sampler='independent', film=None, width=24, height=18):
    T = mi.ScalarTransform4f()
    ref = {'type': 'ref', 'id': 'haze'}
    spots = {f's{i}': {'type': 'quadspot', 'profile': ['soft', 'hard'][i % 2], 'field_angle': a,
                       'intensity': {'type': 'rgb', 'value': [40.0, 30.0, 20.0]},
                       'to_world': T.look_at(origin=o, target=[o[0] + 0.5, o[1], 0.0], up=[0, 1, 0])}
             for i, (o, a) in enumerate([([-2.0, 0.0, 3.0], 30.0), ([0.3, 1.0, 3.5], 12.0), ([2.2, -0.5, 2.5], 50.0)])}
    return mi.load_dict({
        'type': 'scene', 'integrator': integrator,
        'haze': {'type': 'homogeneous', 'sigma_t': 0.1, 'albedo': 0.8, 'phase': {'type': 'hg', 'g': 0.4}},
        'sensor': {'type': 'perspective', 'fov': 60, 'medium': ref,
                   'to_world': T.look_at(origin=[0, -8, 2], target=[0, 0, 2], up=[0, 0, 1]),
                   'sampler': {'type': sampler, 'sample_count': spp},
                   'film': film or {'type': 'hdrfilm', 'width': width, 'height': height, 'rfilter': {'type': 'box'}}},
        'box': {'type': 'cube', 'to_world': T.translate([0, 0, 4]).scale([10, 10, 5]), 'bsdf': {'type': 'null'},
                'interior': ref},
        **spots})


def _positions(scene):
    """The lamps' world positions, (N, 3), as the render reads them (the beam table's columns)."""
    from mi_quadspot.integrators.segments import beam_columns
    return beam_columns(scene)['position']


def test_lamp_image_is_on_the_ray_through_it(variant_llvm):
    """Reference: Mitsuba's camera ray through the reported image point (raster over the crop
    window's film) passes through the lamp, to 1e-4 of its distance."""
    from mi_quadspot.integrators import lamps
    film = {'type': 'hdrfilm', 'width': 40, 'height': 30, 'crop_offset_x': 5, 'crop_offset_y': 3,
            'crop_width': 30, 'crop_height': 24}
    scene = _hazy({'type': 'quadvolpath'}, 4, film=film)
    sensor = scene.sensors()[0]
    position = _positions(scene)
    pixel, lamp, c = lamps.lamp_pixels(sensor, position, (30, 24), (5, 3))
    assert len(pixel) == 3
    assert np.all(pixel == np.floor(c[:, 1] - 3) * 30 + np.floor(c[:, 0] - 5))
    at = (c - [5, 3]) / [30, 24]
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(at[:, 0], at[:, 1]), mi.Point2f(0.5, 0.5))
    o, d = (np.array(v, dtype=np.float64).reshape(3, -1).T for v in (ray.o, ray.d))
    to_lamp = position[lamp] - o
    miss = np.linalg.norm(np.cross(to_lamp, d), axis=1) / np.linalg.norm(to_lamp, axis=1)
    assert np.all(miss < 1e-4), miss


@pytest.mark.parametrize('sampler, film, options', [
    ('independent', None, {}),
    ('independent', None, {'samples_per_pass': 4}),
    ('multijitter', {'type': 'hdrfilm', 'width': 24, 'height': 18, 'rfilter': {'type': 'gaussian'}}, {}),
    ('independent', {'type': 'hdrfilm', 'width': 30, 'height': 20, 'crop_offset_x': 4, 'crop_offset_y': 2,
                     'crop_width': 20, 'crop_height': 14, 'sample_border': True, 'rfilter': {'type': 'gaussian'}}, {})],
    ids=['box', 'box-two-passes', 'gaussian-multijitter', 'crop-border'])
def test_render_without_lamp_samples_is_mitsubas(variant_llvm, sampler, film, options):
    """Reference: Mitsuba's own ``SamplingIntegrator.render`` (the C++ wavefront loop) with the
    same integrator, seed and sampler: identical images under a box filter in one pass, equal to
    1e-5 of the peak under a Gaussian and in two passes (the order of the float32 sums differs)."""
    scene = _hazy({'type': 'quadvolpath', 'lamp_share': 0.0, **options}, 8, sampler=sampler, film=film)
    integrator = scene.integrator()
    ours = np.array(integrator.render(scene, scene.sensors()[0], 5, 8))
    mitsubas = np.array(type(integrator).__bases__[0].render(integrator, scene, scene.sensors()[0], 5, 8))
    assert ours.shape == mitsubas.shape
    if film is None and not options:
        assert np.array_equal(ours, mitsubas)
    else:  # a Gaussian's splats, two passes' sums: float32 rounding apart (sums in another order)
        assert np.max(np.abs(ours - mitsubas)) < 1e-5 * np.max(mitsubas), np.max(np.abs(ours - mitsubas))


@pytest.mark.parametrize('rfilter', ['box', 'gaussian'])
def test_lamp_samples_change_no_mean(variant_llvm, rfilter):
    """quadvolpath drawing a quarter of the lamp pixels' samples around the lamps' images against
    itself with uniform positions (Mitsuba's, checked against volpath and quadrature in
    test_quadvolpath): the mean over the pixels that hold a lamp's image and over the image,
    per channel, within 4.5 combined standard errors (16 renders of 32 spp each). Under the
    Gaussian filter the weights are a ratio, as Mitsuba's splatting is."""
    from mi_quadspot.integrators import lamps
    film = {'type': 'hdrfilm', 'width': 24, 'height': 18, 'rfilter': {'type': rfilter}}
    means = {}
    for share in (0.25, 0.0):
        scene = _hazy({'type': 'quadvolpath', 'max_depth': 2, 'lamp_share': share}, 32, film=film)
        pixel, _, _ = lamps.lamp_pixels(scene.sensors()[0], _positions(scene), (24, 18), (0, 0))
        assert len(pixel) == 3
        images = np.array([np.array(mi.render(scene, seed=s)) for s in range(16)]).reshape(16, 24 * 18, -1)
        assert np.all(np.isfinite(images)) and np.all(images >= 0), 'NaN or negative pixel'
        means[share] = np.stack([images[:, pixel].mean(axis=1), images.mean(axis=1)], axis=1)  # (16, 2, C)
    a, b = means[0.25], means[0.0]
    se = np.sqrt(a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b))
    z = np.abs(a.mean(axis=0) - b.mean(axis=0)) / se
    assert np.all(z < 4.5), z
    assert np.all(a.mean(axis=0) > 0)


def test_lamp_share_refused_outside_its_range(variant_llvm):
    for bad in (1.0, -0.1, 'half'):
        with pytest.raises(Exception, match=r"lamp_share = .* \[0, 1\)"):
            mi.load_dict({'type': 'quadvolpath', 'lamp_share': bad})


def test_lamp_pixels_integrate_a_known_glow(variant_llvm, monkeypatch):
    """The render's weights against an integral in closed form. The integrator's per-ray value is
    replaced by a glow known on the image: in each pixel that holds lamp image ``c_k``,
    ``1 + a_k(phi) / s`` (``s``, ``phi``: raster distance and angle from ``c_k``), with ``a_k`` a
    different angular table per lamp (``angular_pmf`` replaced by it, so the render's slots and
    tables are the ones used). The pixel's integral is ``1 + integral of a_k(phi) s_1(phi) d phi``
    (``s_1``: the chord to the pixel's edge), here by 4096 midpoints in ``phi``. Each lamp pixel's
    mean over 128 renders of 256 spp is within 4.5 standard errors of it; the standard error is
    below 0.4% of the value, so a 2% bias of the estimate fails (measured: z 7.3 to 7.7), and so
    does a density 10% off in the warp and its pdf (the mean 3% low, z 8 to 16)."""
    from mi_quadspot.integrators import lamps, quadvolpath
    scene = _hazy({'type': 'quadvolpath', 'max_depth': 2}, 256)
    sensor = scene.sensors()[0]
    position = _positions(scene)
    pixel, _, c = lamps.lamp_pixels(sensor, position, (24, 18), (0, 0))
    assert len(pixel) == 3
    centre = (np.arange(lamps.BINS) + 0.5) / lamps.BINS
    pmf = np.array([1.0 + 0.8 * np.cos(2 * math.pi * centre + k) for k in range(len(pixel))])
    pmf /= pmf.sum(axis=1, keepdims=True)
    monkeypatch.setattr(lamps, 'angular_pmf', lambda *args, **kwargs: lamps.running_sum(pmf))
    monkeypatch.setattr(quadvolpath, '_LAMP_PIXELS', quadvolpath.Recent())
    slot_of = np.full(24 * 18, len(pixel), dtype=np.uint32)
    slot_of[pixel] = np.arange(len(pixel))
    table = mi.Float(np.concatenate([pmf * lamps.BINS, np.zeros((1, lamps.BINS))]).ravel())
    cx, cy = mi.Float(np.append(c[:, 0], 0.0)), mi.Float(np.append(c[:, 1], 0.0))

    def glow(scene_, sampler, ray, medium=None, active=True):
        it = dr.zeros(mi.Interaction3f, dr.width(ray.d))
        it.p = ray.o + ray.d
        uv = sensor.sample_direction(it, mi.Point2f(0.5, 0.5))[0].uv
        x, y = dr.clip(dr.floor(uv.x), 0, 23), dr.clip(dr.floor(uv.y), 0, 17)  # (a ray on the film's edge)
        slot = dr.gather(mi.UInt32, mi.UInt32(slot_of), mi.UInt32(y) * 24 + mi.UInt32(x))
        dx, dy = uv.x - dr.gather(mi.Float, cx, slot), uv.y - dr.gather(mi.Float, cy, slot)
        u = dr.atan2(dy, dx) * (0.5 / math.pi)
        b = mi.UInt32(dr.clip((u - dr.floor(u)) * lamps.BINS, 0, lamps.BINS - 1))
        a = dr.gather(mi.Float, table, slot * lamps.BINS + b)
        return mi.Spectrum(1.0 + a / dr.maximum(dr.sqrt(dx * dx + dy * dy), 1e-12)), mi.Bool(True), []

    integrator = scene.integrator()
    integrator.sample = glow
    try:
        images = np.array([np.array(mi.render(scene, seed=s))[..., 0].ravel()[pixel] for s in range(128)])
    finally:
        del integrator.sample  # (the closure holds the sensor: left on the plugin, the process ends in a crash)
    phi = (np.arange(4096) + 0.5) / 4096 * 2 * math.pi
    expected = []
    for k, (p, (x, y)) in enumerate(zip(pixel, c)):
        x0, y0 = p % 24, p // 24
        with np.errstate(divide='ignore'):
            chords = ([(edge - x) / np.cos(phi) for edge in (x0, x0 + 1)]
                      + [(edge - y) / np.sin(phi) for edge in (y0, y0 + 1)])
        s1 = np.min(np.where(np.array(chords) > 0, chords, np.inf), axis=0)
        a = pmf[k][np.minimum((phi / (2 * math.pi) * lamps.BINS).astype(int), lamps.BINS - 1)] * lamps.BINS
        expected.append(1.0 + np.mean(a * s1) * 2 * math.pi)
    expected = np.array(expected)
    mean, se = images.mean(axis=0), images.std(axis=0, ddof=1) / math.sqrt(len(images))
    assert np.all(np.isfinite(images)) and np.all(se < 0.004 * expected), (se / expected)
    assert np.all(np.abs(mean - expected) < 4.5 * se), (mean, expected, se)
