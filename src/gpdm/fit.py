"""Learning: from data and `Settings` to a `FittedState` (centring, initialisation, MAP by L-BFGS).

`learn` is the whole fit: it centres the data, initialises the latent points (whitened PCA;
missing frames on a cubic spline in time), runs the paper's two-stage learning for long gaps
(§3.4), and minimises the negative log posterior with `fit_map`.

The free variables are packed into one vector ``θ = [X (row-major), ln α, ln β, ln w]`` (the
fixed ones left out) and scipy's L-BFGS-B minimises the negative log posterior over it, with
value and gradient from one jitted JAX function. Positive parameters are optimised through
their logarithms; the objective itself is the density of Eq. 15 in the parameters, not in the
logarithms (no Jacobian term), exactly as in the reference implementation.

W can be learned in two ways (``w_update``):

- ``"gradient"`` (default): ``ln w`` joins θ and everything moves together. One L-BFGS run
  keeps its curvature memory from start to end, which reaches a given objective in fewer
  evaluations than restarting (see ``benchmarks/fit_walk.py``).
- ``"closed_form"``: as the reference implementation, alternate the exact minimiser of the
  objective over W given the rest, ``w_k = sqrt(N / (y_kᵀ K_Y⁻¹ y_k + 1/κ²))``, with
  ``w_every`` L-BFGS iterations over the other variables.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .errors import InputError
from .init import gaps, interpolate_in_time, pca_latents, random_latents, span_basis
from .linalg import CholeskyError, JitterWarning
from .objective import Structure, dynamics_data, neg_log_posterior_parts, w_closed_form
from .optimize import Evaluations, guarded, lbfgs
from .priors import unit_scale
from .progress import ProgressBar
from .settings import Settings
from .state import FitInfo, FittedState, constant_mask, frozen, model_structure
from .validate import as_sequences, check_choice, check_frames


@dataclass(frozen=True)
class Packing:
    """Which variables are free, and where they sit in θ.

    Attributes:
        n_frames, latent_dim, n_channels, n_alpha: sizes.
        free_alpha: α is learned (False: held at its given value).
        free_beta: which of (β1, β2, β3) are learned (β1 held: TPAMI's two-parameter k_Y).
        free_w: ``ln w`` is part of θ (``w_update="gradient"``).
        inducing: the shapes of a sparse model's inducing inputs ``(U_Y, U_X)`` (``U_X``
            ``(0, 0)`` without dynamics), learned with X; empty for the exact model.
        n_basis: the columns ``r`` of the linear back-constraint's basis (0: free latents).
            Then θ holds ``C (r, d)`` for the observed frames, ``X_obs = U C``, and the
            latent points of the ``n_missing`` unobserved frames, free.
    """

    n_frames: int
    latent_dim: int
    n_channels: int
    n_alpha: int
    free_alpha: bool
    free_beta: tuple[bool, bool, bool]
    free_w: bool
    inducing: tuple[tuple[int, int], ...] = ()
    n_basis: int = 0
    n_missing: int = 0

    def sizes(self) -> tuple[int, int, int, int, int]:
        rows = self.n_basis + self.n_missing if self.n_basis else self.n_frames
        return (
            rows * self.latent_dim,
            sum(m * w for m, w in self.inducing),
            self.n_alpha if self.free_alpha else 0,
            sum(self.free_beta),
            self.n_channels if self.free_w else 0,
        )

    def bounds(self, low: float, high: float) -> list[tuple[float | None, float | None]]:
        """L-BFGS-B bounds: ``[ln low, ln high]`` on the free ln α, ln β; X, U and ln w free."""
        nX, nU, na, nb, nw = self.sizes()
        box = (math.log(low), math.log(high))
        return [(None, None)] * (nX + nU) + [box] * (na + nb) + [(None, None)] * nw

    def pack(self, X, alpha, beta, w, inducing=None, basis=None, rows=None) -> np.ndarray:
        """``θ`` from full parameter values; with a ``basis`` (`Packing.n_basis`), the observed
        rows of X enter as their coordinates ``Uᵀ X_obs`` (their projection onto the span)."""
        if basis is None:
            parts = [np.ravel(X)]
        else:
            observed, missing = rows
            parts = [np.ravel(basis.T @ X[observed]), np.ravel(X[missing])]
        parts += [np.ravel(u) for u in inducing or () if u is not None]
        if self.free_alpha:
            parts.append(np.log(alpha))
        parts.append(np.log(np.asarray(beta)[list(self.free_beta)]))
        if self.free_w:
            parts.append(np.log(np.abs(w)))
        return np.concatenate(parts)

    def unpack(self, theta, alpha, beta, w, basis=None, rows=None):
        """Full ``(X, α, β, w, inducing)`` from θ; the given ``alpha, beta, w`` fill the fixed
        slots; ``inducing`` is None for the exact model. ``basis (N_obs, r)`` and ``rows``
        (`latent_rows`) as given to `pack`."""
        nX, _, na, nb, nw = self.sizes()
        if basis is None:
            X = theta[:nX].reshape(self.n_frames, self.latent_dim)
        else:
            d, observed, missing = self.latent_dim, *rows
            X_obs = basis @ theta[: self.n_basis * d].reshape(self.n_basis, d)
            X = jnp.zeros((self.n_frames, d), X_obs.dtype).at[observed].set(X_obs)
            X = X.at[missing].set(theta[self.n_basis * d : nX].reshape(len(missing), d))
        i = nX
        inducing = None
        if self.inducing:
            inducing = []
            for m, width in self.inducing:
                inducing.append(theta[i : i + m * width].reshape(m, width) if m else None)
                i += m * width
            inducing = tuple(inducing)
        if self.free_alpha:
            alpha = jnp.exp(theta[i : i + na])
            i += na
        log_b = theta[i : i + nb]
        i += nb
        if nb:
            beta = beta.at[np.flatnonzero(self.free_beta)].set(jnp.exp(log_b))
        if self.free_w:
            w = jnp.exp(theta[i : i + nw])
        return X, alpha, beta, w, inducing


def latent_rows(s: Structure) -> tuple[np.ndarray, np.ndarray]:
    """The indices of the frames in the map term (observed) and of the others (missing)."""
    observed = s.observed_index()
    return observed, np.setdiff1d(np.arange(s.n_frames), observed)


def _packed(theta, alpha, beta, w, Y, basis, s: Structure, p: Packing):
    rows = None if basis is None else latent_rows(s)
    X, alpha, beta, w, inducing = p.unpack(theta, alpha, beta, w, basis, rows)
    parts = neg_log_posterior_parts(X, alpha, beta, w, Y, s, inducing)
    return parts["total"], parts["jitter"]


_value_and_grad = jax.jit(jax.value_and_grad(_packed, has_aux=True), static_argnums=(6, 7))


@dataclass
class FitResult:
    """What :func:`fit_map` returns; all arrays are NumPy float64."""

    X: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    w: np.ndarray
    value: float
    history: list[float] = field(default_factory=list)
    n_iter: int = 0
    n_eval: int = 0
    converged: bool = False
    message: str = ""
    max_jitter: float = 0.0
    inducing: tuple[np.ndarray, np.ndarray | None] | None = None


def fit_map(
    Y: np.ndarray,
    X0: np.ndarray,
    alpha0: np.ndarray,
    beta0: np.ndarray,
    w0: np.ndarray,
    s: Structure,
    *,
    free_alpha: bool = True,
    free_beta: tuple[bool, bool, bool] = (False, True, True),
    w_update: str = "gradient",
    w_every: int = 10,
    max_iter: int = 1000,
    ftol: float = 1e-10,
    gtol: float = 1e-6,
    hyper_bounds: tuple[float, float] = (1e-6, 1e6),
    callback: Callable[[int, float], object] | None = None,
    inducing0: tuple[np.ndarray, np.ndarray | None] | None = None,
    basis: np.ndarray | None = None,
) -> FitResult:
    """Minimise the negative log posterior from ``(X0, α0, β0, w0)``.

    Args:
        Y: centred observed poses ``(N_obs, D)`` (rows in ``s.observed`` order).
        X0: initial latent points of all sequences ``(N, d)``.
        alpha0, beta0, w0: initial (or fixed) hyperparameters, paper order.
        s: the objective's structure.
        free_alpha, free_beta: which hyperparameters are learned (default: all α, β2, β3).
        w_update: ``"gradient"``, ``"closed_form"`` (module docstring) or ``"fixed"``.
        w_every: L-BFGS iterations between closed-form W steps.
        max_iter: the most L-BFGS iterations in all.
        ftol, gtol: L-BFGS-B's stopping tolerances (relative decrease of L; largest
            projected gradient entry).
        hyper_bounds: the box each learned α and β stays in (the reference implementation
            clamps its hyperparameters to the same ``[1e-6, 1e6]``). MAP learning of a GPDM
            often has no finite optimum: the noise precisions grow without end as the latent
            points make the dynamics ever more predictable; the box keeps the kernel matrices
            well conditioned.
        callback: called as ``callback(iteration, value)`` after every iteration; returning
            True stops the fit.
        inducing0: a sparse model's initial inducing inputs ``(U_Y, U_X or None)``, learned
            with X (`gpdm.sparse`); None for the exact model.
        basis: the linear back-constraint's orthonormal basis ``U (N_obs, r)`` of the span of
            the observed poses (`gpdm.init.span_basis`; rows in ``s.observed`` order): the
            observed frames' latent points are ``X_obs = U C`` (linear functions of their
            poses), the missing frames' are free; ``X0`` is projected onto the span. None:
            every latent point free.

    Returns:
        A :class:`FitResult`.
    """
    check_choice(w_update, ("gradient", "closed_form", "fixed"), "w_update")
    N, d = X0.shape
    shapes = () if inducing0 is None else tuple((0, 0) if u is None else u.shape for u in inducing0)
    rows = None if basis is None else latent_rows(s)
    p = Packing(
        N,
        d,
        Y.shape[1],
        len(alpha0),
        free_alpha,
        tuple(free_beta),
        w_update == "gradient",
        shapes,
        n_basis=0 if basis is None else basis.shape[1],
        n_missing=0 if basis is None else len(rows[1]),
    )
    basis_j = None if basis is None else jnp.asarray(basis)
    consts = [jnp.asarray(alpha0), jnp.asarray(beta0), jnp.asarray(w0)]
    Yj = jnp.asarray(Y)
    seen = Evaluations()
    history: list[float] = []
    stopped = False

    def value_and_grad(theta):
        return _value_and_grad(theta, *consts, Yj, basis_j, s, p)

    def on_iteration(intermediate_result):
        nonlocal stopped
        history.append(float(intermediate_result.fun))
        if callback is not None and callback(len(history), history[-1]):
            stopped = True
            raise StopIteration

    theta = p.pack(X0, alpha0, beta0, w0, inducing0, basis, rows)
    fun = guarded(value_and_grad, theta.shape, seen)
    bounds = p.bounds(*hyper_bounds)  # L-BFGS-B clips the start into the box
    if not math.isfinite(float(value_and_grad(jnp.asarray(theta))[0][0])):
        raise CholeskyError(
            "the objective is not finite at the initial point (the kernel matrices cannot be "
            "factorised there); check the initial latents and hyperparameters"
        )
    X_obs_index = s.observed_index()
    alternate = w_update == "closed_form"
    while len(history) < max_iter and not stopped:
        if alternate:
            X, _, beta, _, _ = p.unpack(jnp.asarray(theta), *consts, basis_j, rows)
            if s.priors is not None:
                X = unit_scale(X, seen=X_obs_index)[0]
            w_map = w_closed_form(X[None], beta, Yj, s)
            consts[2] = s.with_map_w(consts[2], w_map)
        budget = max_iter - len(history)
        if alternate:
            budget = min(budget, w_every)
        res = lbfgs(
            fun, theta, max_iter=budget, ftol=ftol, gtol=gtol, bounds=bounds, callback=on_iteration
        )
        theta = res.x
        message = str(res.message)
        converged = bool(res.success)
        if not alternate or res.nit == 0 or (converged and res.nit <= 1):
            break
    X, alpha, beta, w, inducing = p.unpack(theta, *consts, basis_j, rows)
    if s.priors is not None:  # the well-posed objective saw the latents at unit scale
        X, *scaled = unit_scale(X, *(inducing or ()), seen=s.observed_index())
        inducing = None if inducing is None else tuple(scaled)
    X, alpha, beta, w = (np.asarray(a, dtype=np.float64) for a in (X, alpha, beta, w))
    if inducing is not None:
        inducing = tuple(None if u is None else np.asarray(u, dtype=np.float64) for u in inducing)
    if stopped:
        message, converged = "stopped by the callback", False
    elif not converged and len(history) >= max_iter:
        message = f"reached max_iter = {max_iter} before the tolerances were met"
    return FitResult(
        X=X,
        alpha=alpha,
        beta=beta,
        w=w,
        value=float(res.fun),  # L-BFGS-B's value at res.x: no extra evaluation
        history=history,
        n_iter=len(history),
        n_eval=seen.count,
        converged=converged,
        message=message,
        max_jitter=seen.max_jitter,
        inducing=inducing,
    )


#: gaps longer than this many frames get two-stage learning by default (paper §3.4)
TWO_STAGE_GAP = 15


def learn(
    settings: Settings,
    Ys: list[np.ndarray],
    masks: list[np.ndarray] | None,
    *,
    X_init: Sequence[np.ndarray] | None = None,
    progress: bool = False,
    callback: Callable[[int, float], object] | None = None,
) -> FittedState:
    """Fit a GPDM with ``settings`` to sequences ``Ys`` (data units) and their ``masks``.

    The data are centred on the mean of the observed frames; the latent points start at
    ``X_init`` or by ``settings.init`` (whitened PCA of the observed frames, missing frames on
    a cubic spline in time through them; or seeded standard normal). Long gaps (more than
    `TWO_STAGE_GAP` frames, or always with ``two_stage_gaps=True``) get the paper's two-stage
    learning: first learn from every second frame (sparser data make the density over the
    latent space fall off more smoothly), then restart on all frames from those latents
    (interpolated in time) with α, β and W held. ``callback(iteration, value)`` after each
    L-BFGS iteration (of each stage); returning True stops.
    """
    D = Ys[0].shape[1]
    resolved = settings.resolve(D)
    d = settings.latent_dim
    check_frames(Ys, settings.order if settings.dynamics is not None else 0, "Y")
    lengths = [a.shape[0] for a in Ys]
    observed = np.ones(sum(lengths), bool) if masks is None else ~np.concatenate(masks)
    if observed.sum() <= d:
        raise InputError(
            f"{'Y' if masks is None else 'missing'}: only {int(observed.sum())} frames are "
            f"observed; a {d}-D latent space needs at least {d + 1}"
        )
    mean = np.concatenate(Ys)[observed].mean(axis=0)
    Yc = centre(Ys, masks, mean)
    s = model_structure(settings, Yc, masks, settings.w_prior_variance)
    Y_all = np.concatenate(Yc)
    Y_map = s.in_map(Y_all[observed])  # the observed poses, of the channels in the map term
    constant = constant_mask(Y_map)
    if s.w_prior_variance is None and constant.any():
        bad = np.flatnonzero(constant).tolist()
        raise InputError(
            f"Y: channels {bad} are constant; without a prior on w (w_prior_variance=None) "
            "their scale w_k grows without bound. Drop them, set w_prior_variance or "
            "constant_channels='omit'"
        )
    X0 = initial_latents(settings, Y_all, lengths, masks, X_init)
    check_inducing(settings.inducing, s)
    scale = data_scale(Y_map) if resolved.standardize else 1.0
    Y_fit = Y_all[s.observed_index()] / scale  # the observed poses the optimiser sees
    alpha0, beta0, w0 = resolved.alpha0, resolved.beta0, np.ones(D)
    free_alpha, free_beta, w_update = resolved.free_alpha, resolved.free_beta, settings.w_update
    longest = max((b - a for m in masks or [] for a, b in gaps(m)), default=0)
    if settings.two_stage_gaps is True or (
        settings.two_stage_gaps == "auto" and longest > TWO_STAGE_GAP
    ):
        first = _first_stage(settings, Ys, masks, X_init, progress, callback)
        if first is not None:
            X0 = _upsample_latents(first.X, lengths)
            alpha0, beta0, w0 = first.alpha, first.beta, first.w * scale
            free_alpha, free_beta, w_update = False, (False, False, False), "fixed"
    # the optimisers work on Y / scale; what they report is shifted back to the data's units
    shift = units_shift(len(s.observed_index()), Y_map.shape[1], scale, s.w_prior_variance)
    em = None
    if resolved.method == "two_stage" and free_alpha:
        from .two_stage import estimate_hyperparameters  # blackjax: loaded on first use

        n_outer = settings.two_stage_iterations
        em_bar = ProgressBar(n_outer, "gpdm fit, EM", quantity="F") if progress else None
        try:
            em = estimate_hyperparameters(
                Y_fit,
                X0,
                alpha0,
                beta0,
                w0,
                s,
                free_alpha=True,
                free_beta=free_beta,
                hyper_bounds=settings.hyper_bounds,
                n_samples=settings.two_stage_samples,
                n_outer=n_outer,
                seed=settings.seed,
                callback=None if em_bar is None else _em_reporting(shift, em_bar),
            )
        finally:
            if em_bar is not None:
                em_bar.close()
        X0, alpha0, beta0, w0 = em.X_mode, em.alpha, em.beta, em.w
        free_alpha, free_beta, w_update = False, (False, False, False), "fixed"

    inducing0 = None if settings.inducing is None else initial_inducing(X0, s, settings.inducing)
    bar = ProgressBar(resolved.max_iter, "gpdm fit") if progress else None
    try:
        result = fit_map(
            Y_fit,
            X0,
            alpha0,
            beta0,
            w0,
            s,
            free_alpha=free_alpha,
            free_beta=free_beta,
            w_update=w_update,
            w_every=settings.w_every,
            max_iter=resolved.max_iter,
            ftol=resolved.ftol,
            gtol=settings.gtol,
            hyper_bounds=settings.hyper_bounds,
            callback=_reporting(shift, bar, callback),
            inducing0=inducing0,
            basis=span_basis(Y_fit) if resolved.back_constraint == "linear" else None,
        )
    finally:
        if bar is not None:
            bar.close()
    if result.max_jitter > 0:
        warnings.warn(
            f"a kernel matrix needed a diagonal jitter of up to {result.max_jitter:.3g} "
            "during fitting; the model is badly conditioned (try a larger noise, i.e. "
            "smaller beta_init[2], or fewer latent dimensions)",
            JitterWarning,
            stacklevel=4,
        )
    converged, message = result.converged, result.message
    if em is not None:  # the hyperparameters' stage decides too
        converged = converged and em.converged
        message = f"EM stage: {em.message} ({em.n_outer} iterations); X stage: {message}"
    info = FitInfo(
        value=result.value + shift,
        history=frozen(np.asarray(result.history) + shift),
        n_iter=result.n_iter,
        n_eval=result.n_eval,
        converged=converged,
        message=message,
    )
    Xs = np.split(result.X, np.cumsum(lengths)[:-1])
    w = result.w / scale
    return FittedState.build(
        settings, Yc, Xs, result.alpha, result.beta, w, mean, masks, info, scale, result.inducing
    )


def check_inducing(M: int | None, s: Structure) -> None:
    """A sparse model's ``M`` inducing inputs must not outnumber its GPs' training inputs."""
    if M is None:
        return
    counts = {"observed frames": len(s.observed_index())}
    if s.kernel is not None:
        counts["dynamics pairs"] = len(s.dynamics_index()[1])
    for what, n in counts.items():
        if M > n:
            raise InputError(
                f"inducing={M}: expected at most as many inducing points as the data's {n} "
                f"{what}; use fewer, or inducing=None for the exact model (cheaper at this size)"
            )


def initial_inducing(X: np.ndarray, s: Structure, M: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The starting inducing inputs of a sparse model: ``M`` of the map's inputs (the observed
    frames' latent points ``X (N, d)``) and ``M`` of the dynamics inputs, evenly spaced along
    the concatenated sequences, so that they follow the trajectories."""

    def spaced(rows: np.ndarray) -> np.ndarray:
        return rows[np.linspace(0, len(rows) - 1, M).round().astype(int)].copy()

    U_Y = spaced(X[s.observed_index()])
    if s.kernel is None:
        return U_Y, None
    return U_Y, spaced(np.asarray(dynamics_data(jnp.asarray(X), s)[0]))


