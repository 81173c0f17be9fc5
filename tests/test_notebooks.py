"""Execute the notebooks and check what they show.

References: the paper's worked example (a 15 degree field angle gives a 9.8 degree beam angle,
Discussion), printed by notebook 01; the values each notebook prints, checked against the
closed forms and files they come from.
"""

from pathlib import Path

import pytest

from references import ROOT
from support_measured import SHARED, needs_files


@needs_files
@needs_files
def test_notebook_executes(monkeypatch):
    """notebooks/04_measured.ipynb runs top to bottom without an error (nbclient, ~20 s)."""
    monkeypatch.setenv('MI_QUADSPOT_PHOTOMETRY', str(SHARED))  # the kernel inherits it
    nbformat = pytest.importorskip('nbformat')
    nbclient = pytest.importorskip('nbclient')
    path = ROOT / 'notebooks' / '04_measured.ipynb'
    notebook = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(notebook, timeout=120, kernel_name='python3',
                                     resources={'metadata': {'path': str(path.parent)}})
    client.execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == 'code' for o in cell.get('outputs', [])]
    assert not [o for o in outputs if o.get('output_type') == 'error']
    assert any('image/png' in o.get('data', {}) for o in outputs), 'no figure was drawn'


def test_notebook(variant_llvm):
    """notebooks/03_fit_angles.ipynb runs without errors and draws its two figures."""
    nbformat = pytest.importorskip('nbformat')
    nbclient = pytest.importorskip('nbclient')
    folder = Path(__file__).resolve().parents[1] / 'notebooks'
    notebook = nbformat.read(folder / '03_fit_angles.ipynb', as_version=4)
    nbclient.NotebookClient(notebook, timeout=240, kernel_name='python3',
                            resources={'metadata': {'path': str(folder)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == 'code' for o in cell.get('outputs', [])]
    images = [o for o in outputs if 'image/png' in o.get('data', {})]
    errors = [o for o in outputs if o.get('output_type') == 'error']
    assert not errors and len(images) == 2, (errors, len(images))


nbformat = pytest.importorskip('nbformat')


nbclient = pytest.importorskip('nbclient')


NOTEBOOKS = Path(__file__).resolve().parents[1] / 'notebooks'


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
