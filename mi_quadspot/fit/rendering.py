"""Fitting emitter parameters of a scene to a target image by differentiable rendering (:func:`fit_scene`).

The variables of each parameter are those of the table in :mod:`mi_quadspot.fit`;
a parameter of one ``quadspot`` is a :class:`_Parameter`, a per-fixture array of
a ``quadrig`` a :class:`_FixtureArrayParameter` (:func:`_make_parameter` tells
them apart).  Losses by name are :data:`LOSSES`; targets are read by
:func:`read_target`.
"""

import math
import time
import warnings

import numpy as np

from .. import profiles
from .optimise import ANGLE_UNIT, FitResult, minimize

__all__ = ['fit_scene', 'read_target', 'fittable_parameters', 'LOSSES', 'ANGLE_NAMES', 'ROTATION_UNIT',
           'MAX_CLIPPED_SHARE']

ROTATION_UNIT = 10.0  # degrees per unit of a rotation variable
#: The parameters fitted as angles (in units of ANGLE_UNIT); ``exponent`` is fitted as a logarithm.
ANGLE_NAMES = tuple(name for name in profiles.ANGLE_PARAMETERS if name.endswith('_angle'))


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
            from ..scene import one_line_error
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
    from ..emitters import is_rig
    key = name.rsplit('.', 1)[0] if name.endswith(('.to_world.rotation', '.to_world.translation')) else name
    emitter_id = key.partition('.')[0]
    rig = next((e for e in scene.emitters() if e.id() == emitter_id and is_rig(e)), None)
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
