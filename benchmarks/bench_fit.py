"""Fitting: wall time and iterations until the synthetic fit of mi_quadspot.fit is within 0.1 degree.

The synthetic problem is the one of the fitting issue (tests/fit/,
test01_recovery), set up again here: a quadspot over a diffuse plane with
field angle 30 degrees, intensity 5 and a known aim; the fit starts 15 degrees
wide, at intensity 3.5 and aimed elsewhere, and fits field angle, intensity
and rotation with ``prb`` at 8 spp.
"""

import importlib
import inspect
import math
import time

import numpy as np

TOLERANCE_DEG = 0.1
TRUE = dict(field_angle=30.0, intensity=5.0, origin=[0.3, 0.2, 2.5], target=[-0.2, 0.1, 0.0])
START = dict(field_angle=45.0, intensity=3.5, target=[0.1, -0.2, 0.0])
PARAMS = ['light.field_angle', 'light.intensity.value', 'light.to_world.rotation']


def plane_scene(profile, field_angle, intensity, aim_target, spp, res):
    import mitsuba as mi
    look = mi.ScalarTransform4f().look_at
    return mi.load_dict({
        'type': 'scene',
        'integrator': {'type': 'prb', 'max_depth': 2},
        'sensor': {'type': 'perspective', 'fov': 60, 'to_world': look(origin=[0, 0, 4], target=[0, 0, 0], up=[0, 1, 0]),
                   'film': {'type': 'hdrfilm', 'width': res, 'height': res, 'rfilter': {'type': 'box'}},
                   'sampler': {'type': 'independent', 'sample_count': spp}},
        'plane': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale(3), 'bsdf': {'type': 'diffuse'}},
        'light': {'type': 'quadspot', 'profile': profile, 'field_angle': field_angle,
                  'intensity': {'type': 'rgb', 'value': intensity},
                  'to_world': look(origin=TRUE['origin'], target=aim_target, up=[0, 1, 0])},
    })


def _angle_between(a, b):
    a, b = np.asarray(a) / np.linalg.norm(a), np.asarray(b) / np.linalg.norm(b)
    return math.degrees(2 * math.atan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def run(quick, log):
    try:
        fit = importlib.import_module('mi_quadspot.fit')
    except ImportError as e:
        log(f'  fitting: mi_quadspot.fit has not landed ({e})')
        return {'landed': False, 'reason': f'mi_quadspot.fit is not importable: {e}'}
    if not hasattr(fit, 'fit_scene'):
        return {'landed': False, 'reason': 'mi_quadspot.fit has no fit_scene function'}
    import mitsuba as mi
    res, iterations, reps = (32, 40, 1) if quick else (48, 150, 3)
    out = {'landed': True, 'params': {'res': res, 'iterations': iterations, 'spp': 8, 'reps': reps,
                                      'true': TRUE, 'start': START, 'fitted': PARAMS,
                                      'signature': str(inspect.signature(fit.fit_scene))}, 'runs': {}}
    true_direction = np.subtract(TRUE['target'], TRUE['origin'])
    for profile in ('soft', 'hard'):
        target = np.array(mi.render(plane_scene(profile, TRUE['field_angle'], TRUE['intensity'],
                                                TRUE['target'], 256, res), seed=99))
        runs = []
        for rep in range(reps):
            scene = plane_scene(profile, START['field_angle'], START['intensity'], START['target'], 8, res)
            trace = []
            t0 = time.perf_counter()

            def callback(i, loss, values):
                trace.append((i, time.perf_counter() - t0, float(values['light.field_angle'])))
            result = fit.fit_scene(scene, target, PARAMS, iterations=iterations, spp=8, seed=1000 * rep,
                                   callback=callback)
            wall = time.perf_counter() - t0
            errors = [abs(a - TRUE['field_angle']) for _, _, a in trace]
            first = next((k for k, e in enumerate(errors) if e < TOLERANCE_DEG), None)
            stays = next((k for k in range(len(errors)) if all(e < TOLERANCE_DEG for e in errors[k:])), None)
            values = result.values
            runs.append({
                'wall_s': wall, 'iterations_run': len(trace),
                'first_within': None if first is None else {'iterations': first + 1, 'seconds': trace[first][1]},
                'stays_within': None if stays is None else {'iterations': stays + 1, 'seconds': trace[stays][1]},
                'first_iteration_s': trace[0][1] if trace else None,
                'final_field_angle': values['light.field_angle'],
                'final_intensity': values['light.intensity.value'],
                'final_aim_error_deg': _angle_between(values['light.to_world.rotation']['direction'],
                                                      true_direction)})
            log(f"  fit {profile} run {rep}: {wall:.1f} s, field {values['light.field_angle']:.4f}, "
                f"within {TOLERANCE_DEG} deg at iteration "
                f"{runs[-1]['first_within']['iterations'] if first is not None else 'never'}")
            del scene
        out['runs'][profile] = runs
    return out
