"""``quadspot lux``'s exact direct part: grid points x fixtures per second, and against rendering the same plane.

Cases (each on a 0.25 m grid of the floor, z = 0):

- ``theatre``: the 72 beams of ``scene_objects.mvr`` over its venue (its 28
  models occlude), the plot's box as the region: the exact grid alone.
- ``theatre_plane``, ``rig3000``: the theatre's 72 beams, and a random rig of
  3000 fixtures (``bench_rig.rig_rows``, mixed profiles over 20 x 20 m), over
  a white plane (reflectance 1) and nothing else. The exact grid (one pair
  per point and fixture) against an orthographic render of the plane (one
  pixel per grid point, ``direct`` integrator, Mitsuba's emitter sampling
  through the rig's light selection): a white Lambertian plane has
  ``L = E / pi``, so the render estimates the same lux with noise. The
  render's relative noise (RMS of the difference of two seeds / sqrt 2,
  over the mean) at ``spp`` gives the spp and the time it needs for 1% and
  for 0.1% (noise ~ 1 / sqrt(spp)); the exact grid's own error is float32
  rounding (below 2e-5 relative against the closed forms in tests/lux/test_compute.py).

Times are warm (after one untimed round), interleaved, median [quartiles].
Run ``python benchmarks/bench_lux.py [--quick]``; it writes
``benchmarks/RESULTS_lux.md``.
"""

import math
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.dirname(HERE))
from common import fmt_ratio, interleave, machine_info, summary  # noqa: E402

THEATRE = os.path.join(os.path.dirname(os.path.dirname(HERE)), 'shared', 'stage', 'scene_objects.mvr')
if not os.path.isfile(THEATRE):
    THEATRE = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(HERE))), 'shared', 'stage',
                           'scene_objects.mvr')
SPACING = 0.25
#: Relative noise targets of the render: 1%, 0.1%, and the exact grid's own error bound (float32).
TARGETS = (0.01, 0.001, 2e-5)


def white_plane_scene(rig, region, spp):
    """The rig over a white plane covering ``region``, with an orthographic camera: one pixel per grid point."""
    import mitsuba as mi
    from mi_quadspot.lux import grid_points, parse_plane
    _, u, v = grid_points(parse_plane('z=0'), region, SPACING)
    nu, nv = len(u), len(v)
    cx, cy = (u[0] + u[-1]) / 2, (v[0] + v[-1]) / 2
    half = nu * SPACING / 2
    camera = mi.ScalarTransform4f().look_at(origin=[cx, cy, 30], target=[cx, cy, 0], up=[0, 1, 0]) \
        @ mi.ScalarTransform4f().scale([half, half, 1])
    return mi.load_dict({
        'type': 'scene', 'integrator': {'type': 'direct', 'emitter_samples': 1, 'bsdf_samples': 0},
        'sensor': {'type': 'orthographic', 'to_world': camera,
                   'film': {'type': 'hdrfilm', 'width': nu, 'height': nv, 'rfilter': {'type': 'box'},
                            'pixel_format': 'rgb'},
                   'sampler': {'type': 'independent', 'sample_count': spp}},
        'plane': {'type': 'rectangle', 'bsdf': {'type': 'diffuse', 'reflectance': 1.0},
                  'to_world': mi.ScalarTransform4f().translate([cx, cy, 0])
                  @ mi.ScalarTransform4f().scale([half + 5, half + 5, 1])},
        'rig': rig})


def render_lux(scene, spp, seed):
    import drjit as dr
    import mitsuba as mi
    from mi_quadspot.lux import EFFICACY
    start = time.perf_counter()
    image = mi.render(scene, spp=spp, seed=seed)
    dr.eval(image)
    dr.sync_thread()
    seconds = time.perf_counter() - start
    rgb = np.array(image, dtype=np.float64)
    y = 0.2126 * rgb[..., 0] + 0.7152 * rgb[..., 1] + 0.0722 * rgb[..., 2]  # linear sRGB luminance
    return EFFICACY * math.pi * y, seconds  # white Lambertian plane: E = pi L


