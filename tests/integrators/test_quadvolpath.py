"""quadvolpath: equi-angular sampling toward the beams, validated as a paper's validation section.

References, each independent of the code under test:
- single scattering from one soft and one hard quadspot in homogeneous isotropic haze against
  the single-scattering integral along each ray, computed here by Gauss-Legendre quadrature
  (``references.integrate``) with the profile and tau from the paper's closed forms
  (``references.Reference``: eqs. 3, 8, 12, 15);
- Mitsuba's own ``volpath`` on the same scene (a rig and separate quadspots, an area light, HG
  phase, albedo 0.8, a floor inside the medium; homogeneous and grid media): totals and block
  means agree within 4.5 standard errors (per-seed spread); and quadvolpath with the hazy stage
  plots' stratified pixel sampler against itself with Mitsuba's ``independent``;
- the segment selection: sampled frequencies against the evaluated pmf (chi-square), the pmf
  summing to 1 over the table, and a positive pmf for every fixture whose cone (tested point
  by point, ``(x - p) . a >= cos |x - p|``) reaches the segment.
A NaN or negative pixel fails every render test.
"""

import math

import numpy as np
import pytest

from references import Reference, chi2_sf, integrate


mi = pytest.importorskip('mitsuba')


dr = pytest.importorskip('drjit')

from mi_quadspot.stage.scene import HAZE_SAMPLER  # noqa: E402


SIGMA_T, ALBEDO = 0.2, 0.5


def _T():
    return mi.ScalarTransform4f()


def _spot(profile, field_angle, intensity, origin, target):
    return {'type': 'quadspot', 'profile': profile, 'field_angle': field_angle,
            'intensity': {'type': 'rgb', 'value': intensity},
            'to_world': _T().look_at(origin=origin, target=target, up=[0, 1, 0])}


def _single_scattering_reference(profile, field_angle, intensity, light, target, o, d):
    """L = int_0^inf e^{-sigma_t t} sigma_s (1 / 4 pi) I D(rho) / r^2 e^{-sigma_t r} dt (isotropic phase)."""
    ref = Reference(profile, field_angle=field_angle)
    light, o, d = (np.asarray(v, np.float64) for v in (light, o, d))
    axis = np.asarray(target, np.float64) - light
    axis /= np.linalg.norm(axis)

    def f(t):
        x = o[:, None] + np.asarray(t).reshape(1, -1) * d[:, None]
        w = x - light[:, None]
        r = np.linalg.norm(w, axis=0)
        rho = axis @ w / r
        value = np.exp(-SIGMA_T * t.reshape(-1)) * SIGMA_T * ALBEDO / (4 * math.pi) * intensity * \
            ref.D(rho) / r ** 2 * np.exp(-SIGMA_T * r)
        return value.reshape(np.shape(t))
    return integrate(f, 0.0, 120.0, kinks=list(np.linspace(0, 120, 481)))


def _meters(rays, spp):
    """One radiance meter in the haze per ``(origin, direction)`` of ``rays``, ``spp`` samples."""
    return {f'm{i}': {'type': 'radiancemeter', 'origin': o, 'direction': d, 'medium': {'type': 'ref', 'id': 'haze'},
                      'sampler': {'type': 'independent', 'sample_count': spp},
                      'film': {'type': 'hdrfilm', 'width': 1, 'height': 1, 'rfilter': {'type': 'box'},
                               'pixel_format': 'rgb'}}
            for i, (o, d) in enumerate(rays)}


def _assert_meter_matches(scene, i, expected):
    """Meter ``i`` of ``scene`` over 8 seeds: finite, not negative, standard error below 3% of
    ``expected``, and within 4.5 standard errors plus 1e-4 (float32) of it."""
    values = np.array([np.array(mi.render(scene, sensor=i, seed=seed)).reshape(-1)[:3] for seed in range(8)])
    assert np.all(np.isfinite(values)) and np.all(values >= 0), values
    mean, se = values.mean(), values.mean(axis=1).std(ddof=1) / math.sqrt(len(values))
    assert expected > 0 and se < 0.03 * expected, (i, expected, se)
    assert abs(mean - expected) < 4.5 * se + 1e-4 * expected, (i, mean, expected, se)


RAYS = [([0.0, -6.0, 1.0], [0.0, 1.0, 0.0]),       # across the beam, 2 m below the light
        ([0.12, -6.0, 1.8], [0.0, 1.0, 0.0]),      # across it off the axis
        ([-3.0, -4.0, 0.2], [0.6, 0.8, 0.0]),      # diagonally near its foot
        ([0.0, -0.5, 0.0], [0.0, 0.3, 0.954])]     # up through the beam toward the light's side


