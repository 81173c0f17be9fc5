"""GDTF attributes to beam values: dimmer, colour, aim, zoom, gobo, shutter and iris of each beam.

Two forms of one set of rules: :func:`fixture_beams`, a pure function of a
fixture's patch and its decoded channels (:meth:`~.decode.Frame.fixture`)
giving one :class:`BeamValues` per beam, with warnings (the listing, and the
reference), and :class:`BeamProgram`, the same rules compiled once per patch
into index arrays and evaluated on a :class:`~.decode.Frame` for every beam
of the plot at once (the render loop: 3000 fixtures in milliseconds;
``tests/dmx/test_light.py`` checks that both agree). Beams are in the order of
the stage reader's :class:`~mi_quadspot.stage.StageBeam` objects.

A beam's channels are those whose geometry lies on the beam's geometry chain
(:attr:`~.patch.FixturePatch.beams`); where several carry one attribute, the
most specific geometry (on the fewest beams) wins, except ``Dimmer``: a cell's
dimmer times the master's. A channel is read by its attribute (its
LogicalChannel's) through its active channel function; the rules, in
:data:`KINDS` order:

=================  ==========================================================
``Dimmer``         ``physical / top``, top the largest PhysicalFrom/To of the
                   channel's Dimmer functions (0-1): piecewise
                   PhysicalFrom/PhysicalTo is how a GDTF writes a non-linear
                   curve; a function with a ``DMXProfile`` maps its DMX
                   fraction x through the profile's cubic pieces,
                   ``CFC3 (x - p)^3 + CFC2 (x - p)^2 + CFC1 (x - p) + CFC0``
                   from the last Point p <= x (DIN SPEC 15800, DMXProfile)
``Pan``, ``Tilt``  degrees (the function's physical range)
``Zoom``           the beam angle, degrees (the renderer keeps the flux)
``ColorAdd_R/G/B/W`` emitters mixed in CIE XYZ, ``sum w_i XYZ_i``, w_i the
                   channel's 0-1 value, XYZ_i the function's ``Emitter`` (xyY)
                   or the sRGB primaries (R, G, B) and D65 (W) with Rec. 709
                   luminances; ``color_level = Y_mix / sum Y_i``
``ColorSub_C/M/Y`` ideal block dyes: transmittance ``(1 - c, 1 - m, 1 - y)``
``CTO``, ``CTB``   a mired shift of ``base_cct``, full CTO ``+MIRED_CTO``
                   (5600 K to 3200 K), CTB the opposite; a physical value above
                   1000 is the colour temperature (K) itself; ``CTC``: K
``Color<n>``       the wheel slot's ``Color`` (xyY, Y the transmittance in %)
``Gobo<n>``        the slot's ``MediaFileName`` (``wheels/NAME.png``; the
                   first wheel with an image)
``Gobo<n>Pos``     ``Gobo<n>Pos``: rotation (degrees); ``Gobo<n>PosRotate``:
                   rotation speed (degrees per second)
``Shutter<n>``     ``strobe`` (a Strobe or Pulse function or set, rendered as
                   its mean duty :data:`STROBE_DUTY`, warned), ``closed`` /
                   ``open`` (by the function or set name, else physical > 0)
``Iris``           ``physical / top`` (1 = open): :func:`iris_cutoff_angle`
=================  ==========================================================

``rgb`` is linear sRGB with luminance 1, before the dimmer: the source (the
emitter mix, or the lamp's ``base_rgb`` where the beam has no ``ColorAdd``
channel) times the filters; a negative component (a colour outside sRGB) is
set to 0, warned. A beam emits its full flux times ``level = dimmer *
color_level * shutter_duty``. Other attributes (prism, frost, focus,
animation wheels, effects, media, ...) are listed once per fixture in
``unrendered``; a channel whose active function is not rendered (a gobo
wheel spinning) is a warning of :func:`fixture_beams`.
"""

import re
from dataclasses import dataclass, field

import numpy as np

from .. import colour
from ..stage import light as stage_light

__all__ = ['BeamValues', 'BeamProgram', 'StageBinding', 'fixture_beams', 'iris_cutoff_angle', 'dmx_profile', 'kind_of',
           'STROBE_DUTY', 'MIRED_CTO', 'KINDS', 'DEFAULT_EMITTERS']

#: A strobing shutter is rendered open for this fraction of the time (its mean light).
STROBE_DUTY = 0.5

#: Full CTO, 5600 K to 3200 K, in mired (1e6 / K).
MIRED_CTO = 1e6 / 3200.0 - 1e6 / 5600.0