def data_scale(Y_obs: np.ndarray) -> float:
    """σ = sqrt(mean channel variance) of centred observed poses ``Y_obs (N, D)`` (the
    channels that enter the map term).

    Learning on ``Y / σ`` makes a fit independent of the data's units: every quantity the
    optimiser sees (``Y W``, the kernels, the start ``w = 1``, the W prior) is then the same
    for ``Y`` and ``s·Y``, and the learned ``w`` of ``Y`` is ``w_σ / σ``.
    """
    scale = float(np.sqrt(np.mean(np.var(Y_obs, axis=0))))
    if not scale > 0:
        raise InputError("Y: every channel is constant; there is nothing to learn")
    return scale


def units_shift(n_obs: int, D: int, scale: float, kappa2: float | None) -> float:
    """``L(data) - L(data / scale)`` at corresponding parameters (``w = w_σ / scale``), for
    ``n_obs`` observed frames and ``D`` channels in the map term.

    The map term's ``-N Σ ln w_k`` grows by ``N D ln σ``; the W prior's normalising constant,
    with κ² in units of σ⁻², falls by ``D ln σ``; every other term is unchanged.
    """
    return (n_obs - (0 if kappa2 is None else 1)) * D * math.log(scale)


def centre(Ys: list[np.ndarray], masks, mean: np.ndarray) -> list[np.ndarray]:
    """``Y - mean`` per sequence, with missing frames set to 0 (their values are never used)."""
    Yc = [a - mean for a in Ys]
    return Yc if masks is None else [np.where(m[:, None], 0.0, a) for a, m in zip(Yc, masks)]


