"""RESULTS.md and the PNG plots from the results of run.py."""

import os

from common import fmt_ratio, fmt_time

NAMES = ('soft', 'hard', 'warn', 'linear', 'smoothstep')


def _verdict(q, limit, at_most):
    """'met' / 'not met' on the median, flagged when the quartiles lie on both sides of the limit."""
    value = q['median']
    ok = value <= limit if at_most else value >= limit
    text = 'met' if ok else '**not met**'
    if q['q1'] <= limit <= q['q3']:
        text += ' (quartiles span the limit)'
    return text


def targets(res):
    """Rows (target, figure, verdict) of the issue's targets; figures are medians with (min-max)."""
    rows = []
    s = res['sections']
    if 'render' in s:
        r = s['render']
        for key, label, limit in (('single_warm', 'warm render', 1.00), ('single_first', 'first render', 1.10),
                                  ('rig_warm', '100-fixture rig, warm', 1.05),
                                  ('rig_first', '100-fixture rig, first render (first-render target)', 1.10)):
            for kind, q in r[key]['ratios'].items():
                rows.append((f'{label}: quadspot `{kind}` / `spot` <= {limit:.2f}', fmt_ratio(q, full=True),
                             _verdict(q, limit, True)))
    if 'profiles' in s:
        q = s['profiles']['ratios']
        for form, what in (('versine', 'emitter code'), ('cosine', "paper's cosine form")):
            for base in ('soft', 'hard'):
                for other, limit, desc in (('warn', 2.0, 'warn'), ('linear', 5.0, 'linear')):
                    for kind, label in (('fused', 'kernel'), ('fused_net', 'net of `empty`')):
                        x = q[f'{kind}/{form}/{other}/{base}']
                        rows.append((f'fused, {what}, {label}: time `{desc}` / `{base}` >= {limit:g}',
                                     fmt_ratio(x, full=True), _verdict(x, limit, False)))
            for base in ('soft', 'hard'):
                x = q[f'memory/{form}/{base}/copy']
                rows.append((f'memory-bound, {what}: time `{base}` / copy <= 1.10',
                             fmt_ratio(x, full=True), _verdict(x, 1.10, True)))
    if 'sampling' in s:
        for p in ('soft', 'warn'):
            x = s['sampling'][p]['rmse_ratio_equal_time']
            rows.append((f'ptracer `{p}`: RMSE at equal time <= 0.8 x uniform cone sampling', fmt_ratio(x, 3, True),
                         _verdict(x, 0.8, True)))
    return rows


def headline(res):
    """A few bullets, median [quartiles], for the README."""
    s = res['sections']
    out = []
    if 'render' in s:
        r = s['render']
        w = r['single_warm']['ratios']
        out.append('- Warm render time quadspot / `spot`, same scene and spp: ' +
                   ', '.join(f'{k} {fmt_ratio(v)}' for k, v in w.items()) +
                   f"; first render (compile) soft {fmt_ratio(r['single_first']['ratios']['soft'])}; 100-fixture "
                   f"rig soft {fmt_ratio(r['rig_warm']['ratios']['soft'])} (Python tracing per emitter), frozen "
                   f"with `dr.freeze` {fmt_ratio(r['rig_frozen']['ratios']['soft'])}.")
    if 'profiles' in s:
        q = s['profiles']['ratios']
        out.append(f"- Profile evaluation in a fused Dr.Jit kernel (emitter's versine form), time relative to `soft`: "
                   f"warn {fmt_ratio(q['fused/versine/warn/soft'])}, acos/asin ramp `linear` "
                   f"{fmt_ratio(q['fused/versine/linear/soft'])}, smoothstep "
                   f"{fmt_ratio(q['fused/versine/smoothstep/soft'])}; net of the shared work of getting `u` from "
                   f"a direction: warn {fmt_ratio(q['fused_net/versine/warn/soft'])}, linear "
                   f"{fmt_ratio(q['fused_net/versine/linear/soft'])}. Memory-bound, `soft` / plain copy "
                   f"{fmt_ratio(q['memory/versine/soft/copy'])}.")
    if 'c' in s:
        c = s['c']
        out.append(f"- The paper's C experiment ({c['params']['calls']:.0e} calls): powf / soft {fmt_ratio(c['flags']['O2']['ratio'], 1)} at -O2, "
                   f"{fmt_ratio(c['flags']['O3-ffast-math']['ratio'], 1)} at -O3 -ffast-math, against the paper's "
                   f"{c['paper']['pow_s'] / c['paper']['soft_s']:.1f} (300.27 s / 6.29 s on a Pentium 4).")
    if 'sampling' in s:
        m = s['sampling']
        out.append(f"- `ptracer` RMSE at equal time, quadspot's importance sampling / uniform cone sampling: soft "
                   f"{fmt_ratio(m['soft']['rmse_ratio_equal_time'])}, hard {fmt_ratio(m['hard']['rmse_ratio_equal_time'])}, "
                   f"warn {fmt_ratio(m['warn']['rmse_ratio_equal_time'])}.")
    if 'fit' in s and s['fit'].get('landed'):
        runs = [r for v in s['fit']['runs'].values() for r in v if r['first_within']]
        if runs:
            it = sorted(r['first_within']['iterations'] for r in runs)
            sec = sorted(r['first_within']['seconds'] for r in runs)
            out.append(f"- Synthetic fit to within 0.1 degree: {it[len(it) // 2]} iterations, "
                       f"{fmt_time(sec[len(sec) // 2])} (median of {len(runs)} runs, soft and hard).")
    return out