#: Emitter chromaticity and relative luminance (x, y, Y) where the GDTF names no Emitter: the
#: sRGB (IEC 61966-2-1) primaries with their Rec. 709 luminances, and D65 at luminance 1.
DEFAULT_EMITTERS = {'R': (0.64, 0.33, 0.2126), 'G': (0.30, 0.60, 0.7152), 'B': (0.15, 0.06, 0.0722),
                    'W': (0.3127, 0.3290, 1.0)}

#: Attribute (LogicalChannel) patterns and what they set; anything else but NoFeature and Control
#: channels is unrendered.
KINDS = (('dimmer', r'Dimmer'), ('pan', r'Pan'), ('tilt', r'Tilt'), ('zoom', r'Zoom'),
         ('add', r'ColorAdd_[RGBW]'), ('sub', r'ColorSub_[CMY]'), ('ct', r'CT[OBC]'),
         ('wheel', r'Color\d+'), ('gobo', r'Gobo\d+'), ('gobo_pos', r'Gobo\d+Pos(Rotate)?'),
         ('shutter', r'Shutter\d+'), ('iris', r'Iris'))
_KINDS = [(kind, re.compile(f'^{pattern}$')) for kind, pattern in KINDS]
_SILENT = re.compile(r'^(NoFeature|Control\d*)$')

#: Mired grid of the tabulated blackbody colours (40000 K to 1000 K).
_MIRED = np.linspace(25.0, 1000.0, 976)
_CCT_TABLE = None


def kind_of(attribute):
    """The rendered kind (``dimmer``, ``pan``, ... of :data:`KINDS`) of an attribute, or None."""
    for kind, pattern in _KINDS:
        if pattern.match(attribute):
            return kind
    return None


@dataclass
class BeamValues:
    """What DMX sets on one beam (see the module table); None where no channel sets it."""
    beam: str
    dimmer: float = 1.0
    rgb: list = None               # linear sRGB, luminance 1: source x filters
    color_level: float = 1.0       # luminance of the colour relative to the unfiltered full source
    pan: float = None              # degrees
    tilt: float = None
    zoom: float = None             # beam angle, degrees
    gobo: str = None               # the wheel slot's image file name (wheels/...)
    gobo_rotation: float = 0.0     # degrees
    gobo_rotation_speed: float = 0.0   # degrees per second
    shutter: str = 'open'          # open, closed, strobe
    shutter_duty: float = 1.0
    strobe_hz: float = None
    iris: float = 1.0              # aperture, 1 = open
    unrendered: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def level(self):
        """The fraction of the beam's full flux it emits: dimmer * colour level * shutter duty."""
        return self.dimmer * self.color_level * self.shutter_duty

    def listing(self):
        keys = ('beam', 'dimmer', 'rgb', 'color_level', 'pan', 'tilt', 'zoom', 'gobo', 'gobo_rotation',
                'gobo_rotation_speed', 'shutter', 'strobe_hz', 'iris', 'unrendered', 'warnings')
        return {k: getattr(self, k) for k in keys} | {'level': self.level}


def iris_cutoff_angle(field_angle, iris):
    """Full cutoff angle (degrees) of an iris at aperture ``iris`` (0-1) in a beam of ``field_angle``
    (numbers or arrays): the aperture's radius scales the tangent of the half angle."""
    angle = np.degrees(2 * np.arctan(np.clip(iris, 0.0, 1.0) * np.tan(np.radians(field_angle) / 2)))
    return float(angle) if np.ndim(angle) == 0 else angle


def dmx_profile(points, x):
    """A GDTF DMXProfile at DMX fraction ``x`` (0-1, a number or an array): the cubic of the last Point at
    or below x.

    Parameter ``points``: ``[(DMXPercentage, CFC0, CFC1, CFC2, CFC3)]``; a
    DMXPercentage above 1 is read as per cent. Returns → the profile's output
    (0-1 of the function's physical range), 0 below the first point.
    """
    table = np.array(sorted(points), dtype=np.float64).reshape(-1, 5)
    if np.any(table[:, 0] > 1):
        table[:, 0] /= 100.0
    x = np.asarray(x, dtype=np.float64)
    i = np.searchsorted(table[:, 0], x, side='right') - 1
    p, c0, c1, c2, c3 = table[np.maximum(i, 0)].T if table.size else np.zeros((5,) + x.shape)
    t = x - p
    y = np.where(i >= 0, c0 + t * (c1 + t * (c2 + t * c3)), 0.0)
    return float(y) if y.ndim == 0 else y


# ---------------------------------------------------------------------------
# Per function and per set: what a channel function means (shared by both forms).
# ---------------------------------------------------------------------------

def _xyz(x, y, Y):
    return np.array([x * Y / y, Y, (1 - x - y) * Y / y])


