"""16 looks of scenes/stage.xml: serial `quadspot render` (one process per look) against `quadspot batch` on a 2-worker LocalCluster.

The looks are the 16 combinations of four key-light lens tubes (source4_19,
_26, _36, _50), two fill Fresnels (fresnel_flood, fresnel_spot) and two
back-light PAR lamps (par64_cp60, _cp61).  A user without batch renders them
as 16 commands ``quadspot render scenes/stage.xml -D key=... -D fill=...
-D back=...``, one after another; the batch job sets the same fixtures'
angles as traverse keys (``key.field_angle``, ``fill.field_angle``,
``back.beam_angle``), one scene load and one compilation per worker.  The
images of the two ways are compared pixel by pixel.

Rounds are interleaved (serial, batch; then batch, serial; ...): the ratio
is serial wall time / batch wall time per round, median [quartiles], both
measured from the shell (Python start-up, scene loading and, for batch, the
cluster start included).  The cluster's own overhead per look comes from a
batch run in this process: the wall time of the looks x workers, minus the
seconds the workers report for loading nothing, applying, rendering and
writing each look, divided by the number of looks.

    .venv/bin/python benchmarks/bench_batch.py [--quick]
"""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT))

from common import interleave, ratio, summary, fmt_ratio, machine_info  # noqa: E402

from mi_quadspot.fixtures import FIXTURES  # noqa: E402

KEYS = ('source4_19', 'source4_26', 'source4_36', 'source4_50')
FILLS = ('fresnel_flood', 'fresnel_spot')
BACKS = ('par64_cp60', 'par64_cp61')


def looks():
    """``[(name, defines for quadspot render, traverse changes for batch)]``, 16 of them."""
    out = []
    for key in KEYS:
        for fill in FILLS:
            for back in BACKS:
                name = f'{key}-{fill}-{back}'
                out.append((name, {'key': key, 'fill': fill, 'back': back},
                            {'key.field_angle': FIXTURES[key]['field_angle'],
                             'fill.field_angle': FIXTURES[fill]['field_angle'],
                             'back.beam_angle': FIXTURES[back]['beam_angle']}))
    return out


def _env():
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))


def run_serial(folder, size, spp):
    start = time.perf_counter()
    for name, defines, _ in looks():
        args = [sys.executable, '-m', 'mi_quadspot', 'render', str(ROOT / 'scenes' / 'stage.xml'),
                '-o', str(Path(folder) / f'{name}.exr'), '--spp', str(spp), '--resolution', f'{size[0]}x{size[1]}',
                '-q'] + [x for k, v in defines.items() for x in ('-D', f'{k}={v}')]
        subprocess.run(args, check=True, env=_env(), cwd=ROOT)
    return time.perf_counter() - start


def job_file(folder, size, spp):
    path = Path(folder) / 'job.json'
    path.write_text(json.dumps({
        'scene': str(ROOT / 'scenes' / 'stage.xml'), 'spp': spp, 'resolution': list(size),
        'defines': {'key': KEYS[1], 'fill': FILLS[0], 'back': BACKS[0]},
        'looks': [{'name': name, 'set': changes} for name, _, changes in looks()]}))
    return path


def run_batch_cli(folder, job, workers=2):
    start = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'mi_quadspot', 'batch', str(job), '-o', str(folder), '--force',
                    '--workers', str(workers), '--threads-per-worker', '1', '-q'], check=True, env=_env(), cwd=ROOT)
    return time.perf_counter() - start


