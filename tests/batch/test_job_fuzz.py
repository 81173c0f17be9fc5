"""Property-based test of job files (Hypothesis): any bytes in a job file give a checked job or one clean error.

The contract (docs/contract.md, "Batch jobs and the command line"): ``load_job`` either returns
a job of at most ``MAX_LOOKS`` looks, every value finite, or raises ``JobError`` whose message
names the file; never another exception, within bounded time. References: the contract as
written; the JSON the test itself writes (mutations of a valid job: fields of every JSON type,
huge and non-finite numbers, deep nesting, long names, frame counts, non-UTF-8 bytes).
"""

import json
import math
import time

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mi_quadspot.batch.job import MAX_LOOKS, JobError, load_job

FUZZ = settings(derandomize=True, database=None, deadline=None, max_examples=150,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

NUMBERS = st.one_of(st.integers(-10, 10), st.integers(-(10 ** 400), 10 ** 400), st.floats(allow_nan=False),
                    st.sampled_from([0, 1, 1e39, -1e39, 1e308, 5e-324, 2 ** 53 + 1, 10 ** 30]))
LEAVES = st.one_of(NUMBERS, st.booleans(), st.none(), st.text(max_size=12))
VALUES = st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=3)),
                      max_leaves=12)
NAMES = st.one_of(st.sampled_from(['a', 'b', 'go', 'contact', 'x' * 240, '../up', '']), st.text(max_size=20))
KEYS = st.sampled_from(['key.field_angle', 'key@dimmer', 'key@zoom', 'rig:3@pan', 'a@b@c', ''])


@st.composite
def looks(draw):
    names = draw(st.lists(NAMES, min_size=1, max_size=4))
    out = []
    for name in names:
        kind = draw(st.sampled_from(['set', 'fixtures', 'sweep', 'fade', 'junk']))
        look = {'name': name}
        if kind == 'set':
            look['set'] = {draw(KEYS): draw(VALUES)}
        elif kind == 'fixtures':
            look['fixtures'] = {draw(st.text(max_size=6)): {draw(st.sampled_from(['dimmer', 'zoom', 'cct'])): draw(VALUES)}}
        elif kind == 'sweep':
            look['sweep'] = {draw(KEYS): draw(st.one_of(st.lists(NUMBERS, max_size=5), VALUES))}
        elif kind == 'fade':
            look['fade'] = draw(st.one_of(st.just(names[:2]), VALUES))
            look['frames'] = draw(st.one_of(st.integers(-5, 200), st.just(10 ** 7), st.just(10 ** 400), VALUES))
        else:
            look[draw(st.text(max_size=6))] = draw(VALUES)
        out.append(look)
    return out


@st.composite
def job_texts(draw):
    """A job's text: a valid job with some fields replaced, or odd text and bytes."""
    job = {'scene': 'scene.xml', 'spp': 4, 'looks': [{'name': 'a', 'set': {'key.field_angle': 20}}]}
    for field in draw(st.lists(st.sampled_from(['scene', 'spp', 'passes', 'resolution', 'variant', 'defines', 'looks',
                                                'extra']), max_size=4)):
        job[field] = draw(looks()) if field == 'looks' and draw(st.booleans()) else draw(VALUES)
    text = json.dumps(job, allow_nan=True).encode()
    kind = draw(st.sampled_from(['json', 'json', 'json', 'nan', 'nested', 'bytes', 'cut']))
    if kind == 'nan':
        text = text.replace(b'20', b'NaN', 1)
    elif kind == 'nested':
        depth = draw(st.sampled_from([50, 5000, 100000]))
        text = b'[' * depth + b']' * depth
    elif kind == 'bytes':
        text = draw(st.binary(max_size=60)) + text
    elif kind == 'cut':
        text = text[:draw(st.integers(0, len(text)))]
    return text


@FUZZ
@given(job_texts())
def test_any_job_file_is_a_checked_job_or_one_clean_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp('job') / 'show.json'
    path.write_bytes(text)
    start = time.perf_counter()
    try:
        job = load_job(path)
    except JobError as error:
        message = str(error)
        assert str(path) in message or 'show.json' in message, message
        assert '\n' not in message and len(message) < 2000, message
    else:
        assert 1 <= len(job.looks) <= MAX_LOOKS
        assert 1 <= job.spp < 2 ** 32
        for look in job.looks:
            for value in look.changes.values():
                flat = value if isinstance(value, list) else [value]
                while flat and isinstance(flat[0], list):
                    flat = [v for item in flat for v in item]
                assert all(math.isfinite(v) for v in flat), (look.name, value)
    assert time.perf_counter() - start < 5.0
