"""quadvolpath against Mitsuba's volpath in haze: noise at equal time, time per sample, without haze.

Scenes:
- the hazy random rig: benchmarks/bench_rig.py's random fixtures (mixed profiles, 5-9 m high, aimed
  at random points of a 20 x 20 m floor) in a box of homogeneous haze (sigma_t 0.03/m, albedo 0.9,
  HG g = 0.4, the issue's), camera inside looking across the stage, max_depth 2 (single
  scattering: the beams), at 10, 60 and 300 fixtures (3000 with --full);
- narrow beams: 60 soft fixtures of 2 to 5 degrees (field angle) in the same haze;
- the theatre: scene_objects.mvr by ``stage.scene.load_stage(haze=0.015)`` (72 pendants as one
  quadrig), max_depth 3;
- without haze: the random rig of 60 fixtures over the floor, no medium (cost of quadvolpath
  where it has nothing to do, against volpath and path).

Relative RMSE against a reference: the mean of two renders by quadvolpath at ``REF_FACTOR``
times the samples (other seeds), the reference's own variance (a quarter of the mean squared
difference of the two) subtracted from each integrator's mean squared error
(:func:`reference`, :func:`rel_rmse_of`: both integrators are unbiased, so that noise adds the
same to both and would flatter the worse one); equal-time ratio = (RMSE_q / RMSE_v) *
sqrt(time_q / time_v). Times: warm, interleaved
rounds, median [quartiles] of the per-round ratio. Blender Cycles (bpy 5.0.1, found in the
environment or in BPY_PATH; the benchmark does not download it): where it imports, the hazy rig
at 10, 60 and 300 fixtures as Cycles spot lights (:data:`CYCLES_SPOTS`), each renderer against
its own reference (:func:`compare_cycles`); where it does not, skipped with the reason
(:func:`cycles_status`). Peak memory of both integrators per fixture count
(a fresh process each). The pixel floor of the rig's rows (:func:`pixel_floor`): the noise an
estimator exact along each camera ray would still have, the pixel integral's. The rig at 60 and
300 fixtures and the narrow beams again with the stratified pixel sampler of hazy stage plots
(``stage.scene.HAZE_SAMPLER``) for both integrators. ``--breakdown``: the squared error of the haze alone and the floor alone;
``--variants``: quadvolpath's options (beam_samples, candidates) against its defaults.

Run ``python benchmarks/bench_haze.py [--quick] [--full]``; writes benchmarks/RESULTS_haze.md.
"""

import argparse
import json
import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))
from bench_rig import rig_rows, rel_rmse, render  # noqa: E402
from common import fmt_ratio, interleave, machine_info, ratio, summary  # noqa: E402

REF_FACTOR = 16
#: Renders (seeds) whose squared errors are averaged per integrator: volpath's error is heavy-tailed
#: (a rare collision next to a narrow beam's lamp), so one render's squared error usually falls
#: short of its mean and is a noisy figure (squared relative error over four seeds at 80 x 60, mean
#: +- standard error: 300 fixtures 0.84 +- 0.09; 2-5 degree beams 609 +- 480, quadvolpath 1.24 +- 0.05).
ERROR_SEEDS = 8


def hazy_rig(count, res, spp, integrator, kinds=None, haze=True, floor=True, sampler='independent', **options):
    """The hazy random rig; ``sampler``: the pixel sampler's type (Mitsuba's default ``independent``
    for the main table, ``stage.scene.HAZE_SAMPLER`` for the stratified rows)."""
    import mitsuba as mi
    from mi_quadspot.emitters.quadrig import attach_scene, rig_dict
    T = mi.ScalarTransform4f()
    ref = {'type': 'ref', 'id': 'haze'}
    scene = {'type': 'scene', 'integrator': {'type': integrator, 'max_depth': 2, **options},
             'sensor': {'type': 'perspective', 'fov': 75.0,
                        'to_world': T.look_at(origin=[0, -17, 4], target=[0, 0, 2.5], up=[0, 0, 1]),
                        'film': {'type': 'hdrfilm', 'width': res[0], 'height': res[1],
                                 'rfilter': {'type': 'box'}, 'pixel_format': 'rgb'},
                        'sampler': {'type': sampler, 'sample_count': spp}},
             'floor': {'type': 'rectangle', 'to_world': T.scale([10, 10, 1]), 'bsdf': {'type': 'diffuse'}},
             'rig': rig_dict(rig_rows(count, kinds=kinds))}
    if not floor:
        del scene['floor']
    if haze:
        scene['haze'] = {'type': 'homogeneous', 'sigma_t': 0.03, 'albedo': 0.9, 'phase': {'type': 'hg', 'g': 0.4}}
        scene['sensor']['medium'] = ref
        scene['box'] = {'type': 'cube', 'to_world': T.translate([0, 0, 5]).scale([12, 19, 6]),
                        'bsdf': {'type': 'null'}, 'interior': ref}
    scene = mi.load_dict(scene)
    attach_scene(scene)
    return scene


