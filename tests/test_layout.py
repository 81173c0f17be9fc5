"""The package's layering: cheap imports of the mathematics, and no module importing one above it.

References: ``sys.modules`` of a fresh interpreter (a subprocess), and the
layer order written in the README's Layout section.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / 'mi_quadspot'

#: Layers from the bottom (the mathematics) to the top (the command line); a module may import
#: from its own layer and the ones below.
LAYERS = [
    {'xp', 'names', 'frames', 'colour', 'deprecation'},
    {'profiles', 'photometry', 'gobo'},
    {'measured', 'fixtures'},
    {'emitters', 'integrators', 'registry'},
    {'exr', 'scene', 'fit', 'plots', 'lux'},
    {'stage', 'batch', 'dmx'},
    {'live'},
    {'cli', '__main__', '__init__'},
]


def layer_of(module):
    top = module.split('.')[0]
    for index, names in enumerate(LAYERS):
        if top in names:
            return index
    raise AssertionError(f'module {module!r} is in no layer of the README Layout')


def package_imports(path):
    """The top-level mi_quadspot modules that the file ``path`` imports."""
    package = path.relative_to(PACKAGE).parts[:-1]  # the package the file is in, below mi_quadspot
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = list(package[:len(package) - (node.level - 1)])
            target = base + (node.module.split('.') if node.module else [])
            found.update([target[0]] if target else [alias.name for alias in node.names])
        elif isinstance(node, ast.ImportFrom) and (node.module or '').startswith('mi_quadspot.'):
            found.add(node.module.split('.')[1])
        elif isinstance(node, ast.Import):
            found.update(a.name.split('.')[1] for a in node.names if a.name.startswith('mi_quadspot.'))
    return found


@pytest.mark.parametrize('module', ['mi_quadspot.profiles', 'mi_quadspot.photometry',
                                    'mi_quadspot.measured', 'mi_quadspot.fixtures',
                                    'mi_quadspot.frames', 'mi_quadspot.colour'])
def test_math_modules_import_without_mitsuba_or_drjit(module):
    """A fresh interpreter importing the mathematics has neither Mitsuba nor Dr.Jit in ``sys.modules``."""
    code = (f'import sys, {module}; '
            f"print('mitsuba' in sys.modules, 'drjit' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120,
                         check=True).stdout.split()
    assert out == ['False', 'False'], (module, out)


def test_package_import_registers_quadspot_before_and_after_mitsuba():
    """``import mi_quadspot`` registers ``quadspot`` whether Mitsuba was imported before it or after."""
    scene = ("{'type': 'scene', 'l': {'type': 'quadspot', 'field_angle': 20.0}}")
    for order in ('import mitsuba as mi; import mi_quadspot', 'import mi_quadspot; import mitsuba as mi'):
        code = (f"{order}; mi.set_variant('scalar_rgb'); "
                f"print(len(mi.load_dict({scene}).emitters())); mi.set_variant('llvm_ad_rgb'); "
                f"print(len(mi.load_dict({scene}).emitters()))")
        out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
        assert out.returncode == 0 and out.stdout.split() == ['1', '1'], (order, out.stdout, out.stderr)


def test_no_module_imports_a_layer_above_it():
    """The command line at the top, the mathematics at the bottom (the README's Layout)."""
    wrong = []
    for path in sorted(PACKAGE.rglob('*.py')):
        own = '.'.join(path.relative_to(PACKAGE).with_suffix('').parts)
        for target in package_imports(path):
            if layer_of(target) > layer_of(own):
                wrong.append(f'{own} imports {target}')
    assert not wrong, wrong
