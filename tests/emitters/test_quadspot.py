"""Validation of the quadspot emitter in Mitsuba: analytic irradiance, the built-in spot, chi-square, loading, errors.

References: the irradiance of a point light on a plane, E = I D(rho) cos(theta_i) / r^2,
integrated over each pixel's footprint in float64 with D from the paper (``Reference`` in
references.py, written from eqs. 1, 3, 12, Mitsuba's spot and pbrt); Mitsuba's built-in
``spot`` (also for the gobo's uv convention); ``mitsuba.chi2``; other Mitsuba integrators and
variants; the independent quadrature of the flux.
"""

import math
import re

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from references import Reference, half_cos, paper_hard_sigma, paper_hard_tau_from_beam, to_numpy, run_chi2
from support_dual import FRESNEL
from support_scenes import SCENES


PLANE_HALF = 1.0   # the rectangle spans [-1, 1]^2 at z = 0, normal +z


def light(profile='soft', origin=(0.0, 0.0, 1.0), target=(0.0, 0.0, 0.0), **params):
    """A quadspot dict at ``origin`` aimed at ``target``."""
    up = [0, 1, 0] if origin[:2] == target[:2] else [0, 0, 1]
    return {'type': 'quadspot', 'profile': profile,
            'to_world': mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target), up=up),
            **params}


def plane_scene(emitter, integrator='direct', sensor='orthographic', res=48, spp=16,
                sampler='stratified', max_depth=None):
    """A white diffuse plane (reflectance 1) under ``emitter``, seen from z = 5 straight down.

    The orthographic camera maps pixel (row j, column i) to the square
    x in -1 + 2 [i, i+1] / res, y in 1 - 2 [j+1, j] / res of the plane.
    """
    cam = {'type': sensor,
           'to_world': mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
           'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'},
                    'pixel_format': 'rgb'},
           'sampler': {'type': sampler, 'sample_count': spp}}
    if sensor == 'perspective':
        cam['fov'] = 30.0
    integ = {'type': integrator}
    if max_depth is not None:
        integ['max_depth'] = max_depth
    return {'type': 'scene', 'integrator': integ, 'sensor': cam,
            'plane': {'type': 'rectangle',
                      'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': 1.0}}},
            'light': emitter}


def render(scene_dict, seed=0, spp=None):
    scene = mi.load_dict(scene_dict)
    image = mi.render(scene, seed=seed) if spp is None else mi.render(scene, seed=seed, spp=spp)
    return np.array(image, dtype=np.float64)


def plane_radiance(ref, origin, target, intensity, res, sub=16):
    """Pixel averages of L = E / pi on the plane, E = I D(rho) cos(theta_i) / r^2, on a sub x sub grid.

    Returns → (radiance per pixel, smallest and largest D within each pixel).
    """
    o = np.asarray(origin, dtype=np.float64)
    axis = np.asarray(target, dtype=np.float64) - o
    axis /= np.linalg.norm(axis)
    k = (np.arange(res * sub) + 0.5) / (res * sub)
    x, y = np.meshgrid(PLANE_HALF * (2 * k - 1), PLANE_HALF * (1 - 2 * k))   # rows run down in y
    v = np.stack([x - o[0], y - o[1], np.full_like(x, -o[2])], axis=-1)
    r = np.linalg.norm(v, axis=-1)
    d = ref.D((v @ axis) / r)
    radiance = intensity * d * (o[2] / r) / r ** 2 / math.pi
    blocks = (res, sub, res, sub)
    d = d.reshape(blocks)
    return radiance.reshape(blocks).mean(axis=(1, 3)), d.min(axis=(1, 3)), d.max(axis=(1, 3))


IRRADIANCE_CASES = [
    ('soft', {'field_angle': 70.0}, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)),
    ('soft', {'beam_angle': 50.0}, (-0.3, 0.25, 0.8), (0.2, -0.1, 0.0)),
    ('hard', {'beam_angle': 60.0}, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0)),
    ('hard', {'field_angle': 60.0}, (0.3, -0.2, 0.9), (-0.2, 0.15, 0.0)),
    ('soft', {'field_angle': 70.0, 'cutoff_angle': 75.0}, (0.2, 0.1, 1.0), (0.0, 0.0, 0.0)),
]


