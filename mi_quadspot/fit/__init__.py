"""Fitting spotlight parameters: to a target image by differentiable rendering, or a profile to a measured intensity table.

Both fits run on one engine, :func:`minimize`: Adam (``mi.ad.Adam``) on
variables scaled so that one learning rate suits them all, with a cosine
learning-rate decay, and a projection after every step that keeps each
parameter valid (a step that would make the emitter reject its parameters,
or give a NaN, is shortened until it does not).

- :func:`fit_scene` fits chosen emitter parameters of a scene
  (``light.field_angle``, ``light.intensity.value``, ``light.to_world``, ...)
  to a target image (EXR file or array); it needs a differentiable variant
  (``llvm_ad_rgb``) and a differentiable integrator (``prb``, ``path``,
  ``direct_projective``).
- :func:`fit_table` fits a profile's angle(s) to a measured table of relative
  intensities against the angle from the axis, without rendering.
- :func:`fit_profiles` fits every fast profile to a photometric file's
  relative distribution (``quadspot ies``), and :func:`emitter_xml` writes a
  fit as an ``<emitter>`` snippet.

The rooms: :mod:`.optimise` (the engine and :class:`FitResult`), :mod:`.rendering`
(fitting a scene by differentiable rendering), :mod:`.tables` (profiles fitted to
measured tables and photometric files), :mod:`.snippets` (a fit as an ``<emitter>``
snippet).  The command ``quadspot fit`` is :mod:`mi_quadspot.cli.fit`.

Variables, by parameter (names as :func:`mitsuba.traverse` shows them):

=====================  =====================================  ==========================
parameter              optimised variable                     kept valid by
=====================  =====================================  ==========================
``<id>.beam_angle``    degrees / 10 (full angle)              the emitter's own checks
``<id>.field_angle``   degrees / 10                           (``ProfileError``)
``<id>.cutoff_angle``  degrees / 10
``<id>.exponent``      log(exponent)                          positive by construction
``<id>.intensity.*``   log(value), per channel                positive by construction
``<id>.power``         log(power)                             positive by construction
``<id>.to_world``      rotation vector (degrees / 10) about   an orthonormal rotation
                       the light and translation (units of
                       the light's distance to the scene's
                       centre); ``<id>.to_world.rotation`` or
                       ``<id>.to_world.translation`` fit one
=====================  =====================================  ==========================

``prb`` and ``direct_projective`` miss part of the derivative by the light's
*position* (the cosine at the lit point; they rebuild the light direction from
a detached position): fit a translation with ``path``.  Rotations (aim),
angles, intensity and power are exact with all three.
"""

# Every name of the one-module fit.py, the private parameter classes included (tests import them).
from .optimise import ANGLE_UNIT, FINAL_LR_SHARE, FitResult, minimize
from .rendering import (ANGLE_NAMES, LOSSES, MAX_CLIPPED_SHARE, ROTATION_UNIT, _FixtureArrayParameter,
                        _Parameter, fit_scene, fittable_parameters, read_target)
from .snippets import emitter_xml, snippet_angles
from .tables import FAST_PROFILES, fit_profiles, fit_table

__all__ = ['FitResult', 'fit_scene', 'fit_table', 'fit_profiles', 'emitter_xml', 'snippet_angles', 'minimize',
           'read_target', 'fittable_parameters', 'LOSSES', 'FAST_PROFILES']
