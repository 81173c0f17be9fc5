"""``quadspot live`` as a user runs it: one subprocess on the test plot, on 127.0.0.1, driven by sACN.

References: the page's own files read from the package folder (what ``/``
must serve, and nothing else); the snapshot reader's error for the same bad
JSON (what ``POST /dmx`` must answer); the sACN packets of the ``sacn``
package, sent over 127.0.0.1 (the fixture table must show their dimmer, the
image must brighten from black); the OpenEXR package reading ``/frame.exr``
back against ``/frame.png`` (the sRGB curve of IEC 61966-2-1 written here);
a socket bound to the ports after Ctrl-C (they must be free). Every test is
bounded in time; the server is stopped by the last test, or by the fixture.
"""

import http.client
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import dmx_files
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
STATIC = ROOT / 'mi_quadspot' / 'live' / 'static'


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


class Live:
    """The ``quadspot live`` subprocess: its HTTP port, its sACN port, its output."""

    def __init__(self, plot, folder):
        self.dmx_port = free_udp_port()
        self.log = open(folder / 'live.err', 'w+')
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', ''))
        self.process = subprocess.Popen(
            [sys.executable, '-m', 'mi_quadspot', 'live', str(plot), '--sacn', '1-3', '--dmx-port',
             str(self.dmx_port), '--port', '0', '--resolution', '32x24', '--spp-per-pass', '2',
             '--max-spp', '512'], stdout=subprocess.PIPE, stderr=self.log, text=True, env=env, cwd=folder)
        self.lines = []
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = self.process.stdout.readline()
            if not line:
                break
            self.lines.append(line)
            if line.startswith('quadspot live: DMX:'):
                break
        match = re.search(r'http://127\.0\.0\.1:(\d+)/', ''.join(self.lines))
        assert match, (self.lines, self.stderr())
        self.port = int(match[1])
        self.sequence = 0

    def stderr(self):
        self.log.seek(0)
        return self.log.read()

    def request(self, method, path, body=None, headers=None, timeout=30):
        connection = http.client.HTTPConnection('127.0.0.1', self.port, timeout=timeout)
        try:
            connection.request(method, path, body=body, headers=headers or {})
            response = connection.getresponse()
            return response.status, dict(response.getheaders()), response.read()
        finally:
            connection.close()

    def state(self):
        status, _, body = self.request('GET', '/state.json')
        assert status == 200
        return json.loads(body)

    def send(self, values, universe=1):
        """One sACN packet (the sacn package's DataPacket) to the view over 127.0.0.1."""
        self.sequence = self.sequence % 255 + 1
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
            out.sendto(dmx_files.sacn_bytes(universe, values, sequence=self.sequence), ('127.0.0.1', self.dmx_port))

    def wait(self, predicate, seconds=60, what='the state'):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            state = self.state()
            if predicate(state):
                return state
            time.sleep(0.05)
        raise AssertionError(f'{what} not reached within {seconds} s: {self.state()}')

    def stop(self):
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(10)
        self.log.close()


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    folder = tmp_path_factory.mktemp('live')
    plot, _ = dmx_files.write_plot(folder / 'plot.mvr')
    server = Live(plot, folder)
    try:
        server.wait(lambda s: s['frame'] > 0, 120, 'the first frame')
        yield server
    finally:
        server.stop()


def mover(state):
    return next(f for f in state['fixtures'] if f['name'] == 'Mover 1')


def png_mean(body):
    import io
    from PIL import Image
    return float(np.asarray(Image.open(io.BytesIO(body)).convert('RGB'), dtype=np.float64).mean())


#: Universe 1 of the test plot: the mover centred (pan/tilt 16-bit 0x8000), zoom 255, dimmer (address 5).
def mover_values(dimmer):
    return [128, 0, 128, 0, dimmer, 255]


