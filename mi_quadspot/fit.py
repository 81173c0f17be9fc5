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

The command ``quadspot fit`` is :mod:`mi_quadspot.cli.fit`.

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

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import measured, photometry, profiles

__all__ = ['FitResult', 'fit_scene', 'fit_table', 'fit_profiles', 'emitter_xml', 'snippet_angles', 'minimize',
           'read_target', 'fittable_parameters', 'LOSSES', 'FAST_PROFILES']

ANGLE_UNIT = 10.0     # degrees per unit of an angle variable
ROTATION_UNIT = 10.0  # degrees per unit of a rotation variable
#: The parameters fitted as angles (in units of ANGLE_UNIT); ``exponent`` is fitted as a logarithm.
ANGLE_NAMES = tuple(name for name in profiles.ANGLE_PARAMETERS if name.endswith('_angle'))
#: The profiles that ``fit_profiles`` fits: every analytic profile of :mod:`profiles`.
FAST_PROFILES = tuple(profiles.PROFILES)
#: Share of the learning rate left at the last iteration (cosine decay).
FINAL_LR_SHARE = 0.02


@dataclass
class FitResult:
    """What a fit returns.

    ``values``: fitted parameter -> value (float; list for a colour; for
    ``to_world`` a dict with ``matrix``, ``position`` and ``direction``, the
    beam axis in world space).  ``start``: the same at the start.
    ``loss_history``: the loss at each iteration, before its step.
    ``loss``: the loss of the fitted values.  ``image``: the render with the
    fitted values (``fit_scene``), else None.  ``info``: extras (``tau``,
    ``rms``, the profile's angles) where they apply.
    """

    values: dict
    start: dict
    loss_history: list
    loss: float
    image: object = None
    iterations: int = 0
    seconds: float = 0.0
    info: dict = field(default_factory=dict)

    def to_json(self):
        """A JSON-ready dict (no image)."""
        return {'values': self.values, 'start': self.start, 'loss': self.loss,
                'loss_history': [float(x) for x in self.loss_history],
                'iterations': self.iterations, 'seconds': self.seconds, 'info': self.info}


# ---------------------------------------------------------------------------
# The engine: projected Adam.
# ---------------------------------------------------------------------------

def _learning_rate(lr, iteration, iterations):
    """Cosine decay from ``lr`` to ``FINAL_LR_SHARE * lr`` over the run."""
    progress = iteration / max(iterations - 1, 1)
    return lr * (FINAL_LR_SHARE + (1 - FINAL_LR_SHARE) * 0.5 * (1 + math.cos(math.pi * progress)))


def minimize(loss_fn, x0, valid, iterations=100, lr=0.1, callback=None, Float=None):
    """Minimise ``loss_fn`` over named variables with Adam, never leaving the valid set.

    Parameter ``loss_fn`` (callable): dict name -> attached Dr.Jit array ->
    a Dr.Jit scalar loss (width 1).
    Parameter ``x0`` (dict name -> list of floats): the start; must be valid.
    Parameter ``valid`` (callable): dict name -> NumPy array -> bool; a step
    that is not valid (or not finite) is halved until it is (see :func:`_project`).
    Parameter ``lr`` (float): Adam's learning rate at the start (decays by a cosine).
    Parameter ``callback`` (callable or None): ``callback(iteration, loss, x)``
    after each step; returning True stops the run.
    Parameter ``Float``: the Dr.Jit array type (default ``mi.Float`` of the variant).

    Returns → (x: dict name -> NumPy array, loss_history: list of floats).
    """
    import drjit as dr
    from drjit.opt import Adam  # what mi.ad.Adam is; this needs no Mitsuba variant
    if Float is None:
        import mitsuba as mi
        Float = mi.Float
    x = {name: np.asarray(value, dtype=np.float64) for name, value in x0.items()}
    if not valid(x):
        raise profiles.ProfileError(f'the start {x} is not valid')
    opt = Adam(lr=lr)
    for name, value in x.items():
        opt[name] = Float(value)
    history = []
    for iteration in range(iterations):
        opt.set_learning_rate(_learning_rate(lr, iteration, iterations))
        loss = loss_fn({name: opt[name] for name in x})
        dr.backward(loss)
        history.append(float(dr.detach(loss)[0]))
        opt.step()
        x = _project(x, {name: np.array(opt[name], dtype=np.float64) for name in x}, valid)
        for name, value in x.items():
            opt[name] = Float(value)  # keeps Adam's moments
        if callback is not None and callback(iteration, history[-1], x):
            break
    return x, history


def _shorten(x, proposed, valid, halvings):
    """``proposed`` moved back toward the valid ``x`` until valid and finite, or None."""
    for _ in range(halvings):
        if all(np.isfinite(v).all() for v in proposed.values()) and valid(proposed):
            return proposed
        proposed = {name: 0.5 * (x[name] + proposed[name]) for name in x}
    return None


def _project(x, proposed, valid):
    """The step from ``x`` to ``proposed``, shortened until valid; else each variable's own step alone
    (so that a fit can slide along a limit that couples two angles); else no step."""
    step = _shorten(x, proposed, valid, 20)
    if step is not None:
        return step
    for name in x:
        alone = _shorten(x, dict(x, **{name: proposed[name]}), valid, 10)
        if alone is not None:
            x = alone
    return x


