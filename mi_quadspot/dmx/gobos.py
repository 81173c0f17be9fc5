"""The gobo wheels' slot images, read from the plot's GDTF archives into the rig's gobo atlas.

A GDTF wheel slot names its image by ``MediaFileName``: a PNG in the archive's
``wheels/`` folder (DIN SPEC 15800, recommended 256 x 256, at most 1024 x 1024).
The specification defines the pixels: a fully transparent background is the gobo
holder, and inside the opaque image region black is metal, white passes the light
and a colour is the glass's RGB (sRGB unless an ICC profile says otherwise).
Mitsuba's own ``Bitmap`` reads it (PNG decoding and the sRGB curve; an embedded
ICC profile is not applied), so the transmittance the beam projects is the
image's linear value times its alpha. A non-square image is centred in a square
of metal; every image is
resampled to one side (the largest among them, at most :data:`ATLAS_SIDE`) and
stacked into the atlas that :class:`mi_quadspot.emitters.wheel.GoboWheel` reads:
tile ``k`` is :attr:`~.light.BeamProgram.gobos` entry ``k``. A slot image that
is missing or unreadable is projected open, with a warning.
"""

import numpy as np

__all__ = ['slot_image', 'gobo_wheel', 'ATLAS_SIDE']

#: The largest side (pixels) of a slot image in the atlas: GDTF's recommended gobo resolution.
ATLAS_SIDE = 256


def _square(data):
    """The transmittance of an image (bytes Mitsuba reads: PNG) centred in a square of metal:
    ``(n, n, 3)`` float32, ``n`` its larger side. Raises RuntimeError for data Mitsuba cannot read."""
    import mitsuba as mi
    stream = mi.MemoryStream()
    stream.write(data)
    stream.seek(0)
    bitmap = mi.Bitmap(stream).convert(mi.Bitmap.PixelFormat.RGBA, mi.Struct.Type.Float32, srgb_gamma=False)
    rgba = np.array(bitmap, dtype=np.float32)
    h, w = rgba.shape[:2]
    n = max(h, w)
    square = np.zeros((n, n, 3), np.float32)
    top, left = (n - h) // 2, (n - w) // 2
    square[top:top + h, left:left + w] = rgba[..., :3] * rgba[..., 3:4]
    return square


def _resampled(square, side):
    import mitsuba as mi
    if side != square.shape[0]:
        square = np.array(mi.Bitmap(square).resample([side, side], clamp=(0.0, 1.0)), dtype=np.float32)
    return np.clip(square, 0.0, 1.0)


def slot_image(data, side=None):
    """The transmittance of one slot image (bytes of a PNG): ``(side, side, 3)`` float32 in [0, 1].

    ``side``: the square's side in pixels (None: the image's larger side, at most
    :data:`ATLAS_SIDE`). Raises RuntimeError (Mitsuba's) for data it cannot read.
    """
    square = _square(data)
    return _resampled(square, min(square.shape[0], ATLAS_SIDE) if side is None else int(side))


def gobo_wheel(program):
    """The gobo atlas of a :class:`~.light.BeamProgram`'s slot images, for
    :func:`mi_quadspot.emitters.quadrig.rig_dict`'s ``gobo_wheel``.

    Returns → ``(wheel, warnings)``: ``wheel`` is ``(texture dict, tiles)`` (None when no
    fixture of the patch has a gobo image), ``warnings`` a list of str (slot images projected open).
    """
    from ..emitters.wheel import atlas_texture
    if not program.gobos:
        return None, []
    squares, warnings = [], []
    for name, gdtf_type in zip(program.gobos, program.gobo_types):
        where = getattr(gdtf_type, 'spec', None) or 'its GDTF'
        data = gdtf_type.media(name) if gdtf_type is not None else None
        square = None
        if data is None:
            warnings.append(f"gobo {name!r}: no image wheels/{name}.png in {where}: projected open")
        else:
            try:
                square = _square(data)
            except RuntimeError as error:
                warnings.append(f"gobo {name!r} of {where}: unreadable image "
                                f"({str(error).strip().splitlines()[-1][:120]}): projected open")
        squares.append(square)
    side = min(max([s.shape[0] for s in squares if s is not None], default=1), ATLAS_SIDE)
    images = [np.ones((side, side, 3), np.float32) if s is None else _resampled(s, side) for s in squares]
    return atlas_texture(images), warnings
