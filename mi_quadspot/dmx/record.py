"""DMX over the network: sACN (E1.31) and Art-Net packets, live from a UDP socket or from a pcap/pcapng capture.

Every datagram goes through one path: :func:`parse_sacn` / :func:`parse_artnet`
(bytes to a :class:`Packet`, or :class:`PacketError` with its kind), then a
:class:`Merger` that keeps each universe's latest accepted state (bounded
memory: a flood coalesces to one 512-byte buffer per universe) and counts
every packet dropped, by reason (:data:`REASONS`). Nothing a sender puts in a
datagram raises out of :meth:`Merger.offer`.

Rules:

* sACN (ANSI E1.31-2018): the packet is parsed by the ``sacn`` package's own
  parser (``DataPacket.make_data_packet``), after the root layer's preamble,
  ACN packet identifier and the PDU lengths are checked here (``sacn`` does
  not check them); start code 0 only (level data; 0xDD per-address priority
  and others are ``start_code``). Per universe, the highest priority among
  the sources heard within :data:`SOURCE_TIMEOUT` seconds wins (section 6.2.3;
  equal priorities: the latest packet); a source's packet whose sequence is
  stale, ``(new - last)`` as a signed 8-bit number in (-20, 0], is dropped
  (section 6.7.2), per source (CID) and universe; Stream_Terminated removes
  the source (section 6.2.6). Preview data is kept (this is a visualiser).
* Art-Net 4 (ArtDmx, OpCode 0x5000, protocol 14): the header is validated by
  ``stupidartnet``'s ``StupidArtnetServer.validate_header``; the Length field
  (2-512) and the datagram's size are checked here. The 15-bit Port-Address
  ``Net << 8 | SubUni`` is universe ``Port-Address + 1`` (Art-Net counts from
  0, MVR from 1). The sequence (0: disabled) follows the same stale rule, per
  sender address and universe.
* Why the libraries' receivers are not used: ``sacn.sACNreceiver`` drops bad
  packets without counting them, checks sequences per universe rather than per
  source and without the 8-bit wrap (a packet 5 behind across 255 -> 0 passes);
  ``StupidArtnetServer`` binds every interface (no 127.0.0.1), keeps its
  listeners in a class attribute shared by all servers and counts nothing. So
  the socket is ours (bound to 127.0.0.1 by default, sACN multicast groups
  joined when bound elsewhere) and the parsing theirs where they expose it.
"""

import math
import select
import socket
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .inputs import Recording
from .patch import UNIVERSE_SIZE

__all__ = ['Packet', 'PacketError', 'Merger', 'Receiver', 'parse_sacn', 'parse_artnet', 'read_capture',
           'record', 'REASONS', 'SACN_PORT', 'ARTNET_PORT', 'SOURCE_TIMEOUT']

SACN_PORT = 5568
ARTNET_PORT = 6454

#: E1.31 section 6.7.1: a source not heard for 2.5 s is gone (its priority no longer counts).
SOURCE_TIMEOUT = 2.5

#: The counters of :class:`Merger`: why a datagram was not taken.
REASONS = ('malformed', 'truncated', 'foreign', 'start_code', 'stale_sequence', 'low_priority',
           'unwanted_universe', 'terminated')

_ACN_PREAMBLE = b'\x00\x10\x00\x00ASC-E1.17\x00\x00\x00'
_ARTNET_ID = b'Art-Net\x00'


class PacketError(ValueError):
    """A datagram that is not a usable DMX packet; ``kind`` is one of :data:`REASONS`."""

    def __init__(self, kind, text):
        super().__init__(text)
        self.kind = kind


@dataclass
class Packet:
    """One DMX packet: the universe (from 1), its data (numpy.uint8[512]) and the arbitration fields."""
    protocol: str
    universe: int
    data: np.ndarray
    source: object             # sACN CID (bytes), Art-Net sender address
    priority: int = 100
    sequence: int = None       # None: no sequencing (Art-Net's sequence 0)
    terminated: bool = False


def _pdu_length(data, offset):
    """The 12-bit length of the PDU at ``offset`` (flags 0x7 in the top nibble)."""
    return ((data[offset] & 0x0F) << 8) | data[offset + 1], data[offset] >> 4