@pytest.mark.parametrize('profile, field_angle, beam_samples', [('soft', 30.0, 1), ('hard', 20.0, 1),
                                                               ('soft', 30.0, 3)])
def test_single_scattering_matches_quadrature(variant_llvm, profile, field_angle, beam_samples):
    """Radiance meters along four rays through a quadspot's beam in homogeneous isotropic haze
    (sigma_t 0.2/m, albedo 0.5, max_depth 2, no surfaces) against the quadrature of the
    single-scattering integral: within 4.5 standard errors (8 seeds) and 1e-4 of it (float32:
    with one soft spot and no surfaces the estimate is nearly free of noise, its standard error
    1e-6 of the value), each below 3%; with one and with three equi-angular estimates per
    segment (``beam_samples``: their MIS weights)."""
    light, target, intensity = [0.0, 0.0, 3.0], [0.0, 0.0, 0.0], 20.0
    sensors = _meters(RAYS, 4096)
    scene = mi.load_dict({'type': 'scene',
                          'integrator': {'type': 'quadvolpath', 'max_depth': 2, 'beam_samples': beam_samples},
                          'haze': {'type': 'homogeneous', 'sigma_t': SIGMA_T, 'albedo': ALBEDO},
                          'spot': _spot(profile, field_angle, [intensity] * 3, light, target), **sensors})
    for i, (o, d) in enumerate(RAYS):
        d = list(np.asarray(d) / np.linalg.norm(d))
        _assert_meter_matches(scene, i, _single_scattering_reference(profile, field_angle, intensity, light,
                                                                     target, o, d))


#: Three quadspots (profile, field angle, intensity, position, target) whose beams one ray crosses.
SPOTS = [('soft', 30.0, 20.0, [0.0, 0.0, 3.0], [0.0, 0.0, 0.0]),
         ('hard', 20.0, 35.0, [0.0, 1.5, 3.5], [0.3, 1.2, 0.0]),
         ('soft', 12.0, 60.0, [0.0, 3.0, 2.5], [0.0, 3.2, 0.0])]


def test_single_scattering_of_several_beams_matches_quadrature(variant_llvm):
    """Two radiance meters whose rays cross the beams of three quadspots (soft and hard, 12 to 30
    degrees) in homogeneous isotropic haze, max_depth 2: against the sum of the three quadratures
    of the single-scattering integral, within 4.5 standard errors (8 seeds) and 1e-4, each below
    3%. Step 2 resamples one (fixture, distance) pair among candidates of different fixtures: the
    weights' mean is right only if each candidate's density is its fixture's pmf times its p_ea."""
    rays = [([0.0, -6.0, 1.0], [0.0, 1.0, 0.0]), ([0.2, -6.0, 1.6], [-0.03, 1.0, -0.1])]
    sensors = _meters(rays, 1024)
    spots = {f's{n}': _spot(profile, angle, [intensity] * 3, light, target)
             for n, (profile, angle, intensity, light, target) in enumerate(SPOTS)}
    scene = mi.load_dict({'type': 'scene', 'integrator': {'type': 'quadvolpath', 'max_depth': 2},
                          'haze': {'type': 'homogeneous', 'sigma_t': SIGMA_T, 'albedo': ALBEDO},
                          **spots, **sensors})
    for i, (o, d) in enumerate(rays):
        d = list(np.asarray(d) / np.linalg.norm(d))
        parts = [_single_scattering_reference(*spot, o, d) for spot in SPOTS]
        assert min(parts) > 0.05 * sum(parts), parts  # every beam counts on this ray
        _assert_meter_matches(scene, i, sum(parts))


