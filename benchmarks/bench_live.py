"""``quadspot live`` on the 72-beam theatre: DMX packet to first frame, frames/s, samples/s against ``quadspot render``.

    .venv/bin/python benchmarks/bench_live.py [--quick] [--resolution 480x270] [--haze 0.05]

Plot: ``scene_objects.mvr`` (72 fixtures, one dimmer each, one universe),
loaded as ``quadspot live`` loads it (``load_stage``, the beams in one
``quadrig``, llvm_ad_rgb), at 480x270, 1 spp per pass, without haze and with
``--haze`` (sigma_t 0.05/m, ``quadvolpath``). Per configuration:

* ``latency``: a random universe 1 sent as one sACN packet over 127.0.0.1 to
  a running :class:`mi_quadspot.live.sources.NetworkSource` and
  :class:`mi_quadspot.live.Progressive` thread (what ``quadspot live --sacn 1``
  runs), timed from just before ``sendto`` to the publication of the first
  frame rendered after the state was applied (its ``dmx_frames`` counts it).
  The changes take the preview modes in turn (one renderer, its
  ``preview_sensor`` and ``use_preview`` set before each packet: the same
  machine state for all): the preview film 2x smaller each way (what
  ``quadspot live`` does), 4x, and none; with a preview, also the time to the
  first full-resolution frame after it.
  The packets come at random phases of the pass in flight (a random pause
  before each), so the figure includes the wait for that pass to end. Also
  the renderer's own ``latency_ms`` (from the packet's arrival in the inbox),
  and ``page``: to a WebSocket client of the running
  :class:`mi_quadspot.live.LiveServer` receiving the pushed state of that
  frame and reading its ``/frame.png`` (what the page does).
* ``frames/s``, ``samples/s``: rounds of ``PASSES`` steps of the progressive
  state machine (take, render one pass with a new seed, accumulate, publish,
  read the kernel history) against, interleaved, ``quadspot render``'s own
  loop (:func:`mi_quadspot.scene.render_passes` of ``PASSES`` spp in
  ``PASSES`` passes) on the same scene: the ratio per round, median
  [quartiles]; goal within 10%.
* ``recompiles``: the renderer's count of JIT kernels the in-memory cache did
  not hold, after its first frame, over all the DMX changes above (goal 0).

The machine is shared (2 cores, other sessions' tests running): the load
average and the busy processes are written with the figures. ``cuda_ad_rgb``
is not measured (no GPU here). Writes benchmarks/RESULTS_live.md.
"""

import argparse
import asyncio
import json
import random
import socket
import sys
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / 'tests'))

from common import fmt_ratio, interleave, machine_info, other_processes, summary  # noqa: E402
from references import STAGE_DIR  # noqa: E402

THEATRE = STAGE_DIR / 'scene_objects.mvr'

#: Passes per timed round of frames/s.
PASSES = 4

#: The preview modes compared: name, the preview film's scale (None: no preview).
MODES = (('preview 2x (1/4 of the pixels)', 2), ('preview 4x (1/16)', 4), ('no preview', None))


def load(resolution, haze):
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.scene import set_variant
    from mi_quadspot.stage import load_stage, read_mvr
    set_variant('llvm_ad_rgb')
    plot = read_mvr(THEATRE)
    scene = load_stage(plot, resolution=resolution, spp=1, haze=haze)
    return scene, DMXStage(plot, scene)


def latencies(scene, stage, changes, rng):
    """Per change of ``changes`` random universes per mode of :data:`MODES`, the modes in turn:
    ``{mode: {'frame': packet-to-frame seconds, 'own': the renderer's own latency (ms), 'page':
    packet-to-page seconds (the WebSocket push of the first frame showing it, and that frame's /frame.png
    read by the client), 'full': packet to the first full-resolution frame}}``; and the renderer (its
    recompiles, warm-up compiles)."""
    return asyncio.run(_latencies(scene, stage, changes, rng))


