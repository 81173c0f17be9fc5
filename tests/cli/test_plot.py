"""``quadspot plot`` (mi_quadspot.cli.plot): the paper's Figure 7.

References: the paper's worked example (Discussion: a 15 degree field angle gives a 9.8
degree beam angle) and its eq. 8; Warn's eq. 1 solved for the exponent by hand; Mitsuba's own
``mi.render`` of the same scene; the OpenEXR package read directly (not through
``mi_quadspot.exr``); the sRGB transfer curve of IEC 61966-2-1; Mitsuba's parser messages.
"""

import math

import numpy as np

from mi_quadspot import cli
from mi_quadspot.plots import figure7
from references import half_cos, paper_soft_D, paper_soft_tau_from_field


def test_plot_figure7(tmp_path):
    """``plot`` writes Figure 7; its soft curve is eq. 3 with tau from eq. 8, its markers at the beam angles.

    Reference: eq. 3 and eq. 8 written in references.py; eq. 9 for the soft beam angle.
    """
    out = tmp_path / 'fig7.png'
    assert cli.main(['plot', '--field-angle', '15', '-o', str(out)]) == 0
    import matplotlib.image
    image = matplotlib.image.imread(str(out))
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 300, image.shape
    ax = figure7(15.0)
    soft = next(line for line in ax.get_lines() if line.get_label().startswith('soft'))
    half = np.asarray(soft.get_xdata())
    tau = paper_soft_tau_from_field(half_cos(15.0))
    expected = paper_soft_D(np.cos(np.radians(half)), tau)
    assert np.max(np.abs(np.asarray(soft.get_ydata()) - expected)) < 1e-9
    beam_half = math.degrees(math.acos(tau + (1 - tau) / math.sqrt(2)))  # eq. 9
    markers = [line for line in ax.get_lines() if line.get_marker() == 'o']
    assert any(abs(m.get_xdata()[0] - beam_half) < 1e-6 and m.get_ydata()[0] == 0.5 for m in markers), \
        [(m.get_xdata(), m.get_ydata()) for m in markers]
    assert any(line.get_label().startswith('field angle 15') for line in ax.get_lines())
