"""The quadrig emitter on random rigs of 1 to 3000 fixtures: noise at equal time against separate quadspots, tree against exact, cost.

Scene (the issue's): a 20 x 20 m diffuse floor seen from above, fixtures at
5-9 m aimed at random points of it, mixed profiles narrow and wide (soft 20,
hard 40, dual 12/25, warn with a 60 degree cutoff, linear 15/25,
smoothstep 30/36, full angles), ``path``, one bounce.

- Relative RMSE against a reference (the rig with the exact sampler at
  ``REF_SPP_FACTOR`` times the samples, another seed) of the
  rig (tree) and of the same fixtures as separate quadspots, each at ``spp``;
  "at equal time" scales the ratio by sqrt(time ratio) (RMSE ~ 1/sqrt(time)).
- The tree against exact selection at equal spp (RMSE ratio, time per sample).
- Warm time per sample of the rig at N fixtures against 1 (interleaved rounds).
- First render (load, trace, compile) in a fresh process with an empty kernel
  cache (HOME an empty folder), N fixtures against 1.
- Memory: bytes of the rig's Dr.Jit arrays per fixture.

Run ``python benchmarks/bench_rig.py [--quick]``; it prints the results and
writes ``benchmarks/RESULTS_rig.md``. ``--compare [--baseline REF]`` measures this checkout against
the package at git ``REF`` (default ``main``) side by side, in interleaved fresh processes: load +
attach_scene of 3000 fixtures, and for rigs of 1 and 3000 the load, the first render (empty kernel
cache) and the warm render time; ``--load-attach-only`` the first of these alone.
"""

import gc
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
if '--load-attach' not in sys.argv:  # a load-attach worker takes the package its PYTHONPATH names
    sys.path.insert(0, os.path.dirname(HERE))
from common import fmt_ratio, interleave, ratio, summary  # noqa: E402

KINDS = [dict(profile='soft', field_angle=20.0), dict(profile='hard', beam_angle=40.0),
         dict(profile='dual', beam_angle=12.0, field_angle=25.0),
         dict(profile='warn', exponent=30.0, cutoff_angle=60.0),
         dict(profile='linear', beam_angle=15.0, field_angle=25.0),
         dict(profile='smoothstep', beam_angle=30.0, field_angle=36.0)]
REF_SPP_FACTOR = 16
#: The git ref whose package the load + attach time is compared with (``--baseline REF``).
BASELINE = 'main'


def rig_rows(count, seed=1, kinds=None):
    """``count`` fixtures of the mixed profiles (or ``kinds``) over the 20 x 20 m floor (a table for rig_dict)."""
    kinds = kinds or KINDS
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(count):
        rows.append(dict(name=f'f{i}', position=rng.uniform([-10, -10, 5], [10, 10, 9]).tolist(),
                         target=rng.uniform([-10, -10, 0], [10, 10, 0]).tolist(),
                         intensity=float(rng.uniform(50, 150)), **kinds[i % len(kinds)]))
    return rows


def scene_dict(emitters, res, spp):
    import mitsuba as mi
    return {'type': 'scene', 'integrator': {'type': 'path', 'max_depth': 2},
            'sensor': {'type': 'perspective', 'fov': 70.0,
                       'to_world': mi.ScalarTransform4f().look_at(origin=[0, -1, 16], target=[0, 0, 0],
                                                                  up=[0, 1, 0]),
                       'film': {'type': 'hdrfilm', 'width': res[0], 'height': res[1],
                                'rfilter': {'type': 'box'}, 'pixel_format': 'rgb'},
                       'sampler': {'type': 'independent', 'sample_count': spp}},
            'floor': {'type': 'rectangle', 'to_world': mi.ScalarTransform4f().scale([10, 10, 1]),
                      'bsdf': {'type': 'diffuse'}},
            **emitters}


def rig_scene(count, res, spp, sampler='tree', kinds=None):
    import mitsuba as mi
    from mi_quadspot.emitters.quadrig import attach_scene, rig_dict
    entry = rig_dict(rig_rows(count, kinds=kinds))
    entry['sampler'] = sampler
    scene = mi.load_dict(scene_dict({'rig': entry}, res, spp))
    attach_scene(scene)  # the light tree's lit boxes within the scene's box
    return scene


def separate_scene(count, res, spp):
    import mitsuba as mi
    from mi_quadspot.emitters.quadrig import quadspot_dicts
    return mi.load_dict(scene_dict(quadspot_dicts(rig_rows(count)), res, spp))


