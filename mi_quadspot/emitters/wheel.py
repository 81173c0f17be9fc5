"""A gobo wheel: the slot images of a rig (or a quadspot) in one texture, a slot and a rotation per fixture.

A moving light's gobo wheel holds several gobos; the console picks one per
fixture (``Gobo1``) and turns it (``Gobo1Pos``/``Gobo1PosRotate``). Every frame
can change both, so they are per-fixture parameter arrays (``gobo_slot``,
``gobo_rotation``) read by the kernels, not textures bound at load time: a new
slot or angle is a ``params.update()``, never a reload or a recompilation.

All the slot images of a rig (or a quadspot) are one ``atlas`` texture of ``tiles`` square
images stacked along ``v``: slot ``k`` is ``v`` in ``[k / tiles, (k + 1) / tiles)``
(row 0 of the stacked image at ``v = 0``, as Mitsuba's ``bitmap``). Within a
slot the image lies over the outer cone as a gobo texture does
(:func:`.fixture.gobo_uv`, Mitsuba's ``spot`` mapping), turned by the
fixture's rotation about the beam axis (counter-clockwise in the texture's
``uv`` plane for a positive angle). Slot ``-1`` is the open position.
"""

import drjit as dr
import mitsuba as mi
import numpy as np

from ..profiles import ProfileError

__all__ = ['GoboWheel', 'OPEN', 'WHEEL_KEYS', 'check_slots', 'atlas_texture']

#: The slot index of the wheel's open position (no gobo in the gate).
OPEN = -1
#: The per-fixture parameters of a gobo wheel: not differentiable (a slot is an index; the rotation
#: moves texels, whose derivative the bilinear lookup gives only piecewise).
WHEEL_KEYS = ('gobo_slot', 'gobo_rotation')


class GoboWheel:
    """The atlas texture of ``tiles`` slot images (see the module) and its lookup.

    Parameter ``texture`` (``mi.Texture``, usually a ``bitmap`` with ``raw``
    true: linear transmittance), ``tiles`` (int >= 1: the number of slots).
    """

    def __init__(self, texture, tiles, where='gobo_atlas'):
        if isinstance(tiles, bool) or not isinstance(tiles, int) or tiles < 1:
            raise ProfileError(f"{where}: gobo_tiles = {tiles!r}: must be a whole number of slot images, 1 or more")
        self.texture, self.tiles = texture, tiles
        # Half a texel of one slot's height, kept inside the slot: bilinear filtering never mixes
        # in the next slot's edge.
        resolution = texture.resolution() if hasattr(texture, 'resolution') else None
        height = int(resolution[1]) if resolution is not None else 0
        self.margin = 0.5 * tiles / height if height > 0 else 0.0

    def uv(self, uv, slot, rotation):
        """The atlas ``uv`` of gobo ``uv`` (Point2f over the outer cone) in ``slot`` (Int32 >= 0),
        the image turned by ``rotation`` degrees (Float): the point turned back, R(-rotation)."""
        c, s = dr.cos(dr.deg2rad(rotation)), dr.sin(dr.deg2rad(rotation))
        x, y = uv.x - 0.5, uv.y - 0.5
        u = dr.clip(0.5 + c * x + s * y, 0.0, 1.0)
        v = dr.clip(0.5 - s * x + c * y, self.margin, 1.0 - self.margin)
        return mi.Point2f(u, (mi.Float(dr.maximum(slot, 0)) + v) * (1.0 / self.tiles))

    def eval(self, uv, slot, rotation, time, active=True):
        """Transmittance (Spectrum) of ``slot`` at gobo ``uv``; 1 in the open position (slot < 0)."""
        gobo = mi.Bool(active) & (slot >= 0)
        si = dr.zeros(mi.SurfaceInteraction3f)
        si.time = time
        si.uv = self.uv(uv, slot, rotation)
        return dr.select(gobo, self.texture.eval(si, gobo), 1.0)


def check_slots(slot, rotation, tiles, names, wide=None, where='quadrig'):
    """Raise ProfileError naming the fixture for a slot outside ``-1 .. tiles - 1`` (whole numbers),
    a rotation that is not finite, or a gobo in a fixture whose outer cone is 180 degrees or wider.

    ``slot``, ``rotation``: NumPy arrays, one entry per fixture named ``names``; ``wide``: per
    fixture, whether its outer cone is 180 degrees or wider (None: not checked).
    """
    slot = np.asarray(slot, dtype=np.float64)
    bad = np.flatnonzero(~((slot == np.round(slot)) & (slot >= OPEN) & (slot < tiles)))
    if len(bad):
        i = bad[0]
        raise ProfileError(f"{where}: fixture '{names[i]}': gobo_slot = {slot[i]:g}: must be {OPEN} (open) or a "
                           f"slot of the gobo wheel's atlas, 0 to {tiles - 1}")
    rotation = np.asarray(rotation, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(rotation))
    if len(bad):
        i = bad[0]
        raise ProfileError(f"{where}: fixture '{names[i]}': gobo_rotation = {rotation[i]}: must be a finite "
                           f"angle in degrees")
    if wide is not None:
        bad = np.flatnonzero((slot >= 0) & np.asarray(wide))
        if len(bad):
            i = bad[0]
            raise ProfileError(f"{where}: fixture '{names[i]}': gobo_slot = {slot[i]:g}: a projected gobo needs "
                               f"an outer cone narrower than 180 degrees, and this fixture's is 180 degrees or "
                               f"wider (set cutoff_angle)")


def atlas_texture(images):
    """A ``bitmap`` texture dict for :func:`mitsuba.load_dict` of slot ``images`` (NumPy, each
    ``(S, S, 3)`` linear transmittance in [0, 1], all the same ``S``), stacked along ``v`` as
    :class:`GoboWheel` reads them: ``(texture dict, tiles)``."""
    images = [np.asarray(im, dtype=np.float32) for im in images]
    if not images:
        raise ValueError('atlas_texture: no slot images')
    shape = images[0].shape
    if len(shape) != 3 or shape[0] != shape[1] or shape[2] != 3 or any(im.shape != shape for im in images):
        raise ValueError(f'atlas_texture: slot images must all be (S, S, 3), not {[im.shape for im in images]}')
    atlas = np.ascontiguousarray(np.concatenate(images, axis=0))
    if not (np.all(np.isfinite(atlas)) and atlas.min() >= 0 and atlas.max() <= 1):
        raise ValueError('atlas_texture: transmittance must lie in [0, 1]')
    texture = {'type': 'bitmap', 'bitmap': mi.Bitmap(atlas), 'raw': True, 'filter_type': 'bilinear',
               'wrap_mode': 'clamp'}
    return texture, len(images)
