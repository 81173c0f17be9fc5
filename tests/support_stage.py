"""What the stage-plot tests share: the real files, the plots written for the tests, the levels of a beam."""

import subprocess
import sys

import pytest

import stage_files as sf
from mi_quadspot import profiles
from mi_quadspot.stage import mvr
from references import ROOT


STAGE = sf.SHARED_STAGE  # Path(__file__).parent.parent.parent / 'shared' / 'stage', see stage_files


def real(name):
    path = STAGE / name
    if not path.exists():
        pytest.skip(f'{path} is absent (the shared stage-plot test files)')
    return path


def profile_of(beam):
    return profiles.make_profile(beam.profile, **beam.angles)


def run_cli(*args):
    import os
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, '-m', 'mi_quadspot', *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=300)


FOCUS = 'F0000000-0000-0000-0000-000000000001'


def own_plot(tmp_path, children, extra=None, **options):
    gdtfs = {'Fixed Spot.gdtf': sf.gdtf_bytes(sf.spot_gdtf()),
             'Mover.gdtf': sf.gdtf_bytes(sf.moving_head_gdtf()), **(extra or {})}
    path = sf.write_mvr(tmp_path / 'own.mvr', children + sf.focus_xml('Centre', FOCUS, (3000, 4000, 0)),
                        gdtfs)
    return path, mvr.read_mvr(path, **options)
