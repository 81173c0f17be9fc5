"""Validation of ``mi_quadspot.lux``: illuminance grids against closed forms regenerated in each test.

References (never values produced by the code under test):

- CIE 171:2006's direct-illuminance cases of a point source: ``E = I cos / d^2``
  (the inverse-square cosine law) at the points of a horizontal and a
  vertical plane, 111.11 lx under a 1000 cd source 3 m above the plane;
- the paper's closed forms of ``D(rho)`` (eqs. 3, 8-12, 14-18; the dual
  profile solved from both angles) in ``tests/references.Reference``, and the
  candela table of an IES file written by the test, interpolated with NumPy;
- visibility by segment-box intersection written in the test (slab method);
- flux conservation: the illuminance integrated over a plane (2-D trapezoid
  rule) against the lumens the fixture is given (``power`` times 683 lm/W);
- the integrating sphere: indirect ``E = rho Phi / ((1 - rho) A)`` inside a
  closed diffuse sphere (exact: the sphere's wall sees itself uniformly);
- the command line's documented files and its one-line errors.
"""

import math

import mitsuba as mi
import numpy as np
import pytest

from references import Reference
from support_lux import LM_PER_W, inverse_square_cosine


def look_at(origin, target):
    up = [0, 1, 0] if list(origin[:2]) == list(target[:2]) else [0, 0, 1]
    return mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target), up=up)


def write_ies(path, angles, candela):
    """A rotationally symmetric IES LM-63-2002 file (one C-plane) with ``candela`` at vertical ``angles``."""
    path.write_text('IESNA:LM-63-2002\nTILT=NONE\n'
                    f'1 1000 1 {len(angles)} 1 1 2 0 0 0\n1 1 10\n'
                    + ' '.join(f'{a:g}' for a in angles) + '\n0\n'
                    + ' '.join(repr(float(c)) for c in candela) + '\n')
    return str(path)


def grid_of(scene, plane, region, spacing, **kwargs):
    from mi_quadspot import lux
    return lux.lux_grid(scene, lux.parse_plane(plane), region=region, spacing=spacing, **kwargs)


@pytest.fixture
def isotropic_ies(tmp_path):
    return write_ies(tmp_path / 'iso.ies', [0, 90, 180], [1000.0] * 3)


@pytest.mark.parametrize('source', ['point', 'measured'])
def test_cie171_point_source_1000cd_3m_horizontal_and_vertical_planes(variant_llvm, isotropic_ies, source):
    """CIE 171:2006, point source: a 1000 cd isotropic source 3 m above the floor, ``E = I cos / d^2`` at
    every point of a 1 m grid over 12 x 12 m (111.11 lx below it) and on a vertical plane facing it
    (normal toward the source); Mitsuba's ``point`` (1000/683 W/sr) and a ``measured`` quadspot of an
    isotropic IES file (683 lm/W turns its candela into W/sr)."""
    emitter = ({'type': 'point', 'position': [0, 0, 3], 'intensity': 1000 / LM_PER_W} if source == 'point'
               else {'type': 'quadspot', 'profile': 'measured', 'filename': isotropic_ies,
                     'to_world': mi.ScalarTransform4f().translate([0, 0, 3])})
    scene = mi.load_dict({'type': 'scene', 'light': emitter})
    source_at = np.array([0.0, 0, 3])
    floor = grid_of(scene, 'z=0', (-6, -6, 6, 6), 1.0)
    expected = inverse_square_cosine(1000.0, source_at, floor.points, np.array([0.0, 0, 1]))
    below = floor.lux[6, 6]
    assert floor.points[6, 6].tolist() == [0, 0, 0]
    assert abs(below - 1000 / 9) < 1e-4 * 111.11, below
    err = np.max(np.abs(floor.lux - expected) / expected)
    assert err < 2e-5, err
    wall = grid_of(scene, '4,0,0,-1,0,0', (-4, 0, 4, 5), 0.5)
    expected = inverse_square_cosine(1000.0, source_at, wall.points, np.array([-1.0, 0, 0]))
    assert np.allclose(wall.points[..., 0], 4)
    err = np.max(np.abs(wall.lux - expected)) / expected.max()
    assert err < 2e-5, err
    assert floor.figures()['max'] == pytest.approx(1000 / 9, rel=1e-5)


