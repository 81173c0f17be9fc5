"""DMX frames to GDTF values: decoding the 72-beam theatre and a 3000-fixture plot.

    .venv/bin/python benchmarks/bench_dmx.py [--quick] [--modes] [--render]

Plots: ``scene_objects.mvr`` (72 fixtures, one dimmer each, one universe) and
a written plot of 3000 fixtures of the four test types of tests/dmx_files.py
(16-bit mover, RGBW wash, CMY/wheel spot, four-cell bar over two breaks),
packed universe after universe. Per frame (random DMX in every universe,
rounds interleaved with :func:`common.interleave`, median [quartiles]):

* ``decode``: :meth:`mi_quadspot.dmx.decode.Decoder.decode` (the flat arrays:
  DMX value, active function, physical value, channel set of every channel);
* ``program``: decode and :meth:`mi_quadspot.dmx.light.BeamProgram.evaluate`
  (every beam's dimmer, colour, aim, zoom, gobo, shutter, iris as arrays: what
  the render loop sets with one ``params.update()``);
* ``bound``: program and :meth:`mi_quadspot.dmx.light.StageBinding.values`
  (the arrays over the plot's StageBeams: power, angles, cutoff, colour,
  pan/tilt, gobo: what goes into the rig's parameters);
* ``views``: decode and :meth:`Frame.fixture` of every fixture (the
  ``{geometry: {attribute: Value}}`` dicts);
* ``listing``: decode, views and :func:`mi_quadspot.dmx.light.fixture_beams`
  of every fixture (the per-beam listing with warnings).

Also the one-off :func:`read_patch` and :class:`Decoder` build, and with
``--modes`` :func:`read_gdtf` of one mode against all modes of a 165-mode
GDTF. With ``--render`` (Mitsuba, llvm_ad_rgb): ``applied``, a DMX frame to
``params.update()`` done (:meth:`mi_quadspot.dmx.render.DMXStage.apply` on
the loaded rig: decode, program, binding, intensities with the flux kept,
pan/tilt frames, one update) for both plots, and the frames per second of a
recorded theatre show rendered by ``quadspot batch`` (one embedded worker)
against separate ``quadspot mvr --dmx --at`` processes (one run each).
Writes benchmarks/RESULTS_dmx.md.
"""

import argparse
import platform
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / 'tests'))

from common import fmt_ratio, interleave, summary  # noqa: E402
from references import STAGE_DIR  # noqa: E402  the shared files next to the clone or the worktrees

THEATRE = STAGE_DIR / 'scene_objects.mvr'

#: Footprints of the test types (channels per break).
TYPES = [('Test@Mover.gdtf', {0: 6}), ('Test@Wash.gdtf', {0: 7}), ('Test@Spot.gdtf', {0: 12}),
         ('Test@Bar.gdtf', {0: 1, 1: 16})]


def big_plot(path, count):
    """An MVR of ``count`` fixtures cycling the test types, each break packed into the next free address."""
    import dmx_files
    fixtures, universe, address = [], 1, 1
    for i in range(count):
        spec, footprint = TYPES[i % len(TYPES)]
        addresses = []
        for brk, size in footprint.items():
            if address + size - 1 > 512:
                universe, address = universe + 1, 1
            addresses.append((brk, f'{universe}.{address}'))
            address += size
        fixtures.append((f'F{i}', f'00000000-0000-0000-0000-{i:012d}', spec, addresses))
    path, _ = dmx_files.write_plot(path, fixtures)
    return path, universe


