"""mi_quadspot.scene: rendering in passes.

References: Dr.Jit's 2^32-lane limit of one kernel launch; Mitsuba's sampler plugins' own counts.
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


@pytest.mark.parametrize('sampler', ['independent', 'multijitter'])
@pytest.mark.parametrize('integrator', ['path', 'prb'])
def test_render_passes_counts_the_samples_the_sampler_rendered(variant_llvm, sampler, integrator):
    """Reference: Mitsuba's own sampler plugins. 100 spp in 16 passes are passes of 7 and 6
    samples; ``independent`` renders them as asked, ``multijitter`` (the hazy stage plots'
    sampler) raises a count to its grid of strata, and the count done is what it rendered,
    with a C++ integrator (``path``) and a Python one (``prb``, which renders with a fork of
    the sensor's sampler)."""
    import mitsuba as mi
    import numpy as np
    scene = mi.load_dict({'type': 'scene', 'integrator': {'type': integrator},
                          'light': {'type': 'constant'},
                          'sensor': {'type': 'perspective', 'sampler': {'type': sampler, 'sample_count': 4},
                                     'film': {'type': 'hdrfilm', 'width': 8, 'height': 6}}})
    expected = sum(mi.load_dict({'type': sampler, 'sample_count': c}).sample_count() for c in [7] * 4 + [6] * 12)
    image, done, interrupted = render_passes(scene, 100, 16)
    assert done == expected and not interrupted, (done, expected)
    assert expected == (100 if sampler == 'independent' else 104)
    # A constant environment of radiance 1 seen by every pixel: the passes' weighted mean is 1.
    assert np.all(np.abs(image - 1.0) < 1e-5), image
    # Unasked, a stratified sampler's passes hold 16 samples (its strata are one pass's samples).
    from mi_quadspot.scene import default_passes
    assert [default_passes(scene, n) for n in (8, 64, 512)] == ([8, 16, 16] if sampler == 'independent'
                                                                else [1, 4, 32])
