"""Job files (mi_quadspot.batch.job): structure errors, sweeps and fades, TOML, bounds, checks against the scene.

References: the values of scenes/stage.xml as written in the file (intensities, fixture
presets); the OpenEXR package read directly; Dr.Jit's kernel history; the operating system's
process table.
Also the documented bounds: Mitsuba's 32-bit sample counts, Dr.Jit's 2^32-lane wavefront, the
255-byte file names of common file systems.
"""

import json
import time

import pytest

from mi_quadspot.batch import job as jobs
from mi_quadspot.batch.engine import run_batch
from mi_quadspot.batch.job import JobError, MAX_LOOKS, MAX_NAME_LENGTH, MAX_SPP, load_job, parse_job
from support_batch import STAGE, make_job
from support_bounds import job


def test_job_structure_errors_name_the_look_and_the_key():
    cases = [
        ([{'name': 'a', 'set': {'key.field_angle': 20}}, {'name': 'a', 'set': {'key.field_angle': 30}}],
         ["'a'", 'already used']),
        ([{'name': 'a', 'set': {'key.field_angle': 20}}, {'name': 'go', 'fade': ['a', 'nowhere'], 'frames': 4}],
         ["'go'", "'nowhere'"]),
        ([{'name': 'p1', 'set': {'key.field_angle': 'wide'}}], ["'p1'", "'key.field_angle'", 'number']),
        ([{'name': 'p1', 'set': {'key.field_angle': True}}], ["'p1'", "'key.field_angle'"]),
        ([{'name': 'z', 'sweep': {'fill.field_angle': 40}}], ["'z'", "'fill.field_angle'", 'list']),
        ([{'name': 'go', 'fade': ['a', 'b'], 'frames': 0}], ["'go'"]),
        ([{'name': 'manifest', 'set': {'key.field_angle': 20}}], ["'manifest'", 'file name']),
    ]
    for given, words in cases:
        with pytest.raises(JobError) as raised:
            make_job(given)
        for word in words:
            assert word in str(raised.value), (given, str(raised.value))


def test_sweeps_and_fades_expand_to_one_look_per_value_and_frame():
    job = make_job([{'name': 'preset1', 'set': {'key.field_angle': 20}},
                    {'name': 'go', 'fade': ['preset1', 'zoom_2'], 'frames': 4},
                    {'name': 'zoom', 'sweep': {'fill.field_angle': [40, 60, 80]}}])
    names = [look.name for look in job.looks]
    assert names == ['preset1', 'zoom_1', 'zoom_2', 'zoom_3', 'go_1', 'go_2', 'go_3', 'go_4']
    assert [look.changes for look in job.looks[1:4]] == [{'fill.field_angle': v} for v in (40, 60, 80)]
    # Frame k of n at t = k/n: the last frame is the target look itself.
    assert [look.fade for look in job.looks[4:]] == [('preset1', 'zoom_2', k / 4) for k in (1, 2, 3, 4)]


def test_toml_job_file_reads_like_json(tmp_path):
    (tmp_path / 'show.toml').write_text(
        f'scene = "{STAGE}"\nspp = 4\nresolution = [32, 18]\n'
        '[[looks]]\nname = "preset1"\nset = {"key.field_angle" = 20}\n'
        '[[looks]]\nname = "warm"\nfixtures = {key = {dimmer = 0.5, cct = 3200}}\n')
    job = jobs.load_job(tmp_path / 'show.toml')
    assert [look.changes for look in job.looks] == [{'key.field_angle': 20}, {'key@dimmer': 0.5, 'key@cct': 3200}]


def test_job_rejected_against_the_scene_before_anything_renders(client, tmp_path):
    cases = [
        ({'key.feild_angle': 20}, ["'bad'", "'key.feild_angle'", 'key.field_angle']),  # did you mean
        ({'key.field_angle': [20, 30]}, ["'bad'", "'key.field_angle'"]),
        ({'key.intensity.value': [1, 2]}, ["'bad'", "'key.intensity.value'", '[r, g, b]']),
        ({'key.to_world': [1, 2, 3]}, ["'bad'", "'key.to_world'", '4x4']),
        ({'key@dimmer': 1.5}, ["'bad'", "'key@dimmer'", '[0, 1]']),
        ({'key@brightness': 1}, ["'bad'", "'key@brightness'", 'dimmer']),
        ({'spotlight@pan': 10}, ["'bad'", "'spotlight@pan'", 'key, fill, back, cyc']),
        ({'back@zoom': 140}, ["'bad'", "'back@zoom'", '131.06']),  # wider than a soft beam can be
    ]
    for changes, words in cases:
        job = make_job([{'name': 'ok', 'set': {'key.field_angle': 20}}, {'name': 'bad', 'set': changes}])
        out = tmp_path / 'rejected'
        with pytest.raises(JobError) as raised:
            run_batch(job, out, client, progress=False)
        for word in words:
            assert word in str(raised.value), (changes, str(raised.value))
        assert not list(out.glob('*.exr')) and not (out / 'manifest.json').exists()


