"""Reference values for the tests, each written from its source and never taken from the code under test.

- The paper's closed forms (Hast, Barrera, Bengtsson, WSCG 2004), literally, in
  the cosines of half angles: eqs. 3, 8-12, 14-18.
- :class:`Reference`: an independent ``D(rho)`` in float64 for every analytic
  profile (the paper's eqs. 1, 3, 12; Mitsuba's ``spot``, ``src/emitters/spot.cpp``;
  pbrt-v4's ``SpotLight`` smoothstep, ``src/pbrt/lights.cpp``; the dual
  profile solved from both angles as a 2x2 linear system), with its flux by
  :func:`integrate` (composite Gauss-Legendre over the sphere).
- :func:`run_chi2`: ``mitsuba.chi2`` on a cap around the beam axis.
- :data:`PHOTOMETRY_DIR`: the real photometric files (kept outside the repository).
"""

import math
import os
from pathlib import Path

import numpy as np

SQRT2, SQRT10 = math.sqrt(2.0), math.sqrt(10.0)

_ROOT = Path(__file__).resolve().parents[1]
#: The repository's root folder (the clone).
ROOT = _ROOT


def shared_folder(name, override=None):
    """A folder of the real test data kept outside the repository: the folder ``override`` when
    given, else ``shared/<name>`` next to the clone (``../shared``) or next to the folder of
    worktrees (``../../shared``); the first of those when none exists (the tests then skip)."""
    candidates = ([Path(override)] if override else []) + [
        _ROOT.parent / 'shared' / name, _ROOT.parent.parent / 'shared' / name]
    return next((p for p in candidates if p.is_dir()), _ROOT.parent / 'shared' / name)


#: The real IES/EULUMDAT files (``$MI_QUADSPOT_PHOTOMETRY`` overrides, as for the notebook).
PHOTOMETRY_DIR = shared_folder('photometry', os.environ.get('MI_QUADSPOT_PHOTOMETRY'))
#: The real MVR plots and GDTF fixtures.
STAGE_DIR = shared_folder('stage')


def shared_file(folder, name):
    """The path of the shared test file ``folder / name``, or skip the test, saying which file is absent."""
    import pytest
    path = Path(folder) / name
    if not path.is_file():
        pytest.skip(f'{path} is absent (the shared test files next to the clone)')
    return path


# ---------------------------------------------------------------------------
# The paper's closed forms, literally, in the cosines of half angles.
# ---------------------------------------------------------------------------

def paper_soft_tau_from_field(sigma):
    return (10 * sigma - SQRT10) / (10 - SQRT10)                 # eq. 8


def paper_soft_delta(tau):
    return tau + (1 - tau) / SQRT2                                # eq. 9


def paper_soft_tau_from_beam(delta):
    return (2 * delta - SQRT2) / (2 - SQRT2)                      # eq. 10


def paper_soft_sigma(tau):
    return tau + (1 - tau) / SQRT10                               # eq. 11


def paper_hard_sigma(tau):
    return 1 + math.sqrt(9 / 10) * (tau - 1)                      # eqs. 14 and 18


def paper_hard_tau_from_field(sigma):
    return (10 * sigma - 10 + 3 * SQRT10) / (3 * SQRT10)          # eq. 15


def paper_hard_delta(tau):
    return 1 + SQRT2 / 2 * (tau - 1)                              # eq. 16


def paper_hard_tau_from_beam(delta):
    return (2 * delta - 2 + SQRT2) / SQRT2                        # eq. 17


def paper_soft_D(rho, tau):
    return np.where(rho >= tau, (rho - tau) ** 2 / (1 - tau) ** 2, 0.0)      # eq. 3


def paper_hard_D(rho, tau):
    return np.where(rho >= tau, 1 - (rho - 1) ** 2 / (tau - 1) ** 2, 0.0)    # eq. 12


def versine_deg(full_angle_deg):
    """1 - cos of half a full angle in degrees, as 2 sin^2(angle / 4) (no cancellation)."""
    return 2 * math.sin(math.radians(full_angle_deg) / 4) ** 2


def half_cos(full_angle_deg):
    """Cosine of half a full angle in degrees: the paper's sigma, delta."""
    return math.cos(math.radians(full_angle_deg) / 2)


def paper_tau(profile, beam_angle=None, field_angle=None):
    """tau of the soft (eqs. 8, 10) or hard (eqs. 15, 17) profile set by one full angle."""
    if profile == 'soft':
        return (paper_soft_tau_from_field(half_cos(field_angle)) if field_angle is not None
                else paper_soft_tau_from_beam(half_cos(beam_angle)))
    return (paper_hard_tau_from_field(half_cos(field_angle)) if field_angle is not None
            else paper_hard_tau_from_beam(half_cos(beam_angle)))


