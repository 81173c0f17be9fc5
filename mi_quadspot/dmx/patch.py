"""The DMX patch of an MVR plot: every fixture's addresses and, from its GDTF mode, every DMX channel.

:func:`read_patch` reads the plot's fixtures with pymvr (found by the same
scene walk as :func:`mi_quadspot.stage.read_mvr`, so a fixture has the same
``uuid`` and ``name`` as its :class:`~mi_quadspot.stage.StageBeam` objects)
and each GDTF through pygdtf, once per plot, with only the DMX modes the plot
uses (the other ``<DMXMode>`` elements are removed before pygdtf reads the
description: the Robe iSpiiderX's ten modes cost 1.5 s, one costs 0.2 s).

GDTF rules (DIN SPEC 15800:2022, GDTF 1.2):

* A ``DMXChannel``'s ``Offset="1,2"`` lists its bytes, coarse first (1 to 3
  bytes: 8, 16, 24 bit); the value is ``coarse * 256 + fine`` (and so on), in
  the channel's resolution. Offsets count from the start of the channel's
  ``DMXBreak``; GeometryReferences (multi-cell fixtures) copy the channels of
  the referenced geometry, shifted by the reference's ``Break`` ``DMXOffset``
  (pygdtf expands them: ``channel.geometry`` is then the reference's name).
* A DMX value ``v/n`` (n bytes) in a channel of ``m`` bytes is converted by
  byte mirroring (``255/1`` in 16 bit is 65535), or by byte shifting when
  written ``v/ns`` (``255/1s`` is 65280); pygdtf drops the ``s``, so it is
  applied to the XML before pygdtf reads it (:func:`_shift_values`).
* A channel function runs from its ``DMXFrom`` to the next function's
  ``DMXFrom`` - 1 (or the channel's maximum) among the functions of the same
  logical channel with the same mode master (``ModeMaster``, ``ModeFrom``,
  ``ModeTo``); channel sets likewise within their function. Functions with a
  mode master are active only while the master channel's value lies in
  ``[ModeFrom, ModeTo]``.
* MVR ``<Address break="k">`` is the fixture's address for GDTF ``DMXBreak``
  ``k + 1`` (MVR counts breaks from 0, GDTF from 1); a fixture with a single
  address and a single break takes that address whatever its break number.
  The address ``U.A`` or the absolute address ``(U - 1) * 512 + A`` gives
  ``universe`` (from 1) and ``address`` (1-512), as pymvr reads it.

Beams and geometries: :attr:`FixturePatch.beams` lists the fixture's beams in
the order of the stage reader's walk (:meth:`mi_quadspot.stage.gdtf.FixtureType.walk`),
so the k-th entry is the fixture's k-th :class:`~mi_quadspot.stage.StageBeam`
(same ``label``: ``Lens``, or ``Pixel1/Lens1`` behind a GeometryReference),
each with the names of the geometries on its chain, GeometryReferences
included. A channel drives a beam when its geometry is on that chain: the
iSpiiderX's ``Pixel1`` channels drive the beam behind ``Pixel1`` only, its
``Base`` dimmer every cell.
"""

import io
import math
import re
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field

import numpy as np
import pygdtf

from ..stage import gdtf as stage_gdtf
from ..stage import mvr as stage_mvr

__all__ = ['read_patch', 'read_gdtf', 'Patch', 'FixturePatch', 'Channel', 'ChannelFunction',
           'ChannelSet', 'GDTFType', 'PatchError', 'dmx_value', 'MAX_BYTES']

#: The widest DMX channel decoded: coarse, fine, ultra (24 bit).
MAX_BYTES = 3

UNIVERSE_SIZE = 512


class PatchError(ValueError):
    """A plot or GDTF whose patch cannot be read."""