def render(scene, spp, seed=0):
    import drjit as dr
    import mitsuba as mi
    start = time.perf_counter()
    image = mi.render(scene, spp=spp, seed=seed)
    dr.eval(image)
    dr.sync_thread()
    return np.array(image, dtype=np.float64), time.perf_counter() - start


def rel_rmse(image, reference):
    return float(np.sqrt(np.mean((image - reference) ** 2)) / np.mean(reference))


def array_bytes(emitter):
    """Bytes of the Dr.Jit arrays the rig holds per fixture, tree node and light-grid entry (32-bit entries; a
    transform's matrix counted, not its cached inverse)."""
    import drjit as dr
    total = 0

    def visit(value):
        nonlocal total
        if isinstance(value, dict):
            for v in value.values():
                visit(v)
        elif hasattr(value, 'matrix') and not dr.is_array_v(value):
            visit(value.matrix)
        elif dr.is_array_v(value):
            total += dr.width(value) * _flat_size(value) * 4
    for name in ('m_angles', 'm_intensity', 'm_power', 'm_to_world', 'm_kind', 'm_by_power', 'm_det',
                 'm_by_family', 'm_family_start'):
        value = getattr(emitter, name, None)
        if value is not None:
            visit(value)
    visit(emitter.m_tree.t)  # the light tree's tables
    visit(emitter.m_grid.g)  # the light grid's lists, cdf and guide
    visit({k: v for k, v in emitter.m_importance.tables.items()
           if k in ('position', 'axis', 'to_local')})  # the selection's own per-fixture tables
    for family in emitter.m_families:  # each family's precomputed profiles of every fixture
        for _, state in family.built.values():
            visit(state)
    return total


def _flat_size(value):
    """Scalars per entry of a (nested) Dr.Jit array type: 16 for Matrix4f, 3 for Point3f, 1 for Float."""
    import drjit as dr
    size = 1
    t = type(value)
    while dr.depth_v(t) > 1:
        size *= dr.size_v(t)
        t = dr.value_t(t)
    return size


def first_render(count, res, spp, kinds='mixed'):
    """Load + first render of a rig of ``count`` in a fresh process with an empty kernel cache."""
    with tempfile.TemporaryDirectory(prefix='quadrig-bench-home-') as home:
        return _worker('--first-render', {'count': count, 'res': res, 'spp': spp, 'kinds': kinds},
                       dict(os.environ, HOME=home))


def _first_render_worker(spec):
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401
    start = time.perf_counter()
    scene = rig_scene(spec['count'], tuple(spec['res']), spec['spp'],
                      kinds=KINDS[:1] if spec['kinds'] == 'soft' else None)
    loaded = time.perf_counter()
    _, seconds = render(scene, spec['spp'])
    print(json.dumps({'load_s': loaded - start, 'render_s': seconds, 'total_s': time.perf_counter() - start}))


def load_attach(count, tree=None):
    """rig_dict + load + attach_scene of a rig of ``count`` in a fresh process (warm kernel cache) of the
    package in folder ``tree`` (default this checkout). Returns → dict of seconds."""
    return _worker('--load-attach', {'count': count}, dict(os.environ, PYTHONPATH=tree or os.path.dirname(HERE)))


def _worker(flag, spec, env):
    """Run this file with ``flag`` and the JSON ``spec`` in a fresh process of environment ``env``;
    returns → the dict it prints last (the worker's seconds)."""
    out = subprocess.run([sys.executable, os.path.abspath(__file__), flag, json.dumps(spec)],
                         env=env, capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f'{flag[2:]} worker failed for {spec["count"]} fixtures:\n{out.stderr[-3000:]}')
    return json.loads(out.stdout.strip().splitlines()[-1])


