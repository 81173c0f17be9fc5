"""``quadspot live``: a progressive view of a plot in the browser, following sACN, Art-Net or a replayed show."""

import argparse
import asyncio
import ipaddress
import signal
import sys
from pathlib import Path

from ..scene import DEFAULT_VARIANT, SceneError, check_render_size, load_scene, set_variant
from .common import CLIError, add_subcommand, parse_resolution
from .dmx import parse_universes
from .mvr import MAX_HAZE

__all__ = ['add_parser', 'run']

EPILOG = """\
examples:
  quadspot live ../shared/stage/scene_objects.mvr --sacn 1
      then open http://127.0.0.1:8765/ and bring up a cue on the console
  quadspot live plot.mvr --artnet 0-3 --bind 0.0.0.0 --port 8080
  quadspot live plot.mvr --replay show.dmx --loop --haze 0.05
  quadspot live plot.mvr
      then: curl -H 'Content-Type: application/json' -d '{"1": [255, 128]}' http://127.0.0.1:8765/dmx

Each pass renders --spp-per-pass samples per pixel with a new seed and adds
them to the mean; a DMX state that differs from the last restarts the mean
(through params.update(), no recompilation). With --preview (the default)
the first frame after a change is one pass on a film --preview-scale times
smaller each way (2: a quarter of the pixels, a third of the time on the
theatre), upscaled, shown sooner and not in the mean; the full passes
follow. After --max-spp samples per pixel the view waits for the next
change. HTTP: GET / (the page), /frame.png (?exposure=EV), /frame.exr,
/state.json, POST /dmx (a snapshot, as quadspot dmx values takes). The page,
the WebSocket and the DMX receiver bind to 127.0.0.1 unless --bind says
otherwise. Ctrl-C stops it.
"""


def add_parser(subparsers):
    p = add_subcommand(subparsers, 'live', run, EPILOG,
                       help='a progressive view in the browser, driven by sACN, Art-Net or a show',
                       description='A progressive, physically based view of an MVR plot (or a Mitsuba '
                                   'scene) served to a browser, restarted by every DMX change.')
    p.add_argument('scene', metavar='PLOT.mvr|SCENE.xml', help='the MVR plot (or a Mitsuba XML scene: no DMX)')
    source = p.add_mutually_exclusive_group()
    source.add_argument('--sacn', metavar='UNIVERSES', help='receive sACN universes, e.g. 1-4 (1-63999)')
    source.add_argument('--artnet', metavar='UNIVERSES', help='receive Art-Net Port-Addresses, e.g. 0-3 (0-32767)')
    source.add_argument('--replay', metavar='SHOW', help='play a recording (quadspot dmx record) or snapshot')
    p.add_argument('--loop', action='store_true', help='with --replay: from the start again at its end')
    p.add_argument('--bind', default='127.0.0.1',
                   help='address of the page and the DMX receiver (default 127.0.0.1: this machine only)')
    p.add_argument('--port', type=int, default=8765, help='HTTP port (default 8765; 0: a free one)')
    p.add_argument('--dmx-port', type=int, default=None, metavar='PORT',
                   help='UDP port of --sacn/--artnet (default 5568 sACN, 6454 Art-Net)')
    p.add_argument('--resolution', default='480x270', metavar='WxH', help='film size (default 480x270)')
    p.add_argument('--haze', type=float, metavar='SIGMA_T',
                   help='a homogeneous medium of this extinction (1/m), as quadspot mvr --haze')
    p.add_argument('--camera', default='auto', help="'auto' (front of house) or an MVR object's name")
    p.add_argument('--variant', default=DEFAULT_VARIANT, help=f'Mitsuba variant (default {DEFAULT_VARIANT})')
    p.add_argument('--spp-per-pass', type=int, default=1, metavar='N', help='samples per pixel of a pass (default 1)')
    p.add_argument('--max-spp', type=int, default=4096, metavar='N',
                   help='samples per pixel after which the view waits for a change (default 4096)')
    p.add_argument('--preview', action=argparse.BooleanOptionalAction, default=True,
                   help='the first frame after a DMX change rendered on a film --preview-scale times '
                        'smaller each way, upscaled, then the full passes (default on; --no-preview: full '
                        'passes only)')
    p.add_argument('--preview-scale', type=float, default=2.0, metavar='S',
                   help='the film\'s width and height over the preview\'s, above 1 and at most 16 (default 2: '
                        'a quarter of the pixels; 4: a sixteenth)')
    p.add_argument('--exposure', type=float, default=0.0, metavar='EV', help='the page\'s first exposure (stops)')
    p.add_argument('-q', '--quiet', action='store_true', help='print only the address')
    return p


