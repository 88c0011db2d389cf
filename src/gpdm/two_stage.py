"""Two-stage MAP, first stage: the hyperparameters Θ = {α, β, W} by Monte Carlo EM (TPAMI §4.4).

TPAMI's two-stage MAP (Algorithm 2) learns Θ by maximising ``p(Y | Θ) p(Θ)`` with the latent
points integrated out, ``p(Y | Θ) = ∫ p(Y, X | Θ) dX``, and only then ``X`` by MAP with Θ held
(the second stage, done by the ordinary MAP fit). The integral is handled by Monte Carlo EM;
each outer iteration ``i`` of :func:`estimate_hyperparameters` is

- **E-step**: ``R`` fair samples ``X^(r) ~ p(X | Y, Θ_i) ∝ exp(-L(X, Θ_i))`` by Hamiltonian Monte
  Carlo (blackjax's HMC kernel, identity mass matrix, ``n_leapfrog`` leapfrog steps per
  trajectory). The chain starts at a mode of ``p(X | Y, Θ_i)``, found by `MODE_ITERATIONS`
  L-BFGS iterations from the previous outer iteration's mode (``X0`` at first); ``n_burnin``
  transitions are discarded. The step size ``ε`` is the previous E-step's; the first E-step
  has none, and adapts one during its burn-in by dual averaging (blackjax) towards an
  acceptance of `TARGET_ACCEPT`. Then, as the paper, the first `TUNE_BLOCK` samples are
  drawn with ``ε`` held and kept only if their mean acceptance probability lies in
  `ACCEPT_RANGE`; otherwise ``ε`` is rescaled and the block drawn again (a rejected block is
  more burn-in; one sure to be rejected is cut short, `_tuning_block`). The remaining samples
  follow with the same ``ε``, which the next outer iteration keeps. (Adapting in every burn-in
  was tried: on the three walkers of ``benchmarks/two_stage.py`` dual averaging over the 10
  burn-in transitions from the mode gave an ``ε`` whose first block was rejected in 6 of 10
  outer iterations, each rejection costing 25 trajectories; keeping the last ``ε`` was rejected
  in 2 of the 9 later ones, right after Θ's largest moves. On the four walkers of ``--stand-in``
  the kept ``ε`` needs a second block in 6 of 10 E-steps, 16 blocks in all. A check of the kept
  ``ε`` on the burn-in's acceptance, with no rescaling growing it more than ×1.25, was tried and
  dropped: 18 blocks, the E-steps 712 s against 666 s side by side, as blocks accepting
  0.95-0.97 took the place of the collapsed ones.)
- **M-step**: minimise the samples' average of the complete negative log posterior

      F(Θ) = -(1/R) Σ_r ln p(Y, X^(r), Θ) = (1/R) Σ_r L(X^(r), α, β, W)

  (`gpdm.objective.neg_log_posterior_parts`: hyperpriors, W prior and balance factor
  included; the HMC energy is the same ``L``, and with ``s.channels`` the map term counts
  only the channels that move, `gpdm.state.moving_channels`). ``F`` separates into a map
  block (β, W) and a dynamics block (α). W has a closed form for any β, ``w_k² = N / (y_kᵀ K̄⁻¹
  y_k + 1/κ²)`` with ``K̄⁻¹ = (1/R) Σ_r K_Y(X^(r))⁻¹``, so the map block is minimised over
  ``ln β`` alone with W at that closed form (W profiled out; the gradient is ``∂F/∂β`` at it,
  by the envelope theorem), and the dynamics block over ``ln α``: two L-BFGS-B searches in
  the box ``hyper_bounds``, each of at most ``n_m_iter`` iterations (see :func:`m_step`).
  TPAMI alternate J = 10 closed-form W steps with K = 10 L-BFGS iterations on α and β; that
  budget is ``n_m_iter = J·K``. Their alternation does not reach the M-step's minimum in it:
  on one E-step's samples of the four walkers of ``benchmarks/two_stage.py --stand-in`` it
  ended at ``F = -3122.63`` after 108 evaluations, the profiled search at -3136.57 after 27
  (docs/model.md). (Profiled, ``F`` falls without end towards a noise-free map when
  constant channels are counted: their data term is zero and their share of ``D/2 ln|K_Y|``
  rewards a smaller ``K_Y``; so this learning leaves them out by default.)

The outer loop stops after ``n_outer`` iterations, or earlier when no ``ln α_j``, ``ln β_j`` or
``w_k`` moved by more than `TOLERANCE` in one iteration (the authors' rule). TPAMI's settings
are the defaults: ``R = 50``, 10 outer iterations, an M-step budget of 10 × 10 L-BFGS
iterations, 10 burn-in transitions of 100 leapfrog steps.

Interrupting (Ctrl-C, i.e. ``KeyboardInterrupt``, also when raised by the callback) or a
callback returning True ends the run cleanly: the result holds the Θ of the last *completed*
outer iteration, never a half-updated one, and its message says what happened.

:func:`estimate_hyperparameters`, :func:`e_step` and :func:`m_step` run under
`gpdm.runtime.compute` (float64, one BLAS thread); the jitted pieces they use
(:func:`mean_objective`, the block objectives,
`gpdm.objective.w_closed_form`) expect float64 inputs,
i.e. a caller inside ``compute`` or with JAX's 64-bit mode on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import blackjax
import jax
import jax.numpy as jnp
import numpy as np

from .linalg import CholeskyError
from .objective import Structure, neg_log_posterior_parts, w_closed_form
from .optimize import Evaluations, guarded, lbfgs
from .runtime import compute

#: L-BFGS iterations of the search for the mode of p(X | Y, Θ) that starts each chain
MODE_ITERATIONS = 50
#: samples drawn with the step size held whose acceptance decides whether ε is kept (TPAMI)
TUNE_BLOCK = 25
#: the mean acceptance probability of a kept tuning block lies in this range (TPAMI)
ACCEPT_RANGE = (0.6, 0.95)
#: the acceptance the burn-in adaptation and the rescaling of a rejected block aim at
TARGET_ACCEPT = 0.8
#: the most tuning blocks drawn in one E-step; the last one is kept whatever its acceptance
MAX_TUNE_BLOCKS = 5
#: the first E-step's guess of the step size, adapted in its burn-in (PCA latents have unit spread)
INITIAL_STEP_SIZE = 0.01
#: the outer loop stops when no ln α, ln β or w moves by more than this (the authors' rule)
TOLERANCE = 1e-4
#: L-BFGS-B's tolerances (relative decrease of the objective; largest projected gradient). A
#: relative 1e-8 of F is a few 1e-5 on the walkers, far below F's Monte Carlo spread (O(10)
#: from one E-step's samples to the next), so tighter searches would buy nothing
FTOL, GTOL = 1e-8, 1e-6


@dataclass(frozen=True)
class TwoStageResult:
    """What :func:`estimate_hyperparameters` returns; arrays are NumPy float64.

    Attributes:
        alpha, beta, w: Θ after the last completed outer iteration (the start values if none).
        history: one dict per completed outer iteration (see :func:`estimate_hyperparameters`).
        n_outer: completed outer iterations.
        converged: the outer loop stopped because Θ moved less than `TOLERANCE`.
        message: why the loop ended.
        seconds: wall-clock time of the whole run.
        X_mode: ``(N, d)`` the mode of ``p(X | Y, Θ)`` the last completed E-step started its
            chain from (``X0`` if none): a start for the second stage.
    """

    alpha: np.ndarray
    beta: np.ndarray
    w: np.ndarray
    history: list[dict] = field(default_factory=list)
    n_outer: int = 0
    converged: bool = False
    message: str = ""
    seconds: float = 0.0
    X_mode: np.ndarray | None = None


def objective(X, alpha, beta, w, Y_obs, s: Structure):
    """``L(X, α, β, W) = -ln p(Y, X, Θ)``, the full objective; the HMC energy over ``X (N, d)``."""
    return neg_log_posterior_parts(X, alpha, beta, w, Y_obs, s)["total"]


def _sample_mean(term, X_samples, alpha, beta, w, Y_obs, s: Structure):
    """``(1/R) Σ_r term(parts of L at X^(r))`` over ``X_samples (R, N, d)``, batched by vmap."""
    parts = jax.vmap(lambda X: neg_log_posterior_parts(X, alpha, beta, w, Y_obs, s))(X_samples)
    return jnp.mean(term(parts))


@partial(jax.jit, static_argnums=5)
def mean_objective(X_samples, alpha, beta, w, Y_obs, s: Structure):
    """The M-step's ``F(Θ) = (1/R) Σ_r L(X^(r), α, β, W)`` for samples ``X_samples (R, N, d)``."""
    return _sample_mean(lambda parts: parts["total"], X_samples, alpha, beta, w, Y_obs, s)