def _top(channel, attribute):
    """The largest physical value of the channel's functions of ``attribute`` (the full of a fraction)."""
    tops = [max(f.physical_from, f.physical_to) for f in channel.functions if f.attribute == attribute]
    return max(tops) if tops else 1.0


def _applies(kind, logical, attribute):
    """Whether the active function's ``attribute`` is the one the channel's kind renders."""
    if kind == 'gobo_pos':
        base = re.match(r'^(Gobo\d+)', logical)[1]
        return attribute in (base + 'Pos', base + 'PosRotate')
    if kind == 'shutter':
        return attribute.startswith(logical)
    return attribute == logical


def _shutter_code(function, channel_set):
    """``'strobe'``, ``'closed'``, ``'open'`` by the function's attribute and names, None: by the physical value."""
    for name in ((channel_set.name if channel_set is not None else ''), function.name):
        text = (name or '').lower()
        if 'strobe' in text or 'pulse' in text:
            return 'strobe'
        if 'close' in text:
            return 'closed'
        if 'open' in text:
            return 'open'
    return 'strobe' if 'Strobe' in function.attribute else None


def _emitter(function, gdtf_type, logical):
    xyY = gdtf_type.emitters.get(function.emitter) if gdtf_type is not None and function.emitter else None
    return _xyz(*(xyY or DEFAULT_EMITTERS[logical[-1]]))


def _slot(function, channel_set, gdtf_type):
    """The pygdtf WheelSlot that a channel set selects, or None."""
    if channel_set is None or not channel_set.wheel_slot or function.wheel is None or gdtf_type is None:
        return None
    slots = gdtf_type.wheels.get(function.wheel) or []
    return slots[channel_set.wheel_slot - 1] if channel_set.wheel_slot <= len(slots) else None


def _slot_filter(slot):
    """``(linear sRGB transmittance, warning or None)`` of a colour wheel slot (open where unreadable)."""
    try:
        rgb, note = colour.xyY_to_rgb(float(slot.color.x), float(slot.color.y), float(slot.color.Y))
    except (TypeError, ValueError) as error:
        return np.ones(3), f'wheel slot {slot.name!r}: {error}: open'
    return rgb, note


def _cct_rgb(kelvin):
    """Linear sRGB of a blackbody at ``kelvin`` (array), luminance 1, interpolated in mired on a table of
    :func:`mi_quadspot.colour.blackbody_rgb` (1000 K to 40000 K)."""
    global _CCT_TABLE
    if _CCT_TABLE is None:
        _CCT_TABLE = np.array([colour.blackbody_rgb(1e6 / m)[0] for m in _MIRED])
    mired = np.clip(1e6 / np.asarray(kelvin, dtype=np.float64), _MIRED[0], _MIRED[-1])
    return np.stack([np.interp(mired, _MIRED, _CCT_TABLE[:, i]) for i in range(3)], axis=-1)


def _ct_target(kind_letter, physical, fraction, base_cct):
    """The colour temperature (K) a CTO/CTB/CTC channel sets (array-friendly)."""
    physical = np.asarray(physical, dtype=np.float64)
    if kind_letter == 'C':
        return np.where(physical > 0, physical, base_cct)
    sign = 1.0 if kind_letter == 'O' else -1.0
    shifted = 1e6 / np.maximum(1e6 / base_cct + sign * np.asarray(fraction) * MIRED_CTO, 25.0)
    return np.where(physical > 1000, physical, shifted)


def _ct_filter(target, base):
    """Rows of linear sRGB ratios blackbody(target) / blackbody(base) with luminance 1 (exactly 1 where
    the temperatures are equal): a colour correction gel's colour, not its loss."""
    target, base = np.asarray(target, dtype=np.float64), np.asarray(base, dtype=np.float64)
    ratio = _cct_rgb(target) / _cct_rgb(base)
    ratio = ratio / (ratio @ colour.LUMINANCE)[..., None]
    return np.where((np.abs(target - base) <= 1e-9 * base)[..., None], 1.0, ratio)


def _normalise(rgb):
    """``(rgb / luminance, luminance)`` with negative components set to 0 first (rows of an array)."""
    rgb = np.maximum(rgb, 0.0)
    lum = rgb @ colour.LUMINANCE
    safe = np.where(lum > 0, lum, 1.0)
    return rgb / safe[..., None], lum


# ---------------------------------------------------------------------------
# The beams' channels.
# ---------------------------------------------------------------------------