def _stage(integrator, spp, grid, width=24, height=16, area=True, sampler='independent'):
    """Six rig fixtures, two separate quadspots (soft, hard), an area light (unless ``area=False``),
    a floor with the haze on both sides, HG g = 0.4, albedo 0.8, in a box of homogeneous or grid
    haze, camera inside; ``sampler``: the pixel sampler's type."""
    from mi_quadspot.emitters.quadrig import attach_scene, rig_dict
    T = _T()
    rng = np.random.default_rng(3)
    fixtures = [dict(name=f'f{i}', position=[rng.uniform(-4, 4), rng.uniform(-4, 4), 5.5],
                     target=[rng.uniform(-3, 3), rng.uniform(-3, 3), 0], field_angle=float(rng.uniform(8, 40)),
                     profile=['soft', 'hard', 'warn'][i % 3], intensity=[30, 25, 20]) for i in range(6)]
    if grid:
        density = np.random.default_rng(5).uniform(0, 1, (8, 8, 8, 1)).astype(np.float32)
        haze = {'type': 'heterogeneous', 'albedo': 0.8, 'scale': 0.3, 'phase': {'type': 'hg', 'g': 0.4},
                'sigma_t': {'type': 'gridvolume', 'grid': mi.VolumeGrid(density),
                            'to_world': T.translate([-10, -10, -1]).scale([20, 20, 12])}}
    else:
        haze = {'type': 'homogeneous', 'sigma_t': 0.1, 'albedo': 0.8, 'phase': {'type': 'hg', 'g': 0.4}}
    ref = {'type': 'ref', 'id': 'haze'}
    scene = mi.load_dict({
        'type': 'scene', 'integrator': integrator, 'haze': haze,
        'sensor': {'type': 'perspective', 'fov': 60, 'medium': ref,
                   'to_world': T.look_at(origin=[0, -7, 2], target=[0, 0, 1.5], up=[0, 0, 1]),
                   'sampler': {'type': sampler, 'sample_count': spp},
                   'film': {'type': 'hdrfilm', 'width': width, 'height': height, 'rfilter': {'type': 'box'}}},
        'box': {'type': 'cube', 'to_world': T.translate([0, 0, 5]).scale([10, 10, 6]), 'bsdf': {'type': 'null'},
                'interior': ref},
        'floor': {'type': 'rectangle', 'to_world': T.scale([6, 6, 1]), 'bsdf': {'type': 'diffuse'},
                  'interior': ref, 'exterior': ref},
        'rig': rig_dict(fixtures),
        'soft': _spot('soft', 25.0, [60, 50, 30], [2, -2, 5], [1, 0, 0]),
        'hard': _spot('hard', 15.0, [80, 40, 20], [-2, -2, 5], [0, 0, 0]),
        **({'area': {'type': 'rectangle', 'to_world': T.translate([2, 2, 4]).rotate([1, 0, 0], 180).scale(0.5),
                     'emitter': {'type': 'area', 'radiance': {'type': 'rgb', 'value': [3, 3, 4]}}}} if area else {})})
    attach_scene(scene)
    return scene


def _renders(scene, seeds, offset):
    images = np.array([np.array(mi.render(scene, seed=offset + s)) for s in range(seeds)])
    assert np.all(np.isfinite(images)) and np.all(images >= 0), 'NaN or negative pixel'
    return images


def _blocks(images):
    """(seeds, 5, channels): the means of 2 x 2 blocks of each render, and its total as a fifth."""
    s, h, w, c = images.shape
    b = images.reshape(s, 2, h // 2, 2, w // 2, c).mean(axis=(2, 4)).reshape(s, 4, c)
    return np.concatenate([b, images.mean(axis=(1, 2))[:, None]], axis=1)


def _z(ours, theirs):
    """Per block and channel, the difference of the two sets' means over their combined standard error."""
    a, b = _blocks(ours), _blocks(theirs)
    se = np.sqrt(a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b))
    return np.abs(a.mean(axis=0) - b.mean(axis=0)) / se


@pytest.mark.parametrize('grid, max_depth, area', [(False, 4, True), (True, 4, True), (False, 2, False)],
                         ids=['homogeneous', 'grid', 'beams-single-scattering'])
def test_matches_volpath(variant_llvm, grid, max_depth, area):
    """Mean image of quadvolpath (8 x 48 spp) against Mitsuba's volpath (8 x 192 spp), max_depth 4
    with the area light: the total and the means of 2 x 2 blocks, per channel, within 4.5
    combined standard errors.
    Also the beams alone at max_depth 2, where quadvolpath crosses the camera's segments without
    collisions (weight T: the floor behind the haze always reached) and equi-angular sampling
    alone counts the haze."""
    ours = _renders(_stage({'type': 'quadvolpath', 'max_depth': max_depth}, 48, grid, area=area), 8, 100)
    theirs = _renders(_stage({'type': 'volpath', 'max_depth': max_depth}, 192, grid, area=area), 8, 0)
    z = _z(ours, theirs)
    assert np.all(z < 4.5), z
    assert np.all(_blocks(ours).mean(axis=0) > 0)


def test_stage_sampler_changes_no_mean(variant_llvm):
    """The stratified pixel sampler of hazy stage plots (``stage.scene.HAZE_SAMPLER``): its correlated
    positions and dimensions change no mean. Reference: quadvolpath with Mitsuba's ``independent``
    sampler on the same beams in single scattering (checked against volpath above); the total and
    block means within 4.5 combined standard errors (8 x 48 spp each: measured, the largest z is
    1.4, and a 2% bias of either would put it at 13)."""
    ours = _renders(_stage({'type': 'quadvolpath', 'max_depth': 2}, 48, False, area=False, sampler=HAZE_SAMPLER),
                    8, 100)
    theirs = _renders(_stage({'type': 'quadvolpath', 'max_depth': 2}, 48, False, area=False), 8, 0)
    z = _z(ours, theirs)
    assert np.all(z < 4.5), z


