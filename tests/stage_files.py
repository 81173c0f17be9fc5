"""Small MVR and GDTF files written in the tests (zipped XML, as DIN SPEC 15800 and MVR 1.5 lay them out).

Each builder writes what one case needs and nothing that the reader could
take from elsewhere: positions, angles and ranges are the literal values the
tests compare against.
"""

import zipfile
from pathlib import Path

from references import STAGE_DIR as SHARED_STAGE  # the shared stage-plot files


def channel(geometry, attribute, low, high, offset=''):
    """A DMXChannel driving ``attribute`` of ``geometry`` over the physical range [low, high]."""
    return (f'<DMXChannel DMXBreak="1" Geometry="{geometry}" Highlight="None" '
            f'InitialFunction="{geometry}_{attribute}.{attribute}.{attribute} 1" Offset="{offset}">'
            f'<LogicalChannel Attribute="{attribute}" Master="None" Snap="No">'
            f'<ChannelFunction Attribute="{attribute}" DMXFrom="0/1" Default="0/1" Name="{attribute} 1" '
            f'PhysicalFrom="{low}" PhysicalTo="{high}"/></LogicalChannel></DMXChannel>')


def beam(name, beam_type, beam_angle, field_angle, flux=1000.0, cct=3200.0, z=-0.1):
    """A Beam geometry leaving ``z`` metres below its parent."""
    return (f'<Beam Name="{name}" BeamType="{beam_type}" BeamAngle="{beam_angle}" '
            f'FieldAngle="{field_angle}" LuminousFlux="{flux}" ColorTemperature="{cct}" '
            f'BeamRadius="0.05" LampType="LED" PowerConsumption="100" '
            f'Position="{{1,0,0,0}}{{0,1,0,0}}{{0,0,1,{z}}}{{0,0,0,1}}"/>')


def gdtf_description(name, geometries, channels='', mode='Default', root='Base', models='', modes=()):
    """A GDTF description.xml with one DMX mode over the geometry ``root`` (and ``modes`` more, named,
    with the same channels); ``models``: the ``<Model>`` elements."""
    more = ''.join(f'<DMXMode Name="{m}" Geometry="{root}"><DMXChannels>{channels}</DMXChannels>'
                   f'<Relations/><FTMacros/></DMXMode>' for m in modes)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<GDTF DataVersion="1.2">
  <FixtureType Name="{name}" ShortName="{name}" LongName="{name}" Manufacturer="Test"
               Description="" FixtureTypeID="00000000-0000-0000-0000-0000000000A1" RefFT="" Thumbnail="">
    <AttributeDefinitions><ActivationGroups/><FeatureGroups/><Attributes/></AttributeDefinitions>
    <Wheels/><PhysicalDescriptions/>{f'<Models>{models}</Models>' if models else '<Models/>'}
    <Geometries>{geometries}</Geometries>
    <DMXModes>
      <DMXMode Name="{mode}" Geometry="{root}"><DMXChannels>{channels}</DMXChannels>
        <Relations/><FTMacros/></DMXMode>{more}
    </DMXModes>
  </FixtureType>
