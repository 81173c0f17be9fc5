"""Measured luminaires: the ``measured`` emitter profile from IES/EULUMDAT tables, their beam and field angles, and fits of the fast profiles.

Three pieces, all on :class:`mi_quadspot.photometry.Photometry` tables:

- :class:`Measured`: the intensity of a file's table, bilinearly interpolated
  in (vertical angle, C-plane) exactly as :meth:`Photometry.intensity`
  interpolates it, with its exact flux and exact importance sampling (marginal
  in the vertical angle weighted by ``sin(theta) dtheta``, conditional in the
  azimuth, both inverted in closed form or by Newton-bisection on their
  closed-form integrals).  Every sampled direction has ``value / pdf = flux``.
  It runs on NumPy (float64) and on Dr.Jit arrays, like :mod:`profiles`.
- :func:`measured_angles`: beam and field angles from data (50% and 10% of the
  axis intensity of the azimuth-averaged profile, the paper's Terminology),
  and the IES-style ones relative to the maximum.

The fits of the fast profiles to a table are in :mod:`mi_quadspot.fit`
(:func:`~mi_quadspot.fit.fit_profiles`).

Frame: the emitter's local +z is the file's vertical angle 0 (the nadir of a
type C photometry, the beam axis of a downlight); the C-plane angle is the
azimuth ``phi = atan2(y, x)`` in the local frame, C0 along +x, C90 along +y.
"""

import math

import numpy as np

from . import photometry as _photometry
from . import profiles
from .xp import FLOAT32_MAX, dr, is_drjit, namespace, newton_bisect, sin_minus_x_cos, x_sin_minus_vers

__all__ = ['Measured', 'MeasuredError', 'DEFAULT_EFFICACY', 'measured_angles', 'relative_profile']

#: Luminous efficacy (lm/W) that turns candela into W/sr by default: 683 lm/W is the
#: definition of the candela (monochromatic 540 THz, about 555 nm).  White light has less
#: (about 250-350 lm/W of radiation for white LEDs); set ``efficacy`` for that.
DEFAULT_EFFICACY = 683.0



class MeasuredError(ValueError):
    """A measured table that cannot be used as asked: the message says which file and why."""


def _cell_integral(a, b, sin0, cos0, x):
    """``int_0^x (a + b t) sin(theta_0 + t) dt``: the solid angle integral across part of a theta cell.

    ``a + b t`` is the azimuth integral of the intensity, linear across the cell
    (bilinear interpolation); ``sin0, cos0`` are of the cell's first angle.
    """
    return (a * (sin0 * namespace(x).sin(x) + cos0 * profiles.theta_to_u(x))
            + b * (sin0 * x_sin_minus_vers(x) + cos0 * sin_minus_x_cos(x)))


