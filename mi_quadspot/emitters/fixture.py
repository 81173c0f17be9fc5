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

__all__ = ['Fixture', 'TABLE_KEYS', 'float_value', 'check_emitted', 'check_intensity', 'check_power',
           'check_to_world', 'check_unknown', 'gobo_uv', 'INTENSITY_WHAT', 'POWER_WHAT']

INTENSITY_WHAT = 'a radiant intensity (W/sr on the beam axis)'
POWER_WHAT = 'the emitted flux (W)'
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


def check_to_world(matrix, where=''):
    """The emitter-to-world transform (4 x 4, or 4 x 4 x N) finite."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if not np.all(np.isfinite(matrix)):
        shown = matrix.reshape(4, 4).tolist() if matrix.size == 16 else 'non-finite entries'
        raise ProfileError(f"{where}to_world = {shown} is not allowed: the emitter-to-world transform "
                           f"must be finite")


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
    """The 4 x 4 to_world of Mitsuba's ``look_at`` (local +z toward ``target``, +y toward ``up``),
    computed by Mitsuba itself so that a table gives the very float32 frames a quadspot's
    ``<lookat>`` gives."""
    import mitsuba as mi
    m = mi.ScalarTransform4f().look_at(origin=position.tolist(), target=target.tolist(), up=up.tolist()).matrix
    return np.array(m, dtype=np.float64).reshape(4, 4)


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
        self.intensity = [float(v) for v in np.ravel(intensity)]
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
        target = position + _vector(row, 'direction', where) if row.get('direction') is not None \
            else _vector(row, 'target', where)
        axis = target - position
        if not np.linalg.norm(axis) > 0:
            raise ValueError(f"{where}: fixture '{name}': the beam axis has zero length "
                             f"(target equals position)")
        axis = axis / np.linalg.norm(axis)
        if row.get('up') is not None:
            up = _vector(row, 'up', where)
        else:
            up = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.999 else np.array([0.0, 1.0, 0.0])
        if not np.linalg.norm(np.cross(axis, up)) > 1e-9:
            raise ValueError(f"{where}: fixture '{name}': up = {up.tolist()} is parallel to the beam axis")
        get = {k: row.get(k) for k in TABLE_KEYS}
        angles = {k: float_value(k, get[k]) for k in ANGLE_PARAMETERS if get[k] is not None}
        if get['intensity'] is not None and get['power'] is not None:
            raise ProfileError(f"{where}: fixture '{name}': intensity and power were both given; set one")
        intensity = (1.0,) if get['intensity'] is None else np.asarray(get['intensity'], dtype=np.float64).ravel()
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

    def _defaults(self):
        if self.profile is None:
            self.profile = 'soft'
        return self

    def validate(self, where=''):
        """The checks a quadspot makes of these values (profile and angles, intensity, power,
        to_world, the measured file), in Python floats. Reads the measured file. Returns → self."""
        if self.profile != 'measured':
            for key, value in (('filename', self.filename), ('efficacy', self.efficacy)):
                if value is not None:
                    raise ProfileError(f"{where}{key} is a parameter of profile 'measured' only; "
                                       f"this emitter has profile = {self.profile!r}")
            profiles.check_parameters(self.profile, **self.angles)
        elif self.measured is None:
            self.measured = read_measured(self.filename, self.efficacy, self.angles)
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
    value = np.asarray(row[key], dtype=np.float64).ravel()
    if value.shape != (3,) or not np.all(np.isfinite(value)):
        raise ValueError(f"{where}: fixture '{row.get('name')}': {key} = {row[key]!r} must be three "
                         f"finite numbers [x, y, z]")
    return value
