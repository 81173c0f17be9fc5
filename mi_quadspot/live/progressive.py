"""The progressive renderer of ``quadspot live``: passes of a few samples averaged, restarted by each DMX change.

:class:`Inbox` holds the latest DMX state per universe, as the inputs (the
sACN/Art-Net thread, a replayed show, ``POST /dmx``) offer it: a flood
coalesces to one 512-byte buffer per universe, and only a state that differs
from the last one counts as a change (a console resends its state many times a
second; those packets must not restart the average).

:class:`Progressive` is the state machine of the render thread. Each
:meth:`~Progressive.step`:

1. takes the inbox's state if it changed, sets it on the scene with
   :meth:`mi_quadspot.dmx.render.DMXStage.apply` (the emitters' traverse keys
   and one ``params.update()``: no new kernel) and empties the accumulator;
   with a preview sensor (``preview_scale``), the first frame after the change
   is a *preview*: one pass of the same camera on a film ``preview_scale``
   times smaller each way (:func:`preview_sensor`; at 2 a quarter of the
   pixels, a third of a pass's time on the 72-beam theatre: each render has a
   fixed cost of its own), upscaled to the film's size (nearest
   pixel, :func:`upscale`) and published with ``preview`` set; it shows the
   change sooner and is not added to the mean, which stays the mean of the
   full passes since the change;
2. renders one pass of ``spp`` samples per pixel with a new seed
   (``mi.render(scene, spp, seed)``) and adds it to the running sum, so the
   image is the mean of the passes since the change: the estimate of
   ``quadspot mvr -o`` with as many samples;
3. publishes an immutable :class:`LiveFrame` (the mean, the samples per pixel,
   the latency of the change it shows) and calls the listeners.

Once ``max_spp`` samples per pixel are reached it waits for the next change
(no work without a reason). Work never queues: the thread renders one pass at a
time and takes only the latest state.

Recompilations are counted from Dr.Jit's kernel history after the warm-up (the
first pass on each film size: the full one and the preview's):
:attr:`Progressive.recompiles` the JIT kernels whose cache missed
(``cache_hit`` false: traced and compiled by LLVM),
:attr:`Progressive.new_kernels` those and the kernels loaded from the on-disk
cache (``cache_disk``: new to this process, traced anew; a machine without
that cache compiles them).
"""

import dataclasses
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..colour import luminance

__all__ = ['Inbox', 'Progressive', 'LiveFrame', 'fixture_table', 'preview_sensor', 'upscale', 'check_preview_scale']


class Inbox:
    """The latest DMX state per universe, taken by the render thread; safe to offer from any thread.

    :meth:`put` merges universes (``{universe: 512 bytes}``) and returns
    whether anything changed; :meth:`take` returns ``(state, since)`` once per
    change (``since``: the :func:`time.monotonic` of the first change not yet
    taken) or None. :attr:`offers` counts the states offered, :attr:`changes`
    those that changed something.
    """

    def __init__(self, state=None):
        self._lock = threading.Lock()
        self._state = {int(u): _buffer(v) for u, v in (state or {}).items()}
        self._since = None
        self.offers = self.changes = 0
        self.wake = threading.Event()

    def put(self, universes, now=None):
        now = time.monotonic() if now is None else now
        changed = False
        with self._lock:
            self.offers += 1
            for universe, data in universes.items():
                data = _buffer(data)
                if self._state.get(int(universe)) != data:
                    self._state[int(universe)] = data
                    changed = True
            if changed:
                self.changes += 1
                if self._since is None:
                    self._since = now
        if changed:
            self.wake.set()
        return changed

    def mark(self, now=None):
        """A change without new data: the render thread applies the state as it is (the first frame)."""
        with self._lock:
            if self._since is None:
                self._since = time.monotonic() if now is None else now
        self.wake.set()

    def take(self):
        with self._lock:
            if self._since is None:
                return None
            since, self._since = self._since, None
            return dict(self._state), since

    def state(self):
        with self._lock:
            return dict(self._state)


def _buffer(data):
    """512 bytes of one universe (shorter data padded with 0, as a snapshot's missing channels)."""
    data = bytes(np.asarray(data, dtype=np.uint8).ravel()) if not isinstance(data, bytes) else data
    return data + bytes(512 - len(data)) if len(data) < 512 else data