class Measured:
    """The intensity table of a photometric file as an intensity distribution, with the interface of :class:`profiles.Profile`.

    The radiant intensity toward a local direction is
    ``intensity_scale * value_direction(x, y, z)`` (W/sr): ``value_direction``
    is the file's candela ``I`` bilinearly interpolated in (theta, C angle),
    the same interpolant as :meth:`Photometry.intensity` (zero outside the
    measured vertical range, the azimuth unfolded by the file's symmetry),
    divided by the table's largest value, so it peaks at 1 like ``D``;
    ``intensity_scale = I_max * scale / efficacy``.  ``efficacy`` (lm/W)
    turns candela into W/sr (default :data:`DEFAULT_EFFICACY`); ``scale``
    multiplies further (1 by default; the emitter's ``intensity`` plays that
    role).

    Siblings, as for the analytic profiles: :meth:`value_direction`,
    :meth:`flux` (its exact integral over the sphere, sr; times
    ``intensity_scale`` the radiant flux in W, :meth:`radiant_flux`),
    :meth:`sample_direction` (directions with density ``value / flux`` per
    steradian), :meth:`invert_direction` (its inverse) and
    :meth:`pdf_direction`.

    Parameter ``photometry`` (:class:`Photometry` or a path): the table.
    """

    name = 'measured'

    def __init__(self, photometry, efficacy=DEFAULT_EFFICACY, scale=1.0):
        if not isinstance(photometry, _photometry.Photometry):
            photometry = _photometry.read(photometry)
        efficacy = float(efficacy)
        if not (math.isfinite(efficacy) and efficacy > 0):
            raise MeasuredError(f"efficacy = {efficacy:g} is not allowed: the luminous efficacy "
                                f"(lm/W) that turns candela into W/sr must be positive and finite")
        self.photometry = photometry
        self.efficacy = efficacy
        self.scale = float(scale)
        v = photometry.vertical_angles  # within 0..180: Photometry checks it, the readers snap to it
        if v.size < 2:
            raise MeasuredError(f"{photometry.path}: one vertical angle ({v[0]:g} degrees) spans "
                                f"no solid angle; a measured profile needs at least two")
        h, table = photometry.unfolded_planes()                         # (n_phi, n_theta) cd
        if not np.all(np.isfinite(table)) or np.any(table < 0):
            raise MeasuredError(f"{photometry.path}: the candela table has negative or "
                                f"non-finite values")
        self.theta = np.radians(v)                                      # (n_theta,)
        self.phi = np.radians(h)                                        # (n_phi,), 0 .. 2 pi
        peak = float(table.max())
        if not peak > 0:
            raise MeasuredError(f"{photometry.path}: the table emits nothing (all zero)")
        self.intensity_scale = peak * self.scale / self.efficacy        # W/sr at value 1
        # Renders are in float32: a scale (or its flux, up to 4 pi times more) beyond it is Inf there.
        if not (math.isfinite(self.intensity_scale) and
                self.intensity_scale * 4 * math.pi <= FLOAT32_MAX):
            raise MeasuredError(
                f"{photometry.path}: a peak of {peak:g} cd{'' if self.scale == 1 else f' times {self.scale:g}'} "
                f"at efficacy = {self.efficacy:g} lm/W is {self.intensity_scale:g} W/sr, beyond single "
                f"precision: peak * scale / efficacy must be at most {FLOAT32_MAX / (4 * math.pi):.4g} "
                f"W/sr (raise efficacy or scale the table down)")
        self.table = table / peak                                       # relative, max 1
        dphi = np.diff(self.phi)
        segments = 0.5 * (self.table[1:] + self.table[:-1]) * dphi[:, None]   # trapezoid: exact
        # Cumulative azimuth integral per theta node, (n_theta, n_phi), and the row totals.
        self.phi_cdf = np.concatenate([np.zeros((1, v.size)), np.cumsum(segments, axis=0)]).T
        self.ring = self.phi_cdf[:, -1]                                 # int I dphi, (n_theta,)
        # Mass of each theta cell: int (a + b t) sin(theta_i + t) dt over the cell.
        width = np.diff(self.theta)
        slope = np.diff(self.ring) / width
        self.cell_mass = _cell_integral(self.ring[:-1], slope, np.sin(self.theta[:-1]),
                                        np.cos(self.theta[:-1]), width)
        self.theta_cdf = np.concatenate([[0.0], np.cumsum(self.cell_mass)])
        if not self.theta_cdf[-1] > 0:
            raise MeasuredError(f"{photometry.path}: the table emits nothing (all zero)")
        self._dr_tables = {}

    # -- tables per back end --------------------------------------------------
    def _tables(self, like):
        """The tables as arrays of ``like``'s type (Dr.Jit) or as NumPy arrays."""
        if not is_drjit(like):
            return {'theta': self.theta, 'phi': self.phi, 'table': self.table.ravel(),
                    'phi_cdf': self.phi_cdf.ravel(), 'theta_cdf': self.theta_cdf,
                    'ring': self.ring, 'mass': self.cell_mass}
        t = type(like)
        if t not in self._dr_tables:
            self._dr_tables[t] = {name: t(np.asarray(value, dtype=np.float64).ravel())
                                  for name, value in self._tables(None).items()}
        return self._dr_tables[t]

    @staticmethod
    def _gather(tables, name, index, like):
        table = tables[name]
        if isinstance(table, np.ndarray):
            return table[index]
        return dr.gather(type(like), table, index)

    @staticmethod
    def _interval(tables, name, x, like):
        """Index ``i`` with ``nodes[i] <= x < nodes[i + 1]``, clipped to the intervals."""
        nodes = tables[name]
        n = len(nodes)
        if isinstance(nodes, np.ndarray):
            return np.clip(np.searchsorted(nodes, x, side='right') - 1, 0, n - 2)
        index_t = dr.uint32_array_t(type(like))
        upper = dr.binary_search(0, n - 1, lambda j: dr.gather(type(like), nodes, j) <= x)
        return index_t(dr.clip(dr.int32_array_t(type(like))(upper) - 1, 0, n - 2))

    # -- evaluation -------------------------------------------------------------
    def flux(self):
        """The exact integral of :meth:`value_direction` over the sphere (sr)."""
        return float(self.theta_cdf[-1])

    def radiant_flux(self):
        """Total radiant flux in W (lumens with ``efficacy=1``): ``intensity_scale * flux()``."""
        return self.intensity_scale * self.flux()

    def value_angles(self, theta, phi):
        """Relative intensity at vertical angle ``theta`` and C angle ``phi`` in [0, 2 pi] (radians)."""
        tables = self._tables(theta)
        xp = namespace(theta, phi)
        n_theta = self.theta.size
        i = self._interval(tables, 'theta', theta, theta)
        j = self._interval(tables, 'phi', phi, theta)
        t0, t1 = self._gather(tables, 'theta', i, theta), self._gather(tables, 'theta', i + 1, theta)
        p0, p1 = self._gather(tables, 'phi', j, theta), self._gather(tables, 'phi', j + 1, theta)
        wt = xp.minimum(xp.maximum((theta - t0) / (t1 - t0), 0.0), 1.0)
        wp = xp.minimum(xp.maximum((phi - p0) / (p1 - p0), 0.0), 1.0)
        g = lambda jj, ii: self._gather(tables, 'table', jj * n_theta + ii, theta)
        low = (1 - wt) * g(j, i) + wt * g(j, i + 1)
        high = (1 - wt) * g(j + 1, i) + wt * g(j + 1, i + 1)
        inside = (theta >= self.theta[0]) & (theta <= self.theta[-1])
        return xp.select(inside, (1 - wp) * low + wp * high, 0.0)

    def value_direction(self, x, y, z):
        """Relative intensity (at most 1) toward the local direction ``(x, y, z)`` (need not be normalised)."""
        theta, phi = _angles(x, y, z)
        return self.value_angles(theta, phi)

    def pdf_direction(self, x, y, z):
        """Density per steradian of :meth:`sample_direction`'s directions: ``value / flux``."""
        return self.value_direction(x, y, z) / self.flux()

    # -- sampling ---------------------------------------------------------------
    _iterations = 24  # Newton-bisection on a theta cell: converged well before (float64 too)

    def sample_direction(self, xi_theta, xi_phi):
        """Local unit direction ``(x, y, z)`` with density ``value / flux`` from two uniform variates."""
        theta, phi = self.sample_angles(xi_theta, xi_phi)
        xp = namespace(theta, phi)
        s = xp.sin(theta)
        return s * xp.cos(phi), s * xp.sin(phi), xp.cos(theta)

    def sample_angles(self, xi_theta, xi_phi):
        """``(theta, phi)`` in radians: the marginal in theta, then the conditional in phi."""
        like = xi_theta
        tables = self._tables(like)
        xp = namespace(xi_theta, xi_phi)
        n_theta = self.theta.size
        # Marginal: the theta cell by the cumulative cell masses, then within it the inverse of
        # the closed-form integral by Newton-bisection (the integrand (a + b t) sin is >= 0).
        target = xi_theta * self.flux()
        i = self._interval(tables, 'theta_cdf', target, like)
        t0, t1 = self._gather(tables, 'theta', i, like), self._gather(tables, 'theta', i + 1, like)
        a0, a1 = self._gather(tables, 'ring', i, like), self._gather(tables, 'ring', i + 1, like)
        width = t1 - t0
        b = (a1 - a0) / width
        sin0, cos0 = xp.sin(t0), xp.cos(t0)
        rest = xp.maximum(target - self._gather(tables, 'theta_cdf', i, like), 0.0)
        rest = xp.minimum(rest, self._gather(tables, 'mass', i, like))
        x = newton_bisect(
            lambda x: _cell_integral(a0, b, sin0, cos0, x),
            lambda x: (a0 + b * x) * xp.sin(t0 + x), rest, 0 * xi_theta, width, self._iterations)
        theta = t0 + x
        # Conditional: the azimuth integral is linear in theta across the cell (bilinear), so the
        # cumulative azimuth integral at theta interpolates the two rows' cumulative sums.
        w = xp.minimum(xp.maximum(x / width, 0.0), 1.0)
        n_phi = self.phi.size
        cdf_at = lambda jj: ((1 - w) * self._gather(tables, 'phi_cdf', i * n_phi + jj, like)
                             + w * self._gather(tables, 'phi_cdf', (i + 1) * n_phi + jj, like))
        ring = (1 - w) * a0 + w * a1
        goal = xi_phi * ring
        if isinstance(tables['phi'], np.ndarray):
            j = _np_row_search(self.phi_cdf, i, w, goal)
        else:
            index_t = dr.uint32_array_t(type(like))
            upper = dr.binary_search(0, n_phi - 1, lambda jj: cdf_at(jj) <= goal)
            j = index_t(dr.clip(dr.int32_array_t(type(like))(upper) - 1, 0, n_phi - 2))
        p0, p1 = self._gather(tables, 'phi', j, like), self._gather(tables, 'phi', j + 1, like)
        row = lambda jj: ((1 - w) * self._gather(tables, 'table', jj * n_theta + i, like)
                          + w * self._gather(tables, 'table', jj * n_theta + i + 1, like))
        f0, f1 = row(j), row(j + 1)
        span = p1 - p0
        slope = (f1 - f0) / span
        r = xp.maximum(goal - cdf_at(j), 0.0)
        # f0 y + slope y^2 / 2 = r, in the form without cancellation.
        denom = f0 + xp.sqrt(xp.maximum(f0 * f0 + 2 * slope * r, 0.0))
        y = xp.select(denom > 0, 2 * r / xp.select(denom > 0, denom, 1.0), xi_phi * span)
        phi = p0 + xp.minimum(xp.maximum(y, 0.0), span)
        return theta, phi

    def invert_direction(self, x, y, z):
        """Inverse of :meth:`sample_direction`: the two uniform variates that give the direction ``(x, y, z)``."""
        theta, phi = _angles(x, y, z)
        tables = self._tables(theta)
        xp = namespace(theta, phi)
        n_theta, n_phi = self.theta.size, self.phi.size
        i = self._interval(tables, 'theta', theta, theta)
        t0, t1 = self._gather(tables, 'theta', i, theta), self._gather(tables, 'theta', i + 1, theta)
        a0, a1 = self._gather(tables, 'ring', i, theta), self._gather(tables, 'ring', i + 1, theta)
        width = t1 - t0
        dx = xp.minimum(xp.maximum(theta - t0, 0.0), width)
        part = _cell_integral(a0, (a1 - a0) / width, xp.sin(t0), xp.cos(t0), dx)
        xi_theta = (self._gather(tables, 'theta_cdf', i, theta) + part) / self.flux()
        w = dx / width
        j = self._interval(tables, 'phi', phi, theta)
        p0, p1 = self._gather(tables, 'phi', j, theta), self._gather(tables, 'phi', j + 1, theta)
        row = lambda jj: ((1 - w) * self._gather(tables, 'table', jj * n_theta + i, theta)
                          + w * self._gather(tables, 'table', jj * n_theta + i + 1, theta))
        c0 = ((1 - w) * self._gather(tables, 'phi_cdf', i * n_phi + j, theta)
              + w * self._gather(tables, 'phi_cdf', (i + 1) * n_phi + j, theta))
        f0, f1 = row(j), row(j + 1)
        yy = phi - p0
        part_phi = f0 * yy + 0.5 * (f1 - f0) / (p1 - p0) * yy * yy
        ring = (1 - w) * a0 + w * a1
        xi_phi = (c0 + part_phi) / xp.select(ring > 0, ring, 1.0)
        return xi_theta, xi_phi

    # -- summary ----------------------------------------------------------------
    def cutoff_angle(self):
        """Full angle in degrees of the cone outside which the table is zero."""
        lit = np.nonzero(self.ring > 0)[0]
        last = min(lit[-1] + 1, self.theta.size - 1)
        return float(2 * np.degrees(self.theta[last]))

    @property
    def u_end(self):
        """Versine of the half angle of the outer cone (:meth:`cutoff_angle`), as ``Profile.u_end``."""
        return profiles.angle_to_u(self.cutoff_angle())

    def describe(self):
        """Python-float summary, as :meth:`profiles.Profile.describe`: measured beam and field angles
        (degrees, NaN where the table has none), flux (sr), and the file, efficacy, intensity scale
        (W/sr) and radiant flux (W)."""
        angles = measured_angles(self.photometry, strict=False)
        nan_if_none = lambda x: math.nan if x is None else x
        return {'profile': self.name, 'beam_angle': nan_if_none(angles['beam_angle']),
                'field_angle': nan_if_none(angles['field_angle']),
                'cutoff_angle': self.cutoff_angle(), 'filename': str(self.photometry.path),
                'efficacy': self.efficacy, 'intensity_scale': self.intensity_scale,
                'flux': self.flux(), 'radiant_flux_W': self.radiant_flux()}

    def __repr__(self):
        return f'Measured({self.describe()})'