@pytest.mark.parametrize('case', IRRADIANCE_CASES, ids=lambda c: f'{c[0]}-{"-".join(c[1])}-{c[2]}')
def test_irradiance_on_a_plane(variant_llvm, case):
    """Reference: E = I D(rho) cos(theta_i) / r^2 with the paper's D, averaged over each pixel's footprint.

    ``direct`` with a box filter and a 32 x 32 stratified sampler: a delta light
    leaves only the pixel-footprint integration, which stratification makes
    small.  Lit pixels are those with D > 0.05 over their whole footprint.
    """
    name, angles, origin, target = case
    res, intensity = 48, 2.0
    image = render(plane_scene(light(name, origin, target, intensity=intensity, **angles),
                               res=res, spp=1024))
    expected, d_min, d_max = plane_radiance(Reference(name, **angles), origin, target, intensity, res)
    lit = d_min > 0.05
    assert np.sum(lit) > 300, (case, np.sum(lit))
    for channel in range(3):
        err = np.abs(image[..., channel] - expected)[lit] / expected[lit]
        assert np.all(np.isfinite(err)) and np.max(err) < 5e-3, (case, channel, np.max(err))
    # Pixels wholly outside the cone, with their neighbours (the sub-grid may miss a corner of the
    # cone), are black: no light past tau or the cutoff.
    dark = d_max == 0
    for axis in (0, 1):
        for shift in (-1, 1):
            dark &= np.roll(d_max == 0, shift, axis=axis)
    assert np.sum(dark) > 100 and np.all(image[dark] == 0), (case, np.max(image[dark]))


@pytest.mark.parametrize('cutoff,beam_width', [(25.0, 15.0), (40.0, 10.0)])
def test_linear_is_builtin_spot(variant_llvm, cutoff, beam_width):
    """Reference: Mitsuba's ``spot`` (half angles c, b) = quadspot linear, beam c + b, field 1.8 c + 0.2 b."""
    origin, target = (0.25, -0.15, 1.0), (-0.1, 0.05, 0.0)
    quad = light('linear', origin, target, intensity=3.0,
                 beam_angle=cutoff + beam_width, field_angle=1.8 * cutoff + 0.2 * beam_width)
    spot = {'type': 'spot', 'cutoff_angle': cutoff, 'beam_width': beam_width, 'intensity': 3.0,
            'to_world': quad['to_world']}
    a = render(plane_scene(spot, res=48, spp=16), seed=3)
    b = render(plane_scene(quad, res=48, spp=16), seed=3)
    rel_l1 = np.sum(np.abs(a - b)) / np.sum(np.abs(a))
    assert np.sum(a) > 0 and np.isfinite(rel_l1) and rel_l1 < 1e-3, (cutoff, beam_width, rel_l1)


CHI2_CASES = [('soft', {'field_angle': 120.0}), ('hard', {'beam_angle': 100.0}),
              ('warn', {'field_angle': 120.0}), ('warn', {'exponent': 2.0}),
              ('linear', {'beam_angle': 60.0, 'field_angle': 100.0}),
              ('smoothstep', {'beam_angle': 90.0, 'field_angle': 110.0}),
              ('dual', {'beam_angle': 60.0, 'field_angle': 100.0}),
              ('soft', {'field_angle': 100.0, 'cutoff_angle': 110.0}),
              ('hard', {'beam_angle': 80.0, 'cutoff_angle': 95.0})]   # outer cones 122.9, 96.1


CHI2_TO_WORLD = dict(origin=(1.0, 2.0, 3.0), target=(0.2, -0.5, 0.4))


@pytest.mark.parametrize('case', CHI2_CASES, ids=lambda c: f'{c[0]}-{"-".join(c[1])}')
def test_sample_ray_chi2_and_constant_weight(variant_llvm, case):
    """Reference: mitsuba.chi2 against Reference D / its quadrature flux; weight = I * flux for every ray.

    sample_ray's directions are mapped back to the light's frame with the
    inverse of the transform given to it.
    """
    from mitsuba.chi2 import ChiSquareTest, SphericalDomain
    name, angles = case
    intensity = 3.0
    spec = light(name, intensity=intensity, **CHI2_TO_WORLD, **angles)
    emitter = mi.load_dict(spec)
    to_local = spec['to_world'].inverse()
    ref = Reference(name, **angles)
    flux = ref.flux()
    weights = []

    def sample(xi):
        ray, weight = emitter.sample_ray(mi.Float(0.0), mi.Float(0.5), xi, mi.Point2f(0.5), True)
        weights.append(weight[0] * dr.ones(mi.Float, dr.width(xi)))
        return mi.Vector3f(mi.Transform4f(to_local) @ ray.d)

    def pdf(d):
        return mi.Float(ref.D(to_numpy(d.z)) / flux)

    test = ChiSquareTest(domain=SphericalDomain(), sample_func=sample, pdf_func=pdf,
                         sample_dim=2, sample_count=1000000, res=101, ires=8)
    accepted = test.run(significance_level=0.01, test_count=len(CHI2_CASES), quiet=True)
    assert accepted, (case, test.p_value, test.messages)
    w = to_numpy(weights[0])
    mean, spread = np.mean(w), (np.max(w) - np.min(w)) / np.mean(w)
    assert abs(mean / (intensity * flux) - 1) < 5e-3, (case, mean, intensity * flux)
    assert np.isfinite(spread) and spread < 1e-6, (case, np.min(w), np.max(w))