def _machine(res):
    m = res['machine']
    seen = {}
    for when, procs in res.get('busy', {}).items():
        for cmd, percent in procs:
            seen.setdefault(cmd, []).append(f'{percent}% {when}')
    busy = [f"`{cmd}` ({', '.join(v)})" for cmd, v in seen.items()]
    lines = [
        f"- Date: {m['date']}{' (quick run: small sizes, not the claim)' if res['quick'] else ''}",
        f"- CPU: {m['cpu']} ({m['simd']}), {m['cores']} cores, {m.get('mhz', '?')} MHz, cache {m.get('cache', '?')} "
        f"(a KVM guest: the host's model name is hidden); Dr.Jit thread pool: {m['threads']} threads",
        f"- Platform: {m['platform']}, Python {m['python']}, C library {m.get('libc', '?')}",
        f"- Mitsuba {m['mitsuba']}, Dr.Jit {m['drjit']} (LLVM backend, libLLVM {m['llvm']}), NumPy {m['numpy']}",
        f"- C compiler: `cc` = {m['cc']}",
        f"- Load average (1, 5, 15 min) at start: {' '.join(m['loadavg_start'])}; at end: "
        f"{' '.join(m.get('loadavg_end', ['?']))}",
        '- Other processes using CPU (1-second samples at the start and after each section; percent of '
        'one core): ' + ('; '.join(busy) if busy else 'none seen'),
        '- Section wall times: ' + ', '.join(f'{k} {v:.0f} s' for k, v in res['wall_s'].items()),
    ]
    return lines


def _profiles_section(p, md):
    prm = p['params']
    k_evals = p['fused']['evaluations']
    md += ['## 1. Profile evaluation (the paper\'s Section 4)', '',
           f"Profiles: `soft`, `hard`, `warn` with field angle {prm['field_angle']:g} degrees; `linear` and "
           f"`smoothstep` with beam {prm['beam_angle']:g} and field {prm['field_angle']:g} degrees (the "
           "`spot` of the render benchmark). Parameters are Python floats, so literals in the kernel.",
           '', '- **versine form** = the emitter\'s code: `u = profiles.versine(x, y, z)` from the direction\'s '
           'sine part, then `profile.value(u)` (`mi_quadspot.profiles`); `linear` needs an asin there.',
           "- **cosine form** = the paper's literal formulas in `rho`: eq. 3, eq. 12, eq. 1 with `dr.power`, "
           "Mitsuba `spot`'s `acos` ramp, pbrt-v4's smoothstep (written in bench_profiles.py).",
           f"- **Fused**: one kernel of {prm['lanes']} lanes, each evaluating {prm['unroll']} directions "
           f"generated inside the kernel and summing them ({k_evals:.3g} evaluations, one float written per "
           "lane: compute-bound). `empty` is the same kernel summing `u` (or `rho`) without a profile: the "
           "cost of generating the directions (and, in the versine form, of `versine()`).",
           f"- **Memory-bound**: {prm['n_memory']:.3g} floats in, {prm['n_memory']:.3g} out ({8 * prm['n_memory'] / 1e9:.2g} GB "
           "in all, more than the last-level cache); `copy` is the same kernel computing `u * c` (`c` opaque): "
           "the memory-bandwidth limit.",
           f"- Interleaved rounds: {prm['reps']} (after one warm-up round that compiles). Time = "
           "`dr.eval` + `dr.sync_thread` (tracing excluded). Ratios are per round; "
           "median [quartiles].", '']
    t = p['fused']['summary']
    ops = {k: v[0]['ops'] if v else 0 for k, v in p['fused']['first_run_kernels'].items()}
    for form in ('versine', 'cosine'):
        md += [f'### Fused, {form} form', '',
               '| profile | ns / evaluation | minus `empty` (ns) | IR ops / evaluation | time / `soft` | time / `hard` |',
               '|---|---|---|---|---|---|']
        e = t[f'{form}/empty']['median']
        for name in ('empty',) + NAMES:
            x = t[f'{form}/{name}']['median']
            if name == 'empty':
                rs = rh = '-'
                net = '-'
                opn = f"{ops[f'{form}/empty'] / prm['unroll']:.1f} (total)"
            else:
                r = p['ratios']
                rs = '1' if name == 'soft' else (fmt_ratio(r[f'fused/{form}/{name}/soft'])
                                                  if name in ('warn', 'linear', 'smoothstep') else
                                                  f"{x / t[f'{form}/soft']['median']:.2f}")
                rh = '1' if name == 'hard' else (fmt_ratio(r[f'fused/{form}/{name}/hard'])
                                                  if name in ('warn', 'linear', 'smoothstep') else
                                                  f"{x / t[f'{form}/hard']['median']:.2f}")
                net = f'{(x - e) / k_evals * 1e9:.3f}'
                opn = f"{(ops[f'{form}/{name}'] - ops[f'{form}/empty']) / prm['unroll']:.1f}"
            md.append(f"| {name} | {x / k_evals * 1e9:.3f} | {net} | {opn} | {rs} | {rh} |")
        md.append('')
    if 'emitter/soft' in t:
        md += ['### Fused, as the emitter: opaque angles, derived values in the kernel', '',
               'quadspot makes its angles opaque and derives `tau`, the exponent or the ramp ends from them '
               'inside the traced code (for derivatives): the same kernel as the versine form, with the profile '
               'built from `dr.opaque` angles.', '',
               '| profile | ns / evaluation | / literal parameters (versine form) | IR ops / evaluation |',
               '|---|---|---|---|']
        for name in NAMES:
            x = t[f'emitter/{name}']['median']
            md.append(f"| {name} | {x / k_evals * 1e9:.3f} | {fmt_ratio(p['ratios'][f'fused/emitter/{name}/versine'])} | "
                      f"{(ops[f'emitter/{name}'] - ops['versine/empty']) / prm['unroll']:.1f} |")
        if 'emitter/soft-division' in t:
            x = t['emitter/soft-division']['median']
            md.append(f"| soft, written `u / u_tau` (before) | {x / k_evals * 1e9:.3f} | "
                      f"{fmt_ratio(ratio_of(p, 'emitter/soft-division', 'versine/soft'))} | "
                      f"{(ops['emitter/soft-division'] - ops['versine/empty']) / prm['unroll']:.1f} |")
        md.append('')
    md += ['Net ratios (each time minus the `empty` kernel of the same round, so only the profile\'s '
           'own work):', '', '| form | warn / soft | warn / hard | linear / soft | linear / hard |',
           '|---|---|---|---|---|']
    for form in ('versine', 'cosine'):
        r = p['ratios']
        md.append(f"| {form} | " + ' | '.join(fmt_ratio(r[f'fused_net/{form}/{o}/{b}'])
                                              for o in ('warn', 'linear') for b in ('soft', 'hard')) + ' |')
    md.append('')
    md += ['### Memory-bound (Dr.Jit LLVM) and NumPy', '',
           '| profile | Dr.Jit versine: time / copy | Dr.Jit cosine: time / copy | NumPy versine: time / copy '
           '| NumPy cosine: time / copy |', '|---|---|---|---|---|']
    mem, nps = p['memory']['summary'], p['numpy']['summary']
    gbs = p['memory']['bytes'] / mem['copy']['median'] / 1e9
    for name in NAMES:
        r = p['ratios']
        md.append(f"| {name} | {fmt_ratio(r[f'memory/versine/{name}/copy'])} | "
                  f"{fmt_ratio(r[f'memory/cosine/{name}/copy'])} | {fmt_ratio(r[f'numpy/versine/{name}/copy'])} | "
                  f"{fmt_ratio(r[f'numpy/cosine/{name}/copy'])} |")
    md += ['', f"Copy: Dr.Jit {fmt_time(mem['copy']['median'])} for {p['memory']['bytes'] / 1e6:.0f} MB moved "
           f"({gbs:.1f} GB/s); NumPy {fmt_time(nps['copy']['median'])} for {p['numpy']['n']:.3g} floats. "
           f"Dr.Jit `soft` (versine) memory-bound: {fmt_time(mem['versine/soft']['median'])}; NumPy `soft` "
           f"(versine): {fmt_time(nps['versine/soft']['median'])} on {p['numpy']['n']:.3g} floats (NumPy makes "
           "a temporary array per operation).", '']
    first = p['fused']['first_run_kernels']
    timed = p['fused']['timed_kernels']
    import common
    md += ['Kernel cache: warm-up runs: ' + '; '.join(f'{k}: {common.cache_text(v)}' for k, v in first.items()),
           '', 'Timed runs: fused ' + common.cache_text([x for v in timed.values() for x in v]) +
           '; memory-bound ' + common.cache_text([x for v in p['memory']['timed_kernels'].values() for x in v]),
           '']