# ---------------------------------------------------------------------------
# Losses and targets.
# ---------------------------------------------------------------------------

def _relative_l2(image, target):
    import drjit as dr
    return dr.sum(dr.square(image - target).array) / dr.sum(dr.square(target).array)


def _l2(image, target):
    import drjit as dr
    return dr.mean(dr.square(image - target).array)


def _l1(image, target):
    import drjit as dr
    return dr.mean(dr.abs(image - target).array)


#: Image losses by name: ``relative_l2`` = ||image - target||^2 / ||target||^2 (default,
#: independent of the image's scale), ``l2`` = mean squared error, ``l1`` = mean absolute error.
LOSSES = {'relative_l2': _relative_l2, 'l2': _l2, 'l1': _l1}


#: Share of a PNG/JPEG target's pixel values that may sit at the largest code value (clipped)
#: before :func:`read_target` refuses it: a few highlights, not a lit area.
MAX_CLIPPED_SHARE = 0.01


def read_target(target):
    """A float32 ``(height, width, channels)`` array of linear values from an image path or an array.

    EXR (and other float formats) are read as they are.  8- and 16-bit images
    (PNG, JPEG) are read as Mitsuba reads them, sRGB-encoded, and turned into
    linear values in [0, 1] by Mitsuba's own conversion
    (``Bitmap.convert(..., Float32, srgb_gamma=False)``): the inverse of what
    ``quadspot render`` writes as its PNG preview (exposure 1, values above 1
    clipped).  Because such an image clips at 1, one with more than
    :data:`MAX_CLIPPED_SHARE` of its values at the largest code is refused:
    the fit would take every clipped pixel for 1.0.  An alpha channel is dropped.

    Raises ValueError naming the file when it is missing, not an image, clipped
    or not finite.
    """
    name = 'target'
    if isinstance(target, (str, bytes)) or hasattr(target, '__fspath__'):
        import mitsuba as mi
        from pathlib import Path
        path = Path(target.decode() if isinstance(target, bytes) else target)
        name = f"target '{path}'"
        if path.is_dir():
            raise ValueError(f"{name} is a folder, not an image")
        if not path.is_file():
            raise ValueError(f"{name} does not exist")
        try:
            bitmap = mi.Bitmap(str(path))
        except RuntimeError as error:
            from .scene import one_line_error
            raise ValueError(f"{name} is not an image Mitsuba can read (EXR, PNG, JPEG, HDR, PFM, "
                             f"PPM, TGA, BMP): {one_line_error(error)}") from None
        integer = {mi.Struct.Type.UInt8: 255, mi.Struct.Type.UInt16: 65535}.get(bitmap.component_format())
        if integer is not None:
            codes = np.array(bitmap)
            clipped = float(np.mean(codes >= integer))
            if clipped > MAX_CLIPPED_SHARE:
                raise ValueError(f"{name}: {100 * clipped:.1f}% of its values are {integer}, the "
                                 f"largest {8 if integer == 255 else 16}-bit value: the image is "
                                 f"clipped and the fit would take those pixels for 1.0; give an EXR "
                                 f"(quadspot render writes one) or an exposure that clips at most "
                                 f"{100 * MAX_CLIPPED_SHARE:g}%")
        Y = mi.Bitmap.PixelFormat.Y
        pixel_format = Y if bitmap.pixel_format() in (Y, mi.Bitmap.PixelFormat.YA) else mi.Bitmap.PixelFormat.RGB
        # srgb_gamma=False: linear output; from an sRGB-encoded (8/16-bit) source this linearises.
        bitmap = bitmap.convert(pixel_format, mi.Struct.Type.Float32, srgb_gamma=False)
        array = np.array(bitmap, dtype=np.float32)
    else:
        array = np.array(target, dtype=np.float32)
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3 or not np.isfinite(array).all():
        raise ValueError(f'{name}: expected a finite image of shape (height, width, channels), '
                         f'got shape {array.shape}')
    return array


# ---------------------------------------------------------------------------
# Scene parameters <-> variables.
# ---------------------------------------------------------------------------

def _find_emitter(scene, emitter_id):
    for emitter in scene.emitters():
        if emitter.id() == emitter_id:
            return emitter
    raise KeyError(f"no emitter with id '{emitter_id}' in the scene; ids: "
                   f"{', '.join(e.id() for e in scene.emitters())}")


def _rotation_matrix(w_deg):
    """3x3 rotation by the rotation vector ``w_deg`` (Dr.Jit array of 3, degrees): :func:`_rodrigues`."""
    import drjit as dr
    import mitsuba as mi
    return _rodrigues([dr.gather(mi.Float, w_deg, i) for i in range(3)])


