"""``quadspot dmx``: a plot's DMX patch (``info``), beam values from DMX (``values``), recording live DMX (``record``).

See docs/dmx.md for the file formats and the rules.
"""

import contextlib
import re
import sys
from pathlib import Path

from ..dmx import decode, inputs, light, patch, record
from .common import CLIError, add_subcommand, check_writable, json_text

__all__ = ['add_parser', 'parse_universes']

EPILOG = """\
examples:
  quadspot dmx info plot.mvr
  quadspot dmx info plot.mvr --json
  quadspot dmx values plot.mvr look.json --json
  quadspot dmx values plot.mvr show.dmx --at 12.5
  quadspot dmx record --sacn 1-4 -o show.dmx --seconds 60
  quadspot dmx record --artnet 0-3 --bind 0.0.0.0 -o show.dmx
  quadspot dmx record --pcap capture.pcapng -o show.dmx

sACN universes count from 1, Art-Net Port-Addresses from 0 (written to the
recording as universe Port-Address + 1, as MVR counts). Receivers bind to
127.0.0.1 unless --bind says otherwise (sACN multicast groups are joined on
any other address). Ctrl-C ends a recording without --seconds; what was
received is written.
"""

_RANGE = re.compile(r'^\s*(\d+)\s*(?:-\s*(\d+)\s*)?$')


def parse_universes(text, option, low, high):
    """``1-4`` or ``1,3,5-7`` to a sorted list; CLIError naming the option and the part that is wrong."""
    found = set()
    for part in (text or '').split(','):
        match = _RANGE.match(part)
        if not match:
            raise CLIError(f'{option} {text!r}: {part.strip()!r} is not a universe or a range A-B')
        a, b = int(match[1]), int(match[2] if match[2] is not None else match[1])
        if not (low <= a <= b <= high):
            raise CLIError(f'{option} {text!r}: {part.strip()} is outside {low}-{high} (or reversed)')
        found.update(range(a, b + 1))
    return sorted(found)


def add_parser(subparsers):
    parser = add_subcommand(subparsers, 'dmx', _missing, EPILOG,
                            help='DMX512: a plot\'s patch, beam values from DMX, recording sACN/Art-Net',
                            description='DMX512 for MVR plots: the GDTF patch, beam values from a snapshot '
                                        'or recording, and recording live sACN or Art-Net.')
    sub = parser.add_subparsers(dest='dmx_command', metavar='ACTION')
    info = add_subcommand(sub, 'info', run_info, help='the patch: fixture, universe.address, mode, channels')
    info.add_argument('plot', help='MVR plot')
    info.add_argument('--json', action='store_true', help='one JSON document')
    values = add_subcommand(sub, 'values', run_values,
                            help='each beam\'s values (dimmer, colour, pan/tilt, ...) for a DMX state')
    values.add_argument('plot', help='MVR plot')
    values.add_argument('dmx', help='snapshot (.json) or recording')
    values.add_argument('--at', type=float, default=0.0, metavar='SECONDS',
                        help='time in a recording (default 0)')
    values.add_argument('--json', action='store_true', help='one JSON document')
    rec = add_subcommand(sub, 'record', run_record, help='record live sACN/Art-Net (or a capture) to a file')
    source = rec.add_mutually_exclusive_group(required=True)
    source.add_argument('--sacn', metavar='UNIVERSES', help='sACN universes, e.g. 1-4 (1-63999)')
    source.add_argument('--artnet', metavar='UNIVERSES', help='Art-Net Port-Addresses, e.g. 0-3 (0-32767)')
    source.add_argument('--pcap', metavar='FILE', help='a pcap/pcapng capture of sACN or Art-Net')
    rec.add_argument('--bind', default='127.0.0.1', help='address to receive on (default 127.0.0.1)')
    rec.add_argument('--port', type=int, default=None, help='UDP port (default 5568 sACN, 6454 Art-Net)')
    rec.add_argument('-o', '--output', required=True, metavar='FILE', help='the recording to write')
    rec.add_argument('--seconds', type=float, default=None, metavar='S', help='stop after S seconds')
    rec.add_argument('--fps', type=float, default=44.0,
                     help='most states written per universe and second (default 44, DMX\'s refresh)')
    return parser


def _missing(args):
    raise CLIError('quadspot dmx: give an action: info, values or record (quadspot dmx --help)')


def _patch(path):
    try:
        return patch.read_patch(path)
    except patch.PatchError as error:
        raise CLIError(str(error)) from None


