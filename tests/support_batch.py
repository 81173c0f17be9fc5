"""What the batch tests share: a job on scenes/stage.xml, EXR pixels read through OpenEXR itself."""

import numpy as np

from mi_quadspot.batch.job import parse_job
from references import ROOT


STAGE = ROOT / 'scenes' / 'stage.xml'


SIZE = [32, 18]


#: scenes/stage.xml as written: <rgb name="intensity"> of each light.
STAGE_INTENSITY = {'key': [230, 195, 150], 'fill': [28, 34, 48]}


def make_job(looks_, spp=4, **extra):
    return parse_job(dict({'scene': str(STAGE), 'spp': spp, 'resolution': SIZE, 'looks': looks_}, **extra),
                     source='test-job')


def read_exr(path):
    """Pixels and header of an EXR through the OpenEXR package itself."""
    import OpenEXR
    with OpenEXR.File(str(path)) as f:
        header = dict(f.header())
        pixels = np.array(f.channels()['RGB'].pixels)
    return pixels, header
