"""DMX snapshots and recordings: files of universe states, read into ``{universe: 512 bytes}`` at any time.

Snapshot (JSON): an object mapping universe numbers, as strings from 1, to
lists of up to 512 channel values 0-255; missing channels are 0::

    {"1": [0, 255, 128], "2": [255]}

Recording (text, UTF-8), written by ``quadspot dmx record``::

    # quadspot-dmx 1
    # source sacn 127.0.0.1 universes 1-4
    0.000000 1 00ff80...
    0.022727 1 00fe80...

The first line is the format's signature and version; other ``#`` lines are
comments. Each data line is ``t universe hex``: ``t`` seconds (a decimal,
non-decreasing from line to line), the universe (from 1; Art-Net's
Port-Address 0 is universe 1), and the universe's channel values as 2 hex
digits each, channel 1 first, up to 512 values (1024 digits; missing trailing
channels are 0). A line holds the whole universe as it was at ``t``; the
state at any time is each universe's last line at or before it
(:meth:`Recording.state_at`); a universe before its first line is absent
(its fixtures keep their Defaults).

Errors name the file and the line (or universe), the index and the value.
"""

import bisect
import json
import math
from pathlib import Path

from .decode import DMXInputError, universe_buffer
from .patch import UNIVERSE_SIZE

__all__ = ['Snapshot', 'Recording', 'RecordingWriter', 'read_snapshot', 'parse_snapshot', 'read_recording', 'read_dmx', 'frames', 'frame_count', 'SIGNATURE',
           'MAX_UNIVERSE']

SIGNATURE = '# quadspot-dmx 1'

#: The highest universe (E1.31's 63999; Art-Net's 32768 Port-Addresses fit below it).
MAX_UNIVERSE = 63999


def _universe(text, where):
    try:
        number = int(text)
    except (TypeError, ValueError):
        number = None
    if number is None or not 1 <= number <= MAX_UNIVERSE or str(text).strip() != str(number):
        raise DMXInputError(f'{where}: universe {text!r} is not a number 1-{MAX_UNIVERSE}')
    return number


class Snapshot:
    """One DMX state: ``{universe: numpy.uint8[512]}``, the same at every time."""

    def __init__(self, universes, path=None):
        self.universes, self.path = universes, path
        self.start, self.duration = 0.0, 0.0

    def state_at(self, t=0.0):  # noqa: ARG002  a snapshot holds at every time
        return dict(self.universes)


def read_snapshot(path):
    """A :class:`Snapshot` from a JSON file (see the module docstring); DMXInputError names what is wrong."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as error:
        raise DMXInputError(f"'{path}': not a DMX snapshot (JSON): {error}") from error
    return parse_snapshot(text, f"'{path}'", str(path))


def parse_snapshot(text, where='the snapshot', path=None):
    """A :class:`Snapshot` from JSON ``text`` (str or UTF-8 bytes: a file's, or a ``POST /dmx`` body of
    ``quadspot live``); DMXInputError starts with ``where`` and names the universe, index and value."""
    try:
        data = json.loads(text.decode('utf-8') if isinstance(text, (bytes, bytearray)) else text)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as error:
        raise DMXInputError(f"{where}: not a DMX snapshot (JSON): {error}") from error
    if not isinstance(data, dict):
        raise DMXInputError(f"{where}: a DMX snapshot is a JSON object of universes, not "
                            f"{type(data).__name__}")
    universes = {}
    for key, values in data.items():
        number = _universe(key, where)
        if not isinstance(values, list):
            raise DMXInputError(f"{where}: universe {key}: a list of channel values 0-255, not "
                                f"{type(values).__name__}")
        universes[number] = universe_buffer(values, f"{where}: universe {key}")
    return Snapshot(universes, path)


class Recording:
    """A DMX show: per universe, the times (s) and the universe's 512 values at each."""

    def __init__(self, path=None):
        self.path = path
        self.times, self.frames = {}, {}        # universe -> [t], [numpy.uint8[512]]

    def add(self, t, universe, data):
        """Append universe ``universe``'s state ``data`` at time ``t`` (not before its last one)."""
        times = self.times.setdefault(universe, [])
        if times and t < times[-1]:
            raise DMXInputError(f'universe {universe}: time {t} is before the last one, {times[-1]}')
        times.append(float(t))
        self.frames.setdefault(universe, []).append(universe_buffer(data, f'universe {universe}'))

    @property
    def universes(self):
        return sorted(self.times)

    @property
    def start(self):
        return min((t[0] for t in self.times.values()), default=0.0)

    @property
    def duration(self):
        return max((t[-1] for t in self.times.values()), default=0.0) - self.start

    def state_at(self, t):
        """``{universe: numpy.uint8[512]}``: each universe's last state at or before ``t`` seconds."""
        state = {}
        for universe, times in self.times.items():
            i = bisect.bisect_right(times, t) - 1
            if i >= 0:
                state[universe] = self.frames[universe][i]
        return state

    def lines(self):
        """The data lines in time order (universe order within one time)."""
        rows = sorted((t, u, i) for u, times in self.times.items() for i, t in enumerate(times))
        for t, u, i in rows:
            yield _line(t, u, self.frames[u][i])

    def write(self, path, comment=None):
        """Write the recording (see the module docstring) to ``path``."""
        with open(path, 'w', encoding='utf-8') as out:
            out.write(SIGNATURE + '\n')
            if comment:
                out.write(f'# {comment}\n')
            out.writelines(self.lines())