def exact_case(scene, region, reps):
    from mi_quadspot import lux
    plane = lux.parse_plane('z=0')
    grid = lux.lux_grid(scene, plane, region, SPACING)
    times = interleave({'exact': lambda: lux.lux_grid(scene, plane, region, SPACING).cost['direct_seconds']},
                       reps)['exact']
    return grid, times


def align(image, exact):
    """The render's pixel order as the grid's (rows along +y, columns along +x): the flip that fits best."""
    candidates = [image, image[::-1], image[:, ::-1], image[::-1, ::-1]]
    return min(candidates, key=lambda c: float(np.mean((c - exact) ** 2)))


def compare(name, rig, region, spp, reps, log):
    import mitsuba as mi
    from mi_quadspot.emitters import attach_scene
    scene = white_plane_scene(rig, region, spp)
    attach_scene(scene)
    grid, exact_times = exact_case(scene, region, reps)
    a, _ = render_lux(scene, spp, 1)
    b, _ = render_lux(scene, spp, 2)
    a, b = align(a, grid.lux), align(b, grid.lux)
    render_times = interleave({'render': lambda: render_lux(scene, spp, 3)[1]}, reps)['render']
    mean = float(grid.lux.mean())
    noise = float(np.sqrt(np.mean((a - b) ** 2) / 2)) / mean
    bias = float((a.mean() + b.mean()) / 2 / mean - 1)
    t_exact, t_render = summary(exact_times)['median'], summary(render_times)['median']
    out = {'name': name, 'points': grid.cost['points'], 'fixtures': grid.cost['fixtures'],
           'pairs': grid.cost['pairs'], 'exact_s': summary(exact_times), 'render_s': summary(render_times),
           'pairs_per_s': summary([grid.cost['pairs'] / t for t in exact_times]),
           'spp': spp, 'noise': noise, 'mean_ratio_minus_1': bias}
    for target in TARGETS:
        need = spp * (noise / target) ** 2
        out[f'render_s_at_{target}'] = t_render * need / spp
        out[f'ratio_at_{target}'] = summary([r * need / spp / e for r, e in zip(render_times, exact_times)])
        out[f'spp_at_{target}'] = need
    log(f"{name}: {out['points']:,} points x {out['fixtures']} fixtures: exact {t_exact:.3f} s "
        f"({out['pairs_per_s']['median']:.3g} pairs/s); render {spp} spp {t_render:.3f} s, noise "
        f"{noise:.4f}, mean render/exact - 1 = {bias:+.4f}; render time to 1% noise / exact = "
        f"{fmt_ratio(out['ratio_at_0.01'])}, to 0.1% = {fmt_ratio(out['ratio_at_0.001'])}")
    return out


def run(quick, log):
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401
    from bench_rig import rig_rows
    from mi_quadspot.emitters.quadrig import rig_dict
    from mi_quadspot.stage import fixture_dicts, load_stage, read_mvr
    reps = 3 if quick else 7
    results = {'spacing': SPACING, 'cases': []}
    plot = read_mvr(THEATRE)
    theatre = load_stage(plot, resolution=(16, 12), spp=1)
    grid, times = exact_case(theatre, None, reps)
    s = summary([grid.cost['pairs'] / t for t in times])
    results['theatre'] = {'points': grid.cost['points'], 'fixtures': grid.cost['fixtures'],
                          'pairs': grid.cost['pairs'], 'exact_s': summary(times), 'pairs_per_s': s}
    log(f"theatre with its models: {grid.cost['points']:,} points x {grid.cost['fixtures']} beams, "
        f"{summary(times)['median']:.3f} s, {s['median']:.3g} [{s['q1']:.3g}-{s['q3']:.3g}] pairs/s")
    theatre = None
    box = [float(c) for c in list(plot_box(plot))]
    results['cases'].append(compare('theatre_plane', rig_dict(fixture_dicts(plot)), box, 16 if quick else 64,
                                    reps, log))
    count = 300 if quick else 3000
    results['cases'].append(compare(f'rig{count}', rig_dict(rig_rows(count)), (-10, -10, 10, 10),
                                    4 if quick else 16, reps, log))
    return results


