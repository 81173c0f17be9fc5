"""Stage plots: loading scene_objects.mvr (72 fixtures, 100 glb models) and building its Mitsuba scene.

    .venv/bin/python benchmarks/bench_stage.py [--quick] [--plot PATH]

Times, per round (rounds interleaved with :func:`common.interleave`):

* ``read``: :func:`mi_quadspot.stage.mvr.read_mvr` with the models, of which
  ``geometry`` is the part spent reading meshes through trimesh (the reader's
  own clock around each model load);
* ``read_no_geometry``: the same without models (beams, focus, GDTF only);
* ``build``: :func:`mi_quadspot.stage.scene.load_stage` on the read plot
  (PLY writing and ``mi.load_dict`` of 72 quadspots and the meshes);
* ``build_rig_dict``: ``scene_dict`` alone (no Mitsuba load).

Reports medians [quartiles] in seconds and the share of geometry loading in
the whole (read + build), and writes benchmarks/RESULTS_stage.md.

``--modes``: the listing (``read_mvr`` without venue models, as ``quadspot mvr --list``) of a
150-fixture plot of one pixel bar whose GDTF has 165 DMX modes (the iSpiiderX's ten copied,
:func:`bench_dmx.many_mode_gdtf`), reading only the mode the plot uses (the reader's
``gdtf.keep_modes``) against reading all 165 (``keep_modes`` made a no-op), interleaved.
"""

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

sys.path.insert(0, str(HERE.parent / 'tests'))

from common import interleave, summary, fmt_ratio  # noqa: E402
from references import STAGE_DIR  # noqa: E402  the shared files next to the clone or the worktrees

DEFAULT_PLOT = STAGE_DIR / 'scene_objects.mvr'


def run(quick=False, log=print, plot_path=None):
    """Time the stage pipeline on ``plot_path`` (default ../shared/stage/scene_objects.mvr).

    Returns → dict of summaries (seconds) and the geometry share.
    """
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    import mi_quadspot  # noqa: F401  registers quadspot
    from mi_quadspot.stage import mvr, scene
    path = Path(plot_path or DEFAULT_PLOT)
    if not path.exists():
        log(f'skipped: {path} is absent')
        return {'skipped': str(path)}
    reps = 3 if quick else 9
    state = {'geometry': [], 'plot': None}

    def read():
        start = time.perf_counter()
        plot = mvr.read_mvr(path)
        seconds = time.perf_counter() - start
        state['geometry'].append(plot.geometry_seconds)
        state['plot'] = plot
        return seconds

    def read_no_geometry():
        start = time.perf_counter()
        mvr.read_mvr(path, load_geometry=False)
        return time.perf_counter() - start

    def build():
        plot = state['plot'] or mvr.read_mvr(path)
        start = time.perf_counter()
        scene.load_stage(plot, resolution=(320, 240), spp=4)
        return time.perf_counter() - start

    def build_dict():
        plot = state['plot'] or mvr.read_mvr(path)
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            scene.scene_dict(plot, folder, resolution=(320, 240), spp=4)
            return time.perf_counter() - start

    times = interleave({'read': read, 'read_no_geometry': read_no_geometry, 'build': build,
                        'build_dict': build_dict}, reps, warmup=1)
    geometry = state['geometry'][-reps:]
    totals = [r + b for r, b in zip(times['read'], times['build'])]
    result = {name: summary(values) for name, values in times.items()}
    result['geometry'] = summary(geometry)
    result['total'] = summary(totals)
    result['geometry_share'] = summary([g / t for g, t in zip(geometry, totals)])
    plot = state['plot']
    result['counts'] = {'beams': len(plot.beams), 'skipped': len(plot.skipped),
                        'objects': len(plot.objects), 'fixtures': plot.fixtures}
    result['reps'] = reps
    for name in ('read', 'read_no_geometry', 'geometry', 'build', 'build_dict', 'total'):
        log(f'{name:18s} {fmt_ratio(result[name], 3)} s')
    log(f"geometry share     {fmt_ratio(result['geometry_share'], 3)} of read + build")
    return result