def test_ptracer_agrees_with_path(variant_llvm):
    """Reference: ``path`` (depth 2: direct light only), against ``ptracer``'s noise measured from two seeds.

    For unbiased images the L1 distance from ptracer to the noise-free path
    image is 1/sqrt 2 of the distance between two ptracer seeds (< 0.85 is
    allowed), and the lit total agrees within 4 standard errors.
    """
    spot = light('soft', (0.2, -0.1, 1.0), (0.0, 0.0, 0.0), intensity=2.0, field_angle=60.0)
    res = 48
    path = render(plane_scene(spot, 'path', 'perspective', res=res, spp=256, max_depth=2))[..., 0]
    pt = [render(plane_scene(spot, 'ptracer', 'perspective', res=res, spp=256, max_depth=2,
                             sampler='independent'), seed=seed)[..., 0] for seed in (1, 2)]
    lit = path > 0.05 * path.max()
    l1_path = np.sum(np.abs(pt[0] - path)[lit])
    l1_seeds = np.sum(np.abs(pt[0] - pt[1])[lit])
    ratio = l1_path / l1_seeds
    rel_l1 = l1_path / np.sum(path[lit])
    assert np.isfinite(ratio) and ratio < 0.85, (ratio, rel_l1)
    total, total_pt = np.sum(path[lit]), 0.5 * np.sum((pt[0] + pt[1])[lit])
    se = math.sqrt(np.sum((pt[0] - pt[1])[lit] ** 2) / 2) / math.sqrt(2)
    assert abs(total_pt - total) < 4 * se, (total, total_pt, se)


XML_LIGHT = """<scene version="3.0.0">
    <emitter type="quadspot" id="key">
        <string name="profile" value="hard"/>
        <float name="beam_angle" value="40"/>
        <float name="cutoff_angle" value="47"/>
        <rgb name="intensity" value="2"/>
        <transform name="to_world"><lookat origin="0,0,1" target="0,0,0" up="0,1,0"/></transform>
    </emitter>
</scene>"""


def test_loads_from_xml_and_dict(variant_llvm):
    """Reference: the paper's eqs. 17/18 (hard, beam 40 degrees) and the quadrature flux, in to_string.

    The cutoff (47 degrees) lies inside the profile's own outer cone (47.67): a
    wider one would not cut, and to_string then shows the outer cone.
    """
    from_xml = mi.load_string(XML_LIGHT).emitters()
    from_dict = mi.load_dict({'type': 'scene', 'key': light('hard', intensity={'type': 'rgb', 'value': 2.0},
                                                            beam_angle=40.0, cutoff_angle=47.0)}).emitters()
    assert len(from_xml) == 1 and len(from_dict) == 1
    text = str(from_xml[0])
    tau = paper_hard_tau_from_beam(half_cos(40.0))
    field = 2 * math.degrees(math.acos(paper_hard_sigma(tau)))
    flux = Reference('hard', beam_angle=40.0, cutoff_angle=47.0).flux()
    assert 'profile = hard' in text, text
    shown = {key: float(value) for key, value in re.findall(r'^\s*(\w+) = ([-+0-9.e]+)', text, re.M)}
    for key, expected in (('beam_angle', 40.0), ('field_angle', field), ('cutoff_angle', 47.0),
                          ('tau', tau), ('flux', flux)):
        assert key in shown and abs(shown[key] / expected - 1) < 1e-6, (key, shown.get(key), expected, text)
    assert str(from_dict[0]).split('to_world')[0] == text.split('to_world')[0]


