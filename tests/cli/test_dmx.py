"""``quadspot dmx`` (mi_quadspot.cli.dmx): the patch listing, beam values, recording from a capture, errors.

References: basic_fixture.mvr's GeneralSceneDescription.xml and its GDTF's
description.xml read here with ``zipfile``/``xml.etree``; the test plot of
tests/dmx_files.py; the recording format of docs/dmx.md.
"""

import io
import json
import xml.etree.ElementTree as ET
import zipfile

import dmx_files
import dpkt
from dmx_files import ethernet_udp, sacn_bytes

from mi_quadspot import cli
from references import STAGE_DIR, shared_file


def test01_info_json_lists_the_real_fixtures_channels(capsys):
    """basic_fixture.mvr: its one fixture at 1.1 in mode Default, the GDTF mode's channels with their offsets."""
    path = shared_file(STAGE_DIR, 'basic_fixture.mvr')
    archive = zipfile.ZipFile(path)
    scene = ET.fromstring(archive.read('GeneralSceneDescription.xml'))
    fixture = next(scene.iter('Fixture'))
    spec = fixture.find('GDTFSpec').text
    gdtf = zipfile.ZipFile(io.BytesIO(archive.read(spec if spec in archive.namelist() else spec + '.gdtf')))
    root = ET.fromstring(gdtf.read('description.xml'))
    mode = next(m for m in root.iter('DMXMode') if m.get('Name') == fixture.find('GDTFMode').text)
    expected = sorted((c.find('LogicalChannel').get('Attribute'), c.get('Offset')) for c in mode.iter('DMXChannel'))
    assert cli.main(['dmx', 'info', str(path), '--json']) == 0
    listing = json.loads(capsys.readouterr().out)
    (got,) = listing['fixtures']
    assert (got['uuid'], got['universe'], got['address'], got['mode']) == (fixture.get('uuid'), 1, 1, 'Default')
    assert sorted((c['attribute'], ','.join(map(str, c['offsets']))) for c in got['channels']) == expected


def test02_values_of_a_snapshot(tmp_path, capsys):
    """The test plot with the mover's pan at 0xFFFF and its dimmer at 255: pan 270 (PhysicalTo), level 1."""
    plot, _ = dmx_files.write_plot(tmp_path / 'plot.mvr')
    look = tmp_path / 'look.json'
    look.write_text(json.dumps({'1': [255, 255, 0, 0, 255], '2': [], '3': [0] * 7 + [40, 255]}))
    assert cli.main(['dmx', 'values', str(plot), str(look), '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    mover = out['fixtures'][0]
    assert mover['beams'][0]['pan'] == 270.0 and mover['beams'][0]['level'] == 1.0
    assert mover['channels']['Yoke.Pan']['dmx'] == 65535
    assert out['fixtures'][2]['beams'][0]['shutter'] == 'open' and out['warnings'] == []


def test03_record_from_a_capture(tmp_path, capsys):
    """``dmx record --pcap``: the capture's two sACN states in the recording, the stale one counted."""
    capture = tmp_path / 'c.pcap'
    with open(capture, 'wb') as out:
        writer = dpkt.pcap.Writer(out)
        for ts, seq, value in ((10.0, 1, 5), (10.5, 2, 6), (10.6, 2, 9)):
            writer.writepkt(ethernet_udp(sacn_bytes(4, [value], sequence=seq), 5568), ts=ts)
    show = tmp_path / 'show.dmx'
    assert cli.main(['dmx', 'record', '--pcap', str(capture), '-o', str(show)]) == 0
    assert 'stale_sequence 1' in capsys.readouterr().err
    lines = show.read_text().splitlines()
    assert lines[0] == '# quadspot-dmx 1'
    assert [line.split()[:2] for line in lines[2:]] == [['0.000000', '4'], ['0.500000', '4']]
    assert [int(line.split()[2][:2], 16) for line in lines[2:]] == [5, 6]


def test04_errors_are_one_line_exit_2(tmp_path, capsys):
    """A missing plot, a bad range, a bad snapshot: one line each, exit code 2."""
    bad = tmp_path / 'bad.json'
    bad.write_text('{"1": [0, 999]}')
    plot, _ = dmx_files.write_plot(tmp_path / 'plot.mvr')
    for argv, words in ((['dmx', 'info', str(tmp_path / 'none.mvr')], 'does not exist'),
                        (['dmx', 'record', '--artnet', '5-2', '-o', str(tmp_path / 'x.dmx')], 'outside 0-32767'),
                        (['dmx', 'values', str(plot), str(bad)], "channel value [1] = 999")):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('quadspot: error:') and words in err[0], err


def test05_live_record_streams_to_the_file(tmp_path, capsys):
    """``dmx record --sacn 3 --port P --seconds 0.6`` while a thread sends universe 3 (and 4, not asked for) over
    127.0.0.1: the file holds universe 3's states, the others are counted as unwanted."""
    import socket
    import threading
    import time
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:   # a free port on the loopback
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    done = threading.Event()

    def send():
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            seq = 0
            while not done.is_set():
                seq = seq % 255 + 1
                out.sendto(sacn_bytes(3, [seq], sequence=seq), ('127.0.0.1', port))
                out.sendto(sacn_bytes(4, [seq], sequence=seq), ('127.0.0.1', port))
                time.sleep(0.02)

    thread = threading.Thread(target=send)
    thread.start()
    try:
        show = tmp_path / 'live.dmx'
        assert cli.main(['dmx', 'record', '--sacn', '3', '--port', str(port), '--seconds', '0.6',
                         '-o', str(show)]) == 0
    finally:
        done.set()
        thread.join(2.0)
    err = capsys.readouterr().err
    lines = [line.split() for line in show.read_text().splitlines()[2:]]
    assert len(lines) > 2 and {u for _, u, _ in lines} == {'3'} and 'unwanted_universe' in err, (err, lines[:3])
