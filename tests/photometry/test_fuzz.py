"""Property-based fuzz test of the photometric readers and what follows them (Hypothesis).

The contract, for any bytes in a file named ``.ies``, ``.ldt`` or neither:

- either ``photometry.read`` refuses it with a PhotometryError naming the file and a
  line that exists in it, or a ``measured.MeasuredError``/``ValueError`` naming the file;
- or it gives a table whose :class:`measured.Measured` distribution is finite and
  non-negative (flux, values and pdfs of sampled directions), and whose
  ``quadspot ies --json`` is valid JSON (RFC 8259: no NaN, no Infinity) with finite,
  non-negative angles and RMS, or a one-line error naming the file.

Inputs: the real files of ``shared/photometry`` (skipped with a reason when absent)
and generated IES LM-63 and EULUMDAT text, both mutated (a token replaced by an
awkward one, lines deleted or repeated, the file cut, bytes inserted, saved as UTF-16).
Deterministic (``derandomize=True``, no example database) so that CI cannot flake; the
``quadspot ies`` fits run with a coarse grid (``grid=8, iterations=3``: the same code
paths as the default, about 1 s per file instead of 10 s) to keep the file near 60 s.
"""

import contextlib
import functools
import io
import json
import math
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from mi_quadspot import measured, photometry, profiles
from references import PHOTOMETRY_DIR


REAL_FILES = sorted(p for p in PHOTOMETRY_DIR.glob('*') if p.suffix.lower() in ('.ies', '.ldt')) \
    if PHOTOMETRY_DIR.is_dir() else []


needs_real_files = pytest.mark.skipif(
    not REAL_FILES, reason=f'the real photometric files are not there ({PHOTOMETRY_DIR}; they are '
                           f'kept outside the repository, set MI_QUADSPOT_PHOTOMETRY)')


FUZZ = settings(derandomize=True, database=None, deadline=None, print_blob=False,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


#: Tokens that have broken readers: not numbers to LM-63 (nan, inf, digits of other scripts,
#: underscores), numbers at the edges of float64, angles just outside their range, counts
#: too large for memory, text where numbers go.
AWKWARD_TOKENS = ['nan', 'NaN', 'inf', '-inf', '1e400', '1e308', '1.7976931348623157e308',
                  '1e-320', '-0', '-1', '0', '1_000', '\u0661\u0660', '\uff11', '1,5', '-0.0005',
                  '180.0005', '360.0005', '90.0004', '1e9', '9' * 40, 'TILT=NONE', 'TILT=INCLUDE',
                  '[MORE]', '', '\x00', '\x1a', '0x10', '1e', '.', '+', '1.2.3']


def _num(x):
    return repr(float(x)) if isinstance(x, float) else str(x)


# Non-negative: a negative value is refused at once (the mutations bring some in).
candela_values = st.one_of(
    st.sampled_from([0.0, 1.0, 100.0, 1e-320, 1e45, 1e300, 1.7e308, 5e-324]),
    st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_infinity=False))


vertical_sets = st.one_of(
    st.sampled_from([[0, 90], [0, 45, 90], [0, 30, 60, 90], [0, 5, 10, 20, 40, 90],
                     [0, 45, 90, 135, 180], [-0.0005, 30, 60, 90.0004], [0, 0, 90], [10, 20, 90],
                     [0], [0, 1e-9, 2e-9]]),
    st.lists(st.floats(min_value=-0.01, max_value=180.01, allow_nan=False), min_size=1,
             max_size=7, unique=True).map(sorted))


horizontal_sets = st.sampled_from([[0], [0, 45, 90], [0, 90, 180], [0, 90, 180, 270],
                                   [0, 90, 180, 270, 360], [90, 180, 270], [0, 120], [0, 200]])


