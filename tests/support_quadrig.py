"""What the rig tests share: the IES file, the fixtures of the rig scenes."""

import math

import mitsuba as mi
import numpy as np


Z_MAX = 4.5  # |difference| / standard error allowed: a false alarm is rarer than 1 in 10^5 per value


def look_at(origin, target):
    up = [0, 1, 0] if origin[:2] == target[:2] else [0, 0, 1]
    return mi.ScalarTransform4f().look_at(origin=list(origin), target=list(target), up=up)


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
