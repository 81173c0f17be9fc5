"""Names that moved to another module: the old name keeps working for one release, with a DeprecationWarning.

Knows nothing of Mitsuba or Dr.Jit.
"""

import warnings

__all__ = ['moved_names']


def moved_names(module, moved):
    """A module ``__getattr__`` answering the names that moved away from ``module``.

    Parameter ``module`` (str): the old module's name (``__name__``).
    Parameter ``moved`` (dict): old name -> the module object that is its home now (same name there).
    Returns → the function to assign to the old module's ``__getattr__`` (PEP 562).
    """
    def __getattr__(name):
        home = moved.get(name)
        if home is None:
            raise AttributeError(f'module {module!r} has no attribute {name!r}')
        warnings.warn(f'{module}.{name} has moved to {home.__name__}.{name}; the old name will be '
                      f'removed in the next release', DeprecationWarning, stacklevel=2)
        return getattr(home, name)
    return __getattr__