def test_a_fade_of_ten_million_frames_is_refused_before_any_look_is_made():
    """10^7 frames would be gigabytes of looks: refused at once, naming the count and the limit."""
    looks = [{'name': 'a', 'set': {'k.x': 1}}, {'name': 'b', 'set': {'k.x': 2}},
             {'name': 'go', 'fade': ['a', 'b'], 'frames': 10_000_000}]
    start = time.perf_counter()
    with pytest.raises(JobError, match=r'10,000,002 images.*at most 100,000'):
        parse_job(job(looks=looks))
    assert time.perf_counter() - start < 1.0
    looks[2]['frames'] = MAX_LOOKS - 2
    assert len(parse_job(job(looks=looks)).looks) == MAX_LOOKS


@pytest.mark.parametrize('spp, words', [(10 ** 12, ['"spp" = 1000000000000', f'to {MAX_SPP:,}']),
                                        (0, ['"spp" = 0', 'from 1'])])
def test_spp_beyond_a_32_bit_sample_count_is_a_job_error(spp, words):
    """Mitsuba counts samples per pixel in 32 bits: 10^12 is refused by the job check (exit 2),
    not by every look failing later (exit 1)."""
    with pytest.raises(JobError) as error:
        parse_job(job(spp=spp))
    assert all(w in str(error.value) for w in words), error.value


def test_a_pass_wider_than_the_wavefront_is_refused_with_the_resolution():
    """1000 x 1000 pixels at 2^31 samples in 16 passes is 1.3e14 lanes a pass, above Dr.Jit's 2^32."""
    with pytest.raises(JobError, match=r'"resolution" 1000x1000.*2\^32 lanes.*spp 2147483648 in 16 passes'):
        parse_job(job(spp=2 ** 31, resolution=[1000, 1000]))
    assert parse_job(job(spp=4096, resolution=[1000, 1000])).spp == 4096


def test_a_look_name_too_long_for_a_file_name_is_refused():
    """A 240-character name passes the character check but its temporary file name would pass 255 bytes."""
    with pytest.raises(JobError, match=f'240 characters; at most {MAX_NAME_LENGTH}'):
        parse_job(job(looks=[{'name': 'x' * 240, 'set': {'k.x': 1}}]))
    assert parse_job(job(looks=[{'name': 'x' * MAX_NAME_LENGTH, 'set': {'k.x': 1}}])).looks


def test_job_file_errors_name_the_file_and_the_key(tmp_path):
    """Non-UTF-8 bytes, 100000 nested brackets and a 400-digit integer: one JobError each, naming
    the file (and the key for the value), not a Python error."""
    bad = tmp_path / 'latin1.json'
    bad.write_bytes(b'{"scene": "caf\xe9.xml", "looks": []}')
    with pytest.raises(JobError, match=r"latin1.json': the byte at offset 14 is not UTF-8"):
        load_job(bad)
    deep = tmp_path / 'deep.json'
    deep.write_text('[' * 100_000 + ']' * 100_000)
    with pytest.raises(JobError, match=r"deep.json': .*nested too deeply"):
        load_job(deep)
    big = tmp_path / 'big.json'
    big.write_text(json.dumps(job(looks=[{'name': 'a', 'set': {'key.field_angle': 10 ** 400}}])))
    with pytest.raises(JobError) as error:
        load_job(big)
    text = str(error.value)
    assert "look 'a': 'key.field_angle'" in text and 'too large' in text and len(text) < 300, text


def test_a_look_value_beyond_float32_is_named_not_rendered_as_inf():
    """1e39 is finite in float64 but beyond float32's 3.4e38 (numpy.finfo): the job names the look,
    the key and the value instead of a render error about [inf, inf, inf]; 3e38 still passes."""
    for value in (1e39, [1.0, -1e39, 1.0]):
        with pytest.raises(JobError, match=r"look 'a': 'key.intensity' = .*1e\+39.*beyond single precision"):
            parse_job(job(looks=[{'name': 'a', 'set': {'key.intensity': value}}]))
    parse_job(job(looks=[{'name': 'a', 'set': {'key.intensity': 3e38}}]))
