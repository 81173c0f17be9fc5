"""The Mitsuba plugins of mi_quadspot and their registration for every variant.

A plugin class is written once, at module level (``QuadSpot`` in
:mod:`.quadspot`, ``QuadRig`` in :mod:`.quadrig`), as a plain class body;
:mod:`mi_quadspot.registry` makes and registers its class per variant
(:func:`plugin_class`, :func:`register`, :func:`install`, :func:`is_ours`).
"""

import drjit as dr
import mitsuba as mi

from ..registry import Registry
from .quadrig import QuadRig, attach_scene, is_rig
from .quadspot import QuadSpot

__all__ = ['PLUGINS', 'plugin_class', 'register', 'install', 'check_llvm', 'LLVMVersionError', 'attach_scene',
           'is_ours', 'is_rig']

#: Plugin name -> module-level class body.
PLUGINS = {'quadspot': QuadSpot, 'quadrig': QuadRig}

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
    version = tuple(dr.detail.llvm_version())
    if version < MIN_LLVM:
        raise LLVMVersionError(
            f"Mitsuba variant {variant!r} runs on libLLVM {'.'.join(map(str, version))}, but Dr.Jit "
            f"1.5 needs libLLVM 16 or newer (older ones abort the process). Fix: install a newer "
            f"one (Debian 12: 'apt-get install libllvm19'), or point DRJIT_LIBLLVM_PATH at it, "
            f"e.g. DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM-19.so")


#: The emitters' registry: their classes per variant (:class:`mi_quadspot.registry.Registry`).
REGISTRY = Registry('emitter', PLUGINS, check=check_llvm)
register, plugin_class, is_ours, install = (REGISTRY.register, REGISTRY.plugin_class, REGISTRY.is_ours,
                                            REGISTRY.install)
