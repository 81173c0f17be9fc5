"""The HTTP side of ``quadspot live``: the page, its WebSocket push and the interface for tools (aiohttp).

==================  ===========================================================
``GET /``           the page (``static/index.html``); ``GET /static/NAME`` its
                    other files. Only the files of the package's ``static``
                    folder, read once at the start and looked up by name: no
                    URL reaches any other file
``GET /frame.png``  the latest image, 8-bit sRGB at an exposure of ``EV``
                    stops (``?exposure=EV``, -20 to 20; default: the page's,
                    set over the WebSocket, or ``--exposure``)
``GET /frame.exr``  the latest image, linear float RGB (:func:`mi_quadspot.exr.write_exr`,
                    with ``quadspot:frame``, ``spp``, ``dmx_frames``)
``GET /state.json`` :meth:`LiveServer.state`
``POST /dmx``       a DMX snapshot, ``{"1": [0, 255, ...]}`` as a snapshot file
                    (:func:`mi_quadspot.dmx.inputs.parse_snapshot`; its error
                    is a 400), ``Content-Type: application/json`` (415
                    otherwise: a page of another site cannot post it without
                    a preflight, which is not answered), at most
                    :data:`MAX_BODY` bytes (413)
``GET /ws``         the WebSocket: :meth:`LiveServer.state` pushed after each
                    new frame (at most :data:`PUSH_HZ` a second, always the
                    latest); the page sends ``{"exposure": EV}``
==================  ===========================================================

A malformed request is a 4xx with a JSON ``{"error": ...}``; an unexpected
error in a handler a 500, never the end of the server. Bound to a loopback
address, requests must name it (or ``localhost``) in their Host header (403
otherwise: a DNS-rebinding page cannot read the view); a ``POST`` or a
WebSocket whose Origin header names another site is a 403 (WebSockets have
no CORS: another site's page could otherwise open ``/ws``). The render thread
wakes the event loop through one pending callback at most; images are
encoded in one worker thread, once per frame and exposure.
"""

import asyncio
import ipaddress
import json
import math
import os
import tempfile
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import urlsplit

from .. import exr

__all__ = ['LiveServer', 'STATIC', 'MAX_BODY', 'PUSH_HZ', 'MAX_CLIENTS', 'EXPOSURE_RANGE']

#: The page's own files: the only files the server sends.
STATIC = Path(__file__).resolve().parent / 'static'

_TYPES = {'.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css', '.svg': 'image/svg+xml'}

#: The largest ``POST /dmx`` body (bytes): 64 universes of 512 values written as "255, ".
MAX_BODY = 256 * 1024

#: The most state pushes per second and WebSocket.
PUSH_HZ = 25

#: WebSockets served at once (more: 503).
MAX_CLIENTS = 16

#: Exposures the page and ``/frame.png`` take (stops).
EXPOSURE_RANGE = (-20.0, 20.0)

_HEADERS = {'Cache-Control': 'no-store', 'X-Content-Type-Options': 'nosniff', 'X-Frame-Options': 'DENY',
            'Referrer-Policy': 'no-referrer',
            'Content-Security-Policy': "default-src 'self'; img-src 'self'; connect-src 'self'; "
                                       "frame-ancestors 'none'"}


def check_exposure(value, what='exposure'):
    """``value`` (str or number) as a float in :data:`EXPOSURE_RANGE`; ValueError naming it otherwise."""
    try:
        ev = float(value)
    except (TypeError, ValueError):
        ev = math.nan
    if isinstance(value, bool) or not (EXPOSURE_RANGE[0] <= ev <= EXPOSURE_RANGE[1]):
        raise ValueError(f'{what} {value!r}: a number of stops from {EXPOSURE_RANGE[0]:g} to '
                         f'{EXPOSURE_RANGE[1]:g}')
    return ev


def encode_png(image, exposure):
    """8-bit sRGB PNG bytes of a linear ``image`` at ``exposure`` stops (values above 1 clip)."""
    import io
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(exr.srgb_encode(image * 2.0 ** exposure), 'RGB').save(buffer, 'PNG', compress_level=1)
    return buffer.getvalue()


