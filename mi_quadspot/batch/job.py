"""Job files of ``quadspot batch``: a scene, render settings and looks (cues), checked and expanded without a scene.

A job is JSON (or TOML)::

    {"scene": "scenes/stage.xml", "spp": 64, "resolution": [640, 360],
     "variant": "llvm_ad_rgb", "defines": {"key": "source4_26"},
     "looks": [
       {"name": "preset1", "set": {"key.field_angle": 20}},
       {"name": "preset2", "set": {"key.intensity.value": [300, 260, 200]},
                           "fixtures": {"key": {"dimmer": 0.8, "pan": 10, "cct": 3200}}},
       {"name": "go", "fade": ["preset1", "preset2"], "frames": 24},
       {"name": "zoom", "sweep": {"fill.field_angle": [40, 60, 80]}}
     ]}

This module checks everything that needs no scene (structure, value types,
names, fades naming existing looks) and expands sweeps into one look per
value; the keys themselves are checked against the loaded scene by
:mod:`mi_quadspot.batch.looks`.  A fixture attribute is written
``"<fixture>@<attribute>"`` in ``set`` and ``sweep`` (``"key@dimmer"``,
``"rig:3@pan"``), or in a look's ``fixtures`` block.
"""

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..scene import DEFAULT_VARIANT
from ..xp import FLOAT32_MAX

__all__ = ['Job', 'Look', 'JobError', 'load_job', 'parse_job', 'ATTRIBUTE_SEPARATOR', 'DEFAULT_SPP',
           'MAX_LOOKS', 'MAX_SPP', 'MAX_NAME_LENGTH']

DEFAULT_SPP = 64
#: The most looks one job expands to (sweep values and fade frames counted before any is made):
#: each look costs memory in the client and the workers (its resolved values) and a manifest
#: entry. A show longer than an hour at 25 frames per second is several jobs.
MAX_LOOKS = 100_000
#: Mitsuba's samplers count samples per pixel in 32 bits; a pass's wavefront (pixels x samples
#: per pixel of the pass) is checked against the scene's film once it is loaded.
MAX_SPP = 2 ** 32 - 1
#: Look names become ``<name>.exr``, written as ``.<name>.<32 hex digits>.tmp.exr`` first: within
#: the 255 bytes of a file name on common file systems.
MAX_NAME_LENGTH = 200
#: Largest integer a job value may have (float64 represents it exactly up to here).
_MAX_EXACT_INT = 2 ** 53

#: Separates a fixture address from a fixture attribute: ``key@dimmer``.  Never in a traverse key.
ATTRIBUTE_SEPARATOR = '@'

#: Look names become file names: ``OUTDIR/<name>.exr``.
_NAME = re.compile(r'[A-Za-z0-9_][A-Za-z0-9_.+-]*')
_RESERVED = {'contact', 'manifest'}

_JOB_KEYS = {'scene', 'spp', 'passes', 'resolution', 'variant', 'defines', 'looks', 'dmx', 'fps', 'from', 'to'}
_LOOK_KEYS = {'name', 'set', 'fixtures', 'fade', 'frames', 'sweep', 'lux'}


class JobError(ValueError):
    """A job that cannot run: the message names the look and the key."""


@dataclass
class Look:
    """One image to render.

    ``changes``: traverse keys and ``fixture@attribute`` targets -> values
    (numbers or nested lists), for a plain look; ``fade``: ``(look A, look
    B, t)`` for a frame of a fade, the values interpolated at ``t`` in
    [0, 1] between the resolved looks A and B.
    """
    name: str
    changes: dict = field(default_factory=dict)
    fade: tuple = None
    label: str = ''
    lux: dict = None  # the options of a lux grid beside the image (mi_quadspot.lux.grid.lux_options)
    dmx_t: float = None  # a frame of the job's DMX show: its time (s), set by mi_quadspot.dmx.render

    def to_dict(self):
        return {'name': self.name, 'changes': self.changes, 'fade': list(self.fade) if self.fade else None,
                'dmx_t': self.dmx_t,
                'label': self.label, 'lux': self.lux}