def dmx_value(value, byte_count, channel_bytes, shift=False):
    """A GDTF DMX value ``value/byte_count`` in a channel of ``channel_bytes`` bytes.

    Byte mirroring (GDTF's default): the value's bytes repeated to the
    channel's length, so ``255/1`` is 65535 in 16 bit and ``128/1`` is 32896;
    byte shifting (``v/ns``): ``value << 8 (channel_bytes - byte_count)``. A
    value wider than the channel keeps its top bytes.
    """
    value, byte_count = int(value), max(1, int(byte_count))
    if byte_count >= channel_bytes:
        return value >> (8 * (byte_count - channel_bytes))
    if shift:
        return value << (8 * (channel_bytes - byte_count))
    data = value.to_bytes(byte_count, 'big', signed=False) if value < 256 ** byte_count else \
        (256 ** byte_count - 1).to_bytes(byte_count, 'big')
    return int.from_bytes((data * channel_bytes)[:channel_bytes], 'big')


@dataclass
class ChannelSet:
    """A named range of a channel function (``Open``, a wheel slot); DMX in the channel's resolution."""
    name: str
    dmx_from: int
    dmx_to: int
    physical_from: float
    physical_to: float
    wheel_slot: int            # 1-based WheelSlotIndex, 0 where none


@dataclass
class ChannelFunction:
    """One ``ChannelFunction``: its DMX range (channel resolution), physical range and links."""
    name: str
    attribute: str
    dmx_from: int
    dmx_to: int
    default: int
    physical_from: float
    physical_to: float
    logical: str               # the LogicalChannel's attribute
    wheel: str = None
    emitter: str = None
    filter: str = None
    dmx_profile: str = None
    mode_master: str = None    # the master DMXChannel's name (geometry_attribute)
    master_index: int = -1     # the master's index in the fixture's channel list, -1 where none
    mode_from: int = 0
    mode_to: int = 0
    sets: list = field(default_factory=list)


@dataclass
class Channel:
    """One ``DMXChannel`` of a fixture, patched: its bytes' universe and address, and its functions."""
    name: str                  # GDTF's geometry_attribute of the template channel
    geometry: str              # the geometry it drives (the reference's name for a cell)
    attribute: str             # the first LogicalChannel's attribute
    dmx_break: int
    offsets: tuple             # within the break, coarse first
    bytes: int
    default: int               # channel resolution
    functions: list
    universe: int = None       # None: unpatched (no address for its break), Defaults only
    addresses: tuple = ()      # 1-512 per byte, coarse first

    @property
    def maximum(self):
        return 256 ** self.bytes - 1

    def listing(self):
        return {'name': self.name, 'attribute': self.attribute, 'geometry': self.geometry,
                'break': self.dmx_break, 'offsets': list(self.offsets), 'universe': self.universe,
                'addresses': list(self.addresses), 'default': self.default,
                'functions': [{'name': f.name, 'attribute': f.attribute, 'dmx_from': f.dmx_from,
                               'dmx_to': f.dmx_to, 'physical_from': f.physical_from,
                               'physical_to': f.physical_to,
                               **({'mode_master': f.mode_master, 'mode_from': f.mode_from,
                                   'mode_to': f.mode_to} if f.mode_master else {}),
                               **({'wheel': f.wheel} if f.wheel else {}),
                               'sets': [s.name for s in f.sets]} for f in self.functions]}


@dataclass
class GDTFType:
    """A GDTF read for a plot: pygdtf's fixture type (the used modes only) and what light needs."""
    spec: str
    name: str
    gdtf: object               # pygdtf.FixtureType
    archive: object            # zipfile.ZipFile or None (a bare description.xml)
    wheels: dict               # wheel name -> list of slots (pygdtf WheelSlot), slot 1 first
    emitters: dict             # emitter name -> (x, y, Y)
    filters: dict              # filter name -> (x, y, Y)
    dmx_profiles: dict         # profile name -> [(dmx fraction, cfc0, cfc1, cfc2, cfc3)]

    def media(self, name):
        """The bytes of a wheel slot's ``MediaFileName`` image (``wheels/NAME.png``), or None."""
        if self.archive is None or not name:
            return None
        names = self.archive.namelist()
        for candidate in (f'wheels/{name}', f'wheels/{name}.png', name):
            if candidate in names:
                return self.archive.read(candidate)
        return None


