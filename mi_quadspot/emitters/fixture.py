"""The fixture record: one fixture's parameters as plain Python values, and the checks both emitters make of them.

A :class:`Fixture` is what a ``quadspot`` validates and what a row of a ``quadrig`` holds:
its name, profile, the angles given (full degrees), a preset's name, the axis intensity
(a colour, W/sr, or a factor with ``power``), ``power`` (W), the to_world matrix (4 x 4),
a measured table and a gobo texture. It is read from a table row (:meth:`Fixture.from_row`,
what :func:`.quadrig.rig_dict` takes), from a Mitsuba ``Properties`` of a quadspot
(:meth:`Fixture.from_properties`, XML / ``mi.load_dict``) or from a loaded quadspot
(``QuadSpot.fixture()``), and written as a table row (:meth:`Fixture.to_row`, the rig's
``fixtures`` property) or a quadspot dict (:meth:`Fixture.quadspot_dict`). The checks of
intensity, power and to_world (:func:`check_emitted`, :func:`check_intensity`,
:func:`check_power`, :func:`check_to_world`) and the gobo's uv mapping (:func:`gobo_uv`)
live here once, for both emitters.
"""

import math

import numpy as np

from .. import profiles
from ..names import did_you_mean
from ..profiles import ANGLE_PARAMETERS, ProfileError
from ..xp import FLOAT32_MAX

__all__ = ['Fixture', 'TABLE_KEYS', 'QUADSPOT_PARAMETERS', 'float_value', 'check_emitted', 'check_intensity', 'check_power',
           'check_to_world', 'check_unknown', 'gobo_uv', 'INTENSITY_WHAT', 'POWER_WHAT']

INTENSITY_WHAT = 'a radiant intensity (W/sr on the beam axis)'
POWER_WHAT = 'the emitted flux (W)'
#: Every plain-valued property a quadspot reads (nested objects are Mitsuba's to check).
QUADSPOT_PARAMETERS = ANGLE_PARAMETERS + ('profile', 'fixture', 'filename', 'efficacy', 'intensity',
                                          'power', 'texture', 'to_world', 'sampling_weight',
                                          'gobo_tiles', 'gobo_slot', 'gobo_rotation')
_VALUE_TYPES = ('Bool', 'Integer', 'Float', 'Vector', 'Transform', 'Color', 'Spectrum', 'String')
#: The keys of a table row (rig_dict's input).
TABLE_KEYS = ('name', 'position', 'direction', 'target', 'up', 'profile', 'fixture') + \
    ANGLE_PARAMETERS + ('intensity', 'power', 'filename', 'efficacy', 'texture')


# ---------------------------------------------------------------------------
# The checks both emitters make (Python floats and NumPy: no kernel launch).
# ---------------------------------------------------------------------------

def float_value(name, value, single=True):
    """``value`` as a Python float; a ProfileError naming ``name`` if it is not a number.

    With ``single``, a value finite in float64 but beyond float32 (where the renders store it,
    and it would become Inf) is refused too.
    """
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ProfileError(f"{name} = {value!r} is not a number") from None
    if single and math.isfinite(value) and abs(value) > FLOAT32_MAX:
        raise ProfileError(f"{name} = {value:g} is beyond single precision: at most {FLOAT32_MAX:.4g} "
                           f"in magnitude")
    return value


def check_emitted(name, values, what, where=''):
    """Raise ProfileError unless every one of ``values`` is finite in float32 and non-negative.

    ``where``: a prefix naming the fixture in a rig (``"quadrig: fixture 'x': "``).
    """
    values = [float(v) for v in np.ravel(values)]
    if not all(math.isfinite(v) and 0 <= v <= FLOAT32_MAX for v in values):
        shown = values[0] if len(values) == 1 else values
        raise ProfileError(f"{where}{name} = {shown} is not allowed: {what} must be non-negative and "
                           f"finite in single precision (at most {FLOAT32_MAX:.4g})")


def _first_bad(values, names, what, name):
    """check_emitted for the first fixture (column of ``values``: channels x N) with a bad entry."""
    values = np.asarray(values, dtype=np.float64).reshape(-1, len(names))
    bad = ~np.all(np.isfinite(values) & (values >= 0) & (values <= FLOAT32_MAX), axis=0)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        check_emitted(name, values[:, i], what, f"quadrig: fixture '{names[i]}': ")