@dataclass
class Job:
    """A checked job: render settings and the expanded looks, in file order."""
    scene: str
    spp: int
    resolution: tuple
    variant: str
    defines: dict
    looks: list
    passes: int = None
    source: str = ''
    dmx: str = None     # a DMX snapshot or recording driving an MVR plot (one look per frame)
    fps: float = None

    def settings(self):
        """The render settings that make an image (what the scene cache and the skip check key on)."""
        out = {'scene': self.scene, 'spp': self.spp, 'passes': self.passes,
               'resolution': list(self.resolution) if self.resolution else None,
               'variant': self.variant, 'defines': self.defines}
        return dict(out, dmx=self.dmx, fps=self.fps) if self.dmx else out

    def key(self):
        """A digest of :meth:`settings` and the scene file's bytes: one loaded scene per key."""
        digest = hashlib.sha256(json.dumps(self.settings(), sort_keys=True).encode())
        for path in (self.scene, self.dmx):
            try:
                digest.update(Path(path).read_bytes() if path else b'')
            except OSError:
                pass
        return digest.hexdigest()[:16]


def load_job(path):
    """Read and check a job file (``.json``, or ``.toml``); relative paths are relative to its folder.

    Parameter ``path`` (str or Path).  Returns → :class:`Job`; raises
    :class:`JobError` naming the look and key at fault.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode('utf-8')
    except OSError as error:
        raise JobError(f"job file '{path}': {error.strerror or error}") from error
    except UnicodeDecodeError as error:
        raise JobError(f"job file '{path}': the byte at offset {error.start} is not UTF-8 text "
                       f"({error.object[error.start:error.start + 1]!r}); a job file is UTF-8 JSON or TOML") from None
    try:
        if path.suffix.lower() == '.toml':
            import tomllib
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except RecursionError:
        raise JobError(f"job file '{path}': lists or objects nested too deeply to read "
                       f"(a job nests a few levels)") from None
    except ValueError as error:  # json.JSONDecodeError, tomllib.TOMLDecodeError, too long integers
        raise JobError(f"job file '{path}': {error}") from error
    return parse_job(data, base=path.resolve().parent, source=str(path))


def parse_job(data, base='.', source='<job>'):
    """Check a job's structure and expand its sweeps (see the module docstring); returns → :class:`Job`."""
    if not isinstance(data, dict):
        raise JobError(f'{source}: a job is an object with "scene" and "looks"')
    unknown = sorted(set(data) - _JOB_KEYS)
    if unknown:
        raise JobError(f"{source}: unknown job field(s) {', '.join(map(repr, unknown))}; "
                       f"allowed: {', '.join(sorted(_JOB_KEYS))}")
    scene = data.get('scene')
    if not isinstance(scene, str) or not scene:
        raise JobError(f'{source}: "scene" must name a Mitsuba XML scene or an MVR stage plot (.mvr)')
    if scene.lower().endswith('.mvr') and data.get('defines'):
        raise JobError(f'{source}: "defines" sets $parameters of an XML scene; the MVR plot {scene!r} '
                       f'has none')
    scene = str((Path(base) / scene).resolve())
    spp = _positive_int(data.get('spp', DEFAULT_SPP), 'spp', source, maximum=MAX_SPP)
    passes = None if data.get('passes') is None else _positive_int(data['passes'], 'passes', source,
                                                                   maximum=MAX_SPP)
    resolution = data.get('resolution')
    if resolution is not None:
        if (not isinstance(resolution, list) or len(resolution) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in resolution)):
            raise JobError(f'{source}: "resolution" = {_shown(resolution)}: expected [width, height] in pixels')
        resolution = tuple(resolution)
        from ..scene import DEFAULT_PASSES, SceneError, check_render_size
        # (before the scene is read: the worker checks again with its sampler's default_passes)
        per_pass = -(-spp // min(passes or min(spp, DEFAULT_PASSES), spp))
        try:
            check_render_size(*resolution, per_pass, what='"resolution"')
        except SceneError as error:
            raise JobError(f'{source}: {error} (spp {spp} in {passes or min(spp, DEFAULT_PASSES)} passes)') from None
    variant = data.get('variant', DEFAULT_VARIANT)
    if not isinstance(variant, str):
        raise JobError(f'{source}: "variant" = {variant!r}: expected a Mitsuba variant name')
    defines = data.get('defines', {})
    if not isinstance(defines, dict) or not all(isinstance(k, str) for k in defines):
        raise JobError(f'{source}: "defines" must map scene $parameters to values')
    defines = {k: _define(v, k, source) for k, v in defines.items()}
    if 'dmx' in data or set(data) & {'fps', 'from', 'to'}:
        dmx, fps, looks = _dmx_show(data, base, scene, source)
        return Job(scene=scene, spp=spp, resolution=resolution, variant=variant, defines=defines,
                   looks=looks, passes=passes, source=source, dmx=dmx, fps=fps)
    looks = data.get('looks')
    if not isinstance(looks, list) or not looks:
        raise JobError(f'{source}: "looks" must be a non-empty list')
    return Job(scene=scene, spp=spp, resolution=resolution, variant=variant, defines=defines,
               looks=expand_looks(looks, source), passes=passes, source=source)


def _dmx_show(data, base, scene, source):
    """``(dmx path, fps, looks)`` of a DMX show job: one look ``frame_<k>`` per frame from ``from`` to ``to``
    (s; default the recording's start and end) at ``fps`` (default 25), at most :data:`MAX_LOOKS`."""
    from ..dmx import DMXInputError, read_dmx
    from ..dmx.inputs import frame_count
    if 'looks' in data:
        raise JobError(f'{source}: a DMX show ("dmx") makes its looks, one per frame; "looks" cannot be given too')
    if not scene.lower().endswith('.mvr'):
        raise JobError(f'{source}: "dmx" drives the patched fixtures of an MVR plot; "scene" is {scene!r}')
    dmx = data.get('dmx')
    if not isinstance(dmx, str) or not dmx:
        raise JobError(f'{source}: "dmx" must name a DMX snapshot (.json) or recording')
    dmx = str((Path(base) / dmx).resolve())
    try:
        show = read_dmx(dmx)
    except DMXInputError as error:
        raise JobError(f'{source}: "dmx": {error}') from None
    numbers = {}
    for key, default in (('fps', 25.0), ('from', show.start), ('to', show.start + show.duration)):
        value = data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise JobError(f'{source}: "{key}" = {_shown(value)}: expected a number of '
                           f'{"frames per second" if key == "fps" else "seconds"} >= 0')
        numbers[key] = float(value)
    fps, start, stop = numbers['fps'], numbers['from'], numbers['to']
    if not fps > 0 or stop < start:
        raise JobError(f'{source}: "fps" = {fps:g}, "from" = {start:g}, "to" = {stop:g}: fps must be positive '
                       f'and "to" not before "from"')
    count = frame_count(start, stop, fps) if (stop - start) * fps < MAX_LOOKS else math.inf
    if count > MAX_LOOKS:
        raise JobError(f"{source}: the show from {start:g} s to {stop:g} s at {fps:g} fps is more frames than "
                       f"the {MAX_LOOKS:,} a job renders: split the show into several jobs")
    width = max(5, len(str(count - 1)))
    looks = [Look(f'frame_{k:0{width}d}', label=f't = {start + k / fps:.3f} s', dmx_t=start + k / fps)
             for k in range(count)]
    return dmx, fps, looks


def expand_looks(entries, source='<job>'):
    """Plain looks, sweeps (one look per value) and fades (one look per frame), names checked unique."""
    looks, where = [], {}
    plain = {}

    count = sum(_look_count(entry) for entry in entries)
    if count > MAX_LOOKS:
        raise JobError(f"{source}: the looks expand to {count:,} images (sweep values and fade frames); "
                       f"a job renders at most {MAX_LOOKS:,}: split the show into several jobs")

    def add(look, index):
        if len(look.name) > MAX_NAME_LENGTH:
            raise JobError(f"{source}: look {index + 1}: name {look.name[:40]!r}... has {len(look.name)} "
                           f"characters; at most {MAX_NAME_LENGTH} (it becomes a file name)")
        if not _NAME.fullmatch(look.name) or look.name.lower() in _RESERVED:
            raise JobError(f"{source}: look {index + 1}: name {look.name!r} cannot be a file name "
                           f"(letters, digits, _ . + -; not 'contact' or 'manifest')")
        if look.name in where:
            raise JobError(f"{source}: look {index + 1}: the name {look.name!r} is already used by "
                           f"look {where[look.name] + 1}")
        where[look.name] = index
        looks.append(look)

    fades = []
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise JobError(f'{source}: look {index + 1}: expected an object with "name"')
        name = entry.get('name')
        if not isinstance(name, str):
            raise JobError(f'{source}: look {index + 1}: "name" must be a string, got {name!r}')
        context = f"{source}: look {name!r}"
        unknown = sorted(set(entry) - _LOOK_KEYS)
        if unknown:
            raise JobError(f"{context}: unknown field(s) {', '.join(map(repr, unknown))}; "
                           f"allowed: {', '.join(sorted(_LOOK_KEYS))}")
        lux = _lux(entry, context)
        if 'fade' in entry:
            if set(entry) - {'name', 'fade', 'frames', 'lux'}:
                raise JobError(f'{context}: a fade has only "fade", "frames" and "lux"')
            fades.append((index, name, entry))
            continue
        if 'frames' in entry:
            raise JobError(f'{context}: "frames" belongs to a fade')
        changes = _changes(entry, context)
        if 'sweep' in entry:
            sweep = entry['sweep']
            if not isinstance(sweep, dict) or len(sweep) != 1:
                raise JobError(f'{context}: "sweep" must name one key with a list of values, '
                               f'e.g. {{"fill.field_angle": [40, 60, 80]}}')
            (key, values), = sweep.items()
            _check_target(key, context)
            if not isinstance(values, list) or not values:
                raise JobError(f"{context}: sweep {key!r} = {values!r}: expected a non-empty list of values")
            width = len(str(len(values)))
            for k, value in enumerate(values, 1):
                _check_value(value, f'{context}: sweep {key!r} value {k}')
                look = Look(f'{name}_{k:0{width}d}', dict(changes, **{key: value}),
                            label=f'{key}={_short(value)}', lux=lux)
                add(look, index)
                plain[look.name] = look
        else:
            look = Look(name, changes, label=', '.join(f'{k}={_short(v)}' for k, v in changes.items()), lux=lux)
            add(look, index)
            plain[name] = look
    for index, name, entry in fades:
        context = f"{source}: look {name!r}"
        pair, frames = entry['fade'], entry.get('frames')
        if not isinstance(pair, list) or len(pair) != 2 or not all(isinstance(p, str) for p in pair):
            raise JobError(f'{context}: "fade" must name two looks, e.g. ["preset1", "preset2"]')
        for other in pair:
            if other not in plain:
                known = ', '.join(plain) or 'none'
                raise JobError(f"{context}: fade names the look {other!r}, which is not a look of this "
                               f"job with values (looks: {known})")
        if not isinstance(frames, int) or isinstance(frames, bool) or frames < 1:
            raise JobError(f'{context}: "frames" = {_shown(frames)}: expected a whole number of frames >= 1')
        width = len(str(frames))
        for k in range(1, frames + 1):
            # Frame k of n is at t = k/n: frame 0 would be look A itself, which the job renders already.
            t = k / frames
            add(Look(f'{name}_{k:0{width}d}', fade=(pair[0], pair[1], t),
                     label=f'{pair[0]} -> {pair[1]} {t:.0%}', lux=_lux(entry, context)), index)
    return looks


def _lux(entry, context):
    """A look's ``"lux"`` options checked (:func:`mi_quadspot.lux.grid.lux_options`), or None."""
    if 'lux' not in entry:
        return None
    from ..lux.grid import LuxError, lux_options
    try:
        return lux_options(entry['lux'])
    except LuxError as error:
        raise JobError(f'{context}: {error}') from None


def _changes(entry, context):
    """A look's ``set`` and ``fixtures`` as one dict of targets (``fixtures`` becomes ``fixture@attribute``)."""
    changes = {}
    given = entry.get('set', {})
    if not isinstance(given, dict):
        raise JobError(f'{context}: "set" must map traverse keys to values')
    for key, value in given.items():
        _check_target(key, context)
        _check_value(value, f'{context}: {key!r}')
        changes[key] = value
    fixtures = entry.get('fixtures', {})
    if not isinstance(fixtures, dict):
        raise JobError(f'{context}: "fixtures" must map fixture names to attributes, e.g. {{"key": {{"dimmer": 0.5}}}}')
    for fixture, attributes in fixtures.items():
        if not isinstance(attributes, dict):
            raise JobError(f'{context}: fixtures {fixture!r}: expected attributes, e.g. {{"dimmer": 0.5}}')
        for attribute, value in attributes.items():
            key = f'{fixture}{ATTRIBUTE_SEPARATOR}{attribute}'
            _check_target(key, context)
            _check_value(value, f'{context}: {key!r}')
            if key in changes:
                raise JobError(f'{context}: {key!r} is given twice (in "set" and in "fixtures")')
            changes[key] = value
    if not changes and 'sweep' not in entry:
        raise JobError(f'{context}: a look needs "set", "fixtures", "sweep" or "fade"')
    return changes


def _look_count(entry):
    """How many images a job entry becomes, read before any is made (0 for what the checks refuse)."""
    if not isinstance(entry, dict):
        return 0
    frames = entry.get('frames')
    if 'fade' in entry and isinstance(frames, int) and not isinstance(frames, bool):
        return max(frames, 0)
    sweep = entry.get('sweep')
    if isinstance(sweep, dict) and len(sweep) == 1:
        values = next(iter(sweep.values()))
        return len(values) if isinstance(values, list) else 0
    return 1


def _shown(value, limit=60):
    """``repr(value)`` cut to ``limit`` characters: a 400-digit number or a huge list stays readable."""
    text = repr(value)
    return text if len(text) <= limit else f'{text[:limit]}... ({len(text)} characters)'


def _check_target(key, context):
    if not isinstance(key, str) or not key or key.count(ATTRIBUTE_SEPARATOR) > 1:
        raise JobError(f'{context}: {key!r} is not a traverse key or a fixture@attribute')


def _check_value(value, context):
    """Numbers (not booleans) or nested lists of them, finite."""
    if isinstance(value, bool) or not isinstance(value, (int, float, list)):
        raise JobError(f'{context} = {_shown(value)}: expected a number or a list of numbers')
    if isinstance(value, list):
        if not value:
            raise JobError(f'{context} = []: expected a number or a list of numbers')
        for item in value:
            _check_value(item, context)
    elif isinstance(value, int) and abs(value) > _MAX_EXACT_INT:
        raise JobError(f'{context} = {_shown(value)}: too large; numbers are rendered in float32 '
                       f'(at most about 3.4e38)')
    elif not math.isfinite(value):
        raise JobError(f'{context} = {value!r}: must be finite')
    elif abs(value) > FLOAT32_MAX:  # else it would reach the scene as inf ('[inf, inf, inf]')
        raise JobError(f'{context} = {value!r}: beyond single precision; numbers are rendered in '
                       f'float32 (at most {FLOAT32_MAX:.4g} in magnitude)')


def _positive_int(value, name, source, minimum=1, maximum=None):
    if (not isinstance(value, int) or isinstance(value, bool) or value < minimum
            or (maximum is not None and value > maximum)):
        allowed = f'from {minimum} to {maximum:,}' if maximum is not None else f'>= {minimum}'
        raise JobError(f'{source}: "{name}" = {_shown(value)}: expected a whole number {allowed}')
    return value


def _define(value, name, source):
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise JobError(f'{source}: defines {name!r} = {value!r}: expected a string or a number')
    return str(value)


def _short(value):
    return json.dumps(value, separators=(',', ':'))
