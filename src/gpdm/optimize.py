"""The one L-BFGS driver of gpdm: scipy's L-BFGS-B on a JAX value-and-gradient, guarded.

Learning (`gpdm.fit`) and inference with a learned model (`gpdm.infer`) both minimise through
`lbfgs`. A point where the objective or its gradient is not finite (a kernel matrix that
cannot be factorised, an overflow) is answered with ``+inf`` and a zero gradient, so the line
search backs off instead of stepping into it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

#: L-BFGS-B's memory (pairs of steps and gradient changes)
MAXCOR = 20


@dataclass
class Evaluations:
    """What the guarded objective saw: the number of calls and the largest jitter reported."""

    count: int = 0
    max_jitter: float = 0.0


def guarded(
    value_and_grad: Callable[[jnp.ndarray], tuple[tuple, jnp.ndarray]],
    shape: tuple[int, ...],
    seen: Evaluations,
) -> Callable[[np.ndarray], tuple[float, np.ndarray]]:
    """scipy's ``fun(θ) -> (value, gradient)`` from a JAX ``value_and_grad(x)``.

    ``value_and_grad`` takes ``x`` of ``shape`` and returns ``((value, jitter), gradient)``.
    Non-finite values or gradients become ``(inf, 0)``; ``seen`` counts the calls and keeps
    the largest jitter of the finite ones.
    """

    def fun(theta: np.ndarray) -> tuple[float, np.ndarray]:
        (value, jitter), grad = value_and_grad(jnp.asarray(theta.reshape(shape)))
        seen.count += 1
        value, grad = float(value), np.asarray(grad, dtype=np.float64).ravel()
        if not (math.isfinite(value) and np.all(np.isfinite(grad))):
            return math.inf, np.zeros_like(theta)
        seen.max_jitter = max(seen.max_jitter, float(jitter))
        return value, grad

    return fun


def lbfgs(
    fun: Callable[[np.ndarray], tuple[float, np.ndarray]],
    x0: np.ndarray,
    *,
    max_iter: int,
    ftol: float,
    gtol: float,
    bounds: list[tuple[float | None, float | None]] | None = None,
    callback: Callable | None = None,
):
    """Minimise ``fun`` (value and gradient, e.g. from `guarded`) from ``x0`` by L-BFGS-B.

    ``ftol`` is the relative decrease of the value below which it stops, ``gtol`` the largest
    projected gradient entry; ``callback(intermediate_result)`` after each iteration may raise
    ``StopIteration`` to stop. Returns scipy's ``OptimizeResult``.
    """
    from scipy.optimize import minimize  # on first use: it takes 0.7 s to import

    return minimize(
        fun,
        np.asarray(x0, dtype=np.float64).ravel(),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        callback=callback,
        options={"maxiter": max_iter, "ftol": ftol, "gtol": gtol, "maxcor": MAXCOR},
    )


@dataclass(frozen=True)
class Optimum:
    """What `minimize_points` returns.

    Attributes:
        X: the optimised points; value: the objective there; start_value: at the start.
        n_iter: L-BFGS iterations; converged: tolerances met; message: the optimiser's.
    """

    X: np.ndarray
    value: float
    start_value: float
    n_iter: int
    converged: bool
    message: str


def minimize_points(
    value_and_grad: Callable[[jnp.ndarray], tuple[tuple, jnp.ndarray]],
    X0: np.ndarray,
    *,
    max_iter: int,
    gtol: float = 1e-6,
) -> Optimum:
    """Minimise an objective of latent points ``X (n, d)`` from ``X0``, never ending above it.

    ``value_and_grad(X)`` returns ``((value, jitter), gradient)``. If the optimiser ends above
    the start (it should not), ``X0`` is returned.
    """
    shape = X0.shape
    fun = guarded(value_and_grad, shape, Evaluations())
    x0 = np.asarray(X0, dtype=np.float64).ravel()
    start = fun(x0)[0]
    res = lbfgs(fun, x0, max_iter=max_iter, ftol=1e-12, gtol=gtol)
    if not res.fun <= start:
        return Optimum(x0.reshape(shape), start, start, int(res.nit), False, str(res.message))
    return Optimum(
        res.x.reshape(shape),
        float(res.fun),
        start,
        int(res.nit),
        bool(res.success),
        str(res.message),
    )
