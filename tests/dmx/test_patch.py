"""The DMX patch and decoding (mi_quadspot.dmx.patch, .decode) against the GDTF and MVR XML read here.

References: the description.xml and GeneralSceneDescription.xml of the test
files (tests/dmx_files.py) and of the real files in ../shared/stage, read in
these tests with ``zipfile`` and ``xml.etree`` only; GDTF 1.2's rules for DMX
values (coarse * 256 + fine, byte mirroring ``v * 257``, byte shifting
``v << 8``) and channel-function ranges (from a function's DMXFrom to the
next one's - 1) written out here.
"""

import io
import re
import xml.etree.ElementTree as ET
import zipfile

import dmx_files
import numpy as np
import pytest

from mi_quadspot.dmx import decode, patch
from references import STAGE_DIR, shared_file


def xml_mode(data, mode='Default'):
    """``{(geometry, attribute): DMXChannel element}`` of a mode, and the FixtureType element."""
    root = ET.fromstring(zipfile.ZipFile(io.BytesIO(data)).read('description.xml'))
    node = next(m for m in root.iter('DMXMode') if m.get('Name') == mode)
    channels = {(c.get('Geometry'), c.find('LogicalChannel').get('Attribute')): c for c in node.iter('DMXChannel')}
    return channels, root


def offsets(element):
    return [int(o) for o in element.get('Offset').split(',')]


def functions(element, width):
    """``[(name, attribute, dmx_from, dmx_to, physical_from, physical_to)]`` by DMXFrom (one mode master)."""
    rows = []
    for f in element.iter('ChannelFunction'):
        value, count = f.get('DMXFrom').split('/')
        rows.append((int(value) * (257 if width == 2 and count == '1' else 1), f))
    rows.sort(key=lambda r: r[0])
    out = []
    for i, (start, f) in enumerate(rows):
        end = rows[i + 1][0] - 1 if i + 1 < len(rows) else 256 ** width - 1
        out.append((f.get('Name'), f.get('Attribute'), start, end, float(f.get('PhysicalFrom')),
                    float(f.get('PhysicalTo'))))
    return out


@pytest.fixture(scope='module')
def plot(tmp_path_factory):
    path, gdtfs = dmx_files.write_plot(tmp_path_factory.mktemp('dmx') / 'plot.mvr')
    return patch.read_patch(path), gdtfs


def universe_address(text):
    """MVR's address text: ``U.A`` or the absolute address ``(U - 1) * 512 + A``."""
    if '.' in text:
        u, a = text.split('.')
        return int(u), int(a)
    u, a = divmod(int(text) - 1, 512)
    return u + 1, a + 1


def test01_addresses_are_the_mvr_address_plus_the_gdtf_offsets(plot):
    """Every byte of every channel sits at MVR Address + GDTF Offset - 1 (cells: + Break DMXOffset - 1)."""
    p, gdtfs = plot
    for (name, uuid, spec, addresses), fixture in zip(dmx_files.FIXTURES, p.fixtures):
        assert (fixture.name, fixture.uuid) == (name, uuid)
        starts = {b + 1: universe_address(text) for b, text in addresses}
        xml, root = xml_mode(gdtfs[spec])
        refs = {r.get('Name'): int(r.find('Break').get('DMXOffset')) for r in root.iter('GeometryReference')}
        target = {r.get('Name'): r.get('Geometry') for r in root.iter('GeometryReference')}
        seen = 0
        for c in fixture.channels:
            template = xml[(target.get(c.geometry, c.geometry), c.attribute)]
            dmx_break = int(template.get('DMXBreak'))
            shift = refs[c.geometry] - 1 if c.geometry in refs else 0
            universe, start = starts[dmx_break]
            assert c.universe == universe, (name, c.name)
            assert list(c.addresses) == [start + o + shift - 1 for o in offsets(template)], (name, c.name)
            seen += 1
        expected = sum(len(refs) if e.get('Geometry') == 'Cell' else 1 for e in xml.values())
        assert seen == expected, name
    assert p.universes == [1, 2, 3]


