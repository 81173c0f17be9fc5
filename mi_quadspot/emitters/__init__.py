"""The Mitsuba plugins of mi_quadspot and their registration for every variant.

A plugin class is written once, at module level (``QuadSpot`` in
:mod:`.quadspot`, ``QuadRig`` in :mod:`.quadrig`), as a plain class body.  What must be per variant is only
its base: a class derived from one variant's ``mi.Emitter`` is silently
dropped from scenes of another (MITSUBA_NOTES.md), and nanobind allows a
bound class a single base, so the body cannot be a mixin either.
:func:`plugin_class` therefore makes, per variant, a class with that
variant's ``mi.Emitter`` as its base and the module-level body as its
namespace: one line.  :func:`register` registers those classes for the
active variant; :func:`install` does it now and after every
``mi.set_variant``.
"""

import drjit as dr
import mitsuba as mi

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


#: Variant -> {plugin name: the class registered for it}.
_registered = {}


def register(variant=None):
    """Register every plugin for ``variant`` (default: the active one); returns ``{name: class}``."""
    variant = variant or mi.variant()
    if variant is None:
        return None
    if variant != mi.variant():
        raise ValueError(f'register({variant!r}) needs that variant to be active (mi.set_variant)')
    check_llvm(variant)
    classes = {}
    for name, body in PLUGINS.items():
        cls = plugin_class(body)
        mi.register_emitter(name, lambda props, cls=cls: cls(props))
        classes[name] = cls
        _ours.add(cls)
    _registered[variant] = classes
    return classes


def plugin_class(body):
    """The class of the module-level ``body`` for the active variant: ``mi.Emitter`` as its base.

    ``body`` may derive from another body (a variant of a plugin, as in the
    benchmarks); the namespaces are merged along its MRO.
    """
    namespace = {}
    for klass in reversed(body.__mro__[:-1]):  # without object
        namespace.update({k: v for k, v in vars(klass).items() if k not in ('__dict__', '__weakref__')})
    return type(body.__name__, (mi.Emitter,), namespace)


#: Every class made by plugin_class, in any variant.
_ours = set()


def is_ours(emitter):
    """Whether a scene's emitter is one of this package's plugins (then it has ``metadata()``)."""
    return type(emitter) in _ours


def _on_variant_change(old, new):
    if new is not None and new not in _registered:
        register(new)


_installed = []


def install(mitsuba=mi):
    """Register for the active variant now and for every later one (idempotent)."""
    if not _installed:
        mitsuba.detail.add_variant_callback(_on_variant_change)
        _installed.append(True)
    if mitsuba.variant() is not None and mitsuba.variant() not in _registered:
        register()