def _angles(x, y, z):
    """Vertical angle in [0, pi] and azimuth in [0, 2 pi) of a local direction (radians)."""
    if is_drjit(x, y, z):
        # Guarded on the axis, where sqrt and atan2 have no derivative (AD would give NaN).
        r2 = x * x + y * y
        theta = dr.atan2(dr.sqrt(dr.maximum(r2, 1e-30)), z)
        phi = dr.atan2(y, dr.select(r2 > 0, x, 1.0))
        return theta, dr.select(phi < 0, phi + 2 * math.pi, phi)
    theta = np.arctan2(np.hypot(x, y), z)
    phi = np.arctan2(y, x)
    return theta, np.where(phi < 0, phi + 2 * math.pi, phi)


def _np_row_search(phi_cdf, i, w, goal):
    """NumPy side of the conditional's search: the azimuth segment holding ``goal``."""
    i, w, goal = np.broadcast_arrays(np.asarray(i), np.asarray(w, dtype=float),
                                     np.asarray(goal, dtype=float))
    rows = (1 - w)[..., None] * phi_cdf[i] + w[..., None] * phi_cdf[i + 1]
    upper = (rows <= goal[..., None]).sum(axis=-1)
    return np.clip(upper - 1, 0, phi_cdf.shape[1] - 2)


