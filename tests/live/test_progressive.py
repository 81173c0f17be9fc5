"""The progressive renderer of ``quadspot live`` (mi_quadspot.live.progressive) and its DMX inbox.

References: ``mi.render`` of the same scene with the same seeds, averaged
here (the running mean must be that average, and a DMX change must restart
it); Dr.Jit's kernel history for a kernel made here.
"""

import time

import dmx_files
import numpy as np
import pytest

from mi_quadspot.live.progressive import Inbox

mi = pytest.importorskip('mitsuba')


def universe(**channels):
    """Universe 1 of the test plot: the mover's pan/tilt centred (16-bit 0x8000), ``{address: value}`` set."""
    data = np.zeros(512, dtype=np.uint8)
    data[[0, 2]] = 128
    for address, value in channels.items():
        data[int(address[1:]) - 1] = value
    return bytes(data)


def test01_inbox_counts_a_change_once_and_keeps_the_latest():
    """The same state offered again is no change (a console resends its state); 1000 different states
    before one take leave the last one, and one take."""
    inbox = Inbox()
    assert inbox.put({1: universe(a5=10)}) and not inbox.put({1: universe(a5=10)})
    assert inbox.take()[0][1] == universe(a5=10) and inbox.take() is None
    t0 = time.monotonic()
    for k in range(1000):
        inbox.put({1: universe(a5=k % 256, a6=k // 256)})
    state, since = inbox.take()
    assert state[1] == universe(a5=999 % 256, a6=999 // 256) and since >= t0
    assert inbox.take() is None and inbox.changes == 1001 and inbox.offers == 1002


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.scene import set_variant
    from mi_quadspot.stage import load_stage, read_mvr
    path, _ = dmx_files.write_plot(tmp_path_factory.mktemp('live') / 'plot.mvr')
    set_variant('llvm_ad_rgb')
    plot = read_mvr(path)
    scene = load_stage(plot, resolution=(32, 24), spp=2)  # the settings of tests/dmx/test_render.py
    return scene, DMXStage(plot, scene)


def test02_the_mean_is_the_average_of_the_passes_and_a_change_restarts_it(rig):
    """Three passes of 2 spp: the frame is the mean of ``mi.render(spp=2, seed=0, 1, 2)`` (rendered here
    after, the scene unchanged) with 6 spp, and what ``quadspot render``'s loop (``render_passes``, 6 spp in
    3 passes) gives; a new DMX state (dimmer 255 -> 128) restarts it: the next frame
    is ``mi.render(seed=3)`` alone, 2 spp, with its latency and the fixture table's dimmer 128/255."""
    from mi_quadspot.live.progressive import Progressive
    from mi_quadspot.scene import render_passes
    scene, stage = rig
    inbox = Inbox({1: universe(a5=255, a6=255)})
    live = Progressive(scene, stage, inbox, spp=2, max_spp=6)
    for _ in range(3):
        assert live.step()
    frame = live.frame
    passes = [np.array(mi.render(scene, spp=2, seed=s), dtype=np.float64)[..., :3] for s in range(3)]
    reference = np.mean(passes, axis=0)
    assert frame.spp == 6 and frame.number == 3 and frame.dmx_frames == 1
    assert reference.max() > 0
    assert np.max(np.abs(frame.image - reference)) < 1e-5 * reference.max()
    render, done, _ = render_passes(scene, 6, 3)   # quadspot render's and quadspot mvr -o's own loop
    assert done == 6 and np.max(np.abs(frame.image - render[..., :3])) < 1e-5 * reference.max()
    assert not live.step(wait=0.01) and live.frame.number == 3   # max_spp reached: it waits
    inbox.put({1: universe(a5=128, a6=255)})
    assert live.step()
    again = np.array(mi.render(scene, spp=2, seed=3), dtype=np.float64)[..., :3]
    assert live.frame.spp == 2 and live.frame.dmx_frames == 2 and live.latency_ms is not None
    assert np.max(np.abs(live.frame.image - again)) < 1e-5 * again.max()
    mover = next(f for f in live.fixtures if f['name'] == 'Mover 1')
    assert mover['dimmer'] == pytest.approx(128 / 255, abs=1e-4)


def test03_a_kernel_compiled_after_the_warm_up_is_counted(rig):
    """A kernel this process never ran (a random constant baked into it: no cache holds it), evaluated in
    the render thread between two passes, shows as one recompile and one new kernel: the count is Dr.Jit's
    kernel history, not a guess."""
    import drjit as dr
    from mi_quadspot.live.progressive import Progressive
    scene, stage = rig
    live = Progressive(scene, stage, Inbox({1: universe(a5=255)}), spp=2, max_spp=64)
    live.step()
    live.step()
    before = live.recompiles, live.new_kernels
    dr.eval(dr.arange(mi.Float, 13) * float(np.random.default_rng().random()) + 0.5)
    live.step()
    assert (live.recompiles, live.new_kernels) == (before[0] + 1, before[1] + 1)


def test04_the_fixture_table_shows_the_colour_the_beam_emits():
    """The theatre's lamps are gelled orange in the plot (MVR ``Color`` 0.6, 0.376): each row's ``rgb`` is
    the colour of the axis intensity the rig renders with (its ``rig.intensity`` column, read back from the
    scene's traverse keys), scaled to luminance 1, not the lamp's own white.
    Reference: Mitsuba's traverse of the loaded scene after ``DMXStage.apply``."""
    from stage_files import SHARED_STAGE
    from mi_quadspot.colour import luminance
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.live.progressive import fixture_table
    from mi_quadspot.scene import set_variant
    from mi_quadspot.stage import load_stage, read_mvr
    path = SHARED_STAGE / 'scene_objects.mvr'
    if not path.exists():
        pytest.skip(f'{path} is absent (the shared stage-plot test files)')
    set_variant('llvm_ad_rgb')
    plot = read_mvr(path)
    stage = DMXStage(plot, load_stage(plot, resolution=(16, 12), spp=1))
    state = {1: bytes([255] * 512)}
    values = stage.apply(state)
    emitted = np.array(stage.params['rig.intensity'], dtype=np.float64)
    emitted = emitted.T if emitted.shape[0] == 3 else emitted  # (n, 3)
    rows = fixture_table(stage, state, values)
    assert len(rows) == len(emitted) == 72
    for row, column in zip(rows, emitted):
        expected = column / luminance(column)
        assert np.max(np.abs(np.array(row['rgb']) - expected)) < 1e-3, (row, expected)
    assert rows[0]['rgb'][0] > 2 * rows[0]['rgb'][1] > 0, rows[0]  # orange: the gel, not 6000 K white


def test05_the_preview_shows_a_change_first_and_stays_out_of_the_mean(rig, tmp_path):
    """With ``preview_scale=2`` the first frame after a change is the preview: flagged, at the film's size,
    and equal to ``mi.render`` (same seed) of the plot loaded a second time at half the width and height
    (``load_stage`` at 16x12, the same DMX state applied: an independent copy of the camera), upscaled here
    by pixel repetition. The full passes after it average alone (the mean of ``mi.render(seed=1, 2)`` of
    the scene, 4 spp); a later change previews again; the preview adds no kernel after the warm-up
    (Dr.Jit's kernel history, over a second change)."""
    from mi_quadspot.dmx.render import DMXStage
    from mi_quadspot.live.progressive import Progressive
    from mi_quadspot.stage import load_stage, read_mvr
    scene, stage = rig
    plot = read_mvr(dmx_files.write_plot(tmp_path / 'plot.mvr')[0])
    small = load_stage(plot, resolution=(16, 12), spp=2)
    small_stage = DMXStage(plot, small)
    state = {1: universe(a5=255, a6=255)}
    live = Progressive(scene, stage, Inbox(state), spp=2, max_spp=64, preview_scale=2)
    assert live.step() and live.frame.preview and live.frame.spp == 2 and live.frame.image.shape == (24, 32, 3)
    small_stage.apply(state)
    preview = np.array(mi.render(small, spp=2, seed=0), dtype=np.float64)[..., :3]
    assert preview.shape == (12, 16, 3) and preview.max() > 0
    upscaled = preview.repeat(2, axis=0).repeat(2, axis=1)
    assert np.max(np.abs(live.frame.image - upscaled)) < 1e-5 * preview.max()
    assert live.step() and live.step() and not live.frame.preview and live.frame.spp == 4
    passes = [np.array(mi.render(scene, spp=2, seed=s), dtype=np.float64)[..., :3] for s in (1, 2)]
    assert np.max(np.abs(live.frame.image - np.mean(passes, axis=0))) < 1e-5 * passes[0].max()
    changed = {1: universe(a5=128, a6=255)}
    for k, values in enumerate((changed, state)):
        live.inbox.put(values)
        assert live.step() and live.frame.preview and live.frame.dmx_frames == 2 + k
        assert live.latency_ms is not None and live.frame.latency_ms == live.latency_ms
        assert live.step() and not live.frame.preview and live.frame.spp == 2
        if k == 0:
            after_first_change = live.recompiles, live.new_kernels
    assert (live.recompiles, live.new_kernels) == after_first_change


def test06_preview_scale_is_checked():
    """A preview scale of 1 or less (no smaller film) or a non-number is a ValueError naming it."""
    from mi_quadspot.live.progressive import preview_sensor
    for scale in (1, 0.5, 'two', 32):
        with pytest.raises(ValueError, match='preview_scale'):
            preview_sensor(None, scale)