def parse_sacn(data, source=None):
    """A :class:`Packet` from an E1.31 data packet, or PacketError (``truncated``, ``foreign``,
    ``malformed``, ``start_code``)."""
    from sacn.messages.data_packet import DataPacket
    data = bytes(data)
    if len(data) < 16 or data[:16] != _ACN_PREAMBLE:
        raise PacketError('foreign', 'not an ACN packet (preamble and identifier "ASC-E1.17")')
    if len(data) < 126:
        raise PacketError('truncated', f'{len(data)} bytes; an E1.31 data packet has at least 126')
    root, flags = _pdu_length(data, 16)
    if flags != 0x7 or root != len(data) - 16:
        raise PacketError('truncated' if root > len(data) - 16 else 'malformed',
                          f'root layer length {root} for {len(data) - 16} bytes after the preamble')
    count = struct.unpack('>H', data[123:125])[0]  # property value count: start code + slots
    if count < 1 or 125 + count > len(data) or count > UNIVERSE_SIZE + 1:
        raise PacketError('truncated' if 125 + count > len(data) else 'malformed',
                          f'property value count {count} for {len(data)} bytes')
    try:
        packet = DataPacket.make_data_packet(data[:125 + count])
    except TypeError as error:  # sacn: wrong vectors (not a data packet: discovery, sync, other)
        raise PacketError('foreign', f'not an E1.31 data packet: {error}') from error
    except (ValueError, UnicodeDecodeError) as error:  # out-of-range universe, priority, source name
        raise PacketError('malformed', f'bad E1.31 field: {error}') from error
    if packet.dmxStartCode != 0:
        raise PacketError('start_code', f'start code 0x{packet.dmxStartCode:02X} is not level data')
    buffer = np.zeros(UNIVERSE_SIZE, dtype=np.uint8)
    slots = np.frombuffer(bytes(packet.dmxData), dtype=np.uint8)[:UNIVERSE_SIZE]
    buffer[:count - 1] = slots[:count - 1]
    return Packet('sacn', packet.universe, buffer, bytes(packet.cid), packet.priority, packet.sequence,
                  packet.option_StreamTerminated)


def parse_artnet(data, source=None):
    """A :class:`Packet` from an ArtDmx datagram, or PacketError (``foreign``, ``truncated``, ``malformed``)."""
    from stupidArtnet.StupidArtnetServer import StupidArtnetServer
    data = bytes(data)
    if len(data) < 12 or data[:8] != _ARTNET_ID:
        raise PacketError('foreign', 'not an Art-Net packet (ID "Art-Net")')
    if not StupidArtnetServer.validate_header(data):
        raise PacketError('foreign', 'not an ArtDmx packet of protocol 14 (OpCode 0x5000)')
    if len(data) < 18:
        raise PacketError('truncated', f'{len(data)} bytes; an ArtDmx header has 18')
    length = (data[16] << 8) | data[17]
    if not 2 <= length <= UNIVERSE_SIZE:
        raise PacketError('malformed', f'ArtDmx Length {length} is outside 2-512')
    if len(data) < 18 + length:
        raise PacketError('truncated', f'ArtDmx Length {length} but {len(data) - 18} data bytes')
    port_address = ((data[15] & 0x7F) << 8) | data[14]
    buffer = np.zeros(UNIVERSE_SIZE, dtype=np.uint8)
    buffer[:length] = np.frombuffer(data[18:18 + length], dtype=np.uint8)
    return Packet('artnet', port_address + 1, buffer, source, 100, data[12] or None)


PARSERS = {'sacn': parse_sacn, 'artnet': parse_artnet}
PORTS = {'sacn': SACN_PORT, 'artnet': ARTNET_PORT}


def stale(new, last):
    """E1.31 6.7.2: a sequence ``new`` after ``last`` is stale when ``(new - last)`` as a signed 8-bit
    number lies in (-20, 0]."""
    diff = ((new - last + 128) % 256) - 128
    return -20 < diff <= 0