def ratio_of(p, a, b):
    """Per-round ratio of two fused cases of the profile benchmark."""
    from common import ratio
    return ratio(p['fused']['times'], a, b)


def _c_section(c, md):
    prm, paper = c['params'], c['paper']
    md += ["### The paper's experiment in C", '',
           f"`benchmarks/c/powf_vs_soft.c`: {prm['calls']:.0e} calls of `powf(rho, C)` (eq. 1) against "
           f"`(rho - tau)^2 / (1 - tau)^2` (eq. 3, denominator inverted once) for the paper's field angle of "
           f"{prm['field_angle']:g} degrees (C = {prm['exponent']:.2f}, tau = {prm['tau']:.6f}); C and tau are "
           "read from the command line and `rho` changes every call, so nothing is folded; the sum is printed. "
           f"Interleaved pow soft pow soft ..., {prm['reps']} runs each; each run times its loop only.", '',
           '| compiler flags | powf | soft | powf / soft |', '|---|---|---|---|']
    for label, f in c['flags'].items():
        s = f['summary']
        md.append(f"| `{f['command']}` | {s['pow']['median']:.3f} s | {s['soft']['median']:.3f} s | "
                  f"{fmt_ratio(f['ratio'], 1)} |")
    for label, f in c['flags'].items():
        a = f.get('assembly')
        if a:
            md.append(f"| `{label}` assembly: {'vector powf ' + ', '.join(a['vector_powf']) if a['vector_powf'] else 'scalar powf calls only'}; "
                      f"{a['packed_double_adds']} packed double adds (`addpd`) | | | |")
    md += [f"| paper: Pentium 4, 1.8 GHz, {paper['calls']:.0e} calls | {paper['pow_s']} s | {paper['soft_s']} s | "
           f"{paper['pow_s'] / paper['soft_s']:.1f} |", '']