def beam_channels(fixture):
    """Per beam of ``fixture``: ``{attribute: [channel index, ...]}``, the most specific geometry first."""
    count = {}
    for _, names in fixture.beams:
        for name in names:
            count[name] = count.get(name, 0) + 1
    out = []
    for _, path in fixture.beams:
        found = {}
        order = sorted((i for i, c in enumerate(fixture.channels) if c.geometry in path),
                       key=lambda i: (count.get(fixture.channels[i].geometry, 0), i))
        for i in order:
            found.setdefault(fixture.channels[i].attribute, []).append(i)
        out.append(found)
    return out


def unrendered(fixture):
    """The attributes of ``fixture``'s channels that no beam value renders, sorted."""
    return sorted({c.attribute for c in fixture.channels
                   if kind_of(c.attribute) is None and not _SILENT.match(c.attribute)})


# ---------------------------------------------------------------------------
# One fixture: the listing, with warnings.
# ---------------------------------------------------------------------------

def fixture_beams(fixture, decoded, base_rgb=None, base_cct=6500.0):
    """The :class:`BeamValues` of every beam of ``fixture`` (stage order) for one frame.

    Parameter ``fixture`` (:class:`~.patch.FixturePatch`), ``decoded``
    (``{geometry: {attribute: Value}}``, :meth:`~.decode.Frame.fixture`).
    Parameter ``base_rgb`` (3 floats or None): the lamp's colour that filters
    act on where no ``ColorAdd`` channel sets the source (the beam's
    ``StageBeam.color``); D65 (1, 1, 1) by default; ``base_cct`` its colour
    temperature (K) for CTO/CTB.
    """
    values = [decoded[c.geometry][c.attribute] for c in fixture.channels]
    base = np.asarray(base_rgb if base_rgb is not None else (1.0, 1.0, 1.0), dtype=np.float64)
    hidden = unrendered(fixture)
    out = []
    for beam, groups in enumerate(beam_channels(fixture)):
        b = BeamValues(fixture.beams[beam][0], unrendered=list(hidden))
        _apply(b, {a: [values[i] for i in idx] for a, idx in groups.items()}, fixture.type, base, base_cct)
        out.append(b)
    return out


def _fraction(value):
    top = _top(value.channel, value.function.attribute)
    return min(1.0, max(0.0, value.physical / top)) if top > 0 else 0.0


def _dimmer(value, gdtf_type):
    f = value.function
    points = gdtf_type.dmx_profiles.get(f.dmx_profile) if f.dmx_profile and gdtf_type is not None else None
    if not points:
        return _fraction(value)
    span = f.dmx_to - f.dmx_from
    x = (value.dmx - f.dmx_from) / span if span > 0 else 0.0
    physical = f.physical_from + dmx_profile(points, x) * (f.physical_to - f.physical_from)
    top = _top(value.channel, f.attribute)
    return min(1.0, max(0.0, physical / top)) if top > 0 else 0.0


def _apply(b, groups, gdtf_type, base, base_cct):
    live = {}
    for attribute, values in groups.items():
        kind = kind_of(attribute)
        if kind is None:
            continue
        # A dimmer is every dimmer on the chain; any other attribute its most specific channel.
        for v in values if kind == 'dimmer' else values[:1]:
            if v.function is None:
                continue
            if not _applies(kind, attribute, v.function.attribute):
                b.warnings.append(f'{v.channel.name}: function {v.function.name!r} ({v.function.attribute}) '
                                  f'is not rendered')
                continue
            live.setdefault(attribute, (kind, []))[1].append(v)
    mix, full, additive, filt = np.zeros(3), 0.0, False, np.ones(3)
    for attribute, (kind, active) in live.items():
        v = active[0]
        if kind == 'dimmer':
            b.dimmer = float(np.prod([_dimmer(u, gdtf_type) for u in active]))
        elif kind in ('pan', 'tilt', 'zoom'):
            setattr(b, kind, float(v.physical))
        elif kind == 'add':
            xyz = _emitter(v.function, gdtf_type, attribute)
            mix, full, additive = mix + _fraction(v) * xyz, full + xyz[1], True
        elif kind == 'sub':
            filt['CMY'.index(attribute[-1])] *= 1.0 - _fraction(v)
        elif kind == 'ct':
            filt = filt * _ct_filter(_ct_target(attribute[-1], v.physical, _fraction(v), base_cct), base_cct)
        elif kind == 'wheel':
            slot = _slot(v.function, v.set, gdtf_type)
            if slot is not None:
                t, note = _slot_filter(slot)
                filt = filt * t
                if note:
                    b.warnings.append(note)
        elif kind == 'gobo':
            slot = _slot(v.function, v.set, gdtf_type)
            if b.gobo is None and slot is not None and str(slot.media_file_name or ''):
                b.gobo = str(slot.media_file_name)
        elif kind == 'gobo_pos':
            if v.function.attribute.endswith('Rotate'):
                b.gobo_rotation_speed = float(v.physical)
            else:
                b.gobo_rotation = float(v.physical)
        elif kind == 'iris':
            b.iris = _fraction(v)
        elif kind == 'shutter':
            code = _shutter_code(v.function, v.set) or ('open' if v.physical > 0 else 'closed')
            b.shutter, b.shutter_duty = code, {'open': 1.0, 'closed': 0.0, 'strobe': STROBE_DUTY}[code]
            if code == 'strobe':
                b.strobe_hz = float(v.physical)
                b.warnings.append(f'{v.channel.name}: strobe ({v.function.name!r}, {v.physical:g}) '
                                  f'rendered as its mean duty {STROBE_DUTY:g}')
    source, _ = _normalise(base)
    if additive:
        rgb = colour.XYZ_TO_SRGB @ mix
        if np.any(rgb < 0):
            b.warnings.append(f'the emitter mix lies outside the sRGB gamut (rgb {np.round(rgb, 4).tolist()}): '
                              f'negative components set to 0')
        if mix[1] > 0:
            source, _ = _normalise(rgb)
        b.color_level = float(mix[1] / full) if full > 0 else 0.0
    rgb, lum = _normalise(source * filt)
    b.color_level *= float(lum)
    b.rgb = (rgb if lum > 0 else source).tolist()