def smoothstep_t_at(level):
    """The root in (0, 1) of 3 t^2 - 2 t^3 = level (pbrt's SmoothStep), by NumPy's polynomial roots."""
    roots = np.roots([-2.0, 3.0, 0.0, -level])
    return float(next(r.real for r in roots if abs(r.imag) < 1e-12 and 0 < r.real < 1))


class Reference:
    """An independent ``D(rho)`` in float64, with the half angles (radians) where it is not smooth.

    soft/hard: the paper's eqs. 3/12 with tau from eqs. 8/10/15/17; warn:
    eq. 1 with C from ``cos(angle/2)^C = level``; dual: ``(rho - tau) / ((1 -
    tau) + k (1 - rho))`` with tau and k solved from both angles (a 2x2 linear
    system); linear: Mitsuba's ``spot``,
    ``(cutoff - theta) / (cutoff - beam_width)`` clamped, in angle (acos);
    smoothstep: pbrt's ``SmoothStep(rho, cos_end, cos_start)``.  An optional
    ``cutoff_angle`` zeroes D outside its cone (the paper's Discussion).
    """

    def __init__(self, profile, beam_angle=None, field_angle=None, exponent=None, cutoff_angle=None):
        self.profile = profile
        self.kinks = []
        if profile in ('soft', 'hard'):
            self.tau = paper_tau(profile, beam_angle, field_angle)
            end = math.acos(self.tau)
        elif profile == 'warn':
            if exponent is None:
                level, angle = (0.1, field_angle) if field_angle is not None else (0.5, beam_angle)
                exponent = math.log(level) / math.log(half_cos(angle))
            self.exponent = exponent
            end = math.pi / 2
        elif profile == 'linear':
            theta_b, theta_f = math.radians(beam_angle) / 2, math.radians(field_angle) / 2
            width = (theta_f - theta_b) / (0.9 - 0.5)   # D = 0.5 and 0.1 at 0.5 and 0.9 of the ramp
            self.theta_o = theta_f + 0.1 * width      # spot's cutoff_angle
            self.theta_i = self.theta_o - width       # spot's beam_width
            self.kinks.append(self.theta_i)
            end = self.theta_o
        elif profile == 'dual':
            # D = (rho - tau) / ((1 - tau) + k (1 - rho)) = L at both angles is linear in
            # w = 1 - tau and k: w (1 - L) - L v k = v, with v = 1 - cos(angle / 2).
            rows = [(1 - level, -level * v) for level, v in ((0.5, versine_deg(beam_angle)),
                                                            (0.1, versine_deg(field_angle)))]
            w, self.k = np.linalg.solve(np.array(rows), [versine_deg(beam_angle), versine_deg(field_angle)])
            self.tau = 1 - w
            end = math.acos(self.tau)
        elif profile == 'smoothstep':
            t_b, t_f = smoothstep_t_at(0.5), smoothstep_t_at(0.1)
            width = (half_cos(beam_angle) - half_cos(field_angle)) / (t_b - t_f)
            self.cos_end = half_cos(field_angle) - t_f * width
            self.cos_start = self.cos_end + width
            self.kinks.append(math.acos(self.cos_start))
            end = math.acos(self.cos_end)
        else:
            raise ValueError(profile)
        self.cos_cutoff = -1.0 if cutoff_angle is None else half_cos(cutoff_angle)
        #: Half angle (radians) beyond which D = 0.
        self.theta_end = end if cutoff_angle is None else min(end, math.radians(cutoff_angle) / 2)
        self.kinks += [end, self.theta_end]

    def D(self, rho):
        rho = np.asarray(rho, dtype=np.float64)
        if self.profile == 'soft':
            d = paper_soft_D(rho, self.tau)
        elif self.profile == 'hard':
            d = paper_hard_D(rho, self.tau)
        elif self.profile == 'warn':
            d = np.where(rho > 0, np.abs(rho) ** self.exponent, 0.0)
        elif self.profile == 'linear':
            theta = np.arccos(np.clip(rho, -1, 1))
            width = self.theta_o - self.theta_i
            if width > 0:
                d = np.clip((self.theta_o - theta) / width, 0, 1)
            else:  # spot with beam_width = cutoff_angle: 1 inside the cone, a hard edge
                d = np.where(theta < self.theta_o, 1.0, 0.0)
        elif self.profile == 'dual':
            d = np.where(rho >= self.tau, (rho - self.tau) / ((1 - self.tau) + self.k * (1 - rho)), 0.0)
        else:
            t = np.clip((rho - self.cos_end) / (self.cos_start - self.cos_end), 0, 1)
            d = t * t * (3 - 2 * t)
        return np.where(rho >= self.cos_cutoff, d, 0.0)

    def D_theta(self, theta):
        return self.D(np.cos(theta))

    def flux(self):
        """2 pi int_0^pi D(cos theta) sin theta d theta (sr), by quadrature."""
        return 2 * math.pi * integrate(lambda t: self.D_theta(t) * np.sin(t), 0.0, math.pi, self.kinks)