def check_intensity(values, names):
    """Every fixture's axis intensity (channels x N) finite in float32 and non-negative; an error names the first bad one."""
    _first_bad(values, names, INTENSITY_WHAT, 'intensity')


def check_power(power, by_power, names):
    """Every fixture's power (N) finite in float32 and non-negative, and 0 for those set by intensity."""
    power = np.asarray(power, dtype=np.float64)
    by_power = np.asarray(by_power, dtype=bool)
    _first_bad(np.where(by_power, power, 0.0), names, POWER_WHAT, 'power')
    stray = ~by_power & (power != 0)
    if stray.any():
        i = int(np.nonzero(stray)[0][0])
        raise ProfileError(f"quadrig: fixture '{names[i]}': power = {power[i]:g} is not allowed: this "
                           f"fixture is set by intensity; its power entry must stay 0")


def check_sampling_weight(weight, where=''):
    """Mitsuba's ``sampling_weight`` finite and non-negative (an infinite one renders black, NaN
    fails inside Mitsuba naming no emitter)."""
    weight = float(weight)
    if not (math.isfinite(weight) and 0 <= weight <= FLOAT32_MAX):
        raise ProfileError(f"{where}sampling_weight = {weight} is not allowed: the relative probability "
                           f"of sampling this emitter must be finite and non-negative")