def _render_worker(spec):
    """Load, attach, first render (empty kernel cache: the caller's HOME) and warm renders of one rig."""
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401
    res, spp = tuple(spec['res']), spec['spp']
    start = time.perf_counter()
    scene = rig_scene(spec['count'], res, spp, sampler=spec.get('sampler', 'tree'))
    loaded = time.perf_counter()
    _, first = render(scene, spp)
    warm = [render(scene, spp, seed=k)[1] for k in range(spec['warm'])]
    print(json.dumps({'load_attach_s': loaded - start, 'first_render_s': first, 'warm_s': sorted(warm)[len(warm) // 2]}))


def compare_renders(ref, counts, reps, log, res=(160, 120), spp=16):
    """This checkout against the package at ``ref``, side by side in interleaved fresh processes (an empty
    kernel cache each): load + attach, first render and warm render time of rigs of ``counts``
    fixtures. Returns → {count: {'before': {...}, 'after': {...}, 'ratios': {...}}}."""
    out = {}
    with tempfile.TemporaryDirectory(prefix='quadrig-bench-base-') as folder:
        base = baseline_tree(ref, folder)
        for count in counts:
            runs = {'before': [], 'after': []}
            for r in range(reps):
                for name in (('before', 'after') if r % 2 == 0 else ('after', 'before')):
                    with tempfile.TemporaryDirectory(prefix='quadrig-bench-home-') as home:
                        env = dict(os.environ, HOME=home,
                                   PYTHONPATH=base if name == 'before' else os.path.dirname(HERE))
                        spec = json.dumps({'count': count, 'res': res, 'spp': spp, 'warm': 5})
                        done = subprocess.run([sys.executable, os.path.abspath(__file__), '--load-attach',
                                               '--render-worker', spec], env=env, capture_output=True, text=True,
                                              timeout=900)
                    if done.returncode != 0:
                        raise RuntimeError(f'render worker ({name}) failed:\n{done.stderr[-3000:]}')
                    runs[name].append(json.loads(done.stdout.strip().splitlines()[-1]))
            entry = {'before': {k: summary([r[k] for r in runs['before']]) for k in runs['before'][0]},
                     'after': {k: summary([r[k] for r in runs['after']]) for k in runs['after'][0]},
                     'ratios': {k: summary([a[k] / b[k] for a, b in zip(runs['after'], runs['before'])])
                                for k in runs['before'][0]}}
            out[count] = entry
            log(f"{count} fixtures, this checkout / {ref} (interleaved fresh processes, empty kernel cache): "
                + ', '.join(f"{k} {entry['after'][k]['median']:.3f} / {entry['before'][k]['median']:.3f} s = "
                            f"{fmt_ratio(entry['ratios'][k])}" for k in entry['ratios']))
    return out


def _load_attach_worker(spec):
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401
    from mi_quadspot.emitters.quadrig import attach_scene, rig_dict
    start = time.perf_counter()
    entry = rig_dict(rig_rows(spec['count']))
    scene = mi.load_dict(scene_dict({'rig': entry}, (16, 12), 1))
    loaded = time.perf_counter()
    attach_scene(scene)
    attached = time.perf_counter()
    print(json.dumps({'load_s': loaded - start, 'attach_s': attached - loaded, 'total_s': attached - start}))


def baseline_tree(ref, folder):
    """The package at git ``ref`` (e.g. ``main``) exported into ``folder``; returns the folder."""
    root = os.path.dirname(HERE)
    archive = subprocess.run(['git', '-C', root, 'archive', ref], capture_output=True, check=True).stdout
    subprocess.run(['tar', '-x', '-C', folder], input=archive, check=True)
    return folder


def compare_load_attach(count, ref, reps, log):
    """Load + attach of ``count`` fixtures, the package at ``ref`` against this checkout, interleaved
    rounds of fresh processes. Returns → dict of summaries and the ratio this / ref."""
    with tempfile.TemporaryDirectory(prefix='quadrig-bench-base-') as folder:
        base = baseline_tree(ref, folder)
        times = interleave({'before': lambda: load_attach(count, base)['total_s'],
                            'after': lambda: load_attach(count)['total_s']}, reps)
    out = {'ref': ref, 'count': count, 'before_s': summary(times['before']), 'after_s': summary(times['after']),
           'ratio': ratio(times, 'after', 'before')}
    log(f"load + attach_scene of {count} fixtures (rig_dict, mi.load_dict, attach_scene; fresh processes, "
        f"warm kernel cache): {ref} {out['before_s']['median']:.2f} s, this checkout "
        f"{out['after_s']['median']:.2f} s, ratio {fmt_ratio(out['ratio'])}")
    return out


def run(quick, log):
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401

    res, spp = ((80, 60), 4) if quick else ((160, 120), 16)
    counts = (1, 10, 100, 300, 1000, 3000)
    separate_max = 300     # tracing N Python emitters grows with N
    exact_max = 3000
    reps = 3 if quick else 7
    results = {'res': res, 'spp': spp, 'rmse': {}, 'tree_vs_exact': {}, 'time_per_sample': {},
               'first_render': {}, 'memory': {}}
    results['load_attach'] = compare_load_attach(3000, BASELINE, reps, log)

    for count in counts:
        rig = rig_scene(count, res, spp)
        reference_scene = rig_scene(count, res, spp, 'exact' if count <= exact_max else 'tree')
        reference, _ = render(reference_scene, spp * REF_SPP_FACTOR, seed=1000)
        reference_scene = None
        gc.collect()
        images, times = {}, {}
        if count <= separate_max:
            # Timed alone, then dropped: Dr.Jit traces a symbolic call for every live emitter of the
            # variant, so N separate quadspots alive slow every other scene's renders too (a rig
            # of 1 took 0.096 s instead of 0.037 s next to 300 of them).
            separate = separate_scene(count, res, spp)
            times.update(interleave({'separate': lambda: render(separate, spp, seed=1)[1]}, reps))
            images['separate'] = render(separate, spp, seed=2)[0]
            separate = None
            gc.collect()
        cases = {'rig': lambda: render(rig, spp, seed=1)[1]}
        if count <= exact_max:
            exact = rig_scene(count, res, spp, 'exact')
            cases['exact'] = lambda: render(exact, spp, seed=1)[1]
        times.update(interleave(cases, reps))
        images['rig'] = render(rig, spp, seed=2)[0]
        if 'exact' in cases:
            images['exact'] = render(exact, spp, seed=2)[0]
        errors = {k: rel_rmse(v, reference) for k, v in images.items()}
        entry = {'rel_rmse': errors, 'seconds': {k: summary(v) for k, v in times.items()}}
        if 'separate' in times:
            t = ratio(times, 'rig', 'separate')
            entry['equal_time_rmse_ratio'] = errors['rig'] / errors['separate'] * math.sqrt(t['median'])
            if 'exact' in times:
                t = ratio(times, 'exact', 'separate')
                entry['equal_time_rmse_ratio_exact'] = errors['exact'] / errors['separate'] * math.sqrt(t['median'])
        if 'exact' in cases:
            entry['tree_over_exact_rmse'] = errors['rig'] / errors['exact']
            entry['tree_over_exact_time'] = ratio(times, 'rig', 'exact')
        entry['bytes_per_fixture'] = array_bytes(rig.emitters()[0]) / count
        results['rmse'][count] = entry
        log(f"{count:5d} fixtures: rel RMSE rig {errors['rig']:.4f}"
            + (f", separate {errors['separate']:.4f}, equal-time ratio {entry['equal_time_rmse_ratio']:.3f}"
               if 'separate' in errors else '')
            + (f", exact {errors['exact']:.4f} (tree/exact RMSE {entry['tree_over_exact_rmse']:.2f}, time "
               f"{fmt_ratio(entry['tree_over_exact_time'])})" if 'exact' in errors else '')
            + f"; rig {summary(times['rig'])['median'] * 1e3:.1f} ms, {entry['bytes_per_fixture']:.0f} B/fixture")

    # Warm time per sample and first render, the largest rig against 1 fixture (the issue's
    # measure) and against the smallest rig with the same profile families: the kernels grow with
    # the number of families (one loop per family in the selection, each family's profile for the
    # chosen fixture), not with the number of fixtures. A rig of 1 also reads its width-1 arrays
    # without gathers, a kernel smaller than any rig's.
    # Drop the scenes above first (see the separate quadspots): 300 of them alive slowed every
    # render below by the same amount and drew the ratios toward 1 (1.33 measured so, 1.9-2.3
    # without them).
    rig = exact = None
    gc.collect()
    big = counts[-1]
    # At the full size even with --quick: at 80 x 60 x 4 a render's fixed cost hides the cost per
    # sample (this ratio read 2.25 there when it was 10.6 here).
    res, spp = (160, 120), 16
    pairs = [('mixed', 'mixed', 1, None), ('mixed', 'mixed', len(KINDS), None), ('soft', 'soft', 1, KINDS[:1])]
    for label, first_kinds, small, kinds in pairs:
        key = f'{label}, {big} / {small}'
        scenes = {small: rig_scene(small, res, spp, kinds=kinds), big: rig_scene(big, res, spp, kinds=kinds)}
        times = interleave({n: (lambda s=s: render(s, spp, seed=3)[1]) for n, s in scenes.items()}, reps)
        results['time_per_sample'][key] = {'ratio': ratio(times, big, small), 'small': small, 'big': big,
                                           'label': label, 'seconds': {n: summary(t) for n, t in times.items()}}
        log(f"warm render {big} / {small} fixtures ({label} profiles): "
            f"{fmt_ratio(results['time_per_sample'][key]['ratio'])}")
        first = {n: [] for n in (small, big)}
        for _ in range(1 if quick else 3):
            for n in (small, big):
                first[n].append(first_render(n, res, spp, first_kinds))
        results['first_render'][key] = {
            'ratio': summary([a['render_s'] / b['render_s'] for a, b in zip(first[big], first[small])]),
            'small': small,
            'render_s': {n: summary([r['render_s'] for r in v]) for n, v in first.items()},
            'load_s': {n: summary([r['load_s'] for r in v]) for n, v in first.items()}}
        log(f"first render (trace, compile, run; fresh process, empty kernel cache) {big} / {small} "
            f"fixtures ({label}): {fmt_ratio(results['first_render'][key]['ratio'])} "
            f"({first[big][0]['render_s']:.2f} s against {first[small][0]['render_s']:.2f} s); loading the "
            f"scene {first[big][0]['load_s']:.2f} s against {first[small][0]['load_s']:.2f} s")
    return results


def write_results(results, path):
    lines = ['# quadrig benchmark (benchmarks/bench_rig.py)', '',
             f"{results['res'][0]} x {results['res'][1]} pixels, {results['spp']} spp, path, "
             f"random rigs of mixed profiles over a 20 x 20 m floor; reference {REF_SPP_FACTOR} x the samples.", '',
             '| fixtures | rel. RMSE rig (tree: grid in the scene box) | separate quadspots | equal-time RMSE rig (tree) / separate | '
             'exact | equal-time RMSE rig (exact) / separate | tree / exact RMSE (equal spp) | time tree / exact | '
             'bytes per fixture |',
             '|---|---|---|---|---|---|---|---|---|']
    for count, e in results['rmse'].items():
        r = e['rel_rmse']
        lines.append(f"| {count} | {r['rig']:.4f} | {r.get('separate', float('nan')):.4f} | "
                     f"{e.get('equal_time_rmse_ratio', float('nan')):.3f} | {r.get('exact', float('nan')):.4f} | "
                     f"{e.get('equal_time_rmse_ratio_exact', float('nan')):.3f} | "
                     f"{e.get('tree_over_exact_rmse', float('nan')):.2f} | "
                     f"{fmt_ratio(e['tree_over_exact_time']) if 'tree_over_exact_time' in e else '-'} | "
                     f"{e['bytes_per_fixture']:.0f} |")
    lines.append('')
    lines.append('Warm time per sample and first render at 160 x 120 pixels, 16 spp:')
    lines.append('')
    for key, t in results['time_per_sample'].items():
        f = results['first_render'][key]
        big, label = t['big'], t['label']
        lines.append(f"- {label} profiles, {big} against {t['small']} fixtures: warm render time "
                     f"{fmt_ratio(t['ratio'])} (median [quartiles] of interleaved rounds); first render (trace, "
                     f"compile, run; fresh process, empty kernel cache) {fmt_ratio(f['ratio'])}; loading the "
                     f"scene (Mitsuba builds every nested quadspot) {f['load_s'][big]['median']:.2f} s against "
                     f"{f['load_s'][t['small']]['median']:.2f} s")
    la = results.get('load_attach')
    if la:
        lines.append(f"- Load and attach_scene of {la['count']} fixtures (rig_dict, mi.load_dict, attach_scene; "
                     f"fresh processes, warm kernel cache, interleaved): {la['ref']} "
                     f"{la['before_s']['median']:.2f} s, this checkout {la['after_s']['median']:.2f} s, ratio "
                     f"{fmt_ratio(la['ratio'])}")
    lines.append('')
    with open(path, 'w') as f:
        f.write('\n'.join(lines))


if __name__ == '__main__':
    if len(sys.argv) == 3 and sys.argv[1] == '--first-render':
        _first_render_worker(json.loads(sys.argv[2]))
        sys.exit(0)
    if len(sys.argv) == 4 and sys.argv[2] == '--render-worker':
        _render_worker(json.loads(sys.argv[3]))
        sys.exit(0)
    if '--compare' in sys.argv:  # this checkout against --baseline REF, side by side (no RESULTS file)
        ref = sys.argv[sys.argv.index('--baseline') + 1] if '--baseline' in sys.argv else BASELINE
        compare_load_attach(3000, ref, 5, print)
        compare_renders(ref, (1, 3000), 3, print)
        sys.exit(0)
    if len(sys.argv) == 3 and sys.argv[1] == '--load-attach':
        _load_attach_worker(json.loads(sys.argv[2]))
        sys.exit(0)
    if '--load-attach-only' in sys.argv:  # just the side-by-side load + attach comparison
        compare_load_attach(3000, sys.argv[sys.argv.index('--baseline') + 1] if '--baseline' in sys.argv
                            else BASELINE, 5, print)
        sys.exit(0)
    if '--baseline' in sys.argv:
        BASELINE = sys.argv[sys.argv.index('--baseline') + 1]
    quick = '--quick' in sys.argv
    started = time.perf_counter()
    out = run(quick, lambda text: print(text, flush=True))
    write_results(out, os.path.join(HERE, 'RESULTS_rig.md'))
    print(f'({time.perf_counter() - started:.0f} s)')