def frame_cases(name, p, rng, numpy, plot_path):
    from mi_quadspot.dmx import decode, light
    from mi_quadspot.stage import read_mvr
    decoder = decode.Decoder(p)
    universes = decoder.universes

    def data():
        return {u: rng.integers(0, 256, 512, dtype=numpy.uint8) for u in universes}

    def case_decode():
        d = data()
        t0 = time.perf_counter()
        decoder.decode(d)
        return time.perf_counter() - t0

    def case_views():
        d = data()
        t0 = time.perf_counter()
        frame = decoder.decode(d)
        for i in range(len(p.fixtures)):
            frame.fixture(i)
        return time.perf_counter() - t0

    program = light.BeamProgram(decoder)

    def case_program():
        d = data()
        t0 = time.perf_counter()
        program.evaluate(decoder.decode(d))
        return time.perf_counter() - t0

    binding = light.StageBinding(program, read_mvr(plot_path, load_geometry=False).beams)

    def case_bound():
        d = data()
        t0 = time.perf_counter()
        binding.values(program.evaluate(decoder.decode(d)))
        return time.perf_counter() - t0

    def case_beams():
        d = data()
        t0 = time.perf_counter()
        frame = decoder.decode(d)
        for i, f in enumerate(p.fixtures):
            light.fixture_beams(f, frame.fixture(i))
        return time.perf_counter() - t0

    return {f'{name} decode': case_decode, f'{name} program': case_program, f'{name} bound': case_bound,
            f'{name} views': case_views,
            f'{name} listing': case_beams}


def run(quick=False, log=print):
    import numpy
    from mi_quadspot.dmx import decode, patch
    rng = numpy.random.default_rng(1)
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        count = 300 if quick else 3000
        t0 = time.perf_counter()
        plot, last = big_plot(Path(folder) / 'big.mvr', count)
        results['write_s'] = time.perf_counter() - t0
        t0 = time.perf_counter()
        big = patch.read_patch(plot)
        results['read_patch_big_s'] = time.perf_counter() - t0
        t0 = time.perf_counter()
        decode.Decoder(big)
        results['decoder_big_s'] = time.perf_counter() - t0
        theatre = patch.read_patch(THEATRE)
        cases = frame_cases('theatre', theatre, rng, numpy, THEATRE)
        cases.update(frame_cases('big', big, rng, numpy, plot))
        times = interleave(cases, reps=5 if quick else 25, warmup=1)
    results['fixtures'] = {'theatre': len(theatre.fixtures), 'big': len(big.fixtures)}
    results['channels'] = {'theatre': sum(len(f.channels) for f in theatre.fixtures),
                           'big': sum(len(f.channels) for f in big.fixtures)}
    results['beams'] = {'theatre': sum(len(f.beams) for f in theatre.fixtures),
                        'big': sum(len(f.beams) for f in big.fixtures)}
    results['universes'] = {'theatre': len(theatre.universes), 'big': len(big.universes)}
    results['times'] = {k: summary(v) for k, v in times.items()}
    results['ratio_big_theatre_decode'] = fmt_ratio(
        summary([b / a for a, b in zip(times['theatre decode'], times['big decode'])]))
    results['ratio_listing_program_big'] = fmt_ratio(
        summary([b / a for a, b in zip(times['big program'], times['big listing'])]))
    for k, s in results['times'].items():
        log(f"{k:16s} {s['median'] * 1e3:8.3f} ms [{s['q1'] * 1e3:.3f}-{s['q3'] * 1e3:.3f}]")
    log(f"read_patch {results['fixtures']['big']} fixtures: {results['read_patch_big_s']:.2f} s, "
        f"Decoder: {results['decoder_big_s']:.3f} s; big/theatre decode ratio "
        f"{results['ratio_big_theatre_decode']}; big listing/program {results['ratio_listing_program_big']}")
    return results


def many_mode_gdtf(count=165):
    """GDTF archive bytes: the iSpiiderX with its ten DMX modes copied to ``count`` (a real
    pixel bar's GDTF has 165); mode ``'Mode 4 - Full RGBW'`` is one of the originals."""
    import copy
    import io
    import xml.etree.ElementTree as ET
    import zipfile
    root = ET.parse(STAGE_DIR / 'robe_ispiiderx_description.xml').getroot()
    modes = root.find('FixtureType/DMXModes')
    original = list(modes)
    while len(modes) < count:
        mode = copy.deepcopy(original[len(modes) % len(original)])
        mode.set('Name', f'Copy {len(modes)}')
        modes.append(mode)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w') as z:
        z.writestr('description.xml', ET.tostring(root))
    return buffer.getvalue()