# ---------------------------------------------------------------------------
# Every beam at once.
# ---------------------------------------------------------------------------

class BeamProgram:
    """The rules of :func:`fixture_beams` compiled for every beam of a decoder's patch.

    Parameter ``decoder`` (:class:`~.decode.Decoder`); ``base_rgb`` (``(beams,
    3)`` or None: D65) the lamps' colours, ``base_cct`` (K, a number or one
    per beam). :meth:`evaluate` returns ``{name: array over beams}``:
    ``dimmer``, ``rgb`` (beams x 3), ``color_level``, ``level``, ``pan``,
    ``tilt``, ``zoom`` (NaN where no channel sets them), ``gobo`` (an index
    into :attr:`gobos`, -1 none), ``gobo_rotation``, ``gobo_rotation_speed``,
    ``shutter`` (0 open, 1 closed, 2 strobe), ``shutter_duty``, ``strobe_hz``,
    ``iris``. :attr:`beams` lists ``(fixture index, beam index)`` per row.
    """

    SHUTTER = ('open', 'closed', 'strobe')

    def __init__(self, decoder, base_rgb=None, base_cct=6500.0):
        self.decoder = decoder
        functions, sets = decoder.functions, decoder.sets
        self.beams = []
        rows = {k: [] for k in ('dimmer', 'pan', 'tilt', 'zoom', 'add', 'sub', 'ct', 'wheel', 'gobo',
                                'gobo_pos', 'iris', 'shutter')}
        for fi, fixture in enumerate(decoder.patch.fixtures):
            base = decoder.first[fi]
            for beam, groups in enumerate(beam_channels(fixture)):
                r = len(self.beams)
                self.beams.append((fi, beam))
                for attribute, idx in groups.items():
                    kind = kind_of(attribute)
                    if kind is None:
                        continue
                    channels = [base + i for i in idx] if kind == 'dimmer' else [base + idx[0]]
                    for k in channels:
                        rows[kind].append((r, k, attribute))
        n = len(self.beams)
        self.n = n
        self.channel_fixture = np.repeat(np.arange(len(decoder.first) - 1), np.diff(decoder.first))
        # Per function: does it apply to its channel's kind, its fraction's top, emitter XYZ, codes.
        nf = len(functions)
        self.f_applies = np.zeros(nf + 1, dtype=bool)
        self.f_top = np.ones(nf + 1)
        self.f_xyz = np.zeros((nf + 1, 3))
        self.f_shutter = np.full(nf + 1, -1, dtype=np.intp)
        self.f_rotate = np.zeros(nf + 1, dtype=bool)
        self.f_profile = [None] * (nf + 1)
        f_channel = decoder.f_channel
        for i, f in enumerate(functions):
            channel = decoder.channels[f_channel[i]]
            kind = kind_of(channel.attribute)
            self.f_applies[i] = kind is not None and _applies(kind, channel.attribute, f.attribute)
            self.f_top[i] = _top(channel, f.attribute)
            if kind == 'add':
                self.f_xyz[i] = _emitter(f, self._type_of(f_channel[i]), channel.attribute)
            if kind == 'shutter':
                code = _shutter_code(f, None)
                self.f_shutter[i] = -1 if code is None else self.SHUTTER.index(code)
            self.f_rotate[i] = f.attribute.endswith('PosRotate')
            gdtf_type = self._type_of(f_channel[i])
            if kind == 'dimmer' and f.dmx_profile and gdtf_type is not None:
                self.f_profile[i] = gdtf_type.dmx_profiles.get(f.dmx_profile)
        groups = {}
        for i, points in enumerate(self.f_profile):
            if points:
                groups.setdefault(id(points), (points, []))[1].append(i)
        self.profile_groups = [(points, np.array(idx, dtype=np.intp)) for points, idx in groups.values()]
        f = decoder
        self.f_span = np.append((f.f_to - f.f_from).astype(np.float64), 0.0)
        self.f_from = np.append(f.f_from.astype(np.float64), 0.0)
        self.f_phys = np.append(np.stack([f.f_phys_from, f.f_phys_to], axis=1), [[0.0, 0.0]], axis=0)
        # Per set: wheel filter, gobo image, shutter code.
        ns = len(sets)
        self.s_filter = np.ones((ns + 1, 3))
        self.s_gobo = np.full(ns + 1, -1, dtype=np.intp)
        self.s_shutter = np.full(ns + 1, -1, dtype=np.intp)
        # The slot images: each one's name, and the GDTF type whose archive holds it.
        self.gobos, self.gobo_types, keys = [], [], {}
        for j, s in enumerate(sets):
            fi = decoder.s_function[j]
            f = functions[fi]
            channel = decoder.channels[decoder.s_channel[j]]
            kind = kind_of(channel.attribute)
            slot = _slot(f, s, self._type_of(decoder.s_channel[j]))
            if kind == 'wheel' and slot is not None:
                self.s_filter[j] = _slot_filter(slot)[0]
            elif kind == 'gobo' and slot is not None and str(slot.media_file_name or ''):
                name, gdtf_type = str(slot.media_file_name), self._type_of(decoder.s_channel[j])
                key = (id(gdtf_type), name)  # one image per archive: two types may each have a 'gobo1'
                if key not in keys:
                    keys[key] = len(self.gobos)
                    self.gobos.append(name)
                    self.gobo_types.append(gdtf_type)
                self.s_gobo[j] = keys[key]
            elif kind == 'shutter':
                code = _shutter_code(f, s)
                self.s_shutter[j] = -1 if code is None else self.SHUTTER.index(code)
        self.rows = {kind: (np.array([r for r, _, _ in v], dtype=np.intp),
                            np.array([k for _, k, _ in v], dtype=np.intp),
                            [a for _, _, a in v]) for kind, v in rows.items()}
        self.sub_axis = np.array(['CMY'.index(a[-1]) for a in self.rows['sub'][2]], dtype=np.intp)
        self.ct_letter = np.array([a[-1] for a in self.rows['ct'][2]])
        self.set_base(base_rgb, base_cct)

    def set_base(self, base_rgb=None, base_cct=6500.0):
        """The lamps' colours (``(beams, 3)`` linear sRGB in row order, or None: D65) and colour
        temperatures (K, one or one per row) that filters act on where no ColorAdd channel sets the source."""
        n = self.n
        base = np.ones((n, 3)) if base_rgb is None else np.asarray(base_rgb, dtype=np.float64).reshape(n, 3)
        self.base, _ = _normalise(base)
        self.base_cct = np.broadcast_to(np.asarray(base_cct, dtype=np.float64), (n,)).copy()

    def _type_of(self, channel_index):
        return self.decoder.patch.fixtures[self.channel_fixture[channel_index]].type

    def _active(self, frame, kind):
        """``(beam rows, channel, function, set, applies)`` of a kind's channels in ``frame``."""
        rows, channels, _ = self.rows[kind]
        function = frame.function[channels]
        fk = np.where(function >= 0, function, len(self.f_applies) - 1)
        return rows, channels, fk, frame.set[channels], self.f_applies[fk] & (function >= 0)

    def _fraction(self, frame, channels, fk):
        top = self.f_top[fk]
        value = np.nan_to_num(frame.physical[channels])
        return np.clip(np.divide(value, top, out=np.zeros_like(value), where=top > 0), 0.0, 1.0)

    def evaluate(self, frame):
        """The beam values of every beam for one decoded frame (see the class docstring)."""
        n = self.n
        out = {'dimmer': np.ones(n), 'pan': np.full(n, np.nan), 'tilt': np.full(n, np.nan),
               'zoom': np.full(n, np.nan), 'iris': np.ones(n), 'gobo': np.full(n, -1, dtype=np.intp),
               'gobo_rotation': np.zeros(n), 'gobo_rotation_speed': np.zeros(n),
               'shutter': np.zeros(n, dtype=np.intp), 'shutter_duty': np.ones(n), 'strobe_hz': np.full(n, np.nan)}
        rows, channels, fk, _, ok = self._active(frame, 'dimmer')
        fraction = self._fraction(frame, channels, fk)
        for points, members in self.profile_groups:
            m = np.isin(fk, members) & ok
            g = fk[m]
            span = self.f_span[g]
            x = np.divide(frame.value[channels[m]] - self.f_from[g], span, out=np.zeros(len(g)), where=span > 0)
            physical = self.f_phys[g, 0] + dmx_profile(points, x) * (self.f_phys[g, 1] - self.f_phys[g, 0])
            top = self.f_top[g]
            fraction[m] = np.clip(np.divide(physical, top, out=np.zeros(len(g)), where=top > 0), 0.0, 1.0)
        np.multiply.at(out['dimmer'], rows[ok], fraction[ok])
        for kind in ('pan', 'tilt', 'zoom'):
            rows, channels, fk, _, ok = self._active(frame, kind)
            out[kind][rows[ok]] = frame.physical[channels[ok]]
        rows, channels, fk, _, ok = self._active(frame, 'iris')
        out['iris'][rows[ok]] = self._fraction(frame, channels, fk)[ok]
        # colour: the source
        rows, channels, fk, _, ok = self._active(frame, 'add')
        mix, full = np.zeros((n, 3)), np.zeros(n)
        np.add.at(mix, rows[ok], self._fraction(frame, channels, fk)[ok, None] * self.f_xyz[fk[ok]])
        np.add.at(full, rows[ok], self.f_xyz[fk[ok], 1])
        additive = np.zeros(n, dtype=bool)
        additive[rows[ok]] = True
        emitted, _ = _normalise(mix @ colour.XYZ_TO_SRGB.T)
        source = np.where((additive & (mix[:, 1] > 0))[:, None], emitted, self.base)
        level = np.where(additive, np.divide(mix[:, 1], full, out=np.zeros(n), where=full > 0), 1.0)
        # filters
        filt = np.ones((n, 3))
        rows, channels, fk, _, ok = self._active(frame, 'sub')
        np.multiply.at(filt, (rows[ok], self.sub_axis[ok]), 1.0 - self._fraction(frame, channels, fk)[ok])
        rows, channels, fk, _, ok = self._active(frame, 'ct')
        if ok.any():
            fraction = self._fraction(frame, channels, fk)
            target = np.empty(len(rows))
            for letter in 'OBC':
                m = self.ct_letter == letter
                target[m] = _ct_target(letter, frame.physical[channels[m]], fraction[m], self.base_cct[rows[m]])
            np.multiply.at(filt, rows[ok], _ct_filter(target, self.base_cct[rows])[ok])
        rows, channels, fk, sk, ok = self._active(frame, 'wheel')
        np.multiply.at(filt, rows[ok], self.s_filter[np.where(sk >= 0, sk, -1)][ok])
        rgb, lum = _normalise(source * filt)
        out['rgb'] = np.where((lum > 0)[:, None], rgb, source)
        out['color_level'] = level * lum
        # gobo (the first wheel with an image), rotation, shutter
        rows, channels, fk, sk, ok = self._active(frame, 'gobo')
        image = self.s_gobo[np.where(sk >= 0, sk, -1)]
        for r, g in zip(rows[ok][::-1], image[ok][::-1]):   # the first wheel wins: written last
            if g >= 0:
                out['gobo'][r] = g
        rows, channels, fk, _, ok = self._active(frame, 'gobo_pos')
        rotate = self.f_rotate[fk] & ok
        out['gobo_rotation_speed'][rows[rotate]] = frame.physical[channels[rotate]]
        out['gobo_rotation'][rows[ok & ~rotate]] = frame.physical[channels[ok & ~rotate]]
        rows, channels, fk, sk, ok = self._active(frame, 'shutter')
        code = np.where(sk >= 0, self.s_shutter[np.where(sk >= 0, sk, -1)], -1)
        code = np.where(code >= 0, code, self.f_shutter[fk])
        code = np.where(code >= 0, code, np.where(np.nan_to_num(frame.physical[channels]) > 0, 0, 1))
        out['shutter'][rows[ok]] = code[ok]
        out['shutter_duty'] = np.array([1.0, 0.0, STROBE_DUTY])[out['shutter']]
        strobe = ok & (code == 2)
        out['strobe_hz'][rows[strobe]] = frame.physical[channels[strobe]]
        out['level'] = out['dimmer'] * out['color_level'] * out['shutter_duty']
        return out

    def rows_for(self, stage_beams):
        """The program row of each :class:`~mi_quadspot.stage.StageBeam` (-1 where none: a default beam).

        The stage reader lists a fixture's beams in the order of its geometry
        walk, leaving out those it skips (BeamType None or Glow, a bad angle);
        its labels can repeat (cells behind GeometryReferences to one
        geometry). So each fixture's StageBeams are matched in order to the
        first of its remaining patch beams with the same label.
        """
        rows_of = {}
        for r, (fi, beam) in enumerate(self.beams):
            fixture = self.decoder.patch.fixtures[fi]
            rows_of.setdefault(fixture.uuid, []).append((fixture.beams[beam][0], r))
        cursor = dict.fromkeys(rows_of, 0)
        out = np.full(len(stage_beams), -1, dtype=np.intp)
        for i, b in enumerate(stage_beams):
            candidates = rows_of.get(b.uuid, [])
            for j in range(cursor.get(b.uuid, 0), len(candidates)):
                if candidates[j][0] == b.beam:
                    out[i], cursor[b.uuid] = candidates[j][1], j + 1
                    break
        return out