def map_block(ln_beta, X_samples, alpha, beta, w, Y_obs, s: Structure, free_beta):
    """The terms of ``F`` that hold β and W: ``(1/R) Σ_r (L_Y + L_W) + Σ ln β + Σ ln α``.

    ``ln_beta`` are the free ``ln β_j`` (``free_beta`` marks them); ``F`` minus this does not
    depend on β or W. Only the map kernel is factorised.
    """
    beta = beta.at[np.flatnonzero(free_beta)].set(jnp.exp(ln_beta))
    return _sample_mean(
        lambda parts: parts["map"] + parts["w_prior"] + parts["hyper_prior"],
        X_samples,
        alpha,
        beta,
        w,
        Y_obs,
        s,
    )


def dynamics_block(ln_alpha, X_samples, beta, w, Y_obs, s: Structure):
    """The terms of ``F`` that hold α: ``(b/R) Σ_r L_X(X^(r), α) + Σ ln α + Σ ln β``.

    ``F`` minus this does not depend on α. Only the dynamics kernel is factorised.
    """
    return _sample_mean(
        lambda parts: s.balance * parts["dynamics"] + parts["hyper_prior"],
        X_samples,
        jnp.exp(ln_alpha),
        beta,
        w,
        Y_obs,
        s,
    )