def test_directional_light_is_irradiance_times_cosine_with_shadow(variant_llvm):
    """Mitsuba's ``directional`` (irradiance 100/683 W/m^2 normal to its direction, 45 degrees from the
    zenith): ``E = 100 cos 45`` = 70.71 lx on the floor, 0 in the shadow of a box (its footprint moved by
    the height along the light's horizontal direction, written in the test)."""
    lo, hi = np.array([-0.5, -0.5, 0.5]), np.array([0.5, 0.5, 1.0])
    box = mi.ScalarTransform4f().translate(((lo + hi) / 2).tolist()).scale(((hi - lo) / 2).tolist())
    scene = mi.load_dict({'type': 'scene', 'sun': {'type': 'directional', 'direction': [0, -1, -1],
                                                   'irradiance': 100 / LM_PER_W},
                          'box': {'type': 'cube', 'to_world': box}})
    grid = grid_of(scene, 'z=0', (-2, -2, 2, 2), 0.1)
    toward = np.array([0.0, 1.0, 1.0]) / math.sqrt(2)  # from the floor to the light
    shadow = segment_hits_box(grid.points, grid.points + 10 * toward, lo, hi)
    expected = np.where(shadow, 0.0, 100 * math.cos(math.radians(45)))
    edge = segment_hits_box(grid.points, grid.points + 10 * toward, lo - 0.002, hi + 0.002) != \
        segment_hits_box(grid.points, grid.points + 10 * toward, lo + 0.002, hi - 0.002)
    assert shadow.sum() > 20 and (~edge).mean() > 0.9
    assert np.max(np.abs(grid.lux - expected)[~edge]) < 2e-5 * 70.71
    assert grid.cost['fixtures'] == 1 and len(grid.fixtures) == 0


@pytest.mark.parametrize('profile, angles', [
    ('soft', dict(field_angle=40.0)), ('hard', dict(beam_angle=30.0)),
    ('dual', dict(beam_angle=20.0, field_angle=40.0)), ('measured', None),
    ('spot', dict(cutoff_angle=25.0, beam_width=15.0))])
def test_tilted_spot_illuminance_is_its_profiles_closed_form(variant_llvm, tmp_path, profile, angles):
    """A spot 4 m up aimed obliquely at the floor: ``E = I0 D(rho) cos / d^2`` with ``D`` from the paper's
    closed forms (``references.Reference``: eqs. 3/8 soft, 12/17 hard, the dual solved from both angles),
    or, for ``measured``, the IES candela table interpolated linearly in the vertical angle by NumPy;
    Mitsuba's own ``spot`` (half angles c, b) is the ``linear`` ramp with beam c + b, field 1.8 c + 0.2 b."""
    position, target = np.array([1.0, -2.0, 4.0]), np.array([0.0, 0.5, 0.0])
    if profile == 'measured':
        table_angles = np.arange(0, 45, 5.0)
        table = 2000 * np.cos(np.radians(table_angles)) ** 8 * (table_angles < 40)  # dark from 40 degrees
        emitter = {'type': 'quadspot', 'profile': 'measured',
                   'filename': write_ies(tmp_path / 'm.ies', table_angles, table)}
    elif profile == 'spot':
        emitter = {'type': 'spot', 'intensity': 3.0, **angles}
    else:
        emitter = {'type': 'quadspot', 'profile': profile, 'intensity': 3.0, **angles}
    emitter['to_world'] = look_at(position, target)
    scene = mi.load_dict({'type': 'scene', 'light': emitter})
    grid = grid_of(scene, 'z=0', (-3, -2, 3, 4), 0.2)
    axis = (target - position) / np.linalg.norm(target - position)
    d = grid.points - position
    rho = (d @ axis) / np.linalg.norm(d, axis=-1)
    if profile == 'measured':
        candela = np.interp(np.degrees(np.arccos(np.clip(rho, -1, 1))), table_angles, table, right=0.0)
    elif profile == 'spot':
        c, b = angles['cutoff_angle'], angles['beam_width']
        candela = 3.0 * LM_PER_W * Reference('linear', beam_angle=c + b, field_angle=1.8 * c + 0.2 * b).D(rho)
    else:
        candela = 3.0 * LM_PER_W * Reference(profile, **angles).D(rho)
    expected = inverse_square_cosine(candela, position, grid.points, np.array([0.0, 0, 1]))
    assert expected.max() > 50 and (expected == 0).any()  # the beam and its edge lie on the grid
    err = np.max(np.abs(grid.lux - expected)) / expected.max()
    assert err < 2e-4, (profile, err)