@dataclass
class FixturePatch:
    """A fixture of the plot with its DMX channels (keyed as the stage reader keys its beams)."""
    name: str
    uuid: str
    fixture_id: str
    gdtf: str
    mode: str
    addresses: dict            # GDTF DMXBreak -> (universe, address)
    channels: list
    beams: list                # [(beam label, set of geometry names on its chain)], stage order
    type: GDTFType = None
    warnings: list = field(default_factory=list)

    def channels_of(self, beam):
        """The channels driving the fixture's beam number ``beam`` (the order of its StageBeams)."""
        path = self.beams[beam][1]
        return [c for c in self.channels if c.geometry in path]

    def listing(self):
        first = self.addresses.get(min(self.addresses)) if self.addresses else None
        return {'fixture': self.name, 'uuid': self.uuid, 'fixture_id': self.fixture_id,
                'gdtf': self.gdtf, 'mode': self.mode,
                'universe': first[0] if first else None, 'address': first[1] if first else None,
                'addresses': {str(k): f'{u}.{a}' for k, (u, a) in sorted(self.addresses.items())},
                'beams': [label for label, _ in self.beams], 'channels': [c.listing() for c in self.channels],
                'warnings': self.warnings}


@dataclass
class Patch:
    """The plot's patch: fixtures in scene order, the fixtures skipped (with why) and warnings."""
    path: str
    fixtures: list
    skipped: list
    warnings: list

    @property
    def universes(self):
        """The universes the patched channels use, sorted."""
        return sorted({c.universe for f in self.fixtures for c in f.channels if c.universe is not None})

    def by_uuid(self):
        return {f.uuid: f for f in self.fixtures}

    def listing(self):
        return {'plot': self.path, 'universes': self.universes,
                'fixtures': [f.listing() for f in self.fixtures],
                'skipped': [s.listing() for s in self.skipped], 'warnings': self.warnings}


# ---------------------------------------------------------------------------
# GDTF.
# ---------------------------------------------------------------------------

_SHIFTED = re.compile(r'^\s*(\d+)\s*/\s*(\d+)\s*s\s*$')


def _shift_values(root):
    """Rewrite ``v/ns`` (byte shifting) values of each DMXChannel into its own resolution."""
    for channel in root.iter('DMXChannel'):
        offsets = [o for o in (channel.get('Offset') or '').split(',') if o.strip()]
        width = max(1, len(offsets))
        for element in channel.iter():
            for key in ('DMXFrom', 'Default', 'Highlight'):
                match = _SHIFTED.match(element.get(key) or '')
                if match:
                    value = dmx_value(int(match[1]), int(match[2]), width, shift=True)
                    element.set(key, f'{value}/{width}')


def _description(data):
    """``(root element, archive or None)`` of GDTF archive bytes or a description.xml path
    (the stage reader's bounded read)."""
    try:
        return stage_gdtf.read_description(data)
    except stage_gdtf.GDTFError as error:
        raise PatchError(str(error)) from error


def _xyY(color):
    try:
        return float(color.x), float(color.y), float(color.Y)
    except (TypeError, ValueError, AttributeError):
        return None


def read_gdtf(data, modes=None, spec=''):
    """A :class:`GDTFType` from GDTF archive bytes or a ``description.xml`` path.

    Parameter ``modes`` (iterable of str or None): the DMX modes to keep
    (None: all); a name that is not in the file is ignored here (the caller
    falls back to the first mode, which is kept whenever a name is missing).
    Raises PatchError when the file cannot be read.
    """
    root, archive = _description(data)
    ft_node = root.find('FixtureType')
    if ft_node is None:
        raise PatchError('description.xml has no <FixtureType>')
    stage_gdtf.keep_modes(root, modes)  # the stage reader's one mechanism
    _shift_values(ft_node)
    try:
        gdtf = pygdtf.FixtureType(dsc_file=io.BytesIO(ElementTree.tostring(root)))
    except Exception as error:  # noqa: BLE001  pygdtf raises whatever a broken file makes it hit
        raise PatchError(f'cannot read the GDTF: {type(error).__name__}: {error}') from error
    wheels = {w.name: list(w.wheel_slots) for w in gdtf.wheels}
    emitters = {e.name: _xyY(e.color) for e in gdtf.emitters}
    filters = {f.name: _xyY(f.color) for f in gdtf.filters}
    profiles = {p.name: [(pt.dmx_percentage, pt.cfc0, pt.cfc1, pt.cfc2, pt.cfc3) for pt in p.points]
                for p in gdtf.dmx_profiles}
    name = ' '.join(x for x in (gdtf.manufacturer, gdtf.long_name or gdtf.name) if x)
    return GDTFType(spec, name, gdtf, archive, wheels, emitters, filters, profiles)


