"""Looks resolved against a loaded scene: traverse keys checked, fixture attributes (dimmer, zoom, pan, tilt, cct) turned into parameter values, fades interpolated.

Everything here works on a :class:`SceneDescription` (NumPy copies of the
loaded parameter values and one :class:`FixtureAdapter` per light), so it
runs in a worker next to the scene and can be tested without rendering.

Arrays follow Dr.Jit's layout with the array width last: a ``Float`` is
``(n,)``, a ``Color3f`` ``(3, n)``, an ``AffineTransform4f`` matrix ``(4, 4, n)``;
a ``quadspot`` has ``n = 1``, a rig of ``n`` fixtures (``quadrig``) ``n``.

Fixture attributes (the table :data:`ATTRIBUTES`, applied in its order,
after the look's own traverse keys, to the values the look leaves):

=============  ======  ==========================================================
attribute      unit    effect
=============  ======  ==========================================================
``cct``        K       intensity colour := luminance of the intensity x the
                       linear-sRGB colour of a black body at ``cct`` K (Planck's
                       law integrated against the CIE 1931 2-degree colour
                       matching functions, 360-830 nm, converted to linear sRGB,
                       negative components clipped, scaled to luminance Y = 1:
                       the stage plots' ``colour.blackbody_rgb``); 1000-40000 K
``dimmer``     0-1     intensity (or ``power``) x dimmer
``zoom``       deg     beam angle (full, 50%); a two-angle profile keeps its
                       field/beam ratio, a one-angle profile set by its field
                       angle (or Warn exponent) gets the field angle (exponent)
                       of that beam angle; a ``cutoff_angle`` keeps its ratio
                       to the beam angle
``pan``        deg     to_world := to_world . R_y(pan): about the fixture's own
                       local +y; positive turns the beam (local +z) toward
                       local +x
``tilt``       deg     to_world := to_world . R_x(-tilt), after pan: about the
                       (panned) local +x; positive turns the beam toward local
                       +y
=============  ======  ==========================================================

For a light placed with ``<lookat ... up="0,0,1"/>`` Mitsuba makes local +x
``cross(up, beam)`` (the light's left, seen from behind it) and local +y the
up vector made perpendicular to the beam: pan turns the beam left, tilt up.

Fades interpolate the resolved values of the two looks (a key set in only
one takes the loaded value at the other end): numbers, angles (in degrees)
and colours linearly (a colour fade is the crossfade of the two RGB
intensities); a transform's translation linearly, its rotation by
quaternion slerp, its remaining stretch linearly (a pan from 0 to 30 degrees
is linear in the pan angle).
"""

import re
from dataclasses import dataclass

import numpy as np

from .. import frames, profiles
from ..colour import blackbody_rgb, luminance
from ..names import did_you_mean
from .job import ATTRIBUTE_SEPARATOR

__all__ = ['SceneDescription', 'KeyInfo', 'FixtureAdapter', 'ATTRIBUTES', 'LookError',
           'describe_scene', 'resolve', 'interpolate', 'colour_temperature_rgb']

#: Kinds of traverse values a look may set, by the Python type name of the loaded value.
KINDS = {'Float': 'float', 'Float32': 'float', 'Float64': 'float',
         'Color3f': 'color', 'Color3d': 'color', 'Color1f': 'float',
         'AffineTransform4f': 'transform', 'AffineTransform4d': 'transform',
         'Int': 'index', 'Int32': 'index', 'float': 'scalar', 'int': 'scalar'}


class LookError(ValueError):
    """A look that cannot be resolved against the scene: the message names the look and the key."""


@dataclass
class KeyInfo:
    """A traverse key: ``kind`` (``float``, ``color``, ``transform``, ``scalar``, ``index`` (whole numbers per
    entry: a rig's ``gobo_slot``), or None: not settable), ``type`` name, loaded ``value``."""
    kind: object
    type: str
    value: object = None

    @property
    def width(self):
        return 1 if self.kind == 'scalar' else int(np.shape(self.value)[-1])