class Merger:
    """The latest state per universe from packets offered in time order, with the counters.

    Parameter ``protocol`` ('sacn' or 'artnet'); ``universes`` (a set of
    universe numbers from 1, or None for all). :attr:`state` is
    ``{universe: numpy.uint8[512]}``; :attr:`counts` has ``received``,
    ``accepted`` and one entry per :data:`REASONS`; :attr:`changed` the
    universes accepted since :meth:`take_changed`.
    """

    def __init__(self, protocol, universes=None):
        if protocol not in PARSERS:
            raise ValueError(f'protocol {protocol!r} is not one of {sorted(PARSERS)}')
        self.protocol, self.parse = protocol, PARSERS[protocol]
        self.universes = None if universes is None else set(universes)
        self.state, self.changed = {}, set()
        self.counts = dict.fromkeys(('received', 'accepted') + REASONS, 0)
        self.sources = {}          # universe -> {source: (priority, last time)}
        self.sequences = {}        # (universe, source) -> last sequence

    def offer(self, data, now, source=None):
        """Take one datagram received at ``now`` (s) from ``source``; returns whether it changed the state."""
        self.counts['received'] += 1
        try:
            packet = self.parse(data, source)
        except PacketError as error:
            self.counts[error.kind] += 1
            return False
        except Exception:  # noqa: BLE001  a library parser's surprise is a malformed packet, never a crash
            self.counts['malformed'] += 1
            return False
        if self.universes is not None and packet.universe not in self.universes:
            self.counts['unwanted_universe'] += 1
            return False
        sources = self.sources.setdefault(packet.universe, {})
        for key, (_, seen) in list(sources.items()):
            if now - seen > SOURCE_TIMEOUT:
                del sources[key]
                self.sequences.pop((packet.universe, key), None)
        key = (packet.universe, packet.source)
        if packet.terminated:  # E1.31 6.2.6: the source leaves; its last packet's data is not used
            sources.pop(packet.source, None)
            self.sequences.pop(key, None)
            self.counts['terminated'] += 1
            return False
        if packet.sequence is not None:
            if key in self.sequences and stale(packet.sequence, self.sequences[key]):
                self.counts['stale_sequence'] += 1
                return False
            self.sequences[key] = packet.sequence
        sources[packet.source] = (packet.priority, now)
        if packet.priority < max(p for p, _ in sources.values()):
            self.counts['low_priority'] += 1
            return False
        self.counts['accepted'] += 1
        self.state[packet.universe] = packet.data
        self.changed.add(packet.universe)
        return True

    def take_changed(self):
        changed, self.changed = self.changed, set()
        return changed


class Receiver:
    """A UDP socket for sACN or Art-Net feeding a :class:`Merger` (bound to 127.0.0.1 by default).

    Parameter ``protocol`` ('sacn', 'artnet'), ``universes`` (universe numbers
    from 1), ``bind`` (an IPv4 address; elsewhere than a loopback address the
    sACN multicast groups 239.255.hi.lo of the universes are joined on it),
    ``port`` (5568 / 6454 by default).
    """

    def __init__(self, protocol, universes, bind='127.0.0.1', port=None):
        self.merger = Merger(protocol, universes)
        self.port = PORTS[protocol] if port is None else int(port)
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.socket.bind(('' if bind == '0.0.0.0' else bind, self.port))
            if protocol == 'sacn' and not bind.startswith('127.'):
                from sacn.messages.data_packet import calculate_multicast_addr
                interface = socket.inet_aton('0.0.0.0' if bind in ('', '0.0.0.0') else bind)
                for u in sorted(universes):
                    group = socket.inet_aton(calculate_multicast_addr(u))
                    self.socket.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group + interface)
        except OSError as error:
            self.socket.close()
            raise OSError(f'cannot receive {protocol} on {bind}:{self.port}: {error.strerror or error}') \
                from error
        self.port = self.socket.getsockname()[1]  # the one the system chose for port 0
        self.socket.setblocking(False)

    def poll(self, timeout):
        """Read every datagram waiting or arriving within ``timeout`` seconds; returns the count read."""
        count = 0
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            wait = deadline - time.monotonic()
            ready, _, _ = select.select([self.socket], [], [], max(0.0, wait))
            if not ready:
                return count
            while True:  # drain: a flood coalesces into the merger's one buffer per universe
                try:
                    data, sender = self.socket.recvfrom(2048)
                except OSError:  # nothing more waiting (BlockingIOError), or the socket's error
                    break
                self.merger.offer(data, time.monotonic(), sender[0])
                count += 1
            if time.monotonic() >= deadline:
                return count

    def close(self):
        self.socket.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def record(protocol, universes, seconds=None, bind='127.0.0.1', port=None, fps=44.0, clock=time.monotonic,
           stop=None, show=None):
    """Receive live DMX into ``show`` (a :class:`Recording`, by default a new one, or a
    :class:`~.inputs.RecordingWriter` that writes each state as it comes; universes from 1).

    The changed universes are added at most ``fps`` times per second (a
    flood coalesces to the latest state), for ``seconds`` (None: until
    ``stop()`` is true or Ctrl-C). Returns → ``(show, counts)``.
    """
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f'fps = {fps!r} must be a positive number')
    show = Recording() if show is None else show
    with Receiver(protocol, universes, bind, port) as receiver:
        start = clock()
        try:
            while True:
                now = clock() - start
                if (seconds is not None and now >= seconds) or (stop is not None and stop()):
                    break
                wait = 1.0 / fps if seconds is None else min(1.0 / fps, max(0.0, seconds - now))
                receiver.poll(wait)
                t = clock() - start
                for u in sorted(receiver.merger.take_changed()):
                    show.add(t, u, receiver.merger.state[u])
        except KeyboardInterrupt:
            pass
        return show, receiver.merger.counts


