"""What a worker does (mi_quadspot.batch.worker): the checks against the loaded scene.

Reference: Dr.Jit's 2^32-lane wavefront and the scene file's own film size.
"""

from mi_quadspot.batch.job import parse_job
from support_bounds import job


def test_a_pass_too_wide_for_the_loaded_film_is_a_job_error_before_any_look(variant_llvm):
    """Without a job resolution the film is the scene's (scenes/plane.xml, 64 x 64 by its
    defaults): 2^31 samples in 16 passes is 5.5e11 lanes a pass, so prepare_looks returns the
    error (the client raises it as a JobError, exit 2) and resolves no look."""
    from mi_quadspot.batch.worker import prepare_looks
    from references import ROOT
    parsed = parse_job(job(scene=str(ROOT / 'scenes' / 'plane.xml'), spp=2 ** 31,
                           looks=[{'name': 'a', 'set': {'light.field_angle': 20}}]))
    result = prepare_looks(parsed.settings(), 'bounds-test', [look.to_dict() for look in parsed.looks])
    assert result['values'] == {} and len(result['errors']) == 1, result
    assert 'spp 2147483648 in 16 passes' in result['errors'][0] and '2^32 lanes' in result['errors'][0], result
