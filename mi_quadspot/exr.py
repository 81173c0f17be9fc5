"""Image files: float EXR with string metadata (OpenEXR package), sRGB PNG previews and side-by-side strips."""

from pathlib import Path

import numpy as np

__all__ = ['write_exr', 'read_exr', 'write_png_preview', 'write_side_by_side', 'srgb_encode', 'lit_fraction']

#: Prefix of the header attributes this package writes.
PREFIX = 'quadspot:'


def _as_image(image):
    """A float32 ``(height, width, channels)`` array from a Mitsuba tensor, bitmap or array."""
    array = np.array(image, dtype=np.float32)
    if array.ndim == 2:
        array = array[..., None]
    if array.ndim != 3:
        raise ValueError(f'expected an image of shape (height, width, channels), got {array.shape}')
    return array


def lit_fraction(image):
    """The fraction of pixels of ``image`` with a channel above zero (NaN counts as unlit)."""
    array = _as_image(image)
    return float(np.mean(np.max(np.nan_to_num(array, nan=0.0), axis=-1) > 0)) if array.size else 0.0


def write_exr(path, image, metadata=None):
    """Write ``image`` as a ZIP-compressed float32 EXR with ``metadata`` as string header attributes.

    Parameter ``image``: ``(height, width, 3)`` RGB (or 1 channel: ``Y``; 4: ``RGBA``).
    Parameter ``metadata`` (dict): keys get the prefix ``quadspot:``; values are
    written with ``str``.  Returns the path.
    """
    import OpenEXR
    array = _as_image(image)
    names = {1: 'Y', 3: 'RGB', 4: 'RGBA'}
    if array.shape[2] not in names:
        raise ValueError(f'cannot write {array.shape[2]} channels to EXR (1, 3 or 4 allowed)')
    channels = {names[array.shape[2]]: array[..., 0] if array.shape[2] == 1 else array}
    header = {'compression': OpenEXR.ZIP_COMPRESSION, 'type': OpenEXR.scanlineimage}
    for key, value in (metadata or {}).items():
        header[PREFIX + key] = str(value)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with OpenEXR.File(header, channels) as f:
        f.write(str(path))
    return path


def read_exr(path):
    """``(image, metadata)`` of an EXR: a float32 ``(height, width, channels)`` array and the ``quadspot:`` attributes."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        header = dict(f.header())  # copied: the live header empties when the file closes
        channels = f.channels()
        name = next(n for n in ('RGBA', 'RGB', 'Y') if n in channels)
        image = _as_image(channels[name].pixels)
    metadata = {k[len(PREFIX):]: v for k, v in header.items() if k.startswith(PREFIX)}
    return image, metadata


def srgb_encode(linear):
    """8-bit sRGB (IEC 61966-2-1 transfer curve) of linear values, clipped to [0, 1]."""
    x = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64)), 0.0, 1.0)
    encoded = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.round(encoded * 255).astype(np.uint8)


def write_png_preview(path, image):
    """Write the first three channels of a linear ``image`` as an 8-bit sRGB PNG (values above 1 clip)."""
    import mitsuba as mi
    array = _as_image(image)
    rgb = array[..., :3] if array.shape[2] >= 3 else np.repeat(array[..., :1], 3, axis=2)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    bitmap = mi.Bitmap(srgb_encode(rgb), pixel_format=mi.Bitmap.PixelFormat.RGB)
    bitmap.write(str(path))
    return path


def write_side_by_side(path, images):
    """Write images side by side as an 8-bit sRGB PNG, all at one exposure (the last one's 99.5th percentile = 1)."""
    arrays = [_as_image(im)[..., :3] for im in images]
    scale = float(np.percentile(arrays[-1], 99.5)) or 1.0
    gap = np.zeros((arrays[0].shape[0], 2, 3), dtype=np.float32)
    row = np.concatenate([piece for a in arrays for piece in (a / scale, gap)][:-1], axis=1)
    return write_png_preview(path, row)