@dataclass(frozen=True)
class LiveFrame:
    """One published image: the mean of ``spp`` samples per pixel since the last DMX change, or (``preview``)
    the first frame after a change: one pass of ``spp`` samples per pixel of the smaller preview film,
    upscaled to the film's size."""
    number: int                  # frames published since the start
    image: np.ndarray            # (height, width, 3) float32, linear
    spp: int
    dmx_frames: int              # DMX states applied so far
    latency_ms: float = None     # the last change's packet to the first frame showing it
    time: float = 0.0            # time.monotonic() of the publication
    fixtures: list = field(default_factory=list)
    preview: bool = False        # the preview film's pass (not in the mean)


def preview_sensor(sensor, scale):
    """A perspective camera as ``sensor`` (its ``to_world``, ``x_fov``, principal point offset, near and far
    clip, medium and reconstruction filter) on an ``hdrfilm`` ``scale`` times smaller each way (rounded, at
    least 1 pixel), with an ``independent`` sampler: ``mi.render(scene, sensor=it)`` renders the same view
    with fewer pixels. Only Mitsuba's ``perspective`` sensor has such a copy here (a ``ValueError`` names
    another)."""
    import mitsuba as mi
    check_preview_scale(scale)
    if sensor.class_name() != 'PerspectiveCamera':
        raise ValueError(f'a preview needs a perspective sensor; the scene\'s is a {sensor.class_name()}')
    params = mi.traverse(sensor)
    width, height = (int(v) for v in sensor.film().crop_size())
    matrix = np.array(params['to_world'].matrix, dtype=np.float64).reshape(4, 4)
    camera = {'type': 'perspective', 'fov_axis': 'x', 'fov': float(params['x_fov'][0]),
              'principal_point_offset_x': float(params['principal_point_offset_x'][0]),
              'principal_point_offset_y': float(params['principal_point_offset_y'][0]),
              'near_clip': float(params['near_clip']), 'far_clip': float(params['far_clip']),
              'to_world': mi.ScalarTransform4f(matrix), 'sampler': {'type': 'independent'},
              'film': {'type': 'hdrfilm', 'width': max(1, round(width / scale)),
                       'height': max(1, round(height / scale)), 'rfilter': sensor.film().rfilter()}}
    if sensor.get_medium() is not None:  # the haze the camera stands in
        camera['medium'] = sensor.get_medium()
    return mi.load_dict(camera)


def check_preview_scale(scale, name='preview_scale'):
    """``scale`` (the film's width and height over the preview's) if it is a number above 1 (a smaller
    film) and at most 16, else a ``ValueError`` naming ``name``."""
    if not (isinstance(scale, (int, float)) and not isinstance(scale, bool) and 1 < scale <= 16):
        raise ValueError(f'{name} = {scale!r}: the film\'s width and height over the preview\'s, '
                         f'a number above 1 and at most 16')
    return scale


def upscale(image, height, width):
    """``image`` (h, w, c) at ``(height, width)`` by the nearest pixel: output pixel centre (i + 1/2) / height
    of the frame falls in source row floor((i + 1/2) h / height), the same for columns."""
    rows = ((np.arange(height) + 0.5) * image.shape[0] / height).astype(np.int64)
    columns = ((np.arange(width) + 0.5) * image.shape[1] / width).astype(np.int64)
    return image[rows][:, columns]


def fixture_table(stage, state, values):
    """``[{"name", "dimmer", "pan", "tilt", "zoom", "rgb", "gobo"}]`` per beam of ``stage`` (a DMXStage) for
    the applied ``values``: the dimmer (0-1), pan/tilt (degrees), zoom (the zoomed beam angle, degrees),
    colour and gobo (the slot's image name, None when open) of ``quadspot mvr --dmx --list``; ``name`` is the fixture's, with the beam's when the fixture has
    several. ``rgb`` is the colour the beam emits: the listing's ``rgb`` (the source, DMX colour mixing
    included) times its ``gel``, scaled to luminance 1 (a console's deep gel shows as that colour, not
    as the lamp's white)."""
    beams = stage.listing(state, 0.0, values)['beams']
    names = [e['fixture'] for e in beams]
    for key in ('beam', 'index'):  # a fixture's beams told apart by their names, then by their order
        seen = {}
        for i, e in enumerate(beams):
            seen.setdefault(names[i], []).append(i)
        for same in (s for s in seen.values() if len(s) > 1):
            for k, i in enumerate(same, start=1):
                names[i] += f" {beams[i]['beam']}" if key == 'beam' else f' {k}'
    return [{'name': name, 'dimmer': round(float(e['dimmer']), 4), 'pan': round(float(e['pan']), 2),
             'tilt': round(float(e['tilt']), 2), 'zoom': round(float(e['beam_angle']), 2),
             'rgb': [round(float(c), 4) for c in _emitted_colour(e)], 'gobo': e['gobo']}
            for name, e in zip(names, beams)]


