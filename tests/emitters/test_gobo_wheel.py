"""The rig's gobo wheel (mi_quadspot.emitters.wheel): a slot image per fixture, turned by its rotation.

References: the same rig without a wheel (its fixtures' ``fixture_intensity``) times the slot image
looked up here (NumPy: Mitsuba's ``spot`` uv over the outer cone, the cone's angle from the
profile's closed form, the turn, bilinear filtering with clamped edges); a quadrature of the
emitted intensity over the cone for the flux that ``sample_ray`` carries; the error messages'
named parameter and value.
"""

import math

import numpy as np
import pytest

mi = pytest.importorskip('mitsuba')
dr = pytest.importorskip('drjit')

SIDE = 16
FIXTURES = [  # soft, hard and dual profiles aimed down at the floor from different places
    {'name': 'a', 'position': [0, 0, 3], 'target': [0, 0, 0], 'profile': 'soft', 'field_angle': 40.0,
     'intensity': [100, 80, 60]},
    {'name': 'b', 'position': [2, 0, 4], 'target': [2.5, 0.5, 0], 'profile': 'hard', 'beam_angle': 25.0,
     'intensity': [50, 50, 90]},
    {'name': 'c', 'position': [-2, 1, 3.5], 'target': [-2, 1, 0], 'up': [1, 0, 0], 'profile': 'dual',
     'beam_angle': 15.0, 'field_angle': 30.0, 'intensity': [70, 70, 70]},
]
SLOTS, TURNS = [-1, 0, 1], [0.0, 30.0, -75.0]


def tiles():
    """Two RGB slot images with no symmetry (random texels, a metal ring outside the disc)."""
    rng = np.random.default_rng(3)
    y, x = (np.mgrid[0:SIDE, 0:SIDE] + 0.5) / SIDE
    disc = (np.hypot(x - 0.5, y - 0.5) < 0.48)[..., None]
    return [rng.uniform(0.1, 1.0, (SIDE, SIDE, 3)) * disc for _ in range(2)]


def load_rig(fixtures=FIXTURES, wheel=True):
    from mi_quadspot.emitters.quadrig import rig_dict
    from mi_quadspot.emitters.wheel import atlas_texture
    rig = rig_dict(fixtures, 'rig', gobo_wheel=atlas_texture(tiles()) if wheel else None)
    return mi.load_dict({'type': 'scene', 'rig': rig})


def bilinear(image, u, v):
    """``image`` (rows = v) at (u, v) with bilinear filtering and clamped edges (texel centres at (k + 0.5) / N)."""
    n = image.shape[0]
    x, y = np.clip(u * n - 0.5, 0, n - 1), np.clip(v * n - 0.5, 0, n - 1)
    x0, y0 = np.minimum(np.floor(x).astype(int), n - 2), np.minimum(np.floor(y).astype(int), n - 2)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    return ((1 - fx) * (1 - fy) * image[y0, x0] + fx * (1 - fy) * image[y0, x0 + 1]
            + (1 - fx) * fy * image[y0 + 1, x0] + fx * fy * image[y0 + 1, x0 + 1])


def expected_transmittance(emitter, index, points, slot, turn):
    """The slot image seen from fixture ``index`` at world ``points``: Mitsuba's ``spot`` uv
    ``0.5 + 0.5 (x, y) / (z tan(cutoff / 2))`` in the fixture's frame, turned back by ``turn``."""
    from mi_quadspot import profiles
    if slot < 0:
        return np.ones((len(points), 3))
    f = FIXTURES[index]
    angles = {k: f[k] for k in profiles.ANGLE_PARAMETERS if k in f}
    cutoff = profiles.make_profile(f['profile'], **angles).cutoff_angle()
    m = np.array(emitter.m_values['to_world'])[:, :, index]
    local = np.linalg.solve(m[:3, :3], (points - m[:3, 3]).T).T
    local /= np.linalg.norm(local, axis=1, keepdims=True)
    t = math.tan(math.radians(cutoff / 2))
    x, y = 0.5 * local[:, 0] / (local[:, 2] * t), 0.5 * local[:, 1] / (local[:, 2] * t)
    c, s = math.cos(math.radians(turn)), math.sin(math.radians(turn))
    return bilinear(tiles()[slot], 0.5 + c * x + s * y, 0.5 - s * x + c * y)