class FixtureAdapter:
    """The fixtures of one emitter, addressed by name or index, and the slots their attributes write.

    Parameter ``emitter_id`` (str): the emitter's id (``key``, ``rig``).
    Parameter ``names`` (list of str): one name per fixture (a ``quadspot``:
    ``[emitter_id]``; a rig: its fixtures' names).
    Parameter ``profiles`` (list of str): each fixture's profile name.
    Parameter ``keys`` (dict): role -> traverse key, roles ``intensity``
    (a colour) or ``power``, ``beam_angle``, ``field_angle``, ``exponent``,
    ``cutoff_angle`` (the angles the emitter is set by) and ``to_world``.
    Fixture ``i`` is element ``i`` (the last axis) of every key's array.

    What a rig emitter (``quadrig``) must provide to be addressed: the
    methods ``fixture_names()`` and ``fixture_profiles()`` (lists of length n)
    and traverse keys ``<id>.<role>`` as arrays of width n (the names above;
    its intensity as ``<id>.intensity.value`` or ``<id>.intensity``, and
    ``<id>.to_world`` as a width-n ``AffineTransform4f``).  A look then writes
    ``"rig:3@pan"`` or ``"rig:DS-1@dimmer"``.
    """

    def __init__(self, emitter_id, names, profiles, keys):
        self.emitter_id, self.names, self.profiles, self.keys = emitter_id, list(names), list(profiles), dict(keys)

    def fixture_names(self):
        """Returns → the fixtures' names, in index order."""
        return list(self.names)

    def index(self, selector):
        """Fixture index of ``selector``: None (the only fixture), a name or a decimal index; KeyError if none."""
        if selector is None:
            if len(self.names) == 1:
                return 0
            raise KeyError(f"'{self.emitter_id}' has {len(self.names)} fixtures: address one as "
                           f"'{self.emitter_id}:NAME' or '{self.emitter_id}:INDEX'")
        if selector in self.names:
            return self.names.index(selector)
        if re.fullmatch(r'\d+', selector) and int(selector) < len(self.names):
            return int(selector)
        shown = ', '.join(self.names[:8]) + (', ...' if len(self.names) > 8 else '')
        raise KeyError(f"'{self.emitter_id}' has no fixture {selector!r} (names: {shown}; "
                       f"indices 0-{len(self.names) - 1})")


def describe_scene(scene, params):
    """A :class:`SceneDescription` of a loaded scene: its traverse keys with NumPy copies of the values, and its fixtures."""
    keys = {}
    for key in params.keys():
        value = params[key]
        kind = KINDS.get(type(value).__name__)
        if kind == 'transform':
            copy = np.array(value.matrix, dtype=np.float64)
        elif kind in ('float', 'color', 'index'):
            copy = np.array(value, dtype=np.float64)
        elif kind == 'scalar':
            copy = float(value)
        else:
            copy = None
        keys[key] = KeyInfo(kind, type(value).__name__, copy)
    from .. import emitters  # Mitsuba's side, loaded with the scene
    adapters = {}
    for emitter in scene.emitters():
        emitter_id = emitter.id()
        if not emitter_id or not emitters.is_ours(emitter):
            continue  # not a quadspot or quadrig with an id
        roles = {}
        for role, suffixes in _ROLE_KEYS.items():
            for suffix in suffixes:
                if f'{emitter_id}.{suffix}' in keys:
                    roles[role] = f'{emitter_id}.{suffix}'
                    break
        # A quadspot is one fixture, a quadrig many (per-fixture arrays); both name them alike.
        adapters[emitter_id] = FixtureAdapter(emitter_id, emitter.fixture_names(),
                                              emitter.fixture_profiles(), roles)
    return SceneDescription(keys, adapters)


# Where each role's value is, as traverse-key suffixes after "<id>." (an angle's key is its name).
_ROLE_KEYS = {'intensity': ('intensity.value', 'intensity'), 'power': ('power',),
              **{name: (name,) for name in profiles.ANGLE_PARAMETERS}, 'to_world': ('to_world',)}


@dataclass
class SceneDescription:
    """``keys``: traverse key -> :class:`KeyInfo`; ``adapters``: emitter id -> :class:`FixtureAdapter`."""
    keys: dict
    adapters: dict

    def fixture(self, address):
        """``(adapter, index)`` of ``address`` (``key``, ``rig:3``, ``rig:NAME``); KeyError naming what exists."""
        emitter_id, _, selector = address.partition(':')
        adapter = self.adapters.get(emitter_id)
        if adapter is None:
            known = ', '.join(self.adapters) or 'none'
            raise KeyError(f"no fixture {emitter_id!r} in the scene (quadspot emitters with an id: {known})")
        return adapter, adapter.index(selector if _ else None)


# ---------------------------------------------------------------------------
# Values: user JSON -> arrays of the key's layout.
# ---------------------------------------------------------------------------