def buffers(**channels):
    """Universes from ``{'u1': {address: value}}``."""
    out = {}
    for key, values in channels.items():
        data = np.zeros(512, dtype=np.uint8)
        for address, value in values.items():
            data[address - 1] = value
        out[int(key[1:])] = data
    return out


def test02_sixteen_bit_pan_tilt_is_coarse_times_256_plus_fine(plot):
    """Pan at bytes (0x9C, 0x40) = 40000: PhysicalFrom + 40000 / 65535 * (PhysicalTo - PhysicalFrom)."""
    p, gdtfs = plot
    xml, _ = xml_mode(gdtfs['Test@Mover.gdtf'])
    frame = decode.Decoder(p).decode(buffers(u1={1: 0x9C, 2: 0x40, 3: 0xFF, 4: 0xFF}, u2={}, u3={}))
    head = frame.fixture(p.fixtures[0].uuid)
    for geometry, attribute, value in (('Yoke', 'Pan', 40000), ('Head', 'Tilt', 65535)):
        (_, _, lo, hi, pf, pt), = functions(xml[(geometry, attribute)], 2)
        got = head[geometry][attribute]
        assert got.dmx == value
        assert abs(got.physical - (pf + (value - lo) / (hi - lo) * (pt - pf))) < 1e-9


def test03_the_active_function_and_its_physical_value_follow_dmxfrom(plot):
    """Shutter1 at 10, 40, 100, 230: the function whose [DMXFrom, next DMXFrom - 1] holds the value."""
    p, gdtfs = plot
    xml, _ = xml_mode(gdtfs['Test@Spot.gdtf'])
    table = functions(xml[('Base', 'Shutter1')], 1)
    decoder = decode.Decoder(p)
    for value in (10, 40, 100, 230, 255):
        row = next(r for r in table if r[2] <= value <= r[3])
        got = decoder.decode(buffers(u1={}, u2={}, u3={8: value})).fixture(2)['Base']['Shutter1']
        assert (got.function.name, got.attribute) == row[:2], value
        expected = row[4] + (value - row[2]) / (row[3] - row[2]) * (row[5] - row[4])
        assert abs(got.physical - expected) < 1e-9, value


def test04_mode_master_switches_the_gobo_channel(plot):
    """Gobo1 is a slot select while Control1 is in 0-127 (ModeFrom/ModeTo), a wheel spin in 128-255."""
    p, gdtfs = plot
    xml, root = xml_mode(gdtfs['Test@Spot.gdtf'])
    gobo = xml[('Base', 'Gobo1')]
    select, spin = gobo.iter('ChannelFunction')
    sets = [(int(s.get('DMXFrom').split('/')[0]), s.get('Name'), int(s.get('WheelSlotIndex')))
            for s in select.iter('ChannelSet')]
    decoder = decode.Decoder(p)
    got = decoder.decode(buffers(u1={}, u2={}, u3={5: 15, 10: 100})).fixture(2)['Base']['Gobo1']
    start, name, slot = max(s for s in sets if s[0] <= 15)
    assert (got.function.name, got.set.name, got.set.wheel_slot) == (select.get('Name'), name, slot)
    got = decoder.decode(buffers(u1={}, u2={}, u3={5: 51, 10: 200})).fixture(2)['Base']['Gobo1']
    low, high = float(spin.get('PhysicalFrom')), float(spin.get('PhysicalTo'))
    assert got.function.name == spin.get('Name') and got.set is None
    assert abs(got.physical - (low + 51 / 255 * (high - low))) < 1e-9


def test05_cells_are_decoded_per_geometry_on_their_break(plot):
    """The bar's four cells (break 2, universe 2) each get their own dimmer and red; the master on 1.100."""
    p, _ = plot
    bar = p.fixtures[3]
    values = {o: 50 * i + 10 for i, o in enumerate(dmx_files.CELL_OFFSETS)}
    frame = decode.Decoder(p).decode(buffers(u1={100: 77}, u2={o: v for o, v in values.items()}
                                             | {o + 1: 255 for o in values}, u3={}))
    cells = frame.fixture(bar.uuid)
    assert cells['Base']['Dimmer'].dmx == 77
    for i, offset in enumerate(dmx_files.CELL_OFFSETS):
        assert cells[f'Cell{i + 1}']['Dimmer'].dmx == values[offset]
        assert cells[f'Cell{i + 1}']['ColorAdd_R'].dmx == 255
    # each beam's channels are its own cell's and the master's
    for i in range(4):
        geometries = {c.geometry for c in bar.channels_of(i)}
        assert geometries == {'Base', f'Cell{i + 1}'}


