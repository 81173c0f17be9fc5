"""The ``quadspot`` emitter: a thin Mitsuba 3 adapter over an intensity distribution of :mod:`mi_quadspot.profiles` or :mod:`mi_quadspot.measured`."""

import drjit as dr
import mitsuba as mi
import numpy as np

from .. import profiles
from .delta import DeltaLight
from .fixture import (INTENSITY_WHAT, POWER_WHAT, QUADSPOT_PARAMETERS, Fixture, check_emitted, check_sampling_weight,
                      check_to_world, gobo_uv)
from ..profiles import NARROWEST_VERSINE, check_representable  # noqa: F401 (NARROWEST_VERSINE: its old name here)
from ..profiles import ANGLE_PARAMETERS, ProfileError
from ..xp import FLOAT32_MAX
from .wheel import OPEN, WHEEL_KEYS, GoboWheel, check_slots

__all__ = ['QuadSpot', 'KNOWN_PARAMETERS']

#: Every plain-valued XML property quadspot reads (nested objects are Mitsuba's to check).
KNOWN_PARAMETERS = QUADSPOT_PARAMETERS


#: Half-width of the band across the cutoff cone that carries the cut's derivative, relative to
#: the cutoff's versine (about half as much relative to its angle); see QuadSpot._cutoff_edge.
CUTOFF_EDGE_WIDTH = 0.05


def cutoff_band(open_profile, u_cutoff):
    """Half-width (in versine) of the band across a cutoff cone where :func:`cutoff_edge` acts.

    ``CUTOFF_EDGE_WIDTH`` times the cutoff's versine, kept inside the open
    profile's support, so that ``D_open`` is smooth across the band (the
    kernel then sees no kink); negative where the cutoff cuts nothing.
    """
    xp = profiles.namespace(u_cutoff, open_profile.u_support)
    return xp.minimum(CUTOFF_EDGE_WIDTH * u_cutoff, 0.5 * (open_profile.u_support - u_cutoff))


def cutoff_edge(open_profile, u_cutoff, u):
    """Zero, carrying the derivative of the step in ``D`` at a cutoff cone (see QuadSpot._cutoff_edge).

    Parameter ``open_profile``: the profile without its cutoff; ``u_cutoff``:
    the cutoff's versine; ``u``: the versine toward the lit point (Floats,
    attached where derivatives are wanted). Returns → (term, mask of the band
    where it may be non-zero).
    """
    width = dr.detach(cutoff_band(open_profile, u_cutoff))
    x = dr.clip((u_cutoff - u) / width, -1.0, 1.0)
    s = 0.5 + x * (0.75 - 0.25 * x * x)  # cubic smooth step from 0 (x = -1) to 1 (x = 1)
    # No step where the cutoff lies outside the profile's own outer cone (D is 0 there).
    # (The width is detached: a derivative of the kernel's width would add a spurious term.)
    cuts = dr.detach(u_cutoff) < dr.detach(open_profile.u_support)
    in_band = cuts & (dr.abs(dr.detach(u_cutoff) - u) < width)
    term = dr.select(in_band, mi.Float(open_profile.value(u)) * (s - dr.detach(s)), 0.0)
    return term, in_band


#: The parameters a refused update restores (the first part of their traverse keys).
_RESTORED = ANGLE_PARAMETERS + ('power', 'intensity', 'sampling_weight', 'to_world') + WHEEL_KEYS


#: Wavelengths (nm) at which a spectral intensity is checked after an update: Mitsuba's range.
_CHECK_WAVELENGTHS = np.linspace(360.0, 830.0, 48).reshape(12, 4)


