"""Spotlight intensity profiles D(rho): value, closed-form flux, exact sampling and angle conversions.

The two quadratic profiles of Hast, Barrera and Bengtsson, "Fast Intensity
Distribution Functions for Soft and Hard Edged Spotlights" (WSCG 2004), next to
the ones the paper compares against: Warn's power function (OpenGL), a ramp
linear in angle (Mitsuba's ``spot``) and a cubic ramp in cosine (pbrt-v4's and
Blender's smoothstep).

This module knows nothing about scenes.  Every function runs on Python floats,
NumPy arrays and Dr.Jit arrays alike (parameters and arguments may be mixed
with Python floats), so the emitter, the tests, the fitting code and the
benchmarks share one implementation.

Conventions
-----------
- ``rho`` is the cosine of the angle ``theta`` between a direction and the beam
  axis, as in the paper.  Every profile is written in the *versine*
  ``u = 1 - rho`` instead: for a narrow beam ``1 - rho`` computed as a
  difference of float32 cosines keeps no digits, whereas ``u`` computed from
  the direction's sine part (:func:`versine`) or from an angle
  (:func:`angle_to_u`) is accurate to float precision at any angle.
- Angles given by users are *full* angles in degrees (stage-lighting
  convention): ``beam_angle`` (intensity 50% of the axis value), ``field_angle``
  (10%), ``cutoff_angle`` (zero outside).  The paper's cosines are of *half*
  these angles.
- ``D(1) = 1``: the emitter multiplies by the radiant intensity on the axis.
  ``flux()`` is the integral of ``D`` over the sphere (sr): the emitted flux per
  unit axis intensity.
- Sampling draws ``u`` with density proportional to ``D`` per unit solid
  angle (``d omega = 2 pi du``), so every sample of a direction carries the
  same weight ``flux()``.  ``sample`` and ``cdf`` are inverse functions; ``pdf``
  is the density per steradian.
"""

import math

import numpy as np

from .xp import FLOAT32_MAX, is_drjit, namespace, newton_bisect, to_float, x_minus_log1p_over_x2, x_minus_sin

__all__ = [
    'PROFILES', 'Profile', 'Soft', 'Hard', 'Warn', 'Linear', 'SmoothStep', 'Dual',
    'ProfileError', 'make_profile', 'profile_class', 'check_parameters', 'to_float',
    'angle_to_u', 'theta_to_u', 'u_to_angle', 'versine', 'is_drjit', 'direction_from_u',
    'BEAM_LEVEL', 'FIELD_LEVEL', 'SHAPE_PARAMETERS', 'ANGLE_PARAMETERS', 'WIDEST_ANGLE', 'is_full_angle',
    'NARROWEST_VERSINE', 'check_representable',
]

BEAM_LEVEL = 0.5   # beam angle: intensity at 50% of the axis value (paper, Terminology)
FIELD_LEVEL = 0.1  # field angle: 10%

#: The user parameters that shape a profile; each family takes some of them (``Profile.takes``).
SHAPE_PARAMETERS = ('beam_angle', 'field_angle', 'exponent')
#: Every scalar profile parameter: the shape ones and the optional outer cone.
ANGLE_PARAMETERS = SHAPE_PARAMETERS + ('cutoff_angle',)
#: Full angles (degrees) lie in (0, WIDEST_ANGLE]: 180 is the half space, 90 degrees each side of
#: the axis (a family may allow less, ``Profile.widest_angle``; ``linear``'s ramp more).
WIDEST_ANGLE = 180.0


def is_full_angle(value, widest=WIDEST_ANGLE):
    """Whether ``value`` (a Python number) is a full angle in (0, ``widest``] degrees: finite,
    positive, at most ``widest`` (:data:`WIDEST_ANGLE` unless a profile allows less)."""
    return math.isfinite(value) and 0 < value <= widest


class ProfileError(ValueError):
    """An invalid profile parameter: the message names it, its value and what is allowed."""


# ---------------------------------------------------------------------------
# Angles, versines and directions.
# ---------------------------------------------------------------------------

def theta_to_u(theta):
    """Versine ``1 - cos(theta)`` of an angle in radians, as ``2 sin^2(theta/2)``.

    Accurate to float precision for small angles, unlike ``1 - cos``.
    """
    s = namespace(theta).sin(0.5 * theta)
    return 2 * s * s


def angle_to_u(full_angle_deg):
    """Versine ``1 - cos(full/2)`` of a full angle in degrees (:func:`theta_to_u` of the half angle)."""
    return theta_to_u(full_angle_deg * (math.pi / 360.0))


def u_to_angle(u):
    """Full angle in degrees whose half angle has versine ``u`` (inverse of :func:`angle_to_u`)."""
    xp = namespace(u)
    half_sin = xp.sqrt(xp.minimum(xp.maximum(u * 0.5, 0.0), 1.0))
    return xp.asin(half_sin) * (720.0 / math.pi)