def profiled_map_block(ln_beta, X_samples, alpha, beta, w, Y_obs, s: Structure, free_beta):
    """``G(β) = min_W`` :func:`map_block`: the map block with W at its closed form for these β.

    Its gradient is ``∂F/∂β`` at ``W*(β)`` (``∂F/∂W = 0`` there: the envelope theorem), so
    ``W*`` enters as a constant. ``w`` gives the scales of the channels outside the map term.
    """
    full = beta.at[np.flatnonzero(free_beta)].set(jnp.exp(ln_beta))
    w_star = s.with_map_w(w, w_closed_form(X_samples, full, Y_obs, s))
    w_star = jax.lax.stop_gradient(w_star)
    return map_block(ln_beta, X_samples, alpha, beta, w_star, Y_obs, s, free_beta)


_map_block_vg = jax.jit(jax.value_and_grad(profiled_map_block), static_argnums=(6, 7))
_dynamics_block_vg = jax.jit(jax.value_and_grad(dynamics_block), static_argnums=5)


def _latent_objective(x, alpha, beta, w, Y_obs, s: Structure):
    return objective(x.reshape(s.n_frames, -1), alpha, beta, w, Y_obs, s)


_latent_vg = jax.jit(jax.value_and_grad(_latent_objective), static_argnums=5)


def _lbfgs(value_and_grad, x0: np.ndarray, maxiter: int, bounds=None):
    """`gpdm.optimize.lbfgs` on ``value_and_grad(x) → (value, gradient)``, ``maxiter`` steps.

    ``bounds = (low, high)`` confines every coordinate to ``[ln low, ln high]`` (the start is
    clipped into it); None leaves them free. A non-finite value or gradient (a kernel matrix
    that cannot be factorised) is reported as ``+inf``, so that the line search backs off; if
    no finite value is found the result stays at the (clipped) start.
    """

    def with_jitter(x):  # the calling convention of `gpdm.optimize.guarded`
        value, grad = value_and_grad(x)
        return (value, 0.0), grad

    fun = guarded(with_jitter, x0.shape, Evaluations())
    box = None
    if bounds is not None:
        box = [(math.log(bounds[0]), math.log(bounds[1]))] * x0.size
        x0 = np.clip(x0, *box[0]) if x0.size else x0
    res = lbfgs(fun, x0, max_iter=maxiter, ftol=FTOL, gtol=GTOL, bounds=box)
    if not math.isfinite(res.fun):
        res.x = x0
    return res


