"""GDTF attributes to beam values: dimmer, colour, aim, zoom, gobo, shutter and iris of each beam.

:func:`fixture_beams` is a pure function of a fixture's patch and its decoded
attributes (:meth:`~.decode.Frame.fixture`); it returns one
:class:`BeamValues` per beam of the fixture, in the order of the fixture's
:class:`~mi_quadspot.stage.StageBeam` objects. The rules, per beam (the
channels whose geometry lies on the beam's geometry chain; where several
geometries on the chain carry an attribute, the most specific one, on the
fewest beams, wins, except ``Dimmer``: a cell's dimmer times the master's):

=================  ==========================================================
``Dimmer``         ``physical / max PhysicalTo`` of the channel's Dimmer
                   functions (0-1): piecewise PhysicalFrom/PhysicalTo is the
                   GDTF's way of writing a non-linear curve; a function with a
                   ``DMXProfile`` maps its DMX fraction x through the profile's
                   cubic pieces, ``CFC3 (x - p)^3 + CFC2 (x - p)^2 + CFC1 (x - p)
                   + CFC0`` from the last Point p <= x (DIN SPEC 15800, DMXProfile)
``Pan``, ``Tilt``  degrees (the channel's physical range)
``Zoom``           the beam angle, degrees (the renderer keeps the flux)
``ColorAdd_*``     emitters mixed in CIE XYZ: ``sum w_i XYZ_i`` with w_i the
                   channel's 0-1 value and XYZ_i the ``Emitter``'s xyY where
                   the function links one, else the sRGB primaries (R, G, B;
                   W the D65 white) with Rec. 709 luminances; ``color_level``
                   is ``Y_mix / Y_all at full``
``ColorSub_C/M/Y`` ideal block dyes: transmittance ``(1 - c, 1 - m, 1 - y)``
``CTO``/``CTB``    a mired shift of the source, full CTO ``+MIRED_CTO``
                   (5600 K to 3200 K), CTB the opposite; a physical value above
                   1000 is a colour temperature (K) instead; ``CTC`` in K
``Color<n>``       the wheel slot's ``Color`` (xyY, Y the transmittance in %)
``Gobo<n>``        the wheel slot's ``MediaFileName`` (``wheels/NAME.png``)
``Gobo<n>Pos``     gobo rotation (degrees); ``Gobo<n>PosRotate`` its speed
                   (degrees per second)
``Shutter1``       ``open``/``closed`` (by the function or set name, else the
                   physical value > 0); ``Shutter1Strobe*`` ``strobe``, rendered
                   as its mean duty :data:`STROBE_DUTY` with a warning
``Iris``           ``physical / max PhysicalFrom/To`` (1 = open); the cutoff is
                   :func:`iris_cutoff_angle`
=================  ==========================================================

``rgb`` is linear sRGB with luminance 1 (before the dimmer): the source (the
emitter mix, or the lamp's ``base_rgb`` where the fixture has no ``ColorAdd``
channel) times the filters; the light a beam
emits is its flux times ``level = dimmer * color_level * shutter_duty``. Every
other attribute (prism, frost, focus, animation wheels, effects, media, ...)
is listed once per fixture in ``unrendered``.
"""

import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..stage import light as stage_light

__all__ = ['BeamValues', 'fixture_beams', 'iris_cutoff_angle', 'dmx_profile', 'emitter_xyz',
           'STROBE_DUTY', 'MIRED_CTO', 'rendered']

#: A strobing shutter is rendered open for this fraction of the time (its mean light).
STROBE_DUTY = 0.5

#: Full CTO, 5600 K to 3200 K, in mired (1e6 / K).
MIRED_CTO = 1e6 / 3200.0 - 1e6 / 5600.0

#: Emitter chromaticities and relative luminances where the GDTF names no Emitter: the sRGB (IEC
#: 61966-2-1) primaries with their Rec. 709 luminances and the D65 white at luminance 1.
DEFAULT_EMITTERS = {'R': (0.64, 0.33, 0.2126), 'G': (0.30, 0.60, 0.7152), 'B': (0.15, 0.06, 0.0722),
                    'W': (0.3127, 0.3290, 1.0)}

_NUMBERED = re.compile(r'^(Color|Gobo)(\d+)$')


def rendered(attribute):
    """Whether the function attribute ``attribute`` changes the rendered beam."""
    if attribute in ('Dimmer', 'Pan', 'Tilt', 'Zoom', 'CTO', 'CTB', 'CTC', 'Iris', 'NoFeature'):
        return True
    if attribute.startswith('ColorAdd_') and attribute[9:] in DEFAULT_EMITTERS:
        return True
    if attribute in ('ColorSub_C', 'ColorSub_M', 'ColorSub_Y') or _NUMBERED.match(attribute):
        return True
    return bool(re.match(r'^Gobo\d+Pos(Rotate)?$|^Shutter\d+(Strobe\w*)?$', attribute))