def versine(x, y, z):
    """``u = 1 - cos(theta)`` of a unit direction ``(x, y, z)`` around the +z axis.

    Near the axis it is computed as ``(x^2 + y^2) / (1 + z)`` from the sine
    part, which float32 holds to full relative precision; ``1 - z`` is used
    only where it is itself accurate (``z <= 0``).
    """
    xp = namespace(x, y, z)
    sin2 = x * x + y * y
    return xp.select(z > 0, sin2 / xp.maximum(1 + z, 1.0), 1 - z)


def direction_from_u(u, phi):
    """Unit direction ``(x, y, z)`` at versine ``u`` and azimuth ``phi`` (radians) around +z."""
    xp = namespace(u, phi)
    sin_theta = xp.sqrt(xp.maximum(u * (2 - u), 0.0))
    return sin_theta * xp.cos(phi), sin_theta * xp.sin(phi), 1 - u


def _half_angle(u):
    """Half angle in radians at versine ``u``."""
    xp = namespace(u)
    return 2 * xp.asin(xp.sqrt(xp.minimum(xp.maximum(u * 0.5, 0.0), 1.0)))


# ---------------------------------------------------------------------------
# Profiles.
# ---------------------------------------------------------------------------

class Profile:
    """A rotationally symmetric intensity profile ``D(u)``, zero beyond ``u_end``.

    A family supplies four pieces, all on ``0 <= u <= u_support``:
    ``_value(u)`` (``D``), ``_integral(u)`` (``int_0^u D du'``),
    ``_solve_integral(y)`` (its inverse) and ``_u_at_level(level)`` (where
    ``D = level``).  From them this class derives value, flux, sampling, its
    inverse and the pdf, with the optional cutoff cone applied once here.

    The direction interface (``value_direction``, ``sample_direction``,
    ``invert_direction``, ``pdf_direction``, ``flux``, ``intensity_scale``,
    ``cutoff_angle``, ``describe``) is the one every intensity distribution
    of this package has, :class:`mi_quadspot.measured.Measured` included: it
    is all the emitters use.
    """

    name = None
    #: The shape parameters (of :data:`SHAPE_PARAMETERS`) that set the family.
    takes = ()
    #: ``'one'``: exactly one of ``takes``; ``'all'``: every one of them.
    takes_how = 'one'
    #: Widest ``beam_angle`` and ``field_angle`` (full angle, degrees) the family's formula takes.
    widest_angle = WIDEST_ANGLE
    #: Whether ``field_angle`` may equal ``beam_angle`` (a ramp of zero width: a hard-edged step).
    allows_step = False
    #: W/sr of radiant intensity per unit of the emitter's ``intensity`` at ``D = 1``: the
    #: analytic profiles are 1 on the axis and ``intensity`` is the axis intensity in W/sr.
    intensity_scale = 1.0

    @classmethod
    def defining_angles(cls):
        """The angles that set this family when it is written from known angles (fits, presets, XML).

        Two-angle families need both; a one-angle family is written by its
        field angle (the figure fixtures are named by).
        """
        return cls.takes if cls.takes_how == 'all' else ('field_angle',)

    def __init__(self, u_support, u_cutoff=None):
        self.u_support = u_support
        if u_cutoff is None:
            self.u_end = u_support
        else:
            self.u_end = namespace(u_support, u_cutoff).minimum(u_support, u_cutoff)

    # -- evaluation ---------------------------------------------------------
    def value(self, u):
        """``D`` at versine ``u`` (0 outside the profile's support and the cutoff cone)."""
        xp = namespace(u, self.u_end)
        inside = (u >= 0) & (u <= self.u_end)
        return xp.select(inside, self._value(xp.minimum(xp.maximum(u, 0.0), self.u_end)), 0.0)

    def flux(self):
        """Integral of ``D`` over the sphere in sr: the flux per unit axis intensity."""
        return (2 * math.pi) * self._integral(self.u_end)

    # -- sampling: sample, its inverse cdf, and its pdf ----------------------
    def sample(self, xi):
        """Versine ``u`` drawn with density per solid angle proportional to ``D`` from ``xi`` in [0, 1]."""
        return self._solve_integral(xi * self._integral(self.u_end))

    def cdf(self, u):
        """Inverse of :meth:`sample`: the probability that a sample falls within versine ``u``."""
        xp = namespace(u, self.u_end)
        return self._integral(xp.minimum(xp.maximum(u, 0.0), self.u_end)) / self._integral(self.u_end)

    def pdf(self, u):
        """Density per steradian of :meth:`sample`'s directions at versine ``u``: ``D / flux``."""
        return self.value(u) / self.flux()

    # -- directions in the light's frame (+z is the beam axis) ---------------
    def value_direction(self, x, y, z):
        """``D`` toward the unit local direction ``(x, y, z)``."""
        return self.value(versine(x, y, z))

    def sample_direction(self, xi_1, xi_2):
        """Unit local direction ``(x, y, z)``, density :meth:`pdf_direction`, from two uniform variates."""
        return direction_from_u(self.sample(xi_1), (2 * math.pi) * xi_2)

    def invert_direction(self, x, y, z):
        """Inverse of :meth:`sample_direction`: the two uniform variates that give the unit direction ``(x, y, z)``."""
        xp = namespace(x, y, z)
        phi = xp.atan2(y, x)
        return self.cdf(versine(x, y, z)), xp.select(phi < 0, phi + 2 * math.pi, phi) / (2 * math.pi)

    def pdf_direction(self, x, y, z):
        """Density per steradian of :meth:`sample_direction` toward the unit direction ``(x, y, z)``."""
        return self.pdf(versine(x, y, z))

    # -- the stage-lighting angles --------------------------------------------
    def beam_angle(self):
        """Full angle in degrees at which ``D = 0.5``."""
        return u_to_angle(self._u_at_level(BEAM_LEVEL))

    def field_angle(self):
        """Full angle in degrees at which ``D = 0.1``."""
        return u_to_angle(self._u_at_level(FIELD_LEVEL))

    def cutoff_angle(self):
        """Full angle in degrees of the cone outside which ``D = 0``."""
        return u_to_angle(self.u_end)

    def describe(self):
        """Python-float summary: profile, full angles (degrees), shape parameters and flux (sr)."""
        info = {'profile': self.name,
                'beam_angle': to_float(self.beam_angle()),
                'field_angle': to_float(self.field_angle()),
                'cutoff_angle': to_float(self.cutoff_angle())}
        info.update({k: to_float(v) for k, v in self.shape().items()})
        info['flux'] = to_float(self.flux())
        return info

    def shape(self):
        """The family's own parameters (``tau``, ``exponent``, ...) as a dict."""
        return {}

    @classmethod
    def limits(cls, given):
        """Extra checks on Python-float angles ``given`` (a dict); raise ProfileError if invalid."""

    def __repr__(self):
        return f'{type(self).__name__}({self.describe()})'