@partial(jax.jit, static_argnums=(8, 9, 10))
def _hmc_chain(state, key, step_size, adapt, alpha, beta, w, Y_obs, s, n_steps, n_leapfrog):
    """``n_steps`` HMC transitions on ``p(X | Y, Θ) ∝ exp(-L)`` from ``state`` (a ``lax.scan``).

    With ``adapt`` True the step size adapts after each transition by blackjax's dual
    averaging (Hoffman & Gelman 2014, §3.2.1) of ``ln ε`` from the guess ``step_size``
    towards an acceptance probability of `TARGET_ACCEPT`; the returned ``ε`` is its average
    iterate. Such a chain does not keep the target invariant: burn-in only. With ``adapt``
    False ``ε = step_size`` throughout.

    Returns ``(state, ε, positions (n_steps, N, d), acceptance probabilities (n_steps,),
    divergences (n_steps,))``.
    """

    def density(X):
        return -objective(X, alpha, beta, w, Y_obs, s)

    inverse_mass = jnp.ones(state.position.size)
    da_init, da_update, da_final = blackjax.adaptation.step_size.dual_averaging_adaptation(
        TARGET_ACCEPT
    )

    def step(carry, key):
        state, da = carry
        eps = jnp.where(adapt, jnp.exp(da.log_step_size), step_size)
        state, info = blackjax.hmc(density, eps, inverse_mass, n_leapfrog).step(key, state)
        da = jax.tree.map(partial(jnp.where, adapt), da_update(da, info.acceptance_rate), da)
        return (state, da), (state.position, info.acceptance_rate, info.is_divergent)

    keys = jax.random.split(key, n_steps)
    (state, da), out = jax.lax.scan(step, (state, da_init(step_size)), keys)
    return state, jnp.where(adapt, da_final(da), step_size), *out


def _tuning_block(chain, state, key, eps, n: int, low: float | None):
    """The ``n`` transitions of one tuning block, one at a time, or fewer once the block is
    sure to be rejected: when even ``n`` acceptances from here on would leave its mean
    acceptance probability below ``low`` (None: never stop early). A block whose step size
    has passed the leapfrog's stability limit accepts almost nothing, and is known to fail
    after ``(1 - low) n + 1`` transitions (11 of 25) instead of ``n``.

    Returns ``(state, positions (k, N, d), acceptance probabilities (k,), divergences (k,))``
    for the ``k <= n`` transitions drawn.
    """
    drawn = []  # (positions, acceptance, divergence) of each transition
    accepted = 0.0
    for j in range(n):
        state, _, *transition = chain(state, jax.random.fold_in(key, j), eps, 1)
        drawn.append(transition)
        accepted += float(transition[1][0])
        if low is not None and accepted + (n - j - 1) < low * n:
            break
    return state, *(jnp.concatenate(a) for a in zip(*drawn))


@dataclass(frozen=True)
class EStep:
    """One E-step's draws and diagnostics.

    Attributes:
        X_samples: ``(R, N, d)`` the kept samples.
        X_mode: ``(N, d)`` the mode the chain started from.
        acceptance: mean acceptance probability over the kept samples.
        step_size: the leapfrog step size of the kept samples.
        tune_rates: mean acceptance probability of each tuning block drawn (the last kept).
        n_divergent: divergent transitions among the kept samples.
    """

    X_samples: np.ndarray
    X_mode: np.ndarray
    acceptance: float
    step_size: float
    tune_rates: tuple[float, ...]
    n_divergent: int


