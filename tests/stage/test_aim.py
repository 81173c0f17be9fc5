"""Aiming fixtures at their focus points by pan and tilt (the stage plot's pan/tilt solver).

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
"""

import math
import xml.etree.ElementTree as ElementTree

import numpy as np

import stage_files as sf
from mi_quadspot.stage import mvr
from support_stage import FOCUS, own_plot, real


def test_fixed_spot_is_turned_and_moving_head_panned_and_tilted_onto_the_focus(tmp_path):
    """Reference: the focus at (3, 4, 0) m written into the file; the mover's ranges (pan +-270, tilt +-135)."""
    children = (sf.fixture_xml('Spot A', 'A0000000-0000-0000-0000-000000000001', 'Fixed Spot',
                               matrix='{1,0,0}{0,1,0}{0,0,1}{1000,0,6000}', focus=FOCUS)
                + sf.fixture_xml('Mover B', 'B0000000-0000-0000-0000-000000000001', 'Mover.gdtf',
                                 focus=FOCUS))
    _, plot = own_plot(tmp_path, children)
    by_name = {b.fixture: b for b in plot.beams}
    assert by_name['Spot A'].aim == 'unit turned' and by_name['Mover B'].aim == 'pan/tilt'
    for b in plot.beams:
        to_focus = np.array([3.0, 4.0, 0.0]) - b.position_m
        assert np.dot(b.direction, to_focus / np.linalg.norm(to_focus)) > math.cos(math.radians(0.05)), b
        assert not b.warnings, b.warnings
    mover = by_name['Mover B']
    assert -270 <= mover.pan <= 270 and -135 <= mover.tilt <= 135 and abs(mover.tilt) > 10, mover
    # The beam origin swings with the head about the tilt axis: 0.1 m from the Head's origin, which
    # hangs 0.2 + 0.3 m below the fixture at 6 m on the pan axis.
    assert abs(np.linalg.norm(np.array(mover.position_m) - [0, 0, 5.5]) - 0.1) < 1e-9, mover.position_m


def test_focus_out_of_the_tilt_range_is_a_warning_with_the_miss(tmp_path):
    """Reference: a tilt range of +-10 degrees cannot reach a point 39 degrees off the axis."""
    gdtfs = {'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf(tilt=(-10, 10)))}
    children = (sf.fixture_xml('Mover', 'B0000000-0000-0000-0000-000000000001', 'Mover', focus=FOCUS)
                + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)))
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'reach.mvr', children, gdtfs))
    (b,) = plot.beams
    assert abs(b.tilt) <= 10 and any('out of reach' in w for w in b.warnings), (b.tilt, b.warnings)


def test_robe_ispiiderx_in_a_plot_is_20_lights_panned_and_tilted_onto_the_focus(tmp_path):
    """Reference: the iSpiiderX GDTF (20 beams through GeometryReferences, Pan +-270 on the Yoke,
    Tilt +-110 on the Head) hung at 6 m and focused on (3, 4, 0) m, written into the plot here."""
    description = real('robe_ispiiderx_description.xml').read_text(encoding='utf-8')
    mode = ElementTree.fromstring(description.encode('utf-8')).find('.//DMXMode').get('Name')
    children = (sf.fixture_xml('Spiider', 'A0000000-0000-0000-0000-000000000003', 'Robe',
                               mode=mode, focus=FOCUS)
                + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)))
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'robe.mvr', children,
                                     {'Robe.gdtf': sf.gdtf_bytes(description)}))
    assert len(plot.beams) == 20 and len({b.beam for b in plot.beams}) == 20, [b.beam for b in plot.beams]
    for b in plot.beams:
        to_focus = np.array([3.0, 4.0, 0.0]) - b.position_m
        angle = math.degrees(math.acos(np.dot(b.direction, to_focus / np.linalg.norm(to_focus))))
        assert b.aim == 'pan/tilt' and angle < 2.0, (b.beam, angle)
        assert -270 <= b.pan <= 270 and -110 <= b.tilt <= 110 and b.flux_lm == 579 and b.cct_K == 8000