class _Quadratic(Profile):
    """The paper's quadratic profiles in ``t = u / u_tau = (1 - rho) / (1 - tau)``.

    ``tau`` is the cosine of half the outer cone angle, where ``D = 0``;
    ``u_tau = 1 - tau`` is kept instead, for float32 accuracy.
    """

    takes = ('beam_angle', 'field_angle')

    def __init__(self, u_tau, u_cutoff=None):
        super().__init__(u_tau, u_cutoff)
        self.u_tau = u_tau

    @classmethod
    def from_angles(cls, beam_angle=None, field_angle=None, cutoff_angle=None):
        if field_angle is not None:
            u_tau = angle_to_u(field_angle) / cls._t_at_level(FIELD_LEVEL)
        else:
            u_tau = angle_to_u(beam_angle) / cls._t_at_level(BEAM_LEVEL)
        return cls(u_tau, None if cutoff_angle is None else angle_to_u(cutoff_angle))

    def tau(self):
        return 1 - self.u_tau

    def shape(self):
        return {'tau': self.tau()}

    def _u_at_level(self, level):
        return self.u_tau * self._t_at_level(level)

    @classmethod
    def limits(cls, given):
        # The outer cone may reach the backward axis (u_tau = 2) but not pass it.
        for name, level in (('beam_angle', BEAM_LEVEL), ('field_angle', FIELD_LEVEL)):
            if name in given:
                widest = float(u_to_angle(2.0 * cls._t_at_level(level)))
                if given[name] > widest:
                    raise ProfileError(
                        f"profile '{cls.name}': {name} = {given[name]:g} degrees is too wide; the "
                        f"widest {cls.name} {name.split('_')[0]} is {widest:.2f} degrees (full angle), "
                        f"where the outer cone (D = 0) would reach the backward axis")


class Soft(_Quadratic):
    """Soft edge, eq. 3: ``D = (rho - tau)^2 / (1 - tau)^2 = (1 - t)^2``."""

    name = 'soft'

    @staticmethod
    def _t_at_level(level):
        # (1 - t)^2 = level; with level 0.1 this is eq. 8, with 0.5 eq. 10.
        return 1 - math.sqrt(level)

    def _value(self, u):
        # Times the reciprocal: with opaque parameters it is loop-invariant, a division is one fdiv per call.
        t = u * (1 / self.u_tau)
        return (1 - t) * (1 - t)

    def _integral(self, u):
        # u_tau (1 - (1 - t)^3) / 3, expanded so that small t keeps its digits.
        t = u / self.u_tau
        return u * (1 - t + t * t / 3)

    def _solve_integral(self, y):
        # 1 - (1 - t)^3 = 3 y / u_tau: a cube root.  1 - c = q / (1 + c + c^2)
        # with c = (1 - q)^(1/3) avoids the cancellation of 1 - c for small q.
        xp = namespace(y, self.u_tau)
        q = xp.minimum(3 * y / self.u_tau, 1.0)
        c = xp.cbrt(1 - q)
        return self.u_tau * q / (1 + c + c * c)