def encode_exr(image, metadata):
    """Float EXR bytes of ``image`` (:func:`mi_quadspot.exr.write_exr` through a temporary file)."""
    handle, name = tempfile.mkstemp(suffix='.exr', prefix='quadspot_live_')
    os.close(handle)
    try:
        exr.write_exr(name, image, metadata)
        return Path(name).read_bytes()
    finally:
        os.unlink(name)


def _netloc(origin):
    """``host:port`` of an Origin header (lower case; '' when it is none)."""
    try:
        return urlsplit(origin).netloc.lower()
    except ValueError:
        return ''


def _loopback(host):
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == 'localhost'


class LiveServer:
    """The aiohttp application of a :class:`~.progressive.Progressive` renderer and its DMX ``source``.

    Parameter ``renderer``, ``source`` (a :mod:`.sources` source or None),
    ``exposure`` (stops, the page's start value), ``bind`` (the address
    served: a loopback one turns on the Host check).
    """

    def __init__(self, renderer, source=None, exposure=0.0, bind='127.0.0.1'):
        self.renderer, self.source, self.bind = renderer, source, bind
        self.exposure = check_exposure(exposure, '--exposure')
        self.files = {}
        for path in sorted(STATIC.iterdir()):
            if path.is_file() and path.suffix in _TYPES:
                self.files[path.name] = (path.read_bytes(), _TYPES[path.suffix])
        self.version, self.clients, self.port = 0, set(), None
        self.runner, self.loop, self._tick = None, None, None
        self._scheduled, self._lock = False, threading.Lock()
        self._cache = {}
        self._encoder = ThreadPoolExecutor(1, thread_name_prefix='quadspot-live-encode')
        self._encoding = None

    # -- what the page and the tools read --------------------------------------
    def state(self):
        """``{"frame", "spp", "dmx_frames", "dropped_packets", "latency_ms", "recompiles", "fixtures"}`` (the
        issue's keys) and ``fps``, ``samples_per_s``, ``resolution``, ``exposure``, ``packets`` (received),
        ``source``, ``new_kernels`` (the recompiles and the kernels loaded from Dr.Jit's disk cache after the
        warm-up), ``warmup_compiles``, ``max_spp``, ``error``, ``preview`` (the frame is the preview of a
        change: one pass on the smaller preview film, upscaled; ``spp`` is then that pass's samples per
        preview pixel). ``frame``, ``spp``, ``dmx_frames``,
        ``latency_ms``, ``preview`` and ``fixtures`` are the published frame's own (a state applied but not yet
        rendered does not show); the table follows its frame by one publication (it is computed after
        the image)."""
        r, frame = self.renderer, self.renderer.frame
        fps, samples = r.rates()
        counts = self.source.counts() if self.source is not None else {}
        shape = None if frame is None else [int(frame.image.shape[1]), int(frame.image.shape[0])]
        latency = None if frame is None or frame.latency_ms is None else round(frame.latency_ms, 2)
        return {'frame': 0 if frame is None else frame.number, 'spp': 0 if frame is None else frame.spp,
                'dmx_frames': 0 if frame is None else frame.dmx_frames,
                'dropped_packets': self.source.dropped() if self.source is not None else 0,
                'latency_ms': latency, 'recompiles': r.recompiles, 'new_kernels': r.new_kernels,
                'fixtures': [] if frame is None else frame.fixtures,
                'fps': None if fps is None else round(fps, 3),
                'samples_per_s': None if samples is None else round(samples),
                'resolution': shape, 'exposure': self.exposure, 'packets': counts.get('received', 0),
                'source': self.source.describe() if self.source is not None else 'POST /dmx only',
                'warmup_compiles': r.warmup_compiles, 'max_spp': r.max_spp, 'error': r.error,
                'preview': frame is not None and frame.preview}

    # -- the application --------------------------------------------------------
    def app(self):
        from aiohttp import web
        app = web.Application(client_max_size=MAX_BODY, middlewares=[self._middleware()])
        app.router.add_get('/', self._index)
        app.router.add_get('/static/{name}', self._static)
        app.router.add_get('/frame.png', self._frame_png)
        app.router.add_get('/frame.exr', self._frame_exr)
        app.router.add_get('/state.json', self._state_json)
        app.router.add_post('/dmx', self._dmx)
        app.router.add_get('/ws', self._websocket)
        return app

    async def start(self, host='127.0.0.1', port=8765):
        """Serve on ``host``:``port`` (0: a free port); returns → the port."""
        from aiohttp import web
        self.loop = asyncio.get_running_loop()
        self._tick = asyncio.Event()
        self.runner = web.AppRunner(self.app(), access_log=None, handle_signals=False)
        await self.runner.setup()
        site = web.TCPSite(self.runner, host, port)
        try:
            await site.start()
        except OSError as error:
            await self.runner.cleanup()
            raise OSError(f'cannot serve on {host}:{port}: {error.strerror or error}') from error
        self.port = self.runner.addresses[0][1]
        self.renderer.listeners.append(self._from_render)
        return self.port

    async def close(self):
        """Close the WebSockets and the listening socket; the encoder thread ends."""
        if self._from_render in self.renderer.listeners:
            self.renderer.listeners.remove(self._from_render)
        for ws in list(self.clients):
            await ws.close(code=1001, message=b'quadspot live stopped')
        if self.runner is not None:
            await self.runner.cleanup()
        self._encoder.shutdown(wait=True)

    # -- the render thread's wake-up ---------------------------------------------
    def _from_render(self, frame):  # noqa: ARG002  called in the render thread
        with self._lock:
            if self._scheduled:
                return
            self._scheduled = True
        try:
            self.loop.call_soon_threadsafe(self._on_frame)
        except RuntimeError:  # the loop has closed: nobody to tell
            pass

    def _on_frame(self):
        with self._lock:
            self._scheduled = False
        self._notify()

    def _notify(self):
        self.version += 1
        tick, self._tick = self._tick, asyncio.Event()
        tick.set()

    # -- handlers ------------------------------------------------------------------
    def _error(self, status, text):
        from aiohttp import web
        return web.json_response({'error': text}, status=status, headers=_HEADERS)

    def _middleware(self):
        """The Host and Origin checks, and the errors as JSON 4xx/500."""
        from aiohttp import web

        @web.middleware
        async def guard(request, handler):
            if _loopback(self.bind):
                try:
                    host = urlsplit('//' + (request.host or '')).hostname or ''
                except ValueError:
                    host = ''
                if not _loopback(host):
                    return self._error(403, f'Host {request.host!r}: this view serves {self.bind} only')
            origin = request.headers.get('Origin')
            if (origin is not None and (request.method != 'GET' or request.path == '/ws')
                    and _netloc(origin) != (request.host or '').lower()):
                return self._error(403, f'Origin {origin!r}: POST /dmx and /ws take requests of this view\'s '
                                        f'own page only')
            try:
                response = await handler(request)
            except web.HTTPException as error:
                if error.status >= 400:
                    response = self._error(error.status, error.reason)
                    if 'Allow' in error.headers:  # 405 names the methods the path takes
                        response.headers['Allow'] = error.headers['Allow']
                    return response
                raise
            except Exception as error:  # noqa: BLE001  a handler's failure is a 500, never the server's end
                return self._error(500, f'{type(error).__name__}: {error}')
            return response
        return guard

    def _file(self, name):
        from aiohttp import web
        if name not in self.files:
            return self._error(404, 'no such file')
        body, kind = self.files[name]
        return web.Response(body=body, content_type=kind, charset='utf-8', headers=_HEADERS)

    async def _index(self, request):
        return self._file('index.html')

    async def _static(self, request):
        return self._file(request.match_info['name'])

    async def _state_json(self, request):
        from aiohttp import web
        return web.Response(text=json.dumps(self.state(), allow_nan=False), content_type='application/json',
                            headers=_HEADERS)

    async def _encoded(self, kind, frame, key, work):
        """``work()``'s bytes for (kind, frame, key), computed once in the encoder thread."""
        if self._encoding is None:
            self._encoding = asyncio.Lock()
        async with self._encoding:  # one encode at a time; waiting requests find it in the cache
            cached = self._cache.get(kind)
            if cached is not None and cached[0] == (frame.number, key):
                return cached[1]
            body = await self.loop.run_in_executor(self._encoder, work)
            self._cache[kind] = ((frame.number, key), body)
            return body

    def _frame_or_error(self):
        frame = self.renderer.frame
        return frame, (None if frame is not None else self._error(503, 'no frame rendered yet'))

    def _image_headers(self, frame):
        return dict(_HEADERS, **{'X-Frame': str(frame.number), 'X-Spp': str(frame.spp)})

    async def _frame_png(self, request):
        from aiohttp import web
        try:
            ev = check_exposure(request.query['exposure']) if 'exposure' in request.query else self.exposure
        except ValueError as error:
            return self._error(400, str(error))
        frame, missing = self._frame_or_error()
        if missing is not None:
            return missing
        body = await self._encoded('png', frame, ev, lambda: encode_png(frame.image, ev))
        return web.Response(body=body, content_type='image/png', headers=self._image_headers(frame))

    async def _frame_exr(self, request):
        from aiohttp import web
        frame, missing = self._frame_or_error()
        if missing is not None:
            return missing
        metadata = {'frame': frame.number, 'spp': frame.spp, 'dmx_frames': frame.dmx_frames}
        body = await self._encoded('exr', frame, None, lambda: encode_exr(frame.image, metadata))
        return web.Response(body=body, content_type='image/x-exr', headers=self._image_headers(frame))

    async def _dmx(self, request):
        from aiohttp import web
        from ..dmx.decode import DMXInputError
        from ..dmx.inputs import parse_snapshot
        if self.renderer.stage is None:
            return self._error(409, 'this view renders a Mitsuba scene without a DMX patch (give the .mvr plot)')
        if request.content_type != 'application/json':
            return self._error(415, f'Content-Type {request.content_type!r}: POST /dmx takes application/json')
        if request.content_length is not None and request.content_length > MAX_BODY:
            return self._error(413, f'{request.content_length} bytes: POST /dmx takes at most {MAX_BODY}')
        body = await request.read()
        try:
            snapshot = parse_snapshot(body, 'POST /dmx')
        except DMXInputError as error:
            return self._error(400, str(error))
        changed = self.renderer.inbox.put(snapshot.universes)
        return web.json_response({'changed': changed, 'universes': sorted(snapshot.universes)}, headers=_HEADERS)

    async def _websocket(self, request):
        from aiohttp import WSMsgType, web
        if len(self.clients) >= MAX_CLIENTS:
            return self._error(503, f'{MAX_CLIENTS} pages are open already')
        ws = web.WebSocketResponse(heartbeat=30.0, max_msg_size=4096)
        await ws.prepare(request)
        self.clients.add(ws)
        pusher = asyncio.create_task(self._push(ws))
        try:
            async for message in ws:
                if message.type != WSMsgType.TEXT:
                    break
                try:
                    data = json.loads(message.data)
                    self.exposure = check_exposure(data['exposure'] if isinstance(data, dict) else None)
                except (ValueError, KeyError) as error:
                    await ws.send_str(json.dumps({'error': f'message {message.data[:80]!r}: {error}; the page '
                                                           f'sends {{"exposure": EV}}'}))
                    continue
                self._notify()
        finally:
            pusher.cancel()
            self.clients.discard(ws)
        return ws

    async def _push(self, ws):
        """Send :meth:`state` after each new frame, at most :data:`PUSH_HZ` times a second: the latest only."""
        last, sent = -1, -math.inf
        try:
            while not ws.closed:
                if self.version == last:
                    await self._tick.wait()
                    continue
                wait = sent + 1.0 / PUSH_HZ - self.loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)
                last, sent = self.version, self.loop.time()
                await ws.send_str(json.dumps(self.state(), allow_nan=False))
        except (ConnectionError, RuntimeError):  # the page went away
            pass

