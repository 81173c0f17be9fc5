"""The photometric table: a type C candela table, its C-plane symmetries and its interpolation."""

# NumPy only on purpose: the package imports without Mitsuba or the rest of mi_quadspot.

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Photometry", "fold_azimuth", "azimuth_images", "azimuth_weights", "azimuth_mode", "ANGLE_TOL"]

# Angles in files are written with a few decimals; a smaller tolerance would
# reject '33.333' style C-planes, a larger one could merge distinct planes.
ANGLE_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class Photometry:
    """A type C luminous intensity table read from an IES or EULUMDAT file.

    ``candela[i, j]`` is the intensity in candela in the horizontal plane
    (C-plane) ``horizontal_angles[i]`` at the vertical angle (gamma)
    ``vertical_angles[j]``, measured from the nadir, i.e. the beam axis of a
    downlight. For IES files the values are the file's numbers times
    ``candela_multiplier`` times ``ballast_factor`` and, in the 1986, 1991 and
    1995 formats only, times ``ballast_lamp_factor`` (LM-63 defines all three
    as multipliers of the candela values). For EULUMDAT files they are the
    file's cd/klm values times the conversion factor of line 24
    (``candela_multiplier``) times the total lamp flux of lamp set 1 over
    1000: cd = cd_per_klm * conversion_factor * total_lamp_lumens / 1000.
    A tilt table (``TILT=INCLUDE``) is kept in ``tilt`` but not applied,
    because it depends on how the luminaire is mounted.

    ``eq=False``: comparing arrays field by field has no single truth value.
    """

    path: str
    format: str
    keywords: dict
    vertical_angles: np.ndarray
    horizontal_angles: np.ndarray
    candela: np.ndarray
    lumens_per_lamp: float | None
    n_lamps: int
    candela_multiplier: float
    tilt: tuple | None
    ballast_factor: float = 1.0
    ballast_lamp_factor: float | None = None
    input_watts: float | None = None
    units_type: int | None = None
    width: float | None = None
    length: float | None = None
    height: float | None = None
    tilt_geometry: int | None = None
    encoding: str = "utf-8"
    _symmetry: str = field(default="", init=False, repr=False)

    def __post_init__(self):
        v = frozen_array(self.vertical_angles)
        h = frozen_array(self.horizontal_angles)
        c = frozen_array(self.candela)
        if v.ndim != 1 or h.ndim != 1 or c.shape != (h.size, v.size) or v.size == 0:
            raise ValueError(
                f"candela must have shape (n_horizontal, n_vertical) = ({h.size}, {v.size}), "
                f"got {c.shape}"
            )
        if np.any(np.diff(v) <= 0) or np.any(np.diff(h) <= 0):
            raise ValueError("vertical and horizontal angles must be strictly increasing")
        if not (v[0] >= 0.0 and v[-1] <= 180.0):
            # Exact: the readers accept angles up to ANGLE_TOL outside and set them to the limit.
            raise ValueError(f"{self.path}: vertical angles {v[0]:g}..{v[-1]:g} degrees leave "
                             f"the range 0..180")
        object.__setattr__(self, "vertical_angles", v)
        object.__setattr__(self, "horizontal_angles", h)
        object.__setattr__(self, "candela", c)
        if self.tilt is not None:
            angles, factors = self.tilt
            object.__setattr__(self, "tilt", (frozen_array(angles), frozen_array(factors)))
        mode = azimuth_mode(h)
        if mode is None:
            raise ValueError(f"horizontal angles {h[0]:g}..{h[-1]:g} imply no known symmetry")
        object.__setattr__(self, "_symmetry", mode)

    @property
    def symmetry(self) -> str:
        """Lateral symmetry implied by the horizontal angles.

        'rotational' (one plane), 'quadrant' (0-90), 'bilateral' (0-180,
        mirror about the C0-C180 plane), 'bilateral_90_270' (90-270, mirror
        about the C90-C270 plane, allowed by LM-63-1995) or 'full' (first
        angle 0, last above 180 and at most 360; periodic in 360 degrees).
        """
        return self._symmetry

    def _azimuth_grid(self):
        """Horizontal angles and rows to interpolate over after folding."""
        h, c = self.horizontal_angles, self.candela
        if self._symmetry == "full" and h[-1] < 360.0 - ANGLE_TOL:
            # The gap between the last plane and 360 closes on the 0 plane.
            h = np.append(h, h[0] + 360.0)
            c = np.vstack([c, c[:1]])
        return h, c

    def unfolded_planes(self):
        """C angles (degrees) over 0..360 and the table in them, unfolded by the symmetry.

        The nodes are every image of a measured plane under the symmetry
        (:func:`azimuth_images`) plus 0 and 360, so the interpolant of
        :meth:`intensity` (linear in the folded angle) is linear between
        consecutive nodes.  Returns → (angles, candela (n_phi, n_theta)).
        """
        h = azimuth_images(self._symmetry, self.horizontal_angles)
        h = np.concatenate([h[(h >= 0) & (h <= 360)], [0.0, 360.0]])
        h = np.unique(np.round(h, 9))
        v = self.vertical_angles
        return h, self.intensity(v[None, :], h[:, None])

    def intensity(self, theta_deg, phi_deg=None) -> np.ndarray:
        """Bilinearly interpolated intensity in candela.

        ``theta_deg`` is the vertical angle (from the nadir), ``phi_deg`` the
        horizontal angle (C-plane); both broadcast. ``phi_deg=None`` means the
        C0 plane. Azimuths are folded with the symmetry the horizontal angles
        imply (see ``symmetry``) and are periodic in 360 degrees. Directions
        outside the measured vertical range give 0; NaN inputs give NaN.
        """
        theta = np.asarray(theta_deg, dtype=float)
        phi = np.zeros_like(theta) if phi_deg is None else np.asarray(phi_deg, dtype=float)
        theta, phi = np.broadcast_arrays(theta, phi)
        v = self.vertical_angles
        nan = np.isnan(theta) | np.isnan(phi)
        inside = (theta >= v[0]) & (theta <= v[-1])
        t = np.where(inside, theta, v[0])
        i0, i1, wv = bracket(v, t)
        if self._symmetry == "rotational":
            row = self.candela[0]
            value = (1.0 - wv) * row[i0] + wv * row[i1]
        else:
            h, c = self._azimuth_grid()
            p = np.where(nan, h[0], fold_azimuth(self._symmetry, np.where(nan, 0.0, phi)))
            j0, j1, wh = bracket(h, p)
            low = (1.0 - wv) * c[j0, i0] + wv * c[j0, i1]
            high = (1.0 - wv) * c[j1, i0] + wv * c[j1, i1]
            value = (1.0 - wh) * low + wh * high
        value = np.where(inside, value, 0.0)
        return np.where(nan, np.nan, value)

    def axial_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(vertical angles, intensity averaged over azimuth) in (deg, cd).

        The average is the exact azimuthal mean of the interpolant used by
        ``intensity`` (trapezoid weights over the measured planes, including
        the wrap to 360 for full sets), so unequal plane spacing and a
        duplicated 360 plane do not bias it; for equally spaced full sets it
        is the plain mean over the planes.
        """
        theta = self.vertical_angles.copy()
        if self._symmetry == "rotational":
            return theta, self.candela[0].copy()
        h, c = self._azimuth_grid()
        return theta, azimuth_weights(h) @ c

def fold_azimuth(symmetry, phi):
    """Map any C angle (degrees) into the measured range of a table of the given symmetry.

    The inverse is :func:`azimuth_images`; ``Photometry.symmetry`` names the symmetries.
    """
    p = np.mod(phi, 360.0)
    if symmetry == "quadrant":
        p = np.where(p > 180.0, 360.0 - p, p)
        p = np.where(p > 90.0, 180.0 - p, p)
    elif symmetry == "bilateral":
        p = np.where(p > 180.0, 360.0 - p, p)
    elif symmetry == "bilateral_90_270":
        p = np.where(p < 90.0, 180.0 - p, p)
        p = np.where(p > 270.0, 540.0 - p, p)
    return p


#: C-plane images over 0..360 of measured planes ``h`` under each symmetry (:func:`fold_azimuth`
#: maps every image back onto its plane).
_IMAGES = {
    "rotational": lambda h: np.zeros(0),
    "quadrant": lambda h: np.concatenate([h, 180 - h, 180 + h, 360 - h]),
    "bilateral": lambda h: np.concatenate([h, 360 - h]),
    "bilateral_90_270": lambda h: np.concatenate([h, 180 - h, 540 - h]),
    "full": lambda h: h,
}


def azimuth_images(symmetry, h):
    """Every C angle (degrees) whose fold (:func:`fold_azimuth`) is one of the measured planes ``h``."""
    return _IMAGES[symmetry](np.asarray(h, dtype=float))


def azimuth_weights(h):
    """Trapezoid weights over increasing C angles ``h``, summing to 1: the exact azimuthal mean
    of a function linear between the planes."""
    h = np.asarray(h, dtype=float)
    dh = np.diff(h)
    weights = np.zeros(h.size)
    weights[:-1] += dh / 2.0
    weights[1:] += dh / 2.0
    return weights / (h[-1] - h[0])

def frozen_array(a):
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def bracket(grid, x):
    """Lower index, upper index and upper weight of x in an increasing grid."""
    n = grid.size
    if n == 1:
        zero = np.zeros(np.shape(x), dtype=int)
        return zero, zero, np.zeros(np.shape(x))
    i0 = np.clip(np.searchsorted(grid, x, side="right") - 1, 0, n - 2)
    i1 = i0 + 1
    w = np.clip((x - grid[i0]) / (grid[i1] - grid[i0]), 0.0, 1.0)
    return i0, i1, w


def angles_close(a, b):
    return abs(a - b) <= ANGLE_TOL


def azimuth_mode(h):
    if h.size == 1:
        return "rotational"
    first, last = h[0], h[-1]
    if angles_close(first, 0.0):
        if angles_close(last, 90.0):
            return "quadrant"
        if angles_close(last, 180.0):
            return "bilateral"
        if 180.0 < last <= 360.0 + ANGLE_TOL:
            return "full"
    if angles_close(first, 90.0) and angles_close(last, 270.0):
        return "bilateral_90_270"
    return None