def _rodrigues(w_deg):
    """3x3 rotation (rows of Floats) by the rotation vector ``w_deg`` (three Floats, degrees), Rodrigues' formula.

    ``R = I + A [w]x + B [w]x^2`` with ``A = sin(t)/t``, ``B = (1 - cos(t))/t^2``
    (``t = |w|``), by their series near ``t = 0`` (where fits start). Each
    component may be an array: one rotation per entry.
    """
    import drjit as dr
    w = [dr.deg2rad(c) for c in w_deg]
    t2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    small = t2 < 1e-6
    t = dr.sqrt(dr.select(small, 1.0, t2))
    A = dr.select(small, 1 - t2 / 6, dr.sin(t) / t)
    B = dr.select(small, 0.5 - t2 / 24, (1 - dr.cos(t)) / dr.select(small, 1.0, t2))
    K = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    return [[(1 if i == j else 0) + A * K[i][j] + B * (w[i] * w[j] - (t2 if i == j else 0))
             for j in range(3)] for i in range(3)]


def _fittable(scene, key):
    """Whether ``key`` (as :func:`mitsuba.traverse` names it) is an emitter parameter :func:`fit_scene` fits."""
    emitter_id, _, leaf = key.partition('.')
    if not any(e.id() == emitter_id for e in scene.emitters()):
        return False
    return (leaf in ANGLE_NAMES or leaf in ('exponent', 'power', 'to_world')
            or leaf.startswith('intensity'))


def fittable_parameters(scene, params=None):
    """The names :func:`fit_scene` accepts for ``scene``: its emitters' angles, exponent, intensity,
    power and ``to_world`` (with ``.rotation`` and ``.translation``), as :func:`mitsuba.traverse` names them.

    Parameter ``scene`` (mi.Scene); ``params``: its ``mi.traverse`` (made when None).
    Returns → list of str.
    """
    import mitsuba as mi
    params = mi.traverse(scene) if params is None else params
    names = []
    for key in params.keys():
        if _fittable(scene, key):
            names.append(key)
            if key.endswith('.to_world'):
                names += [key + '.rotation', key + '.translation']
    return names


