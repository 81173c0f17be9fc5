"""Validation of the ``quadrig`` emitter: the same images as separate quadspots, selection probabilities, kernels, derivatives.

References: the same fixtures as separate ``quadspot`` emitters in the same
scene (means of independent renders, compared within their standard errors
from independent seeds); Mitsuba's integrators (``path``, ``ptracer``,
``volpath`` in a homogeneous medium) and its ``constant`` and ``area``
emitters; the exact per-point selection for the light tree's probabilities
(sums to 1, positive wherever the exact one is) and the frequencies of
sampled choices; Dr.Jit's kernel history; central finite differences.
"""

import json
import math
from pathlib import Path

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

Z_MAX = 4.5  # |difference| / standard error allowed: a false alarm is rarer than 1 in 10^5 per value

IES_TEXT = """IESNA:LM-63-2002
[TEST] synthetic rotationally symmetric spot for the quadrig tests
TILT=NONE
1 1000 1 7 1 1 2 0 0 0
1 1 10
0 8 16 24 32 40 48
0
1000 950 700 400 150 30 0
"""


def look_at(origin, target):
    up = [0, 1, 0] if origin[:2] == target[:2] else [0, 0, 1]
    return mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target), up=up)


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


def scene_dict(emitters, integrator='path', res=24, spp=16, medium=False, extra=None):
    """A white diffuse 2 x 2 plane seen by a perspective camera (ptracer needs one) under ``emitters``."""
    sensor = {'type': 'perspective', 'fov': 45.0,
              'to_world': mi.ScalarTransform4f().look_at(origin=[0, -0.8, 3.5], target=[0, 0, 0], up=[0, 1, 0]),
              'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'},
                       'pixel_format': 'rgb'},
              'sampler': {'type': 'independent', 'sample_count': spp}}
    scene = {'type': 'scene', 'integrator': {'type': integrator}, 'sensor': sensor,
             'plane': {'type': 'rectangle', 'bsdf': {'type': 'diffuse'}}}
    if medium:  # the camera inside haze: single scattering shows the beams
        scene['integrator']['max_depth'] = 3
        sensor['medium'] = {'type': 'homogeneous', 'sigma_t': 0.4, 'albedo': 0.9}
    scene.update(emitters)
    scene.update(extra or {})
    return scene


def rig(fixtures, **params):
    return {'rig': {'type': 'quadrig', **params, **fixtures}}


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
    fixtures), or the fixtures as separate quadspots of one scene (40); standard errors from 8
    independent seeds each. 8: every profile, a measured file, a gobo, power (one tree cluster);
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
    if count == 8:
        b = sum_of_single_lights(fixtures, range(100, 108), spp, integrator=integrator, medium=medium)
    else:  # 40 single-light scenes would compile 40 kernels: the fixtures as emitters of one scene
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