def overhead(job_path, folder, workers=2):
    """Phases of one batch run in this process: cluster start, scene check, looks; per-look overhead."""
    from mi_quadspot.batch import connect, load_job, run_batch
    job = load_job(job_path)
    t0 = time.perf_counter()
    finished = []
    with connect(None, workers, 1) as client:
        client.wait_for_workers(workers)
        t1 = time.perf_counter()
        result = run_batch(job, folder, client, threads=1, force=True, progress=False,
                           on_result=lambda entry: finished.append(time.perf_counter()))
        t2 = time.perf_counter()
    seconds = [e['seconds'] for e in result.manifest['looks']]
    first = min(finished) - min(seconds) if finished else t1  # the looks start about here
    looks_wall = max(finished) - first
    per_look = (looks_wall * workers - sum(seconds)) / len(seconds)
    return {'cluster_start_s': t1 - t0, 'job_s': t2 - t1, 'looks_wall_s': looks_wall,
            'worker_seconds_per_look_s': sum(seconds) / len(seconds), 'overhead_per_look_ms': 1e3 * per_look,
            'kernels_new_first_looks': sum(e['kernels_new'] for e in _firsts(result.manifest, True)),
            'kernels_new_later_looks': sum(e['kernels_new'] for e in _firsts(result.manifest, False)),
            'kernels_new_later_largest_ops': max([0] + [s for e in _firsts(result.manifest, False)
                                                        for s in e['kernels_new_sizes']]),
            'render_kernel_ops': max(e['render_kernel_ops'] for e in result.manifest['looks']),
            'render_kernels_distinct': len({e['render_kernel'] for e in result.manifest['looks']})}


def _firsts(manifest, first):
    """The first look of each worker (``first``), or all the others, in completion order."""
    seen, out = set(), []
    for entry in sorted(manifest['looks'], key=lambda e: e['finished']):
        if (entry['worker'] not in seen) == first:
            out.append(entry)
        seen.add(entry['worker'])
    return out


def compare_images(serial_dir, batch_dir):
    """Largest relative pixel difference between the two ways, over all looks."""
    import numpy as np
    from mi_quadspot import exr
    worst = 0.0
    for name, _, _ in looks():
        a, _ = exr.read_exr(Path(serial_dir) / f'{name}.exr')
        b, _ = exr.read_exr(Path(batch_dir) / f'{name}.exr')
        worst = max(worst, float(np.abs(a - b).max() / max(1e-6, float(np.abs(a).max()))))
    return worst


def run(quick=True, log=print):
    size, spp, reps = ((160, 90), 16, 3) if quick else ((640, 360), 64, 5)
    with tempfile.TemporaryDirectory(prefix='bench_batch_') as tmp:
        tmp = Path(tmp)
        (tmp / 'serial').mkdir()
        job = job_file(tmp, size, spp)
        log(f'bench_batch: 16 looks at {size[0]}x{size[1]}, {spp} spp, {reps} interleaved rounds')
        times = interleave({'serial': lambda: run_serial(tmp / 'serial', size, spp),
                            'batch': lambda: run_batch_cli(tmp / 'batch', job)}, reps, warmup=0)
        phases = overhead(job, tmp / 'batch_inprocess')
        worst = compare_images(tmp / 'serial', tmp / 'batch')
    result = {'size': list(size), 'spp': spp, 'rounds': reps, 'looks': 16, 'workers': 2, 'threads_per_worker': 1,
              'serial_s': summary(times['serial']), 'batch_s': summary(times['batch']),
              'throughput_ratio': ratio(times, 'serial', 'batch'), 'phases': phases,
              'max_relative_pixel_difference': worst, 'machine': machine_info()}
    log(f"  serial {result['serial_s']['median']:.2f} s, batch {result['batch_s']['median']:.2f} s, "
        f"throughput ratio {fmt_ratio(result['throughput_ratio'])}")
    log(f"  cluster start {phases['cluster_start_s']:.2f} s, per look {1e3 * phases['worker_seconds_per_look_s']:.1f} ms "
        f"in the worker, cluster overhead {phases['overhead_per_look_ms']:.1f} ms per look; images differ by "
        f"{worst:.2g} at most (relative)")
    return result


