"""The engine of every fit: Adam on scaled variables with a cosine learning-rate decay, projected onto the valid set after each step; and what a fit returns."""

import math
from dataclasses import dataclass, field

import numpy as np

from .. import profiles

__all__ = ['FitResult', 'minimize', 'ANGLE_UNIT', 'FINAL_LR_SHARE']

ANGLE_UNIT = 10.0     # degrees per unit of an angle variable
#: Share of the learning rate left at the last iteration (cosine decay).
FINAL_LR_SHARE = 0.02


@dataclass
class FitResult:
    """What a fit returns.

    ``values``: fitted parameter -> value (float; list for a colour; for
    ``to_world`` a dict with ``matrix``, ``position`` and ``direction``, the
    beam axis in world space).  ``start``: the same at the start.
    ``loss_history``: the loss at each iteration, before its step.
    ``loss``: the loss of the fitted values.  ``image``: the render with the
    fitted values (``fit_scene``), else None.  ``info``: extras (``tau``,
    ``rms``, the profile's angles) where they apply.
    """

    values: dict
    start: dict
    loss_history: list
    loss: float
    image: object = None
    iterations: int = 0
    seconds: float = 0.0
    info: dict = field(default_factory=dict)

    def to_json(self):
        """A JSON-ready dict (no image)."""
        return {'values': self.values, 'start': self.start, 'loss': self.loss,
                'loss_history': [float(x) for x in self.loss_history],
                'iterations': self.iterations, 'seconds': self.seconds, 'info': self.info}


def _learning_rate(lr, iteration, iterations):
    """Cosine decay from ``lr`` to ``FINAL_LR_SHARE * lr`` over the run."""
    progress = iteration / max(iterations - 1, 1)
    return lr * (FINAL_LR_SHARE + (1 - FINAL_LR_SHARE) * 0.5 * (1 + math.cos(math.pi * progress)))


def minimize(loss_fn, x0, valid, iterations=100, lr=0.1, callback=None, Float=None):
    """Minimise ``loss_fn`` over named variables with Adam, never leaving the valid set.

    Parameter ``loss_fn`` (callable): dict name -> attached Dr.Jit array ->
    a Dr.Jit scalar loss (width 1).
    Parameter ``x0`` (dict name -> list of floats): the start; must be valid.
    Parameter ``valid`` (callable): dict name -> NumPy array -> bool; a step
    that is not valid (or not finite) is halved until it is (see :func:`_project`).
    Parameter ``lr`` (float): Adam's learning rate at the start (decays by a cosine).
    Parameter ``callback`` (callable or None): ``callback(iteration, loss, x)``
    after each step; returning True stops the run.
    Parameter ``Float``: the Dr.Jit array type (default ``mi.Float`` of the variant).

    Returns → (x: dict name -> NumPy array, loss_history: list of floats).
    """
    import drjit as dr
    from drjit.opt import Adam  # what mi.ad.Adam is; this needs no Mitsuba variant
    if Float is None:
        import mitsuba as mi
        Float = mi.Float
    x = {name: np.asarray(value, dtype=np.float64) for name, value in x0.items()}
    if not valid(x):
        raise profiles.ProfileError(f'the start {x} is not valid')
    opt = Adam(lr=lr)
    for name, value in x.items():
        opt[name] = Float(value)
    history = []
    for iteration in range(iterations):
        opt.set_learning_rate(_learning_rate(lr, iteration, iterations))
        loss = loss_fn({name: opt[name] for name in x})
        dr.backward(loss)
        history.append(float(dr.detach(loss)[0]))
        opt.step()
        x = _project(x, {name: np.array(opt[name], dtype=np.float64) for name in x}, valid)
        for name, value in x.items():
            opt[name] = Float(value)  # keeps Adam's moments
        if callback is not None and callback(iteration, history[-1], x):
            break
    return x, history


def _shorten(x, proposed, valid, halvings):
    """``proposed`` moved back toward the valid ``x`` until valid and finite, or None."""
    for _ in range(halvings):
        if all(np.isfinite(v).all() for v in proposed.values()) and valid(proposed):
            return proposed
        proposed = {name: 0.5 * (x[name] + proposed[name]) for name in x}
    return None


def _project(x, proposed, valid):
    """The step from ``x`` to ``proposed``, shortened until valid; else each variable's own step alone
    (so that a fit can slide along a limit that couples two angles); else no step."""
    step = _shorten(x, proposed, valid, 20)
    if step is not None:
        return step
    for name in x:
        alone = _shorten(x, dict(x, **{name: proposed[name]}), valid, 10)
        if alone is not None:
            x = alone
    return x