def run_modes(quick=False, log=print, fixtures=150):
    """The listing of a ``fixtures``-fixture plot of one 165-mode GDTF: used modes against all."""
    import tempfile as tmp
    from unittest import mock
    import stage_files as sf
    from bench_dmx import many_mode_gdtf
    from mi_quadspot.stage import gdtf, mvr
    children = ''.join(sf.fixture_xml(f'Bar {i}', f'00000000-0000-0000-0000-{i:012d}', 'Bar',
                                      mode='Mode 4 - Full RGBW',
                                      matrix=f'{{1,0,0}}{{0,1,0}}{{0,0,1}}{{{500 * i},0,6000}}')
                       for i in range(fixtures))
    folder = tmp.mkdtemp(prefix='bench_stage_')
    path = sf.write_mvr(Path(folder) / 'bars.mvr', children, {'Bar.gdtf': many_mode_gdtf(165)})
    state = {}

    def used():
        start = time.perf_counter()
        state['plot'] = mvr.read_mvr(path, load_geometry='fixtures')
        return time.perf_counter() - start

    def every():
        with mock.patch.object(gdtf, 'keep_modes', lambda root, modes: root):
            start = time.perf_counter()
            mvr.read_mvr(path, load_geometry='fixtures')
            return time.perf_counter() - start

    reps = 1 if quick else 3
    times = interleave({'used_modes': used, 'all_modes': every}, reps, warmup=0)
    result = {k: summary(v) for k, v in times.items()}
    result['ratio'] = summary([a / u for a, u in zip(times['all_modes'], times['used_modes'])])
    result['beams'], result['fixtures'], result['reps'] = len(state['plot'].beams), fixtures, reps
    log(f"{fixtures} fixtures of a 165-mode GDTF ({result['beams']} beams): listing with the used mode "
        f"{fmt_ratio(result['used_modes'], 3)} s, all modes {fmt_ratio(result['all_modes'], 3)} s, "
        f"ratio {fmt_ratio(result['ratio'], 3)}")
    return result


def write_results(result, path):
    counts = result['counts']
    lines = ['# Stage plot benchmark', '',
             f'`benchmarks/bench_stage.py` on {platform.processor() or platform.machine()}, '
             f'Python {platform.python_version()}, {result["reps"]} interleaved rounds after one '
             f'warm-up; median [quartiles], seconds.', '',
             f'scene_objects.mvr: {counts["fixtures"]} fixtures, {counts["beams"]} beams, '
             f'{counts["objects"]} models loaded ({counts["skipped"]} skipped).', '',
             '| step | seconds |', '|---|---|']
    labels = {'read': 'read_mvr with models', 'geometry': 'of which mesh loading (trimesh)',
              'read_no_geometry': 'read_mvr without models', 'build': 'load_stage (PLY + mi.load_dict)',
              'build_dict': 'scene_dict only', 'total': 'read + build'}
    for key, label in labels.items():
        lines.append(f'| {label} | {fmt_ratio(result[key], 3)} |')
    lines += ['', f"Geometry loading is {fmt_ratio(result['geometry_share'], 3)} of read + build.", '']
    if 'modes' in result:
        m = result['modes']
        lines += [f"`--modes`: listing a plot of {m['fixtures']} fixtures of one pixel bar whose GDTF has "
                  f"165 DMX modes ({m['beams']} beams), {m['reps']} interleaved rounds: the used mode "
                  f"only {fmt_ratio(m['used_modes'], 3)} s, all modes {fmt_ratio(m['all_modes'], 3)} s "
                  f"(ratio {fmt_ratio(m['ratio'], 3)}).", '']
    Path(path).write_text('\n'.join(lines))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--plot', default=None)
    parser.add_argument('--modes', action='store_true', help='also the 150-fixture, 165-mode listing '
                                                             '(about three minutes)')
    parser.add_argument('--out', default=str(HERE / 'RESULTS_stage.md'))
    args = parser.parse_args(argv)
    result = run(args.quick, print, args.plot)
    if args.modes:
        result['modes'] = run_modes(args.quick, print)
    if 'skipped' not in result:
        write_results(result, args.out)
        print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