@pytest.mark.parametrize('argv, words', [
    (['--loop'], '--loop repeats a --replay show'),
    (['--port', '70000'], '--port 70000: must be 0-65535'),
    (['--bind', 'localhost:80'], "--bind 'localhost:80': an IPv4 address"),
    (['--resolution', '0x10'], "--resolution '0x10'"),
    (['--spp-per-pass', '8', '--max-spp', '4'], '--max-spp 4: must be at least --spp-per-pass (8)'),
    (['--haze', '-1'], '--haze -1.0'),
    (['--exposure', '40'], '--exposure 40.0: a number of stops from -20 to 20'),
    (['--sacn', '0'], "--sacn '0': 0 is outside 1-63999"),
    (['--preview-scale', '1'], "--preview-scale = 1.0: the film's width and height over the preview's"),
])
def test00_bad_options_are_one_line_errors(tmp_path, capsys, argv, words):
    """Each bad option: exit code 2 and one line ``quadspot: error:`` naming the option, the value and what
    is allowed, before anything loads (no server, no Mitsuba scene)."""
    from mi_quadspot import cli
    plot, _ = dmx_files.write_plot(tmp_path / 'plot.mvr')
    assert cli.main(['live', str(plot)] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('quadspot: error:') and words in err[0], err


def test00_a_mitsuba_scene_takes_no_dmx(tmp_path, capsys):
    """``quadspot live SCENE.xml --sacn 1``: an XML scene has no patch; the error says to give the plot."""
    from mi_quadspot import cli
    scene = tmp_path / 'scene.xml'
    scene.write_text('<scene version="3.0.0"/>')
    assert cli.main(['live', str(scene), '--sacn', '1']) == 2
    assert 'has no DMX patch; give the .mvr plot' in capsys.readouterr().err


def test01_serves_the_page_and_says_where(live):
    """``/`` is the package's index.html byte for byte, ``/static/live.js`` its script; the start line names
    the URL and that it is bound to 127.0.0.1 only."""
    assert 'bound to 127.0.0.1' in live.lines[0]
    status, headers, body = live.request('GET', '/')
    assert status == 200 and body == (STATIC / 'index.html').read_bytes()
    assert headers['Content-Type'].startswith('text/html')
    status, _, body = live.request('GET', '/static/live.js')
    assert status == 200 and body == (STATIC / 'live.js').read_bytes()


def test02_state_json_has_the_issues_keys(live):
    """``/state.json``: the issue's keys, the plot's seven beams in the table, strict JSON."""
    state = live.state()
    assert {'frame', 'spp', 'dmx_frames', 'dropped_packets', 'latency_ms', 'recompiles', 'fixtures'} <= set(state)
    assert len(state['fixtures']) == 7 and state['resolution'] == [32, 24]
    assert set(state['fixtures'][0]) == {'name', 'dimmer', 'pan', 'tilt', 'zoom', 'rgb', 'gobo'}
    assert all(f['gobo'] is None for f in state['fixtures'])  # every Gobo1 at 0: the spot's open slot
    assert isinstance(state['preview'], bool)   # quadspot live --preview (the default): the frame's flag


def test03_sacn_dimmer_brightens_the_frame(live):
    """sACN over 127.0.0.1: the mover at dimmer 0, then 255. The table shows dimmer 0 then 1 (GDTF: 255 is
    PhysicalTo), /frame.png is black, then lit; the latency of the change is reported; after 200
    more identical packets (a console's refresh) the mean keeps converging (no restart)."""
    live.send(mover_values(0))
    dark = live.wait(lambda s: mover(s)['dimmer'] == 0.0 and s['spp'] >= 2, 30, 'dimmer 0')
    status, _, body = live.request('GET', '/frame.png')
    assert status == 200 and png_mean(body) < 1.0
    before = dark['dmx_frames']
    live.send(mover_values(255))
    lit = live.wait(lambda s: mover(s)['dimmer'] == 1.0 and s['dmx_frames'] > before, 30, 'dimmer 255')
    assert lit['latency_ms'] is not None and 0 < lit['latency_ms'] < 30000
    status, headers, body = live.request('GET', '/frame.png')
    assert status == 200 and png_mean(body) > 5.0, png_mean(body)
    applied = live.wait(lambda s: s['spp'] >= 8, 30, '8 spp')['dmx_frames']
    for _ in range(200):
        live.send(mover_values(255))
    time.sleep(0.5)
    state = live.state()
    assert state['dmx_frames'] == applied and state['spp'] >= 8


def test04_a_flood_of_sacn_never_queues_work(live):
    """2000 sACN packets, each a different dimmer, as fast as the loopback takes them, then the console's
    next frame (dimmer 255): the view shows dimmer 1 within 10 s having applied fewer than 200 states (a
    queue would render 2000 passes first), and has read at most the 2001 packets sent."""
    before = live.state()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as out:
        for k in range(2000):
            live.sequence = live.sequence % 255 + 1
            out.sendto(dmx_files.sacn_bytes(1, mover_values(k % 200), sequence=live.sequence),
                       ('127.0.0.1', live.dmx_port))
    time.sleep(0.2)
    sent = time.monotonic()
    live.send(mover_values(255))
    after = live.wait(lambda s: mover(s)['dimmer'] == 1.0 and s['spp'] >= 2, 30, 'dimmer 255 after the flood')
    shown = time.monotonic() - sent
    applied = after['dmx_frames'] - before['dmx_frames']
    assert applied < 200 and shown < 10, (applied, shown)  # a queue of 2000 states: 2000 passes first
    assert after['packets'] - before['packets'] <= 2001 and after['frame'] > before['frame']


def test05_frame_exr_is_the_linear_image_of_frame_png(live):
    """``/frame.exr`` read with OpenEXR: finite, non-negative, and its sRGB encoding (IEC 61966-2-1, written
    here) at exposure +1 EV equals ``/frame.png?exposure=1`` of the same frame within one 8-bit step."""
    import io
    import OpenEXR
    from PIL import Image
    for _ in range(20):  # the same frame number in both answers (the view renders on)
        _, h1, exr_body = live.request('GET', '/frame.exr')
        _, h2, png_body = live.request('GET', '/frame.png?exposure=1')
        if h1['X-Frame'] == h2['X-Frame']:
            break
    assert h1['X-Frame'] == h2['X-Frame']
    with tempfile.NamedTemporaryFile(suffix='.exr') as handle:
        handle.write(exr_body)
        handle.flush()
        with OpenEXR.File(handle.name) as f:
            linear = np.array(f.channels()['RGB'].pixels, dtype=np.float64)
    assert linear.shape == (24, 32, 3) and np.isfinite(linear).all() and linear.min() >= 0
    x = np.clip(linear * 2.0, 0, 1)
    srgb = np.round(255 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055))
    png = np.asarray(Image.open(io.BytesIO(png_body)).convert('RGB'), dtype=np.float64)
    assert np.max(np.abs(png - srgb)) <= 1.0


