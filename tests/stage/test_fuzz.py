"""Property-based fuzz test of the MVR/GDTF stage reader (Hypothesis), issue 22's contract for plots.

For an MVR plot written by tests/stage_files.py and then mutated -- its matrices (awkward
numbers, broken syntax), its GDTF Beam attributes (angles, flux, colour temperature, offset),
its Pan/Tilt/Zoom commands, the nesting of its groups, and the archive's layout (the GDTF
renamed, truncated, without description.xml; the scene missing; the archive cut) -- reading
it (as ``quadspot mvr --list`` does) either

- raises MVRError naming the file, or
- gives a plot whose every beam is what the quadspot renders in float32 (the contract of
  :func:`mi_quadspot.stage.light.check_renderable`: finite non-negative flux, power and axis
  intensity within FLOAT32_MAX, a unit direction, an origin within STAGE_EXTENT, full angles
  in (0, 180]) and whose every other fixture is skipped with a reason naming it, the listing
  being strict JSON (RFC 8259),

within 10 s and 64 MiB per plot. Deterministic (``derandomize=True``, no database).
"""

import io
import json
import math
import time
import tracemalloc
import zipfile

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

import stage_files as sf
from mi_quadspot.stage import light, mvr
from mi_quadspot.xp import FLOAT32_MAX


FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False, max_examples=60,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])


#: Numbers that have broken readers: the edges of float64 and float32, beyond float64, tiny,
#: negative, not numbers at all.
AWKWARD = ['0', '-0', '1', '-1', '1e-30', '1e-320', '1e38', '3.5e38', '1e308', '-1e308', '1e400',
           'nan', 'inf', '-inf', 'x', '', '180', '180.0001', '1e5', '0.5']


NUMBER = st.one_of(st.sampled_from(AWKWARD), st.floats(-1e4, 1e4).map(repr))


def mostly(draw, good, bad=NUMBER):
    """``good`` three times in four, else a mutation drawn from ``bad`` (one change at a time)."""
    return draw(bad) if draw(st.integers(0, 3)) == 3 else draw(good)  # Hypothesis favours 0


UUID = '00000000-0000-0000-0000-{:012d}'


@st.composite
def matrices(draw):
    if draw(st.integers(0, 3)) != 3:
        x, y = draw(st.integers(-20000, 20000)), draw(st.integers(-20000, 20000))
        return f'{{1,0,0}}{{0,1,0}}{{0,0,1}}{{{x},{y},6000}}'
    if draw(st.integers(0, 4)) == 0:
        return draw(st.sampled_from(['{1,0,0}{0,1,0}', '{1,0,0}{0,1,0}{0,0,1}{0,0}', '{{}}', 'garbage']))
    values = [draw(NUMBER) for _ in range(12)]
    return ''.join('{' + ','.join(values[i:i + 3]) + '}' for i in range(0, 12, 3))


@st.composite
def plots(draw):
    angle = st.floats(0.5, 120).map(repr)
    beam = sf.beam('Lens', draw(st.sampled_from(['Spot', 'Wash', 'None', 'Fresnel', 'Odd'])),
                   mostly(draw, angle), mostly(draw, angle), flux=mostly(draw, st.floats(0, 1e5).map(repr)),
                   cct=mostly(draw, st.floats(1000, 20000).map(repr)),
                   z=mostly(draw, st.just('-0.1'), st.sampled_from(['1e308', 'nan', '-1e5', '0'])))
    kind = draw(st.sampled_from(['fixed', 'mover', 'scanner']))
    description = {'fixed': sf.one_geometry_gdtf(beam), 'mover': sf.moving_head_gdtf(),
                   'scanner': sf.scanner_gdtf()}[kind]
    commands = [f'{geometry}_{attribute},f {mostly(draw, st.floats(-90, 90).map(repr))}'
                for geometry, attribute in (('Yoke', 'Pan'), ('Head', 'Tilt'), ('Mirror', 'Tilt'),
                                            ('Base_Zoom.Zoom', 'Zoom 1'))
                if draw(st.booleans())]
    fixtures = ''.join(sf.fixture_xml(f'F{i}', UUID.format(i), 'Type', matrix=draw(matrices()),
                                      commands=commands) for i in range(draw(st.integers(1, 3))))
    children = fixtures
    for i in range(mostly(draw, st.sampled_from([0, 1, 3]), st.sampled_from([49, 51]))):
        children = sf.group_xml(f'G{i}', UUID.format(100 + i), children, matrix=draw(matrices()))
    gdtf = sf.gdtf_bytes(description)
    layout = mostly(draw, st.just('plain'), st.sampled_from(['maker', 'lower', 'truncated', 'no description',
                                                            'absent', 'no scene', 'cut']))
    name = {'maker': 'Maker@Type.gdtf', 'lower': 'type.GDTF'}.get(layout, 'Type.gdtf')
    if layout == 'truncated':
        gdtf = gdtf[:len(gdtf) // 2]
    elif layout == 'no description':
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, 'w') as z:
            z.writestr('other.xml', description)
        gdtf = buffer.getvalue()
    return children, ({} if layout == 'absent' else {name: gdtf}), layout


def _finite(values, low=0.0, high=FLOAT32_MAX):
    return all(isinstance(v, float) and math.isfinite(v) and low <= v <= high for v in values)


@FUZZ
@given(plots())
def test_a_mutated_plot_reads_to_renderable_beams_or_a_clean_error(tmp_path_factory, case):
    """Reference: the float32 contract of the quadspot (FLOAT32_MAX, light.STAGE_EXTENT), full
    angles in (0, 180], RFC 8259 JSON; the MVRError's message names the file."""
    children, gdtfs, layout = case
    path = sf.write_mvr(tmp_path_factory.mktemp('fuzz') / 'plot.mvr', children, gdtfs)
    if layout == 'no scene':
        with zipfile.ZipFile(path, 'w') as z:
            z.writestr('other.xml', '<x/>')
    elif layout == 'cut':
        path.write_bytes(path.read_bytes()[:200])
    tracemalloc.start()
    start = time.perf_counter()
    try:
        plot = mvr.read_mvr(path, load_geometry='fixtures')
    except mvr.MVRError as error:
        assert str(path) in str(error)
        return
    finally:
        seconds = time.perf_counter() - start
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert seconds < 10 and peak < 64 * 2 ** 20, (seconds, peak)
    listed = json.loads(json.dumps(plot.listing(), allow_nan=False))
    assert len(listed['beams']) == len(plot.beams)
    names = {f'F{i}' for i in range(3)}
    for b in plot.beams:
        assert b.fixture in names and b.profile in ('soft', 'hard', 'dual')
        assert _finite([b.flux_lm, b.power_W, *b.intensity, *b.color, *b.gel])
        assert max(b.intensity) * 4 * math.pi <= FLOAT32_MAX
        assert _finite([b.beam_angle, b.field_angle], 1e-13, 180.0) and b.beam_angle > 0
        assert _finite(list(map(abs, b.position_m)), 0, light.STAGE_EXTENT)
        assert abs(np.linalg.norm(b.direction) - 1) < 1e-9 and abs(np.linalg.norm(b.up) - 1) < 1e-9
        assert _finite([b.pan, b.tilt], -1e308, 1e308)
        light.check_renderable(b.profile, b.angles, b.intensity, b.position_m)
    for s in plot.skipped:
        assert s.fixture in names and s.reason
    for text in [w for b in plot.beams for w in b.warnings] + plot.warnings:
        assert isinstance(text, str) and text