@compute
def e_step(
    X_start, alpha, beta, w, Y_obs, s: Structure, *, n_samples, n_burnin, n_leapfrog, step_size, key
) -> EStep:
    """``R = n_samples`` fair samples of ``p(X | Y, Θ)`` by HMC started at a mode (module doc).

    Args:
        X_start: ``(N, d)`` where the search for the mode starts.
        alpha, beta, w: Θ, held.
        Y_obs: centred observed poses ``(N_obs, D)``.
        s: the objective's structure.
        n_samples, n_burnin, n_leapfrog: R, discarded transitions, leapfrog steps each.
        step_size: the leapfrog step size, or None for none tuned yet (the first E-step):
            then the burn-in adapts it by dual averaging from `INITIAL_STEP_SIZE`.
        key: a JAX random key.
    """
    theta = (jnp.asarray(alpha), jnp.asarray(beta), jnp.asarray(w), jnp.asarray(Y_obs))
    x0 = np.ravel(X_start)
    res = _lbfgs(lambda x: _latent_vg(x, *theta, s), x0, MODE_ITERATIONS)
    if not math.isfinite(res.fun):
        raise CholeskyError(
            "the objective is not finite at the latent points the E-step starts from (the "
            "kernel matrices cannot be factorised there); check X0 and the hyperparameters"
        )
    X_mode = res.x.reshape(X_start.shape)
    state = blackjax.mcmc.hmc.HMCState(
        jnp.asarray(X_mode), -jnp.asarray(res.fun), -jnp.asarray(res.jac).reshape(X_mode.shape)
    )
    k_burn, k_tune, k_rest = jax.random.split(key, 3)

    def chain(state, key, eps, n, adapt=False):
        return _hmc_chain(state, key, eps, adapt, *theta, s, n, n_leapfrog)

    eps = jnp.asarray(INITIAL_STEP_SIZE if step_size is None else step_size, dtype=jnp.float64)
    if n_burnin:
        state, eps, *_ = chain(state, k_burn, eps, n_burnin, adapt=step_size is None)
    n_tune = min(TUNE_BLOCK, n_samples)
    low, high = ACCEPT_RANGE
    rates = []
    for block in range(1, MAX_TUNE_BLOCKS + 1):
        last = block == MAX_TUNE_BLOCKS
        state, X_tune, acc_tune, div_tune = _tuning_block(
            chain, state, jax.random.fold_in(k_tune, block), eps, n_tune, None if last else low
        )
        rate = float(jnp.mean(acc_tune))
        rates.append(rate)
        if low <= rate <= high or last:
            break
        # the deficit 1 - a grows about as ε² (the leapfrog energy error is O(ε²) per unit time)
        eps = eps * min(max(math.sqrt((1.0 - TARGET_ACCEPT) / max(1.0 - rate, 1e-3)), 0.2), 2.0)
    draws, accs, divs = [X_tune], [acc_tune], [div_tune]
    if n_samples > n_tune:
        state, _, X_rest, acc_rest, div_rest = chain(state, k_rest, eps, n_samples - n_tune)
        draws, accs, divs = [*draws, X_rest], [*accs, acc_rest], [*divs, div_rest]
    return EStep(
        X_samples=np.concatenate([np.asarray(a) for a in draws]),
        X_mode=np.asarray(X_mode, dtype=np.float64),
        acceptance=float(np.mean(np.concatenate([np.asarray(a) for a in accs]))),
        step_size=float(eps),
        tune_rates=tuple(rates),
        n_divergent=int(np.sum(np.concatenate([np.asarray(a) for a in divs]))),
    )


@compute
def m_step(
    X_samples,
    alpha,
    beta,
    w,
    Y_obs,
    s: Structure,
    *,
    free_alpha: bool,
    free_beta: tuple[bool, bool, bool],
    bounds: tuple[float, float],
    n_iter: int,
):
    """Minimise ``F`` over W, α and the free β on the samples ``X_samples (R, N, d)``.

    ``F`` separates: α enters only the dynamics term, β and W only the map term. So the
    M-step is two L-BFGS-B searches of at most ``n_iter`` iterations each, in the box
    ``bounds``: over ``ln α`` on :func:`dynamics_block`, and over the free ``ln β`` on
    :func:`profiled_map_block`, ``F`` with W at its closed form for every β tried; then W is
    that closed form at the new β (`gpdm.objective.w_closed_form`).

    Returns:
        ``(α, β, w, F before, F after)``: the new Θ and ``F`` (:func:`mean_objective`) at the
        given and at the new Θ, on the same samples.
    """
    X_samples, Y_obs = jnp.asarray(X_samples), jnp.asarray(Y_obs)
    alpha, beta, w = (jnp.asarray(a, dtype=jnp.float64) for a in (alpha, beta, w))
    before = float(mean_objective(X_samples, alpha, beta, w, Y_obs, s))
    free = np.flatnonzero(free_beta)
    if free.size and n_iter:
        res = _lbfgs(
            partial(
                _map_block_vg,
                X_samples=X_samples,
                alpha=alpha,
                beta=beta,
                w=w,
                Y_obs=Y_obs,
                s=s,
                free_beta=tuple(free_beta),
            ),
            np.log(np.asarray(beta)[free]),
            n_iter,
            bounds,
        )
        beta = beta.at[free].set(jnp.exp(res.x))
    w_new = s.with_map_w(w, w_closed_form(X_samples, beta, Y_obs, s))
    w = w_new if bool(jnp.all(jnp.isfinite(w_new))) else w
    if free_alpha and alpha.size and n_iter:
        res = _lbfgs(
            partial(_dynamics_block_vg, X_samples=X_samples, beta=beta, w=w, Y_obs=Y_obs, s=s),
            np.log(np.asarray(alpha)),
            n_iter,
            bounds,
        )
        alpha = jnp.exp(res.x)
    after = float(mean_objective(X_samples, alpha, beta, w, Y_obs, s))
    return (*(np.asarray(a, dtype=np.float64) for a in (alpha, beta, w)), before, after)