def _link(node_link):
    text = getattr(node_link, 'str_link', None)
    return None if text in (None, '', 'None') else str(text)


def _number(value, default):
    value = getattr(value, 'value', value)
    try:
        value = float(value)
    except (TypeError, ValueError):
        return default
    return value if math.isfinite(value) else default


def _ranges(items, maximum, key=lambda item: item[0]):
    """Each item's DMX end: the next item's start - 1, the last one's the channel maximum."""
    ordered = sorted(items, key=key)
    ends = [key(nxt) - 1 for nxt in ordered[1:]] + [maximum]
    return list(zip(ordered, ends))


def _channel_functions(channel, width):
    """The :class:`ChannelFunction` list of a pygdtf DMXChannel, DMX ranges in ``width`` bytes."""
    maximum = 256 ** width - 1
    functions = []
    for logical in channel.logical_channels:
        groups = {}
        for f in logical.channel_functions:
            master = _link(f.mode_master)
            master = master.split('.')[0] if master else None
            key = (master, f.mode_from.value, f.mode_from.byte_count, f.mode_to.value, f.mode_to.byte_count)
            groups.setdefault(key, []).append(f)
        for (master, mf, mfb, mt, mtb), members in groups.items():
            starts = [(dmx_value(f.dmx_from.value, f.dmx_from.byte_count, width), f) for f in members]
            for (start, f), end in _ranges(starts, maximum):
                sets = []
                set_starts = [(dmx_value(s.dmx_from.value, s.dmx_from.byte_count, width), s)
                              for s in f.channel_sets]
                for (s_start, s), s_end in _ranges(set_starts, end):
                    if s_start > end or s_start < start:
                        continue  # a set outside its function's range is never reached
                    sets.append(ChannelSet(s.name or '', s_start, min(s_end, end),
                                           _number(s.physical_from, math.nan),
                                           _number(s.physical_to, math.nan), int(s.wheel_slot_index)))
                functions.append(ChannelFunction(
                    name=f.name or '', attribute=str(f.attribute.str_link or 'NoFeature'),
                    dmx_from=start, dmx_to=end,
                    default=dmx_value(f.default.value, f.default.byte_count, width),
                    physical_from=_number(f.physical_from, 0.0), physical_to=_number(f.physical_to, 1.0),
                    logical=str(logical.attribute.str_link or 'NoFeature'),
                    wheel=_link(f.wheel), emitter=_link(f.emitter), filter=_link(f.filter),
                    dmx_profile=_link(f.dmx_profile), mode_master=master,
                    # the master's resolution is resolved when the fixture is patched
                    mode_from=(mf, mfb) if master else 0, mode_to=(mt, mtb) if master else 0,
                    sets=sets))
    return functions


