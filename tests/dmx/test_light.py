"""Beam values from DMX (mi_quadspot.dmx.light) against colour science and GDTF values written here.

References: CIE xyY -> XYZ (X = x Y / y, Z = (1 - x - y) Y / y) and IEC
61966-2-1's XYZ -> linear sRGB matrix, written in this file; the emitter,
wheel-slot and DMXProfile values read from the test GDTFs' XML with
``zipfile`` and ``xml.etree``; the Rec. 709 luminance weights.
"""

import io
import math
import xml.etree.ElementTree as ET
import zipfile

import dmx_files
import numpy as np
import pytest

from mi_quadspot.dmx import decode, light, patch


#: IEC 61966-2-1:1999, XYZ (D65) to linear sRGB.
IEC_XYZ_TO_SRGB = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415], [0.0557, -0.2040, 1.0570]])


REC709 = np.array([0.2126, 0.7152, 0.0722])


def xyY_to_XYZ(x, y, Y):
    return np.array([x * Y / y, Y, (1 - x - y) * Y / y])


def unit_luminance(rgb):
    rgb = np.asarray(rgb, dtype=float)
    return rgb / (REC709 @ rgb)


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    path, gdtfs = dmx_files.write_plot(tmp_path_factory.mktemp('dmxlight') / 'plot.mvr')
    p = patch.read_patch(path)
    return p, decode.Decoder(p), gdtfs


def beams(rig, index, **universes):
    p, decoder, _ = rig
    data = {u: np.zeros(512, dtype=np.uint8) for u in (1, 2, 3)}
    for key, values in universes.items():
        for address, value in values.items():
            data[int(key[1:])][address - 1] = value
    fixture = p.fixtures[index]
    return light.fixture_beams(fixture, decoder.decode(data).fixture(index))


def xml_root(gdtfs, spec):
    return ET.fromstring(zipfile.ZipFile(io.BytesIO(gdtfs[spec])).read('description.xml'))


def test01_rgbw_mix_is_the_emitters_xyz_sum_in_srgb(rig):
    """Wash R, G, B, W at 200, 90, 30, 128: sum of w_i XYZ(emitter_i xyY from the XML) through IEC's matrix."""
    _, _, gdtfs = rig
    emitters = {e.get('Name'): [float(v) for v in e.get('Color').split(',')]
                for e in xml_root(gdtfs, 'Test@Wash.gdtf').iter('Emitter')}
    levels = {'Red': 200, 'Green': 90, 'Blue': 30, 'White': 128}
    b, = beams(rig, 1, u1={20: 255, 21: 255, 22: 200, 23: 90, 24: 30, 25: 128})
    mix = sum(levels[n] / 255 * xyY_to_XYZ(*emitters[n]) for n in levels)
    expected = unit_luminance(IEC_XYZ_TO_SRGB @ mix)
    assert np.max(np.abs(np.array(b.rgb) - expected)) < 2e-3, (b.rgb, expected)
    full = sum(xyY_to_XYZ(*emitters[n])[1] for n in levels)
    assert abs(b.color_level - mix[1] / full) < 1e-9
    assert abs(b.dimmer - 1.0) < 1e-12 and b.shutter == 'open'


def test02_dmx_profile_dimmer_curve(rig):
    """The wash's 16-bit dimmer with DMXProfile 'Square' (CFC2 = 1 from the XML): dimmer = x^2, x = v / 65535."""
    _, _, gdtfs = rig
    point = next(xml_root(gdtfs, 'Test@Wash.gdtf').iter('Point'))
    for coarse, fine in ((0x80, 0x00), (0x40, 0x10), (0xFF, 0xFF)):
        x = (coarse * 256 + fine) / 65535
        b, = beams(rig, 1, u1={20: coarse, 21: fine, 25: 255})
        assert abs(b.dimmer - float(point.get('CFC2')) * x ** 2) < 1e-12, (coarse, fine)


def test03_piecewise_physical_is_a_dimmer_curve(rig):
    """The spot's two Dimmer functions (0-127: 0-0.25, 128-255: 0.25-1): linear in each piece."""
    for value, expected in ((0, 0.0), (64, 64 / 127 * 0.25), (128, 0.25), (200, 0.25 + 72 / 127 * 0.75)):
        b, = beams(rig, 2, u3={9: value, 8: 40})
        assert abs(b.dimmer - expected) < 1e-12, value


def test04_cmy_and_the_colour_wheel_filter_the_source(rig):
    """Cyan at full: transmittance (0, 1, 1), level = 0.7152 + 0.0722; the wheel's 'Red' slot: IEC of its xyY."""
    b, = beams(rig, 2, u3={1: 255, 8: 40, 9: 255})
    assert np.max(np.abs(np.array(b.rgb) - unit_luminance([0, 1, 1]))) < 1e-3
    assert abs(b.color_level - (REC709[1] + REC709[2])) < 1e-4
    _, _, gdtfs = rig
    slot = next(s for s in xml_root(gdtfs, 'Test@Spot.gdtf').iter('Slot') if s.get('Name') == 'Red')
    x, y, Y = (float(v) for v in slot.get('Color').split(','))
    b, = beams(rig, 2, u3={4: 25, 8: 40, 9: 255})
    t = IEC_XYZ_TO_SRGB @ xyY_to_XYZ(x, y, Y / 100)
    assert np.max(np.abs(np.array(b.rgb) - unit_luminance(t))) < 2e-3
    assert abs(b.color_level - Y / 100) < 2e-3