class Hard(_Quadratic):
    """Hard edge, eq. 12: ``D = 1 - (rho - 1)^2 / (tau - 1)^2 = 1 - t^2``."""

    name = 'hard'

    @staticmethod
    def _t_at_level(level):
        # 1 - t^2 = level; with level 0.1 this is eqs. 14/15, with 0.5 eqs. 16/17.
        return math.sqrt(1 - level)

    def _value(self, u):
        t = u * (1 / self.u_tau)  # the reciprocal, as in Soft._value
        return 1 - t * t

    def _integral(self, u):
        t = u / self.u_tau
        return u * (1 - t * t / 3)

    def _solve_integral(self, y):
        # t (3 - t^2) / 2 = 3 y / (2 u_tau) is a depressed cubic with three real
        # roots; with t = 2 sin(phi) it reads sin(3 phi) = q, so the root in
        # [0, 1] is t = 2 sin(asin(q) / 3).
        xp = namespace(y, self.u_tau)
        q = xp.minimum(1.5 * y / self.u_tau, 1.0)
        return self.u_tau * 2 * xp.sin(xp.asin(q) * (1.0 / 3.0))


class Warn(Profile):
    """Warn's power function, eq. 1: ``D = rho^C`` on the forward hemisphere (OpenGL's spot)."""

    name = 'warn'
    takes = ('beam_angle', 'field_angle', 'exponent')

    def __init__(self, exponent, u_cutoff=None):
        super().__init__(1.0, u_cutoff)
        self.exponent = exponent

    @classmethod
    def from_angles(cls, beam_angle=None, field_angle=None, exponent=None, cutoff_angle=None):
        if exponent is None:
            level, angle = (FIELD_LEVEL, field_angle) if field_angle is not None else (BEAM_LEVEL, beam_angle)
            u = angle_to_u(angle)
            exponent = math.log(level) / namespace(u).log1p(-u)  # rho^C = level
        return cls(exponent, None if cutoff_angle is None else angle_to_u(cutoff_angle))

    def shape(self):
        return {'exponent': self.exponent}

    def _value(self, u):
        xp = namespace(u, self.exponent)
        return xp.exp(self.exponent * xp.log1p(-xp.minimum(u, 1.0)))

    def _integral(self, u):
        # (1 - rho^(C+1)) / (C+1), through expm1/log1p: C reaches 10^5 for narrow beams.
        xp = namespace(u, self.exponent)
        c1 = self.exponent + 1
        return -xp.expm1(c1 * xp.log1p(-xp.minimum(u, 1.0))) / c1

    def _solve_integral(self, y):
        # rho^(C+1) = 1 - (C+1) y: a power.
        xp = namespace(y, self.exponent)
        c1 = self.exponent + 1
        return -xp.expm1(xp.log1p(-xp.minimum(c1 * y, 1.0)) / c1)

    def _u_at_level(self, level):
        return -namespace(self.exponent).expm1(math.log(level) / self.exponent)

    @classmethod
    def limits(cls, given):
        for name in ('beam_angle', 'field_angle'):
            if name in given and given[name] >= 180:
                raise ProfileError(
                    f"profile 'warn': {name} = {given[name]:g} degrees is too wide; cos^C reaches "
                    f"{'50%' if name == 'beam_angle' else '10%'} only below 180 degrees (full angle)")
        if 'exponent' in given and not given['exponent'] > 0:
            raise ProfileError(f"profile 'warn': exponent = {given['exponent']:g} is not allowed; "
                               f"it must be a positive number")


class _Ramp(Profile):
    """A ramp ``D = R(s)`` set by both angles, falling from 1 at ``s = 0`` to 0 at ``s = 1``.

    A family gives its ramp coordinate (``_ramp_coordinate``: angle or
    versine, from a full angle, and ``_ramp_angle`` back), where the ramp
    crosses a level (``_s_at_level``), the coordinate of the backward axis
    (``_ramp_end``) and a phrase naming it (``_ramp_what``) for errors.
    """

    takes = ('beam_angle', 'field_angle')
    takes_how = 'all'

    @classmethod
    def _ends(cls, beam_angle, field_angle):
        """Ramp coordinates ``(inner, outer)`` where ``D`` leaves 1 and reaches 0."""
        b, f = cls._ramp_coordinate(beam_angle), cls._ramp_coordinate(field_angle)
        s_b, s_f = cls._s_at_level(BEAM_LEVEL), cls._s_at_level(FIELD_LEVEL)
        width = (f - b) / (s_f - s_b)
        inner = b - s_b * width
        return inner, inner + width

    @classmethod
    def from_angles(cls, beam_angle, field_angle, cutoff_angle=None):
        inner, outer = cls._ends(beam_angle, field_angle)
        return cls(inner, outer, None if cutoff_angle is None else angle_to_u(cutoff_angle))

    @classmethod
    def limits(cls, given):
        # The ramp must start at D = 1 on the axis and end before the backward axis.
        beam_angle, field_angle = given['beam_angle'], given['field_angle']
        inner, outer = cls._ends(beam_angle, field_angle)
        if inner < 0:
            # The widest field for this beam puts the ramp's start on the axis.
            s_b, s_f = cls._s_at_level(BEAM_LEVEL), cls._s_at_level(FIELD_LEVEL)
            widest = float(cls._ramp_angle(cls._ramp_coordinate(beam_angle) * s_f / s_b))
            raise ProfileError(
                f"profile '{cls.name}': field_angle = {field_angle:g} degrees is too wide for "
                f"beam_angle = {beam_angle:g}; {cls._ramp_what} falls from 50% to 10% over a fixed "
                f"part of its width, so the field angle can be at most {widest:.4g} degrees for "
                f"this beam angle")
        if outer > cls._ramp_end * (1 + 1e-12):  # on the backward axis, up to the rounding of the degrees
            raise ProfileError(
                f"profile '{cls.name}': beam_angle = {beam_angle:g} and field_angle = "
                f"{field_angle:g} degrees put the outer cone past the backward axis; narrow the "
                f"field angle")