def _check_segment_pmf(table, cones, segments, n, lost=False):
    """pmf summing to 1 (``lost = False``; else to at most 1, the rest the walk's probability of
    no fixture, drawn as pmf 0), positive for every fixture whose cone reaches a segment (2001
    points checked one by one), and the frequencies of both of select's draws against pmf
    (chi-square, the draws with pmf 0 as one more outcome)."""
    count = table.count
    for o, d, t_lo, t_hi in segments:
        d = [float(v) for v in np.asarray(d, np.float64) / np.linalg.norm(d)]
        o_c = mi.Point3f(*[dr.full(mi.Float, v, count) for v in o])
        d_c = mi.Vector3f(*[dr.full(mi.Float, v, count) for v in d])
        pmf = np.array(table.pmf(dr.arange(mi.UInt32, count), o_c, d_c, dr.full(mi.Float, t_lo, count),
                                 dr.full(mi.Float, t_hi, count)), dtype=np.float64)
        assert np.all(np.isfinite(pmf)) and np.all(pmf >= 0), pmf
        ts = np.linspace(t_lo, t_hi, 2001)
        x = np.asarray(o)[:, None] + ts * np.asarray(d)[:, None]
        crossed = np.array([np.any(a @ (x - p[:, None]) >= c * np.linalg.norm(x - p[:, None], axis=0))
                            for p, a, c in cones])
        assert crossed.any(), (o, d)
        assert (abs(pmf.sum() - 1) < 1e-5) if not lost else (0.2 < pmf.sum() < 1 + 1e-5), pmf.sum()
        assert np.all(pmf[crossed] > 0), (o, np.flatnonzero(crossed & (pmf == 0)))
        rng = np.random.default_rng(11)
        xi = mi.Float(rng.random(n))
        o_n = mi.Point3f(*[dr.full(mi.Float, v, n) for v in o])
        d_n = mi.Vector3f(*[dr.full(mi.Float, v, n) for v in d])
        for j, p in table.select(o_n, d_n, dr.full(mi.Float, t_lo, n), dr.full(mi.Float, t_hi, n), xi):
            j, p = np.array(j), np.array(p)
            drawn = p > 0
            assert np.allclose(p[drawn], pmf[j[drawn]], rtol=1e-5)
            counts = np.bincount(j[drawn], minlength=count)
            assert np.all(counts[pmf == 0] == 0)
            # Chi-square over the fixtures expected 5 times or more, the rest pooled in one bin,
            # and the draws of no fixture.
            expected = pmf * n
            big = expected >= 5
            obs = np.append(counts[big], [counts[~big].sum(), np.sum(~drawn)])
            exp = np.append(expected[big], [expected[~big].sum(), max(n - expected.sum(), 0.0)])
            keep = exp > 0
            chi2 = float(np.sum((obs[keep] - exp[keep]) ** 2 / exp[keep]))
            dof = int(keep.sum()) - 1
            assert dof == 0 or chi2_sf(chi2, dof) > 1e-4, (chi2, dof)


def test_segment_pmf(variant_llvm):
    """BeamTable.select's frequencies equal BeamTable.pmf (chi-square, 200 000 draws per segment),
    the pmf sums to 1 over the table, and every fixture whose cone reaches the segment (checked
    at 2001 points) has a positive pmf: 8 fixtures (one cluster, chosen exactly)."""
    from mi_quadspot.integrators.segments import BeamTable
    scene = _stage({'type': 'quadvolpath'}, 4, grid=False)
    table = BeamTable(scene)
    assert table.count == 8
    segments = [([0, -7, 2], [0.05, 1, -0.2], 0.0, 14.0), ([-5, 0, 1], [1, 0.1, 0], 0.0, 10.0),
                ([1, 1, 0.01], [0, 0, 1], 0.0, 4.0)]
    _check_segment_pmf(table, table_cones(table), segments, 200_000)