def test05_gobo_slot_image_and_rotation(rig):
    """Gobo1 at 15 under Control1 0 is slot 2 ('dots': wheels/dots.png in the archive); rotation physical."""
    p, _, _ = rig
    b, = beams(rig, 2, u3={5: 15, 6: 255, 8: 40, 9: 255})
    assert b.gobo == 'dots.png'
    assert p.fixtures[2].type.media(b.gobo) == dmx_files.gobo_png('dots')
    assert abs(b.gobo_rotation_speed - 120.0) < 1e-9
    b, = beams(rig, 2, u3={5: 15, 10: 200, 8: 40, 9: 255})
    assert b.gobo is None and any('Gobo1WheelSpin' in w for w in b.warnings)


def test06_shutter_open_closed_strobe_and_iris(rig):
    """Shutter1 10: closed (duty 0), 40: open, 100: strobe at 1 + 36/159 * 19 Hz (duty 0.5, warned);
    Iris 255: PhysicalTo 0.2 of PhysicalFrom 1; its cutoff angle 2 atan(0.2 tan(8 deg))."""
    assert beams(rig, 2, u3={8: 10, 9: 255})[0].shutter == 'closed'
    assert beams(rig, 2, u3={8: 10, 9: 255})[0].level == 0.0
    assert beams(rig, 2, u3={8: 40, 9: 255})[0].shutter == 'open'
    b, = beams(rig, 2, u3={8: 100, 9: 255, 7: 255})
    assert b.shutter == 'strobe' and b.shutter_duty == 0.5 and any('strobe' in w for w in b.warnings)
    assert abs(b.strobe_hz - (1 + 36 / 159 * 19)) < 1e-9
    assert abs(b.iris - 0.2) < 1e-12
    cutoff = light.iris_cutoff_angle(16.0, b.iris)
    assert abs(cutoff - math.degrees(2 * math.atan(0.2 * math.tan(math.radians(8))))) < 1e-12


def test07_pan_tilt_zoom_in_degrees_and_unrendered_listed_once(rig):
    """Mover: pan 16 bit 0x8000 of -270..270, zoom 128 of 10..40; the spot lists Frost1 and Prism1."""
    b, = beams(rig, 0, u1={1: 0x80, 2: 0x00, 5: 255, 6: 128})
    assert abs(b.pan - (-270 + 32768 / 65535 * 540)) < 1e-9
    assert abs(b.zoom - (10 + 128 / 255 * 30)) < 1e-9
    assert np.max(np.abs(np.array(b.rgb) - unit_luminance([1, 1, 1]))) < 1e-4  # no colour channel: the lamp's
    b, = beams(rig, 2, u3={8: 40, 9: 255})
    assert b.unrendered == ['Frost1', 'Prism1']


def test08_cells_multiply_the_master_dimmer(rig):
    """Bar: master 1.100 at 128, cell 2's dimmer 255 and red 255: dimmer 128/255, rgb the sRGB red primary."""
    cells = beams(rig, 3, u1={100: 128}, u2={5: 255, 6: 255, 1: 51})
    assert abs(cells[1].dimmer - 128 / 255) < 1e-12
    assert abs(cells[0].dimmer - 128 / 255 * 51 / 255) < 1e-12
    red = IEC_XYZ_TO_SRGB @ xyY_to_XYZ(0.64, 0.33, 0.2126)
    assert np.max(np.abs(np.array(cells[1].rgb) - unit_luminance(red))) < 2e-3
    assert cells[2].dimmer == 0.0 and cells[2].color_level == 0.0


def test09_cto_is_a_mired_shift():
    """CTO at full on a 5600 K lamp: the ratio of Planck colours 3200 K / 5600 K (mired 1e6/T), luminance 1."""
    from mi_quadspot.stage import light as stage_light
    target = 1e6 / (1e6 / 5600 + (1e6 / 3200 - 1e6 / 5600))
    assert abs(target - 3200) < 1e-6
    a, _ = stage_light.blackbody_rgb(5600.0)
    c, _ = stage_light.blackbody_rgb(3200.0)
    got = light._ct_filter(1e6 / (1e6 / 5600 + light.MIRED_CTO), 5600.0)
    assert np.max(np.abs(got - unit_luminance(c / a))) < 1e-3  # Rec. 709 weights to 4 digits