_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)


def integrate(f, a, b, kinks=(), panels=8):
    """int_a^b f: composite 24-point Gauss-Legendre, split at ``kinks`` and geometrically toward 0.

    The geometric split (1e-7 rad to pi) resolves the narrowest beams, whose
    whole profile lies in a thousandth of the interval.
    """
    edges = np.concatenate([[a, b], [k for k in kinks if a < k < b],
                            [g for g in np.geomspace(1e-7, math.pi, 60) if a < g < b]])
    edges = np.unique(edges)
    fine = np.concatenate([np.linspace(p, q, panels + 1)[:-1] for p, q in zip(edges[:-1], edges[1:])]
                          + [[b]])
    lo, hi = fine[:-1, None], fine[1:, None]
    x = 0.5 * (lo + hi) + 0.5 * (hi - lo) * _GL_X
    return float(np.sum(0.5 * (hi - lo) * _GL_W * f(x)))


def u_of(theta):
    return 2 * np.sin(0.5 * np.asarray(theta)) ** 2      # versine 1 - cos(theta), exact in float64


def theta_of(u):
    return 2 * np.arcsin(np.sqrt(np.asarray(u) / 2))


def to_numpy(value):
    return np.asarray(value, dtype=np.float64)


# ---------------------------------------------------------------------------
# Chi-square on a cap around the axis: (phi, theta) cells resolve narrow beams.
# ---------------------------------------------------------------------------

class CapDomain:
    """``mitsuba.chi2`` domain (phi, theta) on the cap ``theta <= theta_max`` around +z.

    Cells are uniform in the angle, so a beam a few degrees wide spans many of
    them (``SphericalDomain`` is uniform in cos theta). The pdf passed to the
    test must then be per unit (phi, theta): per steradian times sin(theta).
    """

    def __init__(self, theta_max):
        self.theta_max = float(theta_max)

    def bounds(self):
        import mitsuba as mi
        return mi.ScalarBoundingBox2f([-math.pi, 0.0], [math.pi, self.theta_max])

    def aspect(self):
        return 2 * math.pi / self.theta_max

    def map_forward(self, p):
        import drjit as dr
        import mitsuba as mi
        s, c = dr.sincos(p.y)
        sp, cp = dr.sincos(p.x)
        return mi.Vector3f(cp * s, sp * s, c)

    def map_backward(self, d):
        import drjit as dr
        import mitsuba as mi
        return mi.Vector2f(dr.atan2(d.y, d.x), dr.atan2(dr.sqrt(d.x * d.x + d.y * d.y), d.z))


def run_chi2(sample_dir, pdf_sr, theta_max, sample_count=400_000, res=61):
    """p-value and messages of mitsuba.chi2 for directions from ``sample_dir(Vector2f)``.

    ``pdf_sr(x, y, z)`` (NumPy float64 arrays) is the reference density per steradian.
    """
    import drjit as dr
    import mitsuba as mi
    from mitsuba.chi2 import ChiSquareTest

    def pdf_func(d):
        x, y, z = (np.asarray(c, dtype=np.float64) for c in (d.x, d.y, d.z))
        return mi.Float(pdf_sr(x, y, z) * np.hypot(x, y))  # per (phi, theta): times sin(theta)

    test = ChiSquareTest(CapDomain(theta_max), sample_dir, pdf_func, sample_dim=2,
                         sample_count=sample_count, res=res, ires=6)
    ok = test.run(0.01)
    return ok, test.p_value, test.messages, float(test.pdf_sum[0])


def chi2_sf(chi2, dof):
    """P(X >= chi2) for a chi-square variable of ``dof`` degrees of freedom (Wilson-Hilferty, 1931)."""
    z = ((chi2 / dof) ** (1 / 3) - (1 - 2 / (9 * dof))) / math.sqrt(2 / (9 * dof))
    return 0.5 * math.erfc(z / math.sqrt(2))
