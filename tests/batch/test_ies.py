"""Photometric libraries on the cluster (mi_quadspot.batch.ies).

Reference: ``fit.fit_profiles`` run here on each file.
"""

import json
import shutil

from references import PHOTOMETRY_DIR as PHOTOMETRY, shared_file  # outside the checkout; tests skip without them


def test_ies_directory_fits_every_file_and_skips_unreadable_ones(client, tmp_path):
    from mi_quadspot.fit import fit_profiles
    from mi_quadspot.batch import fit_directory
    chosen = ['dt106_led_track.ies', 'ledvance_floodlight_sym30.ldt']
    for name in chosen:
        shutil.copy(shared_file(PHOTOMETRY, name), tmp_path / name)
    (tmp_path / 'readme.txt').write_text('not a photometric file\n')
    (tmp_path / 'broken.ies').write_text('IESNA:LM-63-2002\nTILT=NONE\n1 1000 1\n')
    result = fit_directory(tmp_path, client)
    assert sorted(result['files']) == chosen
    assert sorted(result['skipped']) == ['broken.ies', 'readme.txt'] and all(result['skipped'].values())
    reference = fit_profiles(PHOTOMETRY / chosen[0])   # today's per-file result, here
    assert json.dumps(result['files'][chosen[0]], sort_keys=True) == json.dumps(reference, sort_keys=True)