def test_vertical_illuminance_toward_the_camera(variant_llvm):
    """Television's vertical illuminance: at face height (1.5 m) a meter held upright facing the camera at
    (1, -8, 1.7) horizontally reads ``I cos / d^2`` with ``cos`` to that horizontal normal (0 where the
    source is behind the meter), for the 1000 cd source 3 m up."""
    scene = mi.load_dict({'type': 'scene', 'light': {'type': 'point', 'position': [0, 0, 3],
                                                     'intensity': 1000 / LM_PER_W}})
    grid = grid_of(scene, 'z=1.5', (-3, -3, 3, 3), 0.5, normal_toward='1,-8,1.7')
    toward = np.array([1.0, -8, 1.7]) - grid.points
    toward[..., 2] = 0
    normals = toward / np.linalg.norm(toward, axis=-1, keepdims=True)
    d = np.array([0.0, 0, 3]) - grid.points
    dist = np.linalg.norm(d, axis=-1)
    expected = 1000 * np.clip(np.sum(d * normals, axis=-1) / dist, 0, None) / dist ** 2
    assert (expected == 0).any() and expected.max() > 100
    assert np.max(np.abs(grid.lux - expected)) / expected.max() < 2e-5
    assert grid.to_json()['normal_toward'] == '1,-8,1.7' and len(grid.to_json()['normal']) == grid.lux.size


def segment_hits_box(a, b, lo, hi):
    """Whether the segments ``a`` (N, 3) -> ``b`` (3,) cross the box [lo, hi] (slab method)."""
    d = b - a
    with np.errstate(divide='ignore', invalid='ignore'):
        t0, t1 = (lo - a) / d, (hi - a) / d
    near = np.nanmax(np.minimum(t0, t1), axis=-1)
    far = np.nanmin(np.maximum(t0, t1), axis=-1)
    return (near <= far) & (far > 0) & (near < 1)


def test_rig_with_an_occluder_is_the_sum_of_visible_closed_forms(variant_llvm):
    """A quadrig of four soft and hard fixtures over a floor with a box between them and the floor: the sum
    over fixtures of ``I0 D(rho) cos / d^2`` (paper's closed forms) times the visibility of each
    fixture from each point, by segment-box intersection (slab method) in the test."""
    from mi_quadspot.emitters.quadrig import rig_dict
    rows = [dict(name='a', position=[-2, -1, 5], target=[-0.5, 0, 0], profile='soft', field_angle=50.0, intensity=4.0),
            dict(name='b', position=[2, -1, 4.5], target=[0.5, 0.3, 0], profile='hard', beam_angle=40.0, intensity=3.0),
            dict(name='c', position=[0, 2.5, 5], target=[0, 0, 0], profile='soft', beam_angle=45.0, intensity=2.0),
            dict(name='d', position=[0.3, 0, 6], target=[0.3, 0, 0], profile='hard', field_angle=60.0, intensity=1.0)]
    lo, hi = np.array([-0.6, -0.4, 1.0]), np.array([0.4, 0.6, 1.4])
    box = mi.ScalarTransform4f().translate(((lo + hi) / 2).tolist()).scale(((hi - lo) / 2).tolist())
    scene = mi.load_dict({'type': 'scene', 'rig': rig_dict(rows, rig_id='rig'),
                          'box': {'type': 'cube', 'to_world': box}})
    from mi_quadspot.emitters import attach_scene
    attach_scene(scene)
    grid = grid_of(scene, 'z=0', (-3, -3, 3, 3), 0.1)
    expected = np.zeros(grid.lux.shape)
    for r in rows:
        position = np.array(r['position'], float)
        axis = np.array(r['target'], float) - position
        axis /= np.linalg.norm(axis)
        d = grid.points - position
        rho = (d @ axis) / np.linalg.norm(d, axis=-1)
        angles = {k: r[k] for k in ('beam_angle', 'field_angle') if k in r}
        e = inverse_square_cosine(r['intensity'] * LM_PER_W * Reference(r['profile'], **angles).D(rho),
                                  position, grid.points, np.array([0.0, 0, 1]))
        expected += np.where(segment_hits_box(grid.points, position, lo, hi), 0.0, e)
    # Points whose ray grazes the box's edges (within 2 mm) may go either way in float32.
    margin = 0.002
    grazing = np.zeros(grid.lux.shape, bool)
    for r in rows:
        position = np.array(r['position'], float)
        grazing |= segment_hits_box(grid.points, position, lo - margin, hi + margin) != \
            segment_hits_box(grid.points, position, lo + margin, hi - margin)
    shadowed = sum(segment_hits_box(grid.points, np.array(r['position'], float), lo, hi) for r in rows)
    assert shadowed.sum() > 100 and (~grazing).mean() > 0.9
    err = np.max(np.abs(grid.lux - expected)[~grazing]) / expected.max()
    assert err < 2e-4, err
    assert grid.cost['fixtures'] == 4 and grid.fixtures.shape == (4, 3)