def _render_section(r, md):
    prm = r['params']
    md += ['## 2. Full renders (llvm_ad_rgb)', '',
           f"Scene: a floor and a ball under one spotlight, `{prm['integrator']}`, {prm['res']}x{prm['res']}, "
           f"{prm['spp']} spp; rig: 100 spotlights on a 10 x 10 grid, {prm['rig_res']}x{prm['rig_res']}, "
           f"{prm['rig_spp']} spp. `spot`: cutoff_angle 20, beam_width 15 (half angles); quadspot: "
           "`soft`/`hard`/`warn` field 39, `linear`/`smoothstep` beam 35, field 39 (full angles), the same "
           "beam as the `spot`.", '',
           f"- Warm: `mi.render` (tracing included) + `dr.eval` + `dr.sync_thread`, one process, after a warm-up "
           f"render, {prm['warm_reps']} interleaved rounds; each scene is loaded just before its render and freed "
           "after (a symbolic call over `Emitter*` traces every emitter alive in the process).",
           f"- First: each render in a fresh process with HOME (so `~/.drjit`, the kernel cache) an empty "
           f"folder, {prm['first_reps']} interleaved rounds; the time is the first `mi.render` + eval + sync "
           "after loading the scene.", '']
    for key, title in (('single_warm', 'One light, warm'), ('rig_warm', '100-fixture rig, warm')):
        w = r[key]
        md += [f'### {title}', '', '| emitter | time (median) | / spot | kernel execution | codegen | rest '
               '(tracing, launch) | kernels |', '|---|---|---|---|---|---|---|']
        for kind, s in w['summary'].items():
            q = '1' if kind == 'spot' else fmt_ratio(w['ratios'][kind])
            ex, cg = w['execution_s'][kind]['median'], w['codegen_s'][kind]['median']
            md.append(f"| {kind} | {fmt_time(s['median'])} | {q} | {fmt_time(ex)} | {fmt_time(cg)} | "
                      f"{fmt_time(s['median'] - ex - cg)} | {w['timed_kernels'][kind]} |")
        md += ['', 'Warm-up renders: ' + '; '.join(f'{k}: {v}' for k, v in w['warmup_kernels'].items()), '']
    if 'rig_frozen' in r:
        f = r['rig_frozen']
        md += ['### 100-fixture rig, warm, render frozen with `dr.freeze`', '',
               'Each case loads its rig, calls the frozen render twice untimed (Dr.Jit records on both) and '
               'times the third call, a replay without tracing (recordings per frozen function: ' +
               ', '.join(f'{k} {v}' for k, v in f.get('recordings', {}).items()) +
               '; 2 means the timed call was a replay).', '',
               '| emitter | time (median) | / spot | kernel execution |', '|---|---|---|---|']
        for kind, x in f['summary'].items():
            q = '1' if kind == 'spot' else fmt_ratio(f['ratios'][kind])
            md.append(f"| {kind} | {fmt_time(x['median'])} | {q} | {fmt_time(f['execution_s'][kind]['median'])} |")
        md.append('')
    if 'python_trace' in r:
        md += ['### Where the extra time of Python emitters goes', '',
               '| scene | render (under cProfile) | time in quadspot methods while tracing | method calls |',
               '|---|---|---|---|']
        for label, x in r['python_trace'].items():
            md.append(f"| {label} (`soft`) | {fmt_time(x['render_s'])} | {fmt_time(x['emitter_methods_s'])} | "
                      f"{x['method_calls']} |")
        if 'frozen_traversal' in r:
            t = r['frozen_traversal']
            md += ['', 'A frozen function that only takes the rig and returns `x + 1` costs '
                   f"{fmt_time(t['spot']['median'])} per call with 100 `spot`s and "
                   f"{fmt_time(t['soft']['median'])} with 100 quadspots: the frozen function walks every "
                   'object of its inputs on each call to detect changes.']
        md.append('')
    for key, title in (('single_first', 'One light, first render'), ('rig_first', '100-fixture rig, first render')):
        f = r[key]
        md += [f'### {title}', '', '| emitter | first render | / spot | LLVM compile (backend) | codegen | '
               'second render, same process | kernels (first) |', '|---|---|---|---|---|---|---|']
        for kind, s in f['summary'].items():
            q = '1' if kind == 'spot' else fmt_ratio(f['ratios'][kind])
            md.append(f"| {kind} | {fmt_time(s['median'])} | {q} | {f['backend_ms'][kind]['median']:.0f} ms | "
                      f"{f['codegen_ms'][kind]['median']:.1f} ms | {fmt_time(f['second_render'][kind]['median'])} "
                      f"| {f['kernels'][kind]} |")
        md.append('')


def _sampling_section(sm, md):
    prm = sm['params']
    md += ['## 3. Emission sampling (ptracer)', '',
           f"A quadspot 3 m above a diffuse floor, seen obliquely; `ptracer` (max_depth 2), {prm['res']}x"
           f"{prm['res']}, {prm['spp']} spp, against a reference rendered by `direct` at {prm['ref_spp']} spp "
           "(a delta light on a diffuse plane: noise only from pixel integration). `importance` is quadspot "
           "(directions drawn proportional to D, every ray weighs the flux); `uniform` is `quadspot_uniform` "
           "(benchmarks/bench_sampling.py): directions uniform over the outer cone weighed by D / pdf, the "
           "strategy of Mitsuba's `spot`. For `warn` the outer cone is the hemisphere.", '',
           f"{prm['reps']} interleaved rounds (importance, uniform), a new seed per render. Equal time: RMSE "
           "ratio at equal spp x sqrt(time ratio), since RMSE falls as spp^-1/2 (the measured slope is in the "
           "table).", '',
           '| profile | RMSE importance | RMSE uniform | RMSE ratio, equal spp | time ratio | RMSE ratio, equal time '
           '| mean / reference (imp., unif.) | RMSE slope vs spp | reference noise |',
           '|---|---|---|---|---|---|---|---|---|']
    for p in ('soft', 'hard', 'warn'):
        x = sm[p]
        md.append(f"| {p} | {x['relative_rmse']['importance']['median']:.4f} | "
                  f"{x['relative_rmse']['uniform']['median']:.4f} | {fmt_ratio(x['rmse_ratio_equal_spp'], 3)} | "
                  f"{fmt_ratio(x['time_ratio'], 3)} | {fmt_ratio(x['rmse_ratio_equal_time'], 3)} | "
                  f"{x['mean_over_reference']['importance']['median']:.4f}, "
                  f"{x['mean_over_reference']['uniform']['median']:.4f} | {x['spp_slope']:.2f} | "
                  f"{x['reference_rmse'] / x['rmse']['importance']['median']:.3f} of imp. RMSE |")
    md += ['', 'RMSE is relative to the reference image\'s mean. Kernel cache, timed renders: ' +
           '; '.join(f"{p} {k}: {v}" for p in ('soft', 'hard', 'warn')
                     for k, v in sm[p].get('timed_kernels', {}).items()), '']


