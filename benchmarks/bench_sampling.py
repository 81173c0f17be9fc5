"""Emission sampling: ptracer noise with quadspot's profile importance sampling against uniform cone sampling.

``quadspot_uniform`` is the quadspot emitter with ``sample_ray`` replaced by
the strategy of Mitsuba's ``spot``: directions uniform over the profile's
outer cone (uniform in ``u``, since ``d omega = 2 pi du``), each weighed by
``D / pdf``.  Everything else (profile, intensity, evaluation) is quadspot's.

The reference image is the ``direct`` integrator's render of the same scene:
for a delta light over a diffuse plane it has no noise but that of pixel
integration.
"""

import gc
import math
import time

import numpy as np

from common import cache_text, interleave, jit_kernels, summary

PROFILES = {'soft': {'field_angle': 39.0}, 'hard': {'field_angle': 39.0},
            'warn': {'field_angle': 39.0}}
_uniform_classes = {}


def make_uniform_class():
    """The ``quadspot_uniform`` class for the active variant (built like mi_quadspot.register)."""
    import drjit as dr
    import mitsuba as mi
    from mi_quadspot import profiles
    from mi_quadspot.emitters import plugin_class
    from mi_quadspot.emitters.quadspot import QuadSpot

    class QuadSpotUniform(QuadSpot):
        """quadspot with uniform cone sampling of emitted rays (Mitsuba spot's strategy)."""

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            profile = self.profile()
            u_end = profile.u_end
            u = mi.Float(sample2.x * u_end)  # uniform over the outer cone
            x, y, z = profiles.direction_from_u(u, (2 * math.pi) * sample2.y)
            local_dir = mi.Vector3f(x, y, z)
            si = dr.zeros(mi.SurfaceInteraction3f)
            si.time = time
            si.p = self.m_to_world.translation()
            wavelengths, weight = self.sample_wavelengths(si, sample1, active)
            weight = weight * self._gobo(profile, local_dir, si, active)
            # D / pdf with pdf = 1 / (2 pi u_end) per steradian.
            weight = weight * (mi.Float(profile.value(u)) * (2 * math.pi) * u_end
                               * self._axis_scale(profile))
            ray = mi.Ray3f(si.p, self.m_to_world @ local_dir, time, wavelengths)
            return ray, dr.select(active, weight, 0.0)

    return plugin_class(QuadSpotUniform)


def register_uniform():
    import mitsuba as mi
    variant = mi.variant()
    if variant not in _uniform_classes:
        cls = make_uniform_class()
        mi.register_emitter('quadspot_uniform', lambda props: cls(props))
        _uniform_classes[variant] = cls


def scene_dict(emitter_type, profile, integrator, res):
    import mitsuba as mi
    T = mi.ScalarTransform4f
    integ = {'type': integrator}
    if integrator == 'ptracer':
        integ['max_depth'] = 2  # light -> floor -> camera, what `direct` computes
    return {
        'type': 'scene', 'integrator': integ,
        'floor': {'type': 'rectangle', 'to_world': T().scale(4.0),
                  'bsdf': {'type': 'diffuse', 'reflectance': {'type': 'rgb', 'value': 0.5}}},
        'light': dict(type=emitter_type, profile=profile, intensity={'type': 'rgb', 'value': 20.0},
                      to_world=T().look_at(origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0]),
                      **PROFILES[profile]),
        'sensor': {'type': 'perspective', 'fov': 45,
                   'to_world': T().look_at(origin=[0, -5, 5], target=[0, 0, 0], up=[0, 0, 1]),
                   'film': {'type': 'hdrfilm', 'width': res, 'height': res,
                            'rfilter': {'type': 'box'}},
                   'sampler': {'type': 'independent', 'sample_count': 1}}}


def _render(scene, spp, seed):
    import drjit as dr
    import mitsuba as mi
    t0 = time.perf_counter()
    img = mi.render(scene, spp=spp, seed=seed)
    dr.eval(img)
    dr.sync_thread()
    return time.perf_counter() - t0, np.asarray(img, dtype=np.float64)