def _check_inputs(Y_obs, X0, alpha0, beta0, w0, s: Structure, free_beta, hyper_bounds):
    """The inputs as float64 arrays, or ``ValueError`` naming the first bad one."""
    Y_obs, X0 = np.asarray(Y_obs, dtype=np.float64), np.asarray(X0, dtype=np.float64)
    alpha0 = np.asarray(alpha0 if s.kernel is not None else (), dtype=np.float64).reshape(-1)
    beta0 = np.asarray(beta0, dtype=np.float64).reshape(-1)
    w0 = np.asarray(w0, dtype=np.float64).reshape(-1)
    n_obs = len(s.observed_index())
    if X0.ndim != 2 or X0.shape[0] != s.n_frames or not np.all(np.isfinite(X0)):
        raise ValueError(f"X0: expected finite latent points ({s.n_frames}, d), got {X0.shape}")
    if Y_obs.ndim != 2 or Y_obs.shape[0] != n_obs or not np.all(np.isfinite(Y_obs)):
        raise ValueError(f"Y_obs: expected finite poses ({n_obs}, D), got {Y_obs.shape}")
    n_alpha = 0 if s.kernel is None else s.kernel.n_alpha
    for name, value, size in (("alpha0", alpha0, n_alpha), ("beta0", beta0, 3)):
        if value.shape != (size,) or not np.all(np.isfinite(value) & (value > 0)):
            raise ValueError(f"{name}: expected {size} positive values, got {value}")
    if w0.shape != (Y_obs.shape[1],) or not np.all(np.isfinite(w0) & (w0 != 0)):
        raise ValueError(f"w0: expected {Y_obs.shape[1]} finite non-zero scales, got {w0.shape}")
    if len(free_beta) != 3:
        raise ValueError(f"free_beta: expected three flags (β1, β2, β3), got {free_beta!r}")
    low, high = hyper_bounds
    if not (0 < low < high < math.inf):
        raise ValueError(f"hyper_bounds: expected 0 < low < high < inf, got {hyper_bounds!r}")
    return Y_obs, X0, alpha0, beta0, np.abs(w0)