# ---------------------------------------------------------------------------
# Beam and field angles of a measured table.
# ---------------------------------------------------------------------------

def relative_profile(photometry):
    """(vertical angles in degrees, azimuth-averaged intensity over its axis value).

    Raises MeasuredError when the table has no vertical angle 0 or nothing on the axis.
    """
    theta, mean = photometry.axial_profile()
    if not abs(theta[0]) < 1e-9:
        raise MeasuredError(f"{photometry.path}: the vertical angles start at {theta[0]:g} "
                            f"degrees; the axis intensity (vertical angle 0) is not measured")
    if not mean[0] > 0:
        raise MeasuredError(f"{photometry.path}: the intensity on the axis is {mean[0]:g} cd; "
                            f"beam and field angles relative to it do not exist")
    return theta, mean / mean[0]


def _crossing(theta, relative, level, start=0):
    """Full angle (degrees) where ``relative`` first falls below ``level`` beyond ``start``, or None."""
    below = np.nonzero(relative[start:] < level)[0]
    if below.size == 0:
        return None
    j = start + below[0]
    if j == 0:
        return 0.0
    r0, r1 = relative[j - 1], relative[j]
    return float(2 * (theta[j - 1] + (r0 - level) / (r0 - r1) * (theta[j] - theta[j - 1])))