def theatre(res, spp, integrator):
    import mitsuba as mi
    from mi_quadspot.stage import mvr, scene as stage_scene
    path = os.path.join(os.path.dirname(os.path.dirname(HERE)), 'shared', 'stage', 'scene_objects.mvr')
    if not os.path.exists(path):
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(HERE))), 'shared', 'stage',
                            'scene_objects.mvr')
    plot = mvr.read_mvr(path)
    d = stage_scene.scene_dict(plot, '/tmp/bench_haze_meshes', resolution=res, spp=spp, haze=0.015)
    d['integrator']['type'] = integrator
    from mi_quadspot.emitters import attach_scene
    scene = mi.load_dict(d)
    attach_scene(scene)
    return scene


def save_pair(prefix, image_v, image_q, reference, spp_v, spp_q):
    """The two renders as sRGB PNGs at one exposure (the reference's 99.5th percentile luminance is white)."""
    import mitsuba as mi
    lum = reference[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    exposure = 1.0 / max(float(np.percentile(lum, 99.5)), 1e-12)
    for image, what in ((image_v, f'volpath_{spp_v}spp'), (image_q, f'quadvolpath_{spp_q}spp')):
        bitmap = mi.Bitmap(np.clip(image[..., :3] * exposure, 0, 1).astype(np.float32))
        bitmap.convert(mi.Bitmap.PixelFormat.RGB, mi.Struct.Type.UInt8, True).write(f'{prefix}_{what}.png')


def reference(scene, spp):
    """``(image, variance)``: the mean of two renders of ``scene`` at ``spp`` (seeds 1000 and 2000)
    and its own per-pixel variance averaged over the image, ``mean((a - b)^2) / 4`` (the two
    independent: ``E (a - b)^2 = 2 var``, the mean's variance half a render's)."""
    a, _ = render(scene, spp, seed=1000)
    b, _ = render(scene, spp, seed=2000)
    return 0.5 * (a + b), float(np.mean((a - b) ** 2)) / 4.0


def rel_rmse_of(image, ref):
    """Relative RMSE of ``image`` against ``ref = (reference image, its variance)``, the reference's
    variance subtracted from the mean squared error (not below 0)."""
    return rel_rmse_of_many([image], ref)[0]


def rel_rmse_of_many(images, ref):
    """``(relative RMSE, its relative spread)`` of renders ``images`` (other seeds) against ``ref``:
    the square root of their mean squared error less the reference's variance, over the reference's
    mean; the spread is the standard error of that mean squared error over the mean (0 for one)."""
    image_ref, variance = ref
    mse = np.array([float(np.mean((image - image_ref) ** 2)) for image in images]) - variance
    spread = float(mse.std(ddof=1) / math.sqrt(len(mse)) / max(mse.mean(), 1e-30)) if len(mse) > 1 else 0.0
    return math.sqrt(max(float(mse.mean()), 0.0)) / float(np.mean(image_ref)), spread


def compare(name, make, spp_q, spp_v, reps, log, save=None, floor=False, lamps_off=False):
    """RMSE of both against a quadvolpath reference (its variance subtracted); interleaved times; the
    equal-time ratio; ``floor``: also quadvolpath's pixel floor (:func:`pixel_floor`, box filter
    scenes) and the equal-time ratio an estimator exact along each ray would reach at volpath's
    time per sample (the floor over volpath's RMSE); ``lamps_off``: also quadvolpath with
    ``lamp_share = 0`` (every position uniform, Mitsuba's render), interleaved with the others
    (``make`` then takes the integrator's options)."""
    t0 = time.time()
    q, v = make('quadvolpath', spp_q), make('volpath', spp_v)
    ref = reference(make('quadvolpath', spp_q * REF_FACTOR), spp_q * REF_FACTOR)
    reference_image = ref[0]
    runs = {'q': lambda: render(q, spp_q, seed=1)[1], 'v': lambda: render(v, spp_v, seed=2)[1]}
    if lamps_off:
        q0 = make('quadvolpath', spp_q, lamp_share=0.0)
        runs['q0'] = lambda: render(q0, spp_q, seed=1)[1]
    times = interleave(runs, reps)
    images_q = [render(q, spp_q, seed=3 + 2 * k)[0] for k in range(ERROR_SEEDS)]
    images_v = [render(v, spp_v, seed=4 + 2 * k)[0] for k in range(ERROR_SEEDS)]
    (e_q, spread_q), (e_v, spread_v) = rel_rmse_of_many(images_q, ref), rel_rmse_of_many(images_v, ref)
    image_q, image_v = images_q[0], images_v[0]
    e_ref = math.sqrt(ref[1]) / float(np.mean(reference_image))
    assert all(np.all(np.isfinite(im)) and np.all(im >= 0) for im in images_q)
    if save:
        save_pair(save, image_v, image_q, reference_image, spp_v, spp_q)
    t_ratio = ratio(times, 'q', 'v')
    per_sample = summary([a / spp_q / (b / spp_v) for a, b in zip(times['q'], times['v'])])
    equal_time = (e_q / e_v) * math.sqrt(t_ratio['median'])
    row = dict(name=name, spp_q=spp_q, spp_v=spp_v, rmse_q=e_q, rmse_v=e_v, spread_q=spread_q, spread_v=spread_v,
               time_ratio=t_ratio,
               per_sample=per_sample, equal_time=equal_time, mean_ref=float(reference_image.mean()),
               mean_v=float(image_v.mean()), rmse_ref=e_ref)
    if lamps_off:
        e_0, spread_0 = rel_rmse_of_many([render(q0, spp_q, seed=3 + 2 * k)[0] for k in range(ERROR_SEEDS)], ref)
        t_0 = ratio(times, 'q', 'q0')
        row['off'] = dict(rmse=e_0, spread=spread_0, time=t_0, equal_time=(e_q / e_0) * math.sqrt(t_0['median']),
                          equal_time_v=(e_0 / e_v) * math.sqrt(ratio(times, 'q0', 'v')['median']))
    if floor:
        row['floor'], row['floor_share'], row['floor_spread'] = pixel_floor(q, spp_q)
        row['floor_bound'] = row['floor'] / e_v
    row['seconds'] = time.time() - t0
    off = row.get('off')
    log(f"{name}: rmse quadvolpath {e_q:.4f} (+-{spread_q:.0%} in its square, {spp_q} spp) volpath {e_v:.4f} "
        f"(+-{spread_v:.0%}, {spp_v} spp), reference's own "
        f"{e_ref:.4f}; time q/v "
        f"{fmt_ratio(t_ratio)}; per sample {fmt_ratio(per_sample)}; equal-time rmse ratio {equal_time:.3f} "
        + (f"; lamp_share 0: rmse {off['rmse']:.4f} (+-{off['spread']:.0%}), time q / it {fmt_ratio(off['time'])}, "
           f"equal-time q / it {off['equal_time']:.3f}, it / volpath {off['equal_time_v']:.3f} " if off else '')
        + f"{pixel_floor_text(row)}[{row['seconds']:.0f} s]")
    return row


def pixel_floor_text(row):
    if 'floor' not in row:
        return ''
    return (f"pixel floor {row['floor']:.4f} (+-{row['floor_spread']:.0%}; {row['floor_share']:.0%} of quadvolpath's "
            f"noise), floor / volpath {row['floor_bound']:.3f} ")


def run(args, log):
    res = (64, 48) if args.quick else (120, 90)
    spp = 4 if args.quick else 8
    reps = 3 if args.quick else 5
    rows = []
    counts = [10, 60, 300] + ([3000] if args.full else [])
    for count in counts:
        rows.append(compare(f'random rig, {count} fixtures', lambda i, s, c=count, **o: hazy_rig(c, res, s, i, **o),
                            spp, spp, reps, log, floor=count <= 300, lamps_off=True))
    narrow = [dict(profile='soft', field_angle=a) for a in (2.0, 3.0, 4.0, 5.0)]
    rows.append(compare('narrow beams (2-5 degrees), 60 fixtures',
                        lambda i, s, **o: hazy_rig(60, res, s, i, kinds=narrow, **o), spp, spp, reps, log, floor=True,
                        lamps_off=True))
    # The same rows with the stratified pixel sampler of hazy stage plots.
    from mi_quadspot.stage.scene import HAZE_SAMPLER
    stratified = [compare(f'random rig, {count} fixtures',
                          lambda i, s, c=count: hazy_rig(c, res, s, i, sampler=HAZE_SAMPLER),
                          spp, spp, reps, log) for count in (60, 300)]
    stratified.append(compare('narrow beams (2-5 degrees), 60 fixtures',
                              lambda i, s: hazy_rig(60, res, s, i, kinds=narrow, sampler=HAZE_SAMPLER),
                              spp, spp, reps, log))
    theatre_res = (80, 50) if args.quick else (160, 100)
    rows.append(compare('theatre (scene_objects.mvr), 72 beams', lambda i, s: theatre(theatre_res, s, i),
                        8 if args.quick else 36, 64 if args.quick else 256, max(2, reps - 2), log,
                        save=None if args.quick else os.path.join(os.path.dirname(HERE), 'docs', 'images',
                                                                  'theatre_haze')))
    # Without haze: quadvolpath where there is no medium, against volpath and path.
    scenes = {i: hazy_rig(60, res, spp, i, haze=False) for i in ('quadvolpath', 'volpath', 'path')}
    times = interleave({i: (lambda s=s: render(s, spp, seed=5)[1]) for i, s in scenes.items()}, reps)
    no_haze = {'quadvolpath/volpath': ratio(times, 'quadvolpath', 'volpath'),
               'quadvolpath/path': ratio(times, 'quadvolpath', 'path')}
    log(f"no haze: time quadvolpath / volpath {fmt_ratio(no_haze['quadvolpath/volpath'])}, "
        f"/ path {fmt_ratio(no_haze['quadvolpath/path'])}")
    mem = memory(counts, res, spp, log)
    reason = cycles_status()
    cycles = reason or [compare_cycles(c, res, spp, reps, log) for c in (10, 60, 300)]
    return rows, stratified, no_haze, mem, cycles, res, spp


def breakdown(count, kinds, res, spp, reps, log):
    """Where quadvolpath's noise and time go on the hazy rig: the squared error (the reference's own
    variance subtracted) of the whole, the haze alone (no floor) and the floor alone (no haze)
    against each one's reference, for both integrators; the whole's squared error on the pixels
    where the floor is lit (the floor alone's reference above its median of the floor's pixels),
    as a share of the whole's, and the share of the 1% worst pixels (fireflies; both shares with
    the reference's noise in); the time of quadvolpath with 1, 8 and 16 candidates per segment
    against volpath."""
    out, refs = {}, {}
    for part, opts in (('full', {}), ('haze only', dict(floor=False)), ('floor only', dict(haze=False))):
        refs[part] = ref = reference(hazy_rig(count, res, spp * REF_FACTOR, 'quadvolpath', kinds, **opts),
                                     spp * REF_FACTOR)
        for integrator in ('quadvolpath', 'volpath'):
            image, _ = render(hazy_rig(count, res, spp, integrator, kinds, **opts), spp, seed=7)
            error = np.mean((image - ref[0]) ** 2, axis=-1)  # per pixel (the shares: the reference's noise in)
            out[(part, integrator)] = float(error.mean()) - ref[1]
            if part == 'full':
                worst = np.sort(error.ravel())[::-1][:error.size // 100]
                out[('full', integrator, 'top 1% share')] = float(worst.sum() / max(error.sum(), 1e-30))
                refs[('error', integrator)] = error
        out[(part, 'mean')] = float(ref[0].mean())
    floor = np.mean(refs['floor only'][0], axis=-1)
    lit = floor > np.median(floor[floor > 0])
    for integrator in ('quadvolpath', 'volpath'):
        error = refs[('error', integrator)]
        out[('full', integrator, 'lit floor share')] = float(error[lit].sum() / max(error.sum(), 1e-30))
    scenes = {f'q{c}': hazy_rig(count, res, spp, 'quadvolpath', kinds, candidates=c) for c in (1, 8, 16)}
    scenes['v'] = hazy_rig(count, res, spp, 'volpath', kinds)
    times = interleave({k: (lambda s=s: render(s, spp, seed=5)[1]) for k, s in scenes.items()}, reps)
    for c in (1, 8, 16):
        out[f'time q{c}/v'] = ratio(times, f'q{c}', 'v')
    log(f"breakdown {count} fixtures{' (narrow)' if kinds else ''}: " + '; '.join(
        f"{k}: {fmt_ratio(v) if isinstance(v, dict) else f'{v:.4g}'}" for k, v in out.items()))
    return out


def pixel_floor(scene, spp, positions=32, reps=16, seed=0):
    """The relative RMSE at ``spp`` samples per pixel of an estimator exact along each camera ray:
    the pixel integral's own noise, which no choice of distances or fixtures along the ray removes.

    ``positions`` sub-pixel positions per pixel (uniform, as Mitsuba's ``independent`` sampler
    draws them; the rig's box filter weighs them alike) each get ``reps`` independent estimates by
    the scene's integrator (``Integrator.sample`` on the sensor's rays), whose mean is the ray's
    value m(x) up to a variance s^2 / reps. Per pixel, the variance of m over the positions (its
    sample variance less the mean of s^2 / reps) over ``spp`` is what a render of ``spp`` samples
    would still have; its mean over the pixels and channels, rooted, over the image's mean. Also
    returns the share of that floor in the integrator's own noise at ``spp`` (its per-ray variance
    s^2 and the floor together) and the floor's squared error's standard error over the pixels,
    relative (the lamps' pixels make it heavy-tailed)."""
    import mitsuba as mi
    sensor = scene.sensors()[0]
    width, height = sensor.film().crop_size()
    n = width * height * positions
    rng = np.random.default_rng(seed)
    pixel = np.arange(n) // positions
    u = (pixel % width + rng.random(n)) / width
    v = (pixel // width + rng.random(n)) / height
    ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(u, v), mi.Point2f(0.5, 0.5))
    media = [m for shape in scene.shapes() for m in (shape.interior_medium(),) if m is not None]
    medium = media[0] if media else None  # the hazy rig's camera is inside its box of haze
    integrator, sampler = scene.integrator(), mi.load_dict({'type': 'independent'})
    s1 = np.zeros((n, 3))
    s2 = np.zeros((n, 3))
    for k in range(reps):
        sampler.seed(seed * 1000 + k + 1, n)
        value, _, _ = integrator.sample(scene, sampler, ray, medium, mi.Bool(True))
        value = np.array(mi.Color3f(value), dtype=np.float64).T
        s1 += value
        s2 += value ** 2
    mean = s1 / reps
    per_ray = np.maximum(s2 - reps * mean ** 2, 0.0) / (reps - 1)  # s^2, an estimate's variance given its ray
    mean, per_ray = mean.reshape(-1, positions, 3), per_ray.reshape(-1, positions, 3)
    between = (mean.var(axis=1, ddof=1) - per_ray.mean(axis=1) / reps).mean(axis=1)  # Var_x m(x) per pixel
    floor = float(np.mean(between)) / spp
    spread = float(between.std(ddof=1) / math.sqrt(len(between))) / spp / max(floor, 1e-30)
    own = float(np.mean(per_ray)) / spp
    scale = float(np.mean(mean))
    return math.sqrt(max(floor, 0.0)) / scale, floor / max(floor + own, 1e-30), spread


#: quadvolpath's options compared by --variants, against the defaults.
VARIANTS = ({}, {'beam_samples': 2}, {'candidates': 4}, {'candidates': 16}, {'candidates': 32})


def variants(count, kinds, res, spp, reps, log):
    """quadvolpath with each of VARIANTS against its defaults on the hazy rig: relative RMSE (mean over
    3 seeds) against one reference (its variance subtracted), interleaved time ratio and the
    equal-time RMSE ratio."""
    ref = reference(hazy_rig(count, res, spp * REF_FACTOR, 'quadvolpath', kinds), spp * REF_FACTOR)
    scenes = {str(o): hazy_rig(count, res, spp, 'quadvolpath', kinds, **o) for o in VARIANTS}
    errors = {k: float(np.mean([rel_rmse_of(render(sc, spp, seed=20 + i)[0], ref) for i in range(3)]))
              for k, sc in scenes.items()}
    times = interleave({k: (lambda sc=sc: render(sc, spp, seed=5)[1]) for k, sc in scenes.items()}, reps)
    base = str({})
    for k in scenes:
        t = ratio(times, k, base)
        log(f"variants {count} fixtures{' (narrow)' if kinds else ''} {k}: rmse {errors[k]:.4f}, time / defaults "
            f"{fmt_ratio(t)}, equal-time rmse / defaults {errors[k] / errors[base] * math.sqrt(t['median']):.3f}")


_MEMORY_CHILD = """
import sys
sys.path[:0] = {paths!r}
def status(key):  # VmHWM, VmRSS of this process, KiB (ru_maxrss would carry the parent's peak over the exec)
    for line in open('/proc/self/status'):
        if line.startswith(key + ':'):
            return int(line.split()[1])
import mitsuba as mi
mi.set_variant('llvm_ad_rgb')
import mi_quadspot
from bench_haze import hazy_rig
from bench_rig import render
scene = hazy_rig({count}, {res!r}, {spp}, {integrator!r})
peak_load = status('VmHWM')
with open('/proc/self/clear_refs', 'w') as f:
    f.write('5')  # the high-water mark back to the current resident set
loaded = status('VmRSS')
render(scene, {spp})
print(loaded, max(peak_load, status('VmHWM')), status('VmHWM'))
"""


def peak_memory(count, res, spp, integrator):
    """Peak resident memory (MiB, VmHWM) of a fresh process that loads the hazy rig and renders it
    once, and the growth of the peak during the render (MiB): its own process, so nothing else counts."""
    import subprocess
    code = _MEMORY_CHILD.format(paths=[HERE, os.path.dirname(HERE)], count=count, res=tuple(res), spp=spp,
                                integrator=integrator)
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True, timeout=900)
    loaded, peak, render_peak = (int(v) / 1024 for v in out.stdout.split()[-3:])
    return peak, render_peak - loaded


def memory(counts, res, spp, log):
    """Peak memory of both integrators on the hazy rig at each count, and the beam table's kernel arrays."""
    from mi_quadspot.integrators.segments import BeamTable
    out = []
    for count in counts:
        row = {'count': count}
        for integrator in ('quadvolpath', 'volpath'):
            row[integrator] = peak_memory(count, res, spp, integrator)
        table = BeamTable(hazy_rig(count, (8, 8), 1, 'quadvolpath'))
        row['table_bytes'] = 4 * table.count * (3 + 3 + 1 + 1 + 2) + table.tree.nbytes()
        log(f"memory {count} fixtures: quadvolpath peak {row['quadvolpath'][0]:.0f} MiB (render +"
            f"{row['quadvolpath'][1]:.0f}), volpath {row['volpath'][0]:.0f} MiB (+{row['volpath'][1]:.0f}); "
            f"beam table and tree {row['table_bytes'] / 1024:.0f} KiB")
        out.append(row)
    return out


#: Where bpy is looked for besides the interpreter's own packages (``pip install --target DIR
#: bpy==5.0.1``: a separate folder keeps its numpy pins out of the project's environment).
BPY_PATH = os.environ.get('BPY_PATH', '')

#: The rig's profiles as Cycles spot lights: outer full angle (spot_size, degrees) and spot_blend
#: (the soft fraction of the cone); Cycles has no tau or measured profiles, so this is the
#: nearest spot light of each kind, not the same image (each renderer has its own reference).
CYCLES_SPOTS = {'soft': lambda k: (k['field_angle'], 0.5), 'hard': lambda k: (k['beam_angle'], 0.0),
                'dual': lambda k: (k['field_angle'], 1 - k['beam_angle'] / k['field_angle']),
                'warn': lambda k: (k['cutoff_angle'] / 2, 0.8),
                'linear': lambda k: (k['field_angle'], 1 - k['beam_angle'] / k['field_angle']),
                'smoothstep': lambda k: (k['field_angle'], 1 - k['beam_angle'] / k['field_angle'])}

_CYCLES_CHILD = """
import json, math, sys, time
sys.path += [p for p in [{bpy_path!r}] if p]
import bpy
rows, res, spp, seeds, out = {rows!r}, {res!r}, {spp}, {seeds!r}, {out!r}
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = 'CYCLES'
c = scene.cycles
c.device = 'CPU'
c.samples = spp
c.use_adaptive_sampling = False
c.use_denoising = False
c.use_light_tree = True
c.max_bounces, c.diffuse_bounces, c.glossy_bounces, c.transmission_bounces = 1, 0, 0, 0
c.volume_bounces = 0
c.transparent_max_bounces = 8
scene.render.threads_mode = 'FIXED'
scene.render.threads = 2
scene.render.resolution_x, scene.render.resolution_y = res
scene.render.resolution_percentage = 100
scene.render.image_settings.file_format = 'OPEN_EXR'
scene.render.image_settings.color_depth = '32'
scene.view_settings.view_transform = 'Standard'
world = bpy.data.worlds.new('black')
world.use_nodes = True
world.node_tree.nodes['Background'].inputs['Strength'].default_value = 0.0
scene.world = world
cam = bpy.data.cameras.new('cam')
cam.sensor_fit = 'HORIZONTAL'
cam.angle = math.radians(75.0)
cam_ob = bpy.data.objects.new('cam', cam)
scene.collection.objects.link(cam_ob)
scene.camera = cam_ob
from mathutils import Vector
cam_ob.location = (0, -17, 4)
cam_ob.rotation_euler = (Vector((0, 0, 2.5)) - Vector((0, -17, 4))).to_track_quat('-Z', 'Y').to_euler()
bpy.ops.mesh.primitive_plane_add(size=20.0)
floor = bpy.context.active_object
mat = bpy.data.materials.new('floor')
mat.use_nodes = True
nodes = mat.node_tree.nodes
nodes.clear()
diffuse = nodes.new('ShaderNodeBsdfDiffuse')
diffuse.inputs['Color'].default_value = (0.5, 0.5, 0.5, 1)
output = nodes.new('ShaderNodeOutputMaterial')
mat.node_tree.links.new(diffuse.outputs[0], output.inputs['Surface'])
floor.data.materials.append(mat)
bpy.ops.mesh.primitive_cube_add(size=2.0, location=(0, 0, 5))
box = bpy.context.active_object
box.scale = (12, 19, 6)
haze = bpy.data.materials.new('haze')
haze.use_nodes = True
nodes = haze.node_tree.nodes
nodes.clear()
scatter = nodes.new('ShaderNodeVolumeScatter')
scatter.inputs['Density'].default_value = 0.03 * 0.9
scatter.inputs['Anisotropy'].default_value = 0.4
absorb = nodes.new('ShaderNodeVolumeAbsorption')
absorb.inputs['Density'].default_value = 0.03 * 0.1
add = nodes.new('ShaderNodeAddShader')
output = nodes.new('ShaderNodeOutputMaterial')
links = haze.node_tree.links
links.new(scatter.outputs[0], add.inputs[0])
links.new(absorb.outputs[0], add.inputs[1])
links.new(add.outputs[0], output.inputs['Volume'])
try:
    haze.cycles.volume_sampling = 'EQUIANGULAR'
except Exception as error:
    print('volume_sampling', error, file=sys.stderr)
box.data.materials.append(haze)
for row in rows:
    light = bpy.data.lights.new(row['name'], 'SPOT')
    light.energy = 4 * math.pi * row['intensity']
    light.spot_size = math.radians(row['spot_size'])
    light.spot_blend = row['spot_blend']
    light.shadow_soft_size = 0.0
    ob = bpy.data.objects.new(row['name'], light)
    scene.collection.objects.link(ob)
    ob.location = row['position']
    ob.rotation_euler = (Vector(row['target']) - Vector(row['position'])).to_track_quat('-Z', 'Y').to_euler()
times = []
for k, seed in enumerate(seeds):
    c.seed = seed
    scene.render.filepath = out + f'_{{k}}.exr'
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    times.append(time.perf_counter() - start)
print(json.dumps(times))
"""


def cycles_status():
    """Whether Blender Cycles (bpy) can be compared here: the reason it is skipped, or None.
    The benchmark does not install bpy itself (`pip install --target BPY_PATH bpy==5.0.1`, a
    large download)."""
    import subprocess
    code = f"import sys; sys.path += [p for p in [{BPY_PATH!r}] if p]; import bpy; print(bpy.app.version_string)"
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    if out.returncode != 0:
        return f"skipped: bpy does not import ({out.stderr.strip().splitlines()[-1] if out.stderr else out.returncode}); " \
            "`pip install --target DIR bpy==5.0.1` and BPY_PATH=DIR to compare"
    return None


def cycles_render(rows, res, spp, seeds):
    """Cycles renders of the hazy rig (one subprocess, the scene built once): a list of images and
    the seconds each render call took."""
    import subprocess
    import tempfile
    import mitsuba as mi
    cycles_rows = [dict(name=r['name'], position=r['position'], target=r['target'], intensity=r['intensity'],
                        **dict(zip(('spot_size', 'spot_blend'), CYCLES_SPOTS[r['profile']](r)))) for r in rows]
    with tempfile.TemporaryDirectory() as folder:
        out = os.path.join(folder, 'cycles')
        code = _CYCLES_CHILD.format(bpy_path=BPY_PATH, rows=cycles_rows, res=tuple(res), spp=spp, seeds=list(seeds),
                                    out=out)
        done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=3000)
        if done.returncode != 0:
            raise RuntimeError(done.stderr[-2000:])
        times = json.loads(done.stdout.strip().splitlines()[-1])
        images = [np.array(mi.Bitmap(out + f'_{k}.exr'), dtype=np.float64)[..., :3] for k in range(len(seeds))]
    return images, times


