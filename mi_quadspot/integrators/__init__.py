"""The integrators of mi_quadspot and their registration for every variant.

``quadvolpath`` (:mod:`.quadvolpath`): a volumetric path tracer that samples scattering
distances toward the spotlight beams (equi-angular sampling, :mod:`.equiangular`, inside each
fixture's cone, :mod:`.cones`, the fixture chosen per ray segment, :mod:`.segments`, from the
emitters' beam table, :mod:`.beams`), MIS-combined with free flight.

As for the emitters, the plugin is a module-level class body; :mod:`mi_quadspot.registry` makes,
per variant, a class with that variant's ``mi.SamplingIntegrator`` as its base and registers it
now and after every ``mi.set_variant`` (:func:`install`).
"""

from ..registry import Registry
from .quadvolpath import QuadVolpath

__all__ = ['PLUGINS', 'plugin_class', 'register', 'install']

#: Plugin name -> module-level class body.
PLUGINS = {'quadvolpath': QuadVolpath}

#: The integrators' registry: their classes per variant (:class:`mi_quadspot.registry.Registry`).
REGISTRY = Registry('integrator', PLUGINS)
register, plugin_class, install = REGISTRY.register, REGISTRY.plugin_class, REGISTRY.install