#: Ramp width (radians) below which a linear ramp is a step: ``1 / width`` stays finite in float32.
_STEP_WIDTH = 1e-30


class Linear(_Ramp):
    """Ramp linear in angle, Mitsuba's ``spot``: ``D = clamp((theta_o - theta) / (theta_o - theta_i), 0, 1)``.

    ``theta_i``/``theta_o`` (half angles, radians) are where the ramp leaves 1
    and reaches 0; a ``spot`` with ``beam_width = b`` and ``cutoff_angle = c``
    (half angles, degrees) is a ``linear`` profile with ``beam_angle = c + b``
    and ``field_angle = 1.8 c + 0.2 b`` (full angles).  Every ``spot`` is one:
    ``b = c`` gives ``beam_angle = field_angle``, a ramp of zero width (a hard
    edge, ``D = 1`` inside ``theta_o``), and the ramp may reach the backward
    axis (``theta_o`` up to pi), so ``beam_angle`` and ``field_angle``, twice
    a half angle up to 180 degrees, go up to 360 (``c`` up to 180).
    """

    name = 'linear'
    widest_angle = 360.0
    allows_step = True
    _iterations = 16  # 12 left the tail (D < 3e-4) unconverged in float64: cdf off by 8e-9

    def __init__(self, theta_inner, theta_outer, u_cutoff=None):
        super().__init__(theta_to_u(theta_outer), u_cutoff)
        self.theta_inner, self.theta_outer, self.u_inner = theta_inner, theta_outer, theta_to_u(theta_inner)

    _ramp_what, _ramp_end = 'a ramp linear in angle', math.pi

    @staticmethod
    def _ramp_coordinate(full_angle_deg):
        return full_angle_deg * (math.pi / 360.0)  # half angle, radians

    @staticmethod
    def _ramp_angle(theta):
        return theta * (360.0 / math.pi)

    @staticmethod
    def _s_at_level(level):
        return 1 - level

    def shape(self):
        return {'inner_angle': self.theta_inner * (360.0 / math.pi),
                'outer_angle': self.theta_outer * (360.0 / math.pi)}

    def _inv_width(self):
        """``1 / (theta_o - theta_i)``, finite for a step (zero width): there the ramp is 1 inside ``theta_o``."""
        return 1 / namespace(self.theta_outer).maximum(self.theta_outer - self.theta_inner, _STEP_WIDTH)

    def _value(self, u):
        xp = namespace(u, self.theta_outer)
        ramp = (self.theta_outer - _half_angle(u)) * self._inv_width()  # see Soft._value
        return xp.minimum(xp.maximum(ramp, 0.0), 1.0)

    def _ramp_integral(self, theta):
        # int_{theta_i}^{theta} (theta_o - x) sin x dx, written as sums of
        # O(theta^3) terms that float32 holds even for narrow beams.
        ti, to = self.theta_inner, self.theta_outer
        return ((x_minus_sin(theta) - x_minus_sin(ti)) + (to - theta) * theta_to_u(theta)
                - (to - ti) * self.u_inner)

    def _integral(self, u):
        xp = namespace(u, self.theta_outer)
        theta = xp.maximum(_half_angle(u), self.theta_inner)
        ramp = self._ramp_integral(theta) * self._inv_width()  # no ramp (u <= u_inner) for a step
        return xp.minimum(u, self.u_inner) + xp.select(u > self.u_inner, ramp, 0.0)

    def _solve_integral(self, y):
        xp = namespace(y, self.theta_outer)
        ti, to = self.theta_inner, self.theta_outer
        width = to - ti
        target = (y - self.u_inner) * width
        theta = newton_bisect(self._ramp_integral, lambda x: (to - x) * xp.sin(x),
                               target, ti + 0 * y, to + 0 * y, self._iterations)
        return xp.select(y <= self.u_inner, y, theta_to_u(theta))

    def _u_at_level(self, level):
        return theta_to_u(self.theta_outer - level * (self.theta_outer - self.theta_inner))