def plot_box(plot):
    """The lit part of the floor of a plot: the beams' positions' x, y extent plus 3 m each side."""
    p = np.array([b.position_m for b in plot.beams])
    return (p[:, 0].min() - 3, p[:, 1].min() - 3, p[:, 0].max() + 3, p[:, 1].max() + 3)


def write_results(results, path, machine):
    t = results['theatre']
    lines = ['# quadspot lux: the exact direct part (benchmarks/bench_lux.py)', '',
             f"Machine: {machine}", '',
             f"Grid spacing {results['spacing']} m on the floor (z = 0). Warm times, interleaved rounds, "
             "median [quartiles].", '',
             '## Exact grid: points x fixtures per second', '',
             '| case | points | fixtures | pairs | seconds | pairs / s |', '|---|---|---|---|---|---|',
             f"| theatre (scene_objects.mvr, its 28 models occluding) | {t['points']:,} | {t['fixtures']} | "
             f"{t['pairs']:,} | {t['exact_s']['median']:.3f} | {t['pairs_per_s']['median']:.3g} "
             f"[{t['pairs_per_s']['q1']:.3g}-{t['pairs_per_s']['q3']:.3g}] |"]
    for c in results['cases']:
        lines.append(f"| {c['name']} (white plane only) | {c['points']:,} | {c['fixtures']} | {c['pairs']:,} | "
                     f"{c['exact_s']['median']:.3f} | {c['pairs_per_s']['median']:.3g} "
                     f"[{c['pairs_per_s']['q1']:.3g}-{c['pairs_per_s']['q3']:.3g}] |")
    lines += ['', '## Against an orthographic render of a white plane (one pixel per grid point, `direct`)', '',
              '| case | render spp | render s | noise (rel.) | mean render / exact - 1 | spp for 1% | '
              'render / exact time at 1% | spp for 0.1% | at 0.1% | spp for 2e-5 | at 2e-5 (the exact grid\'s error) |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    for c in results['cases']:
        lines.append(f"| {c['name']} | {c['spp']} | {c['render_s']['median']:.3f} | {c['noise']:.4f} | "
                     f"{c['mean_ratio_minus_1']:+.4f} | {c['spp_at_0.01']:.0f} | {fmt_ratio(c['ratio_at_0.01'])} | "
                     f"{c['spp_at_0.001']:.0f} | {fmt_ratio(c['ratio_at_0.001'])} | "
                     f"{c['spp_at_2e-05']:.3g} | {c['ratio_at_2e-05']['median']:.3g} |")
    lines += ['', 'The render\'s noise is the RMS difference of two seeds over sqrt(2), relative to the mean '
              'lux; the spp for a target noise scale it by 1 / sqrt(spp), the times linearly in spp. The mean '
              'of the render against the exact grid includes the pixel-area average of a render (the grid '
              'is at points) besides the noise. The exact grid is noise-free: its error is float32 rounding, '
              'below 2e-5 relative to the closed forms (tests/lux/test_compute.py).', '']
    with open(path, 'w') as handle:
        handle.write('\n'.join(lines))


def main():
    quick = '--quick' in sys.argv
    results = run(quick, print)
    machine = machine_info()
    machine = machine if isinstance(machine, str) else ', '.join(f'{k} {v}' for k, v in machine.items())
    if not quick:
        write_results(results, os.path.join(HERE, 'RESULTS_lux.md'), machine)
    else:
        write_results(results, '/tmp/RESULTS_lux_quick.md', machine)


if __name__ == '__main__':
    main()
