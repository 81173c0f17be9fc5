"""GDTF fixtures with DMX modes and an MVR plot patching them, written for the DMX tests.

Four fixture types, each the smallest description that exercises one part of
GDTF's DMX model (DIN SPEC 15800:2022): a moving head with 16-bit pan/tilt, an
RGBW wash with emitter colours and a DMXProfile dimmer curve, a CMY spot with
colour and gobo wheels, a shutter, an iris and mode-mastered gobo functions,
and a four-cell bar over two DMX breaks (GeometryReferences). Every number is
a literal that the tests read back from the XML with the standard library.
"""

import io
import zipfile

import dpkt
import numpy as np

from stage_files import write_mvr

IDENTITY = '{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}'


def function(attribute, dmx_from='0/1', low=0, high=1, name=None, extra='', sets=''):
    return (f'<ChannelFunction Name="{name or attribute}" Attribute="{attribute}" DMXFrom="{dmx_from}" '
            f'Default="{dmx_from}" PhysicalFrom="{low}" PhysicalTo="{high}" {extra}>{sets}</ChannelFunction>')


def channel(geometry, attribute, offset, functions=None, default='0/1', dmx_break=1):
    functions = functions or function(attribute)
    return (f'<DMXChannel DMXBreak="{dmx_break}" Offset="{offset}" Default="{default}" Highlight="None" '
            f'Geometry="{geometry}"><LogicalChannel Attribute="{attribute}">{functions}</LogicalChannel>'
            f'</DMXChannel>')


def beam(name, beam_type='Spot', angles=(15, 20), flux=10000, z=-0.1):
    return (f'<Beam Name="{name}" BeamType="{beam_type}" BeamAngle="{angles[0]}" FieldAngle="{angles[1]}" '
            f'LuminousFlux="{flux}" ColorTemperature="6500" BeamRadius="0.05" LampType="LED" '
            f'Position="{{1,0,0,0}}{{0,1,0,0}}{{0,0,1,{z}}}{{0,0,0,1}}"/>')


def description(name, geometries, channels, wheels='', physical='', mode='Default', root='Base'):
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<GDTF DataVersion="1.2">
  <FixtureType Name="{name}" ShortName="{name}" LongName="{name}" Manufacturer="Test" Description=""
               FixtureTypeID="00000000-0000-0000-0000-0000000000B1" RefFT="" Thumbnail="">
    <AttributeDefinitions><ActivationGroups/><FeatureGroups/><Attributes/></AttributeDefinitions>
    <Wheels>{wheels}</Wheels><PhysicalDescriptions>{physical}</PhysicalDescriptions><Models/>
    <Geometries>{geometries}</Geometries>
    <DMXModes>
      <DMXMode Name="{mode}" Geometry="{root}"><DMXChannels>{channels}</DMXChannels><Relations/><FTMacros/></DMXMode>
      <DMXMode Name="Unused" Geometry="{root}"><DMXChannels>{channel(root, 'Dimmer', '1')}</DMXChannels></DMXMode>
    </DMXModes>
  </FixtureType>
