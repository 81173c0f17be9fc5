"""mi_quadspot.scene: rendering in passes.

Reference: Dr.Jit's 2^32-lane limit of one kernel launch.
"""

import pytest

from mi_quadspot.scene import render_passes
from support_cli import SCENES


def test_render_passes_checks_the_wavefront(variant_llvm):
    """Reference: a pass's wavefront is pixels x samples per pixel of the pass; 64 x 64 pixels
    at 2^20 + 1 samples in one pass exceed 2^32 lanes and are refused before rendering."""
    import mitsuba as mi
    from mi_quadspot.scene import SceneError, load_scene
    scene = load_scene(SCENES / 'plane.xml', 'llvm_ad_rgb')
    with pytest.raises(SceneError, match='2\\^32'):
        render_passes(scene, 2**20 + 1, 1)