def test06_a_missing_universe_keeps_the_defaults_with_a_warning(plot):
    """Universe 1 absent: Pan's Default 32768/2 and Tilt's 128/1 (mirrored: 128 * 257), one warning."""
    p, _ = plot
    frame = decode.Decoder(p).decode(buffers(u2={}, u3={}))
    head = frame.fixture(0)
    assert head['Yoke']['Pan'].dmx == 32768 and head['Yoke']['Pan'].default
    assert head['Head']['Tilt'].dmx == 128 * 257
    assert len(frame.warnings) == 1 and 'universe 1 never arrived' in frame.warnings[0]
    assert 'Mover 1' in frame.warnings[0]


def test07_byte_shifting_and_mirroring_follow_gdtf():
    """GDTF 1.2: 255/1 in 16 bit is 65535 (mirroring), 255/1s is 65280 (shifting), 2 bytes in 3: mirrored."""
    assert patch.dmx_value(255, 1, 2) == 65535 and patch.dmx_value(128, 1, 2) == 128 * 257
    assert patch.dmx_value(255, 1, 2, shift=True) == 255 << 8
    assert patch.dmx_value(0x1234, 2, 3) == 0x123412 and patch.dmx_value(0x1234, 2, 1) == 0x12
    text = zipfile.ZipFile(io.BytesIO(dmx_files.mover())).read('description.xml').decode()
    shifted = dmx_files.archive(text.replace('Default="128/1"', 'Default="128/1s"'))
    gdtf = patch.read_gdtf(shifted, ['Default'])
    tilt = next(c for c in patch.mode_channels(gdtf, 'Default') if c.attribute == 'Tilt')
    assert tilt.default == 128 << 8


def test08_only_the_modes_the_plot_uses_are_read(plot):
    """The test GDTFs have a second mode 'Unused' (in the XML): pygdtf gets only 'Default'."""
    p, gdtfs = plot
    for fixture in p.fixtures:
        _, root = xml_mode(gdtfs[fixture.gdtf])
        assert {m.get('Name') for m in root.iter('DMXMode')} == {'Default', 'Unused'}
        assert [m.name for m in fixture.type.gdtf.dmx_modes] == ['Default']


def test09_bad_universe_values_are_named():
    """A value 300 at index 7, a float, 513 values: errors naming the universe, index and value."""
    with pytest.raises(decode.DMXInputError, match=r'universe 4: channel value \[7\] = 300'):
        decode.universe_buffer([0] * 7 + [300], 'universe 4')
    with pytest.raises(decode.DMXInputError, match=r"\[0\] = 1.5"):
        decode.universe_buffer([1.5])
    with pytest.raises(decode.DMXInputError, match='513 channel values'):
        decode.universe_buffer([0] * 513)


def test10_capture_plot_addresses_match_the_mvr_xml():
    """capture_demo_show.mvr (76 fixtures, 6 universes): each fixture's first channel at its <Address>."""
    path = shared_file(STAGE_DIR, 'capture_demo_show.mvr')
    root = ET.fromstring(zipfile.ZipFile(path).read('GeneralSceneDescription.xml'))
    expected = {f.get('uuid'): universe_address(f.find('Addresses/Address').text) for f in root.iter('Fixture')}
    p = patch.read_patch(path)
    assert len(p.fixtures) == len(expected) == 76 and not p.skipped
    for fixture in p.fixtures:
        first = min(fixture.channels, key=lambda c: c.offsets[0])
        assert first.offsets[0] == 1
        assert (first.universe, first.addresses[0]) == expected[fixture.uuid], fixture.name