def ispiiderx_plot(path, modes):
    """An MVR with one Robe iSpiiderX (the shared description.xml zipped as its GDTF) per mode, 1.1 upwards."""
    from references import STAGE_DIR, shared_file
    description = shared_file(STAGE_DIR, 'robe_ispiiderx_description.xml').read_text(encoding='utf-8')
    fixtures = [(f'Spiider {i}', f'00000000-0000-0000-0000-0000000002{i:02d}', 'Robe@iSpiiderX.gdtf',
                 [(0, f'{i + 1}.1')]) for i in range(len(modes))]
    children = ''.join(dmx_files.fixture_xml(n, u, s, a, i, mode=m) for i, ((n, u, s, a), m)
                       in enumerate(zip(fixtures, modes)))
    return dmx_files.write_mvr(path, children, {'Robe@iSpiiderX.gdtf': dmx_files.archive(description)})


def test10_the_compiled_program_equals_the_listing(rig, tmp_path):
    """BeamProgram.evaluate (every beam at once) against fixture_beams (per fixture) on 25 random frames of the
    test plot and of two iSpiiderX modes (20 beams each): same dimmer, colour, aim, gobo, shutter, iris."""
    spiider = ispiiderx_plot(tmp_path / 'spiider.mvr', ['Mode 10 - Pattern full RGBW', 'Mode 4 - Full RGBW'])
    rng = np.random.default_rng(7)
    for p in (rig[0], patch.read_patch(spiider)):
        decoder = decode.Decoder(p)
        program = light.BeamProgram(decoder)
        assert program.n == sum(len(f.beams) for f in p.fixtures) > 0
        for _ in range(25):
            frame = decoder.decode({u: rng.integers(0, 256, 512, dtype=np.uint8) for u in decoder.universes})
            got = program.evaluate(frame)
            expected = [b for i, f in enumerate(p.fixtures) for b in light.fixture_beams(f, frame.fixture(i))]
            for r, b in enumerate(expected):
                for key in ('dimmer', 'color_level', 'level', 'gobo_rotation', 'gobo_rotation_speed', 'iris'):
                    assert abs(got[key][r] - getattr(b, key)) < 1e-9, (key, r, got[key][r], getattr(b, key))
                assert np.max(np.abs(got['rgb'][r] - b.rgb)) < 1e-9, (r, got['rgb'][r], b.rgb)
                for key in ('pan', 'tilt', 'zoom', 'strobe_hz'):
                    want = getattr(b, key)
                    assert (np.isnan(got[key][r]) if want is None else abs(got[key][r] - want) < 1e-9), key
                assert program.SHUTTER[got['shutter'][r]] == b.shutter
                assert (program.gobos[got['gobo'][r]] if got['gobo'][r] >= 0 else None) == b.gobo


def test11_stage_beams_get_their_rows_and_values(rig, tmp_path):
    """read_mvr's StageBeams of the test plot map one to one to program rows (the bar's four 'Pixel' cells in
    order); mover dimmer 128: power_W * 128/255, half of 255's to 1/255; zoom 255: beam 40 degrees, field
    40 * 20/15 (the GDTF's ratio), power unchanged (flux kept); spot iris 255: cutoff 2 atan(0.2 tan(field/2))."""
    from mi_quadspot.stage import read_mvr
    p, decoder, _ = rig
    path, _ = dmx_files.write_plot(tmp_path / 'plot.mvr')
    plot = read_mvr(path, load_geometry=False)
    program = light.BeamProgram(decoder)
    binding = light.StageBinding(program, plot.beams)
    rows = binding.rows
    assert sorted(rows.tolist()) == list(range(len(plot.beams))) == list(range(program.n))
    for b, r in zip(plot.beams, rows):
        fi, k = program.beams[r]
        assert p.fixtures[fi].uuid == b.uuid and p.fixtures[fi].beams[k][0] == b.beam
    cells = [r for b, r in zip(plot.beams, rows) if b.fixture == 'Bar 1']
    assert [program.beams[r][1] for r in cells] == [0, 1, 2, 3]
    data = {u: np.zeros(512, np.uint8) for u in (1, 2, 3)}
    data[1][4], data[1][5] = 128, 255           # mover dimmer, zoom
    data[3][6], data[3][7], data[3][8] = 255, 40, 255     # spot iris, shutter open, dimmer
    got = binding.values(program.evaluate(decoder.decode(data)))
    mover, spot = plot.beams[0], plot.beams[2]
    assert abs(got['power_W'][0] - mover.power_W * 128 / 255) < 1e-12
    assert abs(got['beam_angle'][0] - 40) < 1e-12 and abs(got['field_angle'][0] - 40 * 20 / 15) < 1e-9
    data[1][4] = 255
    full = binding.values(program.evaluate(decoder.decode(data)))
    assert abs(full['power_W'][0] - mover.power_W) < 1e-12
    assert abs(2 * got['power_W'][0] / full['power_W'][0] - 256 / 255) < 1e-12
    expected = math.degrees(2 * math.atan(0.2 * math.tan(math.radians(spot.field_angle / 2))))
    assert abs(got['cutoff_angle'][2] - expected) < 1e-9 and np.isnan(got['cutoff_angle'][0])
    assert np.max(np.abs(got['rgb'][2] - unit_luminance(spot.color))) < 1e-3   # the lamp, unfiltered
