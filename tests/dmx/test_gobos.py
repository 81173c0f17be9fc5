"""The gobo wheels' slot images (mi_quadspot.dmx.gobos) against the GDTF definition of a gobo PNG.

References: DIN SPEC 15800 (GDTF 1.2) on wheel slot images -- a fully transparent background is the
gobo holder, black is metal, white passes the light, colours are sRGB -- and the sRGB decoding curve
of IEC 61966-2-1, written here; images written by Pillow.
"""

import io

import numpy as np
import pytest

mi = pytest.importorskip('mitsuba')


def png(pixels):
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(np.asarray(pixels, dtype=np.uint8)).save(buffer, format='PNG')
    return buffer.getvalue()


def srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64) / 255
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def test_transparent_is_the_holder_black_metal_white_open_colour_glass(variant_llvm):
    """An RGBA image: a transparent white background gives 0 (the holder), opaque white 1, opaque black 0,
    an opaque sRGB colour its linear value (IEC 61966-2-1), a half-transparent white half; a 16 x 8 image
    is centred in a 16 x 16 square of metal."""
    from mi_quadspot.dmx.gobos import slot_image
    rgba = np.zeros((8, 16, 4), np.uint8)
    rgba[..., :3] = 255                       # white everywhere, transparent: the holder
    rgba[:, 0:4, 3] = 255                     # opaque white: open
    rgba[:, 4:8] = (0, 0, 0, 255)             # opaque black: metal
    rgba[:, 8:12] = (200, 100, 30, 255)       # opaque colour: glass
    rgba[:, 12:16] = (255, 255, 255, 128)     # half transparent white
    image = slot_image(png(rgba))
    assert image.shape == (16, 16, 3)
    assert np.all(image[:4] == 0) and np.all(image[12:] == 0)  # the square's metal above and below
    band = image[4:12]
    assert np.allclose(band[:, 0:4], 1, atol=1e-6) and np.allclose(band[:, 4:8], 0, atol=1e-6)
    assert np.allclose(band[:, 8:12], srgb_to_linear([200, 100, 30]), atol=1e-3)
    assert np.allclose(band[:, 12:16], 128 / 255, atol=2e-3)


def test_images_of_other_sizes_are_resampled_into_one_atlas(variant_llvm):
    """Two slot images, 32 x 32 and 64 x 64 grey (both half open by area): ``gobo_wheel`` stacks them as
    tiles of one side (64) in the program's order, each keeping its open share within 2%; a missing image is
    an open tile and a warning naming it."""
    from types import SimpleNamespace
    from mi_quadspot.dmx.gobos import gobo_wheel
    y, x = np.mgrid[0:32, 0:32]
    small = np.where(x < 16, 255, 0)
    y, x = np.mgrid[0:64, 0:64]
    large = np.where(y < 32, 255, 0)
    media = {'small': png(small), 'large': png(large)}
    gdtf = SimpleNamespace(spec='Test@Gobos.gdtf', media=lambda name: media.get(name))
    program = SimpleNamespace(gobos=['small', 'large', 'gone'], gobo_types=[gdtf] * 3)
    (texture, tiles), warnings = gobo_wheel(program)
    atlas = np.array(texture['bitmap'], dtype=np.float64)
    assert tiles == 3 and atlas.shape == (3 * 64, 64, 3)
    small_tile, large_tile, gone = atlas[:64], atlas[64:128], atlas[128:]
    assert abs(small_tile.mean() - 0.5) < 0.01 and abs(large_tile.mean() - 0.5) < 0.01
    assert small_tile[:, :28].min() > 0.99 and small_tile[:, 36:].max() < 0.01  # left half open
    assert np.all(large_tile[:32] == 1) and np.all(large_tile[32:] == 0)
    assert np.all(gone == 1) and len(warnings) == 1 and "'gone'" in warnings[0] and 'open' in warnings[0]