async def _latencies(scene, stage, changes, rng):
    import aiohttp
    import dmx_files
    from mi_quadspot.live import Inbox, LiveServer, NetworkSource, Progressive
    from mi_quadspot.live.progressive import preview_sensor
    inbox = Inbox()
    live = Progressive(scene, stage, inbox, spp=1, max_spp=1 << 20)
    sensors = {name: None if scale is None else preview_sensor(scene.sensors()[0], scale) for name, scale in MODES}
    published = []
    arrived = threading.Condition()

    def listener(frame):
        with arrived:
            published.append((time.monotonic(), frame.dmx_frames, frame.latency_ms, frame.preview))
    live.listeners.append(listener)
    source = NetworkSource('sacn', [1], inbox, port=0).start()
    server = LiveServer(live, source)
    port = await server.start('127.0.0.1', 0)
    live.start()
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    figures = {name: {'frame': [], 'own': [], 'page': [], 'full': []} for name, _ in MODES}
    try:
        async with aiohttp.ClientSession() as session, session.ws_connect(f'http://127.0.0.1:{port}/ws') as ws:
            async def pushed(check, seconds=600):
                while True:
                    state = json.loads((await ws.receive(timeout=seconds)).data)
                    if check(state):
                        return state
            await pushed(lambda s: s.get('frame', 0) > 0)   # the first frame (compiles, or the disk cache)
            for k in range(len(MODES) * changes):
                name = MODES[k % len(MODES)][0]
                mode = figures[name]
                live.preview_sensor, live.use_preview = sensors[name], sensors[name] is not None
                await asyncio.sleep(rng.uniform(0.05, 0.6))   # a random phase of the pass in flight
                applied = live.frame.dmx_frames
                data = [rng.randrange(256) for _ in range(512)]
                t0 = time.monotonic()
                out.sendto(dmx_files.sacn_bytes(1, data, sequence=k % 255 + 1), ('127.0.0.1', source.port))
                state = await pushed(lambda s: s.get('dmx_frames', 0) > applied, 60)
                async with session.get(f'http://127.0.0.1:{port}/frame.png?frame={state["frame"]}') as r:
                    await r.read()
                mode['page'].append(time.monotonic() - t0)
                while True:
                    with arrived:
                        shown = [p for p in published if p[0] >= t0 and p[1] > applied]
                        full = [p for p in shown if not p[3]]
                    if full:
                        break
                    await asyncio.sleep(0.01)
                mode['frame'].append(shown[0][0] - t0)
                mode['own'].append(shown[0][2])
                mode['full'].append(full[0][0] - t0)
    finally:
        out.close()
        await server.close()
        live.stop()
        source.close()
    return figures, live


def throughput(scene, stage, rounds):
    """Interleaved rounds: PASSES progressive steps against quadspot render's loop of PASSES passes."""
    import numpy as np
    from mi_quadspot.live import Inbox, Progressive
    from mi_quadspot.scene import render_passes
    live = Progressive(scene, stage, Inbox({1: bytes(np.full(512, 255, dtype=np.uint8))}), spp=1,
                       max_spp=1 << 20)
    live.step()

    def progressive():
        t0 = time.perf_counter()
        for _ in range(PASSES):
            live.step()
        return time.perf_counter() - t0

    def render():
        t0 = time.perf_counter()
        render_passes(scene, PASSES, PASSES)
        return time.perf_counter() - t0
    return interleave({'live': progressive, 'render': render}, rounds), live


def run_config(name, resolution, haze, changes, rounds, rng):
    t0 = time.perf_counter()
    scene, stage = load(resolution, haze)
    load_s = time.perf_counter() - t0
    figures, live = latencies(scene, stage, changes, rng)
    times, steady = throughput(scene, stage, rounds)
    pixels = resolution[0] * resolution[1]
    per_round = {k: [PASSES / t for t in v] for k, v in times.items()}
    latency = {mode: {k: summary(v) for k, v in f.items()} for mode, f in figures.items()}
    return {'name': name, 'haze': haze, 'load_s': load_s, 'latency': latency, 'changes': changes,
            'fps': {k: summary(v) for k, v in per_round.items()},
            'samples_per_s': {k: summary([f * pixels for f in v]) for k, v in per_round.items()},
            'ratio_live_render': summary([a / b for a, b in zip(times['render'], times['live'])]),
            'recompiles': live.recompiles + steady.recompiles, 'new_kernels': live.new_kernels + steady.new_kernels,
            'warmup_compiles': live.warmup_compiles,
            'frames': live.frames}


def fmt_s(s, scale=1e3, digits=0):
    return f"{s['median'] * scale:.{digits}f} [{s['q1'] * scale:.{digits}f}-{s['q3'] * scale:.{digits}f}]"


