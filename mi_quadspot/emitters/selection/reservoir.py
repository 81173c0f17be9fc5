"""The selection's random stream and its two reservoir steps: weighted reservoir sampling over a list, and resampling of candidates.

Both choose one of a sequence of weighted items in one pass, keeping the pick so far; the
first by exact weights (:func:`scan`, Chao 1982), the second by the ratio of a candidate's
exact weight to its proposal probability (:func:`resample`, Talbot et al. 2005).
"""

import drjit as dr
import mitsuba as mi

__all__ = ['seed', 'next_uniform', 'scan', 'resample']


def seed(sample):
    """The state of a per-lane stream of variates from a variate ``sample`` in [0, 1) (its bits, scrambled)."""
    state, _ = next_uniform(dr.reinterpret_array(mi.UInt32, mi.Float(sample)) ^ 0x9E3779B9)
    return state


def next_uniform(state):
    """``(state, u)``: the next state of a 32-bit LCG and a uniform ``u`` in [0, 1) from it.

    PCG's RXS-M-XS output permutation of an LCG (O'Neill 2014), in 32-bit integer
    arithmetic, which the vector units run natively (Jarzynski and Olano, "Hash
    Functions for GPU Rendering", JCGT 2020, ``pcg``). The top 24 bits give ``u``.
    """
    state = state * 747796405 + 2891336453
    word = ((state >> ((state >> 28) + 4)) ^ state) * 277803737
    word = (word >> 22) ^ word
    return state, mi.Float(word >> 8) * (1.0 / 16777216.0)


def scan(importance, point, active, segments, sample=None):
    """Sum of ``importance.exact`` over ``segments``; with ``sample``, also choose one of them.

    A list of fixtures to scan is a list of segments ``(family or None, table, first, count)``:
    fixtures ``table[first:first + count]``, all of ``family`` when it is given (one profile per
    loop step: a ``dr.switch`` per step cost three times the step).

    Weighted reservoir sampling (Chao 1982): step ``k`` keeps fixture ``j_k`` with
    probability ``w_k / (w_1 + ... + w_k)``, so that the fixture kept at the end was
    chosen with probability ``w_j / total``, as inverting the cdf would give, at one
    evaluation per fixture instead of two (a sum, then a search). Each step's variate
    comes from a stream seeded by ``sample`` (:func:`next_uniform`), so the choice is
    exact in distribution at any list length; rescaling one variate per step would
    lose its bits over hundreds of fixtures.

    Returns → (total, chosen fixture, its importance).
    """
    state = mi.UInt32(0) if sample is None else seed(sample)
    total, chosen, w_chosen = mi.Float(0.0), mi.UInt32(0), mi.Float(0.0)
    for fam, tab, first, count in segments:
        def body(k, total, chosen, w_chosen, state, fam=fam, tab=tab, first=first):
            j = dr.gather(mi.UInt32, tab, first + k, active)
            w = importance.exact(j, point, active, fam)
            total = total + w
            if sample is None:
                return k + 1, total, chosen, w_chosen, state
            state, u = next_uniform(state)
            take = (w > 0) & (u * total < w)
            return k + 1, total, dr.select(take, j, chosen), dr.select(take, w, w_chosen), state
        _, total, chosen, w_chosen, state = dr.while_loop(
            (mi.UInt32(0), total, chosen, w_chosen, state),
            lambda k, *rest, count=count: active & (k < count), body,
            label='quadrig_select' if sample is not None else 'quadrig_total')
    return total, chosen, w_chosen


def resample(importance, point, sample, active, m, candidate):
    """Resampled importance sampling (Talbot et al. 2005) of ``m`` candidates by their exact contributions.

    ``candidate(xi, lanes)`` → (fixture, probability) draws one, given a variate (probability 0:
    no fixture); the ``m`` draws take ``sample.x`` rotated by ``k / m`` (each one alone
    distributed as a draw, which keeps the estimator unbiased, and together stratified).
    Candidate ``k`` with probability ``p_k`` and exact importance ``w_k`` is kept with probability
    ``(w_k / p_k) / sum_j (w_j / p_j)`` (a reservoir on ``sample.y``), and the effective
    probability is ``w_i / ((1 / m) sum_j w_j / p_j)``. Where no candidate lights the point
    the sample is lost (probability 0, weight 0), not biased.

    Returns → (fixture, effective probability; 0 where none was kept).
    """
    x = mi.Float(sample.x)

    def body(k, total, chosen, w_chosen, u):
        xi = x + mi.Float(k) * (1.0 / m)
        xi = dr.select(xi >= 1, xi - 1, xi)
        i, prob = candidate(xi, active)
        ok = active & (prob > 0)
        w = dr.select(ok, importance.exact(i, point, ok), 0.0)
        r = dr.select(ok & (w > 0), w / dr.select(ok, prob, 1.0), 0.0)
        total = total + r
        keep = r / dr.select(total > 0, total, 1.0)
        take = (r > 0) & (u < keep)
        u = dr.select(take, u / dr.select(keep > 0, keep, 1.0),
                      (u - keep) / dr.select(keep < 1, 1 - keep, 1.0))
        u = dr.clip(u, 0.0, dr.one_minus_epsilon(mi.Float))
        return k + 1, total, dr.select(take, i, chosen), dr.select(take, w, w_chosen), u
    # A loop, not m copies of the candidate's code: the kernel does not grow with m.
    _, total, chosen, w_chosen, _ = dr.while_loop(
        (mi.UInt32(0), mi.Float(0.0), mi.UInt32(0), mi.Float(0.0), mi.Float(sample.y)),
        lambda k, *rest: active & (k < m), body, label='quadrig_resample')
    valid = active & (total > 0) & (w_chosen > 0)
    return chosen, dr.select(valid, w_chosen * m / dr.select(valid, total, 1.0), 0.0)