@st.composite
def ies_texts(draw):
    """An IES LM-63 file, mostly well formed, with awkward values."""
    first = draw(st.sampled_from(['IESNA:LM-63-2002', 'IESNA91', 'IESNA:LM-63-1995',
                                  'IES:LM-63-2019', 'IESNA:LM-63-1986', '']))
    vertical = draw(vertical_sets)
    horizontal = draw(horizontal_sets)
    candela = draw(st.lists(candela_values, min_size=len(vertical) * len(horizontal),
                            max_size=len(vertical) * len(horizontal)))
    # Mostly valid header values, so that most files reach the table (the rest: refusals).
    multiplier = draw(st.sampled_from(['1', '1', '0.001', '1e10', '1e-300', '1e300', '0']))
    lumens = draw(st.sampled_from(['-1', '-1', '1000', '0']))
    tilt = draw(st.sampled_from(['TILT=NONE', 'TILT=NONE', 'TILT=NONE', 'TILT=INCLUDE\n1\n2\n0 90\n1 1',
                                 'TILT=lamp.tlt']))
    lines = ([first] if first else []) + ['[TEST] fuzz', tilt,
                                          f'1 {lumens} {multiplier} {len(vertical)} {len(horizontal)} 1 2 0 0 0',
                                          '1 1 10', ' '.join(map(_num, vertical)),
                                          ' '.join(map(_num, horizontal))]
    for k in range(len(horizontal)):
        lines.append(' '.join(map(_num, candela[k * len(vertical):(k + 1) * len(vertical)])))
    return '\r\n'.join(lines) + '\r\n'


