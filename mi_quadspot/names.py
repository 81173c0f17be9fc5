"""Names that users type: the one "did you mean" hint for a misspelt parameter, key, fixture or attribute.

Used by the emitters (XML parameters, rig tables), the batch job checks and the command line, so
that every misspelling is answered the same way.  Knows nothing of Mitsuba or Dr.Jit.
"""

import difflib

__all__ = ['close_names', 'did_you_mean']


def close_names(word, choices, n=1):
    """Parameter ``word`` (str), ``choices`` (iterable of str), ``n`` (int): the at most ``n``
    choices closest to ``word`` (difflib's ratio of 0.6 or more), best first.  Returns → list of str."""
    return difflib.get_close_matches(str(word), [str(c) for c in choices], n=n)


def did_you_mean(word, choices, n=1):
    """The hint ``" (did you mean 'x'?)"`` for ``word`` among ``choices`` (several joined by commas
    when ``n`` > 1), or ``''`` when nothing is close.  Returns → str, ready to append to a message."""
    close = close_names(word, choices, n)
    return f" (did you mean {', '.join(map(repr, close))}?)" if close else ''
