"""Loading and rendering scenes: the library under ``quadspot render``, the notebooks and batch renders.

- :func:`set_variant` sets a Mitsuba variant with this package's plugins registered in it.
- :func:`load_scene` loads a scene file with ``$parameters`` and an optional film size.
- :func:`render_passes` renders in passes, averaging them, and stops cleanly on Ctrl-C.
- :func:`emitter_metadata` describes every light of this package in a scene, and
  :func:`render_metadata` a whole render, for EXR headers.
- :func:`one_line_error` turns Mitsuba's multi-line errors into one line.
- :func:`check_render_size` refuses a film that cannot be rendered (Dr.Jit's
  2^32 wavefront, the memory available) before anything is allocated.
"""

import json
import os
import re
import signal
import sys
import threading
from pathlib import Path

__all__ = ['DEFAULT_VARIANT', 'SceneError', 'set_variant', 'load_scene', 'default_passes', 'render_passes',
           'emitter_metadata', 'describe_lights', 'render_metadata', 'one_line_error', 'check_render_size',
           'render_bytes', 'available_memory']

#: The variant of the command line, the notebooks and batch renders unless told otherwise.
DEFAULT_VARIANT = 'llvm_ad_rgb'


class SceneError(ValueError):
    """A scene that cannot be loaded as asked; the message is one line naming the file and the cause."""


_SOURCE_TAG = re.compile(r'\[[\w.]+\.(?:cpp|h):\d+\]\s*')


def one_line_error(error):
    """One line from an exception: Mitsuba's source tags and Python tracebacks stripped, position kept."""
    text = str(error) or type(error).__name__
    text = _SOURCE_TAG.sub('', text)
    if 'Traceback (most recent call last)' in text:
        # A Python plugin failed inside Mitsuba's parser: keep "At FILE (line L, col C)"
        # and the exception's own last line.
        head, _, tail = text.partition('Traceback (most recent call last)')
        last = [line.strip() for line in tail.splitlines() if line.strip()][-1]
        last = re.sub(r'^(?:[\w.]+\.)?(\w+(?:Error|Exception)):\s*', '', last)
        text = head.rstrip(': \n') + ': ' + last
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return ' '.join(line.lstrip('- ') if i else line for i, line in enumerate(lines))


#: Dr.Jit indexes arrays with 32-bit integers: a render's wavefront (pixels times samples per
#: pixel of one pass) must stay below 2^32 lanes.
MAX_WAVEFRONT = 2 ** 32 - 1
#: Bytes per film channel and pixel held at once: the image block (float32) and its developed
#: tensor (float32), render_passes' running sum and the pass in float64, and the float32 result.
BYTES_PER_CHANNEL = 4 + 4 + 8 + 8 + 4
#: Bytes per pixel besides the channels: the block's alpha and weight channels (float32) and, at
#: least, the sampler's and the ray's state of the pixel's lane. With the channels, 112 bytes for
#: an RGB film: the peak resident memory of a 1024x1024 render of scenes/plane.xml grew by
#: 109 bytes per pixel; richer scenes take more, so this is a lower bound.
BYTES_PER_PIXEL = 2 * 4 + 20


def render_bytes(width, height, channels=3):
    """A lower bound of the memory (bytes) a ``width`` x ``height`` render with ``channels`` film
    channels (3 for RGB, plus AOVs) needs at once (:data:`BYTES_PER_CHANNEL`, :data:`BYTES_PER_PIXEL`)."""
    return int(width) * int(height) * (BYTES_PER_CHANNEL * int(channels) + BYTES_PER_PIXEL)


def available_memory():
    """Bytes of memory available to a new allocation (``MemAvailable`` of /proc/meminfo, else
    the free physical pages by ``os.sysconf``), or None where neither is known."""
    try:
        with open('/proc/meminfo') as meminfo:
            for line in meminfo:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf('SC_AVPHYS_PAGES') * os.sysconf('SC_PAGE_SIZE')
    except (ValueError, OSError, AttributeError):
        return None