def _big_rig(count, camera=False):
    """``count`` rig fixtures of 2 to 40 degrees (soft, hard) 4-9 m over a 20 x 20 m floor, aimed at
    it; ``camera``: with the floor and a pinhole camera looking across the stage (64 x 48)."""
    from mi_quadspot.emitters.quadrig import rig_dict
    rng = np.random.default_rng(7)
    fixtures = [dict(name=f'f{i}', position=rng.uniform([-10, -10, 4], [10, 10, 9]).tolist(),
                     target=rng.uniform([-10, -10, 0], [10, 10, 0]).tolist(),
                     field_angle=float(rng.choice([2.0, 5.0, 12.0, 25.0, 40.0])), profile=['soft', 'hard'][i % 2],
                     intensity=float(rng.uniform(20, 150))) for i in range(count)]
    scene = {'type': 'scene', 'rig': rig_dict(fixtures)}
    if camera:
        T = _T()
        scene['floor'] = {'type': 'rectangle', 'to_world': T.scale([12, 12, 1])}
        scene['sensor'] = {'type': 'perspective', 'fov': 75,
                           'to_world': T.look_at(origin=[0, -17, 4], target=[0, 0, 2.5], up=[0, 0, 1]),
                           'film': {'type': 'hdrfilm', 'width': 64, 'height': 48}}
    return mi.load_dict(scene)


def test_segment_tree_pmf(variant_llvm):
    """The light tree's walk over 600 fixtures (three levels or more above the clusters): frequencies
    of select against pmf (chi-square, 250 000 draws), pmfs summing to at most 1 and positive for every
    fixture whose cone (tested point by point) the segment meets, on a camera ray across the
    stage, a ray along the floor and a short segment inside a beam."""
    from mi_quadspot.integrators.segments import BeamTable
    cluster = 64  # (the default, beamtree.CLUSTER = 512, would make 600 fixtures two clusters)
    table = BeamTable(_big_rig(600), cluster=cluster)
    assert table.count == 600 and table.count > 8 * cluster  # three levels or more above the clusters
    segments = [([0, -17, 4], [0.1, 1, -0.1], 0.0, 40.0), ([-12, 0.5, 0.3], [1, 0.05, 0], 0.0, 25.0),
                ([2, 1, 6], [0.2, 0.1, -1], 0.0, 1.5)]
    _check_segment_pmf(table, table_cones(table), segments, 250_000, lost=True)


def _strata(table, o, d, t_lo, t_hi, n, strata):
    """``select_strata`` on ``n`` lanes of one segment: (index, pmf, xi) arrays of shape (strata, n)."""
    rng = np.random.default_rng(13)
    d = np.asarray(d, np.float64) / np.linalg.norm(d)
    candidates, _ = table.select_strata(mi.Point3f(*[dr.full(mi.Float, float(v), n) for v in o]),
                                        mi.Vector3f(*[dr.full(mi.Float, float(v), n) for v in d]),
                                        dr.full(mi.Float, t_lo, n), dr.full(mi.Float, t_hi, n),
                                        mi.Float(rng.random(n)), strata=strata)
    return [np.array([np.array(c[k]) for c in candidates]) for k in range(3)]


def test_segment_strata(variant_llvm):
    """BeamTable.select_strata (systematic sampling over the segment's weights, 300 fixtures in one
    pass): pooled over the strata, the candidates have the frequencies of the evaluated pmf and
    their xi is uniform and independent of the fixture (chi-square over fixture x xi quarter, 16 x
    8 000 candidates); each candidate's pmf is its fixture's; within a lane, consecutive candidates
    of one fixture are ``1 / (strata pmf)`` apart in xi (evenly spaced, the point of the strata),
    and a fixture of pmf p gets ``floor(strata p)`` or one more."""
    from mi_quadspot.integrators.segments import BeamTable
    table = BeamTable(_big_rig(300))
    assert table.count == 300 and table.tree.cells is None
    strata, n = 16, 8000
    for o, d, t_lo, t_hi in (([0, -17, 4], [0.1, 1, -0.1], 0.0, 40.0), ([-12, 0.5, 0.3], [1, 0.05, 0], 0.0, 25.0)):
        dn = [float(v) for v in np.asarray(d, np.float64) / np.linalg.norm(d)]
        count = table.count
        pmf = np.array(table.pmf(dr.arange(mi.UInt32, count), mi.Point3f(*[dr.full(mi.Float, v, count) for v in o]),
                                 mi.Vector3f(*[dr.full(mi.Float, v, count) for v in dn]),
                                 dr.full(mi.Float, t_lo, count), dr.full(mi.Float, t_hi, count)), np.float64)
        assert abs(pmf.sum() - 1) < 1e-5
        k, p, xi = _strata(table, o, d, t_lo, t_hi, n, strata)
        assert np.all(p > 0) and np.allclose(p, pmf[k], rtol=1e-5)
        assert np.all((xi >= 0) & (xi < 1))
        quarter = np.minimum((xi * 4).astype(int), 3)
        counts = np.bincount((k * 4 + quarter).ravel(), minlength=4 * count).astype(np.float64)
        expected = np.repeat(pmf, 4) / 4 * n * strata
        big = expected >= 5
        obs = np.append(counts[big], counts[~big].sum())
        exp = np.append(expected[big], expected[~big].sum())
        keep = exp > 0
        chi2 = float(np.sum((obs[keep] - exp[keep]) ** 2 / exp[keep]))
        assert chi2_sf(chi2, int(keep.sum()) - 1) > 1e-4, chi2
        for lane in range(200):
            for j in np.unique(k[:, lane]):
                mine = np.sort(xi[k[:, lane] == j, lane])
                assert np.floor(strata * pmf[j] - 1e-4) <= len(mine) <= np.floor(strata * pmf[j] + 1e-4) + 1
                assert np.allclose(np.diff(mine), 1 / (strata * pmf[j]), rtol=1e-3, atol=1e-5), (j, mine)