class SmoothStep(_Ramp):
    """Cubic ramp in cosine, pbrt-v4's ``SpotLight`` and Blender: ``D = smoothstep(cos_end, cos_start, rho)``.

    In the versine, ``D = 1`` up to ``u_start`` and ``D = 1 - 3 s^2 + 2 s^3``
    with ``s = (u - u_start) / (u_end - u_start)`` beyond, to 0 at ``u_end``.
    """

    name = 'smoothstep'
    _iterations = 16  # 12 left the tail (D < 3e-4) unconverged in float64: cdf off by 8e-9

    def __init__(self, u_start, u_stop, u_cutoff=None):
        super().__init__(u_stop, u_cutoff)
        self.u_start, self.u_stop = u_start, u_stop

    _ramp_what, _ramp_end = 'a smoothstep ramp in cosine', 2.0
    _ramp_angle = staticmethod(u_to_angle)

    @staticmethod
    def _ramp_coordinate(full_angle_deg):
        return angle_to_u(full_angle_deg)

    @staticmethod
    def _s_at_level(level):
        # 1 - smoothstep(s) = level; smoothstep's inverse is 1/2 - sin(asin(1 - 2 y) / 3).
        return 0.5 - math.sin(math.asin(1 - 2 * (1 - level)) / 3)

    def shape(self):
        return {'cos_falloff_start': 1 - self.u_start, 'cos_falloff_end': 1 - self.u_stop}

    def _s(self, u):
        xp = namespace(u, self.u_stop)
        return xp.minimum(xp.maximum((u - self.u_start) * (1 / (self.u_stop - self.u_start)), 0.0), 1.0)  # see Soft._value

    def _value(self, u):
        s = self._s(u)
        return 1 - s * s * (3 - 2 * s)

    @staticmethod
    def _ramp_integral(s):
        return s * (1 - s * s * (1 - 0.5 * s))  # int_0^s 1 - 3x^2 + 2x^3 dx

    def _integral(self, u):
        xp = namespace(u, self.u_stop)
        return xp.minimum(u, self.u_start) + (self.u_stop - self.u_start) * self._ramp_integral(self._s(u))

    def _solve_integral(self, y):
        # A quartic in s: Newton-bisection, as pbrt-v4's SampleSmoothStep.
        xp = namespace(y, self.u_stop)
        width = self.u_stop - self.u_start
        s = newton_bisect(self._ramp_integral, lambda x: 1 - x * x * (3 - 2 * x),
                           (y - self.u_start) / width, 0 * y, 1 + 0 * y, self._iterations)
        return xp.select(y <= self.u_start, y, self.u_start + width * s)

    def _u_at_level(self, level):
        return self.u_start + (self.u_stop - self.u_start) * self._s_at_level(level)



