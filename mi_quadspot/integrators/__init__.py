"""The integrators of mi_quadspot and their registration for every variant.

``quadvolpath`` (:mod:`.quadvolpath`): a volumetric path tracer that samples scattering
distances toward the spotlight beams (equi-angular sampling, :mod:`.equiangular`, inside each
fixture's cone, :mod:`.cones`, the fixture chosen per ray segment, :mod:`.segments`, from the
emitters' beam table, :mod:`.beams`), MIS-combined with free flight.

As for the emitters (:mod:`mi_quadspot.emitters`), the plugin is a module-level class body and
:func:`plugin_class` makes, per variant, a class with that variant's ``mi.SamplingIntegrator``
as its base; :func:`install` registers it now and after every ``mi.set_variant``.
"""

import mitsuba as mi

from .quadvolpath import QuadVolpath

__all__ = ['PLUGINS', 'plugin_class', 'register', 'install']

#: Plugin name -> module-level class body.
PLUGINS = {'quadvolpath': QuadVolpath}

#: Variant -> {plugin name: the class registered for it}.
_registered = {}


def plugin_class(body):
    """The class of ``body`` for the active variant, with ``mi.SamplingIntegrator`` as its base."""
    namespace = {k: v for k, v in vars(body).items() if k not in ('__dict__', '__weakref__')}
    return type(body.__name__, (mi.SamplingIntegrator,), namespace)


def register(variant=None):
    """Register every integrator for ``variant`` (default: the active one); returns ``{name: class}``."""
    variant = variant or mi.variant()
    if variant is None:
        return None
    if variant != mi.variant():
        raise ValueError(f'register({variant!r}) needs that variant to be active (mi.set_variant)')
    classes = {}
    for name, body in PLUGINS.items():
        cls = plugin_class(body)
        mi.register_integrator(name, lambda props, cls=cls: cls(props))
        classes[name] = cls
    _registered[variant] = classes
    return classes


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
