"""``exact``: every fixture by its exact contribution at the point (cost N per shadow ray, no added variance)."""

from . import Selection

__all__ = ['Exact']


class Exact(Selection):
    """``p_i`` = importance_i / sum of all importances (:class:`.Importance`): one pass over all
    fixtures (weighted reservoir sampling, one loop per profile family)."""

    name = 'exact'

    def __init__(self, importance, tree=None, grid=None):
        self.importance = importance

    def sample(self, point, sample, active):
        imp = self.importance
        return imp.choose(point, sample.x, active, imp.all_fixtures(active))

    def pmf(self, point, index, active):
        imp = self.importance
        return imp.share(index, point, active, imp.all_fixtures(active))
