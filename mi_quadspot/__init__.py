"""mi_quadspot: the soft and hard edged spotlights of Hast et al. (WSCG 2004) as a Mitsuba 3 emitter.

``import mi_quadspot`` registers the emitter type ``quadspot`` for the active
Mitsuba variant and again for every later ``mi.set_variant``.  The profile
mathematics alone is in :mod:`mi_quadspot.profiles` and needs no scene.
"""

import mitsuba as mi

from . import profiles
from .profiles import PROFILES, ProfileError, make_profile
from .fit import FitResult, fit_scene, fit_table

__version__ = '0.1.0'
__all__ = ['profiles', 'PROFILES', 'ProfileError', 'make_profile', 'register', 'LLVMVersionError',
           'fit_scene', 'fit_table', 'FitResult']

MIN_LLVM = (16, 0, 0)


class LLVMVersionError(RuntimeError):
    """The libLLVM that Dr.Jit loaded is too old for Mitsuba's llvm_* variants."""


def check_llvm(variant):
    """Raise LLVMVersionError, with the fix, before an old libLLVM aborts the process.

    With libLLVM 15 Dr.Jit 1.5 aborts (no Python exception) on the first
    kernel that uses ``dr.minimum``/``dr.maximum``; Debian 12 installs 14 and
    15 by default.
    """
    if not variant or not variant.startswith('llvm_'):
        return
    import drjit as dr
    version = tuple(dr.detail.llvm_version())
    if version < MIN_LLVM:
        raise LLVMVersionError(
            f"Mitsuba variant {variant!r} runs on libLLVM {'.'.join(map(str, version))}, but Dr.Jit "
            f"1.5 needs libLLVM 16 or newer (older ones abort the process). Fix: install a newer "
            f"one (Debian 12: 'apt-get install libllvm19'), or point DRJIT_LIBLLVM_PATH at it, "
            f"e.g. DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so")


def register(variant=None):
    """Register ``quadspot`` for ``variant`` (default: the active one); returns the class."""
    from .emitter import make_emitter_class
    variant = variant or mi.variant()
    if variant is None:
        return None
    if variant != mi.variant():
        raise ValueError(f'register({variant!r}) needs that variant to be active (mi.set_variant)')
    check_llvm(variant)
    cls = make_emitter_class()
    mi.register_emitter('quadspot', lambda props: cls(props))
    _registered[variant] = cls
    _register_rig()
    return cls


_registered = {}


def _register_rig():
    """Register ``quadrig`` (issue 11) for the active variant where it runs (JIT RGB/mono variants)."""
    import drjit as dr
    if dr.is_jit_v(mi.Float) and not mi.is_spectral:
        from .emitters.quadrig import make_rig_class
        rig = make_rig_class()
        mi.register_emitter('quadrig', lambda props: rig(props))


def _on_variant_change(old, new):
    if new is not None and new not in _registered:
        register(new)


mi.detail.add_variant_callback(_on_variant_change)
if mi.variant() is not None:
    register()
