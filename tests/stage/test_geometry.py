"""Meshes of the plot (mi_quadspot.stage.geometry): fixture models and GDTF trusses.

References: the real files in ../shared/stage (their README and XML, read here with the
standard library, independently of pymvr/pygdtf); small MVR/GDTF files for the cases the real
files lack, written by tests/stage_files.py.
"""

import numpy as np

import stage_files as sf
from mi_quadspot.stage import mvr


def test_ray_to_a_fixtures_own_model_hits_a_unit_box_at_its_faces():
    """Reference: a unit cube centred on the origin: from its centre down 0.5 m, from 2 m above 1.5 m."""
    from mi_quadspot.stage import geometry
    box = geometry.box((1.0, 1.0, 1.0))
    assert abs(geometry.first_hit(box, [0, 0, 0], [0, 0, -1]) - 0.5) < 1e-12
    assert abs(geometry.first_hit(box, [0.2, -0.1, 2], [0, 0, -1]) - 1.5) < 1e-12
    assert geometry.first_hit(box, [0, 0, 2], [0, 0, 1]) is None
    assert geometry.first_hit(box, [0, 0, 2], [0, 0, -1], t_max=1.0) is None


def test_truss_described_by_a_gdtf_gets_its_gdtf_model(tmp_path):
    """Reference: a truss whose GDTF has a 2 x 0.3 x 0.3 m Cube model, placed 4 m up in the plot."""
    description = sf.gdtf_description(
        'Truss', '<Geometry Name="Base" Model="Cube" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}"/>')
    description = description.replace('<Models/>', '<Models><Model Name="Cube" File="" Length="2" '
                                                   'Width="0.3" Height="0.3" PrimitiveType="Cube"/></Models>')
    children = ('<Truss name="Truss" uuid="70000000-0000-0000-0000-000000000002">'
                '<Matrix>{1,0,0}{0,1,0}{0,0,1}{0,0,4000}</Matrix><GDTFSpec>Truss.gdtf</GDTFSpec>'
                '<GDTFMode>Default</GDTFMode></Truss>')
    plot = mvr.read_mvr(sf.write_mvr(tmp_path / 'truss.mvr', children,
                                     {'Truss.gdtf': sf.gdtf_bytes(description)}))
    (truss,) = [o for o in plot.objects if o.kind == 'Truss']
    assert np.allclose(truss.mesh.bounds, [[-1, -0.15, 3.85], [1, 0.15, 4.15]]), truss.mesh.bounds
