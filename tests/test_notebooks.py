"""Execute notebooks/01_profiles.ipynb, 02_stage.ipynb and 05_stage_plot.ipynb and check what they show.

References: the paper's worked example (a 15 degree field angle gives a
9.8 degree beam angle, Discussion), printed by notebook 01; the number of
figures each notebook is written to draw.
"""

from pathlib import Path

import pytest


nbformat = pytest.importorskip('nbformat')
nbclient = pytest.importorskip('nbclient')

NOTEBOOKS = Path(__file__).resolve().parent.parent / 'notebooks'


def execute(name):
    """Run a notebook in a kernel from its own folder; returns the executed notebook."""
    notebook = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in notebook.cells:
        if cell.cell_type == 'code':
            cell.outputs = []
    nbclient.NotebookClient(notebook, timeout=240, kernel_name='python3',
                            resources={'metadata': {'path': str(NOTEBOOKS)}}).execute()
    return notebook


def outputs(notebook):
    return [o for cell in notebook.cells if cell.cell_type == 'code' for o in cell.get('outputs', [])]


def test_profiles_notebook():
    """Notebook 01 runs, draws Figure 7, and prints the worked example's 9.8 degree beam.

    Reference: the paper's Discussion (15 degree field, 9.8 degree beam).
    """
    notebook = execute('01_profiles.ipynb')
    found = outputs(notebook)
    text = ''.join(o.get('text', '') for o in found)
    images = [o for o in found if 'image/png' in o.get('data', {})]
    tables = [o['data']['text/markdown'] for o in found if 'text/markdown' in o.get('data', {})]
    assert 'beam angle = 9.813 degrees' in text, text
    assert len(images) == 1 and len(tables) == 2, (len(images), len(tables))
    assert '| 15° | 0.987488 | 9.81° |' in tables[0], tables[0]


def test_stage_notebook():
    """Notebook 02 runs and shows Figures 4-6, the stage, the haze and the gobo (four figures).

    Reference: the four figure cells it is written with.
    """
    notebook = execute('02_stage.ipynb')
    images = [o for o in outputs(notebook) if 'image/png' in o.get('data', {})]
    errors = [o for o in outputs(notebook) if o.get('output_type') == 'error']
    assert not errors and len(images) == 4, (len(errors), len(images))


def test_stage_plot_notebook():
    """Notebook 05 lists basic_fixture.mvr, renders it and draws its beam's profile (two figures).

    Reference: the GDTF's 60/90 angles: it prints D = 0.5 at 30 and 0.1 at 45 degrees from the axis.
    """
    from stage_files import SHARED_STAGE
    if not (SHARED_STAGE / 'basic_fixture.mvr').exists():
        pytest.skip(f'{SHARED_STAGE} is absent (the shared stage-plot test files)')
    notebook = execute('05_stage_plot.ipynb')
    found = outputs(notebook)
    text = ''.join(o.get('text', '') for o in found)
    images = [o for o in found if 'image/png' in o.get('data', {})]
    errors = [o for o in found if o.get('output_type') == 'error']
    assert not errors and len(images) == 2, (errors, len(images))
    assert 'D at 30 degrees = 0.5000, at 45 degrees = 0.1000' in text, text
    assert '1 beams, 0 skipped' in text and 'profile dual' in text, text