@pytest.mark.parametrize('profile, field_angles', [('soft', [10.0, 40.0, 90.0]), ('hard', [10.0, 30.0, 60.0])])
def test_flux_conservation_over_a_zoom_range(variant_llvm, profile, field_angles):
    """Energy: the illuminance integrated over a floor that holds the whole beam (2-D trapezoid rule)
    equals the fixture's lumens (``power`` 2 W = 1366 lm), within 0.5%, at every zoom: a zoomed
    fixture set by power keeps its lumens."""
    power, height = 2.0, 3.0
    for field in field_angles:
        scene = mi.load_dict({'type': 'scene', 'light': {
            'type': 'quadspot', 'profile': profile, 'field_angle': field, 'power': power,
            'to_world': look_at([0, 0, height], [0, 0, 0])}})
        half = 1.02 * height * math.tan(Reference(profile, field_angle=field).theta_end)
        spacing = 2 * half / 240
        grid = grid_of(scene, 'z=0', (-half, -half, half, half), spacing)
        lumens = np.trapezoid(np.trapezoid(grid.lux, grid.u, axis=1), grid.v)
        assert abs(lumens / (power * LM_PER_W) - 1) < 0.005, (profile, field, lumens)
        assert grid.lux[0, 0] == 0 and grid.lux[-1, -1] == 0  # the beam lies inside the floor


def test_integrating_sphere_indirect_part_within_its_standard_error(variant_llvm):
    """Inside a closed diffuse sphere (radius 2 m, reflectance 0.5) around a 1000 cd isotropic source, the
    indirect illuminance is the same at every point and for every normal: ``rho Phi / ((1 - rho) A)``
    = 250 lx (the wall sees itself uniformly; Phi = 4 pi 1000 lm, A = 4 pi R^2). The path-traced part
    (``--indirect``) agrees within 4 of its standard errors, pooled and point by point; the direct part
    is ``I cos / d^2``."""
    radius, rho = 2.0, 0.5
    scene = mi.load_dict({'type': 'scene',
                          'light': {'type': 'point', 'position': [0, 0, 0], 'intensity': 1000 / LM_PER_W},
                          'wall': {'type': 'sphere', 'radius': radius,
                                   'bsdf': {'type': 'twosided', 'bsdf': {'type': 'diffuse', 'reflectance': rho}}}})
    grid = grid_of(scene, 'z=-1', (-0.8, -0.8, 0.8, 0.8), 0.4, indirect=256, seed=3)
    expected = rho * (4 * math.pi * 1000) / ((1 - rho) * 4 * math.pi * radius ** 2)
    assert grid.indirect is not None and grid.stderr.shape == grid.indirect.shape == (5, 5)
    pooled = np.sqrt(np.sum(grid.stderr ** 2)) / grid.stderr.size
    assert pooled < 0.01 * expected, pooled  # the check below can fail
    assert abs(grid.indirect.mean() - expected) < 4 * pooled, (grid.indirect.mean(), pooled)
    z = np.abs(grid.indirect - expected) / grid.stderr
    assert np.all(z < 4.5) and np.mean(z < 2) > 0.8, z
    direct = inverse_square_cosine(1000.0, np.zeros(3), grid.points, np.array([0.0, 0, 1.0]))
    assert np.max(np.abs(grid.direct - direct) / direct) < 2e-5
    assert np.allclose(grid.lux, grid.direct + grid.indirect)