def to_array(info, value, where):
    """The user's ``value`` for a key, in the layout of its loaded value; LookError naming ``where`` if it does not fit."""
    if info.kind is None:
        raise LookError(f"{where}: the parameter is a {info.type}, which a look cannot set "
                        f"(film size and shutter are render settings; meshes are not looks)")
    array = np.asarray(value, dtype=np.float64)
    n = info.width
    if info.kind == 'scalar':
        if array.ndim:
            raise LookError(f"{where} = {value!r}: expected a number")
        return float(array)
    if info.kind == 'index' and not np.all(array == np.round(array)):
        raise LookError(f"{where} = {value!r}: expected whole numbers (a slot index)")
    if info.kind in ('float', 'index'):
        if array.ndim == 0 or array.shape == (n,):
            return np.broadcast_to(array, (n,)).copy()
        raise LookError(f"{where} = {value!r}: expected a number" + (f" or {n} numbers" if n > 1 else ''))
    if info.kind == 'color':
        if array.ndim == 0 or array.shape == (3,):
            return np.broadcast_to(array.reshape(-1, 1), (3, n)).copy()
        if n > 1 and array.shape == (n, 3):
            return array.T.copy()
        raise LookError(f"{where} = {value!r}: expected a grey value or [r, g, b]"
                        + (f", or {n} of them" if n > 1 else ''))
    if array.shape == (4, 4):
        matrix = np.broadcast_to(array[..., None], (4, 4, n)).copy()
    elif n > 1 and array.shape == (n, 4, 4):
        matrix = np.moveaxis(array, 0, -1).copy()
    else:
        raise LookError(f"{where} = {value!r}: expected a 4x4 matrix (rows)")
    if not np.allclose(matrix[3], np.array([0, 0, 0, 1.0])[:, None]):
        raise LookError(f"{where}: the last row of a to_world matrix must be [0, 0, 0, 1]")
    return matrix


# ---------------------------------------------------------------------------
# Fixture attributes.
# ---------------------------------------------------------------------------

def colour_temperature_rgb(kelvin):
    """Linear sRGB of a black body at ``kelvin``, scaled to luminance 1 (see the module table for the method).

    Parameter ``kelvin`` (float): colour temperature, 1000-40000 K.
    Returns → NumPy ``(3,)`` array of luminance 1: the stage plots' GDTF ``ColorTemperature``
    colour, :func:`mi_quadspot.colour.blackbody_rgb` (a chromaticity outside the sRGB
    gamut has its negative components set to 0 and is rescaled to luminance 1).
    """
    rgb, _ = blackbody_rgb(kelvin)
    return rgb


def _apply_cct(fixture, value):
    if 'intensity' not in fixture.slots:
        raise LookError('cct needs an RGB intensity; this light is set by '
                        + ('power (a flux, no colour)' if 'power' in fixture.slots else 'no intensity'))
    rgb = fixture.get('intensity')
    fixture.put('intensity', luminance(rgb) * colour_temperature_rgb(value))


def _apply_dimmer(fixture, value):
    role = 'intensity' if 'intensity' in fixture.slots else 'power'
    if role not in fixture.slots:
        raise LookError('dimmer needs an intensity or a power')
    fixture.put(role, fixture.get(role) * value)


def _apply_zoom(fixture, value):
    name = fixture.profile
    if name not in profiles.PROFILES:
        raise LookError(f"zoom is not available for profile {name!r} (a measured light's angles are its file's)")
    loaded = {role: float(fixture.get(role)) for role in profiles.ANGLE_PARAMETERS if role in fixture.slots}
    try:
        current = profiles.make_profile(name, **loaded)
        beam0 = profiles.to_float(current.beam_angle())
        if profiles.PROFILES[name].takes_how == 'all':
            new = {'beam_angle': value, 'field_angle': value * loaded['field_angle'] / loaded['beam_angle']}
        else:
            zoomed = profiles.make_profile(name, beam_angle=value)
            new = {'beam_angle': value, 'field_angle': profiles.to_float(zoomed.field_angle()),
                   'exponent': profiles.to_float(getattr(zoomed, 'exponent', float('nan')))}
        if 'cutoff_angle' in loaded:
            new['cutoff_angle'] = loaded['cutoff_angle'] * value / beam0
        new = {role: v for role, v in new.items() if role in loaded}
        profiles.make_profile(name, **new)  # the zoomed profile must exist: its error names the limit
    except (profiles.ProfileError, ValueError) as error:
        raise LookError(f'zoom {value:g} degrees: {error}') from error
    for role, v in new.items():
        fixture.put(role, v)


def _apply_pan(fixture, value):
    fixture.put('to_world', fixture.get('to_world') @ frames.rotation('y', value))


def _apply_tilt(fixture, value):
    fixture.put('to_world', fixture.get('to_world') @ frames.rotation('x', -value))


@dataclass
class Attribute:
    """A fixture attribute: its unit, allowed range and how it changes the fixture's slots."""
    name: str
    unit: str
    low: float
    high: float
    roles: tuple
    apply: object