class StageBinding:
    """A plot's StageBeams bound to a :class:`BeamProgram`: per frame, arrays of what to set on each beam.

    Parameter ``program`` (:class:`BeamProgram`), ``stage_beams`` (the
    :class:`~mi_quadspot.stage.StageBeam` list of ``read_mvr``). Binding sets
    the program's lamp colours to the beams' blackbody colours and colour
    temperatures (:meth:`BeamProgram.set_base`). :attr:`rows` is each beam's
    program row (-1: no DMX, the beam stays as placed).
    """

    def __init__(self, program, stage_beams):
        self.program, self.beams = program, list(stage_beams)
        self.rows = program.rows_for(self.beams)
        self.live = self.rows >= 0
        self.row = np.where(self.live, self.rows, 0)
        column = lambda key: np.array([float(getattr(b, key)) for b in self.beams])  # noqa: E731
        self.power_W, self.beam_angle, self.field_angle = column('power_W'), column('beam_angle'), \
            column('field_angle')
        self.pan, self.tilt = column('pan'), column('tilt')
        self.color = np.array([b.color for b in self.beams], dtype=np.float64).reshape(-1, 3)
        base, cct = np.ones((program.n, 3)), np.full(program.n, 6500.0)
        base[self.rows[self.live]] = self.color[self.live]
        cct[self.rows[self.live]] = column('cct_K')[self.live]
        program.set_base(base, cct)

    def values(self, values, t=0.0):
        """``{name: array over the StageBeams}`` for a frame's :meth:`BeamProgram.evaluate` at time ``t`` (s).

        ``power_W``: the beam's times ``level`` (the zoom keeps the flux: the
        axis intensity follows from the profile's flux at the new angles);
        ``beam_angle``, ``field_angle``: the stage zoom rule
        (:func:`mi_quadspot.stage.light.zoomed_angles`; a zoom outside (0, 180]
        keeps the beam's); ``cutoff_angle``: the iris's, NaN when open;
        ``rgb`` (beams x 3, luminance 1, the gel not included); ``pan``,
        ``tilt``: DMX's or the beam's; ``gobo``: a :attr:`BeamProgram.gobos`
        index or -1; ``gobo_rotation`` (degrees, the speed times ``t`` added).
        Beams without a row keep their own values at full power.
        """
        pick = lambda key: np.where(self.live, values[key][self.row], np.nan)  # noqa: E731
        level = np.where(self.live, values['level'][self.row], 1.0)
        zoom = pick('zoom')
        beam_angle, field_angle = self.beam_angle.copy(), self.field_angle.copy()
        for i in np.flatnonzero(np.isfinite(zoom) & (zoom > 0) & (zoom <= 180)):
            beam_angle[i], field_angle[i] = stage_light.zoomed_angles(zoom[i], beam_angle[i], field_angle[i])
        iris = np.where(self.live, values['iris'][self.row], 1.0)
        cutoff = np.where(iris < 1, iris_cutoff_angle(field_angle, iris), np.nan)
        pan, tilt = pick('pan'), pick('tilt')
        return {'power_W': self.power_W * level, 'beam_angle': beam_angle, 'field_angle': field_angle,
                'cutoff_angle': cutoff,
                'rgb': np.where(self.live[:, None], values['rgb'][self.row], self.color),
                'pan': np.where(np.isfinite(pan), pan, self.pan), 'tilt': np.where(np.isfinite(tilt), tilt, self.tilt),
                'gobo': np.where(self.live, values['gobo'][self.row], -1),
                'gobo_rotation': np.where(self.live, values['gobo_rotation'][self.row] +
                                          values['gobo_rotation_speed'][self.row] * t, 0.0)}
