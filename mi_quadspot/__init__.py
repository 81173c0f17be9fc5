"""mi_quadspot: the soft and hard edged spotlights of Hast et al. (WSCG 2004) as a Mitsuba 3 emitter.

``import mi_quadspot`` registers the emitter types ``quadspot`` and ``quadrig`` and the
integrator ``quadvolpath`` for the active
Mitsuba variant and again for every later ``mi.set_variant``.  The profile
mathematics alone is in :mod:`mi_quadspot.profiles` and needs no scene.

Importing stays cheap: ``import mi_quadspot.profiles`` (or ``photometry``,
``measured``, ``fixtures``) loads neither Mitsuba nor Dr.Jit.  Python runs
this file for every submodule import, so the registration cannot simply
import Mitsuba here: it runs at once when Mitsuba is already imported, and
otherwise right after Mitsuba's own import finishes (a one-shot import hook).
The names below that need Mitsuba (``register``, ``fit_scene``, ...) are
loaded on first use.
"""

import importlib
import importlib.abc
import importlib.util
import sys

from . import profiles
from .profiles import PROFILES, ProfileError, make_profile

__version__ = '0.1.0'
__all__ = ['profiles', 'PROFILES', 'ProfileError', 'make_profile', 'register', 'LLVMVersionError',
           'check_llvm', 'attach_scene', 'fit_scene', 'fit_table', 'fit_profiles', 'FitResult']

#: Names loaded on first use: name -> submodule that defines it.
_LAZY = {'register': 'emitters', 'check_llvm': 'emitters', 'LLVMVersionError': 'emitters',
         'attach_scene': 'emitters',
         'fit_scene': 'fit', 'fit_table': 'fit', 'fit_profiles': 'fit', 'FitResult': 'fit'}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f'{__name__}.{_LAZY[name]}'), name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


def _on_mitsuba_imported():
    from . import emitters, integrators
    emitters.install(sys.modules['mitsuba'])
    integrators.install(sys.modules['mitsuba'])


class _AfterMitsubaImport(importlib.abc.MetaPathFinder):
    """Finds ``mitsuba`` through the other finders and runs the registration after its import."""

    def find_spec(self, name, path=None, target=None):
        if name != 'mitsuba':
            return None
        sys.meta_path.remove(self)  # one shot; also keeps find_spec below from finding us
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            exec_module = spec.loader.exec_module

            def exec_then_register(module):
                exec_module(module)
                _on_mitsuba_imported()
            spec.loader.exec_module = exec_then_register  # this spec's loader instance only
        return spec


if 'mitsuba' in sys.modules:
    _on_mitsuba_imported()
elif not any(isinstance(f, _AfterMitsubaImport) for f in sys.meta_path):
    sys.meta_path.insert(0, _AfterMitsubaImport())