@compute
def estimate_hyperparameters(
    Y_obs,
    X0,
    alpha0,
    beta0,
    w0,
    s: Structure,
    *,
    free_alpha: bool,
    free_beta: tuple[bool, bool, bool],
    hyper_bounds: tuple[float, float] = (1e-6, 1e6),
    n_samples: int = 50,
    n_outer: int = 10,
    n_m_iter: int = 100,
    n_burnin: int = 10,
    n_leapfrog: int = 100,
    seed: int = 0,
    callback: Callable[[int, TwoStageResult], object] | None = None,
) -> TwoStageResult:
    """Θ = {α, β, W} maximising ``p(Y | Θ) p(Θ)`` by Monte Carlo EM (module docstring).

    Args:
        Y_obs: centred observed poses ``(N_obs, D)``, rows in ``s.observed`` order.
        X0: ``(N, d)`` latent points of all sequences, concatenated (e.g. whitened PCA): where
            the first E-step's search for the mode starts.
        alpha0, beta0, w0: the starting Θ in the paper's order (held entries keep these).
        s: the objective's structure (balance, W prior, layout) for both E- and M-step.
        free_alpha: learn α (else held at ``alpha0``).
        free_beta: which of (β1, β2, β3) are learned; ``(False, True, True)`` is TPAMI's.
        hyper_bounds: the box every learned α and β stays in.
        n_samples: R, HMC samples per E-step.
        n_outer: the most outer (EM) iterations.
        n_m_iter: the most L-BFGS-B iterations of each M-step search (TPAMI's J·K).
        n_burnin: discarded HMC transitions at the start of each E-step.
        n_leapfrog: leapfrog steps per HMC trajectory.
        seed: the random seed; the same seed gives the same result.
        callback: called as ``callback(outer_iteration, result_so_far)`` after each completed
            outer iteration (the converged one included); returning True stops the run there.

    A ``KeyboardInterrupt`` (Ctrl-C, or raised by the callback) is caught: the run returns
    the last completed outer iteration (the one the callback was called for, if it raised
    there) with a message saying it was interrupted, and never a Θ that is half updated.

    Returns:
        A :class:`TwoStageResult`. ``history[i]`` describes outer iteration ``i + 1``:
        ``objective_before`` and ``objective`` (``F`` on that iteration's samples at the old
        and the new Θ; the M-step lowers it, which raises the EM lower bound on
        ``ln p(Y | Θ) p(Θ)``), ``acceptance`` (mean acceptance probability of the kept
        samples), ``step_size``, ``tune_rates`` (the acceptance of each tuning block drawn,
        the last one kept), ``n_divergent``, ``max_change`` (the
        largest move of a learned ``ln α_j``, ``ln β_j`` or of a ``w_k``), the new ``alpha``,
        ``beta`` and ``w`` (lists), ``seconds``, ``seconds_e_step``, ``seconds_m_step``.
    """
    start = time.perf_counter()
    Y_obs, X0, alpha, beta, w = _check_inputs(
        Y_obs, X0, alpha0, beta0, w0, s, free_beta, hyper_bounds
    )
    free_alpha, free_beta = bool(free_alpha), tuple(bool(f) for f in free_beta)
    alpha = np.clip(alpha, *hyper_bounds) if free_alpha else alpha
    beta = np.where(free_beta, np.clip(beta, *hyper_bounds), beta)
    key = jax.random.key(seed)
    # the last completed outer iteration, replaced in one assignment
    done = (alpha, beta, w, X0, None, ())

    def result(converged: bool, message: str) -> TwoStageResult:
        alpha, beta, w, X_mode, _, history = done
        return TwoStageResult(
            alpha=alpha,
            beta=beta,
            w=w,
            history=list(history),
            n_outer=len(history),
            converged=converged,
            message=message,
            seconds=time.perf_counter() - start,
            X_mode=X_mode,
        )

    converged, message = False, f"reached n_outer = {n_outer} outer iterations"
    stage = "before the first outer iteration"
    try:
        for i in range(1, n_outer + 1):
            stage = f"during outer iteration {i}"
            t0 = time.perf_counter()
            alpha, beta, w, X_mode, eps, history = done
            e = e_step(
                X_mode,
                alpha,
                beta,
                w,
                Y_obs,
                s,
                n_samples=n_samples,
                n_burnin=n_burnin,
                n_leapfrog=n_leapfrog,
                step_size=eps,
                key=jax.random.fold_in(key, i),
            )
            t1 = time.perf_counter()
            alpha_new, beta_new, w_new, before, after = m_step(
                e.X_samples,
                alpha,
                beta,
                w,
                Y_obs,
                s,
                free_alpha=free_alpha,
                free_beta=free_beta,
                bounds=hyper_bounds,
                n_iter=n_m_iter,
            )
            t2 = time.perf_counter()
            moves = (np.log(alpha_new / alpha), np.log(beta_new / beta), w_new - w)
            change = float(max(np.max(np.abs(m), initial=0.0) for m in moves))
            entry = {
                "iteration": i,
                "objective_before": before,
                "objective": after,
                "acceptance": e.acceptance,
                "step_size": e.step_size,
                "tune_rates": list(e.tune_rates),
                "n_divergent": e.n_divergent,
                "max_change": change,
                "alpha": alpha_new.tolist(),
                "beta": beta_new.tolist(),
                "w": w_new.tolist(),
                "seconds": t2 - t0,
                "seconds_e_step": t1 - t0,
                "seconds_m_step": t2 - t1,
            }
            done = (alpha_new, beta_new, w_new, e.X_mode, e.step_size, (*history, entry))
            converged = change < TOLERANCE
            stage = f"in the callback after outer iteration {i}"
            stop = callback is not None and callback(
                i, result(converged, f"outer iteration {i} of at most {n_outer}")
            )
            if converged:
                message = f"converged: Θ moved less than {TOLERANCE:g} in outer iteration {i}"
                break
            if stop:
                message = f"stopped by the callback after outer iteration {i}"
                break
    except KeyboardInterrupt:
        message = (
            f"interrupted (KeyboardInterrupt) {stage}; the result is that of the last "
            f"completed outer iteration ({len(done[-1])})"
        )
    return result(converged, message)
