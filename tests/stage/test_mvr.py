"""The MVR reader (mi_quadspot.stage.mvr): composed matrices, fixtures that cannot be read.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
"""

import numpy as np

import stage_files as sf
from support_stage import own_plot


def test_bad_fixtures_are_listed_and_the_rest_still_loads(tmp_path):
    """Reference: the faults written into the file, one per fixture; one good fixture beside them."""
    children = (sf.fixture_xml('Good', 'A0000000-0000-0000-0000-000000000001', 'Fixed Spot')
                + sf.fixture_xml('Dangling', 'C0000000-0000-0000-0000-000000000001', 'Mover',
                                 focus='DEADBEEF-0000-0000-0000-000000000001')
                + sf.fixture_xml('Malformed', 'D0000000-0000-0000-0000-000000000001', 'Mover',
                                 matrix='{1,0,0}{0,1}{oops}')
                + sf.fixture_xml('Missing', 'E0000000-0000-0000-0000-000000000001', 'Nowhere')
                + sf.fixture_xml('Mode', 'F1000000-0000-0000-0000-000000000001', 'Mover', mode='Nope')
                + sf.fixture_xml('Broken', 'E1000000-0000-0000-0000-000000000001', 'Broken'))
    _, plot = own_plot(tmp_path, children, extra={'Broken.gdtf': b'not a zip archive'})
    beams = {b.fixture: b for b in plot.beams}
    skipped = {s.fixture: s.reason for s in plot.skipped}
    assert set(beams) == {'Good', 'Dangling', 'Mode'} and set(skipped) == {'Malformed', 'Missing', 'Broken'}
    assert 'malformed Matrix' in skipped['Malformed'] and 'not in the archive' in skipped['Missing']
    assert 'cannot read the GDTF' in skipped['Broken'], skipped['Broken']
    assert beams['Dangling'].aim == 'as placed' and 'DEADBEEF' in beams['Dangling'].warnings[0]
    assert "GDTFMode 'Nope'" in beams['Mode'].warnings[0]
    assert np.allclose(beams['Good'].position_m, [0, 0, 5.9]) and not beams['Good'].warnings


def test_fixtures_inside_groups_and_trusses_are_placed_by_the_composed_matrices(tmp_path):
    """Reference: MVR places a child relative to its parent: group at x = 1 m turned 90 degrees about
    Z, a truss in it 2 m along the group's x, a fixture on the truss 3 m up; the Beam 0.1 m below."""
    fixture = sf.fixture_xml('Nested', 'A0000000-0000-0000-0000-000000000002', 'Fixed Spot',
                             matrix='{1,0,0}{0,1,0}{0,0,1}{0,0,3000}')
    children = ('<GroupObject name="Group" uuid="60000000-0000-0000-0000-000000000001">'
                '<Matrix>{0,1,0}{-1,0,0}{0,0,1}{1000,0,0}</Matrix><ChildList>'
                '<Truss name="Truss" uuid="70000000-0000-0000-0000-000000000001">'
                '<Matrix>{1,0,0}{0,1,0}{0,0,1}{2000,0,0}</Matrix>'
                f'<ChildList>{fixture}</ChildList></Truss></ChildList></GroupObject>')
    _, plot = own_plot(tmp_path, children)
    (b,) = plot.beams
    assert np.allclose(b.position_m, [1.0, 2.0, 2.9], atol=1e-12), b.position_m