def check_render_size(width, height, spp_per_pass=1, channels=3, what='the film'):
    """Raise SceneError, naming the resolution, when a render of this size cannot run.

    Checked before anything is allocated: the wavefront ``width * height *
    spp_per_pass`` must fit Dr.Jit's 32-bit indices (:data:`MAX_WAVEFRONT`), and
    :func:`render_bytes` (a lower bound) the memory available now
    (:func:`available_memory`).  ``what`` names the size in the message
    (``--resolution 20000x20000``).
    """
    pixels = int(width) * int(height)
    if pixels * max(int(spp_per_pass), 1) > MAX_WAVEFRONT:
        per_pass = '' if spp_per_pass <= 1 else f' times {spp_per_pass} samples per pixel in a pass'
        raise SceneError(f"{what} {width}x{height}: {pixels:,} pixels{per_pass} is more than a render "
                         f"can hold (Dr.Jit indexes at most 2^32 lanes); "
                         + ("render with more passes" if spp_per_pass > 1 else "render a smaller film"))
    needed = render_bytes(width, height, channels)
    available = available_memory()
    if available is not None and needed > available:
        raise SceneError(f"{what} {width}x{height}: a render needs at least {needed / 2**30:.1f} GiB "
                         f"({render_bytes(1, 1, channels)} bytes per pixel for {channels} channels), "
                         f"{available / 2**30:.1f} GiB of memory is available")


def film_channels(scene):
    """Film channels of a scene's render: the film's own (3 for RGB) plus the integrator's AOVs."""
    film = scene.sensors()[0].film()
    return int(film.base_channels_count()) + len(scene.integrator().aov_names())


def set_variant(variant):
    """Set the Mitsuba ``variant`` with this package's emitters registered; returns the ``mitsuba`` module.

    Raises SceneError for a variant this Mitsuba build lacks, LLVMVersionError
    for an llvm variant on a libLLVM that would abort the process.
    """
    import mitsuba as mi
    from . import emitters
    if variant not in mi.variants():
        raise SceneError(f"variant {variant!r} is not available; choose one of {', '.join(mi.variants())}")
    mi.set_variant(variant)
    emitters.check_llvm(variant)  # before any kernel of the variant runs
    emitters.install(mi)
    return mi


def load_scene(path, variant=DEFAULT_VARIANT, parameters=None, resolution=None):
    """Load a scene file with ``$parameters`` (strings) and optional ``(width, height)``.

    ``resolution`` is passed as the parameters ``resx`` and ``resy``, which
    the project's scenes declare; a scene that does not use them gets its
    film resized through ``mi.traverse`` instead.  Raises SceneError with a
    one-line message.
    """
    mi = set_variant(variant)
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"scene file '{path}' is a folder; give the scene's .xml file")
    if not path.is_file():
        raise SceneError(f"scene file '{path}' does not exist")
    if path.suffix.lower() == '.mvr':
        raise SceneError(f"'{path}' is an MVR stage plot, not a Mitsuba XML scene: list it with "
                         f"'quadspot mvr {path} --list', render it with 'quadspot mvr {path} -o OUT.exr' "
                         f"(from Python: mi_quadspot.stage.load_stage)")
    if resolution is not None:
        check_render_size(*resolution, what='--resolution')
    parameters = dict(parameters or {})
    if resolution is not None:
        sized = dict(parameters, resx=str(resolution[0]), resy=str(resolution[1]))
        try:
            return _load(mi, path, sized)
        except SceneError as error:
            if '$resx' not in str(error) and '$resy' not in str(error):
                raise
        scene = _load(mi, path, parameters)
        params = mi.traverse(scene)
        keys = [k for k in params.keys() if k.endswith('film.size')]
        if not keys:
            raise SceneError(f"--resolution: the film of '{path}' cannot be resized")
        params[keys[0]] = mi.ScalarVector2u(*resolution)
        params.update()
        return scene
    return _load(mi, path, parameters)


def _load(mi, path, parameters):
    try:
        scene = mi.load_file(str(path), **parameters)
    except RuntimeError as error:
        message = one_line_error(error)
        if 'unused parameters' in message:
            unused = re.findall(r'\$(\w+)=', message)
            raise SceneError(f"unknown scene parameter(s) {', '.join('$' + u for u in unused)} "
                           f"given with -D: '{path}' does not use them") from error
        raise SceneError(message) from error
    from .emitters import attach_scene
    attach_scene(scene)  # the rigs' light grids over the scene's box
    return scene


#: Passes of a render when none are asked (``quadspot render``/``mvr``, batch workers): this many,
#: or one per sample below it.
DEFAULT_PASSES = 16
#: With a stratified pixel sampler (any but ``independent``: the hazy stage plots' ``multijitter``),
#: passes of this many samples instead, since its strata are one pass's samples. The theatre in
#: haze at 32 spp, multijitter against independent: 2.4x less squared error in one pass, 2.0x in
#: passes of 8, 1.6x in passes of 4 (what 16 passes make of 64 spp).
STRATIFIED_PASS_SPP = 16