def test06_post_dmx_sets_the_state_and_refuses_bad_snapshots(live, tmp_path):
    """``POST /dmx`` with a snapshot sets the dimmer (the table shows 128/255); a bad value gets the
    snapshot reader's error for the same JSON in a file (400); not JSON 400; another content type 415;
    a body over the limit 413; ``GET /dmx`` 405; the server answers on after each."""
    from mi_quadspot.dmx.decode import DMXInputError
    from mi_quadspot.dmx.inputs import read_snapshot
    from mi_quadspot.live.server import MAX_BODY
    json_type = {'Content-Type': 'application/json'}
    status, _, body = live.request('POST', '/dmx', json.dumps({'1': mover_values(128)}), json_type)
    assert status == 200 and json.loads(body)['changed'] is True
    live.wait(lambda s: abs(mover(s)['dimmer'] - 128 / 255) < 1e-4, 30, 'dimmer 128')
    # The spot's Gobo1 at 20: slot 'Star' (tests/dmx_files.py), its image's name in the table.
    assert live.request('POST', '/dmx', json.dumps({'3': [0, 0, 0, 0, 20, 0, 0, 40, 255]}), json_type)[0] == 200
    spot = lambda s: next(f for f in s['fixtures'] if f['name'] == 'Spot 1')  # noqa: E731
    live.wait(lambda s: str(spot(s)['gobo']).startswith('star'), 30, 'the Star gobo in the table')
    bad = '{"1": [0, 999]}'
    (tmp_path / 'bad.json').write_text(bad)
    with pytest.raises(DMXInputError) as expected:
        read_snapshot(tmp_path / 'bad.json')
    status, _, body = live.request('POST', '/dmx', bad, json_type)
    assert status == 400 and str(expected.value).split(': ', 1)[1] in json.loads(body)['error']
    for payload, headers, code in (('{"1": [', json_type, 400), ('[1, 2]', json_type, 400),
                                   ('{"0": [1]}', json_type, 400), (b'\xff\xfe', json_type, 400),
                                   ('{"1": [1]}', {'Content-Type': 'text/plain'}, 415),
                                   ('{"1": [' + '0,' * MAX_BODY + '0]}', json_type, 413)):
        status, _, body = live.request('POST', '/dmx', payload, headers)
        assert status == code and 'error' in json.loads(body), (payload[:20], status, body[:200])
    status, headers, _ = live.request('GET', '/dmx')
    assert status == 405 and 'POST' in headers['Allow']
    assert live.state()['frame'] > 0