def _emitted_colour(beam):
    """A listed beam's ``rgb`` through its ``gel`` (when it has one), luminance 1 (Rec. 709 Y, as the
    listing's); black stays black."""
    rgb = np.asarray(beam['rgb'], dtype=np.float64)
    if beam.get('gel') is not None:
        rgb = rgb * np.asarray(beam['gel'], dtype=np.float64)
    y = luminance(rgb)
    return rgb / y if y > 0 else rgb


def _new_kernels(history):
    """``(compiled, new)`` of Dr.Jit's kernel-history entries: JIT kernels whose cache missed (traced and
    compiled by LLVM), and those the in-memory cache did not hold (the compiled ones and those loaded
    from the on-disk cache: kernels this process had not run, which a machine without that cache
    compiles)."""
    import drjit as dr
    jit = [k for k in history if k['type'] == dr.KernelType.JIT]
    compiled = sum(1 for k in jit if not k.get('cache_hit', True))
    return compiled, compiled + sum(1 for k in jit if k.get('cache_hit', True) and k.get('cache_disk', False))


class Progressive:
    """Progressive rendering of a loaded ``scene``, restarted on each DMX change (see the module docstring).

    Parameter ``scene`` (``mi.Scene``), ``stage`` (a
    :class:`~mi_quadspot.dmx.render.DMXStage` bound to it, or None: a scene
    without DMX), ``inbox`` (:class:`Inbox`), ``spp`` (samples per pixel of a
    pass), ``max_spp`` (the mean's samples per pixel after which it waits for
    a change), ``preview_scale`` (None: no preview; a number above 1: the first frame after a change is
    rendered on a film that many times smaller each way, see the module docstring).
    :attr:`use_preview` turns the preview off and on between steps, :attr:`preview_sensor` (a
    :func:`preview_sensor`) may be replaced between them (a benchmark compares them).

    :meth:`step` runs one pass in the calling thread (what the tests drive);
    :meth:`start` / :meth:`stop` run steps in a thread of their own.
    :attr:`frame` is the latest :class:`LiveFrame` (None before the first).
    """

    def __init__(self, scene, stage=None, inbox=None, spp=1, max_spp=4096, clock=time.monotonic,
                 preview_scale=None):
        if not (isinstance(spp, int) and spp >= 1):
            raise ValueError(f'spp = {spp!r}: the samples per pixel of a pass, an integer from 1')
        if not (isinstance(max_spp, int) and max_spp >= spp):
            raise ValueError(f'max_spp = {max_spp!r}: an integer from spp ({spp})')
        self.scene, self.stage, self.spp, self.max_spp, self.clock = scene, stage, spp, max_spp, clock
        self.inbox = inbox if inbox is not None else Inbox()
        self.frame, self.error, self.fixtures = None, None, []
        self.frames = self.dmx_frames = self.recompiles = self.new_kernels = self.warmup_compiles = 0
        self.seed = 0
        self.latency_ms = None
        self.listeners = []
        self._sum, self._count, self._since = None, 0, None
        self._state, self._values, self._table_stale = None, None, False
        self._passes = deque(maxlen=32)          # (time, spp, pixels) of the last passes: fps, samples/s
        self._thread, self._stop = None, threading.Event()
        self._history = False
        self._warm = set()                       # the film sizes whose first pass (the warm-up) is done
        self.preview_sensor = None if preview_scale is None else preview_sensor(scene.sensors()[0], preview_scale)
        self.use_preview = self.preview_sensor is not None
        if stage is not None:  # the first step sets the inbox's state (no universe yet: the GDTF Defaults)
            self.inbox.mark()

    # -- one step -------------------------------------------------------------
    def step(self, wait=0.1):
        """Take a changed DMX state if any, render one pass and publish it; when the mean has
        ``max_spp`` samples and nothing changed, wait up to ``wait`` s for a change instead.
        Returns → whether a pass was rendered."""
        import drjit as dr
        import mitsuba as mi
        if not self._history:  # the flag and the history are this thread's to read
            dr.set_flag(dr.JitFlag.KernelHistory, True)
            dr.kernel_history()
            self._history = True
        self.inbox.wake.clear()
        taken = self.inbox.take()
        changed = taken is not None and self._apply(*taken)
        if taken is None and self._count >= self.max_spp:
            self.inbox.wake.wait(wait)
            return False
        preview = changed and self.use_preview and self.preview_sensor is not None
        sensor = self.preview_sensor if preview else self.scene.sensors()[0]
        image = mi.render(self.scene, sensor=sensor, spp=self.spp, seed=self.seed)
        self.seed += 1
        value = np.array(image, dtype=np.float64)[..., :3]
        self._count_kernels(dr.kernel_history(), tuple(int(v) for v in sensor.film().crop_size()))
        now = self.clock()
        self._passes.append((now, self.spp, value.shape[0] * value.shape[1]))
        if preview:  # shown, not averaged: the mean stays that of the full passes
            height, width = (int(v) for v in reversed(self.scene.sensors()[0].film().crop_size()))
            shown = upscale(value, height, width)
        else:
            self._sum = value * self.spp if self._sum is None or self._count == 0 else self._sum + value * self.spp
            self._count += self.spp
            shown = self._sum / self._count
        if self._since is not None:
            self.latency_ms = 1e3 * (now - self._since)
            self._since = None
        self.frames += 1
        self._publish(LiveFrame(self.frames, shown.astype(np.float32), self.spp if preview else self._count,
                                self.dmx_frames, self.latency_ms, now, self.fixtures, preview))
        if self._table_stale:  # after the frame: the table never delays the image
            self.fixtures = fixture_table(self.stage, self._state, self._values)
            self._table_stale = False
            self._publish(dataclasses.replace(self.frame, fixtures=self.fixtures))
        return True

    def _count_kernels(self, history, film):
        """The kernels of a pass on a ``film`` of that (width, height) (a render kernel per film size):
        warm-up on its first pass, recompiles and new kernels after."""
        compiled, new = _new_kernels(history)
        if film not in self._warm:
            self._warm.add(film)
            self.warmup_compiles += new
        else:
            self.recompiles += compiled
            self.new_kernels += new

    def _apply(self, state, since):
        """Set ``state`` on the scene (one ``params.update()``) and restart the mean; returns whether it
        was set."""
        if self.stage is None:
            return False
        try:
            self._values = self.stage.apply(state)
        except ValueError as error:  # ProfileError: an angle a profile cannot take; the last frame stays
            self.error = str(error)
            return False
        self.error = None
        self._state, self._table_stale = state, True
        self.dmx_frames += 1
        self._count, self._since = 0, since
        return True

    def _publish(self, frame):
        self.frame = frame
        for listener in list(self.listeners):
            listener(self.frame)

    # -- figures ----------------------------------------------------------------
    def rates(self):
        """``(frames per second, samples per second)`` over the last passes (None before two)."""
        passes = list(self._passes)
        if len(passes) < 2 or passes[-1][0] <= passes[0][0]:
            return None, None
        seconds = passes[-1][0] - passes[0][0]
        return (len(passes) - 1) / seconds, sum(s * p for _, s, p in passes[1:]) / seconds

    # -- the thread -------------------------------------------------------------
    def start(self):
        """Run :meth:`step` in a thread until :meth:`stop`; an exception stops it, kept in :attr:`error`."""
        def run():
            try:
                while not self._stop.is_set():
                    self.step()
            except Exception as error:  # noqa: BLE001  shown on the page and in /state.json
                self.error = f'the render stopped: {type(error).__name__}: {error}'
                for listener in list(self.listeners):
                    listener(self.frame)
        self._thread = threading.Thread(target=run, name='quadspot-live-render', daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=30.0):
        """Stop after the pass in flight; returns whether the thread ended within ``timeout`` s."""
        self._stop.set()
        self.inbox.wake.set()
        if self._thread is not None:
            self._thread.join(timeout)
            return not self._thread.is_alive()
        return True