def bench_modes(log=print, count=165):
    """read_gdtf of one mode against all of a GDTF with ``count`` modes (the iSpiiderX's ten, copied)."""
    from mi_quadspot.dmx import patch
    data = many_mode_gdtf(count)
    out = {}
    for key, wanted in (('one', ['Mode 4 - Full RGBW']), ('all', None)):
        t0 = time.perf_counter()
        patch.read_gdtf(data, wanted)
        out[key] = time.perf_counter() - t0
    log(f"{count} modes: one mode {out['one']:.2f} s, all {out['all']:.2f} s, ratio {out['all'] / out['one']:.1f}")
    return out | {'count': count}


def bench_render(quick=False, log=print):
    """DMX frame to params.update() done (theatre and big), and a recorded show by batch against separate calls."""
    import json
    import subprocess
    import numpy
    import drjit as dr
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.scene import set_variant
    from mi_quadspot.stage import read_mvr
    set_variant('llvm_ad_rgb')
    rng = numpy.random.default_rng(2)
    out = {'load': [os.getloadavg()[0]]}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        big_path, _ = big_plot(folder / 'big.mvr', 300 if quick else 3000)
        stages = {}
        for name, path in (('theatre', THEATRE), ('big', big_path)):
            t0 = time.perf_counter()
            plot = read_mvr(path, load_geometry=name == 'theatre')
            stage = DMXStage.load(plot, resolution=(64, 48), spp=1)  # with the gobo wheel (big: 750 spots)
            out[f'bind_{name}_s'] = time.perf_counter() - t0
            stages[name] = stage

        def case(stage, part):
            universes = stage.decoder.universes

            def run():
                # Random dimmers, colours, zoom, pan/tilt: every kind of value changes each frame.
                state = {u: rng.integers(0, 256, 512, dtype=numpy.uint8) for u in universes}
                t0 = time.perf_counter()
                stage.set(state)  # decode, program, binding, intensities, frames, the keys written
                t1 = time.perf_counter()
                stage.params.update()
                dr.sync_thread()
                t2 = time.perf_counter()
                return {'set': t1 - t0, 'update': t2 - t1, 'applied': t2 - t0}[part]
            return run
        def dimmers(stage):
            import mitsuba as mi
            full = numpy.asarray(stage.rig_values(stage.values({u: numpy.full(512, 255, numpy.uint8)
                                                                 for u in stage.decoder.universes}))['rig.intensity'])

            def run():
                # Only the intensities (a dimmer and colour frame, no pan/tilt/zoom/iris): the rig's
                # intensity-only update (weights, tree energies, cells' distributions; no cone moved).
                stage.params['rig.intensity'] = mi.Color3f(full * rng.random(full.shape[1], dtype=numpy.float32))
                t0 = time.perf_counter()
                stage.params.update()
                dr.sync_thread()
                return time.perf_counter() - t0
            return run
        # Each plot's cases interleaved among themselves (a big frame's buffers and grid build next
        # to a theatre frame made the theatre's update 2-4x slower than alone, on this shared machine).
        times = {}
        for k, v in stages.items():
            cases = {f'{k} {part}': case(v, part) for part in ('set', 'update', 'applied')}
            cases[f'{k} update, intensities only'] = dimmers(v)
            times.update(interleave(cases, reps=5 if quick else 15, warmup=2))
        out['times'] = {k: summary(v) for k, v in times.items()}
        for k, v in out['times'].items():
            log(f"{k:16s} {v['median'] * 1e3:8.3f} ms [{v['q1'] * 1e3:.3f}-{v['q3'] * 1e3:.3f}]")
        # A recorded theatre show: every dimmer a sine of its own phase, 44 states a second.
        duration, fps = (0.4, 10) if quick else (2.0, 10)
        universes = stages['theatre'].decoder.universes
        lines = ['# quadspot-dmx 1']
        for k in range(int(duration * 44) + 1):
            t = k / 44
            for u in universes:
                values = (127.5 + 127.5 * numpy.sin(2 * numpy.pi * (t / duration + numpy.arange(512) / 72)))
                lines.append(f'{t:.6f} {u} {bytes(values.astype(numpy.uint8)).hex()}')
        show = folder / 'show.dmx'
        show.write_text('\n'.join(lines) + '\n')
        resolution, spp = (160, 120), 4
        job = folder / 'show.json'
        job.write_text(json.dumps({'scene': str(THEATRE), 'dmx': str(show), 'fps': fps, 'from': 0,
                                   'to': duration, 'spp': spp, 'resolution': list(resolution)}))
        command = [sys.executable, '-m', 'mi_quadspot']
        t0 = time.perf_counter()
        subprocess.run(command + ['batch', str(job), '-o', str(folder / 'out'), '--workers', '1', '-q'], check=True)
        batch_s = time.perf_counter() - t0
        frames = len(json.loads((folder / 'out' / 'manifest.json').read_text())['looks'])
        separate = 2 if quick else 3
        t0 = time.perf_counter()
        for k in range(separate):
            subprocess.run(command + ['mvr', str(THEATRE), '--dmx', str(show), '--at', f'{k / fps:g}', '-o',
                                      str(folder / f'sep{k}.exr'), '--spp', str(spp), '--resolution',
                                      f'{resolution[0]}x{resolution[1]}', '-q'], check=True)
        separate_s = time.perf_counter() - t0
        out['show'] = {'frames': frames, 'batch_s': batch_s, 'batch_fps': frames / batch_s,
                       'separate': separate, 'separate_s': separate_s, 'separate_fps': separate / separate_s,
                       'resolution': resolution, 'spp': spp, 'fps': fps, 'duration': duration,
                       'mp4': (folder / 'out' / 'show.mp4').is_file()}
        s = out['show']
        log(f"show: batch {s['frames']} frames in {s['batch_s']:.1f} s ({s['batch_fps']:.2f} fps), separate "
            f"{s['separate']} calls in {s['separate_s']:.1f} s ({s['separate_fps']:.2f} fps): "
            f"{s['batch_fps'] / s['separate_fps']:.1f}x")
    out['beams'] = {k: v.n for k, v in stages.items()}
    out['load'].append(os.getloadavg()[0])
    return out