def initial_latents(settings: Settings, Y_all, lengths, masks, X_init) -> np.ndarray:
    """The starting latent points ``(N, d)`` of all sequences (see `learn`)."""
    d = settings.latent_dim
    if X_init is not None:
        Xs = as_sequences(X_init, "X_init")
        got = [a.shape for a in Xs]
        want = [(n, d) for n in lengths]
        if got != want:
            raise InputError(f"X_init: expected latent arrays of shapes {want}, got {got}")
        return np.concatenate(Xs)
    if settings.init == "random":
        return random_latents(len(Y_all), d, settings.seed)
    if masks is None:
        return pca_latents(Y_all, d)
    observed = ~np.concatenate(masks)
    X = np.zeros((len(Y_all), d))
    X[observed] = pca_latents(Y_all[observed], d)
    parts = np.split(X, np.cumsum(lengths)[:-1])
    return np.concatenate([interpolate_in_time(x, m) for x, m in zip(parts, masks)])


def _first_stage(settings, Ys, masks, X_init, progress, callback) -> FittedState | None:
    """The first stage of two-stage learning: the model fitted on every second frame.

    None when the subsampled sequences are too short for the model.
    """
    sub = [a[::2] for a in Ys]
    sub_masks = None if masks is None else [m[::2] for m in masks]
    n_obs = sum(len(a) for a in sub) - sum(int(m.sum()) for m in sub_masks or [])
    if min(len(a) for a in sub) < settings.order + 1 or n_obs <= settings.latent_dim:
        return None
    sub_init = None if X_init is None else [np.asarray(x)[::2] for x in X_init]
    pairs = sum(len(a) - settings.order for a in sub)
    M = settings.inducing
    sparse_first = M is not None and M <= min(n_obs, pairs if settings.dynamics else n_obs)
    exact = {} if sparse_first else {"inducing": None, "sparse_method": None}
    return learn(
        settings.replace(two_stage_gaps=False, **exact),
        sub,
        sub_masks,
        X_init=sub_init,
        progress=progress,
        callback=callback,
    )


def _upsample_latents(X_sub: Sequence[np.ndarray], lengths: list[int]) -> np.ndarray:
    """Latents of every frame from latents of every second frame, by cubic spline in time."""
    out = []
    for x, n in zip(X_sub, lengths):
        X = np.zeros((n, x.shape[1]))
        X[::2] = x
        odd = np.arange(n) % 2 == 1
        out.append(interpolate_in_time(X, odd))
    return np.concatenate(out)


def _em_reporting(shift: float, bar: ProgressBar):
    """The two-stage EM's callback for ``bar``: after each outer iteration, the M-step's ``F``
    on that iteration's samples (`gpdm.two_stage`) in the data's units (plus ``shift``)."""
    report = _reporting(shift, bar, None)
    return lambda i, result: report(i, result.history[-1]["objective"])


def _reporting(shift: float, bar: ProgressBar | None, callback):
    """The fit callback: each value in the data's units (plus ``shift``) to ``bar`` and then to
    ``callback`` (either may be None); what ``callback`` returns stops the fit."""
    if bar is None and callback is None:
        return None

    def report(iteration: int, value: float):
        value += shift
        if bar is not None:
            bar(iteration, value)
        return callback(iteration, value) if callback is not None else None

    return report