# ---------------------------------------------------------------------------
# Captures.
# ---------------------------------------------------------------------------

def _udp_payloads(path):
    """``(t, dport, payload, source)`` of every UDP datagram of a pcap/pcapng, or ``(t, None, kind, None)``."""
    import dpkt
    import dpkt.ethernet
    import dpkt.loopback
    import dpkt.sll
    import dpkt.sll2
    with open(path, 'rb') as handle:
        magic = handle.read(4)
        handle.seek(0)
        try:
            reader = dpkt.pcapng.Reader(handle) if magic == b'\x0a\x0d\x0d\x0a' else dpkt.pcap.Reader(handle)
        except (ValueError, dpkt.UnpackError, dpkt.NeedData) as error:
            raise ValueError(f"'{path}' is not a pcap or pcapng capture ({error})") from error
        link = reader.datalink()
        decoders = {dpkt.pcap.DLT_EN10MB: dpkt.ethernet.Ethernet, dpkt.pcap.DLT_LINUX_SLL: dpkt.sll.SLL,
                    276: dpkt.sll2.SLL2, dpkt.pcap.DLT_NULL: dpkt.loopback.Loopback,
                    dpkt.pcap.DLT_LOOP: dpkt.loopback.Loopback}
        raw = link in (dpkt.pcap.DLT_RAW, 228, 229, 12, 14)
        if link not in decoders and not raw:
            raise ValueError(f"'{path}': link type {link} is not Ethernet, Linux cooked, loopback or raw IP")
        try:
            for ts, frame in reader:
                try:
                    if raw:
                        ip = dpkt.ip6.IP6(frame) if frame[:1] and frame[0] >> 4 == 6 else dpkt.ip.IP(frame)
                    else:
                        ip = decoders[link](frame).data
                    if not isinstance(ip, (dpkt.ip.IP, dpkt.ip6.IP6)):
                        yield float(ts), None, 'foreign', None
                        continue
                    if isinstance(ip, dpkt.ip.IP) and (ip.mf or ip.offset):
                        yield float(ts), None, 'truncated', None  # a fragment: not reassembled
                        continue
                    udp = ip.data
                    if not isinstance(udp, dpkt.udp.UDP):
                        yield float(ts), None, 'foreign', None
                        continue
                    source = socket.inet_ntop(socket.AF_INET if isinstance(ip, dpkt.ip.IP) else socket.AF_INET6,
                                              ip.src)
                    yield float(ts), udp.dport, bytes(udp.data), source
                except (dpkt.UnpackError, dpkt.NeedData, ValueError, IndexError, OSError):
                    yield float(ts), None, 'malformed', None
        except (dpkt.UnpackError, dpkt.NeedData, ValueError, struct.error):
            yield math.inf, None, 'truncated', None  # the file ends inside a record


def read_capture(path, protocol=None, universes=None):
    """A :class:`Recording` of the sACN (UDP 5568) or Art-Net (UDP 6454) traffic of a pcap/pcapng file.

    Parameter ``protocol`` ('sacn', 'artnet' or None: the one with more
    datagrams). Times are the capture's, from its first packet. Every
    datagram is validated as live input is (:class:`Merger`); frames that are
    not IP/UDP, IP fragments, and other ports are counted as ``foreign``,
    ``truncated`` and ``foreign``. Returns → ``(recording, counts)``.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"'{path}' does not exist")
    rows = list(_udp_payloads(path))
    if protocol is None:
        per = {p: sum(1 for r in rows if r[1] == PORTS[p]) for p in PARSERS}
        protocol = max(per, key=per.get)
    merger = Merger(protocol, universes)
    show = Recording(str(path))
    start = next((t for t, *_ in rows if math.isfinite(t)), 0.0)
    for t, port, payload, source in rows:
        if port is None:
            merger.counts['received'] += 1
            merger.counts[payload] += 1
            continue
        if port != PORTS[protocol]:
            merger.counts['received'] += 1
            merger.counts['foreign'] += 1
            continue
        if merger.offer(payload, t, source):
            show.add(max(0.0, t - start), *_latest(merger))
    return show, merger.counts


def _latest(merger):
    (universe,) = merger.take_changed()
    return universe, merger.state[universe]