def write_report(results, path):
    t = results['times']
    rows = '\n'.join(f"| {k} | {s['median'] * 1e3:.3f} | {s['q1'] * 1e3:.3f}-{s['q3'] * 1e3:.3f} | "
                     f"{s['min'] * 1e3:.3f}-{s['max'] * 1e3:.3f} |" for k, s in t.items())
    text = f"""# DMX decoding (benchmarks/bench_dmx.py)

Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}.
Plots: theatre = scene_objects.mvr ({results['fixtures']['theatre']} fixtures,
{results['channels']['theatre']} channels, {results['beams']['theatre']} beams,
{results['universes']['theatre']} universe); big = {results['fixtures']['big']} fixtures of the four test
types ({results['channels']['big']} channels, {results['beams']['big']} beams,
{results['universes']['big']} universes). Random DMX per round, rounds interleaved, {t['big decode']['n']}
rounds.

| per frame | median ms | quartiles | range |
|---|---|---|---|
{rows}

Big / theatre decode time: {results['ratio_big_theatre_decode']}; big listing / program:
{results['ratio_listing_program_big']} (median [quartiles] of per-round ratios).
One-off: read_patch of the big plot {results['read_patch_big_s']:.2f} s, Decoder build
{results['decoder_big_s']:.3f} s.
"""
    if 'modes' in results:
        m = results['modes']
        text += f"""
A GDTF of {m['count']} modes (the iSpiiderX's ten copied, 13.7 MB of XML), read once each (`--modes`):
the one mode a plot uses {m['one']:.2f} s, all modes {m['all']:.2f} s ({m['all'] / m['one']:.1f} times).
"""
    if 'render' in results:
        r = results['render']
        rows = '\n'.join(f"| {k} | {v['median'] * 1e3:.3f} | {v['q1'] * 1e3:.3f}-{v['q3'] * 1e3:.3f} | "
                         f"{v['min'] * 1e3:.3f}-{v['max'] * 1e3:.3f} |" for k, v in r['times'].items())
        s, t2 = r['show'], r['times']
        text += f"""
## DMX frame to `params.update()` done (`--render`, llvm_ad_rgb, the beams in one quadrig)

`DMXStage.apply` of a random DMX state in every universe (each plot's cases interleaved among
themselves; the machine's load below): `set` (decode, program, binding, intensities with the flux
kept, pan/tilt frames, the rig's traverse keys written: intensity, angles, to_world, and in the big
plot, whose 750 spots have gobo wheels, their random gobo slots and turns), `update` (the rig's
`params.update()`, `dr.sync_thread()`: the emitter's validation, light tree and grid) and `applied`
(both, timed on its own); theatre {r['beams']['theatre']} beams, big {r['beams']['big']} beams; goals 5 ms
and 50 ms for the whole. Binding once (`DMXStage.load`: read, gobo atlas, load, bind): theatre
{r['bind_theatre_s']:.1f} s, big {r['bind_big_s']:.1f} s.

| per frame | median ms | quartiles | range |
|---|---|---|---|
{rows}

A recorded theatre show ({s['duration']:g} s, every dimmer moving) at {s['fps']} fps,
{s['resolution'][0]}x{s['resolution'][1]}, {s['spp']} spp: `quadspot batch` (one embedded worker, the scene loaded once, one update per frame)
{s['frames']} frames in {s['batch_s']:.1f} s = {s['batch_fps']:.2f} frames/s (mp4 written: {s['mp4']}); separate
`quadspot mvr --dmx --at` processes {s['separate']} frames in {s['separate_s']:.1f} s = {s['separate_fps']:.2f}
frames/s; batch / separate: {s['batch_fps'] / s['separate_fps']:.1f} (one run each, start-up included).

Against the goals (5 ms theatre, 50 ms big): the DMX side (`set`) takes {t2['theatre set']['median'] * 1e3:.1f} ms and
{t2['big set']['median'] * 1e3:.1f} ms; the rig's `params.update()` {t2['theatre update']['median'] * 1e3:.1f} ms and
{t2['big update']['median'] * 1e3:.1f} ms; the whole frame (`applied`) {t2['theatre applied']['median'] * 1e3:.1f} ms and
{t2['big applied']['median'] * 1e3:.1f} ms. The update checks and rebuilds only what changed (QuadRig.parameters_changed):
the theatre's frames change dimmers only (weights, light tree energies, cells' distributions, in NumPy); the big plot's
random frames also pan, tilt, zoom and iris 1500 of its beams, whose cones then update the light grid (LightGrid.update:
the moved fixtures' cone-vs-cell pairs and cell weights computed anew, kernels from the cache, the others' kept and
merged: the lists of a fresh build). Machine load (1-minute average) at the start and end of `--render`:
{r['load'][0]:.1f} and {r['load'][1]:.1f}. `update, intensities only`: the rig's intensities alone set at random (a
dimmer and colour frame) and updated: {t2['theatre update, intensities only']['median'] * 1e3:.1f} ms and
{t2['big update, intensities only']['median'] * 1e3:.1f} ms.
"""
    Path(path).write_text(text)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true')
    parser.add_argument('--modes', action='store_true', help='also time a 165-mode GDTF (about a minute)')
    parser.add_argument('--render', action='store_true',
                        help='also DMX to params.update() and a recorded show by batch against separate calls')
    args = parser.parse_args()
    results = run(args.quick)
    if args.modes:
        results['modes'] = bench_modes()
    if args.render:
        results['render'] = bench_render(args.quick)
    if not args.quick:
        write_report(results, HERE / 'RESULTS_dmx.md')


if __name__ == '__main__':
    main()