def _check_intensity_texture(texture):
    """The intensity texture finite, non-negative and within float32; returns its largest value.

    In RGB variants its parameters are the values themselves; in spectral
    ones they may be coefficients (``srgb``), so the spectrum is evaluated
    across the visible range instead.
    """
    largest = float(texture.max())
    if mi.is_spectral:
        si = _zeros(mi.SurfaceInteraction3f)
        si.uv = mi.Point2f(0.5)
        rows = [_CHECK_WAVELENGTHS.T] if _jit() else _CHECK_WAVELENGTHS
        for row in rows:
            si.wavelengths = type(si.wavelengths)(*[mi.Float(w) for w in row])
            array = np.ravel(np.array(texture.eval(si), dtype=np.float64))
            bad = ~(np.isfinite(array) & (array >= 0) & (array <= FLOAT32_MAX))
            if bad.any():
                raise ProfileError(f"intensity: the spectrum is {array[bad][0]} at "
                                   f"{np.ravel(_CHECK_WAVELENGTHS)[bad.nonzero()[0][0] % 48]:.0f} nm; "
                                   f"{INTENSITY_WHAT} must be non-negative and finite in single "
                                   f"precision (at most {FLOAT32_MAX:.4g})")
    else:
        values = mi.traverse(texture)
        for key in values.keys():
            value = values[key]
            if not (isinstance(value, float) or (dr.is_array_v(value) and dr.is_float_v(value))):
                continue
            array = np.ravel(np.array(dr.detach(value), dtype=np.float64))
            bad = array[~(np.isfinite(array) & (array >= 0) & (array <= FLOAT32_MAX))]
            if bad.size:  # the whole value when it is a colour, else the first bad one
                check_emitted(f'intensity.{key}', array if array.size <= 4 else bad[:1], INTENSITY_WHAT)
    check_emitted('intensity', [largest], INTENSITY_WHAT)
    return largest


def _copy(value):
    """A copy of a traversed value that a later in-place write (``mi.set_property``) leaves alone."""
    return value if isinstance(value, (bool, int, float)) else type(value)(value)


def _as(cls, value):
    """``value`` (a Python number or list, or already a ``cls``) as the Mitsuba type ``cls``.

    Mitsuba's own emitters accept plain Python values through their bindings
    (``spot.sample_ray(0.3, 0.7, [0.4, 0.5], [0.4, 0.5])``); Python methods get
    them as they are, so each public method converts its arguments first.
    """
    return value if isinstance(value, cls) else cls(value)


class _Analytic:
    """The distribution source of an analytic profile: checks and builds it from the user's angles."""

    def __init__(self, name):
        self.name = name

    def check(self, angles):
        profiles.check_parameters(self.name, **angles)

    def build(self, angles):
        return profiles.make_profile(self.name, check=False, **angles)


class _Table:
    """The distribution source of ``profile="measured"``: the file's table, which no angle changes."""

    def __init__(self, table):
        self.table = table

    def check(self, angles):
        pass  # measured takes no angle (refused at construction)

    def build(self, angles):
        return self.table


def _distribution_source(record):
    """The source for the record's profile (``measured``: its table, read by :meth:`.fixture.Fixture.check_source`)."""
    record.check_source()
    return _Table(record.measured) if record.profile == 'measured' else _Analytic(record.profile)


def _jit():
    """Whether the active variant is a JIT one (llvm/cuda), where records are built with dr.zeros."""
    return dr.is_jit_v(mi.Float)


def _zeros(cls):
    return dr.zeros(cls) if _jit() else cls()


def _parameter(value):
    """A float parameter as an object ``SceneParameters`` can write in place.

    ``mi.Float`` in JIT variants; in scalar ones ``mi.Float`` is a Python
    float, which ``mi.set_property`` cannot write, so a one-element
    ``drjit.scalar.Array1f`` holds it (Mitsuba's ``spot`` keeps a C++ float).
    """
    return mi.Float(value) if _jit() else dr.scalar.Array1f(value)


def _index(value):
    """An integer parameter (a gobo slot) as an object ``SceneParameters`` can write in place, as :func:`_parameter`."""
    return mi.Int32(value) if _jit() else dr.scalar.Array1i(value)


def _value(parameter):
    """The value of a :func:`_parameter` in the variant's ``Float`` (a Python float in scalar variants)."""
    return parameter if _jit() else float(parameter[0])


def _depolarized(spectrum):
    """``spectrum`` as the variant's ``Spectrum``: a depolarising Mueller matrix in polarized variants, as ``spot``."""
    return mi.depolarizer(spectrum) if mi.is_polarized else spectrum


