"""The well-posed learning's priors (``learning="well_posed"``, issue 11).

MAP learning of the paper's posterior has no finite maximum: along ``X → cX`` the dynamics
density grows without end as the latent points shrink, and the noise precisions ``α4``, ``β3``
grow as the points make the dynamics and the map ever more predictable (docs/model.md). The
well-posed learning removes each direction:

- **Latent scale.** The objective is evaluated at ``X̃ = m + c (X - m)``, the latents scaled
  about their mean ``m`` to a unit root-mean-square coordinate (`unit_scale`), so no scale is
  left to shrink (about the origin alone, the points would shrink about a far-off mean).
  With missing frames ``m`` and the scale are the observed frames' latents' (the free points
  of a gap must not take the spread). A fit stores ``X̃``.
- **Noise floors.** ``-ln p(α4) = r4 α4`` and ``-ln p(β3) = r3 β3`` (exponential priors). Where
  the data pull a precision up without end, their pull is at most ``n/2`` per e-fold (``n``
  the number of values the term models); the rate meets it at ``1/floor²``. So the dynamics
  noise std cannot go far below ``dynamics_floor`` times the mean latent step, nor the map
  noise std below ``map_floor`` times the (standardised, unit) signal:
  ``r4 = b d M / 2 (dynamics_floor · step)²``, ``r3 = D N / 2 · map_floor²``.
- **The other hyperparameters**, in units of unit-scale latents and standardised data, get
  weak normal priors on ``ln θ`` centred at ``ln 1`` in place of the paper's improper
  ``1/θ`` (which sends an unneeded scale to 0): sd `WIDTH_LOG_SD` on the inverse squared
  widths (``β2``, the dynamics RBF's ``α2``), whose length scales should be comparable to the
  spread of the latents (a much narrower map kernel makes every frame its own bump, and
  the map stops generalising), and sd `SCALE_LOG_SD` on the kernel scales.

All priors are densities of ``ln θ``, the parameters the optimiser works on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .kernels import DynamicsKernel

#: sd of the normal priors on ln θ: of the kernel scales, and of the inverse squared widths
SCALE_LOG_SD, WIDTH_LOG_SD = 3.0, 1.0


@dataclass(frozen=True)
class Priors:
    """The well-posed learning's prior rates (module docstring); hashable (part of the
    static `gpdm.objective.Structure`).

    Attributes:
        dynamics_rate: ``r4``, the rate of the exponential prior on the dynamics noise
            precision (the last α); 0 without dynamics.
        map_rate: ``r3``, the rate of the exponential prior on the map noise precision β3.
        alpha_sd: the sd of the normal prior on ``ln α_i`` of every α but the noise
            precision, in the paper's order (empty without dynamics).
    """

    dynamics_rate: float
    map_rate: float
    alpha_sd: tuple[float, ...] = ()


def unit_scale(
    X: jnp.ndarray, *others: jnp.ndarray | None, seen: np.ndarray | None = None
) -> tuple[jnp.ndarray | None, ...]:
    """``X̃ = m + c (X - m)``: latent points ``X (N, d)`` scaled about the mean ``m`` of the
    points ``X[seen]`` of the observed frames (None: all) to a unit root-mean-square
    coordinate of those, ``c = sqrt(N_obs d / ‖X[seen] - m‖²_F)``; then each of ``others``
    (inducing inputs ``(M, k·d)`` in the space of ``k`` stacked latent points, or None)
    scaled by the same map. Measured on the observed frames alone, so that the free points
    of missing frames cannot take the spread while the observed ones shrink."""
    X_seen = X if seen is None else X[seen]
    m = jnp.mean(X_seen, axis=0)
    c = jnp.sqrt(X_seen.size / jnp.sum((X_seen - m) ** 2))
    out = [m + c * (X - m)]
    for u in others:
        if u is None:
            out.append(None)
        else:
            mu = jnp.tile(m, u.shape[1] // m.shape[0])
            out.append(mu + c * (u - mu))
    return tuple(out)


def prior_nll(alpha: jnp.ndarray, beta: jnp.ndarray, priors: Priors) -> jnp.ndarray:
    """``-ln p(ln α, ln β)`` of the well-posed learning, without constants (module docstring).

    ``alpha`` in the paper's order (the last entry the noise precision; empty without
    dynamics), ``beta = (β1, β2, β3)``; β1 is held at 1 and has no prior.
    """
    value = priors.map_rate * beta[2] + jnp.log(beta[1]) ** 2 / (2 * WIDTH_LOG_SD**2)
    if alpha.shape[0]:
        sd = jnp.asarray(priors.alpha_sd)
        value = value + priors.dynamics_rate * alpha[-1]
        value = value + jnp.sum(jnp.log(alpha[:-1]) ** 2 / (2 * sd**2))
    return value


def alpha_sd(kernel: DynamicsKernel | None) -> tuple[float, ...]:
    """`Priors.alpha_sd` for ``kernel``: `WIDTH_LOG_SD` for its inverse widths, else
    `SCALE_LOG_SD`."""
    if kernel is None:
        return ()
    names = kernel.param_names[:-1]
    return tuple(WIDTH_LOG_SD if "inverse width" in n else SCALE_LOG_SD for n in names)


def well_posed_priors(
    Yc: Sequence[np.ndarray],
    masks: Sequence[np.ndarray] | None,
    *,
    kernel: DynamicsKernel | None,
    latent_dim: int,
    n_pairs: int,
    balance: float,
    velocity_dt: float | None,
    floors: tuple[float, float],
) -> Priors:
    """The rates of `Priors` for centred sequences ``Yc`` (``(T_i, D)``, any units).

    The mean latent step of unit-scale latents is estimated from the data, without a fit:
    the mean frame-to-frame distance of the observed consecutive frames over the
    root-mean-square distance of the observed frames from their mean, times ``sqrt(d)``
    (unit-scale latents have that root-mean-square norm). It is free of the data's units
    and of the frame rate's effect on the latent spread; ``velocity_dt`` divides it for
    velocity dynamics (Eq. 14), whose targets are steps over dt. ``n_pairs`` is M, the
    number of dynamics pairs (0 without dynamics); ``kernel`` the dynamics kernel (None for
    the GPLVM).
    """
    dynamics_floor, map_floor = floors
    steps, poses = [], []
    for j, Y in enumerate(Yc):
        seen = np.ones(len(Y), bool) if masks is None else ~np.asarray(masks[j])
        both = seen[1:] & seen[:-1]
        steps.append(np.linalg.norm(np.diff(Y, axis=0)[both], axis=1))
        poses.append(Y[seen])
    obs, steps = np.concatenate(poses), np.concatenate(steps)
    spread = math.sqrt(float(np.mean(np.sum((obs - obs.mean(axis=0)) ** 2, axis=1))))
    if not spread > 0:
        raise InputError("Y: every observed frame is the same pose; there is nothing to learn")
    if n_pairs and not len(steps):
        raise InputError(
            "missing: no two consecutive frames are observed, so the data give no step for "
            "the well-posed learning's dynamics noise floor; observe some consecutive frames "
            "or use another learning"
        )
    step = float(np.mean(steps)) / spread * math.sqrt(latent_dim) if n_pairs else 0.0
    if velocity_dt is not None:
        step /= velocity_dt
    D = obs.shape[1]
    return Priors(
        dynamics_rate=balance * latent_dim * n_pairs / 2 * (dynamics_floor * step) ** 2,
        map_rate=D * len(obs) / 2 * map_floor**2,
        alpha_sd=alpha_sd(kernel),
    )