def _assert_camera_lists_hold(scene, table, n, seed):
    """``n`` rays of the scene's sensor (random film positions): those that reach a surface are
    listed (those that escape are not: an unbounded segment), and every fixture whose cone (the
    emitters' own angles, unwidened) holds one of 400 points of a listed ray up to its surface
    (tested by the cone's definition) is on the ray's list. Returns (rays, their t, listed)."""
    cells = table.tree.cells
    rng = np.random.default_rng(seed)
    ray, _ = scene.sensors()[0].sample_ray(mi.Float(0.0), mi.Float(0.5), mi.Point2f(rng.random(n), rng.random(n)),
                                           mi.Point2f(0.5, 0.5))
    si = scene.ray_intersect(ray)
    listed, first, end = (np.array(v) for v in cells.lookup(ray.o, ray.d, si.t))
    t_hi = np.array(si.t)
    o = np.array(ray.o, np.float64).reshape(3, -1).T
    d = np.array(ray.d, np.float64).reshape(3, -1).T
    hit = np.isfinite(t_hi)
    assert hit.mean() > 0.3 and listed[hit].mean() >= 0.95 and not np.any(listed[~hit]), (hit.mean(), listed.mean())
    order = np.array(table.tree.order)
    cone = table_cones(table)
    apex = np.array([c[0] for c in cone])
    axis = np.array([c[1] for c in cone])
    cos_cutoff = np.array([c[2] for c in cone])
    met_total = 0
    for r in np.flatnonzero(listed):
        x = o[r] + np.linspace(0.0, t_hi[r], 400)[:, None] * d[r]
        w = x[None] - apex[:, None]
        inside = np.einsum('fpk,fk->fp', w, axis) >= cos_cutoff[:, None] * np.linalg.norm(w, axis=2)
        met = np.flatnonzero(inside.any(axis=1))
        met_total += len(met)
        assert np.all(np.isin(met, order[first[r]:end[r]])), (r, np.setdiff1d(met, order[first[r]:end[r]]))
    assert met_total > 3 * listed.sum()  # the rays do meet beams
    return d, t_hi, listed


def test_camera_cells_list_every_fixture_a_camera_ray_meets(variant_llvm):
    """The camera rays' lists (integrators/frustum.py) for 600 fixtures over a floor and a pinhole
    camera looking across (:func:`_assert_camera_lists_hold`, 400 rays): every fixture a ray meets
    is on its list, the lists answer for 95% of the rays that reach the floor or more and are
    shorter than the table; on two camera segments select's frequencies equal pmf (chi-square),
    which sums to 1 (a list is chosen from exactly; the light tree's walk would lose some)."""
    from mi_quadspot.integrators.frustum import camera_view
    from mi_quadspot.integrators.segments import BeamTable
    scene = _big_rig(600, camera=True)
    table = BeamTable(scene)
    assert table.tree.cells is not None and table.tree.cells.longest < table.count
    d, t_hi, listed = _assert_camera_lists_hold(scene, table, 400, 17)
    origin = [float(v) for v in camera_view(scene.sensors()[0])['origin']]
    segments = [(origin, list(d[r]), 0.0, float(t_hi[r])) for r in np.flatnonzero(listed)[:2]]
    _check_segment_pmf(table, table_cones(table), segments, 100_000)


