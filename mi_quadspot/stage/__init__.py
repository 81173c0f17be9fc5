"""Stage plots: MVR scenes with their GDTF fixtures rendered with quadspot (issue 12).

:func:`read_mvr` reads a plot (:mod:`.mvr`, :mod:`.gdtf`, :mod:`.geometry`;
the lighting rules in :mod:`.light`), :func:`fixture_dicts` gives its lights in
the rig's constructor format, :func:`scene_dict` / :func:`load_stage` /
:func:`write_xml` build the Mitsuba scene (:mod:`.scene`); ``quadspot mvr`` is
:mod:`mi_quadspot.cli.mvr`.
"""

from .mvr import MVRError, read_mvr
from .plot import Skipped, StageBeam, StagePlot
from .scene import fixture_dicts, load_stage, scene_dict, write_xml

__all__ = ['read_mvr', 'MVRError', 'StagePlot', 'StageBeam', 'Skipped', 'fixture_dicts', 'scene_dict',
           'load_stage', 'write_xml']
