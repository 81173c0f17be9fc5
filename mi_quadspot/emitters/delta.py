"""What every delta light of this package answers alike: it is a point, so no density of directions or positions, and nothing to see."""

import mitsuba as mi

__all__ = ['DeltaLight']


class DeltaLight:
    """Body shared by ``QuadSpot`` and ``QuadRig`` (merged into each per-variant class by
    :func:`mi_quadspot.emitters.plugin_class`): a delta light has no pdf of directions or
    positions (there is no MIS partner) and emits no radiance toward a camera ray."""

    def pdf_direction(self, it, ds, active=True):
        return mi.Float(0.0)

    def pdf_position(self, ps, active=True):
        return mi.Float(0.0)

    def eval(self, si, active=True):
        return mi.Spectrum(0.0)