def test_every_integrator_renders_it(variant_llvm):
    """Reference: the integrators agree: direct, path, volpath and prb to 1e-4, ptracer within its noise."""
    spot = light('soft', (0.1, 0.0, 1.0), (0.0, 0.0, 0.0), intensity=2.0, field_angle=50.0)
    means = {}
    for integrator in ('direct', 'path', 'volpath', 'prb', 'ptracer'):
        image = render(plane_scene(spot, integrator, 'perspective', res=32, spp=64, sampler='independent',
                                   max_depth=None if integrator == 'direct' else 2))
        assert np.all(np.isfinite(image)) and np.mean(image) > 0, integrator
        means[integrator] = np.mean(image)
    for integrator in ('path', 'volpath', 'prb'):
        assert abs(means[integrator] / means['direct'] - 1) < 1e-4, means
    # ptracer averages N = 32 x 32 x 64 equal-weight light paths, all landing on the plane; a path's
    # contribution varies by less than its mean, so 4 standard errors are below 4 / sqrt(N).
    assert abs(means['ptracer'] / means['direct'] - 1) < 4 / math.sqrt(32 * 32 * 64), means


def test_power_sets_intensity_through_flux(variant_llvm):
    """Reference: intensity = power / flux with the quadrature flux: the twin given that intensity renders the same."""
    angles = {'field_angle': 40.0, 'cutoff_angle': 45.0}
    power = 5.0
    intensity = power / Reference('soft', **angles).flux()
    a = render(plane_scene(light('soft', power=power, **angles), res=32, spp=4))
    b = render(plane_scene(light('soft', intensity=intensity, **angles), res=32, spp=4))
    rel = np.max(np.abs(a - b)) / np.max(b)
    assert np.max(b) > 0 and np.isfinite(rel) and rel < 1e-5, rel


def _direction_values(points):
    """sample_direction's value from a quadspot (soft, field 60) at ``points``, as NumPy (one row each)."""
    scene = mi.load_dict({'type': 'scene', 'light': light('soft', (0.2, -0.1, 1.0), (0.0, 0.0, 0.0),
                                                          intensity=2.0, field_angle=60.0)})
    emitter = scene.emitters()[0]
    rows = []
    for p in points:
        it = dr.zeros(mi.Interaction3f) if dr.is_jit_v(mi.Float) else mi.Interaction3f()
        it.p = mi.Point3f(*p)
        _, value = emitter.sample_direction(it, mi.Point2f(0.5, 0.5), True)
        rows.append(np.array(value, dtype=np.float64).reshape(-1)[:3])
    return np.array(rows)


POINTS = [(0.0, 0.0, 0.0), (0.3, 0.2, 0.0), (-0.25, -0.3, 0.0), (0.5, -0.4, 0.0)]


def test_scalar_variant_and_back(variant_llvm):
    """Reference: the same values in scalar_rgb as in llvm_ad_rgb, and I D(rho) / r^2 with the paper's D (eq. 3)."""
    if 'scalar_rgb' not in mi.variants():
        pytest.skip('scalar_rgb is not in this build')
    llvm = _direction_values(POINTS)
    ref = Reference('soft', field_angle=60.0)
    o, axis = np.array([0.2, -0.1, 1.0]), -np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    for p, value in zip(POINTS, llvm):
        v = np.array(p) - o
        r = np.linalg.norm(v)
        expected = 2.0 * float(ref.D(v @ axis / r)) / r ** 2
        assert abs(value[0] / expected - 1) < 1e-5, (p, value, expected)
    mi.set_variant('scalar_rgb')
    try:
        scalar = _direction_values(POINTS)
        assert np.max(np.abs(scalar - llvm) / llvm) < 1e-5, (scalar, llvm)
        image = render(plane_scene(light('soft', intensity=2.0, field_angle=60.0), res=8, spp=1))
        assert np.all(np.isfinite(image)) and np.max(image) > 0
    finally:
        mi.set_variant('llvm_ad_rgb')
    again = _direction_values(POINTS)
    assert np.max(np.abs(again - llvm) / llvm) < 1e-7, (again, llvm)


@pytest.mark.parametrize('variant', ['llvm_ad_spectral', 'llvm_ad_mono'])
def test_spectral_and_mono_variants(variant_llvm, variant):
    """Reference: none beyond sanity: a tiny render in other llvm variants is finite and positive."""
    if variant not in mi.variants():
        pytest.skip(f'{variant} is not in this build')
    rgb = render(plane_scene(light('hard', intensity=1.0, beam_angle=50.0), res=16, spp=4))
    mi.set_variant(variant)
    try:
        image = render(plane_scene(light('hard', intensity=1.0, beam_angle=50.0), res=16, spp=4))
    finally:
        mi.set_variant('llvm_ad_rgb')
    assert np.all(np.isfinite(image)) and np.min(image) >= 0 and np.mean(image) > 0, variant
    if variant == 'llvm_ad_mono':  # white light on a white plane: the same radiance as each rgb channel
        assert np.max(np.abs(image[..., 0] - rgb[..., 0])) < 1e-5 * np.max(rgb), variant