@pytest.mark.parametrize('path', ['/static/../server.py', '/static/%2e%2e/server.py', '/static/%2e%2e%2fserver.py',
                                  '/static/..%2f..%2f__init__.py', '/../../../../etc/passwd', '//etc/passwd',
                                  '/static//etc/passwd', '/static/%2fetc%2fpasswd', '/etc/passwd',
                                  '/static/index.html%00.js', '/static/', '/static/.', '/static/live.js/..',
                                  'http://127.0.0.1/../../etc/passwd'])
def test07_no_url_reaches_a_file_outside_the_page(live, path):
    """Traversal (``..``, ``%2e%2e``, encoded slashes), absolute paths, NUL: a 4xx, and never a byte of the
    package's Python files or of /etc/passwd."""
    status, _, body = live.request('GET', path)
    assert 400 <= status < 500, (path, status)
    secret = [p.read_bytes()[:64] for p in (ROOT / 'mi_quadspot' / 'live').glob('*.py')]
    assert not any(s in body for s in secret) and b'root:' not in body


def test08_malformed_requests_are_4xx_and_the_server_lives_on(live):
    """A bad exposure is a 400 naming the allowed range; another Host than the loopback a 403 (DNS
    rebinding); a POST /dmx or a WebSocket from another site's page (its Origin) a 403, from the view's own
    page a 200; bytes that are no HTTP a 400; a WebSocket message that is no ``{"exposure": EV}`` an error
    message, the socket kept; then /state.json still answers."""
    for query in ('abc', 'nan', '1e9', '-inf', ''):
        status, _, body = live.request('GET', f'/frame.png?exposure={query}')
        assert status == 400 and '-20 to 20' in json.loads(body)['error'], query
    status, _, _ = live.request('GET', '/state.json', headers={'Host': 'attacker.example:80'})
    assert status == 403
    evil = {'Origin': 'http://attacker.example', 'Content-Type': 'application/json'}
    status, _, _ = live.request('POST', '/dmx', '{"1": [255]}', evil)
    assert status == 403
    status, _, _ = live.request('GET', '/ws', headers={'Origin': 'http://attacker.example', 'Upgrade': 'websocket',
                                                      'Connection': 'Upgrade', 'Sec-WebSocket-Version': '13',
                                                      'Sec-WebSocket-Key': 'dGhlIHNhbXBsZSBub25jZQ=='})
    assert status == 403
    own = {'Origin': f'http://127.0.0.1:{live.port}', 'Content-Type': 'application/json'}
    assert live.request('POST', '/dmx', json.dumps({'1': mover_values(128)}), own)[0] == 200
    with socket.create_connection(('127.0.0.1', live.port), timeout=10) as raw:
        raw.sendall(b'\x16\x03\x01\x02\x00garbage\r\n\r\n')
        assert re.match(rb'HTTP/1\.[01] 400 ', raw.recv(64))
    import asyncio

    import aiohttp

    async def talk():
        async with aiohttp.ClientSession() as session:
            async with session.ws_connect(f'http://127.0.0.1:{live.port}/ws') as ws:
                first = json.loads((await ws.receive(timeout=10)).data)
                await ws.send_str('{"exposure": "bright"}')
                while True:
                    answer = json.loads((await ws.receive(timeout=10)).data)
                    if 'error' in answer and answer.get('frame') is None:
                        break
                await ws.send_str('{"exposure": 1.5}')
                while True:
                    pushed = json.loads((await ws.receive(timeout=10)).data)
                    if pushed.get('exposure') == 1.5:
                        return first, answer, pushed
    first, answer, pushed = asyncio.run(asyncio.wait_for(talk(), 30))
    assert first['frame'] > 0 and 'exposure' in answer['error'] and pushed['exposure'] == 1.5
    assert live.state()['exposure'] == 1.5


