"""sACN and Art-Net input (mi_quadspot.dmx.record): loopback packets, E1.31 arbitration, bad packets, captures.

References: packets made by the senders' own packages (``sacn``'s
``DataPacket.getBytes``, ``stupidartnet``'s ``StupidArtnet``), sent over
127.0.0.1 only; ANSI E1.31-2018 sections 6.2.3 (highest priority wins) and
6.7.2 (a sequence (new - last) in (-20, 0] as signed 8 bit is stale); pcap and
pcapng files written by dpkt's writers with Ethernet/IPv4/UDP frames built
here.
"""

import time

import dpkt
import numpy as np
import pytest
from dmx_files import CID_B, ethernet_udp, sacn_bytes

from mi_quadspot.dmx import record


def deliver(receiver, datagrams, port=None):
    """Send ``datagrams`` to the receiver over 127.0.0.1 and read them (bounded: 2 s at most)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        for d in datagrams:
            out.sendto(d, ('127.0.0.1', port or receiver.port))
    wanted = receiver.merger.counts['received'] + len(datagrams)
    deadline = time.monotonic() + 2.0
    while receiver.merger.counts['received'] < wanted and time.monotonic() < deadline:
        receiver.poll(0.05)
    assert receiver.merger.counts['received'] == wanted


def test01_sacn_loopback_priority_and_sequence():
    """A value arrives; a priority 150 source beats 100; a stale sequence (same, -1, -19, 5 -> 250 across the
    wrap) is dropped, -20 and +1 are taken; a terminated source stops counting."""
    with record.Receiver('sacn', {1, 2}, port=0) as rx:
        m = rx.merger
        deliver(rx, [sacn_bytes(1, [10, 11])])
        assert m.state[1][:3].tolist() == [10, 11, 0]
        deliver(rx, [sacn_bytes(1, [20], cid=CID_B, priority=150, sequence=1)])
        assert m.state[1][0] == 20
        deliver(rx, [sacn_bytes(1, [30], sequence=2)])                      # source A, priority 100
        assert m.state[1][0] == 20 and m.counts['low_priority'] == 1
        for seq in (1, 0):                                                    # B: same and one behind
            deliver(rx, [sacn_bytes(1, [40], cid=CID_B, priority=150, sequence=seq)])
        assert m.state[1][0] == 20 and m.counts['stale_sequence'] == 2
        deliver(rx, [sacn_bytes(1, [41], cid=CID_B, priority=150, sequence=238)])   # 1 - 19 (mod 256)
        assert m.counts['stale_sequence'] == 3
        deliver(rx, [sacn_bytes(1, [42], cid=CID_B, priority=150, sequence=237)])   # 1 - 20: new
        assert m.state[1][0] == 42
        deliver(rx, [sacn_bytes(1, [43], cid=CID_B, priority=150, sequence=250),     # +13
                     sacn_bytes(1, [44], cid=CID_B, priority=150, sequence=5)])      # across the wrap: +11
        assert m.state[1][0] == 44
        deliver(rx, [sacn_bytes(1, [45], cid=CID_B, priority=150, sequence=250)])    # 5 - 11: stale
        assert m.state[1][0] == 44 and m.counts['stale_sequence'] == 4
        deliver(rx, [sacn_bytes(1, [0], cid=CID_B, priority=150, sequence=6, terminated=True),
                     sacn_bytes(1, [50], sequence=3)])
        assert m.state[1][0] == 50 and m.counts['terminated'] == 1
        assert record.stale(5, 250) is False and record.stale(250, 5) is True


def test02_bad_packets_are_counted_never_raised():
    """Garbage, an Art-Net packet on the sACN port, a truncated packet, a bad root length, start code 0xDD,
    universe 9 (not wanted), an out-of-range universe 0: each counted under its reason."""
    good = sacn_bytes(2, [1, 2, 3])
    bad_length = bytearray(good)
    bad_length[16:18] = b'\x72\x00'          # root PDU length 512 for 622 bytes
    start_dd = bytearray(good)
    start_dd[125] = 0xDD
    zero_universe = bytearray(good)
    zero_universe[113:115] = b'\x00\x00'
    datagrams = [b'\x00garbage', b'Art-Net\x00' + bytes(20), good[:100], bytes(bad_length), bytes(start_dd),
                 sacn_bytes(9, [1]), bytes(zero_universe), b'', good]
    with record.Receiver('sacn', {1, 2}, port=0) as rx:
        deliver(rx, datagrams)
        c = rx.merger.counts
    assert (c['foreign'], c['truncated'], c['malformed'], c['start_code'], c['unwanted_universe']) == \
        (3, 1, 2, 1, 1), c
    assert c['accepted'] == 1 and rx.merger.state[2][:3].tolist() == [1, 2, 3]


def test03_artnet_loopback_with_stupidartnet():
    """StupidArtnet on Port-Address 0 and 3 arrives as universes 1 and 4; a bad Length and a short packet count."""
    from stupidArtnet import StupidArtnet
    with record.Receiver('artnet', {1, 4}, port=0) as rx:
        senders = [StupidArtnet('127.0.0.1', u, 512, port=rx.port) for u in (0, 3)]
        try:
            for sender, value in zip(senders, (77, 88)):
                sender.set([value] * 512)
                sender.show()
            deadline = time.monotonic() + 2.0
            while rx.merger.counts['received'] < 2 and time.monotonic() < deadline:
                rx.poll(0.05)
        finally:
            for sender in senders:
                sender.close()
        assert rx.merger.state[1][511] == 77 and rx.merger.state[4][0] == 88
        header = bytes(senders[0].packet_header)
        deliver(rx, [header[:16] + b'\x02\x58' + bytes(600), header + bytes(10), header[:10]])
        c = rx.merger.counts
        assert (c['malformed'], c['truncated'], c['foreign']) == (1, 1, 1), c


def test04_a_flood_coalesces_to_the_latest_state():
    """2000 packets in bursts: one 512-byte state per universe, holding the last packet's values."""
    with record.Receiver('sacn', {1}, port=0) as rx:
        for burst in range(20):
            deliver(rx, [sacn_bytes(1, [(burst * 100 + i) % 256, i % 256], sequence=(burst * 100 + i) % 255 + 1)
                         for i in range(100)])
        assert list(rx.merger.state) == [1] and rx.merger.counts['stale_sequence'] == 0
        assert rx.merger.state[1][:2].tolist() == [(1999) % 256, 99]