def test_camera_cells_around_the_camera(variant_llvm):
    """The lists where beams come from all sides: 80 fixtures within 6 m of the camera, aimed in
    random directions (beams behind the camera's plane, across it, and onto the camera), inside a
    closed room: every fixture a camera ray meets is on its list (400 rays), a fixture whose
    cone holds the camera is in every cell, and ten or more are not."""
    from mi_quadspot.emitters.quadrig import rig_dict
    from mi_quadspot.integrators.frustum import camera_view
    from mi_quadspot.integrators.segments import BeamTable
    rng = np.random.default_rng(23)
    eye = np.array([0.0, -2.0, 3.0])
    targets = [eye + rng.normal(size=3) for _ in range(80)]
    targets[:4] = [eye] * 4  # four beams onto the camera
    fixtures = [dict(name=f'f{i}', position=(eye + rng.uniform(-6, 6, 3)).tolist(), target=list(targets[i]),
                     field_angle=float(rng.choice([3.0, 10.0, 25.0, 50.0])), profile='soft', intensity=50.0)
                for i in range(80)]
    T = _T()
    scene = mi.load_dict({'type': 'scene', 'rig': rig_dict(fixtures),
                          'room': {'type': 'cube', 'to_world': T.translate(eye.tolist()).scale(9),
                                   'flip_normals': True},
                          'sensor': {'type': 'perspective', 'fov': 90,
                                     'to_world': T.look_at(origin=eye.tolist(), target=[0, 5, 2], up=[0, 0, 1]),
                                     'film': {'type': 'hdrfilm', 'width': 32, 'height': 32}}})
    table = BeamTable(scene)
    cells = table.tree.cells
    assert cells is not None
    _assert_camera_lists_hold(scene, table, 400, 29)
    start = np.array(cells.start) - int(np.array(cells.start)[0])
    counts = np.bincount(cells.index, minlength=table.count)
    origin = camera_view(scene.sensors()[0])['origin']
    for j, (p, a, c) in enumerate(table_cones(table)):
        w = origin - p
        if a @ w > c * np.linalg.norm(w):
            assert counts[j] == len(start) - 1, j
    assert np.sum(counts < len(start) - 1) >= 10  # and they do cull here too


def test_segment_tree_bounds(variant_llvm):
    """Each tree node's bounding cone (beamtree.node_cones) holds every point of the cones of its
    fixtures: 40 random points in each fixture's cone (up to 30 m), tested against all its
    ancestors by the definition (x - apex) . axis >= cos_cutoff |x - apex|."""
    from mi_quadspot.integrators import cones as cone_math
    from mi_quadspot.integrators.beamtree import node_cones
    from mi_quadspot.emitters.selection.bvh import build_light_tree
    rng = np.random.default_rng(5)
    n = 300
    positions = rng.uniform([-10, -10, 4], [10, 10, 9], (n, 3))
    axes = rng.normal(size=(n, 3)) + [0, 0, -2.5]
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    cos_cutoff = cone_math.widen(np.cos(np.radians(rng.uniform(1.0, 60.0, n))))
    tree = build_light_tree(positions, axes, np.arccos(cos_cutoff), rng.uniform(1, 100, n))
    bound = node_cones(tree)
    checked = 0
    for i in range(n):
        # Points in fixture i's cone: directions uniform in the cone's solid angle, distances to 30 m.
        a = axes[i]
        u = np.cross(a, [1.0, 0, 0] if abs(a[0]) < 0.9 else [0, 1.0, 0])
        u /= np.linalg.norm(u)
        v = np.cross(a, u)
        cos_t = 1 - rng.random(40) * (1 - cos_cutoff[i])
        phi = rng.uniform(0, 2 * math.pi, 40)
        sin_t = np.sqrt(1 - cos_t ** 2)
        w = cos_t[:, None] * a + sin_t[:, None] * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        x = positions[i] + rng.uniform(0, 30, 40)[:, None] * w
        node = tree['leaf_of'][i]
        while True:
            c = bound['cos_cutoff'][node]
            if c > -1:
                r = x - bound['apex'][node]
                assert np.all(r @ tree['axis'][node] >= c * np.linalg.norm(r, axis=1)), (i, node)
                checked += 1
            if node == 0:
                break
            node = tree['parent'][node]
    assert checked > n * 3, checked


def table_cones(table):
    """(position, axis, cos_cutoff) of each fixture, from the emitters' own transforms and profiles."""
    out = []
    for emitter in table.emitters:
        if hasattr(emitter, 'fixtures'):  # a rig: its summary and every fixture's profile
            from mi_quadspot import profiles
            for f in emitter.fixtures():
                prof = profiles.make_profile(f['profile'], field_angle=f['field_angle'])
                out.append((np.array(f['position']), np.array(f['direction']), 1 - prof.u_end))
        else:
            m = np.array(emitter.world_transform().matrix, dtype=np.float64).reshape(4, 4)
            out.append((m[:3, 3], m[:3, 2] / np.linalg.norm(m[:3, 2]), 1 - emitter.profile().u_end))
    return out