def _fit_section(f, md):
    md += ['## 4. Fitting', '']
    if not f.get('landed'):
        md += [f"Not measured: {f.get('reason')}.", '']
        return
    prm = f['params']
    md += [f"`mi_quadspot.fit.fit_scene` on the synthetic problem of the fitting issue (tests/fit/ "
           f"test01, set up again in bench_fit.py): a quadspot over a diffuse plane, true field angle "
           f"{prm['true']['field_angle']:g} degrees and intensity {prm['true']['intensity']:g}; the fit starts at "
           f"{prm['start']['field_angle']:g} degrees, intensity {prm['start']['intensity']:g} and another aim, and "
           f"fits {', '.join('`' + p + '`' for p in prm['fitted'])} with `prb`, {prm['res']}x{prm['res']}, "
           f"{prm['spp']} spp, {prm['iterations']} iterations, {prm['reps']} runs per profile (another seed each). "
           "Time is wall time from the call, the first iteration including compilation.", '',
           '| profile | run | first within 0.1 deg: iterations, time | stays within from: iterations, time | '
           'whole fit | first iteration | final field angle | final aim error |', '|---|---|---|---|---|---|---|---|']
    for profile, runs in f['runs'].items():
        for i, r in enumerate(runs):
            fw = r['first_within']
            sw = r['stays_within']
            md.append(f"| {profile} | {i} | " +
                      (f"{fw['iterations']}, {fmt_time(fw['seconds'])}" if fw else 'never') + ' | ' +
                      (f"{sw['iterations']}, {fmt_time(sw['seconds'])}" if sw else 'never') +
                      f" | {fmt_time(r['wall_s'])} ({r['iterations_run']} iterations) | "
                      f"{fmt_time(r['first_iteration_s'])} | {r['final_field_angle']:.4f} | "
                      f"{r['final_aim_error_deg']:.3f} deg |")
    md.append('')


def write(res, out):
    md = ['# mi_quadspot benchmarks', '',
          'Produced by `.venv/bin/python benchmarks/run.py` (not part of the tests or CI). Every comparison is a '
          'ratio of times measured side by side in one run, interleaved (A B A B ...); the figure is the median '
          'over rounds with the spread: [quartiles], and (min-max) in the targets table. Absolute times are printed for orientation but are not the '
          'claim.', '', '## Machine', ''] + _machine(res) + ['']
    try:
        md += ['## Headline ratios', ''] + headline(res) + ['']
    except (KeyError, ValueError, ZeroDivisionError) as e:
        md += ['## Headline ratios', '', f'(not generated: {type(e).__name__} {e})', '']
    rows = targets(res)
    md += ['## Targets', '', '| target | measured | verdict |', '|---|---|---|']
    md += [f'| {a} | {b} | {c} |' for a, b, c in rows]
    md += ['', 'Figures: median [first-third quartile] (min-max) over the interleaved rounds. A verdict is on '
           'the median; the spread beside it says how sure it is.', '']
    s = res['sections']
    if 'profiles' in s:
        _profiles_section(s['profiles'], md)
    if 'c' in s:
        _c_section(s['c'], md)
    if 'render' in s:
        _render_section(s['render'], md)
    if 'sampling' in s:
        _sampling_section(s['sampling'], md)
    if 'fit' in s:
        _fit_section(s['fit'], md)
    try:
        md += findings(res)
    except (KeyError, ValueError, ZeroDivisionError) as e:  # a partial run lacks some figures
        md += ['## Findings', '', f'(not generated: {type(e).__name__} {e})', '']
    for name, err in res['errors'].items():
        md += [f'## Section {name} failed', '', '```', err.strip(), '```', '']
    md += ['## Plots', '', 'Bars: medians; error bars: first to third quartile.', '']
    for png in plots(res, out):
        md.append(f'![{png}]({png})')
    with open(os.path.join(out, 'RESULTS.md'), 'w') as f:
        f.write('\n'.join(md) + '\n')


def _bars(ax, labels, summaries, color):
    import numpy as np
    x = np.arange(len(labels))
    med = np.array([s['median'] for s in summaries])
    err = np.array([[s['median'] - s['q1'] for s in summaries], [s['q3'] - s['median'] for s in summaries]])
    ax.bar(x, med, color=color, yerr=err, capsize=3)
    ax.set_xticks(x, labels, rotation=30, ha='right')


