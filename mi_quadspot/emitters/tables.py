"""A rig's per-fixture kernel tables: opaque Dr.Jit arrays gathered by fixture index, and the profile families.

Every fixture's parameters are entries of arrays that the kernels gather by the fixture's
index, so the traced kernels do not grow with the number of fixtures. What differs between
fixtures' profiles (the profile, the angles that set it, a measured table, a gobo) is one
:class:`Family` per distinct combination: one row of one table that every per-profile
evaluation goes through (:func:`per_family`).
"""

import copy

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import profiles
from ..profiles import ANGLE_PARAMETERS

__all__ = ['Family', 'family_key', 'table', 'upload', 'per_family', 'SAFE_ANGLES', 'luminance']

#: Angles put on the lanes of other families when a family's profile is evaluated for all lanes
#: (the result is selected away): valid for every family, so no NaN reaches a derivative there.
SAFE_ANGLES = {'beam_angle': 20.0, 'field_angle': 30.0, 'exponent': 10.0, 'cutoff_angle': 60.0}


class Family:
    """Fixtures that share a profile, the names of the angles that set it, a measured table and a gobo.

    The table row every per-profile evaluation goes through: ``make`` gives
    the :mod:`profiles` (or :class:`measured.Measured`) object for the
    gathered angles of some lanes; ``texture`` is the gobo or None.
    ``precompute`` builds the profile of every fixture once (per update), and
    ``at`` gathers one fixture's from it: what the selection loops evaluate,
    so that no loop step converts angles to ``tau`` (a dual profile's ``k``,
    a ramp's ends) again.
    """

    def __init__(self, profile, names, measured, texture):
        self.profile, self.names, self.measured, self.texture = profile, names, measured, texture
        self.built = {}  # name -> (profile over all fixtures, its per-fixture arrays)

    def make(self, angles, mask, without=None):
        """The profile for angles ``angles`` (dict name -> Float per lane), valid on ``mask``'s lanes
        (``without``: an angle left out, e.g. the cutoff for the open profile)."""
        if self.measured is not None:
            return self.measured
        values = {n: dr.select(mask, angles[n], SAFE_ANGLES[n]) for n in self.names if n != without}
        return profiles.make_profile(self.profile, check=False, **values)

    def precompute(self, angles, mask, name='select'):
        """The profile over all fixtures from NumPy ``angles`` (float64, one entry each; ``mask``:
        this family's lanes, NumPy bool), built in NumPy and uploaded (no kernel is traced).

        Its per-fixture arrays become opaque kernel parameters, read by :meth:`at`. ``name``:
        ``select`` (what the selection evaluates) or ``emit`` (the profiles as given).
        """
        if self.measured is not None:
            return
        values = {n: np.where(mask, angles[n], SAFE_ANGLES[n]) for n in self.names}
        built = profiles.make_profile(self.profile, check=False, **values)
        width = len(mask)
        tables, state = {}, {}  # one table per array: a profile's u_end is often its u_support itself,
        for k, v in vars(built).items():  # and one table gathers once where two would gather twice
            if isinstance(v, np.ndarray) and v.shape == (width,):
                if id(v) not in tables:
                    tables[id(v)] = upload(v)
                state[k] = tables[id(v)]
        skeleton = copy.copy(built)
        for key, value in state.items():  # the Dr.Jit tables, not NumPy, wherever a kernel reads them
            setattr(skeleton, key, value)
        self.built[name] = (skeleton, state)

    def at(self, i, active=True, name='select'):
        """Fixture ``i``'s profile (lanes of this family), gathered from :meth:`precompute`'s arrays."""
        if self.measured is not None:
            return self.measured
        built, state = self.built[name]
        prof = copy.copy(built)
        for key, value in state.items():
            setattr(prof, key, dr.gather(type(value), value, i, active))
        return prof

    def describe(self):
        if self.measured is not None:
            return f"measured {self.measured.photometry.path}"
        return f"{self.profile} set by {', '.join(self.names)}"


def family_key(record):
    """What makes two fixtures (:class:`.fixture.Fixture` records) one family: profile, the angles
    given, the measured file and efficacy, the gobo object."""
    measured = record.measured
    mkey = None if measured is None else (str(measured.photometry.path), measured.efficacy)
    return (record.profile, tuple(n for n in ANGLE_PARAMETERS if n in record.angles),
            mkey, None if record.texture is None else id(record.texture))


def table(value, width=None):
    """``value`` as an opaque kernel parameter of ``width`` entries (default its own), at least two.

    A width-1 ``value`` is a uniform value, spread to every entry. Dr.Jit reads a width-1 array
    without a gather: a rig of one fixture compiled other, smaller kernels than every larger rig
    (a first render of 0.24 s against 0.57 s for two, bench_rig); a second entry is never read.
    """
    width = max(dr.width(value) if width is None else width, 2)
    if dr.width(value) != width:
        value = dr.gather(type(value), value, dr.minimum(dr.arange(mi.UInt32, width), dr.width(value) - 1))
    dr.make_opaque(value)
    return value


def upload(values, kind=None):
    """NumPy ``values`` (N, or channels x N) as an opaque kernel table (:func:`table`) of type ``kind``
    (default ``mi.Float``; a Vector/Point/Matrix type takes ``channels x N``), padded to two entries
    by repeating the last: a copy to the device, no kernel traced or launched."""
    kind = mi.Float if kind is None else kind
    values = np.asarray(values)
    if values.shape[-1] < 2:
        values = np.concatenate([values, values[..., -1:]], axis=-1)
    scalar = dr.type_v(kind)
    dtype = {dr.VarType.Float32: np.float32, dr.VarType.UInt32: np.uint32, dr.VarType.Int32: np.int32,
             dr.VarType.Bool: np.bool_}[scalar]
    values = np.ascontiguousarray(values, dtype=dtype)
    if values.ndim == 1:
        value = kind(values)
    else:
        leaf = {np.float32: mi.Float, np.uint32: mi.UInt32, np.int32: mi.Int32, np.bool_: mi.Bool}[dtype]
        value = kind(*[leaf(row) for row in values.reshape(-1, values.shape[-1])])
    dr.make_opaque(value)
    return value


def per_family(families, kind, fn, angles, mask=True, index=None):
    """``fn(family, profile, lanes)`` of each lane's family, selected by ``kind`` (the one table).

    The profile is made from ``angles``, or (``index`` given) gathered precomputed for fixture
    ``index`` (:meth:`Family.at`), which spares converting angles where none is differentiated.
    """
    result = None
    for g, fam in enumerate(families):
        lanes = (kind == g) & mask
        prof = fam.make(angles, lanes) if index is None else fam.at(dr.select(lanes, index, 0), lanes, 'emit')
        value = fn(fam, prof, lanes)
        if result is None:
            result = value
        elif isinstance(value, tuple):
            result = tuple(dr.select(lanes, v, r) for v, r in zip(value, result))
        else:
            result = dr.select(lanes, value, result)
    return result


def luminance(spectrum):
    """Mean over the colour channels: positive wherever any channel is (each channel scaled before
    the sum, so that channels up to float32's largest value do not overflow it)."""
    n = len(spectrum)
    return sum(spectrum[k] * (1.0 / n) for k in range(n))