def _xml(body):
    return f'<scene version="3.0.0"><emitter type="quadspot">{body}</emitter></scene>'


BAD_XML = [
    ('<string name="profile" value="quadratic"/><float name="field_angle" value="30"/>',
     ["unknown profile 'quadratic'", 'soft', 'hard']),
    ('<float name="field_angle" value="200"/>', ['field_angle = 200', '(0, 180]']),
    ('<float name="beam_angle" value="20"/><float name="field_angle" value="30"/>',
     ['beam_angle', 'field_angle', 'exactly one']),
    ('<float name="field_angle" value="30"/><float name="intensity" value="1"/><float name="power" value="1"/>',
     ['intensity', 'power', 'both']),
    ('<float name="field_angle" value="30"/><float name="intensity" value="-1"/>', ['intensity', '-1']),
    ('<float name="field_angle" value="30"/><rgb name="intensity" value="1, -1, 1"/>', ['intensity', '-1']),
    ('<float name="field_angle" value="30"/><spectrum name="intensity" value="-2"/>', ['intensity', '-2']),
    ('<float name="field_angle" value="30"/><float name="power" value="-3"/>', ['power', '-3']),
    # Misspelt parameters are named by the constructor, with the likely one, before anything else.
    ('<float name="field_angle" value="30"/><float name="cutof_angle" value="40"/>',
     ["no parameter 'cutof_angle'", "did you mean 'cutoff_angle'"]),
    ('<float name="feild_angle" value="30"/>', ["no parameter 'feild_angle'", "did you mean 'field_angle'"]),
]


@pytest.mark.parametrize('body,words', BAD_XML, ids=[str(i) for i in range(len(BAD_XML))])
def test_bad_xml_names_the_parameter(variant_llvm, body, words):
    """Reference: the issue's rule. Mitsuba turns a Python plugin's exception into a RuntimeError with its text."""
    with pytest.raises(RuntimeError) as info:
        mi.load_string(_xml(body))
    message = str(info.value)
    for word in words:
        assert word in message, (body, word, message)


def test_quadspot_beam_table_is_its_cone_and_its_weight(variant_llvm):
    """A quadspot's ``beam_cones()`` and ``fixture_intensity`` (BEAMS_PROTOCOL.md): one fixture.

    Reference: the lookat it was given (position, normalised direction), the paper's tau (eq. 8)
    for the outer cone of a soft spot and the cutoff's half-angle cosine where a cutoff is narrower,
    the Rec. 709 luminance of its rgb intensity, and ``sample_direction``'s weight (``ds.pdf`` = 1)
    at points inside and outside the beam.
    """
    from mi_quadspot import profiles
    for params, cos_cutoff in ((dict(field_angle=30.0), profiles.make_profile('soft', field_angle=30.0).tau()),
                               (dict(profile='warn', exponent=40.0, cutoff_angle=50.0), math.cos(math.radians(25.0)))):
        emitter = mi.load_dict({'type': 'quadspot', **params, 'intensity': {'type': 'rgb', 'value': [3.0, 2.0, 1.0]},
                                'to_world': mi.ScalarTransform4f().look_at(origin=[0.5, -0.2, 2.0], target=[0, 0, 0],
                                                                           up=[0, 0, 1])})
        beams = emitter.beam_cones()
        axis = -np.array([0.5, -0.2, 2.0]) / np.linalg.norm([0.5, -0.2, 2.0])
        assert np.allclose(np.array(beams['position']).ravel(), [0.5, -0.2, 2.0], atol=1e-6)
        assert np.allclose(np.array(beams['axis']).ravel(), axis, atol=1e-6)
        assert abs(float(beams['cos_cutoff'][0]) - cos_cutoff) < 2e-6, (params, float(beams['cos_cutoff'][0]))
        assert abs(float(beams['weight'][0]) - (0.212671 * 3 + 0.715160 * 2 + 0.072169)) < 1e-5
        rng = np.random.default_rng(2)
        it = dr.zeros(mi.SurfaceInteraction3f, 256)
        p = rng.uniform([-1.5, -1.5, 0], [1.5, 1.5, 0], (256, 3))
        it.p = mi.Point3f(*[mi.Float(p[:, k]) for k in range(3)])
        ds, weight = emitter.sample_direction(it, mi.Point2f(0.5, 0.5))
        value, to_light, dist = emitter.fixture_intensity(0, it.p)
        weight = np.array(weight, dtype=np.float64)
        assert (weight.max(axis=0) > 0).sum() > 10 and (weight.max(axis=0) == 0).sum() > 10, 'a poor test'
        assert np.allclose(np.array(value), weight, rtol=1e-6, atol=0)
        assert np.allclose(np.array(to_light), np.array(ds.d), atol=1e-6)
        assert np.allclose(np.array(dist), np.array(ds.dist), rtol=1e-6)


