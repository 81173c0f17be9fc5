"""DMX universes to GDTF values: per fixture, geometry and attribute, the DMX value, channel function and physical value.

A :class:`Decoder` compiles a :class:`~.patch.Patch` once into flat NumPy
tables (a channel's byte slots, every channel function's DMX range, physical
range and mode master, every channel set's range); :meth:`Decoder.decode`
then turns a frame of universe buffers into a :class:`Frame` with a handful
of array operations, whatever the number of fixtures (3000 fixtures decode in
a few milliseconds: ``benchmarks/bench_dmx.py``).

Rules:

* value = coarse * 256^(n-1) + fine * 256^(n-2) + ultra (n bytes, GDTF
  ``Offset`` order), in the channel's resolution;
* the active channel function is the first (lowest DMXFrom) whose DMX range
  holds the value and whose mode master, if any, holds a value in
  ``[ModeFrom, ModeTo]``;
* physical = PhysicalFrom + (value - DMXFrom) / (DMXTo - DMXFrom) *
  (PhysicalTo - PhysicalFrom), linear over the function's DMX range
  (PhysicalFrom for a one-value range);
* the channel set is the function's set whose range holds the value;
* a universe missing from the frame (never received) leaves its channels at
  their GDTF Defaults, with one warning naming the universe and its fixtures;
  so does a channel that is not patched (no address for its break).
"""

from dataclasses import dataclass

import numpy as np

from .patch import MAX_BYTES, UNIVERSE_SIZE

__all__ = ['Decoder', 'Frame', 'Value', 'universe_buffer', 'DMXInputError']


class DMXInputError(ValueError):
    """A universe buffer that is not up to 512 values 0-255."""


def universe_buffer(values, what='universe'):
    """A 512-byte ``numpy.uint8`` buffer of ``values`` (bytes or a sequence of ints 0-255, up to 512;
    missing channels 0). Raises DMXInputError naming ``what``, the index and the value."""
    if isinstance(values, (bytes, bytearray, memoryview)):
        data = np.frombuffer(bytes(values), dtype=np.uint8)
    else:
        data = np.asarray(values)
        if data.dtype != np.uint8:
            values = list(values)
            for index, v in enumerate(values):
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 0 <= v <= 255:
                    raise DMXInputError(f'{what}: channel value [{index}] = {v!r} is not an integer '
                                        f'0-255')
            data = np.asarray(values, dtype=np.uint8)
    if data.ndim != 1 or data.size > UNIVERSE_SIZE:
        raise DMXInputError(f'{what}: {data.size} channel values; a universe has at most 512')
    out = np.zeros(UNIVERSE_SIZE, dtype=np.uint8)
    out[:data.size] = data
    return out


@dataclass
class Value:
    """A decoded channel: DMX value (channel resolution), physical value, function and set (or None)."""
    dmx: int
    physical: float
    function: object           # patch.ChannelFunction or None (a value below every function)
    set: object                # patch.ChannelSet or None
    channel: object            # patch.Channel
    default: bool              # True where the value is the channel's Default (no data)

    @property
    def attribute(self):
        """The attribute of the active function (``Shutter1Strobe`` on a ``Shutter1`` channel)."""
        return self.function.attribute if self.function is not None else self.channel.attribute

    def listing(self):
        return {'dmx': self.dmx, 'physical': self.physical if np.isfinite(self.physical) else None,
                'function': self.function.name if self.function is not None else None,
                'set': self.set.name if self.set is not None else None}


class Frame:
    """A decoded DMX frame: flat arrays over the patch's channels, and per-fixture views."""

    def __init__(self, decoder, value, function, physical, channel_set, missing):
        self.decoder = decoder
        self.value, self.function, self.physical, self.set = value, function, physical, channel_set
        self.missing = missing         # universes of the patch that the frame did not have
        self.warnings = [f'universe {u} never arrived: {", ".join(decoder.fixtures_on(u))} keep '
                         f'their GDTF Defaults' for u in missing]

    def channel(self, index):
        d = self.decoder
        f, s = int(self.function[index]), int(self.set[index])
        return Value(int(self.value[index]), float(self.physical[index]),
                     d.functions[f] if f >= 0 else None, d.sets[s] if s >= 0 else None,
                     d.channels[index], not bool(d.live[index]) or d.channel_universe[index] in self.missing)

    def fixture(self, key):
        """``{geometry: {attribute: Value}}`` of a fixture (its index in the patch or its uuid), keyed by
        each channel's (first LogicalChannel's) attribute."""
        d = self.decoder
        index = d.index[key] if isinstance(key, str) else key
        out = {}
        for k in range(d.first[index], d.first[index + 1]):
            v = self.channel(k)
            out.setdefault(v.channel.geometry, {})[v.channel.attribute] = v
        return out