@pytest.mark.parametrize('kind', ['pcap', 'pcapng'])
def test05_capture_read_back_with_the_same_validation(tmp_path, kind):
    """A capture of 3 sACN packets at t0, t0+0.1, t0+0.25 (one stale), garbage on 5568, an Art-Net packet and
    an IP fragment: the recording holds the accepted states at the capture's times from its first packet."""
    path = tmp_path / f'show.{kind}'
    t0 = 1700000000.0
    frames = [(t0, ethernet_udp(sacn_bytes(1, [1], sequence=10), 5568)),
              (t0 + 0.1, ethernet_udp(sacn_bytes(1, [2], sequence=11), 5568)),
              (t0 + 0.2, ethernet_udp(sacn_bytes(1, [9], sequence=11), 5568)),      # stale
              (t0 + 0.25, ethernet_udp(sacn_bytes(3, [3], sequence=1), 5568)),
              (t0 + 0.3, ethernet_udp(b'\x01\x02', 5568)),
              (t0 + 0.4, ethernet_udp(b'Art-Net\x00' + bytes(530), 6454)),
              (t0 + 0.5, ethernet_udp(sacn_bytes(1, [7], sequence=12), 5568, fragment=True))]
    with open(path, 'wb') as out:
        writer = dpkt.pcap.Writer(out) if kind == 'pcap' else dpkt.pcapng.Writer(out)
        for ts, frame in frames:
            writer.writepkt(frame, ts=ts)
    show, counts = record.read_capture(path)
    assert show.universes == [1, 3]
    assert [round(t, 6) for t in show.times[1]] == [0.0, 0.1] and [round(t, 6) for t in show.times[3]] == [0.25]
    assert show.state_at(0.05)[1][0] == 1 and show.state_at(0.2)[1][0] == 2 and show.state_at(1.0)[3][0] == 3
    assert counts['stale_sequence'] == 1 and counts['foreign'] == 2 and counts['truncated'] == 1, counts
    assert counts['received'] == len(frames)
    with pytest.raises(ValueError, match='not a pcap or pcapng'):
        (tmp_path / 'x.pcap').write_bytes(b'nonsense!')
        record.read_capture(tmp_path / 'x.pcap')


def test06_record_writes_the_changed_universes(tmp_path):
    """record() for 0.3 s while a thread sends two sACN packets: both states, in time order."""
    import socket
    import threading
    port_box = {}

    def send():
        deadline = time.monotonic() + 1.0
        while 'port' not in port_box and time.monotonic() < deadline:
            time.sleep(0.005)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            for seq, value in ((1, 5), (2, 6)):
                out.sendto(sacn_bytes(1, [value], sequence=seq), ('127.0.0.1', port_box['port']))
                time.sleep(0.05)

    original = record.Receiver.__init__

    def spy(self, *args, **kwargs):
        original(self, *args, **kwargs)
        port_box['port'] = self.port

    thread = threading.Thread(target=send)
    record.Receiver.__init__ = spy
    try:
        thread.start()
        show, counts = record.record('sacn', {1}, seconds=0.3, port=0)
    finally:
        record.Receiver.__init__ = original
        thread.join(2.0)
    assert counts['accepted'] == 2
    assert [int(f[0]) for f in show.frames[1]] == [5, 6]
    assert np.all(np.diff(show.times[1]) >= 0)


def test07_no_datagram_raises():
    """Hypothesis: random bytes, and valid sACN / Art-Net packets with random bytes overwritten or cut, are
    each counted exactly once (taken, or under one reason, Stream_Terminated included), never raised."""
    from hypothesis import given, settings, strategies as st
    from stupidArtnet import StupidArtnet
    artnet = StupidArtnet('127.0.0.1', 0, 512, port=9)
    artnet.set([7] * 512)
    valid = [sacn_bytes(1, [5] * 512), bytes(artnet.packet_header) + bytes(artnet.buffer)]
    artnet.close()

    @settings(max_examples=300, deadline=None)
    @given(st.sampled_from([0, 1]), st.lists(st.tuples(st.integers(0, 700), st.integers(0, 255)), max_size=6),
           st.integers(0, 700), st.binary(max_size=700))
    def check(which, edits, cut, noise):
        for protocol, data in (('sacn', valid[0]), ('artnet', valid[1])):
            packet = bytearray(data if which else noise)
            for index, value in edits:
                if index < len(packet):
                    packet[index] = value
            merger = record.Merger(protocol, {1})
            merger.offer(bytes(packet[:cut] if cut < len(packet) else packet), 0.0, 'x')
            counts = merger.counts
            assert counts['received'] == 1 and sum(v for k, v in counts.items() if k != 'received') == 1

    check()