def plots(res, out):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from common import summary
    s = res['sections']
    made = []
    if 'profiles' in s:
        p = s['profiles']
        k = p['fused']['evaluations']
        fig, axes = plt.subplots(1, 3, figsize=(14, 4))
        for ax, form in zip(axes[:2], ('versine', 'cosine')):
            names = ('empty',) + NAMES
            _bars(ax, names, [summary([t / k * 1e9 for t in p['fused']['times'][f'{form}/{n}']]) for n in names],
                  'tab:blue')
            ax.set_ylabel('ns per evaluation')
            ax.set_title(f'fused kernel, {form} form')
        r = p['ratios']
        labels = [f'{n} ({f[0]})' for n in NAMES for f in ('versine', 'cosine')]
        _bars(axes[2], labels, [r[f'memory/{f}/{n}/copy'] for n in NAMES for f in ('versine', 'cosine')],
              'tab:orange')
        axes[2].axhline(1.1, color='k', ls='--', lw=1, label='copy + 10%')
        axes[2].set_ylabel('time / copy')
        axes[2].set_title('memory-bound (v = versine, c = cosine)')
        axes[2].legend()
        fig.tight_layout()
        fig.savefig(os.path.join(out, 'profiles.png'), dpi=110)
        plt.close(fig)
        made.append('profiles.png')
    if 'render' in s:
        r = s['render']
        fig, axes = plt.subplots(1, 4, figsize=(15, 3.8), sharey=False)
        for ax, key, limit in zip(axes, ('single_warm', 'single_first', 'rig_warm', 'rig_first'),
                                  (1.0, 1.1, 1.05, 1.1)):
            kinds = list(r[key]['ratios'])
            _bars(ax, kinds, [r[key]['ratios'][k] for k in kinds], 'tab:green')
            ax.axhline(limit, color='k', ls='--', lw=1)
            ax.set_title(key.replace('_', ', '))
            ax.set_ylabel('time / spot')
        fig.tight_layout()
        fig.savefig(os.path.join(out, 'renders.png'), dpi=110)
        plt.close(fig)
        made.append('renders.png')
    if 'sampling' in s:
        sm = s['sampling']
        fig, ax = plt.subplots(figsize=(6, 3.8))
        import numpy as np
        x = np.arange(3)
        for off, key, color in ((-0.2, 'rmse_ratio_equal_spp', 'tab:purple'), (0.2, 'rmse_ratio_equal_time', 'tab:red')):
            q = [sm[p][key] for p in ('soft', 'hard', 'warn')]
            med = [v['median'] for v in q]
            err = [[v['median'] - v['q1'] for v in q], [v['q3'] - v['median'] for v in q]]
            ax.bar(x + off, med, width=0.4, color=color, yerr=err, capsize=3, label=key.replace('_', ' '))
        ax.axhline(0.8, color='k', ls='--', lw=1, label='target 0.8')
        ax.set_xticks(x, ['soft', 'hard', 'warn'])
        ax.set_ylabel('RMSE importance / uniform')
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(out, 'sampling.png'), dpi=110)
        plt.close(fig)
        made.append('sampling.png')
    if 'c' in s:
        c = s['c']
        fig, ax = plt.subplots(figsize=(6, 3.8))
        labels, pw, sf = [], [], []
        scale = c['paper']['calls'] / c['params']['calls']
        for label, f in c['flags'].items():
            labels.append(label)
            pw.append(f['summary']['pow']['median'] * scale)
            sf.append(f['summary']['soft']['median'] * scale)
        labels.append('paper (P4)')
        pw.append(c['paper']['pow_s'])
        sf.append(c['paper']['soft_s'])
        import numpy as np
        x = np.arange(len(labels))
        ax.bar(x - 0.2, pw, width=0.4, label='powf (eq. 1)')
        ax.bar(x + 0.2, sf, width=0.4, label='soft (eq. 3)')
        ax.set_yscale('log')
        ax.set_xticks(x, labels)
        ax.set_ylabel('seconds per 10^9 calls')
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(out, 'c_experiment.png'), dpi=110)
        plt.close(fig)
        made.append('c_experiment.png')
    return made


def _med(s):
    return s['median']


def _spans_one(q):
    return q['min'] <= 1.0 <= q['max']