def run(quick, log):
    import drjit as dr
    import mitsuba as mi
    register_uniform()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    res, spp, ref_spp = (64, 4, 64) if quick else (192, 64, 4096)
    reps = 2 if quick else 11
    result = {'params': {'res': res, 'spp': spp, 'ref_spp': ref_spp, 'reps': reps,
                         'profiles': PROFILES}}
    for profile in PROFILES:
        ref_scene = mi.load_dict(scene_dict('quadspot', profile, 'direct', res))
        _, ref = _render(ref_scene, ref_spp, 12345)
        del ref_scene
        # A second reference with other seeds: how noisy the reference itself is.
        ref_scene = mi.load_dict(scene_dict('quadspot', profile, 'direct', res))
        _, ref2 = _render(ref_scene, ref_spp, 54321)
        del ref_scene
        scenes = {'importance': mi.load_dict(scene_dict('quadspot', profile, 'ptracer', res)),
                  'uniform': mi.load_dict(scene_dict('quadspot_uniform', profile, 'ptracer', res))}
        rmse = {k: [] for k in scenes}
        means = {k: [] for k in scenes}
        seeds = iter(range(1, 10 ** 6))

        kernels = {k: [] for k in scenes}

        def case(kind):
            def once():
                dr.kernel_history_clear()
                t, img = _render(scenes[kind], spp, next(seeds))
                kernels[kind].append(jit_kernels(dr.kernel_history()))
                rmse[kind].append(float(np.sqrt(np.mean((img - ref) ** 2))))
                means[kind].append(float(img.mean()))
                return t
            return once
        times = interleave({k: case(k) for k in scenes}, reps)
        for k in rmse:  # drop the warm-up round, keep the timed rounds side by side
            rmse[k], means[k] = rmse[k][1:], means[k][1:]
        eq_spp = [a / b for a, b in zip(rmse['importance'], rmse['uniform'])]
        t_ratio = [a / b for a, b in zip(times['importance'], times['uniform'])]
        # Equal time: RMSE ~ 1/sqrt(spp) for an unbiased estimator, so the uniform
        # sampler given the importance sampler's time has RMSE * sqrt(t_uniform / t_importance).
        eq_time = [e * math.sqrt(t) for e, t in zip(eq_spp, t_ratio)]
        # Check the 1/sqrt(spp) law on this scene: importance sampling at 4x spp.
        _, img4 = _render(scenes['importance'], 4 * spp, 999)
        slope = math.log(float(np.sqrt(np.mean((img4 - ref) ** 2))) / np.median(rmse['importance'])) / math.log(4)
        ref_mean = float(ref.mean())
        result[profile] = {
            'times': times, 'time_summary': {k: summary(v) for k, v in times.items()},
            'rmse': {k: summary(v) for k, v in rmse.items()},
            'relative_rmse': {k: summary([x / ref_mean for x in v]) for k, v in rmse.items()},
            'rmse_ratio_equal_spp': summary(eq_spp), 'time_ratio': summary(t_ratio),
            'rmse_ratio_equal_time': summary(eq_time),
            'mean_over_reference': {k: summary([m / ref_mean for m in v]) for k, v in means.items()},
            'reference_rmse': float(np.sqrt(np.mean((ref2 - ref) ** 2))) / math.sqrt(2),
            'spp_slope': slope,
            'timed_kernels': {k: cache_text([x for ks in v[1:] for x in ks]) for k, v in kernels.items()}}
        log(f"  {profile}: RMSE ratio equal spp {summary(eq_spp)['median']:.3f}, "
            f"time ratio {summary(t_ratio)['median']:.3f}, equal time {summary(eq_time)['median']:.3f}, "
            f"mean/ref {np.median(means['importance']) / ref_mean:.4f} / {np.median(means['uniform']) / ref_mean:.4f}, "
            f"slope {slope:.3f}")
        del scenes
        gc.collect()
    return result