def default_passes(scene, spp):
    """The passes for ``spp`` samples per pixel of ``scene`` when none are asked
    (:data:`DEFAULT_PASSES`, :data:`STRATIFIED_PASS_SPP` by the sensor's sampler)."""
    if scene.sensors()[0].sampler().class_name() == 'IndependentSampler':
        return max(1, min(spp, DEFAULT_PASSES))
    return max(1, spp // STRATIFIED_PASS_SPP)


def _rendered_count(sampler, count):
    """The samples per pixel that ``sampler`` renders when asked for ``count``: a stratified one
    may raise it to its grid. Asked of a copy (Mitsuba's Python integrators set the count on a
    fork of the sensor's sampler, its C++ ones on the sampler itself)."""
    probe = sampler.clone()
    probe.set_sample_count(count)
    return probe.sample_count()


def render_passes(scene, spp, passes, on_pass=None):
    """Render ``spp`` samples per pixel in ``passes`` passes (seeds 0, 1, ...) and average them.

    Returns ``(image, spp_done, interrupted)``; ``spp_done`` counts what the
    sensor's sampler rendered (``multijitter`` raises 7 to a grid of 8, with
    Mitsuba's warning), each pass weighed by it.  A first Ctrl-C (SIGINT) lets
    the pass in flight finish and stops; a second one, or a KeyboardInterrupt
    from elsewhere, drops that pass.  Either way ``image`` is the average of
    the completed passes (None when none completed).  ``on_pass(spp_done,
    passes_done, passes)`` is called after each pass (a progress bar).
    """
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    passes = max(1, min(passes, spp))
    counts = [spp // passes + (1 if i < spp % passes else 0) for i in range(passes)]
    size = scene.sensors()[0].film().crop_size()
    sampler = scene.sensors()[0].sampler()
    check_render_size(size[0], size[1], counts[0], film_channels(scene))
    state = {'stop': False}

    def on_sigint(signum, frame):
        if state['stop']:
            raise KeyboardInterrupt
        state['stop'] = True
        sys.stderr.write('\nquadspot: stopping after this pass (Ctrl-C again to drop it)\n')

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGINT, on_sigint)
    total, done = None, 0
    try:
        for index, count in enumerate(counts):
            if state['stop']:
                break
            try:
                image = mi.render(scene, spp=count, seed=index)
                dr.eval(image)
                count = _rendered_count(sampler, count)
                value = np.array(image, dtype=np.float64) * count
            except KeyboardInterrupt:
                state['stop'] = True
                break
            total = value if total is None else total + value
            done += count
            if on_pass is not None:
                on_pass(done, index + 1, passes)
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    interrupted = done < spp
    image = None if total is None else (total / done).astype(np.float32)
    return image, done, interrupted


def emitter_metadata(scene):
    """``{'emitter.<name>': 'profile=soft, beam_angle=9.81, ...'}`` for every light of this package in ``scene``.

    Each emitter describes its lights itself (``metadata()``: a quadspot one
    entry, a quadrig one per fixture, ``<rig id>.<fixture>``); numbers are
    written with 8 significant digits.
    """
    entries = {}
    for name, info in describe_lights(scene):
        entries[f'emitter.{name}'] = ', '.join(f'{key}={_text(value)}' for key, value in info.items()
                                               if key != 'type')
    return entries


def _text(value):
    """A metadata value as header text: numbers to 8 digits, vectors space-separated."""
    if isinstance(value, (list, tuple)):
        return ' '.join(_text(v) for v in value)
    return f'{value:.8g}' if isinstance(value, float) else str(value)


def describe_lights(scene):
    """``[(name, info)]`` for every light of this package in ``scene``: a quadspot's id, or
    ``<rig id>.<fixture>`` for each fixture of a quadrig, with plain Python values."""
    from . import emitters
    lights = []
    for index, emitter in enumerate(scene.emitters()):
        if emitters.is_ours(emitter):
            lights += [(name or f'emitter{index}', info) for name, info in emitter.metadata()]
    return lights


def render_metadata(scene, scene_path, variant, parameters, spp_done, spp, passes, seconds,
                    interrupted):
    """The EXR header of a render (``quadspot render``, batch looks): scene, variant, samples,
    parameters, versions and every light (:func:`emitter_metadata`)."""
    import mitsuba as mi
    import mi_quadspot
    size = scene.sensors()[0].film().size()
    metadata = {
        'scene': str(Path(scene_path).resolve()),
        'variant': variant,
        'spp': spp_done,
        'spp_requested': spp,
        'passes': passes,
        'resolution': f'{size[0]}x{size[1]}',
        'parameters': json.dumps(parameters, sort_keys=True),
        'render_seconds': f'{seconds:.3f}',
        'interrupted': 'true' if interrupted else 'false',
        'mitsuba_version': mi.__version__,
        'mi_quadspot_version': mi_quadspot.__version__,
    }
    metadata.update(emitter_metadata(scene))
    return metadata