def run_info(args):
    p = _patch(args.plot)
    if args.json:
        print(json_text(p.listing()))
        return 0
    for f in p.fixtures:
        where = ', '.join(f'break {b}: {u}.{a}' for b, (u, a) in sorted(f.addresses.items())) or 'unpatched'
        print(f'{f.name} [{f.uuid}] {where}  mode {f.mode!r}  ({len(f.channels)} channels, '
              f'{len(f.beams)} beams)')
        for c in f.channels:
            slots = '+'.join(str(a) for a in c.addresses) if c.universe is not None else '-'
            print(f'  {c.universe or "-"}.{slots:<11} {c.attribute:<18} {8 * c.bytes:>2} bit  '
                  f'offsets {",".join(map(str, c.offsets))}  geometry {c.geometry}')
        for w in f.warnings:
            print(f'  warning: {w}')
    for s in p.skipped:
        print(f'skipped: {s.fixture} [{s.uuid}]: {s.reason}')
    for w in p.warnings:
        print(f'warning: {w}')
    return 0


def run_values(args):
    p = _patch(args.plot)
    try:
        source = inputs.read_dmx(args.dmx)
    except decode.DMXInputError as error:
        raise CLIError(str(error)) from None
    frame = decode.Decoder(p).decode(source.state_at(args.at))
    fixtures = []
    for index, f in enumerate(p.fixtures):
        decoded = frame.fixture(index)
        beams = light.fixture_beams(f, decoded)
        first = f.addresses.get(min(f.addresses)) if f.addresses else (None, None)
        fixtures.append({'fixture': f.name, 'uuid': f.uuid, 'universe': first[0], 'address': first[1],
                         'mode': f.mode, 'beams': [b.listing() for b in beams],
                         'channels': {f'{g}.{a}': v.listing() for g, attrs in decoded.items()
                                      for a, v in attrs.items()}})
    if args.json:
        print(json_text({'at': args.at, 'fixtures': fixtures, 'warnings': frame.warnings}))
        return 0
    for f in fixtures:
        print(f"{f['fixture']} [{f['uuid']}] {f['universe']}.{f['address']}")
        for b in f['beams']:
            rgb = '-' if b['rgb'] is None else '(' + ', '.join(f'{c:.3f}' for c in b['rgb']) + ')'
            print(f"  {b['beam']}: level {b['level']:.3f} (dimmer {b['dimmer']:.3f}), rgb {rgb}, "
                  f"shutter {b['shutter']}, gobo {b['gobo'] or '-'}, pan {b['pan']}, tilt {b['tilt']}, "
                  f"zoom {b['zoom']}")
    for w in frame.warnings:
        print(f'warning: {w}')
    return 0


def run_record(args):
    check_writable(args.output)
    if args.seconds is not None and not (args.seconds > 0):
        raise CLIError(f'--seconds {args.seconds}: must be a positive number of seconds')
    if args.port is not None and not 0 <= args.port <= 65535:
        raise CLIError(f'--port {args.port}: must be 0-65535')
    if args.pcap:
        try:
            show, counts = record.read_capture(args.pcap)
        except ValueError as error:
            raise CLIError(str(error)) from None
        show.write(args.output, f'source pcap {args.pcap}')
        states = sum(len(t) for t in show.times.values())
    else:
        protocol = 'sacn' if args.sacn else 'artnet'
        if protocol == 'sacn':
            universes = parse_universes(args.sacn, '--sacn', 1, 63999)
        else:
            universes = [u + 1 for u in parse_universes(args.artnet, '--artnet', 0, 32767)]
        comment = f'source {protocol} {args.bind} universes {args.sacn or args.artnet}'
        # Written as it arrives: a long show is never held in memory, and Ctrl-C keeps what came.
        with contextlib.closing(inputs.RecordingWriter(args.output, comment)) as show:
            try:
                _, counts = record.record(protocol, set(universes), args.seconds, args.bind, args.port, args.fps,
                                          show=show)
            except (OSError, ValueError) as error:
                failure = str(error)
            else:
                failure = None
        if failure is not None:
            Path(args.output).unlink(missing_ok=True)  # nothing was received: no file
            raise CLIError(failure)
        states = show.lines
    dropped = ', '.join(f'{k} {v}' for k, v in counts.items() if k not in ('received', 'accepted') and v)
    print(f"quadspot dmx record: {counts['received']} packets, {counts['accepted']} taken"
          f"{', dropped: ' + dropped if dropped else ''}; {states} states of universes "
          f"{show.universes or 'none'} over {show.duration:.3f} s written to {args.output}", file=sys.stderr)
    return 0