def mode_channels(gdtf_type, mode):
    """The unpatched :class:`Channel` list of ``mode`` (offsets within their breaks)."""
    dmx_mode = gdtf_type.gdtf.dmx_modes.get_mode_by_name(mode)
    channels = []
    for c in dmx_mode.dmx_channels if dmx_mode is not None else []:
        if not c.offset:
            continue  # a virtual channel (no DMX)
        offsets = tuple(int(o) for o in c.offset)
        width = len(offsets)
        if width > MAX_BYTES:
            offsets, width = offsets[:MAX_BYTES], MAX_BYTES
        logical = c.logical_channels[0]
        channels.append(Channel(
            name=c.name or '', geometry=c.geometry or '', attribute=str(logical.attribute.str_link),
            dmx_break=int(c.dmx_break) if str(c.dmx_break).isdigit() else 1, offsets=offsets,
            bytes=width, default=dmx_value(c.default.value, c.default.byte_count, width),
            functions=_channel_functions(c, width)))
    # The master of a mode-dependent function is a DMXChannel of the same cell where the mode has one.
    by_name, index_of = {}, {id(c): i for i, c in enumerate(channels)}
    for c in channels:
        by_name.setdefault(c.name, []).append(c)
    for c in channels:
        for f in c.functions:
            if f.mode_master is None:
                continue
            candidates = by_name.get(f.mode_master) or [
                m for m in channels if f'{m.geometry}_{m.attribute}' == f.mode_master]
            master = next((m for m in candidates if m.geometry == c.geometry), None) or \
                (candidates[0] if candidates else None)
            if master is None:
                f.mode_master, f.mode_from, f.mode_to = None, 0, 0
                continue
            f.master_index = index_of[id(master)]
            f.mode_master = f'{master.geometry}_{master.attribute}'  # the instance: a cell's own master
            f.mode_from = dmx_value(f.mode_from[0], f.mode_from[1], master.bytes)
            f.mode_to = dmx_value(f.mode_to[0], f.mode_to[1], master.bytes)
    return channels


def _beam_paths(gdtf_type, mode):
    """``[(beam label, set of geometry names on its chain)]`` of ``mode``, in the stage reader's order.

    The order and labels are those of :meth:`mi_quadspot.stage.gdtf.FixtureType.walk` (depth first,
    GeometryReferences expanded, ``Ref/Beam`` where a reference names a Beam); the names also hold
    every GeometryReference passed, which the stage chain does not keep (its link carries the
    referenced geometry's name), so that each cell's channels find their beam.
    """
    geometries = gdtf_type.gdtf.geometries
    dmx_mode = gdtf_type.gdtf.dmx_modes.get_mode_by_name(mode)
    root = geometries.get_geometry_by_name(dmx_mode.geometry) if dmx_mode is not None else None
    found = []

    def walk(geometry, names, seen, label=None):
        name = geometry.name or ''
        if isinstance(geometry, pygdtf.GeometryReference):
            target = geometries.get_geometry_by_name(geometry.geometry) if geometry.geometry else None
            if target is not None and id(target) not in seen:
                walk(target, names | {name}, seen | {id(target)}, label=name)
            return
        here = names | {name}
        if isinstance(geometry, pygdtf.GeometryBeam):
            found.append((f'{label}/{name}' if label else name, here))
        for child in getattr(geometry, 'geometries', None) or []:
            walk(child, here, seen)

    if root is not None:
        walk(root, frozenset(), frozenset())
    return found


# ---------------------------------------------------------------------------
# The plot.
# ---------------------------------------------------------------------------

def _plot_fixtures(path):
    """``(reader, [pymvr Fixture])`` in the stage reader's scene order (its open and walk)."""
    try:
        reader = stage_mvr._Reader(path, False, False)  # pylint: disable=protected-access
    except stage_mvr.MVRError as error:
        raise PatchError(str(error)) from error
    entries = []
    for layer in reader.scene.scene.layers:
        stage_mvr._walk(layer.child_list, np.eye(4), entries, reader.bad)  # pylint: disable=protected-access
    return reader, [node for kind, node, _, _ in entries if kind == 'Fixture']


def _addresses(node):
    found = []
    addresses = getattr(node, 'addresses', None)
    for a in getattr(addresses, 'addresses', None) or []:
        found.append((int(a.dmx_break), int(a.universe), int(a.address)))
    return found


