"""Lux on stage: illuminance grids (exact direct part, path-traced indirect part), their figures and heat maps.

- :mod:`.grid`: calculation planes, grids of points, :class:`LuxGrid` (figures, CSV, JSON);
- :mod:`.lights`: the point lights computed exactly, and the adapter onto the emitters;
- :mod:`.compute`: :func:`direct_lux`, :func:`indirect_lux`, :func:`lux_grid`;
- :mod:`.plot`: :func:`heat_map` (matplotlib).
"""

from .compute import EFFICACY, direct_lux, indirect_lux, lux_grid, scene_outline, scene_region
from .grid import LuxError, LuxGrid, Plane, grid_points, parse_plane, parse_region
from .lights import exact_lights, fixture_intensity

__all__ = ['EFFICACY', 'LuxError', 'LuxGrid', 'Plane', 'parse_plane', 'parse_region', 'grid_points',
           'direct_lux', 'indirect_lux', 'lux_grid', 'scene_region', 'scene_outline', 'exact_lights',
           'fixture_intensity', 'heat_map']


def heat_map(grid, output, **options):
    """Draw ``grid`` (:class:`LuxGrid`) as a heat map into ``output`` (PNG); see :func:`.plot.heat_map`."""
    from .plot import heat_map as draw
    return draw(grid, output, **options)
