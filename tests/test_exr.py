"""mi_quadspot.exr: float EXR files with metadata, sRGB PNG previews.

References: the OpenEXR file read back by the OpenEXR package's own reader (not by
``read_exr``); the sRGB transfer curve of IEC 61966-2-1 written here; the PNG read back by
Pillow.
"""

import numpy as np
import pytest
from PIL import Image

from mi_quadspot import exr


def _srgb_iec(x):
    """IEC 61966-2-1: 12.92 x up to 0.0031308, else 1.055 x^(1/2.4) - 0.055; 8 bits, rounded."""
    x = min(max(x, 0.0), 1.0)
    v = 12.92 * x if x <= 0.0031308 else 1.055 * x ** (1 / 2.4) - 0.055
    return int(np.floor(v * 255 + 0.5))


@pytest.mark.parametrize('channels', [1, 3, 4])
def test_exr_round_trip_keeps_float32_values_and_metadata(tmp_path, channels):
    """What write_exr writes, OpenEXR's reader reads back bit for bit (float32, the channel names
    Y / RGB / RGBA), with every metadata value as a string under the ``quadspot:`` prefix."""
    import OpenEXR
    rng = np.random.default_rng(1)
    image = rng.random((5, 7, channels), dtype=np.float32) * np.float32(1e4)
    image[0, 0, 0] = np.float32(3.4e38)
    path = exr.write_exr(tmp_path / 'sub' / 'a.exr', image, {'spp': 16, 'scene': 'x.xml'})
    with OpenEXR.File(str(path)) as f:
        header = dict(f.header())
        name = {1: 'Y', 3: 'RGB', 4: 'RGBA'}[channels]
        pixels = np.array(f.channels()[name].pixels)
    assert pixels.dtype == np.float32
    assert np.array_equal(pixels.reshape(image.shape), image)
    assert header['quadspot:spp'] == '16' and header['quadspot:scene'] == 'x.xml'
    again, metadata = exr.read_exr(path)
    assert np.array_equal(again, image) and metadata == {'spp': '16', 'scene': 'x.xml'}


def test_exr_refuses_two_channels_and_a_non_image(tmp_path):
    """Only 1, 3 or 4 channels have EXR names here; the error says how many were given."""
    with pytest.raises(ValueError, match='2 channels'):
        exr.write_exr(tmp_path / 'b.exr', np.zeros((2, 2, 2), np.float32))
    with pytest.raises(ValueError, match='shape'):
        exr.write_exr(tmp_path / 'c.exr', np.zeros(5, np.float32))


def test_srgb_encode_is_the_iec_curve_and_maps_nan_to_black():
    """At the linear segment, its end, mid-grey and white the 8-bit codes are IEC 61966-2-1's;
    negative and NaN values are 0, values above 1 clip to 255."""
    values = [0.0, 0.001, 0.0031308, 0.01, 0.18, 0.5, 0.9, 1.0]
    codes = exr.srgb_encode(np.array(values))
    assert codes.tolist() == [_srgb_iec(v) for v in values]
    assert codes[5] == 188  # linear 0.5 is sRGB 187.5 -> 188, the familiar value
    assert exr.srgb_encode(np.array([-1.0, np.nan, 7.0, np.inf])).tolist() == [0, 0, 255, 255]


def test_png_preview_is_the_srgb_of_the_first_three_channels(variant_llvm, tmp_path):
    """The PNG's pixels, read by Pillow, are the IEC curve of the linear RGB values; alpha and
    extra channels are dropped, and a grey image becomes three equal channels."""
    image = np.zeros((2, 3, 4), np.float32)
    image[0, 0, :3] = [0.5, 0.18, 2.0]
    image[1, 2, :3] = [0.001, 1.0, 0.0]
    image[..., 3] = 0.25
    path = exr.write_png_preview(tmp_path / 'p.png', image)
    png = np.asarray(Image.open(path))
    assert png.shape == (2, 3, 3)
    assert png[0, 0].tolist() == [_srgb_iec(0.5), _srgb_iec(0.18), 255]
    assert png[1, 2].tolist() == [_srgb_iec(0.001), 255, 0]
    grey = np.asarray(Image.open(exr.write_png_preview(tmp_path / 'g.png', np.full((1, 2, 1), 0.18, np.float32))))
    assert grey.shape == (1, 2, 3) and (grey == _srgb_iec(0.18)).all()
