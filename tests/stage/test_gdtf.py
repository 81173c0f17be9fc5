"""GDTF fixture types (mi_quadspot.stage.gdtf): beams per DMX mode.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
Also pygdtf's own beam count.
"""

import numpy as np
import pytest

from mi_quadspot.stage import gdtf
from support_stage import real


def pygdtf_beam_count(fixture_type, mode):
    """The number of beams pygdtf itself counts for ``mode`` (``get_beam_geometries_for_mode``)."""
    import pygdtf.utils
    return len(pygdtf.utils.get_beam_geometries_for_mode(fixture_type.gdtf, mode) or [])


@pytest.mark.parametrize('name, count', [('robe_ispiiderx_description.xml', 20),
                                         ('robe_pixelpatt_description.xml', 7)])
def test_robe_descriptions_have_their_beam_count_in_every_mode(name, count):
    """Reference: the README (20 and 7 Beam geometries per mode) and pygdtf's get_beam_geometries_for_mode."""
    ft = gdtf.load_fixture_type(description=real(name))
    for mode in ft.modes:
        chains, _ = ft.walk(mode)
        assert len(chains) == count == pygdtf_beam_count(ft, mode), (mode, len(chains))
        origins = {tuple(np.round(c.transform()[:3, 3], 6)) for c in chains}
        if count == 20:  # 19 pixels and the flower: the flower shares the centre pixel's origin
            assert len(origins) >= 19, origins