def measured_angles(photometry, strict=True):
    """Beam and field angles of a table, full angles in degrees.

    ``beam_angle``/``field_angle``: where the azimuth-averaged intensity
    (:meth:`Photometry.axial_profile`) falls to 50% and 10% of its value on the
    axis (the paper's Terminology), linearly interpolated between vertical
    angles.  IES style, relative to the maximum: ``peak_angle`` is twice the
    vertical angle of the table's largest value and ``peak_plane`` its C angle
    (degrees); ``ies_beam_angle``/``ies_field_angle`` are, in each C-plane,
    where the intensity falls to 50% and 10% of that plane's maximum, searched
    outward from it, averaged over the azimuth (equal to the others for a
    rotationally symmetric table peaked on the axis).  An angle the table never
    falls to is None.  With ``strict=False`` a table without an axis value
    gives Nones instead of raising MeasuredError.
    """
    keys = ('beam_angle', 'field_angle', 'peak_angle', 'peak_plane', 'ies_beam_angle',
            'ies_field_angle')
    try:
        theta, relative = relative_profile(photometry)
    except MeasuredError:
        if strict:
            raise
        return dict.fromkeys(keys)
    result = {'beam_angle': _crossing(theta, relative, profiles.BEAM_LEVEL),
              'field_angle': _crossing(theta, relative, profiles.FIELD_LEVEL)}
    plane, peak = np.unravel_index(np.argmax(photometry.candela), photometry.candela.shape)
    result['peak_angle'] = float(2 * theta[peak])
    result['peak_plane'] = float(photometry.horizontal_angles[plane])
    h, table = photometry.unfolded_planes()
    weights = _photometry.azimuth_weights(h)  # the exact azimuthal mean of the interpolant
    for name, level in (('ies_beam_angle', profiles.BEAM_LEVEL),
                        ('ies_field_angle', profiles.FIELD_LEVEL)):
        angles = []
        for row in table:
            top = int(np.argmax(row))
            angles.append(_crossing(theta, row / row[top], level, top) if row[top] > 0 else None)
        result[name] = None if None in angles else float(np.dot(weights, angles))
    return result


