"""Gobo patterns (mi_quadspot.gobo) and the scene asset they make.

Reference: the texture file written by the script, read back by Mitsuba.
"""

import numpy as np

from support_scenes import SCENES


def test_gobo_asset_is_made_by_the_script(variant_llvm, tmp_path):
    """``scenes/textures/gobo_star.png`` is what ``mi_quadspot.gobo`` writes, to the pixel.

    Reference: the script run again into a temporary file.
    """
    import mitsuba as mi
    from mi_quadspot import gobo
    fresh = gobo.write_png(gobo.star(), tmp_path / 'gobo.png')
    committed = np.array(mi.Bitmap(str(SCENES / 'textures' / 'gobo_star.png')))
    assert np.array_equal(np.array(mi.Bitmap(str(fresh))), committed)
    assert 0.1 < gobo.star().mean() < 0.5, gobo.star().mean()