</GDTF>"""


def archive(text, files=None):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w') as z:
        z.writestr('description.xml', text)
        for name, data in (files or {}).items():
            z.writestr(name, data)
    return buffer.getvalue()


def mover():
    """16-bit pan (-270..270) and tilt (-135..135), an 8-bit dimmer, a zoom 10..40 degrees."""
    geometries = (f'<Geometry Name="Base" Position="{IDENTITY}">'
                  '<Axis Name="Yoke" Position="{1,0,0,0}{0,1,0,0}{0,0,1,-0.2}{0,0,0,1}">'
                  '<Axis Name="Head" Position="{1,0,0,0}{0,1,0,0}{0,0,1,-0.3}{0,0,0,1}">'
                  f'{beam("Lens")}</Axis></Axis></Geometry>')
    channels = (channel('Yoke', 'Pan', '1,2', function('Pan', low=-270, high=270), default='32768/2')
                + channel('Head', 'Tilt', '3,4', function('Tilt', low=-135, high=135), default='128/1')
                + channel('Head', 'Dimmer', '5')
                + channel('Head', 'Zoom', '6', function('Zoom', low=10, high=40)))
    return archive(description('Mover', geometries, channels))


EMITTERS = {'Red': (0.7006, 0.2993, 21.7), 'Green': (0.1724, 0.7468, 71.5),
            'Blue': (0.1355, 0.0399, 7.2), 'White': (0.3127, 0.3290, 100.0)}


def wash():
    """RGBW emitters with xyY colours; a 16-bit dimmer through a DMXProfile (x^2); a CTO 0..1."""
    emitters = ''.join(f'<Emitter Name="{n}" Color="{x},{y},{Y}" DominantWaveLength="0"/>'
                       for n, (x, y, Y) in EMITTERS.items())
    physical = (f'<Emitters>{emitters}</Emitters><DMXProfiles><DMXProfile Name="Square">'
                '<Point DMXPercentage="0" CFC0="0" CFC1="0" CFC2="1" CFC3="0"/></DMXProfile></DMXProfiles>')
    geometries = f'<Geometry Name="Base" Position="{IDENTITY}">{beam("Lens", "Wash", (30, 45))}</Geometry>'
    channels = channel('Base', 'Dimmer', '1,2', function('Dimmer', extra='DMXProfile="Square"'))
    for offset, (attribute, emitter) in enumerate(
            (('ColorAdd_R', 'Red'), ('ColorAdd_G', 'Green'), ('ColorAdd_B', 'Blue'), ('ColorAdd_W', 'White')),
            start=3):
        channels += channel('Base', attribute, str(offset), function(attribute, extra=f'Emitter="{emitter}"'))
    channels += channel('Base', 'CTO', '7')
    return archive(description('Wash', geometries, channels, physical=physical))


COLOR_SLOTS = [('Open', None), ('Red', (0.64, 0.33, 21.26)), ('Blue', (0.15, 0.06, 7.22))]
GOBO_SLOTS = [('Open', None), ('Dots', 'dots'), ('Star', 'star')]
#: The side (pixels) of the spot's gobo images.
GOBO_SIDE = 32


def gobo_pixels(name):
    """The 8-bit grey pixels (row 0 first) of a test gobo: no symmetry, so that a turn or a mirror shows.

    ``dots``: three open discs of different sizes off the centre and a half-open (128) one;
    ``star``: open above a line through the centre, one corner at 200, the rest metal.
    """
    y, x = (np.mgrid[0:GOBO_SIDE, 0:GOBO_SIDE] + 0.5) / GOBO_SIDE
    out = np.zeros((GOBO_SIDE, GOBO_SIDE))
    if name == 'dots':
        for cx, cy, r, value in ((0.3, 0.3, 0.12, 255), (0.7, 0.35, 0.08, 255), (0.45, 0.72, 0.15, 255),
                                 (0.75, 0.75, 0.1, 128)):
            out[np.hypot(x - cx, y - cy) < r] = value
    else:
        out[y < 0.5 + 0.3 * (x - 0.5)] = 255
        out[(x > 0.75) & (y > 0.75)] = 200
    return out.astype(np.uint8)


def gobo_png(name):
    """The PNG bytes (8-bit grey, written by Pillow) of :func:`gobo_pixels`."""
    from PIL import Image
    buffer = io.BytesIO()
    Image.fromarray(gobo_pixels(name)).save(buffer, format='PNG')
    return buffer.getvalue()


def spot():
    """CMY, a colour wheel, a gobo wheel under a mode master, rotation, iris, shutter, a curved dimmer."""
    wheels = '<Wheel Name="Colours">' + ''.join(
        f'<Slot Name="{n}"' + (f' Color="{c[0]},{c[1]},{c[2]}"' if c else '') + '/>'
        for n, c in COLOR_SLOTS) + '</Wheel><Wheel Name="Gobos">' + ''.join(
        f'<Slot Name="{n}"' + (f' MediaFileName="{m}"' if m else '') + '/>' for n, m in GOBO_SLOTS) + '</Wheel>'
    geometries = f'<Geometry Name="Base" Position="{IDENTITY}">{beam("Lens", "Spot", (12, 16))}</Geometry>'
    sets = ''.join(f'<ChannelSet Name="{n}" DMXFrom="{20 * i}/1" WheelSlotIndex="{i + 1}"/>'
                   for i, (n, _) in enumerate(COLOR_SLOTS))
    gobo_sets = ''.join(f'<ChannelSet Name="{n}" DMXFrom="{10 * i}/1" WheelSlotIndex="{i + 1}"/>'
                        for i, (n, _) in enumerate(GOBO_SLOTS))
    gobo = (function('Gobo1', name='Gobo select', extra='Wheel="Gobos" ModeMaster="Base_Control1" '
                     'ModeFrom="0/1" ModeTo="127/1"', sets=gobo_sets)
            + function('Gobo1WheelSpin', name='Gobo spin', low=-60, high=60,
                       extra='ModeMaster="Base_Control1" ModeFrom="128/1" ModeTo="255/1"'))
    shutter = (function('Shutter1', '0/1', 0, 0, name='Closed')
               + function('Shutter1', '32/1', 1, 1, name='Open')
               + function('Shutter1Strobe', '64/1', 1, 20, name='Strobe')
               + function('Shutter1', '224/1', 1, 1, name='Open 2'))
    dimmer = (function('Dimmer', '0/1', 0, 0.25, name='Dim low')
              + function('Dimmer', '128/1', 0.25, 1, name='Dim high'))
    channels = (channel('Base', 'ColorSub_C', '1') + channel('Base', 'ColorSub_M', '2')
                + channel('Base', 'ColorSub_Y', '3')
                + channel('Base', 'Color1', '4', function('Color1', extra='Wheel="Colours"', sets=sets))
                + channel('Base', 'Gobo1', '5', gobo)
                + channel('Base', 'Gobo1PosRotate', '6', function('Gobo1PosRotate', low=-120, high=120))
                + channel('Base', 'Iris', '7', function('Iris', low=1, high=0.2))
                + channel('Base', 'Shutter1', '8', shutter, default='32/1')
                + channel('Base', 'Dimmer', '9', dimmer)
                + channel('Base', 'Control1', '10')
                + channel('Base', 'Prism1', '11') + channel('Base', 'Frost1', '12'))
    files = {f'wheels/{m}.png': gobo_png(m) for _, m in GOBO_SLOTS if m}
    return archive(description('Spot', geometries, channels, wheels=wheels), files)


CELL_OFFSETS = (1, 5, 9, 13)


def bar():
    """A master dimmer (break 1) and four RGB+dimmer cells (break 2, at the references' DMXOffsets)."""
    refs = ''.join(f'<GeometryReference Name="Cell{i + 1}" Geometry="Cell" '
                   f'Position="{{1,0,0,{0.2 * i}}}{{0,1,0,0}}{{0,0,1,0}}{{0,0,0,1}}">'
                   f'<Break DMXBreak="2" DMXOffset="{o}"/></GeometryReference>'
                   for i, o in enumerate(CELL_OFFSETS))
    geometries = (f'<Geometry Name="Base" Position="{IDENTITY}">{refs}</Geometry>'
                  f'<Geometry Name="Cell" Position="{IDENTITY}">{beam("Pixel", "Wash", (20, 30), 500)}'
                  '</Geometry>')
    channels = channel('Base', 'Dimmer', '1')
    for offset, attribute in enumerate(('Dimmer', 'ColorAdd_R', 'ColorAdd_G', 'ColorAdd_B'), start=1):
        channels += channel('Cell', attribute, str(offset), dmx_break=2)
    return archive(description('Bar', geometries, channels))


#: (name, uuid, GDTF file, addresses as MVR writes them: [(break, text)])
FIXTURES = [
    ('Mover 1', '00000000-0000-0000-0000-000000000101', 'Test@Mover.gdtf', [(0, '1.1')]),
    ('Wash 1', '00000000-0000-0000-0000-000000000102', 'Test@Wash.gdtf', [(0, '1.20')]),
    ('Spot 1', '00000000-0000-0000-0000-000000000103', 'Test@Spot.gdtf', [(0, '1025')]),   # 3.1
    ('Bar 1', '00000000-0000-0000-0000-000000000104', 'Test@Bar.gdtf', [(0, '1.100'), (1, '2.1')]),
]

GDTFS = {'Test@Mover.gdtf': mover, 'Test@Wash.gdtf': wash, 'Test@Spot.gdtf': spot, 'Test@Bar.gdtf': bar}


def fixture_xml(name, uuid, spec, addresses, index, mode='Default'):
    text = ''.join(f'<Address break="{b}">{a}</Address>' for b, a in addresses)
    return (f'<Fixture name="{name}" uuid="{uuid}"><Matrix>{{1,0,0}}{{0,1,0}}{{0,0,1}}'
            f'{{{1000 * index},0,6000}}</Matrix><GDTFSpec>{spec}</GDTFSpec><GDTFMode>{mode}</GDTFMode>'
            f'<FixtureID>{index + 1}</FixtureID><Addresses>{text}</Addresses></Fixture>')


def write_plot(path, fixtures=FIXTURES):
    """The test plot: the four fixture types at their addresses; returns ``(path, {spec: bytes})``."""
    gdtfs = {spec: GDTFS[spec]() for spec in {f[2] for f in fixtures}}
    children = ''.join(fixture_xml(n, u, s, a, i) for i, (n, u, s, a) in enumerate(fixtures))
    return write_mvr(path, children, gdtfs), gdtfs


# Packets as the senders and a capture hold them (sACN by the sacn package itself; IPv4/UDP by dpkt).

CID_A, CID_B = tuple(range(16)), tuple(range(100, 116))


def sacn_bytes(universe, values, cid=CID_A, priority=100, sequence=1, terminated=False):
    from sacn.messages.data_packet import DataPacket
    packet = DataPacket(cid=cid, sourceName='test', universe=universe, dmxData=tuple(values),
                        priority=priority, sequence=sequence, streamTerminated=terminated)
    return bytes(packet.getBytes())


def ethernet_udp(payload, dport, src='127.0.0.1', fragment=False):
    import socket
    udp = dpkt.udp.UDP(sport=40000, dport=dport, data=payload)
    udp.ulen = len(udp)
    ip = dpkt.ip.IP(src=socket.inet_aton(src), dst=socket.inet_aton('127.0.0.1'), p=dpkt.ip.IP_PROTO_UDP,
                    data=udp, mf=int(fragment))
    ip.len = len(ip)
    return bytes(dpkt.ethernet.Ethernet(src=b'\x00' * 6, dst=b'\xff' * 6, type=dpkt.ethernet.ETH_TYPE_IP, data=ip))