#: The fixture attributes, in the order they are applied.
ATTRIBUTES = {a.name: a for a in (
    Attribute('cct', 'K', 1000.0, 40000.0, ('intensity',), _apply_cct),
    Attribute('dimmer', '0-1', 0.0, 1.0, ('intensity', 'power'), _apply_dimmer),
    Attribute('zoom', 'degrees (beam angle)', 0.0, profiles.WIDEST_ANGLE, profiles.SHAPE_PARAMETERS, _apply_zoom),
    Attribute('pan', 'degrees', -360.0, 360.0, ('to_world',), _apply_pan),
    Attribute('tilt', 'degrees', -360.0, 360.0, ('to_world',), _apply_tilt),
)}


class _Fixture:
    """One fixture's slot values during resolution, read from and written into the look's arrays."""

    def __init__(self, adapter, index, arrays, description):
        self.adapter, self.index, self.arrays, self.description = adapter, index, arrays, description
        self.profile = adapter.profiles[index]
        self.slots = adapter.keys

    def _array(self, role):
        key = self.slots[role]
        if key not in self.arrays:
            self.arrays[key] = np.array(self.description.keys[key].value, dtype=np.float64)
        return self.arrays[key]

    def get(self, role):
        array = self._array(role)
        return array[..., self.index].copy()

    def put(self, role, value):
        self._array(role)[..., self.index] = value


def resolve(changes, description, look='look'):
    """Parameter values of one look: traverse key -> array in the key's layout (only the keys it changes).

    Parameter ``changes`` (dict): traverse keys and ``fixture@attribute``
    targets -> JSON values (a :class:`mi_quadspot.batch.job.Look`'s ``changes``).
    Parameter ``description`` (:class:`SceneDescription`).
    Raises → :class:`LookError` naming ``look`` and the key.
    """
    arrays, attributes = {}, []
    for target, value in changes.items():
        where = f'look {look!r}: {target!r}'
        if ATTRIBUTE_SEPARATOR in target:
            address, _, name = target.partition(ATTRIBUTE_SEPARATOR)
            attribute = ATTRIBUTES.get(name)
            if attribute is None:
                raise LookError(f"{where}: unknown fixture attribute {name!r}; "
                                f"known: {', '.join(ATTRIBUTES)}")
            if isinstance(value, list) or not attribute.low <= value <= attribute.high:
                raise LookError(f"{where} = {value!r}: expected a number in "
                                f"[{attribute.low:g}, {attribute.high:g}] ({attribute.unit})")
            try:
                adapter, index = description.fixture(address)
            except KeyError as error:
                raise LookError(f'{where}: {error.args[0]}') from None
            attributes.append((list(ATTRIBUTES).index(name), attribute, adapter, index, value, where))
            continue
        info = description.keys.get(target)
        if info is None:
            raise LookError(f"{where}: no such parameter in the scene"
                            f"{did_you_mean(target, [k for k in description.keys if not k.startswith('object_')], n=3)}")
        arrays[target] = to_array(info, value, where)
    for _, attribute, adapter, index, value, where in sorted(attributes, key=lambda item: item[0]):
        try:
            attribute.apply(_Fixture(adapter, index, arrays, description), value)
        except LookError as error:
            raise LookError(f'{where}: {error}') from None
    return arrays


# ---------------------------------------------------------------------------
# Fades.
# ---------------------------------------------------------------------------

def _interpolate_transform(a, b, t):
    """Per fixture: translation linear, rotation slerp, stretch (the polar factor) linear."""
    out = np.empty_like(a)
    for i in range(a.shape[-1]):
        (r0, s0), (r1, s1) = frames.polar(a[:3, :3, i]), frames.polar(b[:3, :3, i])  # a mirror stays in s
        t0, t1 = a[:3, 3, i], b[:3, 3, i]
        rotation = frames.quaternion_matrix(frames.slerp(frames.quaternion(r0), frames.quaternion(r1), t))
        out[..., i] = np.eye(4)
        out[:3, :3, i] = rotation @ ((1 - t) * s0 + t * s1)
        out[:3, 3, i] = (1 - t) * t0 + t * t1
    return out


def interpolate(a, b, t, description):
    """The frame at ``t`` in [0, 1] between resolved looks ``a`` and ``b`` (dicts of :func:`resolve`)."""
    frame = {}
    for key in list(a) + [k for k in b if k not in a]:
        info = description.keys[key]
        va = a[key] if key in a else info.value
        vb = b[key] if key in b else info.value
        if info.kind == 'transform':
            frame[key] = _interpolate_transform(np.asarray(va), np.asarray(vb), t)
        elif info.kind == 'index':  # a slot does not fade: the wheel turns to the next one halfway
            frame[key] = np.asarray(va if t < 0.5 else vb)
        else:
            frame[key] = (1 - t) * np.asarray(va) + t * np.asarray(vb)
            if info.kind == 'scalar':
                frame[key] = float(frame[key])
    return frame