@dataclass
class BeamValues:
    """What DMX sets on one beam (see the module table); None where no channel sets it."""
    beam: str
    dimmer: float = 1.0
    rgb: list = None               # linear sRGB, luminance 1: source (emitters or base_rgb) x filters
    color_level: float = 1.0       # luminance of the colour mix relative to its full (0-1)
    pan: float = None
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
    """Full cutoff angle (degrees) of an iris at aperture ``iris`` (0-1) in a beam of ``field_angle``:
    the aperture's radius scales the tangent of the half angle."""
    half = math.radians(field_angle) / 2
    return math.degrees(2 * math.atan(max(0.0, min(1.0, iris)) * math.tan(half)))


def dmx_profile(points, x):
    """A GDTF DMXProfile at DMX fraction ``x`` (0-1): the cubic of the last Point at or below x.

    Parameter ``points``: ``[(DMXPercentage, CFC0, CFC1, CFC2, CFC3)]``; a
    DMXPercentage above 1 is read as per cent. Returns → the profile's output
    (0-1 of the function's physical range), 0 below the first point.
    """
    scale = 100.0 if any(p[0] > 1 for p in points) else 1.0
    below = [p for p in points if p[0] / scale <= x]
    if not below:
        return 0.0
    p, c0, c1, c2, c3 = max(below, key=lambda p: p[0])
    t = x - p / scale
    return c0 + c1 * t + c2 * t * t + c3 * t ** 3


def emitter_xyz(x, y, Y):
    """CIE XYZ of chromaticity (x, y) at luminance Y."""
    return np.array([x * Y / y, Y, (1 - x - y) * Y / y])


def _fraction(value, attribute):
    """The value's physical position relative to the largest physical value of the channel's
    functions of ``attribute`` (a dimmer at 1 of PhysicalTo 1, or 100 of 100)."""
    tops = [max(f.physical_from, f.physical_to) for f in value.channel.functions if f.attribute == attribute]
    top = max(tops) if tops else 1.0
    return min(1.0, max(0.0, value.physical / top)) if top > 0 else 0.0


def _dimmer(value, gdtf_type):
    f = value.function
    points = gdtf_type.dmx_profiles.get(f.dmx_profile) if f.dmx_profile and gdtf_type else None
    if points:
        span = f.dmx_to - f.dmx_from
        x = (value.dmx - f.dmx_from) / span if span > 0 else 0.0
        physical = f.physical_from + dmx_profile(points, x) * (f.physical_to - f.physical_from)
        top = max(max(g.physical_from, g.physical_to) for g in value.channel.functions
                  if g.attribute == 'Dimmer')
        return min(1.0, max(0.0, physical / top)) if top > 0 else 0.0
    return _fraction(value, 'Dimmer')


def _slot(value, gdtf_type):
    """The pygdtf WheelSlot the value's channel set selects, or None."""
    f, s = value.function, value.set
    if s is None or not s.wheel_slot or f.wheel is None or gdtf_type is None:
        return None
    slots = gdtf_type.wheels.get(f.wheel) or []
    return slots[s.wheel_slot - 1] if s.wheel_slot <= len(slots) else None


def _cct_filter(base_cct, target):
    """Linear sRGB ratio blackbody(target) / blackbody(base), luminance 1."""
    a, _ = stage_light.blackbody_rgb(base_cct)
    b, _ = stage_light.blackbody_rgb(min(max(target, 1000.0), 40000.0))
    ratio = b / np.maximum(a, 1e-12)
    return ratio / stage_light.luminance(ratio)


def _beam_attributes(fixture, decoded, beam):
    """``{attribute: [Value, ...]}`` of beam number ``beam``, most specific geometry first."""
    path = fixture.beams[beam][1]
    count = {}
    for _, names in fixture.beams:
        for name in names:
            count[name] = count.get(name, 0) + 1
    found = {}
    for geometry in sorted((g for g in decoded if g in path), key=lambda g: count.get(g, 0)):
        for value in decoded[geometry].values():
            if value.function is not None:
                found.setdefault(value.function.attribute, []).append(value)
    return found


def fixture_beams(fixture, decoded, base_rgb=None, base_cct=6500.0):
    """The :class:`BeamValues` of every beam of ``fixture`` (stage order) for one frame.

    Parameter ``fixture`` (:class:`~.patch.FixturePatch`), ``decoded``
    (``{geometry: {attribute: Value}}``: :meth:`~.decode.Frame.fixture`).
    Parameter ``base_rgb`` (3 floats or None): the lamp's colour that filters
    act on where no ``ColorAdd`` channel sets the source (the beam's
    ``StageBeam.color``); D65 white (1, 1, 1) by default; ``base_cct`` its
    colour temperature (K) for CTO/CTB.
    """
    unrendered = sorted({c.attribute for c in fixture.channels
                         if not rendered(c.attribute) and not c.attribute.startswith('Control')})
    out = []
    for beam in range(len(fixture.beams)):
        attrs = _beam_attributes(fixture, decoded, beam)
        b = BeamValues(fixture.beams[beam][0], unrendered=list(unrendered))
        _apply(b, attrs, fixture.type, np.asarray(base_rgb if base_rgb is not None else (1.0, 1.0, 1.0),
                                                  dtype=np.float64), base_cct)
        out.append(b)
    return out