def chromium():
    """The driver of Debian's chromium (Selenium with the system's chromedriver: nothing downloaded)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    options = webdriver.ChromeOptions()
    options.binary_location = '/usr/bin/chromium'
    profile = tempfile.mkdtemp(prefix='quadspot_chromium_')
    for flag in ('--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
                 '--disable-background-networking', '--disable-component-update', '--disable-sync',
                 '--disable-dev-shm-usage', f'--user-data-dir={profile}'):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service('/usr/bin/chromedriver'), options=options), profile


#: The page's image, read back through a canvas: the mean of its 8-bit RGB values (-1 before it loaded).
IMAGE_MEAN = """
const img = document.getElementById('frame');
if (!img.complete || !img.naturalWidth) return -1;
const c = document.createElement('canvas'); c.width = img.naturalWidth; c.height = img.naturalHeight;
const g = c.getContext('2d'); g.drawImage(img, 0, 0);
const d = g.getImageData(0, 0, c.width, c.height).data; let s = 0;
for (let i = 0; i < d.length; i += 4) s += d[i] + d[i + 1] + d[i + 2];
return s / (3 * c.width * c.height);
"""

#: The fixture table's dimmer cell of one fixture ('' while the row is missing).
DIMMER = """
const row = [...document.querySelectorAll('#fixtures tbody tr')].find(r => r.dataset.name === arguments[0]);
return row ? row.querySelector('.dimmer').textContent : '';
"""


@pytest.mark.skipif(not (shutil.which('chromium') or os.path.exists('/usr/bin/chromium'))
                    or not os.path.exists('/usr/bin/chromedriver'),
                    reason='Debian chromium and chromium-driver are not installed (scripts/setup.sh installs them)')
def test09_the_page_in_chromium_follows_sacn(live):
    """Headless Chromium opens the page; sACN takes the mover from dimmer 0 to 255; within 20 s, pushed
    over the WebSocket (the page has no polling loop), the page's image brightens (its pixels read through
    a canvas) and its table shows dimmer 1.000."""
    pytest.importorskip('selenium')
    driver, profile = chromium()
    try:
        driver.set_page_load_timeout(30)
        driver.set_script_timeout(10)
        live.send(mover_values(0))
        live.wait(lambda s: mover(s)['dimmer'] == 0.0, 30, 'dimmer 0')
        driver.get(f'http://127.0.0.1:{live.port}/')

        def until(check, seconds, what):
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                value = check()
                if value is not None:
                    return value
                time.sleep(0.1)
            raise AssertionError(f'{what} not shown within {seconds} s; page: {driver.page_source[:2000]}')

        until(lambda: True if driver.execute_script(DIMMER, 'Mover 1') == '0.000' else None, 20, 'dimmer 0.000')
        dark = until(lambda: (lambda v: v if v >= 0 else None)(driver.execute_script(IMAGE_MEAN)), 20, 'an image')
        live.send(mover_values(255))
        started = time.monotonic()
        until(lambda: True if driver.execute_script(DIMMER, 'Mover 1') == '1.000' else None, 20, 'dimmer 1.000')
        bright = until(lambda: (lambda v: v if v > dark + 5 else None)(driver.execute_script(IMAGE_MEAN)), 20,
                       'a brighter image')
        assert bright > dark + 5 and time.monotonic() - started < 20
        assert 'setInterval' not in (STATIC / 'live.js').read_text()
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def test10_ctrl_c_exits_0_and_frees_the_ports(live):
    """SIGINT: exit code 0 within 30 s; nothing listens on the HTTP port any more (a connection is refused)
    and a new server can listen on it (SO_REUSEADDR, as servers bind: closed connections may sit in
    TIME_WAIT), and the sACN (UDP) port can be bound again."""
    live.process.send_signal(signal.SIGINT)
    assert live.process.wait(30) == 0, live.stderr()
    assert 'stopped after' in live.stderr()
    with pytest.raises(ConnectionRefusedError):
        socket.create_connection(('127.0.0.1', live.port), timeout=5).close()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as tcp:
        tcp.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        tcp.bind(('127.0.0.1', live.port))
        tcp.listen()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        udp.bind(('127.0.0.1', live.dmx_port))
