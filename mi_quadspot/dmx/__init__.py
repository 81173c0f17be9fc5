"""DMX512 in: the patch of an MVR plot, decoding of universes, the light of each beam, sACN/Art-Net input.

:func:`read_patch` (:mod:`.patch`) reads every fixture's addresses and GDTF
channels; :class:`Decoder` (:mod:`.decode`) turns universe buffers into DMX
and physical values per fixture, geometry and attribute; :func:`beam_values`
(:mod:`.light`) gives each beam's dimmer, colour, aim, zoom, gobo, shutter
and iris; :mod:`.inputs` reads snapshots and recordings, :mod:`.record`
receives sACN and Art-Net live or from a pcap capture.
"""

from .patch import Patch, FixturePatch, PatchError, read_patch

__all__ = ['read_patch', 'Patch', 'FixturePatch', 'PatchError']