def _apply(b, attrs, gdtf_type, base, base_cct):
    first = {a: v[0] for a, v in attrs.items()}
    if 'Dimmer' in attrs:
        b.dimmer = float(np.prod([_dimmer(v, gdtf_type) for v in attrs['Dimmer']]))
    for key in ('pan', 'tilt', 'zoom'):
        if key.capitalize() in first:
            setattr(b, key, float(first[key.capitalize()].physical))
    # The source: additive emitters, else the lamp.
    mix, full, add = np.zeros(3), 0.0, False
    for attribute, value in first.items():
        if not attribute.startswith('ColorAdd_') or attribute[9:] not in DEFAULT_EMITTERS:
            continue
        add = True
        xyY = (gdtf_type.emitters.get(value.function.emitter) if gdtf_type and value.function.emitter
               else None) or DEFAULT_EMITTERS[attribute[9:]]
        xyz = emitter_xyz(*xyY)
        mix += _fraction(value, attribute) * xyz
        full += xyz[1]
    source = base
    if add:
        if mix[1] <= 0:
            b.color_level = 0.0
        else:
            rgb, note = stage_light._clip_gamut(stage_light.xyz_to_linear_srgb(mix), 'the emitter mix', 1.0)
            if note:
                b.warnings.append(note)
            source = rgb / stage_light.luminance(rgb)
            b.color_level = float(mix[1] / full)
    # Filters: CMY, colour correction, colour wheels.
    filt = np.ones(3)
    for i, attribute in enumerate(('ColorSub_C', 'ColorSub_M', 'ColorSub_Y')):
        if attribute in first:
            filt[i] *= 1.0 - _fraction(first[attribute], attribute)
    for attribute, sign in (('CTO', 1.0), ('CTB', -1.0), ('CTC', 0.0)):
        if attribute in first:
            p = first[attribute].physical
            if p > 1000 or attribute == 'CTC':
                target = p if p > 0 else base_cct
            else:
                target = 1e6 / max(1e6 / base_cct + sign * _fraction(first[attribute], attribute) * MIRED_CTO,
                                   25.0)
            if abs(target - base_cct) > 1e-9 * base_cct:
                filt *= _cct_filter(base_cct, target)
    for attribute, value in first.items():
        match = _NUMBERED.match(attribute)
        if not match:
            continue
        slot = _slot(value, gdtf_type)
        if match[1] == 'Color' and slot is not None:
            x, y, Y = (float(slot.color.x), float(slot.color.y), float(slot.color.Y))
            try:
                t, note = stage_light.xyY_to_rgb(x, y, Y)
            except ValueError as error:
                b.warnings.append(f'{attribute} slot {slot.name!r}: {error}: open')
                continue
            if note:
                b.warnings.append(note)
            filt = filt * t
        elif match[1] == 'Gobo' and slot is not None and str(slot.media_file_name or ''):
            b.gobo = str(slot.media_file_name)
    filtered = source * filt
    lum = stage_light.luminance(filtered)
    b.color_level *= lum / stage_light.luminance(source) if stage_light.luminance(source) > 0 else 0.0
    b.rgb = (filtered / lum if lum > 0 else source / max(stage_light.luminance(source), 1e-12)).tolist()
    for attribute, value in first.items():
        if re.match(r'^Gobo\d+PosRotate$', attribute):
            b.gobo_rotation_speed = float(value.physical)
        elif re.match(r'^Gobo\d+Pos$', attribute):
            b.gobo_rotation = float(value.physical)
        elif attribute == 'Iris':
            b.iris = _fraction(value, 'Iris')
    _shutter(b, first)
    for attribute, value in first.items():
        if not rendered(attribute) and attribute not in b.unrendered and \
                not attribute.startswith('Control'):
            b.warnings.append(f'{value.channel.name}: function {value.function.name!r} ({attribute}) '
                              f'is not rendered')


def _shutter(b, first):
    for attribute, value in first.items():
        if not re.match(r'^Shutter\d+', attribute):
            continue
        names = f'{value.function.name} {value.set.name if value.set else ""}'.lower()
        if 'strobe' in attribute.lower() or 'strobe' in names or 'pulse' in names:
            b.shutter, b.shutter_duty = 'strobe', STROBE_DUTY
            b.strobe_hz = float(value.physical)
            b.warnings.append(f'{value.channel.name}: strobe ({value.function.name!r}, '
                              f'{value.physical:g}) rendered as its mean duty {STROBE_DUTY:g}')
        elif 'close' in names or ('open' not in names and value.physical <= 0):
            b.shutter, b.shutter_duty = 'closed', 0.0
        else:
            b.shutter, b.shutter_duty = 'open', 1.0