class QuadSpot(DeltaLight):
    r"""
    .. _emitter-quadspot:

    Quadratic spotlight (:monosp:`quadspot`)
    ----------------------------------------

    A point light whose intensity falls off with the angle to its axis by
    one of the profiles of Hast, Barrera and Bengtsson (WSCG 2004), set in
    stage-lighting terms, or by one of the profiles that paper compares
    against. It sits at the origin of its local frame and points along +z,
    like Mitsuba's ``spot``; emission sampling follows the profile
    exactly, so every emitted ray carries the same weight (the flux).

    .. pluginparameters::

     * - profile
       - |string|
       - ``soft`` (eq. 3), ``hard`` (eq. 12), ``warn`` (eq. 1, ``cos^C``,
         OpenGL), ``linear`` (ramp linear in angle, Mitsuba's ``spot``),
         ``smoothstep`` (cubic ramp in cosine, pbrt-v4, Blender), ``dual``
         (set by both ``beam_angle`` and ``field_angle``) or ``measured``
         (the table of ``filename``). (Default: ``soft``)

     * - filename
       - |string|
       - ``measured`` only: an IES LM-63 (.ies) or EULUMDAT (.ldt) file. Its
         candela table, bilinearly interpolated in (vertical angle, C-plane),
         is the intensity: vertical angle 0 along local +z, C-plane angle
         ``atan2(y, x)`` (C0 along +x, C90 along +y), zero outside the
         measured vertical range; sampled exactly from its tabulated 2-D
         distribution (see :mod:`mi_quadspot.measured`).

     * - efficacy
       - |float|
       - ``measured`` only: luminous efficacy in lm/W that turns the file's
         candela into radiant intensity, ``I [W/sr] = I [cd] / efficacy``.
         (Default: 683, the candela's definition at 555 nm; white LEDs have
         about 250-350 lm/W of radiation)

     * - fixture
       - |string|
       - Optional preset of a stage luminaire (``source4_19`` ... ``source4_50``,
         ``fresnel_spot``, ``fresnel_flood``, ``par64_cp60``/``61``/``62``,
         ``followspot``; see :mod:`mi_quadspot.fixtures`): a profile and its
         angles. An explicit ``profile`` or angle overrides the preset's.

     * - beam_angle
       - |float|
       - **Full** angle in degrees at which the intensity is 50% of the
         axis value. ``soft``, ``hard`` and ``warn`` take one of
         ``beam_angle``, ``field_angle`` (``warn`` also ``exponent``);
         ``linear`` and ``smoothstep`` take both.
         |exposed|, |differentiable|

     * - field_angle
       - |float|
       - **Full** angle in degrees at which the intensity is 10% of the
         axis value. |exposed|, |differentiable|

     * - exponent
       - |float|
       - ``warn`` only: the exponent ``C`` of ``cos^C``, instead of an angle.
         |exposed|, |differentiable|

     * - cutoff_angle
       - |float|
       - Optional **full** angle in degrees of an outer cone outside which
         the light is black (the paper's Discussion); wider than the field
         angle. (Default: the profile's own outer cone)
         |exposed|, |differentiable|

     * - intensity
       - |spectrum|
       - Radiant intensity on the beam axis, W/sr. With ``measured``, a
         dimensionless factor (colour) on the file's intensity in W/sr.
         (Default: 1)
         |exposed|, |differentiable|

     * - power
       - |float|
       - Instead of ``intensity``: total emitted flux in W, turned into an
         axis intensity with the profile's closed-form flux.
         |exposed|, |differentiable|

     * - texture
       - |texture|
       - Optional gobo: a spatially varying texture projected over the
         outer cone with the uv convention of ``spot``.

     * - gobo_atlas, gobo_tiles
       - |texture|, |int|
       - Optional gobo wheel (:mod:`.wheel`): ``gobo_tiles`` square slot
         images stacked along ``v`` in one texture (linear transmittance).

     * - gobo_slot, gobo_rotation
       - |int|, |float|
       - With a gobo wheel: the slot projected (-1 open; default -1) and
         its turn about the beam axis in degrees (default 0). |exposed|

     * - to_world
       - |transform|
       - Emitter-to-world transformation. |exposed|, |differentiable|

     * - sampling_weight
       - |float|
       - Relative probability of sampling this emitter (Mitsuba's base
         class). (Default: 1) |exposed|

    Every value is checked in the precision the renders use (float32): a
    parameter set either renders finite, non-negative values or is refused
    with a ProfileError naming the parameter, its value and what is allowed,
    at load and in ``params.update()``; a refused update writes the previous
    values back (``docs/contract.md``).

    Mitsuba's ``spot`` takes *half* angles: a ``spot`` with
    ``cutoff_angle = c`` and ``beam_width = b`` is a ``quadspot`` with
    ``profile="linear"``, ``beam_angle = c + b`` and
    ``field_angle = 1.8 c + 0.2 b``, for every ``0 < b <= c <= 180``
    (``b = c`` is a hard edge; ``linear`` takes angles up to 360).

    .. code-block:: xml

        <emitter type="quadspot" id="key">
            <string name="profile" value="soft"/>
            <float  name="field_angle" value="26"/>
            <rgb    name="intensity" value="40"/>
            <transform name="to_world">
                <lookat origin="0,-4,5" target="0,0,1" up="0,0,1"/>
            </transform>
        </emitter>
    """

    def __init__(self, props):
        mi.Emitter.__init__(self, props)  # not super(): the body is shared by per-variant classes
        # The record checks what was given (fixture.py, the checks a rig's rows get too).
        record = Fixture.from_properties(props, self.id())
        self.m_profile, given, self.m_fixture = record.profile, record.angles, record.preset
        self.m_intensity = props.get_emissive_texture('intensity', 1.0)
        self.m_power = None if record.power is None else _parameter(record.power)
        self.m_texture = props.get('texture') if 'texture' in props else None
        self.m_wheel = None
        if 'gobo_atlas' in props:  # a gobo wheel: its slot and rotation are parameters (wheel.py)
            self.m_wheel = GoboWheel(props.get('gobo_atlas'), props.get('gobo_tiles', 1), 'quadspot')
            slot = props.get('gobo_slot', OPEN)
            if isinstance(slot, bool) or not isinstance(slot, int):
                raise ProfileError(f"quadspot '{self.id()}': gobo_slot = {slot!r}: must be a whole number, {OPEN} "
                                   f"(open) or a slot of the gobo wheel's atlas")
            self.m_gobo_slot = _index(slot)
            self.m_gobo_rotation = _parameter(float(props.get('gobo_rotation', 0.0)))
        else:
            for key in ('gobo_tiles',) + WHEEL_KEYS:
                if key in props:
                    raise ProfileError(f"{key} = {props.get(key)!r} without a gobo wheel: give its slot images "
                                       f"as the texture 'gobo_atlas'")
        self.m_flags = mi.EmitterFlags.DeltaPosition
        if self.m_texture is not None or self.m_wheel is not None:
            self.m_flags = self.m_flags | mi.EmitterFlags.SpatiallyVarying
        self.m_needs_sample_2 = True   # direction, as Mitsuba's spot
        self.m_needs_sample_3 = False
        # The matrix made opaque before the transform derives its inverse from it: from literals,
        # every fixture position would be a kernel of its own to compile (15 ms each: a rig of 3000
        # took 21 s to load), from memory it is one kernel for all.
        matrix = mi.Matrix4f(props.get('to_world').matrix) if 'to_world' in props else dr.identity(mi.Matrix4f)
        dr.make_opaque(matrix)
        self.m_to_world = mi.AffineTransform4f(matrix)
        self.m_angles = {name: _parameter(value) for name, value in given.items()}
        self.m_source = _distribution_source(record)
        self.m_good = None  # the last accepted parameters (_snapshot), restored when an update is refused
        self.parameters_changed()

    # -- parameters -----------------------------------------------------
    def traverse(self, callback):
        mi.Emitter.traverse(self, callback)  # the base's parameters (sampling_weight), as spot
        flags = mi.ParamFlags.Differentiable
        for name, value in self.m_angles.items():
            callback.put(name, value, flags)
        if self.m_power is not None:
            callback.put('power', self.m_power, flags)
        else:
            callback.put('intensity', self.m_intensity, flags)
        callback.put('to_world', self.m_to_world, flags)
        if self.m_texture is not None:
            callback.put('texture', self.m_texture, mi.ParamFlags.NonDifferentiable)
        if self.m_wheel is not None:
            callback.put('gobo_slot', self.m_gobo_slot, mi.ParamFlags.NonDifferentiable)
            callback.put('gobo_rotation', self.m_gobo_rotation, mi.ParamFlags.NonDifferentiable)

    def parameters_changed(self, keys=None):
        """Check the parameters and derive what renders use; a refused update changes nothing.

        SceneParameters writes new values into the traversed objects before
        calling this; if they are invalid, the previous ones (``m_good``) are
        written back, in ``traverse`` too, and the ProfileError is raised.
        """
        try:
            cache, cache_state = self._derive()
        except ProfileError:
            self._restore()
            raise
        self.m_cache, self.m_cache_state = cache, cache_state
        self.m_good = self._snapshot()

    def _derive(self):
        """Validate every parameter and compute the cached profile; raises ProfileError, changes nothing else.

        Returns → (profile for renders that track no angle derivative, dict of its opaque arrays).
        """
        values = {name: profiles.to_float(value) for name, value in self.m_angles.items()}
        self.m_source.check(values)
        if self.m_power is not None:
            check_emitted('power', [profiles.to_float(self.m_power)], POWER_WHAT)
        largest = _check_intensity_texture(self.m_intensity)
        check_to_world(np.array(self.m_to_world.matrix, dtype=np.float64))
        check_sampling_weight(self.sampling_weight())
        # Opaque: a changed angle reaches the next render without recompiling it.
        for value in self.m_angles.values():
            dr.make_opaque(value)
        if self.m_power is not None:
            dr.make_opaque(self.m_power)
        # In place: SceneParameters writes into the very objects traverse() handed out.
        dr.make_opaque(self.m_to_world)
        # Derived values for renders that track no derivative of the angles: computed once
        # here, not per ray (a third of a 100-fixture rig's kernel time, and its tracing).
        cached = self.m_source.build({name: _value(dr.detach(value)) for name, value in self.m_angles.items()})
        # A dict of the arrays, so that Dr.Jit's traversal (dr.freeze) finds them.
        state = {name: value for name, value in vars(cached).items() if dr.is_jit_v(value)}
        state['flux'] = mi.Float(cached.flux())
        for value in state.values():
            dr.make_opaque(value)
        self._check_representable(cached, state['flux'], largest, values)
        if self.m_texture is not None:
            self._check_texture_cone(cached)
        if self.m_wheel is not None:
            slot, rotation = int(self.m_gobo_slot[0]), float(self.m_gobo_rotation[0])
            check_slots([slot], [rotation], self.m_wheel.tiles, [self.id()],
                        [not profiles.to_float(cached.cutoff_angle()) < 180], where='quadspot')
            if _jit():
                dr.make_opaque(self.m_gobo_slot, self.m_gobo_rotation)
        return cached, state

    def _check_representable(self, profile, flux, largest, values):
        """Raise ProfileError unless what a render computes from ``profile`` is finite in float32
        (:func:`mi_quadspot.profiles.check_representable`), checked in Python floats from the user's values."""
        where = f"profile '{self.m_profile}' "
        power = None if self.m_power is None else profiles.to_float(_value(self.m_power))
        if power is not None:
            scale_of = lambda flux: power / flux  # noqa: E731
        else:
            scale_of = lambda flux: profiles.to_float(profile.intensity_scale)  # noqa: E731
        check_representable(where, self.m_source.build(values), values, scale_of, largest, power=power)

    def _check_texture_cone(self, profile):
        """A projected texture (gobo) needs an outer cone narrower than 180 degrees."""
        cutoff = profiles.to_float(profile.cutoff_angle())
        if cutoff < 180:
            return
        if self.m_profile == 'measured':
            raise ProfileError(
                f"texture: the measured table emits up to {cutoff:.4g} degrees (full angle); a "
                f"projected texture needs an outer cone narrower than 180 degrees, and profile "
                f"'measured' takes its outer cone from the file (use a file whose table ends "
                f"before 90 degrees from the axis, or an analytic profile with cutoff_angle)")
        raise ProfileError(
            f"texture: the outer cone of this spot is {cutoff:.4g} degrees wide; a "
            f"projected texture needs one narrower than 180 (set cutoff_angle)")

    def _snapshot(self):
        """Copies of the accepted values of every parameter a refused update may have overwritten."""
        params = mi.traverse(self)
        return {key: _copy(params[key]) for key in params.keys()
                if key.split('.')[0] in _RESTORED}

    def _restore(self):
        """Write the last accepted values (``m_good``) back into the traversed objects."""
        if self.m_good is None:
            return  # at construction there is nothing to restore: the error is the load's
        params = mi.traverse(self)
        texture_keys = []
        for key, value in self.m_good.items():
            params[key] = value
            if key.startswith('intensity.'):
                texture_keys.append(key.split('.', 1)[1])
        if texture_keys:
            self.m_intensity.parameters_changed(texture_keys)

    def profile(self):
        """The intensity distribution for the current parameters (a :mod:`profiles` object or a measured table).

        Derived quantities (``tau``, exponent, flux) are computed from the
        user's angles here, inside whatever is being traced or
        differentiated, so derivatives see them.
        """
        if not self._angles_tracked():
            return self.m_cache
        return self.m_source.build(self.m_angles)

    def _angles_tracked(self):
        """Whether a derivative with respect to an angle is being recorded now."""
        return any(dr.grad_enabled(value) for value in self.m_angles.values())

    def _flux(self, profile):
        """``profile.flux()``, the cached value when ``profile`` is the cached profile."""
        if profile is self.m_cache:
            return self.m_cache_state['flux']
        return profile.flux()

    def _axis_scale(self, profile):
        """W/sr per unit of the intensity texture: the distribution's ``intensity_scale``, or ``power / flux``.

        With ``power`` the texture is a colour (its value times this scale is
        the intensity at ``D = 1``, so the total is the power); otherwise it is
        the intensity itself, in W/sr for the analytic profiles.
        """
        if self.m_power is None:
            return profile.intensity_scale
        return _value(self.m_power) / self._flux(profile)

    # -- helpers ----------------------------------------------------------
    def _cutoff_edge(self, profile, d):
        """Zero, carrying the derivative of the step in ``D`` at the cutoff cone.

        ``cutoff_angle`` cuts ``D`` off where it is still positive: a step
        whose derivative (a boundary term) AD through ``profile.value``
        misses. This term is ``D_open * (s - detach(s))`` with ``s`` a
        smooth step across the cone of half-width ``CUTOFF_EDGE_WIDTH``
        times the cutoff's versine: zero in the primal, its derivative is
        that of the cut smoothed by a symmetric kernel (error second order
        in the width), for the cutoff angle and for anything that moves
        ``u`` (the other angles, ``to_world``).

        Returns → (term, mask of the band where it may be non-zero).
        """
        if 'cutoff_angle' not in self.m_angles or not dr.is_diff_v(mi.Float):
            return 0.0, False
        u = mi.Float(profiles.versine(d.x, d.y, d.z))
        if not (self._angles_tracked() or dr.grad_enabled(u)):
            return 0.0, False  # a primal render: the term is zero there
        open_profile = self.m_source.build({k: v for k, v in self.m_angles.items() if k != 'cutoff_angle'})
        return cutoff_edge(open_profile, profiles.angle_to_u(self.m_angles['cutoff_angle']), u)

    def _gobo(self, profile, local_dir, si, active):
        """The gobo texture times the gobo wheel's slot at ``local_dir`` (1 without either)."""
        if self.m_texture is None and self.m_wheel is None:
            return 1.0
        si.uv = gobo_uv(local_dir, profile.cutoff_angle())
        value = 1.0 if self.m_texture is None else self.m_texture.eval(si, active)
        if self.m_wheel is not None:
            slot, rotation = (self.m_gobo_slot, self.m_gobo_rotation) if _jit() else \
                (int(self.m_gobo_slot[0]), float(self.m_gobo_rotation[0]))
            value = value * self.m_wheel.eval(si.uv, slot, rotation, si.time, active)
        return value

    def _radiance(self, it, local_dir, active):
        """Intensity toward ``local_dir`` (W/sr): spectrum, profile and gobo."""
        profile = self.profile()
        d = dr.normalize(local_dir)
        falloff = mi.Float(profile.value_direction(d.x, d.y, d.z))
        edge, in_band = self._cutoff_edge(profile, d)
        falloff = falloff + edge
        active = active & ((falloff > 0) | in_band)  # no texture lookups outside the cone
        si = _zeros(mi.SurfaceInteraction3f)
        si.time = it.time
        si.wavelengths = it.wavelengths
        si.p = self.m_to_world.translation()
        value = self.m_intensity.eval(si, active) * self._gobo(profile, d, si, active)
        return dr.select(active, value * (falloff * self._axis_scale(profile)), 0.0)

    # -- Emitter interface --------------------------------------------------
    # Every method takes Mitsuba types or plain Python numbers and lists, as the built-in
    # emitters do through their bindings; in polarized variants the weights are depolarising
    # Mueller matrices (mi.Spectrum), as spot's.
    def sample_ray(self, time, sample1, sample2, sample3, active=True):
        time, sample1, active = _as(mi.Float, time), _as(mi.Float, sample1), _as(mi.Bool, active)
        sample2 = _as(mi.Point2f, sample2)
        profile = self.profile()
        local_dir = mi.Vector3f(*profile.sample_direction(sample2.x, sample2.y))
        si = _zeros(mi.SurfaceInteraction3f)
        si.time = time
        si.p = self.m_to_world.translation()
        wavelengths, weight = self._sample_wavelengths(si, sample1, active)
        weight = weight * self._gobo(profile, local_dir, si, active)
        # Sampling proportional to D makes intensity * D / pdf the same for every ray: the flux.
        weight = weight * (self._flux(profile) * self._axis_scale(profile))
        ray = mi.Ray3f(si.p, self.m_to_world @ local_dir, time, wavelengths)
        return ray, _depolarized(dr.select(active, weight, 0.0))

    def sample_direction(self, it, sample, active=True):
        active = _as(mi.Bool, active)
        ds = _zeros(mi.DirectionSample3f)
        if not _jit():  # the default constructor leaves n and uv undefined
            ds.n, ds.uv = mi.Normal3f(0.0), mi.Point2f(0.0)
        ds.p = self.m_to_world.translation()
        ds.pdf = mi.Float(1.0)
        ds.time = it.time
        ds.delta = True
        ds.emitter = mi.EmitterPtr(self) if _jit() else self
        to_point = it.p - self.m_to_world.translation()  # a Vector3f (Point3f - Point3f is a Point3f)
        ds.dist = dr.norm(to_point)
        ds.d = to_point * -dr.rcp(ds.dist)
        return ds, self._weight(it, to_point, active)

    def eval_direction(self, it, ds, active=True):
        # From the light's own position, not ds.p/ds.dist, which differentiable
        # integrators pass detached when they re-evaluate the light.
        return self._weight(it, it.p - self.m_to_world.translation(), _as(mi.Bool, active))

    def _weight(self, it, to_point, active):
        """Intensity / r^2 at ``it``; ``to_point`` (Vector3f) = it.p - light: sample_direction's weight."""
        local_dir = self.m_to_world.inverse() @ mi.Vector3f(to_point)
        return _depolarized(self._radiance(it, local_dir, active) * dr.rcp(dr.squared_norm(to_point)))

    def sample_position(self, time, sample, active=True):
        time = _as(mi.Float, time)
        center_dir = self.m_to_world @ mi.Vector3f(0, 0, 1)
        ps = _zeros(mi.PositionSample3f)
        ps.p = self.m_to_world.translation()
        ps.n = mi.Normal3f(center_dir)
        ps.uv = mi.Point2f(0.5)
        ps.time = time
        ps.pdf = mi.Float(1.0)
        ps.delta = True
        return ps, mi.Float(1.0)

    def sample_wavelengths(self, si, sample, active=True):
        wavelengths, weight = self._sample_wavelengths(si, _as(mi.Float, sample), _as(mi.Bool, active))
        return wavelengths, _depolarized(weight)

    def _sample_wavelengths(self, si, sample, active):
        """Wavelengths and their unpolarised weight, from the intensity spectrum (``Color0f`` in RGB variants)."""
        if hasattr(mi, 'sample_shifted') and mi.is_spectral:
            wavelength_sample = mi.sample_shifted(sample)
        else:
            wavelength_sample = mi.Color0f()
        return self.m_intensity.sample_spectrum(si, wavelength_sample, active)

    def pdf_wavelengths(self, wavelengths, active=True):
        si = _zeros(mi.SurfaceInteraction3f)  # Texture.pdf_spectrum reads the wavelengths of an interaction
        si.wavelengths = wavelengths if dr.is_array_v(wavelengths) else type(si.wavelengths)(wavelengths)
        return self.m_intensity.pdf_spectrum(si, _as(mi.Bool, active))

    def bbox(self):
        p = mi.ScalarPoint3f([profiles.to_float(c) for c in self.m_to_world.translation()]) if _jit() \
            else mi.ScalarPoint3f(self.m_to_world.translation())
        return mi.ScalarBoundingBox3f(p, p)

    def fixture_names(self):
        """``[id]``: a quadspot is one fixture (a quadrig has many; batch looks address both alike)."""
        return [self.id()]

    def fixture_profiles(self):
        """``[profile]``, in the order of :meth:`fixture_names`."""
        return [self.m_profile]

    def fixture_record(self, name=None):
        """This quadspot's current parameters as a :class:`.fixture.Fixture` record (what a rig reads
        of a nested quadspot): ``name`` (default the id), the intensity texture evaluated (a
        constant colour), to_world's matrix, the measured table and the gobo object."""
        if self.m_wheel is not None:
            raise ProfileError(f"quadspot '{self.id()}': a quadspot with a gobo wheel cannot be a rig's fixture; "
                               f"give the wheel to the quadrig (gobo_atlas, gobo_tiles) and set its gobo_slot")
        si = _zeros(mi.SurfaceInteraction3f)
        color = self.m_intensity.eval(si)
        matrix = np.array(self.m_to_world.matrix, dtype=np.float64).reshape(4, 4)
        record = Fixture(self.id() if name is None else name, self.m_profile,
                         {k: profiles.to_float(v) for k, v in self.m_angles.items()},
                         intensity=[profiles.to_float(color[k]) for k in range(len(color))],
                         power=None if self.m_power is None else profiles.to_float(self.m_power),
                         matrix=matrix, measured=getattr(self.m_source, 'table', None), texture=self.m_texture)
        record.preset = self.m_fixture  # its angles are resolved already
        return record

    # -- the beam table (BEAMS_PROTOCOL.md) -------------------------------
    def beam_cones(self):
        """The light's cone for the haze integrator: dict of detached arrays of width 1.

        ``position`` (Point3f), ``axis`` (Vector3f, unit, local +z in world space), ``cos_cutoff``
        (Float: cosine of the half angle of the outer cone, the profile's D = 0 cone or its
        cutoff_angle; -1 where it emits over the whole sphere), ``weight`` (Float: luminance of the
        axis radiant intensity, W/sr; a measured table's peak; in spectral variants the
        intensity spectrum's mean).
        """
        profile = self.m_cache
        u_end = profiles.to_float(profile.u_end)
        si = _zeros(mi.SurfaceInteraction3f)
        if mi.is_spectral:
            value = profiles.to_float(self.m_intensity.mean())
        else:
            color = np.ravel(np.array(self.m_intensity.eval(si), dtype=np.float64))
            value = float(np.dot(color, [0.212671, 0.715160, 0.072169])) if color.size == 3 else float(color[0])
        scale = profiles.to_float(dr.detach(self._axis_scale(profile)))
        matrix = np.array(dr.detach(self.m_to_world.matrix), dtype=np.float64).reshape(4, 4)
        axis = matrix[:3, 2] / np.linalg.norm(matrix[:3, 2])
        return {'position': mi.Point3f(*[mi.Float([matrix[k, 3]]) for k in range(3)]),
                'axis': mi.Vector3f(*[mi.Float([axis[k]]) for k in range(3)]),
                'cos_cutoff': mi.Float([-1.0 if u_end >= 2 else 1.0 - u_end]), 'weight': mi.Float([value * scale])}

    def fixture_intensity(self, index, p, time=0.0, active=True, wavelengths=None):
        """``(value, to_light, dist)``: the unoccluded ``I(w) / r^2`` (Spectrum) this light sends to
        world point ``p``, the unit vector from ``p`` to it and the distance: ``sample_direction``'s
        weight (its ``ds.pdf`` is 1). ``index`` is ignored (one fixture); ``wavelengths``: the
        ray's, in spectral variants."""
        it = _zeros(mi.SurfaceInteraction3f)
        it.p = _as(mi.Point3f, p)
        it.time = _as(mi.Float, time)
        if wavelengths is not None:
            it.wavelengths = wavelengths
        to_point = it.p - self.m_to_world.translation()
        dist = dr.norm(to_point)
        value = self._weight(it, to_point, _as(mi.Bool, active))
        return value, mi.Vector3f(-to_point * dr.rcp(dist)), dist

    def metadata(self):
        """``[(id, info)]``: this light for EXR headers and listings, in plain Python values
        (profile, angles, flux, power), as every emitter of this package describes its lights."""
        return [(self.id(), self._info())]

    def _info(self):
        info = {'type': 'quadspot', 'profile': self.m_profile}
        if self.m_fixture:
            info['fixture'] = self.m_fixture
        info.update(self.profile().describe())
        info['profile'] = self.m_profile
        if self.m_power is not None:
            info['power_W'] = profiles.to_float(self.m_power)
        return info

    def to_string(self):
        info = self._info()
        given = ', '.join(f'{k} = {profiles.to_float(v):g}' for k, v in self.m_angles.items())
        lines = ["QuadSpot[", f"  profile = {self.m_profile},", f"  given = {given},"]
        for key, value in info.items():
            if key in ('type', 'profile'):
                continue
            unit = {'flux': ' (sr, per unit of intensity)', 'intensity_scale': ' (W/sr per unit of intensity)',
                    'power_W': ' (W)'}.get(key, ' (full, degrees)' if key.endswith('_angle') else '')
            lines.append(f"  {key} = {value:.8g}{unit}," if isinstance(value, float)
                         else f"  {key} = {value},")
        if self.m_power is None:
            lines.append(f"  intensity = {self.m_intensity},")
        lines.append(f"  to_world = {self.m_to_world}")
        lines.append("]")
        return '\n'.join(lines)
