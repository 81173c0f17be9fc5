"""``quadspot render`` (mi_quadspot.cli.render): EXR with metadata, PNG preview, passes, Ctrl-C, checks before the work.

References: the paper's worked example (Discussion: a 15 degree field angle gives a 9.8
degree beam angle) and its eq. 8; Warn's eq. 1 solved for the exponent by hand; Mitsuba's own
``mi.render`` of the same scene; the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's parser messages.
"""

import json
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from mi_quadspot import cli
from mi_quadspot.scene import render_passes
from references import ROOT
from support_cli import PYTHON, SCENES, assert_one_line_error


def read_exr(path):
    """Pixels and header of an EXR through the OpenEXR package itself (copied: closing the file empties them)."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        return np.array(f.channels()['RGB'].pixels), dict(f.header())


def srgb8(linear):
    """IEC 61966-2-1 sRGB encoding to 8 bits, written from the standard."""
    c = np.clip(linear, 0, 1)
    return np.round(255 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055))


def test_render_writes_exr_metadata_and_png(variant_llvm, tmp_path, capsys):
    """``render`` writes the image Mitsuba renders, with its metadata, and an sRGB PNG of it.

    Reference: ``mi.render`` of the same scene with the same seed and spp
    (one pass), read back with the OpenEXR package; the sRGB curve; the
    angles of the ``-D`` parameters given.
    """
    import mitsuba as mi
    out = tmp_path / 'plane.exr'
    argv = ['render', str(SCENES / 'plane.xml'), '-o', str(out), '--spp', '4', '--passes', '1',
            '--resolution', '24x16', '-D', 'profile=hard', '-D', 'field_angle=70']
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert 'rendering [' in err and '4/4 spp' in err, err
    pixels, header = read_exr(out)
    scene = mi.load_file(str(SCENES / 'plane.xml'), profile='hard', field_angle='70', resx='24', resy='16')
    expected = np.array(mi.render(scene, spp=4, seed=0))
    assert pixels.shape == (16, 24, 3), pixels.shape
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()
    assert np.max(np.abs(pixels - expected)) <= 1e-6 * expected.max(), np.max(np.abs(pixels - expected))
    assert header['quadspot:variant'] == 'llvm_ad_rgb', header
    assert header['quadspot:spp'] == '4' and header['quadspot:interrupted'] == 'false', header
    assert Path(header['quadspot:scene']) == (SCENES / 'plane.xml').resolve(), header
    assert json.loads(header['quadspot:parameters']) == {'profile': 'hard', 'field_angle': '70'}, header
    spot = header['quadspot:emitter.spot']
    assert 'profile=hard' in spot and 'field_angle=70' in spot and 'tau=' in spot, spot
    assert header['quadspot:resolution'] == '24x16', header
    png = out.with_suffix('.png')
    image = np.array(mi.Bitmap(str(png)))
    assert image.shape == (16, 24, 3) and image.dtype == np.uint8, (image.shape, image.dtype)
    assert np.max(np.abs(image.astype(float) - srgb8(pixels))) <= 1, 'PNG is not the sRGB of the EXR'


def test_passes_average_to_the_single_renders(variant_llvm, tmp_path):
    """Three passes give the spp-weighted mean of three renders with seeds 0, 1, 2.

    Reference: ``mi.render`` per pass (box filter: a pass is the mean of its samples).
    """
    import mitsuba as mi
    scene = mi.load_file(str(SCENES / 'plane.xml'), resx='16', resy='16')
    image, done, interrupted = render_passes(scene, spp=7, passes=3)
    parts = [(3, 0), (2, 1), (2, 2)]
    expected = sum(np.array(mi.render(scene, spp=n, seed=s), dtype=np.float64) * n for n, s in parts) / 7
    assert done == 7 and not interrupted, (done, interrupted)
    assert np.max(np.abs(image - expected)) <= 1e-6 * expected.max(), np.max(np.abs(image - expected))


def test_ctrl_c_writes_what_was_rendered(tmp_path):
    """SIGINT during a long render stops it, exit 130, and the EXR holds the completed passes.

    Reference: the spp requested; the metadata of the written file; a
    second render's ``interrupted = false`` counterpart is test07.
    """
    out = tmp_path / 'stopped.exr'
    proc = subprocess.Popen([PYTHON, '-m', 'mi_quadspot', 'render', str(SCENES / 'plane.xml'), '-o', str(out),
                             '--spp', '4000', '--passes', '4000', '--resolution', '32x32'],
                            cwd=ROOT, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    seen = bytearray()

    def reader():
        while True:
            chunk = proc.stderr.read1(4096) if hasattr(proc.stderr, 'read1') else proc.stderr.read(1)
            if not chunk:
                return
            seen.extend(chunk)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    deadline = time.time() + 90
    while b'pass 3/' not in seen and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert b'pass 3/' in seen, seen.decode(errors='replace')
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=60)
    thread.join(timeout=5)
    text = seen.decode(errors='replace')
    assert code == 130, (code, text)
    assert 'Traceback' not in text, text
    pixels, header = read_exr(out)
    spp = int(header['quadspot:spp'])
    assert header['quadspot:interrupted'] == 'true' and 3 <= spp < 4000, header
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()
    assert out.with_suffix('.png').is_file()


def test_output_must_be_exr(variant_llvm, tmp_path, capsys):
    """``-o x.png`` is refused with one line (the PNG preview is written next to the EXR).

    Reference: the CLI's documented output rule.
    """
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(tmp_path / 'x.png')])
    assert_one_line_error(code, capsys.readouterr().err, '.exr')


def test_resolution_without_scene_parameters(variant_llvm, tmp_path):
    """``--resolution`` resizes the film of a scene that has no ``$resx``/``$resy``.

    Reference: the size asked for; the OpenEXR package against ``mi_quadspot.exr.read_exr``.
    """
    from mi_quadspot import exr
    scene = tmp_path / 'fixed.xml'
    scene.write_text(
        '<scene version="3.0.0"><integrator type="path"/>'
        '<sensor type="perspective"><transform name="to_world">'
        '<lookat origin="0,0,3" target="0,0,0" up="0,1,0"/></transform>'
        '<film type="hdrfilm"><integer name="width" value="50"/><integer name="height" value="40"/></film>'
        '</sensor><emitter type="quadspot"><float name="field_angle" value="40"/>'
        '<transform name="to_world"><lookat origin="0,0,2" target="0,0,0" up="0,1,0"/></transform>'
        '</emitter><shape type="rectangle"><bsdf type="diffuse"/></shape></scene>')
    out = tmp_path / 'fixed.exr'
    assert cli.main(['render', str(scene), '-o', str(out), '--resolution', '20x10', '--spp', '2', '-q']) == 0
    pixels, header = read_exr(out)
    image, metadata = exr.read_exr(out)
    assert pixels.shape == (10, 20, 3) and header['quadspot:resolution'] == '20x10', pixels.shape
    assert np.array_equal(image, pixels) and metadata['resolution'] == '20x10', metadata
    assert np.all(np.isfinite(pixels)) and pixels.max() > 0, pixels.max()


def test_render_scene_folder_says_it_is_a_folder(variant_llvm, capsys, tmp_path):
    """Reference: a folder exists; the message says it is one, not that it 'does not exist'."""
    code = cli.main(['render', str(SCENES), '-o', str(tmp_path / 'x.exr')])
    assert_one_line_error(code, capsys.readouterr().err, str(SCENES), 'is a folder')


def test_render_output_is_checked_before_the_scene(variant_llvm, capsys, tmp_path, monkeypatch):
    """Reference: an output below a file cannot be created: the error comes before the scene
    is loaded or rendered (render_passes is never called) and names the blocking file."""
    blocking = tmp_path / 'afile'
    blocking.write_text('')
    import mi_quadspot.cli.render as render_command
    monkeypatch.setattr(render_command, 'render_passes',
                        lambda *a, **k: pytest.fail('rendered before checking the output'))
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(blocking / 'x.exr')])
    assert_one_line_error(code, capsys.readouterr().err, str(blocking / 'x.exr'), 'is a file, not a folder')
    (tmp_path / 'y.png').mkdir()
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', str(tmp_path / 'y.exr')])
    assert_one_line_error(code, capsys.readouterr().err, 'y.png', 'is a folder')


def test_render_resolution_checked_against_lanes_and_memory(variant_llvm, capsys, tmp_path, monkeypatch):
    """Reference: Dr.Jit indexes 2^32 lanes at most (100000x100000 = 1e10 pixels), and the
    film of 20000x20000 needs at least 4e8 * 112 bytes = 41.7 GiB; with 8 GiB available
    (monkeypatched) both are refused before the scene is loaded, naming the resolution."""
    import mi_quadspot.scene as scene_module
    monkeypatch.setattr(scene_module, 'available_memory', lambda: 8 * 2**30)
    monkeypatch.setattr(scene_module, '_load', lambda *a: pytest.fail('loaded before checking the size'))
    out = str(tmp_path / 'x.exr')
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', out, '--resolution', '100000x100000'])
    assert_one_line_error(code, capsys.readouterr().err, '--resolution 100000x100000', '2^32')
    code = cli.main(['render', str(SCENES / 'plane.xml'), '-o', out, '--resolution', '20000x20000'])
    assert_one_line_error(code, capsys.readouterr().err, '--resolution 20000x20000', '41.7 GiB', '8.0 GiB')
    assert scene_module.render_bytes(20000, 20000) == 20000 * 20000 * 112


@pytest.mark.parametrize('argv', [['render', '{plot}', '-o', '{out}'], ['info', '--scene', '{plot}']])
def test_an_mvr_plot_given_to_an_xml_command_points_to_quadspot_mvr(variant_llvm, tmp_path, capsys, argv):
    """``render X.mvr`` and ``info --scene X.mvr`` said "Parsing of XML" failed; now one line that
    names ``quadspot mvr``."""
    plot = tmp_path / 'plot.mvr'
    plot.write_bytes(b'PK\x05\x06' + bytes(18))  # an empty zip archive: what an .mvr is
    argv = [a.format(plot=plot, out=tmp_path / 'out.exr') for a in argv]
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1, err
    assert 'is an MVR stage plot' in err and f"quadspot mvr {plot} -o OUT.exr" in err, err