def test_a_slot_projects_its_image_turned_by_its_rotation(variant_llvm):
    """Three fixtures in slots -1 (open), 0 and 1, turned 0, 30 and -75 degrees: ``fixture_intensity`` at
    floor points under each equals the rig without a wheel times the slot image looked up in NumPy
    (reference above) to float32 precision; a slot or turn set through ``params.update()``."""
    scene, bare = load_rig(), load_rig(wheel=False)
    params = mi.traverse(scene)
    params['rig.gobo_slot'] = mi.Int32(SLOTS)
    params['rig.gobo_rotation'] = mi.Float(TURNS)
    params.update()
    rig, plain = scene.emitters()[0], bare.emitters()[0]
    rng = np.random.default_rng(4)
    for index, f in enumerate(FIXTURES):
        centre = np.array(f['target'], dtype=float)
        points = centre + np.c_[rng.uniform(-1.2, 1.2, (3000, 2)), np.zeros(3000)]
        p = mi.Point3f(*[mi.Float(points[:, k]) for k in range(3)])
        i = mi.UInt32(np.full(len(points), index))
        got = np.array(rig.fixture_intensity(i, p)[0], dtype=np.float64).T
        open_ = np.array(plain.fixture_intensity(i, p)[0], dtype=np.float64).T
        lit = open_[:, 0] > 1e-3 * open_[:, 0].max()
        assert lit.sum() > 500, f['name']
        expected = open_ * expected_transmittance(rig, index, points, SLOTS[index], TURNS[index])
        err = np.max(np.abs(got[lit] - expected[lit])) / open_.max()
        assert err < 2e-5, (f['name'], err)
        assert np.all(got[~lit] <= 1e-3 * open_.max() + 1e-6)


def test_sample_ray_carries_the_flux_through_the_gobo(variant_llvm):
    """``sample_ray`` of fixture 'b' in slot 1 turned 30 degrees (the only one lit): the mean ray weight
    (2^16 rays) equals the emitted intensity integrated over its cone by a midpoint quadrature
    (``fixture_intensity`` on the unit sphere around it) within 4.5 standard errors."""
    scene = load_rig()
    params = mi.traverse(scene)
    params['rig.gobo_slot'] = mi.Int32([-1, 1, -1])
    params['rig.gobo_rotation'] = mi.Float([0.0, 30.0, 0.0])
    params['rig.intensity'] = mi.Color3f(np.array([[0, 50, 0], [0, 50, 0], [0, 90, 0]], dtype=np.float32))
    params.update()
    rig = scene.emitters()[0]
    n = 1 << 16
    rng = np.random.default_rng(6)
    sample = lambda: mi.Point2f(mi.Float(rng.random(n)), mi.Float(rng.random(n)))  # noqa: E731
    _, weight = rig.sample_ray(0.0, mi.Float(rng.random(n)), sample(), sample())
    weight = np.array(weight, dtype=np.float64)[0]
    m = np.array(rig.m_values['to_world'])[:, :, 1]
    axis = m[:3, 2] / np.linalg.norm(m[:3, 2])
    left = m[:3, 0] / np.linalg.norm(m[:3, 0])
    up = np.cross(axis, left)
    k_theta, k_phi, half = 600, 720, math.radians(40)  # the hard profile's cone is narrower than 40 degrees
    theta = (np.arange(k_theta) + 0.5) * half / k_theta
    phi = (np.arange(k_phi) + 0.5) * 2 * math.pi / k_phi
    th, ph = (a.ravel() for a in np.meshgrid(theta, phi, indexing='ij'))
    d = (np.cos(th)[:, None] * axis + (np.sin(th) * np.cos(ph))[:, None] * left
         + (np.sin(th) * np.sin(ph))[:, None] * up)
    points = m[:3, 3] + d
    value = rig.fixture_intensity(mi.UInt32(np.ones(len(points), np.uint32)),
                                  mi.Point3f(*[mi.Float(points[:, k]) for k in range(3)]))[0]
    flux = np.sum(np.array(value, dtype=np.float64)[0] * np.sin(th)) * (half / k_theta) * (2 * math.pi / k_phi)
    assert flux > 0 and weight.std() > 0.05 * weight.mean()  # the gobo varies the rays' weights
    error = abs(weight.mean() - flux) / (weight.std() / math.sqrt(n))
    assert error < 4.5, (weight.mean(), flux, error)