</GDTF>"""


def gdtf_bytes(description):
    """A GDTF archive (zip) holding ``description`` as description.xml."""
    import io
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, 'w') as z:
        z.writestr('description.xml', description)
    return buffer.getvalue()


def spot_gdtf():
    """A fixed profile spot: Base, and a Spot beam 19/26 degrees 0.1 m below it."""
    return gdtf_description('Fixed Spot', f'<Geometry Name="Base" Position="{{1,0,0,0}}{{0,1,0,0}}'
                                          f'{{0,0,1,0}}{{0,0,0,1}}">{beam("Lens", "Spot", 19, 26)}</Geometry>')


def moving_head_gdtf(pan=(-270, 270), tilt=(-135, 135)):
    """A moving head: Base, Yoke (Pan axis) 0.2 m down, Head (Tilt axis) 0.3 m down, a Spot beam 0.1 m below."""
    geometries = ('<Geometry Name="Base" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}">'
                  '<Axis Name="Yoke" Position="{1,0,0,0}{0,1,0,0}{0,0,1,-0.2}{0,0,0,1}">'
                  '<Axis Name="Head" Position="{1,0,0,0}{0,1,0,0}{0,0,1,-0.3}{0,0,0,1}">'
                  f'{beam("Lens", "Spot", 15, 20, flux=20000, cct=7000)}'
                  '</Axis></Axis></Geometry>')
    channels = channel('Yoke', 'Pan', *pan, offset='1,2') + channel('Head', 'Tilt', *tilt, offset='3,4')
    return gdtf_description('Mover', geometries, channels)


def fixture_xml(name, uuid, spec, mode='Default', matrix='{1,0,0}{0,1,0}{0,0,1}{0,0,6000}', focus=None,
                commands=(), color=None):
    """An MVR Fixture element."""
    parts = [f'<Fixture name="{name}" uuid="{uuid}">', f'<Matrix>{matrix}</Matrix>',
             f'<GDTFSpec>{spec}</GDTFSpec>', f'<GDTFMode>{mode}</GDTFMode>']
    if focus:
        parts.append(f'<Focus>{focus}</Focus>')
    if commands:
        parts.append('<CustomCommands>' + ''.join(f'<CustomCommand>{c}</CustomCommand>' for c in commands)
                     + '</CustomCommands>')
    if color:
        parts.append(f'<Color>{color}</Color>')
    parts += ['<FixtureID>1</FixtureID>', '<Addresses><Address break="0">1</Address></Addresses>',
              '</Fixture>']
    return ''.join(parts)


def focus_xml(name, uuid, position_mm):
    x, y, z = position_mm
    return (f'<FocusPoint name="{name}" uuid="{uuid}">'
            f'<Matrix>{{1,0,0}}{{0,1,0}}{{0,0,1}}{{{x},{y},{z}}}</Matrix></FocusPoint>')


def write_mvr(path, children, gdtfs):
    """An MVR archive: one layer holding the XML ``children`` (a string), plus ``{name: bytes}`` files."""
    scene = f"""<?xml version="1.0" encoding="UTF-8" standalone="no" ?>
<GeneralSceneDescription verMajor="1" verMinor="5">
  <UserData/>
  <Scene><Layers><Layer name="Test" uuid="00000000-0000-0000-0000-0000000000F0">
    <ChildList>{children}</ChildList></Layer></Layers><AUXData/></Scene>
</GeneralSceneDescription>"""
    with zipfile.ZipFile(path, 'w') as z:
        z.writestr('GeneralSceneDescription.xml', scene)
        for name, data in gdtfs.items():
            z.writestr(name, data)
    return Path(path)


def one_geometry_gdtf(beam_xml):
    """A fixed unit: Base and the given Beam element below it."""
    return gdtf_description('One', '<Geometry Name="Base" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}">'
                                   f'{beam_xml}</Geometry>')


def scanner_gdtf(pan=(-80, 80), tilt=(-60, 60)):
    """A mirror scanner: Base and one Mirror geometry driven by both a Pan and a Tilt channel, 0.2 m
    down, a Spot beam 0.1 m below it."""
    geometries = ('<Geometry Name="Base" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}">'
                  '<Axis Name="Mirror" Position="{1,0,0,0}{0,1,0,0}{0,0,1,-0.2}{0,0,0,1}">'
                  f'{beam("Lens", "Spot", 15, 20)}</Axis></Geometry>')
    return gdtf_description('Scanner', geometries, channel('Mirror', 'Pan', *pan, offset='1')
                            + channel('Mirror', 'Tilt', *tilt, offset='2'))


def zoom_gdtf(low=11, high=58):
    """A fixed wash whose Zoom channel (geometry Base) runs ``low``-``high`` degrees."""
    return gdtf_description('Zoomer', '<Geometry Name="Base" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}'
                                      f'{{0,0,0,1}}">{beam("Lens", "Wash", 30, 45)}</Geometry>',
                            channel('Base', 'Zoom', low, high, offset='1'))


def boxed_gdtf():
    """A fixed spot whose Body (a 0.4 m cube model) encloses the beam origin 0.1 m below its centre."""
    geometries = ('<Geometry Name="Body" Model="Box" Position="{1,0,0,0}{0,1,0,0}{0,0,1,0}{0,0,0,1}">'
                  f'{beam("Lens", "Spot", 19, 26)}</Geometry>')
    return gdtf_description('Boxed', geometries, root='Body',
                            models='<Model Name="Box" Length="0.4" Width="0.4" Height="0.4" '
                                   'PrimitiveType="Cube"/>')


def group_xml(name, uuid, children, matrix='{1,0,0}{0,1,0}{0,0,1}{0,0,0}'):
    """An MVR GroupObject holding the XML ``children``."""
    return (f'<GroupObject name="{name}" uuid="{uuid}"><Matrix>{matrix}</Matrix>'
            f'<ChildList>{children}</ChildList></GroupObject>')