def check_to_world(matrix, where='', names=None):
    """The emitter-to-world transform (4 x 4, or 4 x 4 x N for the N fixtures ``names`` of a rig)
    finite, with an invertible 3 x 3 part (a render maps directions back into the light's frame)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    columns = matrix.reshape(4, 4, -1)
    if names is not None:
        bad = ~np.all(np.isfinite(columns), axis=(0, 1))
        if np.any(bad):
            k = int(np.argmax(bad))
            check_to_world(columns[:, :, k], f"quadrig: fixture '{names[k]}': ")
    if not np.all(np.isfinite(matrix)):
        shown = matrix.reshape(4, 4).tolist() if matrix.size == 16 else 'non-finite entries'
        raise ProfileError(f"{where}to_world = {shown} is not allowed: the emitter-to-world transform "
                           f"must be finite")
    if names is not None:
        for k in np.nonzero(_singular(columns))[0][:1]:
            check_to_world(columns[:, :, k], f"quadrig: fixture '{names[k]}': ")
        return
    linear = columns[:3, :3, :]
    singular = _singular(columns)
    if np.any(singular):
        k = int(np.argmax(singular))
        det = np.linalg.det(linear[:, :, k])
        shown = matrix.reshape(4, 4).tolist() if matrix.size == 16 else linear[:, :, k].tolist()
        raise ProfileError(f"{where}to_world = {shown} is not allowed: its 3x3 part is singular "
                           f"(determinant {det:.3g}), so no light direction can be mapped back; give a "
                           f"rotation, with a scale if any")


def linear_inverse(linear):
    """The inverses and determinants of ``linear`` (n x 3 x 3, float64): the adjugate over the
    determinant, its rows the cross products of the columns (``A^-1 = [a1 x a2, a2 x a0, a0 x a1]^T / det``,
    ``det = a0 . (a1 x a2)``), vectorised (np.linalg.inv and det took 3 and 1 ms for 5000)."""
    a0, a1, a2 = linear[:, :, 0], linear[:, :, 1], linear[:, :, 2]
    rows = np.stack([np.cross(a1, a2), np.cross(a2, a0), np.cross(a0, a1)], axis=1)
    det = np.einsum('nk,nk->n', a0, rows[:, 0])
    with np.errstate(divide='ignore', invalid='ignore'):
        return rows / det[:, None, None], det


def _singular(columns):
    """Which 4 x 4 x N transforms have a singular 3 x 3 part (relative to their largest entry)."""
    linear = np.transpose(columns[:3, :3, :], (2, 0, 1))
    det = linear_inverse(linear)[1]
    scale = np.max(np.abs(linear), axis=(1, 2)) ** 3
    return ~(np.abs(det) > 1e-12 * np.maximum(scale, 1e-300))


def check_unknown(keys, known, what):
    """Name a misspelt parameter at once (``what``: 'quadspot has no parameter', ...)."""
    for key in keys:
        if key not in known:
            raise ProfileError(f"{what} '{key}'{did_you_mean(key, known)}; known parameters: "
                               f"{', '.join(known)}")


def gobo_uv(d, cutoff_angle):
    """The uv of a gobo at local direction ``d`` (Vector3f), as Mitsuba's ``spot``: the outer cone
    of full angle ``cutoff_angle`` (degrees) fills [0, 1]^2, ``uv = 0.5 + 0.5 (x, y) / (z tan)``."""
    import drjit as dr
    import mitsuba as mi
    tan_cutoff = dr.tan(dr.deg2rad(0.5 * cutoff_angle))
    return mi.Point2f(0.5 + 0.5 * d.x / (d.z * tan_cutoff), 0.5 + 0.5 * d.y / (d.z * tan_cutoff))


# ---------------------------------------------------------------------------
# The record.
# ---------------------------------------------------------------------------

def _look_at(position, target, up):
    """The 4 x 4 to_world of Mitsuba's ``look_at`` (local +z toward ``target``, +y toward ``up``:
    columns left = normalize(up x dir), up' = dir x left, dir, position), in Python floats, which a
    table of thousands of rows builds in milliseconds (Mitsuba's own builds each in float32)."""
    d = _normalized([t - p for t, p in zip(target, position)])
    left = _normalized(_cross(up, d))
    new_up = _cross(d, left)
    return np.array([[left[0], new_up[0], d[0], position[0]], [left[1], new_up[1], d[1], position[1]],
                     [left[2], new_up[2], d[2], position[2]], [0.0, 0.0, 0.0, 1.0]])


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _norm(v):
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def _normalized(v):
    length = _norm(v)
    return [c / length for c in v]


class Fixture:
    """One fixture's parameters (see the module's docstring); ``validate()`` checks them.

    Attributes: ``name`` (str), ``profile`` (str), ``angles`` (dict of floats, the angles
    given, a preset's resolved), ``preset`` (str or None), ``intensity`` (list of floats, W/sr
    on the axis or a colour factor with ``power``; one value or one per channel), ``power``
    (float or None), ``matrix`` (4 x 4 NumPy, to_world), ``filename`` and ``efficacy`` (measured),
    ``measured`` (:class:`..measured.Measured` or None, the table read), ``texture`` (a Mitsuba
    texture object, a texture dict or None).
    """

    __slots__ = ('name', 'profile', 'angles', 'preset', 'intensity', 'power', 'matrix', 'filename',
                 'efficacy', 'measured', 'texture')

    def __init__(self, name, profile='soft', angles=None, preset=None, intensity=(1.0,), power=None,
                 matrix=None, filename=None, efficacy=None, measured=None, texture=None):
        self.name, self.preset = name, preset
        self.profile, self.angles = profile, dict(angles or {})
        if preset is not None:  # a preset; explicit profile/angles override it
            from ..fixtures import resolve
            self.profile, self.angles = resolve(preset, profile, self.angles)
        self.intensity = [float(v) for v in (intensity if isinstance(intensity, (list, tuple)) else np.ravel(intensity))]
        self.power = None if power is None else float(power)
        self.matrix = np.eye(4) if matrix is None else np.asarray(matrix, dtype=np.float64).reshape(4, 4)
        self.filename, self.efficacy, self.measured, self.texture = filename, efficacy, measured, texture

    def __repr__(self):
        return f"Fixture({self.name!r}, {self.profile!r}, {self.angles})"

    # -- reading ----------------------------------------------------------
    @classmethod
    def from_row(cls, row, index=0, where='rig_dict'):
        """A fixture from a table row (a dict with the keys of :data:`TABLE_KEYS`; see :func:`.quadrig.rig_dict`).

        Raises ValueError naming the fixture and the key for a bad row (ProfileError for bad
        angles, intensity or power: the quadspot's checks).
        """
        unknown = [k for k in row if k not in TABLE_KEYS]
        if unknown:
            raise ValueError(f"{where}: fixture {row.get('name', index)!r}: unknown key "
                             f"{unknown[0]!r}{did_you_mean(unknown[0], TABLE_KEYS)}; known keys: "
                             f"{', '.join(TABLE_KEYS)}")
        name = row.get('name')
        if not isinstance(name, str) or not name or name in ('type', 'id'):
            raise ValueError(f"{where}: fixture {index}: name = {name!r} must be a unique, "
                             f"non-empty string other than 'type' and 'id'")
        position = _vector(row, 'position', where)
        if (row.get('direction') is None) == (row.get('target') is None):
            raise ValueError(f"{where}: fixture '{name}': give exactly one of direction and target")
        if row.get('direction') is not None:
            target = [p + d for p, d in zip(position, _vector(row, 'direction', where))]
        else:
            target = _vector(row, 'target', where)
        axis = [t - p for t, p in zip(target, position)]
        if not _norm(axis) > 0:
            raise ValueError(f"{where}: fixture '{name}': the beam axis has zero length "
                             f"(target equals position)")
        axis = _normalized(axis)
        if row.get('up') is not None:
            up = _vector(row, 'up', where)
        else:
            up = [0.0, 0.0, 1.0] if abs(axis[2]) < 0.999 else [0.0, 1.0, 0.0]
        if not _norm(_cross(axis, up)) > 1e-9:
            raise ValueError(f"{where}: fixture '{name}': up = {list(up)} is parallel to the beam axis")
        get = {k: row.get(k) for k in TABLE_KEYS}
        angles = {k: float_value(k, get[k]) for k in ANGLE_PARAMETERS if get[k] is not None}
        if get['intensity'] is not None and get['power'] is not None:
            raise ProfileError(f"{where}: fixture '{name}': intensity and power were both given; set one")
        intensity = (1.0,) if get['intensity'] is None else np.ravel(get['intensity']).astype(np.float64).tolist()
        if len(intensity) not in (1, 3):
            raise ValueError(f"{where}: fixture '{name}': intensity = {get['intensity']!r} must be a number "
                             f"or [r, g, b]")
        return cls(name, profile=None if get['profile'] is None else str(get['profile']), angles=angles,
                   preset=None if get['fixture'] is None else str(get['fixture']), intensity=intensity,
                   power=None if get['power'] is None else float_value('power', get['power']),
                   matrix=_look_at(position, target, up),
                   filename=None if get['filename'] is None else str(get['filename']),
                   efficacy=None if get['efficacy'] is None else float(get['efficacy']),
                   texture=get['texture'])._defaults()

    @classmethod
    def from_properties(cls, props, name=None):
        """A fixture from the Mitsuba ``Properties`` of a quadspot (XML or ``mi.load_dict``), checked as
        it is read: a misspelt parameter (named with the likely one), the angles as numbers, a
        preset, intensity and power not both, a plain intensity (float, rgb, spectrum values) and
        the power finite in float32 and non-negative. The distribution's source is checked by
        :meth:`check_source`. ``intensity`` is the plain value given (``[1.0]`` for none or a texture)."""
        import mitsuba as mi
        check_unknown([key for key in props.keys() if props.type(key).name in _VALUE_TYPES], QUADSPOT_PARAMETERS,
                      'quadspot has no parameter')
        given = {key: float_value(key, props.get(key)) for key in ANGLE_PARAMETERS if key in props}
        if 'intensity' in props and 'power' in props:
            raise ProfileError(
                "intensity and power were both given; set one: intensity is the radiant "
                "intensity on the axis (W/sr), power the total flux (W)")
        intensity = [1.0]
        if 'intensity' in props:
            kind = props.type('intensity')
            values = None
            if kind == mi.Properties.Type.Float:
                values = intensity = [props.get('intensity')]
            elif kind == mi.Properties.Type.Color:
                values = intensity = list(props.get('intensity'))
            elif kind == mi.Properties.Type.Spectrum:  # <spectrum value="-1"/> would otherwise load
                values = list(props.get('intensity').values)
            elif kind == mi.Properties.Type.String:
                raise ProfileError(f"intensity = {props.get('intensity')!r} is not a number or a spectrum")
            if values is not None:  # else a texture object: the quadspot checks it after loading
                check_emitted('intensity', values, INTENSITY_WHAT)
        power = None
        if 'power' in props:
            power = float_value('power', props.get('power'))
            check_emitted('power', [power], POWER_WHAT)
        matrix = np.array(props.get('to_world').matrix, dtype=np.float64) if 'to_world' in props else None
        return cls(name, profile=props.get('profile') if 'profile' in props else None, angles=given,
                   preset=props.get('fixture') if 'fixture' in props else None, intensity=intensity, power=power,
                   matrix=matrix, filename=props.get('filename') if 'filename' in props else None,
                   efficacy=props.get('efficacy') if 'efficacy' in props else None,
                   texture=props.get('texture') if 'texture' in props else None)._defaults()

    def _defaults(self):
        if self.profile is None:
            self.profile = 'soft'
        return self

    def check_source(self, where=''):
        """The distribution's source: ``filename``/``efficacy`` only with ``profile="measured"``, a
        known profile, and for ``measured`` the file (read here once). Returns → self."""
        if self.profile != 'measured':
            for key, value in (('filename', self.filename), ('efficacy', self.efficacy)):
                if value is not None:
                    raise ProfileError(f"{where}{key} is a parameter of profile 'measured' only; "
                                       f"this emitter has profile = {self.profile!r}")
            profiles.profile_class(self.profile)
        elif self.measured is None:
            self.measured = read_measured(self.filename, self.efficacy, self.angles)
        return self

    def validate(self, where=''):
        """The checks a quadspot makes of these values (profile and angles, intensity, power,
        to_world, the measured file), in Python floats. Reads the measured file. Returns → self."""
        self.check_source(where)
        if self.profile != 'measured':
            profiles.check_parameters(self.profile, **self.angles)
        check_emitted('intensity', self.intensity, INTENSITY_WHAT, where)
        if self.power is not None:
            check_emitted('power', [self.power], POWER_WHAT, where)
        check_to_world(self.matrix, where)
        return self

    # -- writing ----------------------------------------------------------
    def to_row(self, texture_key=None):
        """The record as a JSON-ready row of the rig's ``fixtures`` table (``texture_key``: the
        name of the rig's property holding its texture)."""
        row = {'name': self.name, 'profile': self.profile, 'angles': self.angles,
               'intensity': self.intensity, 'matrix': self.matrix.ravel().tolist()}
        for key in ('preset', 'power', 'filename', 'efficacy'):
            if getattr(self, key) is not None:
                row[key] = getattr(self, key)
        if texture_key is not None:
            row['texture'] = texture_key
        return row

    @classmethod
    def from_table_row(cls, row, textures):
        """The inverse of :meth:`to_row` (``textures``: property name -> texture object)."""
        fixture = cls(row['name'], profile=row['profile'], angles=row['angles'], intensity=row['intensity'],
                      power=row.get('power'), matrix=row['matrix'], filename=row.get('filename'),
                      efficacy=row.get('efficacy'), texture=textures.get(row.get('texture')))
        fixture.preset = row.get('preset')  # the angles are resolved already
        return fixture

    def quadspot_dict(self):
        """A ``quadspot`` dict for :func:`mitsuba.load_dict` (the same fixture as its own emitter)."""
        import mitsuba as mi
        spot = {'type': 'quadspot', 'profile': self.profile,
                'to_world': mi.ScalarTransform4f(self.matrix.tolist())}
        if self.preset is not None:
            spot['fixture'] = self.preset
        spot.update({k: float(v) for k, v in self.angles.items()})
        for key in ('power', 'efficacy'):
            if getattr(self, key) is not None:
                spot[key] = float(getattr(self, key))
        if self.filename is not None:
            spot['filename'] = self.filename
        if self.power is None or self.intensity != [1.0]:
            value = self.intensity if len(self.intensity) == 3 else self.intensity * 3
            spot['intensity'] = {'type': 'rgb', 'value': [float(v) for v in value]}
        if self.texture is not None:
            spot['texture'] = self.texture
        return spot


def read_measured(filename, efficacy, angles=()):
    """The :class:`..measured.Measured` table of ``profile="measured"`` (checks as a quadspot's)."""
    if filename is None:
        raise ProfileError("profile 'measured' needs filename: an IES (.ies) or "
                           "EULUMDAT (.ldt) photometric file")
    if angles:
        raise ProfileError(f"profile 'measured' takes its distribution from the file; "
                           f"remove {', '.join(angles)}")
    from .. import measured
    filename = str(filename)
    if not filename.strip():
        raise ProfileError(f"filename = {filename!r} is empty: profile 'measured' needs the path of "
                           f"an IES (.ies) or EULUMDAT (.ldt) photometric file")
    efficacy = measured.DEFAULT_EFFICACY if efficacy is None else float_value('efficacy', efficacy, single=False)
    import mitsuba as mi
    path = mi.file_resolver().resolve(filename)
    return measured.Measured(str(path), efficacy=efficacy)


def _vector(row, key, where):
    """Row entry ``key`` as three finite Python floats (a ValueError naming the fixture otherwise)."""
    value = row[key]
    try:
        value = [float(v) for v in (value.tolist() if hasattr(value, 'tolist') else value)]
    except (TypeError, ValueError):
        value = None
    if value is None or len(value) != 3 or not all(math.isfinite(v) for v in value):
        raise ValueError(f"{where}: fixture '{row.get('name')}': {key} = {row[key]!r} must be three "
                         f"finite numbers [x, y, z]")
    return value