def test11_ispiiderx_cells_and_offsets_match_its_xml():
    """Robe iSpiiderX 'Mode 4 - Full RGBW': every coarse offset the XML gives (a channel of a referenced
    geometry once per GeometryReference, shifted by its Break DMXOffset) and the stage reader's 20 beams."""
    path = shared_file(STAGE_DIR, 'robe_ispiiderx_description.xml')
    mode = 'Mode 4 - Full RGBW'
    root = ET.parse(path).getroot()
    node = next(m for m in root.iter('DMXMode') if m.get('Name') == mode)
    refs = {}
    for r in root.iter('GeometryReference'):
        refs.setdefault(r.get('Geometry'), []).append(
            {int(b.get('DMXBreak')): int(b.get('DMXOffset')) for b in r.iter('Break')})
    expected = []
    for c in node.iter('DMXChannel'):
        if not re.match(r'^\d', c.get('Offset') or ''):
            continue
        first = offsets(c)[0]
        brk = c.get('DMXBreak')
        for breaks in refs.get(c.get('Geometry'), [None]):
            if breaks is None:
                expected.append(first)
            else:
                key = max(breaks) if brk == 'Overwrite' else int(brk)
                expected.append(first + breaks.get(key, 1) - 1)
    gdtf = patch.read_gdtf(str(path), [mode])
    channels = patch.mode_channels(gdtf, mode)
    assert sorted(c.offsets[0] for c in channels) == sorted(expected)
    from mi_quadspot.stage import gdtf as stage_gdtf
    chains, _ = stage_gdtf.load_fixture_type(description=path).walk(mode)
    assert [label for label, _ in patch._beam_paths(gdtf, mode)] == [c.label for c in chains]
    assert len(chains) == 20


def test12_bad_fixtures_are_skipped_with_the_reason(tmp_path):
    """A GDTFSpec not in the archive, a GDTF that is not a zip, an unknown mode (the first mode, warned):
    the rest of the plot is patched."""
    fixtures = [('Ghost', '00000000-0000-0000-0000-000000000201', 'Missing.gdtf', [(0, '1.1')]),
                ('Broken', '00000000-0000-0000-0000-000000000202', 'Broken.gdtf', [(0, '1.10')])]
    children = ''.join(dmx_files.fixture_xml(n, u, s, a, i) for i, (n, u, s, a) in enumerate(fixtures))
    children += dmx_files.fixture_xml('Mover', '00000000-0000-0000-0000-000000000203', 'Test@Mover.gdtf',
                                      [(0, '1.20')], 2, mode='Nope')
    path = dmx_files.write_mvr(tmp_path / 'bad.mvr', children,
                               {'Broken.gdtf': b'not a zip', 'Test@Mover.gdtf': dmx_files.mover()})
    p = patch.read_patch(path)
    reasons = {s.fixture: s.reason for s in p.skipped}
    assert 'not in the archive' in reasons['Ghost'] and 'cannot read the GDTF' in reasons['Broken']
    (mover,) = p.fixtures
    assert mover.mode == 'Default' and "GDTFMode 'Nope'" in mover.warnings[0]
    assert [c.addresses[0] for c in mover.channels] == [20, 22, 24, 25]


def test13_a_value_below_every_function_has_none(tmp_path):
    """Zoom's only function starts at DMXFrom 10: DMX 5 has no function, physical None in the listing."""
    text = zipfile.ZipFile(io.BytesIO(dmx_files.mover())).read('description.xml').decode()
    text = text.replace('Attribute="Zoom" DMXFrom="0/1" Default="0/1"', 'Attribute="Zoom" DMXFrom="10/1" Default="10/1"')
    assert 'DMXFrom="10/1"' in text
    path = dmx_files.write_mvr(tmp_path / 'z.mvr', dmx_files.fixture_xml(
        'Mover', '00000000-0000-0000-0000-000000000301', 'M.gdtf', [(0, '1.1')], 0), {'M.gdtf': dmx_files.archive(text)})
    p = patch.read_patch(path)
    zoom = decode.Decoder(p).decode(buffers(u1={6: 5})).fixture(0)['Head']['Zoom']
    assert zoom.function is None and zoom.listing() == {'dmx': 5, 'physical': None, 'function': None, 'set': None}
    from mi_quadspot.dmx import light
    assert light.fixture_beams(p.fixtures[0], decode.Decoder(p).decode(buffers(u1={6: 5})).fixture(0))[0].zoom is None