def compare_cycles(count, res, spp, reps, log, kinds=None):
    """quadvolpath against Cycles on the hazy rig: each against its own reference (16x the samples,
    another seed), Cycles' times from its render calls after a warm-up, quadvolpath's in this process."""
    rows = rig_rows(count, kinds=kinds)
    ref_c, _ = cycles_render(rows, res, spp * REF_FACTOR, [1000])
    images_c, times_c = cycles_render(rows, res, spp, list(range(1, reps + 2)))
    e_c = float(np.mean([rel_rmse(im, ref_c[0]) for im in images_c]))
    scene = hazy_rig(count, res, spp, 'quadvolpath', kinds)
    reference, _ = render(hazy_rig(count, res, spp * REF_FACTOR, 'quadvolpath', kinds), spp * REF_FACTOR, seed=1000)
    render(scene, spp, seed=0)
    runs = [render(scene, spp, seed=1 + k) for k in range(reps + 1)]
    e_q = float(np.mean([rel_rmse(im[..., :3], reference[..., :3]) for im, _ in runs]))
    t_q, t_c = float(np.median([t for _, t in runs[1:]])), float(np.median(times_c[1:]))
    row = dict(count=count, rmse_q=e_q, rmse_c=e_c, time_q=t_q, time_c=t_c,
               equal_time=(e_q / e_c) * math.sqrt(t_q / t_c))
    log(f"cycles {count} fixtures: rmse quadvolpath {e_q:.4f} cycles {e_c:.4f}; time q {t_q:.3f} s, cycles "
        f"{t_c:.3f} s; equal-time rmse q / cycles {row['equal_time']:.3f}")
    return row