class Dual(Profile):
    """Set by both angles (the paper's Further Research): ``D = (rho - tau) / ((1 - tau) + k (1 - rho))``.

    In ``t = u / u_tau`` this is ``D = (1 - t) / (1 + k t)``, a linear
    fractional function: one division per evaluation, monotone for
    ``k > -1``, 1 on the axis and 0 at the outer cone ``tau``.  ``k`` sets the
    ratio of the beam to the field versine, from 1/9 (``k`` to infinity, a long
    soft tail) to 1 (``k`` to -1, a hard edge); ``u_tau`` sets the scale.
    The outer cone must stay short of the backward axis (``u_tau <= 2``), so
    the pairs met, exactly, are those with versines ``u_b = 1 - cos(b/2)``,
    ``u_f = 1 - cos(f/2)`` in ``u_f / (9 - 4 u_f) < u_b < u_f``
    (:meth:`narrowest_beam`): in angle ``beam_angle / field_angle`` above 1/3
    for narrow fields, 0.34 at 60, 0.36 at 120, 0.41 at 180 degrees, so every
    ratio from 0.4 to 1 up to a 170 degree field.  Outside, ``from_angles``
    is refused with a ProfileError (the beam can come no closer than the
    narrowest one).  The paper's Fresnel (7 degree beam, 15 degree field,
    ratio 0.47) has ``k = 6.3``.
    """

    name = 'dual'
    takes = ('beam_angle', 'field_angle')
    takes_how = 'all'
    _iterations = 20  # the long tail of k >> 1 needs them (round trip 3e-6 at 16, 3e-14 at 20)

    def __init__(self, u_tau, k, u_cutoff=None):
        super().__init__(u_tau, u_cutoff)
        self.u_tau, self.k = u_tau, k

    @staticmethod
    def _k_for_ratio(r):
        # Solve t_b / t_f = r with t_L = (1 - L) / (1 + L k) at the beam and field levels.
        lb, lf = BEAM_LEVEL, FIELD_LEVEL
        return ((1 - lb) - r * (1 - lf)) / (r * (1 - lf) * lb - (1 - lb) * lf)

    #: Smallest beam-to-field versine ratio the family reaches (k to infinity).
    min_ratio = (1 - BEAM_LEVEL) * FIELD_LEVEL / ((1 - FIELD_LEVEL) * BEAM_LEVEL)

    @classmethod
    def from_angles(cls, beam_angle, field_angle, cutoff_angle=None):
        u_b, u_f = angle_to_u(beam_angle), angle_to_u(field_angle)
        k = cls._k_for_ratio(u_b / u_f)
        u_tau = u_b * (1 + BEAM_LEVEL * k) / (1 - BEAM_LEVEL)
        return cls(u_tau, k, None if cutoff_angle is None else angle_to_u(cutoff_angle))

    def tau(self):
        return 1 - self.u_tau

    def shape(self):
        return {'tau': self.tau(), 'k': self.k}

    def _value(self, u):
        t = u / self.u_tau
        return (1 - t) / (1 + self.k * t)

    def _integral(self, u):
        # int_0^t (1 - s) / (1 + k s) ds = t - (1 + k) t^2 (k t - log(1 + k t)) / (k t)^2
        t = u / self.u_tau
        return self.u_tau * (t - (1 + self.k) * t * t * x_minus_log1p_over_x2(self.k * t))

    def _solve_integral(self, y):
        # The inverse needs Lambert's W: Newton-bisection on the closed-form integral.
        # At y = 0 the root is the bracket's end, which Newton steps leave: only bisection would
        # run (u = u_tau 2^-21, cdf 2e-6 for the Fresnel), so it is returned exactly.
        xp = namespace(y, self.u_tau)
        u = newton_bisect(self._integral, self._value, y, 0 * y, self.u_tau + 0 * y,
                           self._iterations)
        return xp.select(y > 0, u, 0.0)

    def _u_at_level(self, level):
        return self.u_tau * (1 - level) / (1 + level * self.k)

    @classmethod
    def narrowest_beam(cls, field_angle):
        """Full angle (degrees) that ``beam_angle`` must exceed for this ``field_angle``.

        ``k`` to infinity (versine ratio ``min_ratio``) or the outer cone on the
        backward axis (``u_tau = 2``), whichever is wider: with ``u_tau = 2`` the
        ratio ``r = u_b / u_f`` solves ``r u_f (L_b - L_f) = 2 (r (1 - L_f) L_b - (1 - L_b) L_f)``.
        """
        lb, lf = BEAM_LEVEL, FIELD_LEVEL
        u_f = float(angle_to_u(field_angle))
        r = 2 * (1 - lb) * lf / (2 * (1 - lf) * lb - u_f * (lb - lf))
        return float(u_to_angle(max(r, cls.min_ratio) * u_f))

    @classmethod
    def limits(cls, given):
        b, f = given['beam_angle'], given['field_angle']
        narrowest = cls.narrowest_beam(f)
        if not b > narrowest:
            raise ProfileError(
                f"profile 'dual': beam_angle = {b:g} degrees is too narrow for field_angle = {f:g}; "
                f"the dual profile needs a beam angle above {narrowest:.4g} degrees for this field "
                f"angle (beam/field above about 1/3, more for fields wider than 60 degrees)")
        profile = cls.from_angles(b, f)
        if not float(profile.u_tau) <= 2:
            raise ProfileError(
                f"profile 'dual': beam_angle = {b:g} and field_angle = {f:g} degrees put the outer "
                f"cone past the backward axis; narrow the field angle")


#: Every profile, by the name used in scenes (``<string name="profile" .../>``).
PROFILES = {cls.name: cls for cls in (Soft, Hard, Warn, Linear, SmoothStep, Dual)}


# ---------------------------------------------------------------------------
# Validation and construction from user parameters.
# ---------------------------------------------------------------------------

def check_parameters(profile, beam_angle=None, field_angle=None, exponent=None, cutoff_angle=None):
    """Check user parameters (Python floats, full angles in degrees); raise ProfileError if invalid.

    Returns the profile class.
    """
    cls = profile_class(profile)
    values = {'beam_angle': beam_angle, 'field_angle': field_angle,
              'exponent': exponent, 'cutoff_angle': cutoff_angle}
    for name, value in values.items():
        if value is not None and not math.isfinite(value):
            raise ProfileError(f"{name} = {value} is not a finite number")
    for name in ANGLE_PARAMETERS:
        value = values[name]
        widest = cls.widest_angle if name in ('beam_angle', 'field_angle') else WIDEST_ANGLE
        if name != 'exponent' and value is not None and not is_full_angle(value, widest):
            raise ProfileError(f"{name} = {value:g} degrees is outside (0, {widest:g}]"
                               f"{'' if widest == WIDEST_ANGLE else f' for profile {profile!r}'}: it is a "
                               f"full angle, twice the angle from the beam axis")
    for name in SHAPE_PARAMETERS:
        if values[name] is not None and name not in cls.takes:
            raise ProfileError(f"profile '{profile}' does not take {name}; it is set by "
                               f"{_takes_text(cls)}")
    given = {name: values[name] for name in cls.takes if values[name] is not None}
    if cls.takes_how == 'one' and len(given) != 1:
        raise ProfileError(f"profile '{profile}' takes exactly one of {', '.join(cls.takes)}; got "
                           f"{'none' if not given else ' and '.join(given)}")
    if cls.takes_how == 'all' and len(given) != len(cls.takes):
        missing = [n for n in cls.takes if n not in given]
        raise ProfileError(f"profile '{profile}' needs both beam_angle and field_angle; "
                           f"{' and '.join(missing)} missing")
    if beam_angle is not None and field_angle is not None and not (
            field_angle > beam_angle or (cls.allows_step and field_angle == beam_angle)):
        relation = 'at least as wide as' if cls.allows_step else 'wider than'
        raise ProfileError(f"field_angle = {field_angle:g} degrees must be {relation} beam_angle = "
                           f"{beam_angle:g} (10% of the axis intensity lies outside 50%)")
    cls.limits(given)
    if cutoff_angle is not None:
        derived = cls.from_angles(**given)
        field = float(derived.field_angle())
        if not cutoff_angle > field:
            raise ProfileError(f"cutoff_angle = {cutoff_angle:g} degrees must be wider than the field "
                               f"angle ({field:.4g} degrees), or the beam would be cut off before it "
                               f"falls to 10%")
    return cls