def _line(t, universe, data):
    """One data line of a recording: ``t universe hex``."""
    return f'{t:.6f} {universe} {bytes(data).hex()}\n'


class RecordingWriter:
    """A recording written line by line as states arrive (a long show never sits in memory).

    Parameter ``path`` (the file), ``comment`` (a ``#`` line after the
    signature). :meth:`add` as :meth:`Recording.add`; :attr:`universes`,
    :attr:`lines`, :attr:`duration` describe what was written; :meth:`close` ends it.
    """

    def __init__(self, path, comment=None):
        self.path, self.handle = str(path), open(path, 'w', encoding='utf-8')
        self.handle.write(SIGNATURE + '\n' + (f'# {comment}\n' if comment else ''))
        self.lines, self.first, self.last, self.seen = 0, None, None, set()

    def add(self, t, universe, data):
        if self.last is not None and t < self.last:
            raise DMXInputError(f'universe {universe}: time {t} is before the last line, {self.last}')
        self.handle.write(_line(t, universe, universe_buffer(data, f'universe {universe}')))
        self.lines += 1
        self.first = t if self.first is None else self.first
        self.last = t
        self.seen.add(universe)

    @property
    def universes(self):
        return sorted(self.seen)

    @property
    def duration(self):
        return 0.0 if self.first is None else self.last - self.first

    def close(self):
        self.handle.close()


def read_recording(path):
    """A :class:`Recording` from a recording file; DMXInputError names the file, line and value."""
    path = Path(path)
    recording = Recording(str(path))
    try:
        handle = open(path, encoding='utf-8')
    except OSError as error:
        raise DMXInputError(f"'{path}': {error}") from error
    with handle:
        last = -math.inf
        try:
            for number, line in enumerate(handle, start=1):
                text = line.strip()
                if number == 1:
                    if text != SIGNATURE:
                        raise DMXInputError(f"'{path}' line 1: not a DMX recording (expected "
                                            f"{SIGNATURE!r}, found {text[:40]!r})")
                    continue
                if not text or text.startswith('#'):
                    continue
                where = f"'{path}' line {number}"
                parts = text.split()
                if len(parts) != 3:
                    raise DMXInputError(f'{where}: expected "t universe hex", found {len(parts)} fields')
                try:
                    t = float(parts[0])
                except ValueError:
                    t = math.nan
                if not math.isfinite(t) or t < last:
                    raise DMXInputError(f'{where}: time {parts[0]!r} is not a number at or after the '
                                        f'previous line ({last:g} s)')
                last = t
                universe = _universe(parts[1], where)
                digits = parts[2]
                if len(digits) % 2 or len(digits) > 2 * UNIVERSE_SIZE:
                    raise DMXInputError(f'{where}: {len(digits)} hex digits; a universe is up to 1024 '
                                        f'(2 per channel)')
                try:
                    data = bytes.fromhex(digits)
                except ValueError:
                    bad = next(i for i in range(0, len(digits), 2) if not _is_hex(digits[i:i + 2]))
                    raise DMXInputError(f'{where}: universe {universe}: channel value [{bad // 2}] = '
                                        f'{digits[bad:bad + 2]!r} is not two hex digits') from None
                recording.add(t, universe, data)
        except UnicodeDecodeError as error:
            raise DMXInputError(f"'{path}': not a DMX recording (not UTF-8 text: {error})") from error
    return recording


def _is_hex(pair):
    return len(pair) == 2 and all(c in '0123456789abcdefABCDEF' for c in pair)


def read_dmx(path):
    """A :class:`Snapshot` (``.json``) or :class:`Recording` (a file starting with the signature)."""
    path = Path(path)
    if not path.is_file():
        raise DMXInputError(f"'{path}' does not exist" if not path.exists() else f"'{path}' is a folder")
    with open(path, 'rb') as handle:
        head = handle.read(len(SIGNATURE))
    if head == SIGNATURE.encode():
        return read_recording(path)
    return read_snapshot(path)


def frames(source, fps, start=None, stop=None):
    """``[(t, state)]`` of a snapshot or recording sampled at ``fps`` from ``start`` to ``stop`` (s)."""
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise DMXInputError(f'fps = {fps!r} must be a positive number')
    start = source.start if start is None else float(start)
    stop = source.start + source.duration if stop is None else float(stop)
    return [(start + i / fps, source.state_at(start + i / fps)) for i in range(frame_count(start, stop, fps))]


def frame_count(start, stop, fps):
    """How many frames :func:`frames` samples from ``start`` to ``stop`` (s) at ``fps``: both ends included."""
    return max(int(math.floor((stop - start) * fps + 1e-9)) + 1, 1)