def _check(args):
    """The options' errors before anything loads."""
    from ..live.progressive import check_preview_scale
    from ..live.server import check_exposure
    if args.loop and not args.replay:
        raise CLIError('--loop repeats a --replay show; give --replay SHOW')
    for option, port in (('--port', args.port), ('--dmx-port', args.dmx_port)):
        if port is not None and not 0 <= port <= 65535:
            raise CLIError(f'{option} {port}: must be 0-65535')
    try:
        ipaddress.IPv4Address(args.bind)
    except ValueError:
        raise CLIError(f'--bind {args.bind!r}: an IPv4 address (127.0.0.1, 0.0.0.0 or an interface\'s)') from None
    resolution = parse_resolution(args.resolution)
    if args.spp_per_pass < 1:
        raise CLIError(f'--spp-per-pass {args.spp_per_pass}: must be at least 1')
    if args.max_spp < args.spp_per_pass:
        raise CLIError(f'--max-spp {args.max_spp}: must be at least --spp-per-pass ({args.spp_per_pass})')
    if args.haze is not None and not 0 < args.haze <= MAX_HAZE:
        raise CLIError(f'--haze {args.haze}: sigma_t is an extinction per metre, from 0 (exclusive) to {MAX_HAZE:g}')
    try:
        check_exposure(args.exposure, '--exposure')
        check_preview_scale(args.preview_scale, '--preview-scale')
        check_render_size(*resolution, args.spp_per_pass, what='--resolution')
    except (ValueError, SceneError) as error:
        raise CLIError(str(error)) from None
    return resolution


def load(args, resolution):
    """``(scene, DMXStage or None)`` of the plot or XML scene."""
    path = Path(args.scene)
    if path.suffix.lower() != '.mvr':
        if args.sacn or args.artnet or args.replay:
            raise CLIError(f"'{path}' is a Mitsuba scene: it has no DMX patch; give the .mvr plot for "
                           f"--sacn, --artnet or --replay")
        if args.haze is not None or args.camera != 'auto':
            raise CLIError('--haze and --camera place an MVR plot\'s medium and camera; a Mitsuba scene has its own')
        try:
            return load_scene(path, args.variant, resolution=resolution), None
        except SceneError as error:
            raise CLIError(str(error)) from None
    from ..dmx import PatchError
    from ..dmx.render import DMXStage
    from ..stage.mvr import MVRError, read_mvr
    try:
        plot = read_mvr(path)
    except MVRError as error:
        raise CLIError(str(error)) from None
    set_variant(args.variant)
    try:
        stage = DMXStage.load(plot, camera=args.camera, resolution=resolution, spp=args.spp_per_pass,
                              haze=args.haze)
        return stage.scene, stage
    except (PatchError, ValueError) as error:  # a camera that is not there, a spectral variant
        raise CLIError(str(error)) from None


def source_of(args, inbox):
    """The started DMX source of ``--sacn``/``--artnet``/``--replay`` (None without one)."""
    from ..dmx import DMXInputError, read_dmx
    from ..live.sources import NetworkSource, ReplaySource
    if args.replay:
        try:
            return ReplaySource(read_dmx(args.replay), inbox, args.loop).start()
        except DMXInputError as error:
            raise CLIError(str(error)) from None
    if not (args.sacn or args.artnet):
        return None
    if args.sacn:
        protocol, universes = 'sacn', parse_universes(args.sacn, '--sacn', 1, 63999)
    else:
        protocol = 'artnet'
        universes = [u + 1 for u in parse_universes(args.artnet, '--artnet', 0, 32767)]
    try:
        return NetworkSource(protocol, universes, inbox, args.bind, args.dmx_port).start()
    except OSError as error:
        raise CLIError(str(error)) from None


def binding_note(bind):
    if ipaddress.IPv4Address(bind).is_loopback:
        return f'bound to {bind}: only this machine can open it; --bind 0.0.0.0 serves the network'
    return (f'bound to {bind}: reachable from the network, without a password; every page that can reach it '
            f'can send DMX with POST /dmx')


def run(args):
    resolution = _check(args)
    scene, stage = load(args, resolution)
    from ..live import Inbox, LiveServer, Progressive
    inbox = Inbox()
    try:
        renderer = Progressive(scene, stage, inbox, spp=args.spp_per_pass, max_spp=args.max_spp,
                               preview_scale=args.preview_scale if args.preview and stage is not None else None)
    except ValueError as error:  # a Mitsuba scene's sensor other than a perspective camera
        raise CLIError(f'--preview: {error}; give --no-preview') from None
    source = source_of(args, inbox)
    try:
        return asyncio.run(_serve(LiveServer(renderer, source, args.exposure, args.bind), args, source))
    finally:
        ended = renderer.stop()
        if source is not None:
            source.close()
        if not ended:
            print('quadspot live: warning: the render thread did not end within 30 s', file=sys.stderr)
        if not args.quiet:
            print(f'quadspot live: stopped after {renderer.frames} frames, {renderer.dmx_frames} DMX states',
                  file=sys.stderr)


async def _serve(server, args, source):
    """Bind, start the render thread and serve until SIGINT or SIGTERM; the listening socket and the
    WebSockets closed on the way out."""
    try:
        port = await server.start(args.bind, args.port)
    except OSError as error:
        raise CLIError(str(error)) from None
    server.renderer.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    signals = (signal.SIGINT, signal.SIGTERM)
    for s in signals:
        loop.add_signal_handler(s, stop.set)
    try:
        print(f'quadspot live: http://{args.bind}:{port}/ ({binding_note(args.bind)})', flush=True)
        if source is not None and not args.quiet:
            print(f'quadspot live: DMX: {source.describe()}', flush=True)
        await stop.wait()
    finally:
        for s in signals:
            loop.remove_signal_handler(s)
        await server.close()
    return 0