SCALING = """\
## How throughput scales with workers

Looks are independent: a worker needs only the scene files (read once per job)
and the output folder, and sends back a few hundred bytes per look; the
client sends each look's parameter values (a few numbers per fixture). So the
cluster adds no shared work that grows with the number of workers, and
throughput is, to first order, `workers / (t_render + t_write + t_overhead)`
once every worker has loaded the scene and compiled its kernels (a fixed cost
per worker, paid in parallel: `t_load + t_compile`). With `W` workers and `L`
looks the job takes about `t_start + t_load + t_compile + ceil(L / W) * (t_look
+ t_overhead)`: linear in `W` until one of these runs out:

- the output folder: every look writes one EXR (float32 RGB, at most 12
  bytes per pixel before ZIP: 2.8 MB at 640x360) and one PNG; a network
  share that takes 100 MB/s absorbs about 35 such looks a second across all
  workers;
- the scheduler: its overhead is of the order of a millisecond per task
  (the figure above), negligible against renders of a second or more;
- the tail: the last round of looks leaves workers idle when `L` is not a
  multiple of `W`; fades and sweeps of tens of frames keep it small;
- cores: a worker renders one look at a time with `--threads-per-worker`
  Dr.Jit threads; workers x threads should match the cores of each machine
  (more workers of fewer threads each scale better than one wide worker,
  because scene loading, tracing, the EXR write and Python are serial).
"""


def write_results(result, path):
    p, t = result['phases'], result['throughput_ratio']
    m = result['machine']
    lines = ['# Batch rendering: `quadspot batch` against serial `quadspot render`', '',
             f"Machine: {m.get('cpu')}, {m.get('cores')} cores, Mitsuba {m.get('mitsuba')}, Dr.Jit {m.get('drjit')}, "
             f"{m.get('date')}; load average at start {' '.join(m.get('loadavg_start', []))}.", '',
             f"16 looks of `scenes/stage.xml` at {result['size'][0]}x{result['size'][1]}, {result['spp']} spp; "
             f"{result['rounds']} interleaved rounds. Serial: 16 processes `quadspot render -D key=... -D fill=... "
             f"-D back=...` one after another (each uses every core). Batch: one `quadspot batch` with an embedded "
             f"LocalCluster of 2 worker processes, 1 render thread each; times from the shell, start-up included.", '',
             '| | median | quartiles |', '|---|---|---|',
             f"| serial `quadspot render` x 16 | {result['serial_s']['median']:.2f} s | "
             f"{result['serial_s']['q1']:.2f}-{result['serial_s']['q3']:.2f} s |",
             f"| `quadspot batch`, 2 workers x 1 thread | {result['batch_s']['median']:.2f} s | "
             f"{result['batch_s']['q1']:.2f}-{result['batch_s']['q3']:.2f} s |",
             f"| throughput ratio (serial / batch) | {t['median']:.2f} | {t['q1']:.2f}-{t['q3']:.2f} |", '',
             'One batch run in process, by phase:', '',
             f"- cluster start (2 worker processes): {p['cluster_start_s']:.2f} s",
             f"- the whole job (scene load and check in a worker, 16 looks, contact sheet): {p['job_s']:.2f} s",
             f"- per look in a worker (apply, render, write EXR and PNG): {1e3 * p['worker_seconds_per_look_s']:.1f} ms",
             f"- cluster overhead per look ((wall of the looks x 2 workers - worker seconds) / 16): "
             f"{p['overhead_per_look_ms']:.1f} ms",
             f"- kernels new to a worker's process (kernel history): {p['kernels_new_first_looks']} in the first "
             f"look of each worker, {p['kernels_new_later_looks']} in the other 14 looks (the largest of those "
             f"{p['kernels_new_later_largest_ops']} operations: parameter-update kernels, traced once for each set "
             f"of emitters a look changes; the render kernel, {p['render_kernel_ops']} operations, is "
             f"{'the same for every look' if p['render_kernels_distinct'] == 1 else 'NOT the same for every look'})",
             f"- largest pixel difference between the two ways: {result['max_relative_pixel_difference']:.2g} "
             f"(relative to the image's maximum)", '', SCALING]
    Path(path).write_text('\n'.join(lines) + '\n')


if __name__ == '__main__':
    quick = '--quick' in sys.argv
    result = run(quick=quick)
    (HERE / 'results_batch.json').write_text(json.dumps(result, indent=1))
    write_results(result, HERE / 'RESULTS_batch.md')
    print(f'wrote {HERE / "RESULTS_batch.md"}')
