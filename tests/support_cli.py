"""What the command-line tests share: running ``python -m mi_quadspot``, the one-line error rule, strict JSON."""

import json
import subprocess
import sys

from references import ROOT


SCENES = ROOT / 'scenes'


PYTHON = sys.executable


def run_module(*args, timeout=120):
    """``python -m mi_quadspot ARGS`` in a subprocess: (returncode, stdout, stderr)."""
    proc = subprocess.run([PYTHON, '-m', 'mi_quadspot', *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


def assert_one_line_error(code, err, *words):
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1 and lines[0].startswith('quadspot: error: '), err
    assert 'Traceback' not in err, err
    for word in words:
        assert word in lines[0], (word, err)


def strict_json(text):
    """JSON as the standard has it: ``NaN`` and ``Infinity`` are not JSON (RFC 8259)."""
    def refuse(constant):
        raise ValueError(f'{constant} is not JSON')
    return json.loads(text, parse_constant=refuse)