class Decoder:
    """The patch compiled for decoding; :meth:`decode` a frame of universes."""

    def __init__(self, patch):
        self.patch = patch
        self.universes = patch.universes
        slot_base = {u: i * UNIVERSE_SIZE for i, u in enumerate(self.universes)}
        zero = len(self.universes) * UNIVERSE_SIZE     # an always-zero byte: the unused slots
        self.channels, self.functions, self.sets = [], [], []
        self.index, self.first = {}, [0]
        slots, shifts, defaults, universes, live = [], [], [], [], []
        f_rows, s_rows = [], []
        for i, fixture in enumerate(patch.fixtures):
            self.index[fixture.uuid] = i
            base = len(self.channels)
            for c in fixture.channels:
                k = len(self.channels)
                self.channels.append(c)
                row = [zero] * MAX_BYTES
                if c.universe is not None:
                    for b, a in enumerate(c.addresses):
                        row[b] = slot_base[c.universe] + a - 1
                slots.append(row)
                shifts.append([8 * (c.bytes - 1 - b) if b < c.bytes else 0 for b in range(MAX_BYTES)])
                defaults.append(c.default)
                universes.append(c.universe if c.universe is not None else -1)
                live.append(c.universe is not None)
                for f in c.functions:
                    fi = len(self.functions)
                    self.functions.append(f)
                    master = base + f.master_index if f.master_index >= 0 else -1
                    f_rows.append((k, f.dmx_from, f.dmx_to, f.physical_from, f.physical_to, master,
                                   f.mode_from if master >= 0 else 0, f.mode_to if master >= 0 else 0))
                    for s in f.sets:
                        self.sets.append(s)
                        s_rows.append((k, fi, s.dmx_from, s.dmx_to))
            self.first.append(len(self.channels))
        self.size = zero + 1
        self.slots = np.array(slots, dtype=np.intp).reshape(-1, MAX_BYTES)
        self.shifts = np.array(shifts, dtype=np.int64).reshape(-1, MAX_BYTES)
        self.defaults = np.array(defaults, dtype=np.int64)
        self.channel_universe = np.array(universes, dtype=np.int64)
        self.live = np.array(live, dtype=bool)
        f = np.array(f_rows, dtype=np.float64).reshape(-1, 8)
        self.f_channel = f[:, 0].astype(np.intp)
        self.f_from, self.f_to = f[:, 1].astype(np.int64), f[:, 2].astype(np.int64)
        self.f_phys_from, self.f_phys_to = f[:, 3], f[:, 4]
        self.f_master = f[:, 5].astype(np.intp)
        self.f_has_master = self.f_master >= 0
        self.f_master_safe = np.where(self.f_has_master, self.f_master, 0)
        self.f_mode_from, self.f_mode_to = f[:, 6].astype(np.int64), f[:, 7].astype(np.int64)
        span = (self.f_to - self.f_from).astype(np.float64)
        # Eq. of the module docstring; a one-value range is its PhysicalFrom.
        self.f_slope = np.divide(self.f_phys_to - self.f_phys_from, span, out=np.zeros_like(span),
                                 where=span > 0)
        s = np.array(s_rows, dtype=np.int64).reshape(-1, 4)
        self.s_channel, self.s_function, self.s_from, self.s_to = s[:, 0], s[:, 1], s[:, 2], s[:, 3]
        self.universe_index = {u: i for i, u in enumerate(self.universes)}
        self.channel_uidx = np.array([self.universe_index.get(u, len(self.universes)) for u in universes],
                                     dtype=np.intp)

    def fixtures_on(self, universe):
        """Names of the fixtures with a channel on ``universe``."""
        names = [f'{f.name} ({f.uuid})' for f in self.patch.fixtures
                 if any(c.universe == universe for c in f.channels)]
        return names if len(names) <= 4 else names[:3] + [f'{len(names) - 3} more']

    def decode(self, universes):
        """A :class:`Frame` from ``{universe: 512-byte buffer}`` (see :func:`universe_buffer`).

        Universes that the patch does not use are ignored; universes it uses
        and that are missing give their channels the Defaults.
        """
        flat = np.zeros(self.size, dtype=np.uint8)
        present = np.zeros(len(self.universes), dtype=bool)
        for u, data in universes.items():
            i = self.universe_index.get(int(u))
            if i is None:
                continue
            data = data if isinstance(data, np.ndarray) and data.dtype == np.uint8 and \
                data.size == UNIVERSE_SIZE else universe_buffer(data, f'universe {u}')
            flat[i * UNIVERSE_SIZE:(i + 1) * UNIVERSE_SIZE] = data
            present[i] = True
        raw = (flat[self.slots].astype(np.int64) << self.shifts).sum(axis=1)
        # An unpatched channel's universe index is the extra, never present, last entry.
        has_data = np.append(present, False)[self.channel_uidx]
        value = np.where(has_data, raw, self.defaults)
        v = value[self.f_channel]
        active = (v >= self.f_from) & (v <= self.f_to)
        mv = value[self.f_master_safe]
        active &= ~self.f_has_master | ((mv >= self.f_mode_from) & (mv <= self.f_mode_to))
        n = len(self.channels)
        function = np.full(n, np.iinfo(np.intp).max, dtype=np.intp)
        index = np.flatnonzero(active)
        np.minimum.at(function, self.f_channel[index], index)
        function[function == np.iinfo(np.intp).max] = -1
        ok = function >= 0
        fk = np.where(ok, function, 0)
        physical = np.where(ok, self.f_phys_from[fk] + (value - self.f_from[fk]) * self.f_slope[fk], np.nan) \
            if len(self.functions) else np.full(n, np.nan)
        channel_set = np.full(n, -1, dtype=np.intp)
        if len(self.sets):
            sv = value[self.s_channel]
            s_active = (function[self.s_channel] == self.s_function) & (sv >= self.s_from) & (sv <= self.s_to)
            hits = np.flatnonzero(s_active)
            channel_set[self.s_channel[hits]] = hits  # sets of one function do not overlap
        missing = [u for u, p in zip(self.universes, present) if not p]
        return Frame(self, value, function, physical, channel_set, missing)
