"""``quadspot live``: a progressive, physically based view of a plot in a browser, driven by DMX.

:mod:`.progressive` renders passes of a few samples per pixel and averages
them (:class:`Progressive`), restarting the mean whenever the DMX state in its
:class:`Inbox` changes (one ``params.update()`` through
:class:`mi_quadspot.dmx.render.DMXStage`); :mod:`.sources` feeds the inbox
from live sACN/Art-Net or a replayed show; :mod:`.server` serves the page
(``static/``), its WebSocket push and the HTTP interface (``/frame.png``,
``/frame.exr``, ``/state.json``, ``POST /dmx``) with aiohttp.
"""

from .progressive import Inbox, LiveFrame, Progressive, fixture_table
from .server import LiveServer
from .sources import NetworkSource, ReplaySource

__all__ = ['Inbox', 'LiveFrame', 'Progressive', 'fixture_table', 'LiveServer', 'NetworkSource', 'ReplaySource']
