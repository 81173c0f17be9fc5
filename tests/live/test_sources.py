"""The DMX sources of ``quadspot live`` (mi_quadspot.live.sources): live sACN and a replayed show.

References: the sACN packets of the ``sacn`` package sent over 127.0.0.1 (the
last one sent is the state the inbox must hold after a flood); a recording
made here with :class:`mi_quadspot.dmx.inputs.Recording` (its states must reach
the inbox in order, at their times, and again when looped).
"""

import socket
import time

import dmx_files

from mi_quadspot.dmx.inputs import Recording
from mi_quadspot.live.progressive import Inbox


def test01_a_flood_of_sacn_coalesces_to_the_last_state():
    """3000 sACN packets sent as fast as the loopback takes them into a NetworkSource, then, 0.2 s later,
    the console's next frame: the inbox holds that last frame's values (what the kernel's socket buffer
    could not hold is lost there, never queued by us), every packet read is counted accepted or dropped,
    and one take returns the state."""
    from mi_quadspot.live.sources import NetworkSource
    inbox = Inbox()
    source = NetworkSource('sacn', [1], inbox, port=0).start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            for k in range(3000):
                out.sendto(dmx_files.sacn_bytes(1, [k % 256, k // 256], sequence=k % 256),
                           ('127.0.0.1', source.port))
            time.sleep(0.2)
            out.sendto(dmx_files.sacn_bytes(1, [7, 77, 177], sequence=(3000 + 20) % 256), ('127.0.0.1', source.port))
        last = bytes([7, 77, 177]) + bytes(509)
        deadline = time.monotonic() + 5.0
        while inbox.state().get(1) != last and time.monotonic() < deadline:
            time.sleep(0.02)
        assert inbox.state().get(1) == last
        counts = source.counts()
        assert counts['received'] <= 3001 and counts['accepted'] + source.dropped() == counts['received']
        assert inbox.take()[0][1] == last and inbox.take() is None
    finally:
        source.close()


def test02_a_replayed_show_reaches_the_inbox_in_time_and_loops():
    """A recording of universe 1 at 0, 0.15 and 0.3 s (channel 1 = 10, 20, 30): played once, the inbox
    holds 10 at once, 30 after the show and changed three times, not before 0.3 s; looped, 10 comes
    back after the end."""
    from mi_quadspot.live.sources import ReplaySource
    show = Recording('show.dmx')
    for t, value in ((0.0, 10), (0.15, 20), (0.3, 30)):
        show.add(t, 1, [value])
    inbox = Inbox()
    started = time.monotonic()
    source = ReplaySource(show, inbox).start()
    try:
        assert inbox.state()[1][0] == 10
        while inbox.state()[1][0] != 30 and time.monotonic() - started < 5:
            time.sleep(0.005)
        assert 0.29 <= time.monotonic() - started < 5 and inbox.changes == 3
    finally:
        source.close()
    inbox = Inbox()
    source = ReplaySource(show, inbox, loop=True).start()
    try:
        seen, deadline = [], time.monotonic() + 5
        while len(seen) < 5 and time.monotonic() < deadline:
            value = inbox.state()[1][0]
            if not seen or seen[-1] != value:
                seen.append(value)
            time.sleep(0.005)
        assert seen[:5] == [10, 20, 30, 10, 20], seen
    finally:
        source.close()


def test03_artnet_port_address_3_is_universe_4():
    """StupidArtnet's sender on Port-Address 3 over 127.0.0.1: the inbox holds universe 4 (Port-Address + 1,
    as MVR counts) with its values, and the source names Art-Net and the universes."""
    from stupidArtnet import StupidArtnet

    from mi_quadspot.live.sources import NetworkSource
    inbox = Inbox()
    source = NetworkSource('artnet', [4], inbox, port=0).start()
    sender = StupidArtnet('127.0.0.1', 3, 512, port=source.port)
    try:
        sender.set([42] * 512)
        sender.show()
        deadline = time.monotonic() + 5.0
        while 4 not in inbox.state() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert inbox.state()[4] == bytes([42] * 512)
        assert source.describe() == f'Art-Net Port-Addresses 3 (universes 4) on 127.0.0.1:{source.port}'
    finally:
        sender.close()
        source.close()
