"""The fitted state of a GPDM: data, settings, learned values and the factorised predictor, frozen.

A `FittedState` is built once, when a fit ends, a model is loaded or a state is given
(`FittedState.build`), and never changes: its arrays are read-only NumPy copies and its
predictor (the training kernels factorised once, `gpdm.predict.Predictor`) is made from those
same arrays, so a prediction can never answer from values other than the ones the state shows.
A different state (a refit, other values) is a new object.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .objective import Structure, evaluate, structure
from .predict import Predictor, build_predictor, map_cache
from .priors import well_posed_priors
from .runtime import compute
from .settings import Settings


def frozen(a, dtype=np.float64) -> np.ndarray:
    """A read-only copy of ``a``."""
    out = np.array(a, dtype=dtype)
    out.setflags(write=False)
    return out


def w_prior_in_data_units(kappa2: float | None, scale: float) -> float | None:
    """κ² of the W prior for data in their units, given κ² for the data divided by ``scale``.

    ``w`` of the data ``Y`` is ``w_s / scale`` for the ``w_s`` of ``Y / scale``, so the same
    prior on ``w_s`` has variance ``κ² / scale²`` on ``w``.
    """
    return None if kappa2 is None else kappa2 / scale**2


def constant_mask(Y_obs: np.ndarray) -> np.ndarray:
    """Which channels of observed poses ``Y_obs (N, D)`` are constant: standard deviation at
    most ``1e-12`` times the largest, shape ``(D,)``."""
    spread = Y_obs.std(axis=0)
    return spread <= 1e-12 * spread.max()


def moving_channels(Yc: Sequence[np.ndarray], masks: Sequence[np.ndarray] | None):
    """The channels of sequences ``Yc`` (``(T_i, D)``) that are not constant on the observed
    frames (`constant_mask`), as a tuple of indices, or None when every channel moves. A
    constant channel's data term in the map is zero, so it carries nothing about the latents
    or the kernel; left in, its share of ``D/2 ln|K_Y|`` only rewards a smaller ``K_Y`` (less
    map noise)."""
    constant = constant_mask(
        np.concatenate(Yc if masks is None else [a[~m] for a, m in zip(Yc, masks)])
    )
    if constant.all():
        raise InputError("Y: every channel is constant; there is nothing to learn")
    return None if not constant.any() else tuple(int(k) for k in np.flatnonzero(~constant))


def model_structure(
    settings: Settings,
    Yc: Sequence[np.ndarray],
    masks: Sequence[np.ndarray] | None,
    w_prior_variance: float | None,
) -> Structure:
    """The objective's `Structure` for ``settings`` and centred sequences ``Yc`` (their
    ``masks``), with the W prior ``w_prior_variance`` in the units of ``Yc``; the well-posed
    learning's prior rates come from the data (`gpdm.priors.well_posed_priors`), from the
    channels that enter the map term (`Settings.omits_constant`, `moving_channels`)."""
    resolved = settings.resolve(Yc[0].shape[1])
    s = structure(
        [len(a) for a in Yc],
        settings.kernel,
        velocity=settings.velocity,
        dt=settings.dt,
        balance=resolved.balance,
        w_prior_variance=w_prior_variance,
        masks=masks,
        sparse_method=settings.sparse,
    )
    if settings.omits_constant:
        s = dataclasses.replace(s, channels=moving_channels(Yc, masks))
    if resolved.method != "well_posed":
        return s
    priors = well_posed_priors(
        [s.in_map(a) for a in Yc],
        masks,
        kernel=s.kernel,
        latent_dim=settings.latent_dim,
        n_pairs=0 if s.kernel is None else len(s.dynamics_index()[1]),
        balance=s.balance,
        velocity_dt=settings.dt if settings.velocity else None,
        floors=(settings.dynamics_floor, settings.map_floor),
    )
    return dataclasses.replace(s, priors=priors)


@dataclass(frozen=True, eq=False)
class FitInfo:
    """How the state was reached.

    Attributes:
        value: the objective ``L`` at the state.
        history: ``L`` after each optimiser iteration (read-only; empty when not fitted here).
        n_iter, n_eval: optimiser iterations and objective evaluations (None when not fitted).
        converged: whether the optimiser met its tolerances (None when not fitted).
        message: the optimiser's message (None when not fitted).
        choice: the candidates of ``dynamics_choice="auto"`` with their generation scores,
            ``(("learned", score), ...)`` in the order fitted (`gpdm.choice`; the state's settings
            name the one kept), or None when no choice was made.
    """

    value: float
    history: np.ndarray
    n_iter: int | None = None
    n_eval: int | None = None
    converged: bool | None = None
    message: str | None = None
    choice: tuple[tuple[str, float], ...] | None = None


@dataclass(frozen=True, eq=False)
class FittedState:
    """A learned GPDM (see the module docstring). Build it with `FittedState.build`.

    Attributes:
        settings: the `Settings` it was learned with.
        Y: centred training poses, a tuple of read-only ``(T_i, D)`` arrays.
        X: their latent points, read-only ``(T_i, d)`` arrays.
        alpha, beta, w: hyperparameters (paper order) and channel scales, read-only.
        mean: the centring vector ``(D,)``, read-only.
        missing: read-only missing-frame masks ``(T_i,)``, or None.
        scale: the data scale σ the fit worked in (`gpdm.fit.learn`; 1 when it did not
            standardise); the W prior's κ² is ``w_prior_variance`` in units of σ⁻², so the
            state's objective is the fitted one in data units.
        structure: the objective's static structure (layout, kernel, balance, observed frames).
        fit: a `FitInfo`.
        predictor: the training kernels factorised once.
        inducing: a sparse model's inducing inputs ``(U_Y (M, d), U_X (M, order·d) or None)``
            (read-only; `gpdm.sparse`), or None for the exact model.
    """

    settings: Settings
    Y: tuple[np.ndarray, ...]
    X: tuple[np.ndarray, ...]
    alpha: np.ndarray
    beta: np.ndarray
    w: np.ndarray
    mean: np.ndarray
    missing: tuple[np.ndarray, ...] | None
    scale: float
    structure: Structure
    fit: FitInfo
    predictor: Predictor
    inducing: tuple[np.ndarray, np.ndarray | None] | None = None

    @classmethod
    @compute
    def build(
        cls,
        settings: Settings,
        Y: Sequence[np.ndarray],
        X: Sequence[np.ndarray],
        alpha,
        beta,
        w,
        mean,
        missing: Sequence[np.ndarray] | None,
        fit: FitInfo | None = None,
        scale: float = 1.0,
        inducing: Sequence[np.ndarray | None] | None = None,
    ) -> FittedState:
        """Freeze checked values into a state and factorise its kernels.

        ``Y`` are centred poses per sequence (missing frames' values are not used); with
        ``fit=None`` the objective is evaluated here (raising for values that do not fit).
        ``scale`` and ``inducing`` are the attributes of those names.
        """
        Y = tuple(frozen(a) for a in Y)
        X = tuple(frozen(a) for a in X)
        masks = None if missing is None else tuple(frozen(m, bool) for m in missing)
        s = model_structure(
            settings, Y, masks, w_prior_in_data_units(settings.w_prior_variance, scale)
        )
        alpha = frozen(np.ones(0) if s.kernel is None else alpha)
        beta, w, mean = frozen(beta), frozen(w), frozen(mean)
        inducing = _checked_inducing(inducing, settings.inducing, X, s)
        if fit is None:
            fit = FitInfo(evaluate(Y, X, alpha, beta, w, s, inducing)[0], frozen(np.zeros(0)))
        Y_obs = np.concatenate(Y)[s.observed_index()]
        predictor = build_predictor(np.concatenate(X), Y_obs, alpha, beta, w, mean, s, inducing)
        return cls(
            settings, Y, X, alpha, beta, w, mean, masks, float(scale), s, fit, predictor, inducing
        )

    @property
    def latent_dim(self) -> int:
        return self.X[0].shape[1]

    @property
    def n_channels(self) -> int:
        return self.mean.shape[0]

    @property
    def order(self) -> int:
        return self.structure.order

    @property
    def dynamics(self) -> Structure:
        """The dynamics settings alone: the static key of the prediction functions."""
        return self.structure.dynamics_only()

    @compute
    def neg_log_posterior(self) -> float:
        """The objective ``L`` of Eq. 15 at this state (evaluated anew)."""
        values = (self.Y, self.X, self.alpha, self.beta, self.w, self.structure, self.inducing)
        return evaluate(*values)[0]

    def observed_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X_obs (N_obs, d), Y_obs (N_obs, D))``: the latents and centred poses of the
        training frames that enter the map, concatenated over the sequences."""
        index = self.structure.observed_index()
        return np.concatenate(self.X)[index], np.concatenate(self.Y)[index]

    def predictor_given(
        self, X_new: np.ndarray, Y_new: np.ndarray, mask: np.ndarray | None
    ) -> Predictor:
        """The predictor whose map GP is also given a new sequence's observed poses.

        The centred poses ``Y_new (T, D)`` of the frames where ``mask (T,)`` is False (None:
        all) join the training poses at their latents ``X_new (T, d)``, the values held, so
        the map's mean is the GP's given the training poses and those (paper §2, "Multiple
        sequences"), as it is for a training sequence's own missing frames. The dynamics stay
        the training data's: the new latents are estimates, not data. The map's kernel matrix
        over both is factorised anew (backward stable; ``O((N + n)³)`` for the exact model,
        ``O((N + n) M²)`` for a sparse one): a partitioned update of the cached inverse costs
        ``O(N² n)`` but lost four digits against it on a MAP model with β3 near the box.
        """
        seen = np.ones(len(X_new), bool) if mask is None else ~np.asarray(mask)
        X_train, Y_train = self.observed_frames()
        X_obs = np.concatenate([X_train, X_new[seen]])
        Y_obs = np.concatenate([Y_train, Y_new[seen]])
        U_Y = None if self.inducing is None else self.inducing[0]
        return self.predictor._replace(map=map_cache(X_obs, Y_obs, self.beta, U_Y))

    def training_latents(self, Y: np.ndarray, mask: np.ndarray) -> np.ndarray | None:
        """The latents of the training sequence equal to centred ``Y (T, D)`` on its observed
        frames, with the same ``mask``; None when there is none."""
        for j, (Yt, Xt) in enumerate(zip(self.Y, self.X)):
            mt = np.zeros(len(Yt), bool) if self.missing is None else self.missing[j]
            if Yt.shape == Y.shape and np.array_equal(mt, mask):
                if np.array_equal(Y[~mask], Yt[~mask]):
                    return Xt
        return None


def _checked_inducing(inducing, M: int | None, X, s: Structure):
    """Read-only inducing inputs ``(U_Y (M, d), U_X (M, order·d) or None)`` that agree with
    the setting ``inducing = M`` (None for the exact model, which has none)."""
    if M is None:
        if inducing is not None:
            raise InputError(
                "inducing inputs were given for an exact model; set inducing=M (their number) "
                "or leave them out"
            )
        return None
    if inducing is None or len(inducing) != 2:
        raise InputError(
            f"inducing={M}: a sparse model needs its inducing inputs (U_Y, U_X): U_Y (M, d) for "
            "the map and U_X (M, order·d) for the dynamics (None without dynamics)"
        )
    d = X[0].shape[1]
    shapes = {"U_Y": (M, d), "U_X": None if s.kernel is None else (M, s.order * d)}
    out = []
    for (name, shape), U in zip(shapes.items(), inducing):
        if shape is None:
            out.append(None)
            continue
        U = np.asarray(U, dtype=np.float64) if U is not None else None
        if U is None or U.shape != shape or not np.all(np.isfinite(U)):
            got = None if U is None else U.shape
            raise InputError(
                f"{name}: expected {shape[0]} finite inducing inputs of width "
                f"{shape[1]} (inducing={M}), got {got}"
            )
        out.append(frozen(U))
    return tuple(out)