@pytest.mark.parametrize('key, value, message', [
    ('gobo_slot', [-1, 2, 0],
     "fixture 'b': gobo_slot = 2: must be -1 (open) or a slot of the gobo wheel's atlas, 0 to 1"),
    ('gobo_slot', [-2, 0, 0], "fixture 'a': gobo_slot = -2"),
    ('gobo_rotation', [0.0, float('nan'), 0.0], "fixture 'b': gobo_rotation = nan: must be a finite angle"),
])
def test_a_bad_slot_or_rotation_is_refused_and_the_rig_kept(variant_llvm, key, value, message):
    """A slot outside -1 .. tiles - 1 or a rotation that is not finite: ProfileError naming the fixture, the
    parameter, the value and what is allowed; the rig keeps its last accepted slots and rotations."""
    from mi_quadspot.profiles import ProfileError
    scene = load_rig()
    params = mi.traverse(scene)
    params['rig.gobo_slot'] = mi.Int32([0, 1, -1])
    params.update()
    params[f'rig.{key}'] = (mi.Int32 if key == 'gobo_slot' else mi.Float)(value)
    with pytest.raises(ProfileError) as error:
        params.update()
    assert message in str(error.value)
    assert np.array(params['rig.gobo_slot']).tolist() == [0, 1, -1]
    assert np.array(params['rig.gobo_rotation']).tolist() == [0.0, 0.0, 0.0]


def test_the_wheel_is_checked_at_load(variant_llvm):
    """``gobo_tiles`` of 0 or without an atlas, and a gobo in a Warn fixture without a cutoff (its cone is
    the hemisphere, 180 degrees): errors naming the parameter and the value."""
    from mi_quadspot.emitters.quadrig import rig_dict
    from mi_quadspot.emitters.wheel import atlas_texture
    from mi_quadspot.profiles import ProfileError
    texture, _ = atlas_texture(tiles())
    with pytest.raises(RuntimeError, match='gobo_tiles = 0: must be a whole number of slot images, 1 or more'):
        mi.load_dict(rig_dict(FIXTURES, gobo_wheel=(texture, 0)))
    with pytest.raises(RuntimeError, match="gobo_tiles = 2 without a gobo wheel"):
        mi.load_dict({**rig_dict(FIXTURES), 'gobo_tiles': 2})
    warn = [{'name': 'w', 'position': [0, 0, 3], 'target': [0, 0, 0], 'profile': 'warn', 'exponent': 8.0}]
    params = mi.traverse(load_rig(warn))
    params['rig.gobo_slot'] = mi.Int32([0])
    with pytest.raises(ProfileError, match="fixture 'w': gobo_slot = 0: a projected gobo needs an outer cone "
                                           "narrower than 180 degrees"):
        params.update()