def write_report(results, path):
    m = results['machine']
    rows, speed = [], []
    for r in results['configs']:
        for mode, f in r['latency'].items():
            rows.append(f"| {r['name']} | {mode} | {fmt_s(f['frame'])} | {fmt_s(f['own'], 1)} | "
                        f"{fmt_s(f['page'])} | {fmt_s(f['full'])} |")
        speed.append(f"| {r['name']} | {fmt_s(r['fps']['live'], 1, 2)} | {fmt_s(r['fps']['render'], 1, 2)} | "
                     f"{r['samples_per_s']['live']['median'] / 1e3:.0f} k | {fmt_ratio(r['ratio_live_render'], 3)} | "
                     f"{r['recompiles']} ({r['new_kernels']}) | {r['warmup_compiles']} |")
    w, h = results['resolution']
    text = f"""# quadspot live (benchmarks/bench_live.py)

Plot: the 72-beam theatre (scene_objects.mvr, one quadrig), {w}x{h}, 1 spp per pass, llvm_ad_rgb,
{len(MODES) * results['changes']} DMX changes per configuration (a random universe 1, one sACN packet over 127.0.0.1, at a random
phase of the pass in flight, a WebSocket client connected as the page is), the preview modes in turn
({results['changes']} each: the preview film 2x smaller each way as `quadspot live` renders it, 4x,
none), and {results['rounds']} interleaved rounds of {PASSES} passes.
Machine: {m['cpu']}, {m['cores']} cores, Dr.Jit {m['drjit']} ({m['threads']} threads), Mitsuba {m['mitsuba']},
{m['date']}. **Shared machine**: load average {' '.join(m['loadavg_start'])} at the start; other busy
processes then: {results['busy'] or 'none above 5% of a core'}.

| configuration | first frame | packet -> first frame ms | inbox -> frame ms | packet -> page ms | packet -> first full-resolution frame ms |
|---|---|---|---|---|---|
{chr(10).join(rows)}

| configuration | live frames/s | render frames/s | live samples/s | render / live time | recompiles (new kernels) after warm-up | warm-up new kernels |
|---|---|---|---|---|---|---|
{chr(10).join(speed)}

Median [quartiles]. "packet -> first frame": from just before the sACN packet's ``sendto`` to the
publication of the first frame rendered after its state was applied (``DMXStage.apply``: one
``params.update()``); it includes the wait for the pass in flight. With the preview that frame is
the preview (one pass on the smaller film, upscaled); "first full-resolution frame" is the pass after
it (without the preview, the same frame as the first). "packet -> page": to the page's
WebSocket receiving that frame's state (pushes at most 25 a second) and its ``/frame.png`` read (what
the page does next). "render / live time": per round,
``quadspot render``'s loop (``render_passes``) time over the progressive steps' time for the same
passes (1.00: the same speed; the goal is within 10%, 0.91 or more). "recompiles": JIT kernels whose
cache missed after the first frame (LLVM compiled them); "new kernels": those and the kernels loaded
from Dr.Jit's on-disk cache (traced anew: a machine without that cache compiles them).

Goals (issue 20): under 150 ms from packet to frame without haze on 2 cores; samples/s within 10%
of ``quadspot render``; 0 recompiles after warm-up. `cuda_ad_rgb`: unmeasured (no GPU on this
machine).

Shorter passes, not done (measured once by hand, 2026-12-18 17:40 UTC, load average 4.2, not by this
benchmark): the film's crop window is a traverse key in Mitsuba 3.9.1 (``film.crop_size``,
``film.crop_offset``; ``params.update()`` then ``mi.render`` renders that band alone, one kernel per
band, 0 compiled after its warm-up), but every ``mi.render`` costs about 50 ms of its own here
(tracing the integrator and the Python rig; a 1/16-pixel pass takes 64 ms, a 1/4-pixel one 124 ms, a
full one 350 ms), so a pass in two bands took 387 ms against 339 ms whole (14% fewer samples/s, over
the 10% goal), and the reconstruction filter's splats across a band's edge are lost. ``dr.freeze``
(which would skip the tracing) refuses ``mi.render`` of this scene ("a virtual function call
involving variable ... no such object instance was found in the function's inputs", also with the
scene's emitters, shapes, BSDFs, sensor and integrator as ``state_fn``).
"""
    path.write_text(text)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='5 changes, 3 rounds, no haze')
    parser.add_argument('--resolution', default='480x270')
    parser.add_argument('--haze', type=float, default=0.05)
    parser.add_argument('--changes', type=int, default=10, help='DMX changes per preview mode and configuration')
    parser.add_argument('--rounds', type=int, default=9)
    args = parser.parse_args()
    resolution = tuple(int(x) for x in args.resolution.lower().split('x'))
    changes, rounds = (5, 3) if args.quick else (args.changes, args.rounds)
    rng = random.Random(20)
    configs = [('no haze', None)] + ([] if args.quick else [(f'haze {args.haze:g}/m', args.haze)])
    results = {'resolution': resolution, 'changes': changes, 'rounds': rounds, 'configs': []}
    import mitsuba as mi
    mi.set_variant('llvm_ad_rgb')
    results['machine'] = machine_info()
    results['busy'] = ', '.join(f'{c} ({p}%)' for c, p in other_processes(1.0))
    for name, haze in configs:
        r = run_config(name, resolution, haze, changes, rounds, rng)
        results['configs'].append(r)
        print(json.dumps({k: r[k] for k in ('name', 'latency', 'ratio_live_render', 'recompiles')}), flush=True)
    write_report(results, HERE / 'RESULTS_live.md')
    print((HERE / 'RESULTS_live.md').read_text())


if __name__ == '__main__':
    main()