def fresnel_emitter(variant):
    import mitsuba as mi
    return mi.load_string(
        '<scene version="3.0.0"><emitter type="quadspot">'
        '<string name="profile" value="dual"/>'
        '<float name="beam_angle" value="7"/><float name="field_angle" value="15"/>'
        '<rgb name="intensity" value="3"/></emitter></scene>').emitters()[0]


def test_fresnel_emitter_chi2_and_weights(variant_llvm):
    """mitsuba.chi2: sample_ray's directions follow D / flux (reference D and flux); every weight is the flux."""
    import drjit as dr
    import mitsuba as mi
    emitter = fresnel_emitter(variant_llvm)
    ref = Reference('dual', **FRESNEL)
    flux = ref.flux()

    def sample_dir(sample):
        ray, _ = emitter.sample_ray(0.0, 0.5, sample, mi.Point2f(0.5))
        return ray.d

    ok, p, messages, pdf_sum = run_chi2(sample_dir, lambda x, y, z: ref.D(z) / flux,
                                        1.1 * ref.theta_end)
    assert ok, (p, messages)
    assert abs(pdf_sum - 1) < 2e-3, pdf_sum
    xi = mi.Point2f(mi.Float(np.linspace(0.001, 0.999, 257)), mi.Float(np.linspace(0.999, 0.001, 257)))
    _, weight = emitter.sample_ray(0.0, 0.5, xi, mi.Point2f(0.5))
    w = np.asarray(weight, dtype=np.float64)
    assert np.all(np.isfinite(w)) and np.max(np.abs(w / (3 * flux) - 1)) < 1e-4, (w.min(), w.max(), 3 * flux)
    print(f'dual Fresnel chi2 p = {p:.3g}')


def test_gobo_uv_convention_is_spot(variant_llvm):
    """A textured ``quadspot`` equals a textured Mitsuba ``spot`` with the same cone, texel for texel.

    Reference: Mitsuba's ``spot`` (``uv = 0.5 + 0.5 (x, y) / (z tan(cutoff))``)
    with the same bitmap, as the ``linear`` profile of its half angles.
    """
    import mitsuba as mi
    texture = {'type': 'bitmap', 'filename': str(SCENES / 'textures' / 'gobo_star.png')}
    look = mi.ScalarTransform4f().look_at(origin=[0.3, -0.2, 2], target=[0, 0, 0], up=[0, 1, 0])
    cutoff, beam_width = 20.0, 15.0

    def image(emitter):
        return np.array(mi.render(mi.load_dict({
            'type': 'scene', 'integrator': {'type': 'path', 'max_depth': 2},
            'sensor': {'type': 'orthographic',
                       'to_world': mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0],
                                                                  up=[0, 1, 0]),
                       'film': {'type': 'hdrfilm', 'width': 48, 'height': 48, 'rfilter': {'type': 'box'}},
                       'sampler': {'type': 'independent', 'sample_count': 4}},
            'plane': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(3),
                      'bsdf': {'type': 'diffuse'}},
            'light': dict(emitter, texture=texture, to_world=look,
                          intensity={'type': 'rgb', 'value': [1.0, 1.0, 1.0]})})))

    spot = image({'type': 'spot', 'cutoff_angle': cutoff, 'beam_width': beam_width})
    quad = image({'type': 'quadspot', 'profile': 'linear', 'beam_angle': cutoff + beam_width,
                  'field_angle': 1.8 * cutoff + 0.2 * beam_width})
    assert spot.max() > 0 and np.all(np.isfinite(quad))
    assert np.max(np.abs(spot - quad)) < 1e-4 * spot.max(), np.max(np.abs(spot - quad))