def _reference_points(count, seed):
    """Interactions at random points in the rig's space: half with a random normal, half without (a medium)."""
    rng = np.random.default_rng(seed)
    it = dr.zeros(mi.Interaction3f, count)
    p = rng.uniform([-2.5, -2.5, -0.2], [2.5, 2.5, 3.0], (count, 3))
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n[count // 2:] = 0
    it.p = mi.Point3f(*[mi.Float(p[:, k]) for k in range(3)])
    it.n = mi.Normal3f(*[mi.Float(n[:, k]) for k in range(3)])
    return it


def _selection_table(emitter, it):
    """(count x fixtures) NumPy table of ``selection_pdf``."""
    n = len(emitter.fixture_names())
    return np.stack([np.array(emitter.selection_pdf(it, dr.opaque(mi.UInt32, i, dr.width(it.p))),
                              dtype=np.float64) for i in range(n)], axis=1)


def _random_rig(count, seed, sampler):
    """A rig (rig_dict) of :func:`_random_rows` with ``sampler``."""
    from mi_quadspot.emitters.quadrig import rig_dict
    out = rig_dict(_random_rows(count, seed))
    out['sampler'] = sampler
    return out


def _random_rows(count, seed):
    """``count`` fixtures of mixed profiles and widths at 1.5-2.5 above the plane, aimed into [-1, 1]^2."""
    rng = np.random.default_rng(seed)
    kinds = [dict(profile='soft', field_angle=20.0), dict(profile='hard', beam_angle=40.0),
             dict(profile='dual', beam_angle=12.0, field_angle=25.0), dict(profile='warn', exponent=30.0, cutoff_angle=60.0)]
    rows = []
    for i in range(count):
        rows.append(dict(name=f'f{i}', position=rng.uniform([-1, -1, 1.5], [1, 1, 2.5]).tolist(),
                         target=rng.uniform([-1, -1, 0], [1, 1, 0]).tolist(),
                         intensity=float(rng.uniform(0.5, 2)), **kinds[i % len(kinds)]))
    return rows


def test_tree_probabilities_cover_the_exact_ones(variant_llvm):
    """Exact: sum of p_i = 1 where any beam reaches; tree (``bvh``): p_i > 0 wherever the exact p_i > 0, sum at most 1.

    Reference: the exact per-point selection, whose p_i is the fixture's contribution.
    """
    tree = mi.load_dict(_random_rig(40, 1, 'bvh'))
    exact = mi.load_dict(_random_rig(40, 1, 'exact'))
    it = _reference_points(400, 2)
    p_tree, p_exact = _selection_table(tree, it), _selection_table(exact, it)
    lit = p_exact.sum(axis=1) > 0
    assert lit.sum() > 100 and (~lit).sum() > 10, f'{lit.sum()} of 400 points lit: a poor test'
    assert np.all(np.abs(p_exact[lit].sum(axis=1) - 1) < 1e-4)
    # The tree's walk may end where a node's bound reaches the point but none of its fixtures does
    # (pbrt-v4's BVHLightSampler returns no light there): its probabilities sum to at most 1.
    sums = p_tree[lit].sum(axis=1)
    assert np.all(sums <= 1 + 1e-4) and np.all(sums > 0), (sums.min(), sums.max())
    assert np.all(p_tree[p_exact > 0] > 0), 'the tree gives zero probability to a fixture that lights the point'
    # Outside every beam the tree gives most fixtures no samples at all.
    assert np.mean(p_tree[p_exact == 0] == 0) > 0.5


def _attached_rig(count, seed, sampler='grid'):
    """The random rig (``grid`` sampler) in the test scene, with the scene's box (the 2 x 2 plane) given."""
    from mi_quadspot.emitters.quadrig import attach_scene
    entry = _random_rig(count, seed, sampler)
    scene = mi.load_dict(scene_dict({'rig': entry}, res=8, spp=1))
    attach_scene(scene)
    return scene.emitters()[0]


def _plane_points(count, seed):
    """Interactions on the 2 x 2 plane (the scene's box): half with the plane's normal, half without."""
    rng = np.random.default_rng(seed)
    it = dr.zeros(mi.Interaction3f, count)
    p = rng.uniform([-1, -1, 0], [1, 1, 0], (count, 3))
    it.p = mi.Point3f(*[mi.Float(p[:, k]) for k in range(3)])
    it.n = mi.Normal3f(0, 0, dr.select(dr.arange(mi.UInt32, count) < count // 2, 1.0, 0.0))
    return it


def test_grid_probabilities_equal_the_exact_ones_in_the_scene_box(variant_llvm):
    """With the scene's box given, the ``grid`` sampler's p_i on the plane is the exact selection's.

    Reference: the exact per-point selection over all 40 fixtures (each cell lists every fixture
    that can light it, so the choice within the cell is the exact one); off the plane the tree's
    probabilities still cover the exact ones.
    """
    grid = _attached_rig(40, 1)
    exact = mi.load_dict(_random_rig(40, 1, 'exact'))
    it = _plane_points(400, 4)
    p_grid, p_exact = _selection_table(grid, it), _selection_table(exact, it)
    lit = p_exact.sum(axis=1) > 0
    assert lit.sum() > 300, f'{lit.sum()} of 400 points lit: a poor test'
    assert np.all(np.abs(p_grid - p_exact) <= 1e-4 * np.maximum(p_exact, 1e-3)), np.abs(p_grid - p_exact).max()
    off = _reference_points(400, 2)  # mostly above or below the plane: the tree
    p_tree, p_exact = _selection_table(grid, off), _selection_table(exact, off)
    assert np.all(p_tree[p_exact > 0] > 0) and np.all(p_tree.sum(axis=1) <= 1 + 1e-4)


def test_auto_sampler_takes_the_grid_once_the_scene_box_is_known(variant_llvm):
    """``sampler="auto"``: exact for a rig of 40 alone, the resampled grid (``resampled``, was ``tree``) once attach_scene gave the box.

    Reference: the rule documented for ``EXACT_MAX_FIXTURES`` and ``GRID_MIN_FIXTURES``.
    """
    from mi_quadspot.emitters.quadrig import attach_scene
    entry = _random_rig(40, 1, 'auto')
    assert 'sampler = exact' in str(mi.load_dict(entry))
    scene = mi.load_dict(scene_dict({'rig': entry}, res=8, spp=1))
    assert attach_scene(scene) == 1 and 'sampler = resampled' in str(scene.emitters()[0])


def test_point_outside_every_beam_gets_no_fixture_and_inside_one_beam_gets_it(variant_llvm):
    """Three narrow beams apart on the plane: between them no fixture is chosen; inside one, that one always.

    Reference: the beams' geometry (10 degree field angles from 2 m: footprints of radius 0.18 m
    around (+-0.6, 0) and (0, 0.6)); the tree (no scene box, one cluster) and the grid alike.
    """
    from mi_quadspot.emitters.quadrig import attach_scene
    targets = {'a': [-0.6, 0.0, 0.0], 'b': [0.6, 0.0, 0.0], 'c': [0.0, 0.6, 0.0]}
    fixtures = {k: {'type': 'quadspot', 'field_angle': 10.0, 'to_world': look_at([t[0], t[1], 2.0], t)}
                for k, t in targets.items()}
    scene = mi.load_dict(scene_dict(rig(fixtures, sampler='grid'), res=8, spp=1))
    tree = mi.load_dict(rig(fixtures, sampler='bvh')['rig'])
    assert attach_scene(scene) == 1
    for emitter, what in ((scene.emitters()[0], 'grid'), (tree, 'tree')):
        dark = _one_point(0.0, -0.5, 0.0)
        assert np.all(_selection_table(emitter, dark) == 0), what
        _, prob, valid = emitter.select_fixture(dark, mi.Float(0.3))
        assert not bool(valid[0]) and float(prob[0]) == 0.0, what
        inside = _one_point(0.62, 0.03, 0.0)
        assert np.array_equal(_selection_table(emitter, inside)[0], [0.0, 1.0, 0.0]), what
        index, prob, valid = emitter.select_fixture(_points_at(0.62, 0.03, 64),
                                                    dr.arange(mi.Float, 64) / 64)
        assert np.all(np.array(valid)) and np.all(np.array(index) == 1) and np.all(np.array(prob) == 1.0), what


def _points_at(x, y, count):
    it = dr.zeros(mi.Interaction3f, count)
    it.p = mi.Point3f(x, y, 0.0)
    it.n = mi.Normal3f(0, 0, 1)
    return it


def test_light_grid_cells_list_every_fixture_that_lights_them():
    """Every point of the box lies in a cell that lists every fixture whose outer cone holds it.

    Reference: the cones themselves (angle between the beam axis and the point <= theta_e), at
    20000 random points of a 3D box and of a flat one (a floor). No variant: the NumPy test of pairs.
    """
    _check_grid_lists()


def test_light_grid_lists_every_fixture_in_a_jit_variant(variant_llvm):
    """The same in ``llvm_ad_rgb``, where the (fixture, cell) pairs are tested in Dr.Jit (float32, widened).

    Reference: the cones themselves, in float64 NumPy, as above.
    """
    _check_grid_lists()


def _check_grid_lists():
    from mi_quadspot.emitters.selection.grid import build_light_grid
    rng = np.random.default_rng(7)
    n = 60
    positions = rng.uniform([-5, -5, 3], [5, 5, 6], (n, 3))
    axes = rng.uniform([-5, -5, 0], [5, 5, 0], (n, 3)) - positions
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    theta_e = rng.uniform(0.05, 0.6, n)
    for lo, hi in (([-5, -5, 0], [5, 5, 2]), ([-5, -5, 0], [5, 5, 0])):
        lo, hi = np.array(lo, float), np.array(hi, float)
        grid = build_light_grid(positions, axes, theta_e, (lo, hi), cells=500)
        p = rng.uniform(lo, hi, (20000, 3))
        cell = np.clip(np.floor((p - grid['lo']) / grid['size']).astype(int), 0, grid['res'] - 1)
        flat = cell[:, 0] + grid['res'][0] * (cell[:, 1] + grid['res'][1] * cell[:, 2])
        v = p[:, None, :] - positions[None, :, :]
        angle = np.arccos(np.clip(np.einsum('mnc,nc->mn', v, axes) / np.linalg.norm(v, axis=2), -1, 1))
        lit = angle <= theta_e
        assert lit.any(axis=1).mean() > 0.3, 'few points lit: a poor test'
        listed = np.zeros_like(lit)
        for k in np.unique(flat):
            members = grid['fixtures'][grid['start'][k]:grid['start'][k + 1]]
            rows = np.nonzero(flat == k)[0]
            listed[np.ix_(rows, members)] = True
        assert np.all(listed[lit]), f'{np.sum(lit & ~listed)} lit (point, fixture) pairs not listed'
        assert listed.sum() < 0.8 * listed.size, 'the cells list almost every fixture: no culling'


def test_cell_draws_follow_the_cell_distribution(variant_llvm):
    """Draws from a grid cell's list (guide table and cdf) have the frequencies of the cell's probabilities.

    Reference: the probabilities as differences of the stored cdf, and the weights they were made
    from (each listed fixture at least CELL_FLOOR of the largest: all can be drawn); binomial errors.
    """
    from mi_quadspot.emitters.selection.cells import CELL_FLOOR, CellDistribution
    emitter = _attached_rig(40, 1)
    grid = emitter.strategy('grid').grid
    families = grid.families
    start = np.array(grid.g['start'])[::families]
    cell = int(np.argmax(np.diff(start)))
    first, end = int(start[cell]), int(start[cell + 1])
    assert end - first >= 10, f'the longest list has {end - first} fixtures: a poor test'
    cdf = np.array(grid.g['cdf'])[first:end].astype(np.float64)
    pmf = np.diff(np.concatenate([[0.0], cdf]))
    assert cdf[-1] == 1.0 and np.all(pmf > 0) and pmf.min() >= 0.5 * CELL_FLOOR * pmf.max()
    count = 200000
    xi = dr.arange(mi.Float, count) / count + 0.5 / count
    fixture, prob = CellDistribution(None, None, grid).draw(mi.UInt32(first), mi.UInt32(end), xi, mi.Bool(True))
    valid = prob > 0
    drawn = np.array(grid.g['fixtures'])[first:end]
    assert np.all(np.array(valid))
    freq = np.array([np.mean(np.array(fixture) == j) for j in drawn])
    se = np.sqrt(pmf * (1 - pmf) / count) + 1e-12
    assert np.all(np.abs(freq - pmf) <= Z_MAX * se + 2.0 / count), np.abs(freq - pmf).max()
    by_fixture = dict(zip(drawn.tolist(), pmf.tolist()))
    assert np.allclose(np.array(prob), [by_fixture[j] for j in np.array(fixture)], rtol=1e-5)


def test_resampled_choice_estimates_the_exact_total(variant_llvm, monkeypatch):
    """Resampling a cell's draws: the mean of w_i / p_i at a point equals the exact sum of the w_i.

    Reference: the exact total over all 40 fixtures at the point (the rig's exact selection's
    normaliser), against the mean of 200000 resampled choices with its standard error; the
    estimator of unoccluded light is I_i D_i / r^2 / p_i, whose luminance this is.
    """
    from mi_quadspot.emitters.selection import Point, cells, reservoir
    monkeypatch.setattr(cells, 'CELL_EXACT_MAX', 0)
    emitter = _attached_rig(40, 1)
    resampled = emitter.strategy('resampled')
    imp = resampled.importance
    for x, y in ((0.1, -0.05), (-0.4, 0.3)):
        count = 200000
        it = _points_at(x, y, count)
        rng = np.random.default_rng(3)
        sample = mi.Point2f(mi.Float(rng.random(count)), mi.Float(rng.random(count)))
        index, prob = resampled.sample(Point.of(it), sample, mi.Bool(True))
        valid = prob > 0
        w = np.array(imp.exact(index, Point.of(it), valid))
        est = np.where(np.array(valid), w / np.where(np.array(valid), np.array(prob), 1.0), 0.0)
        one = _points_at(x, y, 1)
        total = float(reservoir.scan(imp, Point.of(one), mi.Bool(True), imp.all_fixtures(mi.Bool(True)))[0][0])
        lit = int((_selection_table(emitter, one)[0] > 0).sum())
        assert total > 0 and lit >= 3, f'{lit} fixtures light ({x}, {y}): a poor test'
        se = est.std() / math.sqrt(count)
        assert abs(est.mean() - total) <= Z_MAX * se, (x, y, est.mean(), total, se)
        assert est.std() < total, 'the resampled estimate is noisier than its mean'


@pytest.mark.parametrize('sampler', ['bvh', 'exact', 'grid'])
def test_sampled_choices_follow_selection_pdf(variant_llvm, sampler):
    """Frequencies of ``select_fixture`` at one point over 200000 samples match ``selection_pdf`` (binomial errors).

    Reference: the probabilities computed independently (the tree from its leaf up, exact from the
    totals, the grid from its cell's totals).
    """
    emitter = _attached_rig(40, 1) if sampler == 'grid' else mi.load_dict(_random_rig(40, 1, sampler))
    count = 200000
    it = dr.zeros(mi.Interaction3f, count)
    it.p = mi.Point3f(0.1, -0.05, 0.0)
    it.n = mi.Normal3f(0, 0, 1)
    index, prob, valid = emitter.select_fixture(it, dr.arange(mi.Float, count) / count + 0.5 / count)
    index = np.array(index)[np.array(valid)]
    freq = np.bincount(index, minlength=40) / count
    pdf = _selection_table(emitter, _one_point(0.1, -0.05, 0.0))[0]
    assert (pdf > 0).sum() >= 2, f'only {(pdf > 0).sum()} fixtures reach the point: a poor test'
    se = np.sqrt(pdf * (1 - pdf) / count) + 1e-12
    assert np.all(np.abs(freq - pdf) <= Z_MAX * se + 2.0 / count), (freq, pdf)
    chosen = np.array(prob)[np.array(valid)]
    assert np.allclose(chosen, pdf[index], rtol=1e-4), 'the probability returned with a choice differs from its pdf'


def _chi2_p_value(counts, expected):
    """Pearson's chi-square p-value of observed ``counts`` against ``expected`` frequencies, with
    Mitsuba's pooling of cells below 5 expected (``mi.math.chi2``, what ``mitsuba.chi2`` runs)."""
    order = np.argsort(expected)
    value, dof, _, _ = mi.math.chi2(mi.Float64(counts[order]), mi.Float64(expected[order]), 5)
    assert dof >= 1, 'too few degrees of freedom: a poor test'
    return 1.0 - mi.math_py.rlgamma(dof / 2, value / 2)


def _strategy_points():
    """A point on the plane (in the scene's box: a grid cell) and one in the air above it, without a
    normal (a medium point outside the box: the tree)."""
    return [(0.1, -0.05, 0.0, True), (0.2, 0.1, 0.6, False)]


def _points(x, y, z, surface, count):
    """``count`` interactions at one point, its coordinates opaque (one kernel for every point)."""
    it = dr.zeros(mi.Interaction3f, count)
    it.p = mi.Point3f(*[dr.opaque(mi.Float, v, count) for v in (x, y, z)])
    it.n = mi.Normal3f(0, 0, dr.opaque(mi.Float, 1.0 if surface else 0.0, count))
    return it


def test_every_strategy_samples_its_pmf(variant_llvm, monkeypatch):
    """Every light-selection strategy: sampled frequencies = ``pmf`` (chi-square), ``pmf`` sums to 1 where lit.

    Reference: Pearson's chi-square test with Mitsuba's pooling (``mi.math.chi2``) of 40000 choices
    per point against the strategy's own ``pmf`` (a bin for "no fixture", probability 1 - sum),
    the exact selection's pmf for the sums (exact, grid and the cell distribution give every
    lit point a fixture; the tree's walk may lose one, so its sum lies in (0, 1]), and for the
    resampled strategy, whose marginal has no closed form, unbiasedness: the mean of
    ``1{I = i} / pmf`` is 1 for every fixture ``i`` that lights the point (z-test).
    """
    from mi_quadspot.emitters.selection import Point, STRATEGIES, cells
    monkeypatch.setattr(cells, 'CELL_EXACT_MAX', 0)  # the resampled strategy resamples every cell
    emitter = _attached_rig(40, 1)
    strategies = {name: emitter.strategy(name) for name in STRATEGIES}
    grid = strategies['grid']
    strategies['cell_distribution'] = cells.CellDistribution(grid.importance, grid.tree, grid.grid)
    count, n = 40000, 40
    rng = np.random.default_rng(11)
    tested = set()
    for x, y, z, surface in _strategy_points():
        it, one = _points(x, y, z, surface, count), _points(x, y, z, surface, n)
        exact = np.array(strategies['exact'].pmf(Point.of(one), dr.arange(mi.UInt32, n), mi.Bool(True)))
        lit = exact > 0
        assert lit.sum() >= 3 and abs(exact.sum() - 1) < 1e-5, (x, y, z, lit.sum(), exact.sum())
        sample = mi.Point2f(mi.Float(rng.random(count)), mi.Float(rng.random(count)))
        for name, strategy in strategies.items():
            if name == 'cell_distribution' and not surface:
                continue  # draws from grid cells only
            index, prob = strategy.sample(Point.of(it), sample, mi.Bool(True))
            index, prob = np.array(index), np.array(prob, dtype=np.float64)
            chosen = prob > 0
            what = f'{name} at ({x}, {y}, {z})'
            if not strategy.marginal:
                with pytest.raises(NotImplementedError):
                    strategy.pmf(Point.of(one), dr.arange(mi.UInt32, n), mi.Bool(True))
                ratio = np.zeros((n, count))
                ratio[index[chosen], np.nonzero(chosen)[0]] = 1 / prob[chosen]
                mean, se = ratio.mean(axis=1), ratio.std(axis=1) / math.sqrt(count)
                assert np.all(np.isfinite(mean)) and np.all(np.abs(mean[lit] - 1) <= Z_MAX * se[lit] + 1e-3), \
                    (what, mean[lit], se[lit])
                assert np.all(mean[~lit] == 0), f'{what}: a fixture that does not light the point is chosen'
                tested.add(name)
                continue
            pmf = np.array(strategy.pmf(Point.of(one), dr.arange(mi.UInt32, n), mi.Bool(True)), dtype=np.float64)
            total = pmf.sum()
            if name == 'bvh' or (name == 'grid' and not surface):
                assert 0 < total <= 1 + 1e-5 and np.all(pmf[lit] > 0), (what, total)
            else:
                assert abs(total - 1) < 1e-5 and np.all(pmf[lit] > 0), (what, total)
            assert np.allclose(prob[chosen], pmf[index[chosen]], rtol=1e-4), f'{what}: sample and pmf disagree'
            counts = np.append(np.bincount(index[chosen], minlength=n), (~chosen).sum()).astype(np.float64)
            expected = np.append(pmf, max(1 - total, 0.0)) * count
            assert not np.any((expected == 0) & (counts > 0)), f'{what}: samples where the pmf is 0'
            p_value = _chi2_p_value(counts, expected)
            assert p_value > 1e-4, f'{what}: chi-square p-value {p_value:.3g}'
            tested.add(name)
    assert tested == set(strategies), tested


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


def _one_point(x, y, z):
    it = dr.zeros(mi.Interaction3f, 1)
    it.p = mi.Point3f(x, y, z)
    it.n = mi.Normal3f(0, 0, 1)
    return it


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


# ---------------------------------------------------------------------------
# Derivatives and fitting.
# ---------------------------------------------------------------------------

def separated_fixtures(count=8, field=24.0):
    """``count`` soft spots on a ring, 1.5 above the plane, whose beams do not overlap (each point: one fixture)."""
    from mi_quadspot.emitters.quadrig import rig_dict
    rows = []
    for i in range(count):
        a = 2 * math.pi * i / count
        target = [0.62 * math.cos(a), 0.62 * math.sin(a), 0.0]
        rows.append(dict(name=f's{i}', position=[target[0] * 0.8, target[1] * 0.8, 1.5], target=target,
                         field_angle=field, intensity=2.0 + 0.2 * i))
    return rows


def ortho_scene(rig_entry, integrator, res, spp):
    return {'type': 'scene', 'integrator': {'type': integrator},
            'sensor': {'type': 'orthographic',
                       'to_world': mi.ScalarTransform4f().look_at(origin=[0, 0, 5], target=[0, 0, 0], up=[0, 1, 0]),
                       'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'},
                                'pixel_format': 'rgb'},
                       'sampler': {'type': 'independent', 'sample_count': spp}},
            'plane': {'type': 'rectangle', 'bsdf': {'type': 'diffuse'}}, 'rig': rig_entry}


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


def test_light_tree_nodes_bound_their_fixtures():
    """Every node's box holds its fixtures' positions and its cone their beam axes and outer cones.

    Reference: the fixtures themselves (positions, axes, cone angles), node by node.
    """
    from mi_quadspot.emitters.selection.bvh import TREE_CLUSTER, build_light_tree
    rng = np.random.default_rng(3)
    n = 97
    positions = rng.uniform(-5, 5, (n, 3))
    axes = rng.normal(size=(n, 3)) + [0, 0, -2]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    theta_e = rng.uniform(0.05, 0.6, n)
    tree = build_light_tree(positions, axes, theta_e, rng.uniform(1, 2, n))
    assert sorted(tree['order'].tolist()) == list(range(n))
    for node in range(2 * n - 1):
        members = tree['order'][tree['first'][node]:tree['first'][node] + tree['count'][node]]
        assert np.all(positions[members] >= tree['bmin'][node] - 1e-9)
        assert np.all(positions[members] <= tree['bmax'][node] + 1e-9)
        assert tree['phi'][node] == pytest.approx(np.sum(tree['phi'][tree['leaves'][tree['first'][node]:tree['first'][node] + tree['count'][node]]]))
        if tree['cos_e'][node] > -2:  # not the whole sphere: axis cone plus widest outer cone
            theta_o = math.atan2(tree['sin_o'][node], tree['cos_o'][node])
            spread = np.arccos(np.clip(axes[members] @ tree['axis'][node], -1, 1))
            assert np.all(spread <= theta_o + 1e-6)
            assert math.acos(tree['cos_e'][node]) >= theta_e[members].max() - 1e-9
        if tree['fixture'][node] >= 0:
            assert tree['count'][node] == 1 and tree['leaf_of'][tree['fixture'][node]] == node
    for i in range(n):  # the cluster holds the fixture and is the highest node of at most TREE_CLUSTER
        c = tree['cluster_of'][i]
        assert i in tree['order'][tree['first'][c]:tree['first'][c] + tree['count'][c]]
        assert tree['count'][c] <= TREE_CLUSTER and (c == 0 or tree['count'][tree['parent'][c]] > TREE_CLUSTER)


def test_info_describes_every_fixture_of_a_rig_file(capsys):
    """``quadspot info --scene scenes/rig.xml --json`` lists each nested quadspot with its position.

    Reference: the scene file itself, read with the standard library's XML parser (the nested
    emitters and their ``lookat`` origins).
    """
    import xml.etree.ElementTree as ET
    from mi_quadspot import cli
    path = Path(__file__).resolve().parent.parent / 'scenes' / 'rig.xml'
    rig = next(e for e in ET.parse(path).getroot().iter('emitter') if e.get('type') == 'quadrig')
    children = {e.get('name'): e for e in rig.findall('emitter')}
    assert cli.main(['info', '--scene', str(path), '--json']) == 0
    lights = {light['name']: light for light in json.loads(capsys.readouterr().out)['lights']}
    assert sorted(lights) == sorted(f"{rig.get('id')}.{name}" for name in children)
    for name, child in children.items():
        origin = [float(v) for v in child.find('transform/lookat').get('origin').split(',')]
        got = lights[f"{rig.get('id')}.{name}"]['position']
        assert np.allclose(got, origin, atol=1e-5), (name, got, origin)