def _machine():
    info = machine_info()
    return info if isinstance(info, str) else ', '.join(f'{k} {v}' for k, v in info.items())


_HEADER = ('| scene | spp q / v | rel. RMSE quadvolpath | rel. RMSE volpath | reference | time q / v | '
           'time per sample q / v | equal-time RMSE q / v |', '|---|---|---|---|---|---|---|---|')


def _row_line(r):
    return (f"| {r['name']} | {r['spp_q']} / {r['spp_v']} | {r['rmse_q']:.4f} (±{r['spread_q']:.0%}) | "
            f"{r['rmse_v']:.4f} (±{r['spread_v']:.0%}) | {r['rmse_ref']:.4f} | {fmt_ratio(r['time_ratio'])} | "
            f"{fmt_ratio(r['per_sample'])} | {r['equal_time']:.3f} |")


def write(rows, stratified, no_haze, mem, cycles, res, spp, args, path):
    lines = ['# quadvolpath against volpath in haze (benchmarks/bench_haze.py)', '',
             f"Run: `python benchmarks/bench_haze.py{' --quick' if args.quick else ''}"
             f"{' --full' if args.full else ''}`, {time.strftime('%Y-%m-%d %H:%M')}; "
             f"{_machine()}", '',
             f'Random rig and narrow beams: {res[0]} x {res[1]} pixels, {spp} spp each, max_depth 2, haze sigma_t '
             f'0.03/m (albedo 0.9, HG 0.4); the theatre: see its row. Reference: the mean of two quadvolpath '
             f'renders at {REF_FACTOR}x the samples (other seeds), its own variance (a quarter of their mean squared '
             "difference; its relative RMSE in the column 'reference') subtracted from both integrators' squared "
             f'errors, each the mean over {ERROR_SEEDS} renders (seeds); in brackets the standard error of that '
             'mean squared error, relative. Equal-time ratio = RMSE ratio x sqrt(time ratio); below 1 quadvolpath '
             'wins.',
             '', *_HEADER]
    lines += [_row_line(r) for r in rows]
    floors = [r for r in rows if 'floor' in r]
    lines += ['', "The pixel floor of uniform positions (`pixel_floor`): the relative RMSE at the same samples of "
              "an estimator exact along each camera ray whose positions are uniform over each pixel (as Mitsuba "
              "draws them, lamp_share 0), the noise of the pixel integral alone (32 positions per pixel, 16 "
              "quadvolpath estimates each); in brackets its standard error over the pixels, relative; its share "
              "of quadvolpath's noise; and the floor over volpath's RMSE, the equal-time ratio such an estimator "
              "would reach at volpath's time per sample:", '',
              "| scene | pixel floor | share of quadvolpath's noise | floor / volpath |", '|---|---|---|---|']
    lines += [f"| {r['name']} | {r['floor']:.4f} (±{r['floor_spread']:.0%}) | {r['floor_share']:.0%} | "
              f"{r['floor_bound']:.3f} |" for r in floors]
    offs = [r for r in rows if 'off' in r]
    lines += ['', "Lamp samples (integrators.lamps: a quarter of the samples of each pixel that holds a lamp's "
              "image drawn around it, `lamp_share` 0.25) against uniform positions (`lamp_share` 0, Mitsuba's own "
              "render), the same run and reference, times interleaved:", '',
              '| scene | rel. RMSE lamp_share 0.25 / 0 | time 0.25 / 0 | equal-time RMSE 0.25 / 0 | '
              'equal-time RMSE against volpath, lamp_share 0 |', '|---|---|---|---|---|']
    lines += [f"| {r['name']} | {r['rmse_q']:.4f} (±{r['spread_q']:.0%}) / {r['off']['rmse']:.4f} "
              f"(±{r['off']['spread']:.0%}) | {fmt_ratio(r['off']['time'])} | {r['off']['equal_time']:.3f} | "
              f"{r['off']['equal_time_v']:.3f} |" for r in offs]
    if stratified:
        from mi_quadspot.stage.scene import HAZE_SAMPLER
        lines += ['', f"With the stratified pixel sampler of hazy stage plots (`{HAZE_SAMPLER}`, "
                  "stage.scene.HAZE_SAMPLER) for both integrators and the reference, the same seeds:", '',
                  *_HEADER] + [_row_line(r) for r in stratified]
    lines += ['', f"Without haze (random rig of 60 fixtures over the floor, no medium, {spp} spp): time "
              f"quadvolpath / volpath {fmt_ratio(no_haze['quadvolpath/volpath'])}, quadvolpath / path "
              f"{fmt_ratio(no_haze['quadvolpath/path'])} (median [quartiles] of interleaved rounds).", '',
              f'Peak memory (resident set of a fresh process that loads the hazy rig and renders it once at '
              f'{res[0]} x {res[1]}, {spp} spp; in brackets the render\'s own peak over the resident set before it) and the kernel arrays '
              "of quadvolpath's beam table, light tree and camera rays' lists:", '',
              '| fixtures | quadvolpath MiB | volpath MiB | beam table, tree and camera lists |', '|---|---|---|---|']
    for m in mem:
        lines.append(f"| {m['count']} | {m['quadvolpath'][0]:.0f} (+{m['quadvolpath'][1]:.0f}) | "
                     f"{m['volpath'][0]:.0f} (+{m['volpath'][1]:.0f}) | {m['table_bytes'] / 1024:.0f} KiB |")
    if isinstance(cycles, str):
        lines += ['', f'Blender Cycles: {cycles}.', '']
    else:
        lines += ['', f'Against Blender Cycles (bpy 5.0.1, light tree, equi-angular volume sampling, CPU, 2 threads; '
                  f'the rig as its nearest spot lights, CYCLES_SPOTS; max 1 bounce, no volume bounce) on the hazy rig, '
                  f'{res[0]} x {res[1]}, {spp} spp each, each against its own {REF_FACTOR}x reference; time: median '
                  'of render calls after a warm-up (Cycles: its render call in its own process, scene sync included):',
                  '', '| fixtures | rel. RMSE quadvolpath | rel. RMSE Cycles | time q / Cycles | equal-time RMSE q / Cycles |',
                  '|---|---|---|---|---|']
        for c in cycles:
            lines.append(f"| {c['count']} | {c['rmse_q']:.4f} | {c['rmse_c']:.4f} | {c['time_q'] / c['time_c']:.2f} | "
                         f"{c['equal_time']:.3f} |")
        lines.append('')
    with open(path, 'w') as f:
        f.write('\n'.join(lines) + '\n')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='smaller images and fewer rounds (a shared CPU)')
    parser.add_argument('--full', action='store_true', help='also 3000 fixtures')
    parser.add_argument('--breakdown', action='store_true', help='only the noise and time breakdown')
    parser.add_argument('--variants', action='store_true', help="only quadvolpath's options against its defaults")
    args = parser.parse_args()
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401  (registers the plugins)
    if args.variants:
        narrow = [dict(profile='soft', field_angle=a) for a in (2.0, 3.0, 4.0, 5.0)]
        for count, kinds in ((300, None), (60, narrow)):
            variants(count, kinds, (120, 90), 8, 3, lambda s: print(s, flush=True))
        return
    if args.breakdown:
        narrow = [dict(profile='soft', field_angle=a) for a in (2.0, 3.0, 4.0, 5.0)]
        for count, kinds in ((300, None), (60, narrow)):
            breakdown(count, kinds, (80, 60), 8, 3, lambda s: print(s, flush=True))
        return
    rows, stratified, no_haze, mem, cycles, res, spp = run(args, lambda s: print(s, flush=True))
    write(rows, stratified, no_haze, mem, cycles, res, spp, args, os.path.join(HERE, 'RESULTS_haze.md'))


if __name__ == '__main__':
    main()