@st.composite
def ldt_texts(draw):
    """A EULUMDAT file, mostly well formed, with awkward values."""
    isym = draw(st.integers(0, 4))
    mc = draw(st.sampled_from([1, 4, 8, 12] if isym < 2 else [4, 8, 12]))
    gamma = draw(vertical_sets)
    ng = len(gamma)
    stored = {0: mc, 1: 1, 2: mc // 2 + 1, 3: mc // 2 + 1, 4: mc // 4 + 1}[isym]
    intensities = draw(st.lists(candela_values, min_size=stored * ng, max_size=stored * ng))
    c_angles = [k * 360.0 / mc for k in range(mc)]
    name = draw(st.sampled_from(['spot', 'TILT=NONE spot', 'IESNA:LM-63-2002', 'spot 30\u00b0']))
    header = ['FUZZ', '1', str(isym), str(mc), f'{360.0 / mc:g}', str(ng), '10', 'R1', name, 'N1',
              'f.ldt', '2024', '100', '0', '50', '90', '0', '0', '0', '0', '0', '100', '80',
              draw(st.sampled_from(['1.0', '1e300', '0,5'])), '0', '1',
              draw(st.sampled_from(['1', '-1'])), 'LED', draw(st.sampled_from(['2000', '1e300'])),
              '3000K', '1B', '20']
    numbers = [0.5] * 10 + c_angles + list(gamma) + intensities
    return '\r\n'.join(header + [_num(x) for x in numbers]) + '\r\n'


@st.composite
def mutated(draw, text):
    """``text`` with 0 to 3 mutations, as bytes."""
    lines = text.split('\n')
    for _ in range(draw(st.integers(0, 3))):
        op = draw(st.sampled_from(['token', 'token', 'token', 'delete', 'repeat', 'cut', 'bytes']))
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        if op == 'token':
            tokens = lines[i].split()
            if tokens:
                j = draw(st.integers(0, len(tokens) - 1))
                tokens[j] = draw(st.sampled_from(AWKWARD_TOKENS))
                lines[i] = ' '.join(tokens)
        elif op == 'delete':
            del lines[i]
        elif op == 'repeat':
            lines.insert(i, lines[i])
        elif op == 'cut':
            lines = lines[:i] + [lines[i][:draw(st.integers(0, len(lines[i])))]]
        else:
            lines[i] += draw(st.text(alphabet=st.characters(max_codepoint=0x7ff), max_size=4))
    data = '\n'.join(lines).encode('latin-1', errors='replace') if draw(st.booleans()) \
        else '\n'.join(lines).encode('utf-8')
    if draw(st.integers(0, 9)) == 0:
        data = '\n'.join(lines).encode(draw(st.sampled_from(['utf-16', 'utf-16-le'])))
    return data


@st.composite
def real_file_bytes(draw):
    path = draw(st.sampled_from(REAL_FILES))
    text = path.read_bytes().decode('latin-1')
    return path.suffix, draw(mutated(text))


@st.composite
def generated_file_bytes(draw):
    if draw(st.booleans()):
        text, suffix = draw(ies_texts()), draw(st.sampled_from(['.ies', '.ies', '.IES', '']))
    else:
        text, suffix = draw(ldt_texts()), draw(st.sampled_from(['.ldt', '.ldt', '.LDT', '']))
    return suffix, draw(mutated(text))


def _line_count(data):
    """An upper bound of the file's lines, whatever its encoding."""
    return max(data.count(b'\n') + data.count(b'\r'), 1) + 1


def read_or_refuse(path, data):
    """The table, or None after checking that the refusal names the file (and an existing line)."""
    try:
        return photometry.read(path)
    except photometry.PhotometryError as error:
        message = str(error)
        assert str(path) in message, message
        assert 1 <= error.line <= _line_count(data) and f'line {error.line}' in message, message
        assert len(message) < 2000, message[:300]
        # Numbers in messages are short (a count of 1e308 is not written as 309 digits).
        assert not re.search(r'\d{60}', message), message[:300]
        return None
    except (measured.MeasuredError, ValueError) as error:
        assert str(path) in str(error), str(error)
        return None


def check_measured(path, table):
    """Measured's flux, values and pdfs are finite and non-negative; or a MeasuredError naming the file."""
    try:
        m = measured.Measured(table)
    except (measured.MeasuredError, ValueError) as error:
        assert str(path) in str(error), str(error)
        return
    flux = m.flux()
    assert math.isfinite(flux) and flux > 0, flux
    assert math.isfinite(m.intensity_scale) and m.intensity_scale >= 0, m.intensity_scale
    xi = (np.arange(7) + 0.5) / 7
    xi_theta, xi_phi = np.meshgrid(xi, xi)
    with np.errstate(over='raise', invalid='raise', divide='raise', under='ignore'):  # a NaN or Inf on the way fails
        x, y, z = m.sample_direction(xi_theta.ravel(), xi_phi.ravel())
        value, pdf = m.value_direction(x, y, z), m.pdf_direction(x, y, z)
    for name, array in (('x', x), ('y', y), ('z', z), ('value', value), ('pdf', pdf)):
        assert np.all(np.isfinite(array)), (name, array)
    assert np.all(value >= 0) and np.all(pdf >= 0), (value, pdf)
    assert np.allclose(x * x + y * y + z * z, 1.0, atol=1e-9)


def _refuse_constant(constant):
    raise AssertionError(f'{constant} in the JSON output (not JSON, RFC 8259)')


def check_ies_json(path):
    """``quadspot ies PATH --json``: strict JSON with finite, non-negative angles and RMS, or a one-line error."""
    from mi_quadspot import cli
    from mi_quadspot.cli import ies as ies_command
    from mi_quadspot.fit import fit_profiles
    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as patch, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        patch.setattr(ies_command, 'fit_profiles', functools.partial(fit_profiles, grid=8, iterations=3))
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli.main(['ies', str(path), '--json'])
    assert not [w for w in caught if issubclass(w.category, RuntimeWarning)], [str(w.message) for w in caught]
    if code != 0:
        lines = err.getvalue().strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith('quadspot: error: '), err.getvalue()
        assert str(path) in lines[0], lines[0]
        return
    assert not err.getvalue().strip(), err.getvalue()  # no warnings either
    document = json.loads(out.getvalue(), parse_constant=_refuse_constant)
    for value in document['measured'].values():
        assert value is None or (math.isfinite(value) and value >= 0), document['measured']
    for profile, fit in document['fits'].items():
        assert all(math.isfinite(v) for v in fit.values()), (profile, fit)
        widest = profiles.profile_class(profile).widest_angle  # 360 for linear: every spot
        assert fit['rms'] >= 0 and 0 < fit['beam_angle'] <= fit['field_angle'] <= widest + 1e-9, (profile, fit)
        assert -1 <= fit['tau'] <= 1, (profile, fit)
    assert document['best'] is None or document['best'] in document['fits'], document


def run_contract(suffix, data, with_json):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f'fuzz{suffix}'
        path.write_bytes(data)
        table = read_or_refuse(path, data)
        if table is None:
            return
        check_measured(path, table)
        if with_json:
            check_ies_json(path)


@needs_real_files
@settings(FUZZ, max_examples=100)
@given(real_file_bytes())
def test_mutated_real_files_are_refused_cleanly_or_measured_finite(case):
    """Reference: the real files of shared/photometry, mutated; the reader and Measured's contract."""
    run_contract(*case, with_json=False)


def _ies(vertical, candela, multiplier='1', count=None):
    """A small LM-63-2002 file with one C-plane (the cases of issue 9)."""
    return ('IESNA:LM-63-2002\r\nTILT=NONE\r\n'
            f'1 -1 {multiplier} {count or len(vertical)} 1 1 2 0 0 0\r\n1 1 0\r\n'
            + ' '.join(map(_num, vertical)) + '\r\n0\r\n' + ' '.join(map(_num, candela)) + '\r\n').encode()


#: The files of issue 9's fuzz campaign, always run: an empty .ldt (once at 'line 0'), a count
#: of 1e308 (once 309 digits), UTF-16, a TILT= luminaire name, -0.0005 degrees.
ISSUE_CASES = [('.ldt', b''), ('.ies', _ies([0, 45, 90], [1, 1, 0], count='1e308')),
               ('.ies', ''.join(chr(b) for b in _ies([0, 45, 90], [1, 0.5, 0])).encode('utf-16')),
               ('.ies', _ies([-0.0005, 45, 90], [1, 0.5, 0]))]


#: The ``quadspot ies`` cases of issue 9: flat, near-constant (a division by zero), 2 vertical
#: angles (no file name), huge values (RuntimeWarnings).
IES_CASES = [('.ies', _ies([0, 30, 60, 90], [100, 100, 100, 100])),
             ('.ies', _ies([0, 30, 60, 90], [100.0, 100.0, 100.0, 99.99999999999999])),
             ('.ies', _ies([0, 90], [100, 50])),
             ('.ies', _ies([0, 30, 60, 90], [1e300, 5e299, 1e299, 0]))]


def with_examples(cases):
    """Hypothesis ``@example`` for each case: always run, before the generated ones."""
    def decorate(test):
        for case in reversed(cases):
            test = example(case)(test)
        return test
    return decorate


@settings(FUZZ, max_examples=100)
@with_examples(ISSUE_CASES)
@given(generated_file_bytes())
def test_generated_files_are_refused_cleanly_or_measured_finite(case):
    """Reference: IES LM-63 and EULUMDAT layouts written here, with awkward values and mutations."""
    run_contract(*case, with_json=False)


@settings(FUZZ, max_examples=30)
@with_examples(IES_CASES)
@given(generated_file_bytes())
def test_generated_files_give_strict_ies_json(case):
    """Reference: RFC 8259 JSON; ``quadspot ies --json`` on generated files (fewer examples: each fits six profiles)."""
    run_contract(*case, with_json=True)


@needs_real_files
@settings(FUZZ, max_examples=12)
@given(real_file_bytes())
def test_mutated_real_files_give_strict_ies_json(case):
    """Reference: RFC 8259 JSON; ``quadspot ies --json`` on mutated real files."""
    run_contract(*case, with_json=True)