def profile_class(name):
    """The profile family called ``name`` in scenes; ProfileError listing the known ones otherwise."""
    if name not in PROFILES:
        raise ProfileError(f"unknown profile {name!r}; choose one of {', '.join(PROFILES)}, or "
                           f"'measured' with a filename (an emitter's photometric file)")
    return PROFILES[name]


def _takes_text(cls):
    return (' and '.join(cls.takes) if cls.takes_how == 'all' else 'one of ' + ', '.join(cls.takes))


def make_profile(profile, beam_angle=None, field_angle=None, exponent=None, cutoff_angle=None,
                 check=True):
    """The profile named ``profile`` set by the given full angles (degrees).

    Parameters may be Python floats or Dr.Jit arrays; with ``check`` (the
    default) they are first validated by :func:`check_parameters`, which needs
    Python floats.
    """
    if check:
        cls = check_parameters(profile, beam_angle, field_angle, exponent, cutoff_angle)
    else:
        cls = profile_class(profile)
    kwargs = {'beam_angle': beam_angle, 'field_angle': field_angle, 'exponent': exponent}
    kwargs = {k: v for k, v in kwargs.items() if v is not None and k in cls.takes}
    return cls.from_angles(cutoff_angle=cutoff_angle, **kwargs)


# ---------------------------------------------------------------------------
# What single precision renders: the one check of the emitters and the stage reader.
# ---------------------------------------------------------------------------

#: The narrowest versine ``1 - cos`` of a cone that a render may divide by: far above float32's
#: smallest normal number (1.2e-38), so that no quotient overflows (a full angle of about 1e-13
#: degrees).
NARROWEST_VERSINE = 1e-30


def check_representable(where, exact, values, scale_of, largest, labels=None, power=None):
    """Raise ProfileError unless what a render computes from a profile is finite in float32.

    Parameter ``exact``: the profile (or measured table) built on Python floats from the user's
    ``values`` (dict name -> float).  ``scale_of(flux)`` gives the W/sr per unit of intensity (the
    power over the flux, or the distribution's own scale); ``largest`` the largest intensity
    channel; ``power`` the power (W) where the scale comes from one (NaN elsewhere).  Arrays of
    them check every fixture of a rig at once, ``labels`` naming each in the message.  Angles
    valid in float64 can underflow in float32 (a beam of 1e-30 degrees has no versine there):
    every versine a render divides by must stay above :data:`NARROWEST_VERSINE`; and the axis
    intensity and the emitted flux must stay within :data:`FLOAT32_MAX`.  Returns → the flux (sr).
    """
    given = ', '.join(f'{k} = {v:g}' for k, v in values.items())
    versines = [to_float(exact.u_end)] + [
        float(angle_to_u(v)) for k, v in values.items() if k.endswith('_angle')]
    flux = to_float(exact.flux())
    if not (min(versines) > NARROWEST_VERSINE and 0 < flux <= 4 * math.pi * (1 + 1e-6)):
        raise ProfileError(
            f"{where}{given and f'with {given}: '}single precision cannot render it (flux {flux:.4g} sr): "
            f"the cone is too narrow for single precision, whose versine of a full angle below about "
            f"1e-13 degrees is not a normal number")
    largest = np.maximum(np.atleast_1d(np.asarray(largest, dtype=np.float64)), 0.0)
    scale = np.broadcast_to(np.asarray(scale_of(flux), dtype=np.float64), largest.shape)
    axis = scale * largest
    bad = ~(np.isfinite(axis) & (axis <= FLOAT32_MAX) & (axis * flux <= FLOAT32_MAX))
    if np.any(bad):
        k = int(np.argmax(bad))
        watts = np.broadcast_to(np.asarray(np.nan if power is None else power, dtype=np.float64), largest.shape)[k]
        if math.isfinite(watts):
            what = f"power = {watts:g} W over a flux of {flux:.4g} sr gives an axis intensity of {axis[k]:.4g} W/sr"
        else:
            what = (f"intensity (up to {largest[k]:g}) times the distribution's scale {scale[k]:.4g} W/sr "
                    f"gives {axis[k]:.4g} W/sr")
        where = labels[k] if labels is not None else where
        raise ProfileError(f"{where}{given and f'with {given}: '}{what}, beyond single precision (at most "
                           f"{FLOAT32_MAX:.4g}, and {FLOAT32_MAX:.4g} W in all)")
    return flux
