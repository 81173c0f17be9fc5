"""DMX snapshots and recordings (mi_quadspot.dmx.inputs): the file formats of docs/dmx.md, byte for byte.

References: the JSON and line formats as documented (module docstring and
docs/dmx.md), written here by hand; ``bytes.hex`` of the values written.
"""

import contextlib
import json

import numpy as np
import pytest

from mi_quadspot.dmx import inputs
from mi_quadspot.dmx.decode import DMXInputError


def test01_snapshot_pads_missing_channels_with_zero(tmp_path):
    """{"1": [0, 255, 7], "3": []}: universe 1 is 0, 255, 7 then 509 zeros; universe 3 all zero."""
    path = tmp_path / 'look.json'
    path.write_text(json.dumps({'1': [0, 255, 7], '3': []}))
    state = inputs.read_dmx(path).state_at(12.0)
    assert sorted(state) == [1, 3]
    assert state[1][:3].tolist() == [0, 255, 7] and not state[1][3:].any() and len(state[1]) == 512
    assert not state[3].any()


@pytest.mark.parametrize('data, message', [
    ({'1': [0, 256]}, r"universe 1: channel value \[1\] = 256 is not an integer 0-255"),
    ({'2': [0, 1, -3]}, r"universe 2: channel value \[2\] = -3"),
    ({'1': [0, 'x']}, r"\[1\] = 'x'"),
    ({'1': [True]}, r"\[0\] = True"),
    ({'0': [1]}, r"universe '0' is not a number 1-63999"),
    ({'one': [1]}, r"universe 'one'"),
    ({'1': [0] * 513}, '513 channel values'),
    ({'1': 5}, 'a list of channel values'),
    ([1, 2], 'a JSON object of universes'),
])
def test02_bad_snapshots_name_file_universe_index_and_value(tmp_path, data, message):
    """Every bad value is an error naming the file, the universe, the index and the value."""
    path = tmp_path / 'bad.json'
    path.write_text(json.dumps(data))
    with pytest.raises(DMXInputError, match=message) as error:
        inputs.read_dmx(path)
    assert 'bad.json' in str(error.value)


def test03_recording_round_trip_and_state_at(tmp_path):
    """Written lines are 't universe hex' after the signature; state_at(t) is the last line at or before t."""
    show = inputs.Recording()
    a, b = np.zeros(512, np.uint8), np.zeros(512, np.uint8)
    a[0], b[0], b[511] = 10, 20, 255
    show.add(0.0, 1, a)
    show.add(0.5, 2, a)
    show.add(1.0, 1, b)
    path = tmp_path / 'show.dmx'
    show.write(path, 'source test')
    lines = path.read_text().splitlines()
    assert lines[0] == '# quadspot-dmx 1' and lines[1] == '# source test'
    assert lines[2] == '0.000000 1 ' + bytes(a).hex() and lines[4] == '1.000000 1 ' + bytes(b).hex()
    back = inputs.read_dmx(path)
    assert back.universes == [1, 2] and back.duration == 1.0
    assert 2 not in back.state_at(0.4) and back.state_at(0.4)[1][0] == 10
    assert back.state_at(0.99)[1][0] == 10 and back.state_at(1.0)[1][0] == 20
    assert back.state_at(5.0)[1][511] == 255 and back.state_at(5.0)[2][0] == 10
    assert [t for t, _ in inputs.frames(back, fps=4)] == [0.0, 0.25, 0.5, 0.75, 1.0]


def test04_short_lines_pad_with_zero(tmp_path):
    """A line with 3 values (6 hex digits) is those 3 channels and 509 zeros."""
    path = tmp_path / 'short.dmx'
    path.write_text('# quadspot-dmx 1\n0.1 7 ff0010\n')
    state = inputs.read_dmx(path).state_at(0.1)[7]
    assert state[:3].tolist() == [255, 0, 16] and not state[3:].any()


@pytest.mark.parametrize('body, message', [
    ('0.0 1 zz', r"line 2: universe 1: channel value \[0\] = 'zz' is not two hex digits"),
    ('0.0 1 0', r'line 2: 1 hex digits'),
    ('0.0 1 ' + '00' * 513, r'line 2: 1026 hex digits'),
    ('0.5 1 00\n0.2 1 00', r"line 3: time '0.2' is not a number at or after the previous line"),
    ('nan 1 00', r"line 2: time 'nan'"),
    ('0.0 0 00', r"line 2: universe '0'"),
    ('0.0 1', r'line 2: expected "t universe hex", found 2 fields'),
])
def test05_bad_recordings_name_the_line(tmp_path, body, message):
    """Bad lines are errors naming the file and the line, and the universe, index and value where one is."""
    path = tmp_path / 'bad.dmx'
    path.write_text('# quadspot-dmx 1\n' + body + '\n')
    with pytest.raises(DMXInputError, match=message):
        inputs.read_dmx(path)


def test06_the_streaming_writer_writes_what_the_reader_reads(tmp_path):
    """RecordingWriter (what ``dmx record`` uses live): lines as they come, read back by read_dmx; a time
    before the last line is refused."""
    path = tmp_path / 'live.dmx'
    with contextlib.closing(inputs.RecordingWriter(path, 'source test')) as out:
        out.add(0.0, 2, [1, 2])
        out.add(0.25, 1, bytes([9] * 512))
        with pytest.raises(DMXInputError, match='before the last line'):
            out.add(0.1, 1, [0])
    assert (out.lines, out.universes, out.duration) == (2, [1, 2], 0.25)
    back = inputs.read_dmx(path)
    assert back.state_at(0.3)[2][:3].tolist() == [1, 2, 0] and back.state_at(0.3)[1][511] == 9
    assert 1 not in back.state_at(0.2)