def _patch_channels(channels, addresses, warnings):
    """Set each channel's universe and byte addresses from ``{break: (universe, address)}``."""
    unpatched = set()
    for c in channels:
        start = addresses.get(c.dmx_break)
        if start is None:
            unpatched.add(c.dmx_break)
            continue
        universe, address = start
        slots = tuple(address + o - 1 for o in c.offsets)
        if min(slots) < 1 or max(slots) > UNIVERSE_SIZE:
            warnings.append(f'channel {c.name!r} (offsets {list(c.offsets)}) at {universe}.{address} '
                            f'runs past address 512 of its universe: not patched, Defaults used')
            continue
        c.universe, c.addresses = universe, slots
    for b in sorted(unpatched):
        warnings.append(f'DMXBreak {b} has no MVR Address (break {b - 1}): its channels keep their '
                        f'Defaults')


def read_patch(path):
    """The :class:`Patch` of the MVR plot ``path``.

    Each GDTFSpec is read once (pygdtf, only the modes its fixtures use); a
    fixture whose GDTF is missing or unreadable is in ``skipped`` with the
    reason; an unknown mode takes the GDTF's first mode with a warning.
    Raises PatchError when ``path`` is not a readable MVR.
    """
    reader, nodes = _plot_fixtures(path)
    wanted = {}
    for node in nodes:
        wanted.setdefault(node.gdtf_spec or '', set()).add(node.gdtf_mode or '')
    types, templates = {}, {}
    for spec, modes in wanted.items():
        member = reader.find(spec)
        if member is None:
            types[spec] = f"GDTFSpec {spec!r} is not in the archive" if spec else 'no GDTFSpec'
            continue
        try:
            types[spec] = read_gdtf(reader.member_bytes(member), modes, spec)
        except (PatchError, stage_mvr.ArchiveError) as error:
            types[spec] = f'GDTF {member!r}: {error}'
    fixtures, skipped, warnings = [], [], []
    for node in nodes:
        name, uuid, spec = node.name or '', node.uuid or '', node.gdtf_spec or ''
        gdtf_type = types[spec]
        if isinstance(gdtf_type, str):
            skipped.append(stage_mvr.Skipped(name, uuid, gdtf_type))
            continue
        notes = []
        mode, modes = node.gdtf_mode or '', [m.name for m in gdtf_type.gdtf.dmx_modes]
        if not modes:
            skipped.append(stage_mvr.Skipped(name, uuid, f'GDTF {spec!r} has no DMX mode'))
            continue
        if mode not in modes:
            notes.append(f'GDTFMode {mode!r} is not in {spec!r}; using its first mode {modes[0]!r}')
            mode = modes[0]
        key = (spec, mode)
        if key not in templates:
            # Whatever a broken mode makes pygdtf's objects raise is that fixture type's fault alone.
            try:
                templates[key] = (mode_channels(gdtf_type, mode), _beam_paths(gdtf_type, mode))
            except Exception as error:  # noqa: BLE001
                templates[key] = f'mode {mode!r} of {spec!r} cannot be read: {type(error).__name__}: {error}'
        if isinstance(templates[key], str):
            skipped.append(stage_mvr.Skipped(name, uuid, templates[key]))
            continue
        template, beams = templates[key]
        channels = _copy_channels(template)
        breaks = sorted({c.dmx_break for c in channels})
        found = _addresses(node)
        addresses = {b + 1: (u, a) for b, u, a in found}
        if len(found) == 1 and len(breaks) == 1:
            addresses = {breaks[0]: found[0][1:]}
        elif not found and channels:
            notes.append('no DMX address: the fixture keeps its Defaults')
        _patch_channels(channels, addresses, notes)
        fixture_id = str(node.fixture_id or (node.fixture_id_numeric or ''))
        fixtures.append(FixturePatch(name, uuid, fixture_id, spec, mode,
                                     {b: addresses[b] for b in breaks if b in addresses},
                                     channels, beams, gdtf_type, notes))
    return Patch(str(path), fixtures, skipped, warnings)


def _copy_channels(template):
    """Per-fixture copies of a mode's channels, in the same order (functions shared: read-only)."""
    return [Channel(c.name, c.geometry, c.attribute, c.dmx_break, c.offsets, c.bytes, c.default,
                    c.functions) for c in template]
