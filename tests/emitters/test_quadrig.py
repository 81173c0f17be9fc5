"""Validation of the ``quadrig`` emitter: the same images as separate quadspots, selection probabilities, kernels, derivatives.

References: the same fixtures as separate ``quadspot`` emitters in the same
scene (means of independent renders, compared within their standard errors
from independent seeds); Mitsuba's integrators (``path``, ``ptracer``,
``volpath`` in a homogeneous medium) and its ``constant`` and ``area``
emitters; the exact per-point selection for the light tree's probabilities
(sums to 1, positive wherever the exact one is) and the frequencies of
sampled choices; Dr.Jit's kernel history; central finite differences.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from support_quadrig import Z_MAX, _random_rig, _random_rows, look_at, ortho_scene, rig, scene_dict, separated_fixtures


IES_TEXT = """IESNA:LM-63-2002
[TEST] synthetic rotationally symmetric spot for the quadrig tests
TILT=NONE
1 1000 1 7 1 1 2 0 0 0
1 1 10
0 8 16 24 32 40 48
0
1000 950 700 400 150 30 0
"""


@pytest.fixture
def ies_file(tmp_path):
    path = tmp_path / 'spot.ies'
    path.write_text(IES_TEXT)
    return str(path)


def mixed_fixtures(ies_file):
    """Every profile, a measured file, a gobo and one set by power, overlapping on a 2 x 2 plane."""
    T = look_at
    return {
        'soft': {'type': 'quadspot', 'field_angle': 50.0, 'intensity': {'type': 'rgb', 'value': [3, 2, 1]},
                 'to_world': T([0.4, 0.1, 2.0], [0.3, 0.0, 0.0])},
        'hard': {'type': 'quadspot', 'profile': 'hard', 'beam_angle': 30.0, 'power': 6.0,
                 'to_world': T([-0.3, 0.2, 1.5], [-0.4, -0.2, 0.0])},
        'warn': {'type': 'quadspot', 'profile': 'warn', 'exponent': 12.0, 'intensity': 1.5,
                 'to_world': T([0.0, -0.6, 1.8], [0.1, -0.5, 0.0])},
        'linear': {'type': 'quadspot', 'profile': 'linear', 'beam_angle': 30.0, 'field_angle': 44.0,
                   'cutoff_angle': 46.0, 'to_world': T([-0.5, -0.5, 2.0], [-0.5, -0.4, 0.0])},
        'smooth': {'type': 'quadspot', 'profile': 'smoothstep', 'beam_angle': 34.0, 'field_angle': 40.0,
                   'intensity': 2.0, 'to_world': T([0.6, 0.6, 1.6], [0.5, 0.5, 0.0])},
        'dual': {'type': 'quadspot', 'profile': 'dual', 'beam_angle': 20.0, 'field_angle': 40.0,
                 'to_world': T([0.0, 0.5, 1.5], [0.0, 0.3, 0.0])},
        'ies': {'type': 'quadspot', 'profile': 'measured', 'filename': ies_file, 'efficacy': 300.0,
                'to_world': T([0.2, -0.2, 2.5], [0.0, 0.0, 0.0])},
        'gobo': {'type': 'quadspot', 'field_angle': 40.0, 'intensity': 2.0,
                 'texture': {'type': 'checkerboard', 'to_uv': mi.ScalarTransform4f().scale([4, 4, 1])},
                 'to_world': T([-0.6, 0.6, 1.8], [-0.5, 0.5, 0.0])},
    }


def render_values(scene, seeds, spp, block=6):
    """Per seed: the image total per channel and the 6 x 6-pixel block means (rows of an array)."""
    values = []
    for seed in seeds:
        image = np.array(mi.render(scene, seed=seed, spp=spp), dtype=np.float64)
        h, w, c = image.shape
        blocks = image.reshape(h // block, block, w // block, block, c).mean(axis=(1, 3)).reshape(-1)
        values.append(np.concatenate([image.mean(axis=(0, 1)), blocks]))
    return np.array(values)


def stats(values):
    """Means and standard errors over independent seeds (rows)."""
    return values.mean(axis=0), values.std(axis=0, ddof=1) / math.sqrt(len(values))


def render_stats(scene, seeds, spp):
    return stats(render_values(scene, seeds, spp))


def sum_of_single_lights(emitters, seeds, spp, geometry=None, **scene_args):
    """Reference: the sum of renders of each emitter alone (light transport is linear in the emitters).

    A scene of one quadspot has no emitter choice, so this reference has far less noise than the
    same fixtures as separate emitters of one scene; seed by seed sums, statistics over seeds.
    ``geometry`` (name -> shape dict): shapes every scene holds but the one that names its own
    emitter (an area light's shape blocks the other lights too).
    """
    total = 0
    for name, emitter in emitters.items():
        shapes = {k: v for k, v in (geometry or {}).items() if k != name}
        total = total + render_values(mi.load_dict(scene_dict({name: emitter, **shapes}, **scene_args)),
                                      seeds, spp)
    return stats(total)


def assert_same_mean(a, b, what):
    (mean_a, se_a), (mean_b, se_b) = a, b
    se = np.sqrt(se_a ** 2 + se_b ** 2)
    z = np.abs(mean_a - mean_b) / np.where(se > 0, se, 1.0)
    assert np.all(np.isfinite(mean_a)) and np.all(np.abs(mean_a - mean_b) <= Z_MAX * se), (
        f'{what}: largest z = {z.max():.2f} at value {int(np.argmax(z))} (rig {mean_a[np.argmax(z)]:.5g}, '
        f'separate {mean_b[np.argmax(z)]:.5g}); totals rig {mean_a[:3]} +- {se_a[:3]}, '
        f'separate {mean_b[:3]} +- {se_b[:3]}')
    assert mean_b[:3].min() > 0, 'the reference image is black'


@pytest.mark.parametrize('integrator, sampler, medium, count', [
    ('path', 'tree', False, 8), ('path', 'exact', False, 8), ('ptracer', 'tree', False, 8),
    ('volpath', 'tree', True, 8), ('path', 'tree', False, 40), ('volpath', 'tree', True, 40),
    ('path', 'grid', False, 40), ('volpath', 'grid', True, 40), ('path', 'resample', False, 8),
    ('path', 'resample', False, 40), ('volpath', 'resample', True, 40)])
def test_rig_matches_separate_quadspots_within_standard_error(variant_llvm, ies_file, monkeypatch, integrator, sampler,
                                                             medium, count):
    """Image total and 6 x 6-pixel block means of a rig equal those of its fixtures as separate quadspots.

    Reference: the sum of renders of each fixture as the only ``quadspot`` of the scene (8
    fixtures, no medium), or the fixtures as separate quadspots of one scene (40, and 8 in a
    medium); standard errors from 8 independent seeds each. 8: every profile, a measured file, a gobo, power (one tree cluster);
    40: a random rig of four profiles, so that the tree's walk and its resampling run. ``grid``:
    the tree sampler with the scene's box given (attach_scene): the light grid on the plane, the
    tree for medium points off it. ``resample``: the grid with every cell resampled from its
    distribution (``CELL_EXACT_MAX = 0``), as the long lists of large rigs are.
    """
    from mi_quadspot.emitters.quadrig import attach_scene, quadspot_dicts
    from mi_quadspot.emitters.selection import cells
    if sampler == 'resample':
        monkeypatch.setattr(cells, 'CELL_EXACT_MAX', 0)
        sampler = 'grid'
    fixtures = mixed_fixtures(ies_file) if count == 8 else quadspot_dicts(_random_rows(count, 5))
    spp = 64 if integrator == 'ptracer' else 16
    scene = mi.load_dict(scene_dict(rig(fixtures, sampler='tree' if sampler == 'grid' else sampler), integrator,
                                    medium=medium))
    if sampler == 'grid':
        assert attach_scene(scene) == 1
    a = render_stats(scene, range(8), spp)
    if count == 8 and not medium:
        b = sum_of_single_lights(fixtures, range(100, 108), spp, integrator=integrator, medium=medium)
    else:  # 40 single-light scenes would compile 40 kernels (8 volpath kernels took 3 minutes to compile
        # on 2 cores): the fixtures as emitters of one scene, Mitsuba's uniform choice among them
        b = render_stats(mi.load_dict(scene_dict(fixtures, integrator, medium=medium)), range(100, 108), 8 * spp)
    assert_same_mean(a, b, f'{integrator}, sampler={sampler}, medium={medium}, {count} fixtures')


@pytest.mark.parametrize('other, weight', [('constant', 1.0), ('constant', 4.0), ('area', 1.0)])
def test_rig_with_other_emitters_keeps_the_mean(variant_llvm, ies_file, other, weight):
    """A rig next to a constant environment or an area light: same means as separate quadspots and that emitter.

    ``sampling_weight`` of the rig changes its share of the shadow rays, not the mean.
    Reference: the sum of renders of each quadspot alone and of that emitter alone.
    """
    extra = {'env': {'type': 'constant', 'radiance': {'type': 'rgb', 'value': 0.05}}} if other == 'constant' else \
        {'lamp': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().translate([0.5, 0, 1.2]).scale(0.3)
                                                    @ mi.ScalarTransform4f().rotate([1, 0, 0], 180),
                  'emitter': {'type': 'area', 'radiance': {'type': 'rgb', 'value': 2.0}}}}
    fixtures = mixed_fixtures(ies_file)
    a = render_stats(mi.load_dict(scene_dict(rig(fixtures, sampling_weight=weight), extra=extra)), range(8), 16)
    geometry = {k: {key: v for key, v in shape.items() if key != 'emitter'} for k, shape in extra.items()
                if shape['type'] == 'rectangle'}
    b = sum_of_single_lights({**fixtures, **extra}, range(100, 108), 16, geometry=geometry)
    assert_same_mean(a, b, f'rig (sampling_weight {weight}) with {other}')


def test_beam_cones_are_the_fixtures_given(variant_llvm):
    """``beam_cones()``: the positions and directions of the table, the outer cones and the axis intensities.

    Reference: the rows as written (directions normalised here); the outer cone from the paper's
    tau (eq. 8 for soft, eqs. 14-18 for hard, ``profiles``'s closed forms) or the cutoff_angle's
    half-angle cosine; the weight as the Rec. 709 luminance of the intensity (a power fixture:
    power over the profile's closed-form flux).
    """
    from mi_quadspot import profiles
    from mi_quadspot.emitters.quadrig import rig_dict
    rows = [dict(name='a', position=[0.3, -0.2, 2.0], direction=[0.1, 0.2, -1.0], field_angle=20.0,
                 intensity=[3.0, 2.0, 1.0]),
            dict(name='b', position=[-0.5, 0.4, 1.5], target=[0.0, 0.0, 0.0], profile='warn', exponent=30.0,
                 cutoff_angle=60.0, intensity=2.0),
            dict(name='c', position=[0.0, 0.8, 1.8], direction=[0.0, -0.3, -1.0], profile='hard',
                 beam_angle=40.0, power=5.0)]
    beams = mi.load_dict(rig_dict(rows)).beam_cones()
    positions = np.array(beams['position']).reshape(3, -1).T
    axes = np.array(beams['axis']).reshape(3, -1).T
    assert np.allclose(positions, [r['position'] for r in rows], atol=1e-6)
    want = [np.array(r['direction'] if 'direction' in r else np.subtract(r['target'], r['position']), float)
            for r in rows]
    assert np.allclose(axes, [w / np.linalg.norm(w) for w in want], atol=1e-6)
    hard = profiles.make_profile('hard', beam_angle=40.0)
    cos_cutoff = [profiles.make_profile('soft', field_angle=20.0).tau(), math.cos(math.radians(30.0)), hard.tau()]
    assert np.allclose(np.array(beams['cos_cutoff']), cos_cutoff, atol=2e-6), (np.array(beams['cos_cutoff']), cos_cutoff)
    y = [0.212671 * 3 + 0.715160 * 2 + 0.072169 * 1, 2.0, 5.0 / hard.flux()]
    assert np.allclose(np.array(beams['weight']), y, rtol=1e-5), (np.array(beams['weight']), y)


def test_fixture_intensity_times_pmf_is_the_shadow_ray_weight(variant_llvm, ies_file, sampler='exact'):
    """``fixture_intensity(i, p)`` equals ``sample_direction``'s weight times ``ds.pdf`` for the fixture it chose.

    Reference: ``sample_direction`` of the same rig (every profile, a measured file, a gobo,
    power), its ``ds.d`` and ``ds.dist``, at 4000 points of the plane and the air above it. (The
    exact selection: the identity holds for any strategy, and its kernels compile fastest.)
    """
    from mi_quadspot.emitters.quadrig import attach_scene
    scene = mi.load_dict(scene_dict(rig(mixed_fixtures(ies_file), sampler=sampler), res=8, spp=1))
    attach_scene(scene)
    emitter = scene.emitters()[0]
    rng = np.random.default_rng(5)
    count = 4000
    it = dr.zeros(mi.SurfaceInteraction3f, count)
    p = rng.uniform([-1, -1, 0], [1, 1, 0.5], (count, 3))
    p[: count // 2, 2] = 0.0
    it.p = mi.Point3f(*[mi.Float(p[:, k]) for k in range(3)])
    it.n = mi.Normal3f(0, 0, dr.select(dr.arange(mi.UInt32, count) < count // 2, 1.0, 0.0))
    sample = mi.Point2f(mi.Float(rng.random(count)), mi.Float(rng.random(count)))
    ds, weight = emitter.sample_direction(it, sample)
    value, to_light, dist = emitter.fixture_intensity(mi.UInt32(ds.uv.x), it.p, it.time)
    chosen = np.array(ds.pdf) > 0
    weight, value = np.array(weight, dtype=np.float64), np.array(value, dtype=np.float64)
    assert chosen.sum() > count // 4 and np.any(weight[:, chosen] > 0), 'few points lit: a poor test'
    assert np.allclose(value[:, chosen], (weight * np.array(ds.pdf))[:, chosen], rtol=1e-5, atol=0)
    assert np.allclose(np.array(to_light)[:, chosen], np.array(ds.d)[:, chosen], atol=1e-5)
    assert np.allclose(np.array(dist)[chosen], np.array(ds.dist)[chosen], rtol=1e-6)


def _kernel_hashes():
    return sorted(e['hash'] for e in dr.kernel_history([dr.KernelType.JIT]))


def _render_kernels(scene, **kwargs):
    dr.kernel_history()
    image = np.array(mi.render(scene, seed=1, **kwargs))
    return image, _kernel_hashes()


@pytest.mark.parametrize('name', ['field_angle', 'intensity', 'power', 'to_world'])
def test_update_reruns_the_same_kernels(variant_llvm, ies_file, name):
    """``params.update()`` of a per-fixture array changes the image and runs the kernels of before (kernel history)."""
    scene = mi.load_dict(scene_dict(rig(mixed_fixtures(ies_file), sampler='tree'), res=16, spp=4))
    params = mi.traverse(scene)
    key = 'rig.' + name
    assert key in params, list(params.keys())
    mi.render(scene, seed=1)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        before, first = _render_kernels(scene)
        value = params[key]
        if name == 'to_world':
            m = mi.Matrix4f(value.matrix)
            m[0, 3] = m[0, 3] + 0.2
            params[key] = mi.AffineTransform4f(m)
        elif name == 'intensity':
            params[key] = value * 1.5
        else:  # the first fixture that gives it: 10% more
            v = np.array(value)
            v[np.nonzero(v > 0)[0][0]] *= 1.1
            params[key] = mi.Float(v)
        params.update()
        dr.kernel_history()
        after, second = _render_kernels(scene)
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert np.isfinite(after).all() and np.abs(after - before).max() > 1e-3 * np.abs(before).max(), \
        f'{key}: the image did not change'
    assert first and second == first, f'{key}: kernels after the update {second}, before {first}'


def test_kernels_do_not_depend_on_the_number_of_fixtures(variant_llvm):
    """Rigs of 4 and 60 fixtures (same profiles) render with kernels of the same code (kernel history IR).

    The numbers in the IR are masked: each emitter instance's registry id is a literal of the
    kernel (``ds.emitter``), so two scenes never share a hash; the code around it must be equal.
    """
    import re
    codes = []
    for count in (4, 60):
        entry = _random_rig(count, 3, 'tree')
        entry.pop('type')
        scene = mi.load_dict(scene_dict(rig(entry), res=16, spp=4))
        mi.render(scene, seed=1)
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            dr.kernel_history()
            mi.render(scene, seed=1)
            kernels = dr.kernel_history([dr.KernelType.JIT])
        finally:
            dr.set_flag(dr.JitFlag.KernelHistory, False)
        # Numbers masked; the module's functions (symbolic calls) compared as a sorted list of their
        # bodies, as their order (and where the declarations land) follows hashes.
        codes.append([sorted(f.split('\n}')[0] for f in re.sub(r'[0-9a-f]{32}|\d+', '#', k['ir'].getvalue())
                             .split('\ndefine ')) for k in kernels])
    assert codes[0] and len(codes[0]) == len(codes[1])
    for a, b in zip(*codes):
        assert a == b, f'kernel code differs: {len(a)} against {len(b)} functions'


def test_quadspots_at_other_positions_load_with_the_same_kernels(variant_llvm):
    """Building a quadspot launches the same kernels whatever its position and angles (kernel history hashes).

    Reference: the kernel history of two constructions. A literal per position made each fixture
    a kernel of its own to compile (15 ms each): 3000 nested quadspots took 21 s to load.
    """
    def hashes(origin, angle):
        dr.set_flag(dr.JitFlag.KernelHistory, True)
        try:
            dr.kernel_history()
            mi.load_dict({'type': 'quadspot', 'field_angle': angle, 'intensity': {'type': 'rgb', 'value': 2.0},
                          'to_world': look_at(origin, [0.0, 0.0, 0.0])})
            return sorted(str(k['hash']) for k in dr.kernel_history([dr.KernelType.JIT]))
        finally:
            dr.set_flag(dr.JitFlag.KernelHistory, False)
    first = hashes([0.3, 0.2, 2.0], 24.0)
    assert first, 'no kernel launched: a poor test'
    assert hashes([-1.7, 0.9, 3.1], 31.0) == first


def test_invalid_update_raises_and_leaves_the_rig_as_it_was(variant_llvm, ies_file):
    """A field angle narrower than the beam, or a negative intensity, raises naming the fixture; arrays restored."""
    from mi_quadspot import ProfileError
    scene = mi.load_dict(scene_dict(rig(mixed_fixtures(ies_file)), res=16, spp=4))
    params = mi.traverse(scene)
    emitter = scene.emitters()[0]
    names = emitter.fixture_names()
    before = np.array(mi.render(scene, seed=1))
    saved = np.array(params['rig.field_angle'])
    bad = saved.copy()
    bad[names.index('dual')] = 10.0  # below its beam angle of 20
    params['rig.field_angle'] = mi.Float(bad)
    with pytest.raises(ProfileError, match="fixture 'dual'.*field_angle"):
        params.update()
    assert np.array_equal(np.array(params['rig.field_angle']), saved)
    intensity = np.array(params['rig.intensity'])
    intensity[1, names.index('soft')] = -1.0
    params['rig.intensity'] = mi.Color3f(intensity)
    with pytest.raises(ProfileError, match="fixture 'soft'.*intensity"):
        params.update()
    assert np.array_equal(np.array(mi.render(scene, seed=1)), before)


@pytest.mark.parametrize('body, words', [
    ({}, ['holds no fixtures']),
    ({'lamp': {'type': 'point'}}, ["child 'lamp'", 'not a quadspot']),
    ({'a': {'type': 'quadspot', 'field_angle': 20.0}, 'samplr': 'tree'}, ["no parameter 'samplr'", 'sampler']),
    ({'a': {'type': 'quadspot', 'field_angle': 20.0}, 'sampler': 'fast'}, ["sampler = 'fast'"]),
])
def test_bad_rig_names_the_child_or_parameter(variant_llvm, body, words):
    """An empty rig, a child that is not a quadspot, a misspelt or unknown value: errors naming it."""
    with pytest.raises(Exception) as info:
        mi.load_dict({'type': 'quadrig', **body})
    for word in words:
        assert word in str(info.value), str(info.value)


def test_xml_and_table_construction_agree(variant_llvm, tmp_path):
    """Nested quadspots in XML, rig_dict rows and rig_dict columns give the same rig (positions, aims, angles)."""
    from mi_quadspot.emitters.quadrig import rig_dict
    xml = tmp_path / 'rig.xml'
    xml.write_text('''<scene version="3.0.0"><emitter type="quadrig" id="rig">
        <emitter type="quadspot" name="key"><float name="field_angle" value="26"/>
            <rgb name="intensity" value="40"/>
            <transform name="to_world"><lookat origin="0,-4,5" target="0,0,1" up="0,0,1"/></transform></emitter>
        <emitter type="quadspot" name="back"><string name="profile" value="hard"/><float name="beam_angle" value="30"/>
            <float name="power" value="300"/>
            <transform name="to_world"><lookat origin="0,6,7" target="0,0,0" up="0,0,1"/></transform></emitter>
        </emitter></scene>''')
    from_xml = mi.load_file(str(xml)).emitters()[0]
    rows = [dict(name='key', position=[0, -4, 5], target=[0, 0, 1], field_angle=26.0, intensity=40.0),
            dict(name='back', position=[0, 6, 7], direction=[0, -6, -7], profile='hard', beam_angle=30.0, power=300.0)]
    columns = {k: [r.get(k) for r in rows] for k in set(rows[0]) | set(rows[1])}
    for table in (rows, columns):
        from_table = mi.load_dict(rig_dict(table))
        assert all(
            a['name'] == b['name'] and a['profile'] == b['profile'] and np.allclose(a['position'], b['position'])
            and np.allclose(a['direction'], b['direction'], atol=1e-6)
            for a, b in zip(from_table.fixtures(), from_xml.fixtures()))
    params = mi.traverse(mi.load_file(str(xml)))
    assert np.allclose(np.array(params['rig.power']), [0, 300])
    assert np.allclose(np.array(params['rig.field_angle']), [26, 0])
    with pytest.raises(ValueError, match="fixture 'x'.*exactly one of direction and target"):
        rig_dict([dict(name='x', position=[0, 0, 1])])
    with pytest.raises(ValueError, match='unique'):
        rig_dict([dict(name='x', position=[0, 0, 1], target=[0, 0, 0])] * 2)


@pytest.mark.parametrize('integrator', ['path', 'prb'])
def test_forward_backward_and_finite_differences_agree(variant_llvm, integrator):
    """d/d (one fixture's field angle, another's translation) of a weighted image mean: forward = backward = FD.

    Reference: central finite differences of primal renders with the same seed. Where two beams'
    tails overlap the choice of fixture is random and the derivative of the chosen one over its
    detached p_i is right in expectation only: 64 spp keep that noise near 1% (at 8 spp one seed
    gave 9%).
    """
    from mi_quadspot.emitters.quadrig import rig_dict
    res, spp = 48, 64
    entry = rig_dict(separated_fixtures(4, field=30.0))
    entry['sampler'] = 'exact'
    scene = mi.load_dict(ortho_scene(entry, integrator, res, spp))
    params = mi.traverse(scene)
    base_angle = mi.Float(params['rig.field_angle'])
    base_matrix = mi.Matrix4f(params['rig.to_world'].matrix)
    onehot = lambda k: mi.Float(np.eye(4)[k])
    weight = mi.TensorXf(np.random.default_rng(4).uniform(0.5, 1.5, (res, res, 3)).astype(np.float32))
    paths = ['angle'] + (['translate'] if integrator == 'path' else [])  # prb: see test_gradients.POSITION_BLIND

    def set_params(t):
        params['rig.field_angle'] = base_angle + t.get('angle', 0.0) * onehot(1)
        m = mi.Matrix4f(base_matrix)
        m[0, 3] = m[0, 3] + t.get('translate', 0.0) * onehot(2)
        params['rig.to_world'] = mi.AffineTransform4f(m)
        params.update()

    def functional(image):
        return dr.mean((image * weight).array)

    results = {}
    for name in paths:
        t = {name: mi.Float(0.0)}
        dr.enable_grad(t[name])
        set_params(t)
        f = functional(mi.render(scene, params, seed=3, seed_grad=5))
        dr.forward(t[name])
        forward = dr.grad(f)[0]
        t = {name: mi.Float(0.0)}
        dr.enable_grad(t[name])
        set_params(t)
        f = functional(mi.render(scene, params, seed=3, seed_grad=5))
        dr.backward(f)
        backward = dr.grad(t[name])[0]
        h = 0.05 if name == 'angle' else 0.004
        values = []
        for sign in (1, -1):
            set_params({name: sign * h})
            values.append(float(functional(mi.render(scene, seed=5))[0]))
        fd = (values[0] - values[1]) / (2 * h)
        results[name] = (forward, backward, fd)
        err = max(abs(forward - fd), abs(backward - fd)) / abs(fd)
        assert np.isfinite([forward, backward, fd]).all() and abs(fd) > 0 and err < 0.03, \
            f'{integrator} d/d {name}: forward {forward:.6g}, backward {backward:.6g}, FD {fd:.6g}'


def test_cutoff_angle_derivative_carries_the_moving_step(variant_llvm):
    """d/d cutoff_angle of a rig fixture whose cutoff cuts its beam at D > 0: forward = backward = FD within 1%.

    Reference: central finite differences with a step of 0.2 degrees across the moving step, at
    256 x 256 pixels and 64 spp (as for a single quadspot in test_gradients). The warn profile's D
    inside the cone does not depend on the cutoff: AD through D alone gives 0, the step's
    boundary term (quadspot.cutoff_edge) all of it.
    """
    from mi_quadspot.emitters.quadrig import rig_dict
    res, spp, h = 256, 64, 0.2
    entry = rig_dict([dict(name='cut', position=[0.1, 0.0, 1.5], target=[0.0, 0.0, 0.0], profile='warn',
                           beam_angle=24.0, cutoff_angle=44.0, intensity=3.0),
                      dict(name='other', position=[-0.7, -0.7, 1.0], target=[-0.7, -0.7, 0.0], field_angle=20.0)])
    entry['sampler'] = 'exact'
    scene = mi.load_dict(ortho_scene(entry, 'path', res, spp))
    params = mi.traverse(scene)
    base = mi.Float(params['rig.cutoff_angle'])
    weight = mi.TensorXf(np.random.default_rng(5).uniform(0.5, 1.5, (res, res, 3)).astype(np.float32))

    def set_angle(t):
        params['rig.cutoff_angle'] = base + t * mi.Float([1.0, 0.0])
        params.update()

    def functional(image):
        return dr.mean((image * weight).array)
    t = mi.Float(0.0)
    dr.enable_grad(t)
    set_angle(t)
    f = functional(mi.render(scene, params, seed=3))
    dr.forward(t)
    forward = dr.grad(f)[0]
    t = mi.Float(0.0)
    dr.enable_grad(t)
    set_angle(t)
    dr.backward(functional(mi.render(scene, params, seed=3)))
    backward = dr.grad(t)[0]
    values = []
    for sign in (1, -1):
        set_angle(mi.Float(sign * h))
        values.append(float(functional(mi.render(scene, seed=5))[0]))
    fd = (values[0] - values[1]) / (2 * h)
    err = max(abs(forward - fd), abs(backward - fd)) / abs(fd)
    assert np.isfinite([forward, backward, fd]).all() and abs(fd) > 0 and err < 0.01, \
        f'd/d cutoff_angle: forward {forward:.6g}, backward {backward:.6g}, FD {fd:.6g}'


def test_exr_metadata_lists_every_fixture(variant_llvm, ies_file):
    """The EXR header (``scene.emitter_metadata``) has one entry per fixture with its profile, position and direction.

    Reference: the fixtures as the test wrote them.
    """
    from mi_quadspot.scene import emitter_metadata
    scene = mi.load_dict(scene_dict(rig(mixed_fixtures(ies_file)), res=8, spp=1))
    entries = emitter_metadata(scene)
    assert sorted(entries) == sorted(f'emitter.rig.{name}' for name in mixed_fixtures(ies_file))
    assert entries['emitter.rig.hard'].startswith('profile=hard') and 'beam_angle=30' in entries['emitter.rig.hard']
    assert "position=-0.3 0.2 1.5" in entries["emitter.rig.hard"]
