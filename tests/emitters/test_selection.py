"""The rig's light selection (mi_quadspot.emitters.selection): every strategy samples its pmf; grid, tree, cells.

References: ``mitsuba.math.chi2`` (sampled frequencies against each strategy's pmf); the exact
contributions I_i D_i(w) cos / r^2 computed here; the cones written by the test.
"""

import math

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from support_quadrig import Z_MAX, _random_rig, _random_rows, look_at, rig, scene_dict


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


def _one_point(x, y, z):
    it = dr.zeros(mi.Interaction3f, 1)
    it.p = mi.Point3f(x, y, z)
    it.n = mi.Normal3f(0, 0, 1)
    return it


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


def _updated_rows(rows, seed, zoom, move, only=None):
    """``rows`` with other intensities, with ``zoom`` other angles (the same profiles), with ``move``
    other aims too; zoom and move of the rows ``only`` (indices; None: all)."""
    rng = np.random.default_rng(seed)
    out = []
    for k, row in enumerate(rows):
        row = dict(row, intensity=float(rng.uniform(0.1, 3)))
        factor = float(rng.uniform(0.8, 1.1))  # one zoom per fixture: each profile's limits still hold
        if only is not None and k not in only:
            zoom_k = move_k = False
        else:
            zoom_k, move_k = zoom, move
        for key in ('field_angle', 'beam_angle', 'exponent'):
            if key in row and zoom_k:
                row[key] = row[key] * factor
        if move_k:
            row['target'] = rng.uniform([-1, -1, 0], [1, 1, 0]).tolist()
            row['position'] = (np.array(row['position']) + rng.uniform(-0.2, 0.2, 3)).tolist()
        out.append(row)
    return out


def _cell_pmfs(grid):
    """(keys ``cell * 2^16 + fixture``, sorted, and their probabilities) of the light grid's cell
    distributions (the steps of each cell's cdf)."""
    start = np.array(grid.g['start'])[::grid.families]
    entries = int(start[-1])
    fixtures, cdf = np.array(grid.g['fixtures'])[:entries], np.array(grid.g['cdf'], dtype=np.float64)[:entries]
    cell = np.repeat(np.arange(len(start) - 1), np.diff(start))
    below = np.concatenate([[0.0], cdf[:-1]])
    below[start[:-1][np.diff(start) > 0]] = 0.0
    keys = cell * 65536 + fixtures
    order = np.argsort(keys)
    return keys[order], (cdf - below)[order]


def test_an_updated_rig_selects_as_one_built_with_its_final_values(variant_llvm):
    """A rig updated in place by ``params.update()`` (intensities, then angles, then every aim) chooses its
    fixtures with the pmf of a rig built fresh from the final table, for every marginal strategy; last, a
    third of the fixtures zoomed and moved, the others kept (the grid updates only the moved fixtures'
    pairs and weights and merges them with the kept ones: LightGrid.update).

    Reference: an independent rig loaded from the final rows (rig_dict) and attached; its values are
    what the updated rig is given. ``exact`` and ``grid`` (the cells' lists and exact choice) match it
    everywhere; the cells' distributions (the resampled strategy's proposals) match it entry by entry;
    ``bvh`` matches it after the intensity and angle updates (the tree's topology depends on positions and
    axes only, so its refit bounds are the fresh build's) and after the move keeps covering the exact
    pmf (a refit tree of the old topology: another tree, as unbiased).
    """
    from mi_quadspot.emitters.quadrig import attach_scene, rig_dict
    from mi_quadspot.emitters.selection import Point

    def attached(rows):
        entry = dict(rig_dict(rows), sampler='grid')
        scene = mi.load_dict(scene_dict({'rig': entry}, res=8, spp=1))
        attach_scene(scene)
        return scene.emitters()[0], mi.traverse(scene)

    rows = _random_rows(40, 1)
    rig_a, params = attached(rows)
    n = 40

    def every_fixture(it):  # each point once per fixture, in one wide call
        out = dr.zeros(mi.Interaction3f, dr.width(it.p) * n)
        at = dr.arange(mi.UInt32, dr.width(out.p)) // n
        out.p, out.n = dr.gather(mi.Point3f, it.p, at), dr.gather(mi.Normal3f, it.n, at)
        return out
    plane, air = every_fixture(_plane_points(300, 5)), every_fixture(_reference_points(300, 6))

    def pmfs(rig, name, it):
        index = dr.arange(mi.UInt32, dr.width(it.p)) % n
        return np.array(rig.strategy(name).pmf(Point.of(it), index, mi.Bool(True)), dtype=np.float64).reshape(-1, n)
    some = set(range(0, n, 3))
    for step, (zoom, move, only) in enumerate(((False, False, None), (True, False, None), (True, True, None),
                                               (True, True, some))):
        # (The partial move from the last step's rows: the other fixtures keep their cones.)
        final = _updated_rows(rows if only is None else final, 10 + step, zoom, move, only)
        grid_before = rig_a.m_grid
        fresh, fresh_params = attached(final)
        keys = [k for k in fresh_params.keys() if k.startswith('rig.')]
        assert {'rig.intensity', 'rig.to_world', 'rig.field_angle'} <= set(keys)
        for key in keys:
            if move or key != 'rig.to_world':
                params[key] = type(fresh_params[key])(fresh_params[key])
        params.update()
        # (Out of the box the grid walks the tree: after the move, the plane only.)
        for name, where in [('exact', (plane, air)), ('grid', (plane,) if move else (plane, air))] + \
                ([] if move else [('bvh', (plane, air))]):
            for it in where:
                a, b = pmfs(rig_a, name, it), pmfs(fresh, name, it)
                assert (b.sum(axis=1) > 0).sum() > 50, f'{name}: few lit points, a poor test'
                assert np.all(np.abs(a - b) <= 1e-4 * np.maximum(b, 1e-2)), (step, name, np.abs(a - b).max())
        (keys_a, cells_a), (keys_b, cells_b) = _cell_pmfs(rig_a.m_grid), _cell_pmfs(fresh.m_grid)
        assert np.array_equal(keys_a, keys_b) and len(keys_a) > 100
        assert np.max(np.abs(cells_a - cells_b)) < 1e-5
        # Each cell's list equal to the fresh build's, entry by entry in the lists' order (by family,
        # fixture); the intensities reweighed and the partial move updated in place, the zoom and move
        # of every fixture built anew.
        assert np.array_equal(rig_a.m_grid.grid['start'], fresh.m_grid.grid['start'])
        assert np.array_equal(rig_a.m_grid.grid['fixtures'], fresh.m_grid.grid['fixtures'])
        assert (rig_a.m_grid is grid_before) == (not zoom or only is not None), step
        if move:
            exact = pmfs(rig_a, 'exact', air)
            for name in ('bvh', 'grid'):
                tree = pmfs(rig_a, name, air)
                assert np.all(tree[exact > 0] > 0) and np.all(tree.sum(axis=1) <= 1 + 1e-4), name
