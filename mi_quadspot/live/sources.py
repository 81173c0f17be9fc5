"""Where the DMX of ``quadspot live`` comes from: live sACN/Art-Net or a replayed show, each in a thread.

Both put states into an :class:`~.progressive.Inbox` (the latest per
universe). :class:`NetworkSource` reads a :class:`mi_quadspot.dmx.record.Receiver`
(its :class:`~mi_quadspot.dmx.record.Merger` validates every datagram and
counts the dropped ones by reason): the socket is drained on every poll, so
a flood coalesces in the merger's one buffer per universe and the kernel's
socket buffer, never in a queue of ours. :class:`ReplaySource` plays a
recording (``quadspot dmx record``) in real time, once or looping.
"""

import select
import threading
import time

from ..dmx.record import REASONS, Receiver

__all__ = ['NetworkSource', 'ReplaySource', 'POLL_S']

#: How long one poll of the socket waits (s): the longest a packet waits before it reaches the inbox
#: when the socket is idle (a packet wakes the poll at once).
POLL_S = 0.05


class _Threaded:
    """A source's thread: :meth:`run` until :meth:`close`."""

    def start(self):
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.run, name=f'quadspot-live-{self.kind}', daemon=True)
        self._thread.start()
        return self

    def close(self, timeout=5.0):
        stop = getattr(self, '_stop', None)
        if stop is not None:
            stop.set()
            self._thread.join(timeout)
        self.release()

    def release(self):
        pass


class NetworkSource(_Threaded):
    """sACN or Art-Net on ``bind``:``port`` for ``universes`` (from 1) into ``inbox``.

    :meth:`counts` are the merger's: ``received``, ``accepted`` and one per
    :data:`~mi_quadspot.dmx.record.REASONS`; :meth:`dropped` their sum over
    the reasons.
    """

    def __init__(self, protocol, universes, inbox, bind='127.0.0.1', port=None):
        self.kind, self.inbox = protocol, inbox
        self.receiver = Receiver(protocol, set(universes), bind, port)
        self.bind, self.port, self.universes = bind, self.receiver.port, sorted(universes)

    def run(self):
        merger = self.receiver.merger
        while not self._stop.is_set():
            # Receiver.poll(t) reads until t has passed; select first, so a packet is passed on at once.
            if select.select([self.receiver.socket], [], [], POLL_S)[0]:
                self.receiver.poll(0.0)
            changed = merger.take_changed()
            if changed:
                self.inbox.put({u: merger.state[u] for u in changed})

    def counts(self):
        return dict(self.receiver.merger.counts)

    def dropped(self):
        counts = self.receiver.merger.counts
        return sum(counts[r] for r in REASONS)

    def describe(self):
        where = f'on {self.bind}:{self.port}'
        if self.kind == 'sacn':
            return f'sACN universes {_span(self.universes)} {where}'
        return (f'Art-Net Port-Addresses {_span([u - 1 for u in self.universes])} '
                f'(universes {_span(self.universes)}) {where}')

    def release(self):
        self.receiver.close()


def _span(numbers):
    """``1``, ``1-4`` or ``1,3,5`` of sorted universe numbers."""
    low, high = numbers[0], numbers[-1]
    if low == high:
        return str(low)
    return f'{low}-{high}' if high - low + 1 == len(numbers) else ','.join(map(str, numbers))


class ReplaySource(_Threaded):
    """A recording or snapshot (:func:`mi_quadspot.dmx.inputs.read_dmx`) played into ``inbox`` in real time
    from its start; ``loop``: from the start again after its end."""

    kind = 'replay'

    def __init__(self, show, inbox, loop=False, clock=time.monotonic):
        self.show, self.inbox, self.loop, self.clock = show, inbox, loop, clock
        times = sorted({t for ts in getattr(show, 'times', {}).values() for t in ts})
        self.times = times or [show.start]
        self.inbox.put(show.state_at(show.start))

    def run(self):
        start, length = self.show.start, self.show.duration
        while not self._stop.is_set():
            began = self.clock()
            for t in self.times:
                wait = (t - start) - (self.clock() - began)
                if wait > 0 and self._stop.wait(wait):
                    return
                self.inbox.put(self.show.state_at(t))
            if not self.loop or length <= 0:
                return
            # the last line is the show's end: its state holds one DMX frame (1/44 s) before the loop
            rest = length + 1 / 44 - (self.clock() - began)
            if rest > 0 and self._stop.wait(rest):
                return

    def counts(self):
        return {}

    def dropped(self):
        return 0

    def describe(self):
        return f"replaying {self.show.path} ({self.show.duration:.1f} s{', looped' if self.loop else ''})"