class _Parameter:
    """One fitted scene parameter: its variable's start, its scene value from the variable, its report."""

    def __init__(self, scene, params, name):
        import mitsuba as mi
        self.name = name
        part = None
        key = name
        if name.endswith('.to_world.rotation') or name.endswith('.to_world.translation'):
            key, part = name.rsplit('.', 1)
        self.emitter_id, _, leaf = key.partition('.')
        if key not in params or not _fittable(scene, key):
            what = ("is a parameter of this scene, but not one a fit can change" if key in params
                    else "is not a parameter of this scene")
            raise KeyError(f"--param {name} {what}; it fits an emitter's angles, exponent, intensity, "
                           f"power and to_world (.rotation, .translation); in this scene: "
                           f"{', '.join(fittable_parameters(scene, params)) or 'none'}")
        self.key = key
        self.leaf = leaf
        value = params[key]
        if leaf in ANGLE_NAMES:
            self.kind = 'angle'
            self.x0 = [float(value[0]) / ANGLE_UNIT]
        elif leaf == 'exponent' or leaf == 'power' or leaf.startswith('intensity'):
            self.kind = 'log'
            start = np.array(value, dtype=np.float64).ravel()
            if not (start > 0).all():
                raise ValueError(f'{name} = {start.tolist()}: a fit starts from positive values '
                                 f'(it is fitted as a logarithm)')
            self.type = type(value)
            self.x0 = np.log(start).tolist()
        elif leaf == 'to_world':
            self.kind = 'to_world'
            self.parts = ('rotation', 'translation') if part is None else (part,)
            self.matrix0 = np.array(value.matrix, dtype=np.float64).reshape(4, 4)
            position = self.matrix0[:3, 3]
            bbox = scene.bbox()
            centre = np.array([0.5 * (bbox.min[i] + bbox.max[i]) for i in range(3)])
            self.length = max(float(np.linalg.norm(position - centre)), 1e-3)
            self.x0 = [0.0] * (3 * len(self.parts))
        else:
            raise ValueError(f'{name}: fitting {leaf!r} is not supported; fit an angle, exponent, '
                             f'intensity, power or to_world')

    def scene_value(self, x):
        """The scene parameter's value from the variable ``x`` (Dr.Jit array, attached)."""
        import drjit as dr
        import mitsuba as mi
        if self.kind == 'angle':
            return x * ANGLE_UNIT
        if self.kind == 'log':
            value = dr.exp(x)
            if self.type is mi.Float:
                return value
            return self.type(*[dr.gather(mi.Float, value, i) for i in range(dr.width(value))])
        rotation = translation = None
        offset = 0
        for part in self.parts:
            idx = mi.UInt32(offset, offset + 1, offset + 2)
            piece = dr.gather(mi.Float, x, idx)
            if part == 'rotation':
                rotation = piece * ROTATION_UNIT
            else:
                translation = piece * self.length
            offset += 3
        m0 = self.matrix0
        rows = [[mi.Float(m0[i, j]) for j in range(3)] for i in range(3)]
        if rotation is not None:  # rotate about the light's own position, in world axes
            r = _rotation_matrix(rotation)
            rows = [[sum(r[i][k] * rows[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
        position = [mi.Float(m0[i, 3]) for i in range(3)]
        if translation is not None:
            position = [position[i] + dr.gather(mi.Float, translation, i) for i in range(3)]
        return mi.AffineTransform4f(mi.Matrix4f(rows[0][0], rows[0][1], rows[0][2], position[0],
                                                rows[1][0], rows[1][1], rows[1][2], position[1],
                                                rows[2][0], rows[2][1], rows[2][2], position[2],
                                                0, 0, 0, 1))

    def report(self, x):
        """The fitted value for people: degrees, the value itself, or the matrix with position and axis."""
        import mitsuba as mi
        value = self.scene_value(mi.Float(np.asarray(x, dtype=np.float64)))  # in float32, as the scene has it
        if self.kind in ('angle', 'log'):
            values = np.array(value, dtype=np.float64).ravel().tolist()
            return values[0] if len(values) == 1 else values
        matrix = np.array(value.matrix, dtype=np.float64).reshape(4, 4)
        return {'matrix': matrix.tolist(), 'position': matrix[:3, 3].tolist(),
                'direction': (matrix[:3, 2] / np.linalg.norm(matrix[:3, 2])).tolist()}


def _make_parameter(scene, params, name):
    """:class:`_Parameter`, or :class:`_FixtureArrayParameter` for a per-fixture array of a ``quadrig``."""
    key = name.rsplit('.', 1)[0] if name.endswith(('.to_world.rotation', '.to_world.translation')) else name
    emitter_id = key.partition('.')[0]
    rig = next((e for e in scene.emitters() if e.id() == emitter_id and hasattr(e, 'm_fixture_names')), None)
    if rig is None or key not in params:
        return _Parameter(scene, params, name)
    return _FixtureArrayParameter(scene, params, name, len(rig.fixture_names()))


class _FixtureArrayParameter:
    """A per-fixture array of a ``quadrig`` (issue 11): the variables of :class:`_Parameter`, one set per fixture.

    Angles: degrees / 10 per fixture; exponent, power, intensity: log per
    entry (entries that are 0, of fixtures that do not take the parameter,
    stay 0); to_world: a rotation vector about each fixture's own position
    and a translation per fixture, stored component-major (``x[c * n + i]``).
    """

    def __init__(self, scene, params, name, count):
        import drjit as dr
        self.name, self.count = name, count
        self.key, part = (name.rsplit('.', 1) if name.endswith(('.to_world.rotation', '.to_world.translation'))
                          else (name, None))
        self.leaf = self.key.partition('.')[2]
        value = params[self.key]
        if self.leaf in ANGLE_NAMES:
            self.kind = 'angle'
            self.x0 = (np.array(dr.detach(value), dtype=np.float64) / ANGLE_UNIT).tolist()
        elif self.leaf in ('exponent', 'power', 'intensity'):
            self.kind = 'log'
            start = np.array(dr.detach(value), dtype=np.float64).reshape(-1, count)  # (channels, n)
            if np.any(start < 0):
                raise ValueError(f'{name}: a fit starts from non-negative values (fitted as a logarithm)')
            self.channels, self.mask = start.shape[0], (start > 0).ravel()
            self.x0 = np.log(np.where(start > 0, start, 1.0)).ravel().tolist()
        elif self.leaf == 'to_world':
            self.kind = 'to_world'
            self.parts = ('rotation', 'translation') if part is None else (part,)
            self.matrix0 = np.array(dr.detach(value.matrix), dtype=np.float64).reshape(4, 4, count)
            bbox = scene.bbox()
            centre = np.array([0.5 * (bbox.min[i] + bbox.max[i]) for i in range(3)])
            self.length = np.maximum(np.linalg.norm(self.matrix0[:3, 3, :].T - centre, axis=1), 1e-3)
            self.x0 = [0.0] * (3 * count * len(self.parts))
        else:
            raise ValueError(f'{name}: fitting {self.leaf!r} is not supported; fit an angle, exponent, '
                             f'intensity, power or to_world')

    def _component(self, x, c):
        import drjit as dr
        import mitsuba as mi
        return dr.gather(mi.Float, x, dr.arange(mi.UInt32, self.count) + c * self.count)

    def scene_value(self, x):
        """The rig's array from the variable ``x`` (Dr.Jit array, attached)."""
        import drjit as dr
        import mitsuba as mi
        if self.kind == 'angle':
            return x * ANGLE_UNIT
        if self.kind == 'log':
            value = dr.select(mi.Bool(self.mask), dr.exp(x), 0.0)
            if self.channels == 1:
                return value
            return mi.Spectrum(*[self._component(value, c) for c in range(self.channels)])
        m0 = self.matrix0
        rows = [[mi.Float(m0[i, j]) for j in range(3)] for i in range(3)]
        position = [mi.Float(m0[i, 3]) for i in range(3)]
        for k, part in enumerate(self.parts):
            piece = [self._component(x, 3 * k + c) for c in range(3)]
            if part == 'rotation':  # about each fixture's own position, in world axes
                r = _rodrigues([c * ROTATION_UNIT for c in piece])
                rows = [[sum(r[i][q] * rows[q][j] for q in range(3)) for j in range(3)] for i in range(3)]
            else:
                position = [position[i] + piece[i] * mi.Float(self.length) for i in range(3)]
        return mi.AffineTransform4f(mi.Matrix4f(rows[0][0], rows[0][1], rows[0][2], position[0],
                                                rows[1][0], rows[1][1], rows[1][2], position[1],
                                                rows[2][0], rows[2][1], rows[2][2], position[2],
                                                0, 0, 0, 1))

    def report(self, x):
        """Per fixture: degrees or values (lists), or ``{'position': [...], 'direction': [...]}`` lists."""
        import drjit as dr
        import mitsuba as mi
        value = self.scene_value(mi.Float(np.asarray(x, dtype=np.float64)))
        if self.kind == 'angle' or (self.kind == 'log' and self.channels == 1):
            return np.array(value, dtype=np.float64).ravel().tolist()
        if self.kind == 'log':
            return np.array(value, dtype=np.float64).T.tolist()
        m = np.array(dr.detach(value.matrix), dtype=np.float64).reshape(4, 4, self.count)
        axis = m[:3, 2, :] / np.linalg.norm(m[:3, 2, :], axis=0)
        return {'position': m[:3, 3, :].T.tolist(), 'direction': axis.T.tolist()}


def fit_scene(scene, target, params, iterations=100, spp=8, loss='relative_l2', lr=0.1,
              callback=None, seed=0, integrator=None):
    """Fit emitter parameters of ``scene`` so that its render matches ``target``.

    Parameter ``scene`` (mi.Scene): in a differentiable variant; it is left
    with the fitted values set.
    Parameter ``target``: EXR path or array ``(height, width, channels)`` of the film's size.
    Parameter ``params`` (list of str): keys of :func:`mitsuba.traverse`, e.g.
    ``['light.field_angle', 'light.intensity.value']``; see the module's table.
    Parameter ``iterations`` (int), ``spp`` (int): Adam steps, samples per pixel per render.
    Parameter ``loss`` (str or callable ``(image, target) -> Float``): default ``relative_l2``.
    Parameter ``lr`` (float): learning rate on the scaled variables (0.1: about 1 degree,
    10% of an intensity per step at first), decaying to 2% of it.
    Parameter ``callback``: ``callback(iteration, loss, values)`` after each step
    (``values`` as in the result); returning True stops.
    Parameter ``seed`` (int): renders use ``seed + iteration``.
    Parameter ``integrator``: overrides the scene's.

    Returns → :class:`FitResult`; ``image`` is a NumPy array.
    """
    import drjit as dr
    import mitsuba as mi
    if not mi.variant() or '_ad_' not in mi.variant():
        raise RuntimeError(f"fit_scene needs a differentiable variant such as 'llvm_ad_rgb', "
                           f"not {mi.variant()!r}")
    if isinstance(params, str):
        params = [params]
    if not params:
        raise ValueError('params: name at least one parameter to fit, e.g. light.field_angle')
    if isinstance(loss, str) and loss not in LOSSES:
        raise ValueError(f"loss = {loss!r}; choose one of {', '.join(LOSSES)} or pass a function")
    loss_fn = LOSSES[loss] if isinstance(loss, str) else loss
    for name, value in (('iterations', iterations), ('spp', spp)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f'{name} = {value!r}: must be a positive integer')
    if not (math.isfinite(lr) and lr > 0):
        raise ValueError(f'lr = {lr!r}: must be a positive number')
    scene_params = mi.traverse(scene)
    fitted = [_make_parameter(scene, scene_params, name) for name in params]
    keys = [p.key for p in fitted]
    if len(set(keys)) != len(keys):
        raise ValueError(f'params: {params} name a scene parameter twice (for both parts of '
                         f'to_world, name <id>.to_world)')
    integrator = integrator or scene.integrator()
    translated = any(p.kind == 'to_world' and 'translation' in p.parts for p in fitted)
    if translated and integrator.class_name() in ('PRBIntegrator', 'DirectProjectiveIntegrator'):
        warnings.warn(f"{integrator.class_name()} misses part of the derivative by a light's position; "
                      f"fit a translation with the 'path' integrator", stacklevel=2)
    target_array = read_target(target)
    film_size = tuple(scene.sensors()[0].film().crop_size())
    if target_array.shape[:2] != (film_size[1], film_size[0]):
        raise ValueError(f'target is {target_array.shape[1]}x{target_array.shape[0]} pixels, the film '
                         f'{film_size[0]}x{film_size[1]}')
    target_tensor = mi.TensorXf(target_array)
    original = {p.key: type(scene_params[p.key])(scene_params[p.key]) for p in fitted}

    def apply(x, attached=True):
        for p in fitted:
            scene_params[p.key] = p.scene_value(x[p.name] if attached else mi.Float(x[p.name]))
        scene_params.update()

    def valid(x):
        try:
            apply(x, attached=False)
            return True
        except profiles.ProfileError:
            return False

    state = {'iteration': 0}

    def loss_of(x):
        apply(x)
        image = mi.render(scene, scene_params, integrator=integrator, seed=seed + state['iteration'], spp=spp)
        state['iteration'] += 1
        if image.shape[2] != target_array.shape[2]:
            raise ValueError(f'target has {target_array.shape[2]} channels, the render {image.shape[2]}')
        return loss_fn(image, target_tensor)

    def report(x):
        return {p.name: p.report(x[p.name]) for p in fitted}

    wrapped = None if callback is None else (lambda i, value, x: callback(i, value, report(x)))
    x0 = {p.name: p.x0 for p in fitted}
    start_values = report(x0)
    started = time.perf_counter()
    try:
        x, history = minimize(loss_of, x0, valid, iterations, lr, wrapped)
    except BaseException:
        for key, value in original.items():  # leave the scene as it was
            scene_params[key] = value
        scene_params.update()
        raise
    apply(x, attached=False)
    with dr.suspend_grad():
        image = mi.render(scene, integrator=integrator, seed=seed + iterations, spp=spp)
        final = float(loss_fn(image, target_tensor)[0])
    return FitResult(values=report(x), start=start_values, loss_history=history, loss=final,
                     image=np.array(image), iterations=len(history),
                     seconds=time.perf_counter() - started)


# ---------------------------------------------------------------------------
# Fitting a profile to a measured intensity table.
# ---------------------------------------------------------------------------

def _table_weights(theta_deg):
    """Solid-angle weights ``sin(theta) dtheta`` of table rows (trapezoid rule over the rows)."""
    theta = np.radians(theta_deg)
    if len(theta) == 1:
        return np.ones(1)
    edges = np.concatenate([[theta[0]], 0.5 * (theta[1:] + theta[:-1]), [theta[-1]]])
    # Exact solid angle of each row's band: 2 pi (cos a - cos b), written with sines for accuracy.
    band = 2 * np.sin(0.5 * (edges[1:] + edges[:-1])) * np.sin(0.5 * (edges[1:] - edges[:-1]))
    return np.maximum(band, 0.0)


def _table_rms(profile_name, angles, u, relative, weights, cutoff_angle=None):
    """Solid-angle weighted RMS of ``D - relative`` (works on NumPy floats and Dr.Jit arrays)."""
    prof = profiles.make_profile(profile_name, check=False, cutoff_angle=cutoff_angle, **angles)
    diff = prof.value(u) - relative
    return diff * diff * weights


def _valid_angles(profile_name, angles, cutoff_angle):
    try:
        profiles.check_parameters(profile_name, cutoff_angle=cutoff_angle, **angles)
        return True
    except profiles.ProfileError:
        return False


def fit_table(theta_deg, intensity, profile, angles=None, cutoff_angle=None, iterations=200,
              lr=0.01, grid=200):
    """Fit a profile's angle(s) to measured intensities ``I(theta)``, without rendering.

    Minimises the solid-angle weighted RMS of ``D(rho) - I(theta) / I(0)``.
    A grid search over the valid angles (robust: the RMS need not be convex)
    gives the start; the engine of :func:`fit_scene` (projected Adam, with
    Dr.Jit derivatives of :mod:`profiles`) refines it.

    Parameter ``theta_deg`` (array): angles from the beam axis in degrees (half
    angles, as photometric tables give them), increasing, starting at 0 (the
    axis value normalises the table; without a 0 row the first row is used).
    Parameter ``intensity`` (array): intensities at those angles (any unit).
    Parameter ``profile`` (str): ``soft``, ``hard``, ``warn``, ``linear`` or ``smoothstep``.
    Parameter ``angles`` (tuple of str): what to fit; default ``field_angle``
    (``soft``/``hard``/``warn``) or ``beam_angle`` and ``field_angle``
    (``linear``/``smoothstep``); ``warn`` also takes ``exponent``.
    Parameter ``cutoff_angle`` (float or None): a fixed cutoff cone (full angle, degrees).
    Parameter ``iterations``, ``lr``: of the Adam refinement (lr in units of 10 degrees).
    Parameter ``grid`` (int): grid points per fitted angle of the search.

    Returns → :class:`FitResult`: ``values`` the fitted full angles (degrees),
    ``info`` with ``rms``, ``tau`` (soft/hard), ``exponent`` (warn) and the
    profile's ``beam_angle``/``field_angle``/``cutoff_angle``.
    """
    import drjit as dr
    import drjit.auto.ad as ad
    theta_deg = np.asarray(theta_deg, dtype=np.float64).ravel()
    intensity = np.asarray(intensity, dtype=np.float64).ravel()
    if theta_deg.shape != intensity.shape or len(theta_deg) < 3:
        raise ValueError(f'theta_deg and intensity: need matching rows, at least 3; got '
                         f'{theta_deg.shape} and {intensity.shape}')
    if not (np.isfinite(theta_deg).all() and np.isfinite(intensity).all()):
        raise ValueError('theta_deg and intensity must be finite')
    if np.any(np.diff(theta_deg) <= 0) or theta_deg[0] < 0 or theta_deg[-1] > 180:
        raise ValueError(f'theta_deg must increase within [0, 180] degrees; got {theta_deg[0]:g} .. '
                         f'{theta_deg[-1]:g}')
    if not intensity[0] > 0:
        raise ValueError(f'intensity on the axis (theta = {theta_deg[0]:g}) is {intensity[0]:g}; '
                         f'it normalises the table and must be positive')
    cls = profiles.profile_class(profile)
    if angles is None:
        angles = cls.defining_angles()
    angles = tuple(angles)
    relative = intensity / intensity[0]
    weights = _table_weights(theta_deg)
    weights = weights / weights.sum()
    u = profiles.angle_to_u(2 * theta_deg)

    def rms_np(values):
        # NumPy warnings off: a profile at the edge of its range may give NaN or Inf here,
        # which `usable` refuses (printing four RuntimeWarnings would tell the user nothing).
        with np.errstate(all='ignore'):
            return math.sqrt(float(np.sum(_table_rms(profile, values, u, relative, weights,
                                                     cutoff_angle))))

    def usable(values):
        """The RMS of angles the profile accepts and can evaluate in float64, else None.

        ``check_parameters`` lets through pairs whose ramp ends coincide in float64
        (a beam and field angle 1e-13 apart, as a near-constant table asks for), where
        the ramp divides by zero.
        """
        if not _valid_angles(profile, values, cutoff_angle):
            return None
        try:
            r = rms_np(values)
        except ArithmeticError:
            return None
        return r if math.isfinite(r) else None

    # Grid search: every fitted quantity from narrow to wide (exponent on a log scale).
    axes = []
    for name in angles:
        if name == 'exponent':
            axes.append(np.geomspace(0.05, 1e5, grid))
        else:
            axes.append(np.linspace(0.2, 180.0, grid))
    best, best_rms = None, math.inf

    def search(axes):
        nonlocal best, best_rms
        for combo in np.stack(np.meshgrid(*axes, indexing='ij'), -1).reshape(-1, len(angles)):
            values = dict(zip(angles, (float(v) for v in combo)))
            r = usable(values)
            if r is not None and r < best_rms:
                best, best_rms = values, r

    search(axes)
    if best is None:
        raise profiles.ProfileError(f"profile '{profile}': no valid {' and '.join(angles)} found")
    # Zoom in around the best point: where it lies on a limit that ties two angles (smoothstep's
    # field <= 1.27 beam), Adam can only creep along the limit, and the coarse grid meets it rarely.
    spacing = [axis[1] - axis[0] if name != 'exponent' else None for name, axis in zip(angles, axes)]
    for _ in range(3):
        zoom = []
        for i, name in enumerate(angles):
            centre = best[name]
            if name == 'exponent':
                zoom.append(centre * np.geomspace(0.8, 1.25, 21))
            else:
                zoom.append(np.clip(centre + np.linspace(-2, 2, 21) * spacing[i], 1e-3, 180.0))
                spacing[i] /= 5
        search(zoom)

    # Refinement with the engine (variables in units of 10 degrees; exponent as a logarithm).
    def to_x(values):
        return {n: [math.log(v) if n == 'exponent' else v / ANGLE_UNIT] for n, v in values.items()}

    def from_x(x):
        return {n: float(math.exp(x[n][0]) if n == 'exponent' else x[n][0] * ANGLE_UNIT) for n in x}

    u_ad, rel_ad, w_ad = ad.Float(u), ad.Float(relative), ad.Float(weights)

    def loss(x):
        values = {n: (dr.exp(v) if n == 'exponent' else v * ANGLE_UNIT) for n, v in x.items()}
        return dr.sum(_table_rms(profile, values, u_ad, rel_ad, w_ad, cutoff_angle))

    def valid(x):
        return usable(from_x(x)) is not None

    started = time.perf_counter()
    x, history = minimize(loss, to_x(best), valid, iterations, lr, Float=ad.Float)
    refined = from_x(x)
    values = refined if rms_np(refined) <= best_rms else best
    prof = profiles.make_profile(profile, cutoff_angle=cutoff_angle, **values)
    info = prof.describe()
    info['rms'] = rms_np(values)
    info['grid_rms'] = best_rms
    return FitResult(values=values, start=best, loss_history=history, loss=info['rms'] ** 2,
                     iterations=len(history), seconds=time.perf_counter() - started, info=info)


# ---------------------------------------------------------------------------
# Fitting the fast profiles to a photometric file.
# ---------------------------------------------------------------------------

def fit_profiles(table, names=FAST_PROFILES, grid=200, iterations=200):
    """Every fast profile fitted to a table's relative, azimuth-averaged distribution.

    The engine is :func:`fit_table`: it minimises the solid-angle-weighted RMS
    of ``D(rho) - I(theta)/I(0)`` over the file's vertical angles, ``I`` being
    the average over the C-planes (:func:`measured.relative_profile`); each
    profile is fitted by its :meth:`~profiles.Profile.defining_angles`.  A fit
    is kept only if the snippet :func:`emitter_xml` writes for it (its angles
    as written: 6 significant digits, more where needed) passes :func:`profiles.check_parameters` and every
    figure is finite; the others are listed under ``failed`` with the reason.

    Parameter ``table`` (:class:`photometry.Photometry` or a path): it needs at
    least 3 vertical angles, starting at 0 with a positive axis intensity
    (else :class:`measured.MeasuredError` naming the file).
    Parameter ``names``: the profiles to fit (default: all of :data:`FAST_PROFILES`).
    Parameter ``grid``, ``iterations`` (int): of each :func:`fit_table` (its grid search, its
    Adam refinement); smaller is quicker and coarser.

    Returns → ``{"measured": {"beam_angle", "field_angle"}, "fits": {name:
    {"beam_angle", "field_angle", "tau", "rms"}}, "failed": {name: reason},
    "best": name or None}``: the ``quadspot ies --json`` document.  Full angles
    in degrees; ``tau`` is the cosine of half the outer cone, where ``D``
    reaches 0 (the paper's ``tau`` for ``soft``, ``hard`` and ``dual``; 0 for
    ``warn``); ``rms`` is the fitted figure; ``best`` has the lowest, None when
    no profile fits.  Every number is finite or None (valid JSON).
    """
    if not isinstance(table, photometry.Photometry):
        table = photometry.read(table)
    theta, relative = measured.relative_profile(table)
    if theta.size < 3:
        raise measured.MeasuredError(
            f"{table.path}: {theta.size} vertical angle(s) ({', '.join(f'{t:g}' for t in theta)} "
            f"degrees); fitting a profile needs at least 3")
    angles = measured.measured_angles(table)
    fits, failed = {}, {}
    for name in names:
        try:
            fits[name] = _fit_entry(name, theta, relative, grid, iterations)
        except (profiles.ProfileError, ValueError, ArithmeticError) as error:
            failed[name] = str(error)
    best = min(fits, key=lambda name: fits[name]['rms']) if fits else None
    return {'measured': {'beam_angle': angles['beam_angle'], 'field_angle': angles['field_angle']},
            'fits': fits, 'failed': failed, 'best': best}


def _fit_entry(name, theta, relative, grid, iterations):
    """One profile's entry of :func:`fit_profiles`; ProfileError when its snippet would not load."""
    result = fit_table(theta, relative, name, grid=grid, iterations=iterations)
    fitted = profiles.make_profile(name, **result.values)
    entry = {'beam_angle': float(fitted.beam_angle()), 'field_angle': float(fitted.field_angle()),
             'tau': float(1 - fitted.u_end), 'rms': float(result.info['rms'])}
    # The defining angles as fitted (and validated), not as derived back from the profile: a
    # fit on a limit (smoothstep's field = 1.27 beam) derived back may cross it by a rounding.
    entry.update({n: float(v) for n, v in result.values.items() if n in entry})
    bad = [key for key, value in entry.items() if not math.isfinite(value)]
    if bad:
        raise profiles.ProfileError(f"profile '{name}': the fit gives {', '.join(bad)} = "
                                    f"{', '.join(str(entry[k]) for k in bad)}")
    # The snippet's values, as emitter_xml writes them, must load.
    written = snippet_angles(name, entry)
    profiles.check_parameters(name, **written)
    profiles.make_profile(name, **written).flux()  # evaluable (no division by zero)
    return entry


def snippet_angles(profile, fit):
    """The defining angles of a fit as :func:`emitter_xml` writes them, as floats.

    Parameter ``profile`` (str), ``fit`` (dict): as for :func:`emitter_xml`.
    Returns → ``{name: float}``: what a scene loading the snippet gets (float32, as the emitter stores it).
    """
    return {n: float(np.float32(text)) for n, text in _snippet_texts(profile, fit).items()}


def _snippet_texts(profile, fit):
    """The defining angles as text: 6 significant digits, or more where 6 would round a fit
    on a profile's limit (smoothstep's field angle at most 1.27 times its beam angle) across it."""
    names = profiles.profile_class(profile).defining_angles()
    for digits in (6, 8, 10, 12, 17):
        texts = {n: f'{fit[n]:.{digits}g}' for n in names}
        try:  # as the emitter checks them: in the float32 it stores them in
            profiles.check_parameters(profile, **{n: float(np.float32(t)) for n, t in texts.items()})
            return texts
        except profiles.ProfileError:
            continue
    return {n: f'{fit[n]:.6g}' for n in names}  # invalid at every precision: fit_profiles drops it


def emitter_xml(profile, fit, intensity=None, emitter_id=None):
    """A ready ``<emitter type="quadspot">`` snippet for a fit of :func:`fit_profiles`.

    Parameter ``profile`` (str): the fitted profile's name.
    Parameter ``fit`` (dict): its entry of ``fit_profiles(...)["fits"]``.
    Parameter ``intensity`` (float): optional radiant intensity on the axis (W/sr).

    The profile is written by its defining angles (the fitted values, full degrees), with 6
    significant digits or as many more as it takes for the snippet to load.
    """
    attributes = f' id="{emitter_id}"' if emitter_id else ''
    lines = [f'<emitter type="quadspot"{attributes}>', f'    <string name="profile" value="{profile}"/>']
    lines += [f'    <float name="{n}" value="{text}"/>' for n, text in _snippet_texts(profile, fit).items()]
    if intensity is not None:
        lines.append(f'    <rgb name="intensity" value="{float(intensity):.6g}"/>')
    lines.append('</emitter>')
    return '\n'.join(lines)
