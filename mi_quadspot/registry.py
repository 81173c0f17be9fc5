"""Registering Python plugins with Mitsuba for every variant: one mechanism for the emitters and the integrators.

A plugin class is written once, at module level, as a plain class body.  What must be per variant is
only its base: a class derived from one variant's ``mi.Emitter`` is silently dropped from scenes of
another (MITSUBA_NOTES.md), and nanobind allows a bound class a single base, so the body cannot be
a mixin either.  :meth:`Registry.plugin_class` therefore makes, per variant, a class with that
variant's base and the body as its namespace; :meth:`Registry.register` registers those classes for
the active variant; :meth:`Registry.install` does it now and after every ``mi.set_variant``.
"""

import mitsuba as mi

__all__ = ['Registry']


class Registry:
    """The plugins of one kind.

    Parameter ``kind`` (str): ``'emitter'`` or ``'integrator'`` (Mitsuba's ``register_<kind>`` and
    the base class ``mi.Emitter`` / ``mi.SamplingIntegrator`` of the active variant).
    Parameter ``plugins`` (dict): plugin name -> module-level class body.
    Parameter ``check`` (callable or None): called with the variant before it is registered
    (the emitters' libLLVM check).
    """

    _BASES = {'emitter': 'Emitter', 'integrator': 'SamplingIntegrator'}

    def __init__(self, kind, plugins, check=None):
        self.kind, self.plugins, self.check = kind, plugins, check
        self.registered = {}   # variant -> {plugin name: the class registered for it}
        self.ours = set()      # every class made by plugin_class, in any variant
        self.installed = False

    def plugin_class(self, body):
        """The class of the module-level ``body`` for the active variant, with that variant's base.

        ``body`` may derive from another body (a variant of a plugin, as in the benchmarks); the
        namespaces are merged along its MRO.
        """
        namespace = {}
        for klass in reversed(body.__mro__[:-1]):  # without object
            namespace.update({k: v for k, v in vars(klass).items() if k not in ('__dict__', '__weakref__')})
        return type(body.__name__, (getattr(mi, self._BASES[self.kind]),), namespace)

    def register(self, variant=None):
        """Register every plugin for ``variant`` (default: the active one); returns ``{name: class}``."""
        variant = variant or mi.variant()
        if variant is None:
            return None
        if variant != mi.variant():
            raise ValueError(f'register({variant!r}) needs that variant to be active (mi.set_variant)')
        if self.check is not None:
            self.check(variant)
        register_plugin = getattr(mi, f'register_{self.kind}')
        classes = {}
        for name, body in self.plugins.items():
            cls = self.plugin_class(body)
            register_plugin(name, lambda props, cls=cls: cls(props))
            classes[name] = cls
            self.ours.add(cls)
        self.registered[variant] = classes
        return classes

    def is_ours(self, plugin):
        """Whether a scene's emitter or integrator is one of these plugins."""
        return type(plugin) in self.ours

    def _on_variant_change(self, old, new):
        if new is not None and new not in self.registered:
            self.register(new)

    def install(self, mitsuba=mi):
        """Register for the active variant now and for every later one (idempotent)."""
        if not self.installed:
            mitsuba.detail.add_variant_callback(self._on_variant_change)
            self.installed = True
        if mitsuba.variant() is not None and mitsuba.variant() not in self.registered:
            self.register()