def test_spectral_variant_renders_finite():
    """llvm_ad_spectral: scenes/haze.xml (four quadspots in homogeneous HG haze) loads with quadvolpath
    and renders finite, non-negative, not black."""
    from conftest import _use_variant
    from pathlib import Path
    _use_variant('llvm_ad_spectral')
    try:
        path = Path(__file__).resolve().parents[2] / 'scenes' / 'haze.xml'
        scene = mi.load_file(str(path), spp=4, resx=32, resy=18)
        assert 'QuadVolpath' in str(scene.integrator())
        image = np.array(mi.render(scene))
        assert np.all(np.isfinite(image)) and np.all(image >= 0) and image.mean() > 0
    finally:
        mi.set_variant('llvm_ad_rgb')


def test_errors(variant_llvm):
    """A bad max_depth is refused naming it; a derivative through quadvolpath, or a scalar variant, is a
    clear error."""
    with pytest.raises(Exception, match='max_depth'):
        mi.load_dict({'type': 'quadvolpath', 'max_depth': -3})
    from conftest import _use_variant
    _use_variant('scalar_rgb')
    try:
        with pytest.raises(Exception, match="JIT variants.*'volpath'"):
            mi.load_dict({'type': 'quadvolpath'})
    finally:
        mi.set_variant('llvm_ad_rgb')
    scene = mi.load_dict({'type': 'scene', 'integrator': {'type': 'quadvolpath', 'max_depth': 2},
                          'haze': {'type': 'homogeneous', 'sigma_t': 0.2},
                          'sensor': {'type': 'perspective', 'medium': {'type': 'ref', 'id': 'haze'},
                                     'film': {'type': 'hdrfilm', 'width': 4, 'height': 4}},
                          'spot': _spot('soft', 30.0, [5, 5, 5], [0, 0, 3], [0, 0, 0])})
    params = mi.traverse(scene)
    dr.enable_grad(params['spot.intensity.value'])
    params.update()
    image = mi.render(scene, params=params, spp=2)
    with pytest.raises(NotImplementedError, match='prbvolpath'):
        dr.backward(image)


def test_segment_tree_reused_only_for_the_same_cones():
    """The light tree is built once per content of the beam table (a table is made per render):
    the same columns give the same tree, a change of one fixture's weight or axis a new one whose
    node weights (phi) and cones follow the change (NumPy, the build's own definition: a node's
    phi is the sum of its fixtures')."""
    from mi_quadspot.integrators.beamtree import _built
    rng = np.random.default_rng(2)
    n = 100
    axis = rng.normal(size=(n, 3)) + [0, 0, -3]
    column = {'position': rng.uniform(-5, 5, (n, 3)), 'axis': axis / np.linalg.norm(axis, axis=1)[:, None],
              'cos_cutoff': np.cos(np.radians(rng.uniform(2, 30, n))), 'weight': rng.uniform(1, 10, n)}
    tree, _ = _built(column)
    assert _built({k: v.copy() for k, v in column.items()})[0] is tree
    assert abs(tree['phi'][0] - column['weight'].sum()) < 1e-9 * column['weight'].sum()
    brighter = dict(column, weight=column['weight'].copy())
    brighter['weight'][7] += 100.0
    other, _ = _built(brighter)
    assert other is not tree and abs(other['phi'][0] - brighter['weight'].sum()) < 1e-9 * other['phi'][0]
    turned = dict(column, axis=column['axis'].copy())
    turned['axis'][3] = [0.0, 0.0, 1.0]
    assert _built(turned)[0] is not tree


def test_new_camera_and_cones_reuse_the_render_kernel(variant_llvm):
    """A moved camera and turned fixtures change the beam table, its tree and the camera rays'
    lists, not the render kernel (Dr.Jit's kernel history: the largest kernel of the second render
    has the first's hash): the lists, view and box are opaque kernel inputs."""
    from mi_quadspot.integrators.segments import BeamTable
    scene = _stage({'type': 'quadvolpath', 'max_depth': 3}, 2, grid=False, width=16, height=12)
    params = mi.traverse(scene)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        def render():
            dr.kernel_history()
            image = mi.render(scene, spp=2, seed=1)
            dr.eval(image)
            assert np.all(np.isfinite(np.array(image)))
            return max((k for k in dr.kernel_history() if k['type'] == dr.KernelType.JIT),
                       key=lambda k: k['operation_count'])
        first = render()
        entries = BeamTable(scene).tree.cells.entries
        params['sensor.to_world'] = _T().look_at(origin=[1, -6, 2.5], target=[0, 0, 1], up=[0, 0, 1])
        moved = mi.Matrix4f(params['rig.to_world'].matrix)
        moved[0, 3] = moved[0, 3] + 0.4
        params['rig.to_world'] = mi.AffineTransform4f(moved)
        params.update()
        assert BeamTable(scene).tree.cells.entries != entries  # other lists
        second = render()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert first['operation_count'] > 2000 and first['hash'] == second['hash']