def findings(res):
    """The causes behind the figures, with the evidence measured in this run."""
    s = res['sections']
    md = ['## Findings: causes, with the evidence from this run', '']
    if 'profiles' in s:
        p = s['profiles']
        k = p['params']['unroll']
        evals = p['fused']['evaluations']
        t = {n: _med(v) / evals * 1e9 for n, v in p['fused']['summary'].items()}
        ir = {n: (v[0].get('ir') if v else None) or {} for n, v in p['fused']['first_run_kernels'].items()}
        ops = {n: v[0]['ops'] if v else 0 for n, v in p['fused']['first_run_kernels'].items()}
        r = p['ratios']
        lin_calls = ', '.join(f'{c} x{n / k:.0f}' for c, n in sorted(ir['cosine/linear'].get('calls', {}).items()))
        libm = [c for c in ir['cosine/linear'].get('calls', {}) if not c.startswith('llvm.')]
        fdiv_v = ir['versine/empty'].get('fdiv', 0) / k
        op_ratio = (ops['cosine/linear'] - ops['cosine/empty']) / max(ops['cosine/soft'] - ops['cosine/empty'], 1)
        md += [
            f"- **Fused evaluation, the `linear` (acos) ramp.** In the cosine form, `soft` takes {t['cosine/soft']:.3f} ns "
            f"per evaluation, of which {t['cosine/empty']:.3f} ns is the benchmark's own work (sweeping `rho`, "
            f"summing: the `empty` kernel); the acos ramp takes {t['cosine/linear']:.3f} ns. Kernel ratio "
            f"linear/soft {fmt_ratio(r['fused/cosine/linear/soft'])}, net of `empty` "
            f"{fmt_ratio(r['fused_net/cosine/linear/soft'])}. Dr.Jit calls no libm `acos`: the kernel's calls per "
            f"evaluation are {lin_calls or 'none'}{' and ' + ', '.join(libm) if libm else ''}, i.e. acos is an inline "
            f"polynomial with one square root, vectorised 16 wide, {op_ratio:.1f} times the IR operations of eq. 3. "
            "So the acos ramp costs a few times eq. 3 here, not the large factor of a scalar libm call in C.",
            f"- **Fused evaluation in the emitter's (versine) form.** Getting `u` from a direction "
            f"(`profiles.versine()`) adds {t['versine/empty'] - t['cosine/empty']:.3f} ns per evaluation to the sweep "
            f"({fdiv_v:.0f} `fdiv` per evaluation in the IR: `(x^2 + y^2) / (1 + z)`); the soft profile itself adds "
            f"{t['versine/soft'] - t['versine/empty']:.3f} ns. The shared cost compresses the kernel ratios "
            f"(warn/soft {fmt_ratio(r['fused/versine/warn/soft'])}, linear/soft "
            f"{fmt_ratio(r['fused/versine/linear/soft'])}; net of it {fmt_ratio(r['fused_net/versine/warn/soft'])} "
            f"and {fmt_ratio(r['fused_net/versine/linear/soft'])}). Writing the division as `dr.rcp` does not help: "
            "Dr.Jit's LLVM backend emits the same `fdiv` (checked while writing this benchmark: same IR, time ratio 1.00).",
        ]
        if 'fused/emitter/soft/soft-division' in r:
            md.append(
                "- **A division per evaluation in the emitter, fixed.** With the emitter's opaque angles, "
                "`u / u_tau` is a true `fdiv` in every evaluation (a literal `u_tau` becomes a multiplication); "
                "written `u * (1 / u_tau)`, the reciprocal depends only on the parameters, scalar loads marked "
                "`!invariant.load` in the IR, so LLVM may compute it once outside the kernel's loop. Changed in "
                "profiles.py (Soft, Hard, Linear, SmoothStep `_value`); measured here: emitter-form soft new / old "
                f"{fmt_ratio(r['fused/emitter/soft/soft-division'])}; the emitter form is now "
                f"{fmt_ratio(r['fused/emitter/soft/versine'])} x the literal-parameter kernel for soft.")
        for name in ('soft', 'hard'):
            q = r[f'memory/versine/{name}/copy']
            md.append(f"- **Memory-bound `{name}`:** time / copy {fmt_ratio(q)}" +
                      (': its few vector operations per float hide behind the memory traffic.' if _med(q) <= 1.10
                       else '; above the 10% margin: see the one-thread measurement below for what limits it.'))
        if 'memory_1thread' in p:
            m1, m2 = p['memory_1thread']['summary'], p['memory']['summary']
            slow = {k: _med(m1[k]) / _med(m2[k]) for k in m1}
            md.append(
                "- **Memory-bound on one thread** (evidence for what limits it): one thread takes "
                f"{slow['copy']:.2f} x the two-thread time for the copy, {slow['versine/soft']:.2f} x for `soft` "
                f"(versine), {slow['versine/hard']:.2f} x for `hard`; time / copy on one thread: soft "
                f"{fmt_ratio(r['memory_1thread/versine/soft/copy'])}, hard {fmt_ratio(r['memory_1thread/versine/hard/copy'])}. "
                "A kernel that slows about as much as the copy is bandwidth-bound; one that slows more is "
                "partly limited by its arithmetic on these two cores.")
        md.append(f"- **NumPy** evaluates one operation at a time, each writing a temporary array, so `soft` takes "
                  f"{fmt_ratio(r['numpy/versine/soft/copy'], 1)} copies.")
    if 'c' in s:
        c = s['c']
        o2, o3 = c['flags']['O2'], c['flags']['O3-ffast-math']
        per = {lab: {m: _med(f['summary'][m]) / c['params']['calls'] * 1e9 for m in ('pow', 'soft')}
               for lab, f in c['flags'].items()}
        vec = ', '.join(o3['assembly']['vector_powf'])
        md.append(
            f"- **C, powf against eq. 3.** `powf` takes {per['O2']['pow']:.2f} ns per call at -O2 (the paper's "
            f"Pentium 4: {c['paper']['pow_s']:.0f} ns) and eq. 3 {per['O2']['soft']:.2f} ns (P4: "
            f"{c['paper']['soft_s']:.2f} ns): ratio {fmt_ratio(o2['ratio'], 1)} against the paper's 47.7. The "
            f"gap closed on the `powf` side ({c['paper']['pow_s'] / per['O2']['pow']:.0f} times faster than on the "
            f"P4, against {c['paper']['soft_s'] / per['O2']['soft']:.0f} times for eq. 3): this glibc "
            f"({res['machine'].get('libc', '?')}) `powf` is a short table-driven evaluation (glibc's powf since "
            f"2.28), where the paper's took {c['paper']['pow_s'] / c['paper']['calls'] * 1.8e9:.0f} cycles of its "
            f"1.8 GHz Pentium 4 per call. With -O3 -ffast-math " + (f"`powf` is vectorised ({vec} from libmvec) and " if vec else '') +
            f"the sum is vectorised (packed adds): ratio {fmt_ratio(o3['ratio'], 1)}.")
    if 'render' in s:
        r = s['render']
        w, rig = r['single_warm'], r['rig_warm']
        pt = r.get('python_trace', {})
        above = [k for k, q in w['ratios'].items() if _med(q) > 1.0]
        line = (f"- **Warm renders, one light.** Kernel execution per render: spot "
                f"{fmt_time(_med(w['execution_s']['spot']))}, soft {fmt_time(_med(w['execution_s']['soft']))}; "
                f"tracing the Python emitter takes {fmt_time(pt.get('single', {}).get('emitter_methods_s', float('nan')))} "
                f"of a {fmt_time(_med(w['summary']['spot']))} render (cProfile).")
        unresolved = [k for k in above if w['ratios'][k]['q1'] <= 1.0]
        resolved = [k for k in above if k not in unresolved]
        if unresolved:
            line += (' Medians above 1.00 whose quartiles include 1 (not resolved by this run): ' +
                     ', '.join('`' + k + '` ' + fmt_ratio(w['ratios'][k]) for k in unresolved) + '.')
        if resolved:
            ex = {k: _med(w['execution_s'][k]) / _med(w['execution_s']['spot']) for k in resolved}
            line += (' Above 1.00 beyond the spread: ' +
                     ', '.join(f"`{k}` {fmt_ratio(w['ratios'][k])} (kernel execution {ex[k]:.3f} x spot's)"
                               for k in resolved) +
                     '. The time is in the kernel, not in tracing: these falloffs cost more per evaluation than '
                     "soft's and than the acos ramp `spot` evaluates (fused kernels: " +
                     ', '.join(f"{k} {_med(s['profiles']['fused']['summary'][f'versine/{k}']) / s['profiles']['fused']['evaluations'] * 1e9:.2f} ns"
                               for k in resolved if 'profiles' in s) +
                     (f", soft {_med(s['profiles']['fused']['summary']['versine/soft']) / s['profiles']['fused']['evaluations'] * 1e9:.2f} ns "
                      f"in the emitter's versine form; spot's acos ramp in the cosine form "
                      f"{_med(s['profiles']['fused']['summary']['cosine/linear']) / s['profiles']['fused']['evaluations'] * 1e9:.2f} ns"
                      if 'profiles' in s else '') +
                     "). `warn` in the versine form is `exp(C log1p(-u))` (log1p with a correction and a "
                     "division), the price of its accuracy for narrow beams; `linear` takes `versine()`'s division "
                     "and an asin where `spot` takes one acos of the cosine, which loses the angle near the "
                     "axis in float32. No change made: both are accuracy choices of profiles.py.")
        md.append(line)
        over = _med(rig['summary']['soft']) - _med(rig['summary']['spot'])
        ex_ratio = _med(rig['execution_s']['soft']) / _med(rig['execution_s']['spot'])
        md.append(
            f"- **Warm renders, 100 fixtures.** Kernel execution soft/spot {ex_ratio:.2f}; the whole render "
            f"{fmt_ratio(rig['ratios']['soft'])}, i.e. {fmt_time(over)} more per render. Mitsuba traces every "
            f"emitter of the scene on every render (a symbolic call over `Emitter*`); quadspot's Python methods "
            f"took {fmt_time(pt.get('rig', {}).get('emitter_methods_s', float('nan')))} of tracing in "
            f"{pt.get('rig', {}).get('method_calls', '?')} calls (cProfile), where the C++ `spot` traces in C++. "
            f"This is a fixed cost per render, so the ratio falls with the render's size: it would be within "
            f"1.05 once the `spot` render takes about {fmt_time(over / 0.05)} (20 x the difference).")
        if 'rig_frozen' in r:
            f = r['rig_frozen']
            tr = r.get('frozen_traversal', {})
            fq = f['ratios']['soft']
            gain = _med(rig['summary']['soft']) / _med(f['summary']['soft'])
            gain_spot = _med(rig['summary']['spot']) / _med(f['summary']['spot'])
            md.append(
                f"- **`dr.freeze`**: frozen, the rig renders at soft/spot {fmt_ratio(fq)}. Freezing makes the soft "
                f"rig render {gain:.2f} x faster and the spot rig render {gain_spot:.2f} x faster. A replay skips "
                "tracing, but each call still walks every object of its inputs to detect changes: a frozen "
                "function that only takes the scene costs "
                f"{fmt_time(_med(tr['soft'])) if tr else '?'} per call with 100 quadspots against "
                f"{fmt_time(_med(tr['spot'])) if tr else '?'} with 100 `spot`s. "
                + ("It brings quadspot within the 1.05 target here. " if _med(fq) <= 1.05 else
                   "It does not bring quadspot within the 1.05 target here. ") +
                "Removing the rest needs the per-render work out of Python (a C++ plugin); not attempted.")
        fs, fr = r['single_first'], r['rig_first']
        share = _med(fs['backend_ms']['spot']) * 1e-3 / _med(fs['summary']['spot'])
        md.append(
            f"- **First renders:** LLVM compilation (backend time) is {share:.0%} of the `spot` first render "
            f"(spot {_med(fs['backend_ms']['spot']):.0f} ms, soft {_med(fs['backend_ms']['soft']):.0f} ms). Ratios "
            + ', '.join(f"{k} {fmt_ratio(v)}" for k, v in fs['ratios'].items()) + '; rig: ' +
            ', '.join(f"{k} {fmt_ratio(v)}" for k, v in fr['ratios'].items()) + '.')
    if 'sampling' in s:
        sm = s['sampling']
        tr = sm['soft']['time_ratio']
        md.append(
            f"- **Sampling.** Equal-time RMSE ratios soft {fmt_ratio(sm['soft']['rmse_ratio_equal_time'], 3)}, "
            f"warn {fmt_ratio(sm['warn']['rmse_ratio_equal_time'], 3)}, hard "
            f"{fmt_ratio(sm['hard']['rmse_ratio_equal_time'], 3)}. For `warn` the uniform strategy spreads rays "
            "over the whole forward hemisphere, where `cos^C` is nearly zero; `hard` (D = 1 - t^2) is nearly flat "
            "over its cone, so uniform sampling is already nearly proportional to D and gains least. Time per "
            f"render importance/uniform: {fmt_ratio(tr, 3)}.")
    md.append('')
    return md