@pytest.mark.parametrize('variant', ['llvm_ad_rgb', 'scalar_rgb'])
def test_a_quadspot_with_the_wheel_projects_as_the_rigs_fixture(variant):
    """A quadspot given the same gobo wheel (``gobo_atlas``, ``gobo_tiles``, ``gobo_slot`` 1, ``gobo_rotation``
    -75 degrees, then slot 0 at 30 through ``params.update()``) sends to floor points what the rig's fixture
    'c' in that slot does (the rig checked against NumPy above), in a JIT and a scalar variant."""
    from mi_quadspot.emitters.quadrig import quadspot_dicts
    from mi_quadspot.emitters.wheel import atlas_texture
    from mi_quadspot.scene import set_variant
    set_variant('llvm_ad_rgb')
    rig_scene = load_rig()
    rig_params = mi.traverse(rig_scene)
    rig = rig_scene.emitters()[0]
    rng = np.random.default_rng(8)
    points = np.array(FIXTURES[2]['target'], float) + np.c_[rng.uniform(-1.0, 1.0, (300, 2)), np.zeros(300)]
    expected = []
    for slot, turn in ((1, -75.0), (0, 30.0)):
        rig_params['rig.gobo_slot'] = mi.Int32([-1, -1, slot])
        rig_params['rig.gobo_rotation'] = mi.Float([0.0, 0.0, turn])
        rig_params.update()
        p = mi.Point3f(*[mi.Float(points[:, k]) for k in range(3)])
        expected.append(np.array(rig.fixture_intensity(mi.UInt32(np.full(300, 2)), p)[0], dtype=np.float64).T)
    set_variant(variant)
    texture, count = atlas_texture(tiles())
    spot = dict(quadspot_dicts([FIXTURES[2]])['c'], gobo_atlas=texture, gobo_tiles=count, gobo_slot=1,
                gobo_rotation=-75.0)
    scene = mi.load_dict({'type': 'scene', 'c': spot})
    params = mi.traverse(scene)
    emitter = scene.emitters()[0]
    for k, (slot, turn) in enumerate(((1, -75.0), (0, 30.0))):
        if k:
            params['c.gobo_slot'], params['c.gobo_rotation'] = slot, turn
            params.update()
        if variant.startswith('scalar'):
            got = np.array([np.array(emitter.fixture_intensity(0, mi.Point3f(*q))[0]) for q in points])
        else:
            got = np.array(emitter.fixture_intensity(0, mi.Point3f(*[mi.Float(points[:, j]) for j in range(3)]))[0],
                           dtype=np.float64).T
        peak = expected[k].max()
        assert peak > 0 and np.max(np.abs(got - expected[k])) < 1e-5 * peak, (variant, slot)


def test_a_quadspots_wheel_is_checked_and_a_refused_update_restores_it(variant_llvm):
    """A quadspot's ``gobo_slot`` outside the atlas (at load and in an update: the update is refused and
    the emitter keeps its slot and turn), a ``gobo_slot`` without ``gobo_atlas``, and a quadspot with a
    wheel nested in a quadrig (the wheel belongs to the rig): errors naming the parameter and the value."""
    from mi_quadspot.emitters.quadrig import quadspot_dicts
    from mi_quadspot.emitters.wheel import atlas_texture
    from mi_quadspot.profiles import ProfileError
    texture, count = atlas_texture(tiles())
    spot = dict(quadspot_dicts([FIXTURES[0]])['a'], gobo_atlas=texture, gobo_tiles=count)
    with pytest.raises(RuntimeError, match="'a': gobo_slot = 2: must be -1 \\(open\\) or a slot"):
        mi.load_dict({'type': 'scene', 'a': dict(spot, gobo_slot=2)})
    with pytest.raises(RuntimeError, match="'a': gobo_slot = 1.5: must be a whole number"):
        mi.load_dict({'type': 'scene', 'a': dict(spot, gobo_slot=1.5)})
    with pytest.raises(RuntimeError, match="gobo_slot = 1 without a gobo wheel"):
        mi.load_dict({'type': 'scene', 'a': dict(quadspot_dicts([FIXTURES[0]])['a'], gobo_slot=1)})
    scene = mi.load_dict({'type': 'scene', 'a': dict(spot, gobo_slot=1, gobo_rotation=10.0)})
    params = mi.traverse(scene)
    params['a.gobo_slot'], params['a.gobo_rotation'] = 3, 20.0
    with pytest.raises(ProfileError, match="gobo_slot = 3"):
        params.update()
    assert params['a.gobo_slot'][0] == 1 and params['a.gobo_rotation'][0] == 10.0
    with pytest.raises(RuntimeError, match="a quadspot with a gobo wheel cannot be a rig's fixture"):
        mi.load_dict({'type': 'quadrig', 'a': spot})
