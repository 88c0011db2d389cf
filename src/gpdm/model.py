"""The `GPDM` estimator: the user's front door, which checks arguments and delegates to the state.

`GPDM` keeps scikit-learn's contract: the constructor stores the settings (`gpdm.settings`)
unchanged, `fit` returns the model, learned attributes end in ``_``, and `get_params` /
`set_params` make ``sklearn.base.clone`` work. Everything learned lives in one frozen
`gpdm.state.FittedState` (``state_``); the learned attributes are read-only views of it, and
every prediction answers from it, so changing settings after a fit (or trying to write into a
learned array) cannot give stale or mixed answers. The math is in `gpdm.predict` (Eqs. 17–18,
densities), `gpdm.infer` (new sequences, forecasts, fills, optimised trajectories) and
`gpdm.sample` (HMC, loaded on first use).
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from . import infer
from .choice import learn_choosing
from .errors import InputError, NotFittedError
from .fit import centre, data_scale
from .predict import next_point_jit, reconstruct_jit, simulate_jit, trajectory_log_density_jit
from .runtime import compute
from .settings import NAMES, Settings, settings_from
from .state import FittedState
from .validate import (
    as_sequences,
    check_count,
    check_size,
    finite_array,
    history,
    new_sequence,
    points,
    positive_float,
    trajectory_bytes,
    with_masks,
)

if TYPE_CHECKING:
    from .mocap import PoseEncoder
    from .sample import SampleResult

_SIGNATURE = inspect.Signature(
    [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    + [
        inspect.Parameter(f.name, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=f.default)
        for f in Settings.__dataclass_fields__.values()
    ]
)


class GPDM:
    """Gaussian Process Dynamical Model (Wang, Fleet & Hertzmann 2005; TPAMI 2008).

    Learns latent points ``X`` and hyperparameters ``α`` (dynamics), ``β`` (map) and channel
    scales ``w`` from one or more sequences of poses (`fit`), then predicts, samples and infers
    with them. ``__init__`` only stores the settings; `fit` checks them.

    Settings (all keywords; `gpdm.settings.Settings` is the one list):
        latent_dim: ``d``, the latent dimension (3 in the paper).
        dynamics: ``"linear+rbf"`` (Eq. 10), ``"rbf"``, ``"linear"``, or None for the GPLVM
            (no dynamics; an isotropic unit Gaussian prior on every latent point).
        order: 1 or 2 (Eq. 13; input ``[x_t, x_{t-1}]``).
        velocity: the dynamics predict ``(x_t - x_{t-1}) / dt`` (Eq. 14); dt: its time step.
        ard: for order 2, separate widths and linear scales per lag (Eq. 13).
        inducing: None for the exact model, or ``M``: a sparse model whose map and dynamics
            GPs each have ``M`` inducing inputs, learned with X (Titsias's variational bound,
            `gpdm.sparse`; time ``O(N M²)``, memory ``O(N M)``; docs/sparse.md).
        sparse_method: a sparse model's objective for its GP terms: ``"vfe"``, Titsias's
            variational bound, or ``"dtc"``, the DTC approximation (docs/sparse.md compares);
            None: ``"vfe"`` under ``"well_posed"``, else `gpdm.sparse.DEFAULT_SPARSE_METHOD`
            (``"dtc"``).
        learning: ``"map"`` (the NIPS paper), ``"balanced"`` (TPAMI's B-GPDM), ``"fixed"``
            (TPAMI's fixed α), ``"two_stage"`` (TPAMI's two-stage MAP), ``"well_posed"`` (a
            posterior with a finite maximum, `gpdm.priors`), or None: the one the options
            imply, else the default learning (`gpdm.settings`).
        dynamics_floor, map_floor: for ``"well_posed"``, the floors of the dynamics noise
            std (a fraction of the mean latent step) and of the map noise std (a fraction of
            the standardised signal).
        dynamics_choice: for ``"well_posed"``, ``"learned"`` (α learned), ``"held"`` or
            ``"tpami"`` (α held at a small dynamics noise, `gpdm.settings.HELD_ALPHA`), or
            None / ``"auto"``: fit them in that order and keep the first whose mean-prediction
            from each sequence's last frame is good by issue 31's measure, else the best
            (`gpdm.choice`; the kept one is ``state_.settings.dynamics_choice``, the scores
            ``state_.fit.choice``). Candidates other than ``"learned"`` exist for first-order
            linear+RBF dynamics.
        two_stage_samples, two_stage_iterations: for ``"two_stage"``, TPAMI's R and I.
        balance: for ``"balanced"``, the factor on the dynamics term (default ``"auto"`` = D/d).
        fix_dynamics: for ``"fixed"``, the α values to hold (paper order; default TPAMI's
            ``(0.009, 0.2, 0.001, 1e6)`` for first-order linear+RBF), or True for ``alpha_init``.
        w_prior_variance: κ² of the half-normal prior on each ``w_k`` (TPAMI Eq. 13), or None.
        fix_beta1: hold ``β1`` at 1; the output scale then lives in ``w``.
        hyper_bounds: ``(low, high)``, the box each learned α and β stays in (the reference
            implementation clamps to the same ``[1e-6, 1e6]``; see docs/model.md).
        alpha_init, beta_init: initial hyperparameters (paper order); default the reference
            implementation's: ``β = (1, 1, e)``, ``α`` as `DynamicsKernel.default_alpha`.
        w_update: ``"gradient"`` (joint L-BFGS, default) or ``"closed_form"`` (alternate the
            exact W step with ``w_every`` L-BFGS iterations, as the reference implementation).
        init: ``"pca"`` (whitened PCA, as the reference) or ``"random"`` (from ``seed``).
        back_constraint: ``"linear"``: the observed frames' latent points are linear
            functions of their poses, ``X = Y B`` (the back-constraint of Lawrence &
            Quiñonero-Candela 2006, linear), so that frames with nearly the same pose get nearly
            the same latent point and the cycles of a motion do not drift apart; missing
            frames' points stay free. ``"none"``: every point free (the paper). None (default):
            ``"linear"`` for ``"well_posed"``, else ``"none"``; ``"two_stage"`` samples every
            point and takes ``"none"`` only.
        constant_channels: ``"omit"``: channels constant on every observed frame stay out of
            the map term, so a fit does not depend on whether they are there (their data
            term is zero, and their share of ``D/2 ln|K_Y|`` would only push the map noise
            down); they are predicted as their constant and their ``w_k`` keeps its start
            value. ``"keep"``: every channel counts (the reference implementation). None
            (default): ``"omit"`` for ``"well_posed"`` and ``"two_stage"``, else ``"keep"``.
        seed: seed of random choices.
        max_iter, ftol, gtol: the most L-BFGS iterations (None: 5000 for ``"well_posed"``,
            whose fits stop at their optimum, else 1000); stop when the relative decrease of L
            is below ``ftol`` (None: 1e-8 for ``"well_posed"``, else 1e-10) or the largest
            projected gradient entry below ``gtol``.
        two_stage_gaps: ``"auto"`` (default: on when a gap of missing frames is longer than
            15 frames, where the paper found spline initialisation to fail), True or False.

    Attributes (after `fit`; arrays are read-only):
        state_: the `FittedState` everything below is read from.
        X_: latent points, a list of ``(T_i, d)`` arrays, one per sequence.
        alpha_, beta_, w_: learned hyperparameters (paper order) and channel scales.
        mean_: the centring vector ``(D,)`` subtracted from the data.
        Y_: the centred training poses, a list of ``(T_i, D)`` arrays.
        missing_: the missing-frame masks, or None.
        history_: objective after each L-BFGS iteration.
        value_: the objective at the learned state.
        n_iter_, n_eval_: iterations and objective evaluations used.
        converged_: whether the optimiser met its tolerances; message_: its message.
    """

    def __init__(self, *args, **kwargs) -> None:
        try:
            bound = _SIGNATURE.bind(self, *args, **kwargs)
        except TypeError as exc:
            raise InputError(f"GPDM: {exc}; the settings are {', '.join(NAMES)}") from None
        bound.apply_defaults()
        for name in NAMES:
            setattr(self, name, bound.arguments[name])

    # ----------------------------------------------------------------- settings

    def get_params(self, deep: bool = True) -> dict:
        """The constructor settings, as a dict (``GPDM(**model.get_params())`` copies them)."""
        return {name: getattr(self, name) for name in NAMES}

    def set_params(self, **params) -> GPDM:
        """Change settings (checked at the next `fit`); returns self. A fitted state is kept
        as it was learned until the next `fit`."""
        unknown = sorted(set(params) - set(NAMES))
        if unknown:
            raise InputError(
                f"set_params: unknown setting(s) {unknown}; the settings are {', '.join(NAMES)}"
            )
        for name, value in params.items():
            setattr(self, name, value)
        return self

    def settings(self) -> Settings:
        """The current settings, checked, as a `Settings` record."""
        return settings_from(self.get_params())

    # ----------------------------------------------------------------- learning

    @compute
    def fit(
        self,
        Y: ArrayLike | Sequence[ArrayLike],
        missing: ArrayLike | Sequence[ArrayLike] | None = None,
        *,
        encoder: PoseEncoder | None = None,
        X_init: Sequence[ArrayLike] | None = None,
        max_iter: int | None = None,
        seed: int | None = None,
        progress: bool = False,
        callback: Callable[[int, float], object] | None = None,
        rate: float | None = None,
    ) -> GPDM:
        """Learn the model from one sequence ``(T, D)`` or a list of them.

        The data are centred (``mean_``, over the observed frames), the latent points
        initialised by the ``init`` setting (or ``X_init``), and the negative log posterior
        minimised by the ``learning`` setting (`gpdm.fit.learn`).

        **Missing frames** (§3.4): their poses drop out of the map term while their latent
        points stay in the dynamics, which carries the gap; their latents start on a cubic
        spline in time, and long gaps get two-stage learning (``two_stage_gaps``).

        Args:
            Y: poses, ``(T, D)`` or a list of ``(T_i, D)`` arrays sharing one latent space;
                values of missing frames are ignored (NaN is fine there).
            missing: None, or one boolean mask ``(T_i,)`` per sequence, True = frame missing.
            encoder: the `PoseEncoder` that made ``Y`` from motions, when ``missing`` marks lost
                motion frames: the masks are widened to the encoded frames those corrupt
                (`PoseEncoder.missing_frames`).
            X_init: initial latent arrays ``(T_i, d)``, instead of the ``init`` setting (under
                ``back_constraint="linear"`` the observed frames' rows start at their
                projection onto the linear functions of the poses).
            max_iter, seed: override those settings for this fit (the state records them).
            progress: show a progress bar with the objective on stderr as it runs.
            callback: ``callback(iteration, value)`` after each iteration; return True to stop.
            rate: the frames per second of ``Y``, for the dynamics choice's pace over 0.1 s
                (`gpdm.choice`; None: `gpdm.scores.DEFAULT_RATE`, 60 Hz).

        Returns:
            self, with the attributes listed in the class docstring.
        """
        overrides = {k: v for k, v in (("max_iter", max_iter), ("seed", seed)) if v is not None}
        settings = self.settings().replace(**overrides)
        Ys, masks = with_masks(Y, missing, "Y")
        masks = _widened(masks, encoder)
        self.state_ = learn_choosing(
            settings, Ys, masks, X_init=X_init, progress=progress, callback=callback, rate=rate
        )
        return self

    @classmethod
    @compute
    def from_state(
        cls,
        Y_list: ArrayLike | Sequence[ArrayLike],
        X_list: ArrayLike | Sequence[ArrayLike],
        alpha: ArrayLike | None,
        beta: ArrayLike,
        w: ArrayLike,
        mean: ArrayLike | None = None,
        missing: ArrayLike | Sequence[ArrayLike] | None = None,
        inducing_inputs: tuple[ArrayLike, ArrayLike | None] | None = None,
        **settings,
    ) -> GPDM:
        """A fitted model from given parameters, without optimisation.

        Args:
            Y_list: training poses in data units, ``(T_i, D)`` per sequence.
            X_list: their latent points ``(T_i, d)``.
            alpha, beta, w: hyperparameters (paper order) and channel scales.
            mean: the centring vector ``(D,)``; default the observed frames' column mean.
            missing: missing-frame masks, or None (NaN is fine in missing frames).
            inducing_inputs: for a sparse model (the setting ``inducing=M``), its inducing
                inputs ``(U_Y (M, d), U_X (M, order·d) or None)``.
            **settings: constructor settings (``dynamics``, ``order``, ...).
        """
        Xs = as_sequences(X_list, "X_list")
        model = cls(latent_dim=Xs[0].shape[1], **settings)
        Ys, masks = with_masks(Y_list, missing, "Y_list")
        observed = np.ones(sum(map(len, Ys)), bool) if masks is None else ~np.concatenate(masks)
        if mean is None:
            mean = np.concatenate(Ys)[observed].mean(0)
        mean = finite_array(mean, "mean").reshape(-1)
        if mean.shape != (Ys[0].shape[1],):
            raise InputError(f"mean: expected {Ys[0].shape[1]} values, got shape {mean.shape}")
        settings = model.settings()
        Yc = centre(Ys, masks, mean)
        scale = 1.0
        if settings.resolve(len(mean)).standardize:  # the scale a fit of these data divides by
            scale = data_scale(np.concatenate(Yc)[observed])
        model.state_ = FittedState.build(
            settings, Yc, Xs, alpha, beta, w, mean, masks, scale=scale, inducing=inducing_inputs
        )
        return model

    @classmethod
    def from_fitted(cls, state: FittedState) -> GPDM:
        """The model of a `FittedState` (e.g. one read from a model file)."""
        model = cls(**{name: getattr(state.settings, name) for name in NAMES})
        model.state_ = state
        return model

    # ----------------------------------------------------------------- learned attributes

    @property
    def state_(self) -> FittedState:
        try:
            return self.__dict__["state_"]
        except KeyError:
            raise NotFittedError(
                "this GPDM is not fitted yet: call fit(Y) or build one with GPDM.from_state"
            ) from None

    @state_.setter
    def state_(self, state: FittedState) -> None:
        self.__dict__["state_"] = state

    X_ = property(lambda self: list(self.state_.X), doc="latent points per sequence")
    Y_ = property(lambda self: list(self.state_.Y), doc="centred training poses per sequence")
    alpha_ = property(lambda self: self.state_.alpha, doc="dynamics hyperparameters")
    beta_ = property(lambda self: self.state_.beta, doc="map hyperparameters")
    w_ = property(lambda self: self.state_.w, doc="channel scales")
    mean_ = property(lambda self: self.state_.mean, doc="centring vector")
    inducing_ = property(
        lambda self: self.state_.inducing,
        doc="a sparse model's inducing inputs (U_Y (M, d), U_X (M, order·d) or None), or None",
    )
    missing_ = property(
        lambda self: None if self.state_.missing is None else list(self.state_.missing),
        doc="missing-frame masks per sequence, or None",
    )
    history_ = property(lambda self: self.state_.fit.history, doc="objective per iteration")
    value_ = property(lambda self: self.state_.fit.value, doc="objective at the state")
    n_iter_ = property(lambda self: self.state_.fit.n_iter, doc="optimiser iterations")
    n_eval_ = property(lambda self: self.state_.fit.n_eval, doc="objective evaluations")
    converged_ = property(lambda self: self.state_.fit.converged, doc="tolerances met")
    message_ = property(lambda self: self.state_.fit.message, doc="the optimiser's message")

    @compute
    def neg_log_posterior(self) -> float:
        """The objective ``L`` of Eq. 15 at the learned state."""
        return self.state_.neg_log_posterior()

    # ----------------------------------------------------------------- using the model

    def _dynamic_state(self, method: str) -> FittedState:
        state = self.state_
        if state.structure.kernel is None:
            raise InputError(
                f"{method}: this model has no dynamics (dynamics=None, a GPLVM); fit a GPDM "
                "with dynamics='linear+rbf', 'rbf' or 'linear' to predict or sample motion"
            )
        return state

    def _history(self, state: FittedState, x_start, name: str = "x_start") -> np.ndarray:
        return history(x_start, state.latent_dim, state.order, name)

    def _new_sequence(self, state: FittedState, Y_new, missing, name: str):
        """Centred poses ``(T, D)`` of one checked new sequence, and its mask or None."""
        order = state.order if state.structure.kernel is not None else 0
        Y, mask = new_sequence(Y_new, missing, state.n_channels, order, name)
        return centre([Y], None if mask is None else [mask], state.mean)[0], mask

    @compute
    def dynamics_mean(self, x_prev: ArrayLike) -> tuple[np.ndarray, np.ndarray | float]:
        """Mean and variance of the next latent point (Eqs. 17–18).

        ``μ_X(z) = X_outᵀ K_X⁻¹ k_X(z)``, ``σ²_X(z) = k_X(z, z) - k_X(z)ᵀ K_X⁻¹ k_X(z)`` at the
        dynamics input ``z`` (``x_t``, or ``[x_t, x_{t-1}]`` for order 2); the variance is the
        same for every latent coordinate and includes the process noise. For a velocity model
        (Eq. 14) ``μ_X`` predicts ``(x_{t+1} - x_t)/Δt``, and the returned mean is
        ``x_t + Δt μ_X`` with variance ``Δt² σ²_X``.

        Args:
            x_prev: order 1: the current point ``(d,)`` or a batch ``(n, d)``; order 2: the
                last two points in time order ``[x_{t-1}, x_t]``, ``(2, d)`` or ``(n, 2, d)``.

        Returns:
            ``(mean, variance)``: the next point ``(d,)`` and a float, or ``(n, d)`` and ``(n,)``.
        """
        state = self._dynamic_state("dynamics_mean")
        d, order = state.latent_dim, state.order
        width = (d,) if order == 1 else (2, d)
        batch, single = points(x_prev, "x_prev", width, d, order)
        window = batch.reshape(len(batch), order, d)
        mean, var = (np.asarray(a) for a in next_point_jit(state.predictor, state.dynamics, window))
        return (mean[0], float(var[0])) if single else (mean, var)

    @compute
    def reconstruct(self, X: ArrayLike) -> tuple[np.ndarray, np.ndarray | float]:
        """Poses at latent points: the map GP's mean and variance (Eq. 17 for the map).

        ``μ_Y(x) = Yᵀ K_Y⁻¹ k_Y(x) + mean_`` in data units (the scales ``W`` cancel in the
        mean) and ``σ²_Y(x) = β1 + 1/β3 - k_Y(x)ᵀ K_Y⁻¹ k_Y(x)``, one number per point before
        the ``W`` scaling (channel ``k``'s variance is ``σ²_Y / w_k²``); ``-ln σ²_Y`` is the
        paper's Fig. 2(c). Dense grids are processed in blocks.

        Args:
            X: one latent point ``(d,)`` or many ``(n, d)``.

        Returns:
            ``(poses, variance)``: ``(D,)`` and a float, or ``(n, D)`` and ``(n,)``.
        """
        state = self.state_
        batch, single = points(X, "X", (state.latent_dim,), state.latent_dim, state.order)
        check_size(len(batch), 16 * (state.n_channels + 1), "X")
        mean, var = (np.asarray(a) for a in reconstruct_jit(state.predictor, batch))
        return (mean[0], float(var[0])) if single else (mean, var)

    @compute
    def simulate(self, x_start: ArrayLike, n_steps: int) -> np.ndarray:
        """Mean-prediction (§3.1): ``x̃_t = μ_X(x̃_{t-1})``, the ``n_steps`` points after the start.

        No process noise is added. Poses follow as ``reconstruct(simulate(...))[0]``.

        Args:
            x_start: order 1: the start point ``(d,)``; order 2: ``[x_{t-1}, x_t]``, ``(2, d)``.
                A longer history ``(h, d)`` is accepted; its last ``order`` rows are used.
            n_steps: points to predict (>= 1).

        Returns:
            ``(n_steps, d)``.
        """
        state = self._dynamic_state("simulate")
        start = self._history(state, x_start)[-state.order :]
        n_steps = check_size(check_count(n_steps, "n_steps"), 16 * state.latent_dim, "n_steps")
        return np.asarray(simulate_jit(state.predictor, state.dynamics, start, n_steps))

    @compute
    def trajectory_log_density(self, X_new: ArrayLike, x_start: ArrayLike) -> float:
        """``ln p(X̃ | x_start, X, ᾱ)``, the density of a new trajectory after ``x_start``.

        The dynamics pairs of ``[x_start; X̃]`` enter the dynamics GP jointly with the
        training pairs (the dynamics weights are marginalised), so this is the conditional
        Gaussian of the new outputs given the training outputs, with mean and covariance
        depending on ``X̃`` itself; see :mod:`gpdm.sample`. Pairs inside a longer history
        ``x_start (h, d)`` are conditioned on too.

        Args:
            X_new: the trajectory ``(n, d)`` after the start.
            x_start: as in :meth:`simulate`.
        """
        state = self._dynamic_state("trajectory_log_density")
        start = self._history(state, x_start)
        d = state.latent_dim
        X_new, _ = points(X_new, "X_new", (d,), d, state.order)
        return float(trajectory_log_density_jit(state.predictor, state.dynamics, start, X_new))

    @compute
    def sample(
        self,
        x_start: ArrayLike,
        n_steps: int,
        n_samples: int,
        seed: int = 0,
        *,
        poses: bool = False,
        n_warmup: int = 600,
        thin: int = 40,
        num_integration_steps: int = 16,
        target_accept: float = 0.8,
    ) -> SampleResult:
        """Fair samples of whole latent trajectories ``X̃ ~ p(X̃ | x_start, X, Y, ᾱ, β̄)`` (Fig. 2d).

        Because the dynamics weights are marginalised, the target is the joint GP density of
        the training and the new latent points (the new points enter the dynamics kernel), not
        a product of one-step Gaussians; see :mod:`gpdm.sample`. One HMC chain (blackjax),
        started at the mean-prediction, with window adaptation of the step size (to
        ``target_accept``) and of a dense mass matrix, then ``thin`` transitions per draw.

        Args:
            x_start: as in :meth:`simulate`; all samples share it.
            n_steps: points per trajectory (>= 1).
            n_samples: trajectories to draw (>= 2, for the effective sample size).
            seed: random seed.
            poses: also map every sample point to poses (``result.poses``).
            n_warmup: adaptation transitions; thin: transitions per kept draw;
            num_integration_steps: leapfrog steps per transition; target_accept: the
                acceptance rate the step size adapts to.

        Returns:
            A :class:`gpdm.sample.SampleResult`: ``samples (n_samples, n_steps, d)``,
            ``acceptance_rate``, ``n_divergent``, ``ess (n_steps, d)``, ``step_size``, and
            ``poses (n_samples, n_steps, D)`` in data units when asked for.
        """
        from dataclasses import replace

        from .sample import sample_trajectories

        state = self._dynamic_state("sample")
        start = self._history(state, x_start)
        n_steps = check_count(n_steps, "n_steps")
        n_samples = check_count(n_samples, "n_samples", least=2)
        d, M = state.latent_dim, sum(len(x) for x in state.X)
        check_size(
            n_steps, 8 * (4 * d * d * n_steps + 4 * (n_steps + M) + n_samples * d), "n_steps"
        )
        options = dict(
            n_warmup=check_count(n_warmup, "n_warmup"),
            thin=check_count(thin, "thin"),
            num_integration_steps=check_count(num_integration_steps, "num_integration_steps"),
            target_accept=positive_float(target_accept, "target_accept", "a number in (0, 1)"),
        )
        if not options["target_accept"] < 1:
            raise InputError(f"target_accept: expected a number in (0, 1), got {target_accept}")
        seed = check_count(seed, "seed", least=0)
        p = state.predictor
        result = sample_trajectories(p, state.dynamics, start, n_steps, n_samples, seed, **options)
        if poses:
            flat = result.samples.reshape(-1, state.latent_dim)
            Y = np.asarray(reconstruct_jit(p, flat)[0])
            result = replace(result, poses=Y.reshape(n_samples, n_steps, -1))
        return result

    @compute
    def optimize_trajectory(
        self,
        X_init: ArrayLike | None = None,
        x_start: ArrayLike | None = None,
        n_steps: int | None = None,
        *,
        max_iter: int = 500,
    ) -> np.ndarray:
        """Maximise the density of a new trajectory under the model (§3.2).

        The training latents and the hyperparameters stay fixed; the free points move to
        maximise :meth:`trajectory_log_density` (L-BFGS). The result's density is never
        below that of the initial trajectory.

        Args:
            X_init: the initial trajectory ``(n, d)``. With ``x_start=None`` its first
                ``order`` points are the given start (held fixed, the paper's ``x̃_1``) and the
                rest are optimised; with ``x_start`` all its points are optimised. None: the
                mean-prediction of ``n_steps`` points from ``x_start``.
            x_start: a fixed start as in :meth:`simulate`, or None (see ``X_init``).
            n_steps: trajectory length when ``X_init`` is None.
            max_iter: the most L-BFGS iterations.

        Returns:
            The optimised trajectory, the same shape as ``X_init`` (``(n_steps, d)`` when
            ``X_init`` is None).
        """
        state = self._dynamic_state("optimize_trajectory")
        max_iter = check_count(max_iter, "max_iter")
        order, d = state.order, state.latent_dim
        if X_init is None:
            if x_start is None or n_steps is None:
                raise InputError(
                    "optimize_trajectory: give X_init, or x_start and n_steps to start from "
                    "the mean-prediction"
                )
            check_size(check_count(n_steps, "n_steps"), trajectory_bytes(n_steps, state), "n_steps")
            X_init = self.simulate(x_start, n_steps)
        elif n_steps is not None:
            raise InputError("n_steps: only used when X_init is None (X_init has its length)")
        X, _ = points(X_init, "X_init", (d,), d, order)
        check_size(len(X), trajectory_bytes(len(X), state), "X_init")
        if x_start is None:
            if len(X) <= order:
                raise InputError(
                    f"X_init: with x_start=None its first {order} point(s) are the fixed "
                    f"start, so it needs more than {order} points, got {len(X)}"
                )
            start, X = X[:order], X[order:]
        else:
            start = self._history(state, x_start)
        optimum = infer.optimize_trajectory(state, start, X, max_iter)
        return optimum if x_start is not None else np.concatenate([start, optimum])

    @compute
    def infer_latents(
        self,
        Y_new: ArrayLike,
        missing: ArrayLike | None = None,
        *,
        init: str | ArrayLike = "nearest",
        likelihood: str = "mean",
        max_iter: int = 500,
    ) -> np.ndarray:
        """Latent points of a new sequence with the model fixed (§2, "Multiple sequences").

        Minimises ``-ln p(Ỹ, X̃ | training)`` over the new sequence's latent points, the
        training latents and all hyperparameters held fixed; the new sequence is a sequence
        of its own (its dynamics pairs start afresh, with the prior on its first point) and
        its dynamics pairs are scored jointly with the training pairs
        (:func:`gpdm.infer.new_sequence_nll`, which reuses the training factorisations).
        ``likelihood`` says how the observed poses are scored: ``"mean"`` (default) against
        the map's mean with its noise variance ``1/β3``; ``"joint"`` with the map's full
        conditional covariance, i.e. Eq. 15 with full kernel matrices over the training and
        the new sequence. ``"joint"`` is the exact objective, but it lets poses unlike the
        training ones move to where ``σ²_Y`` is large and their reconstruction is poor (on the
        held-out end of CMU 07_01 it more than doubled the reconstruction error; docs/predict.md).

        Initialisation (``init="nearest"``): each observed frame starts at the latent point of
        the nearest training pose in the ``W``-scaled distance, refined by least squares on
        the map's mean. Missing frames have two starts, a cubic spline in time through those
        points and the dynamics' mean path through each gap from the frames before it; both
        are optimised and the optimum with the lower objective is kept (on TPAMI's Table 2
        the path start lowered the default's fill error from 42.87 to 39.16; docs/predict.md).

        Args:
            Y_new: poses ``(T, D)`` in data units (NaN only in frames marked in
                ``missing``).
            missing: None or a boolean mask ``(T,)``, True = frame missing (only the dynamics
                and its neighbours place it).
            init: ``"nearest"`` or an initial latent array ``(T, d)``.
            likelihood: ``"mean"`` or ``"joint"`` (above).
            max_iter: the most L-BFGS iterations.

        Returns:
            ``(T, d)``.
        """
        state = self.state_
        Yc, mask = self._new_sequence(state, Y_new, missing, "Y_new")
        infer.check_likelihood(likelihood)
        max_iter = check_count(max_iter, "max_iter")
        T, d = len(Yc), state.latent_dim
        X0 = None
        if isinstance(init, str):
            if init != "nearest":
                raise InputError(f"init: expected 'nearest' or a ({T}, d) array, got {init!r}")
        else:
            X0, _ = points(init, "init", (d,), d, state.order)
            if len(X0) != T:
                raise InputError(f"init: expected {T} latent points (one per frame), got {len(X0)}")
        return infer.infer_latents(state, Yc, mask, X0, likelihood, max_iter)

    @compute
    def forecast(
        self,
        Y_observed: ArrayLike,
        horizon: int,
        optimize: bool = False,
        *,
        missing: ArrayLike | None = None,
        likelihood: str = "mean",
        max_iter: int = 500,
        samples: int | None = None,
        seed: int = 0,
    ) -> np.ndarray:
        """Poses of the ``horizon`` frames after an observed sequence (§3.3).

        Infers the latent points of the observed frames (:meth:`infer_latents`). From their
        last ``order`` latents it draws ``samples`` latent paths, each point from the
        dynamics' one-step predictive distribution (`gpdm.predict.sample_paths`), and averages
        the map's mean over them: an estimate of each frame's expected pose, the forecast of
        least expected squared error. ``samples=0`` mean-predicts one path instead
        (:meth:`simulate`, the paper's §3.3 rows); ``optimize=True`` then optimises it
        (:meth:`optimize_trajectory`) given all the inferred latents of the observed frames
        as the fixed history. The map's mean is the GP's given the training poses and the
        observed ones.

        Args:
            Y_observed: poses ``(T, D)`` in data units, ``T >= order + 1``.
            horizon: frames to predict (>= 1).
            optimize: optimise the mean-predicted trajectory (no ``samples`` then).
            missing: a mask for ``Y_observed`` as in :meth:`infer_latents`.
            likelihood: how the observed poses are scored, as in :meth:`infer_latents`.
            max_iter: the most L-BFGS iterations of each optimisation.
            samples: latent paths to average over (default
                `gpdm.infer.FORECAST_SAMPLES`, 256); 0 for mean-prediction.
            seed: the random seed of the paths.

        Returns:
            Poses ``(horizon, D)`` in data units.
        """
        state = self._dynamic_state("forecast")
        Yc, mask = self._new_sequence(state, Y_observed, missing, "Y_observed")
        horizon = check_count(horizon, "horizon")
        if optimize and samples is not None:
            raise InputError(
                f"samples: {samples!r} belongs to the averaged forecast; optimize=True optimises "
                "one mean-predicted trajectory: drop samples, or optimize"
            )
        samples = 0 if optimize else infer.FORECAST_SAMPLES if samples is None else samples
        samples = check_count(samples, "samples", least=0)
        seed = check_count(seed, "seed", least=0)
        per_frame = 16 * (state.n_channels + state.latent_dim) * max(samples, 1)
        check_size(horizon, per_frame, "horizon")
        check_size(len(Yc), trajectory_bytes(len(Yc), state), "Y_observed")  # its latents
        if optimize:  # the observed and predicted points optimised together
            n = len(Yc) + horizon
            check_size(n, trajectory_bytes(n, state), "horizon (with the observed frames)")
        max_iter = check_count(max_iter, "max_iter")
        infer.check_likelihood(likelihood)
        return infer.forecast(
            state, Yc, mask, horizon, bool(optimize), likelihood, max_iter, samples, seed
        )

    @compute
    def fill_missing(
        self,
        Y: ArrayLike | Sequence[ArrayLike],
        missing: ArrayLike | Sequence[ArrayLike],
        *,
        encoder: PoseEncoder | None = None,
        likelihood: str = "mean",
        max_iter: int = 500,
    ) -> np.ndarray | list[np.ndarray]:
        """``Y`` with its missing frames estimated as ``μ_Y(x)`` at their latent points (§3.4).

        Observed frames come back unchanged. A sequence the model was trained on (the same
        observed values and mask) uses its learned latent points; any other sequence first
        gets latent points from :meth:`infer_latents` with its mask, the model held fixed.

        Args:
            Y: poses ``(T, D)`` in data units, or a list of them; values of missing frames
                are ignored (NaN is fine there).
            missing: one boolean mask ``(T,)`` per sequence, True = frame missing.
            encoder: the `PoseEncoder` that made ``Y`` from motions, when ``missing`` marks
                lost motion frames: the frame before each gap then has its root velocity
                estimated too (it reads the first lost frame), and keeps its other channels
                (`PoseEncoder.missing_frames`, `PoseEncoder.restore_observed`).
            likelihood: how a new sequence's observed poses are scored, as in
                :meth:`infer_latents`.
            max_iter: the most L-BFGS iterations when latents have to be inferred.

        Returns:
            The filled poses, ``(T, D)`` (a list for a list).
        """
        state = self.state_
        if missing is None:
            raise InputError("missing: expected a boolean mask per sequence (True = missing)")
        Ys, given = with_masks(Y, missing, "Y")
        if Ys[0].shape[1] != state.n_channels:
            raise InputError(
                f"Y: expected poses with {state.n_channels} channels, got {Ys[0].shape[1]}"
            )
        max_iter = check_count(max_iter, "max_iter")
        infer.check_likelihood(likelihood)
        masks = _widened(given, encoder)
        out = []
        for Yi, mask, lost in zip(Ys, masks, given):
            filled = infer.fill_missing(state, Yi, mask, likelihood, max_iter)
            out.append(filled if encoder is None else encoder.restore_observed(Yi, filled, lost))
        return out if isinstance(Y, list | tuple) else out[0]

    # ----------------------------------------------------------------- files

    def save(
        self,
        path: str | os.PathLike,
        encoder: PoseEncoder | None = None,
        channels: Sequence[str] | None = None,
    ) -> None:
        """Write this model (and the `PoseEncoder` its data came from) to one file.

        The format (a zip of ``.npy`` arrays and JSON metadata, no pickle, written
        atomically) is described in :mod:`gpdm.io`.
        """
        from .io import save_model

        save_model(path, self.state_, encoder, channels)

    @classmethod
    def load(cls, path: str | os.PathLike) -> GPDM:
        """Read a model file written by :meth:`save` (:func:`gpdm.io.load_model` also
        returns the encoder and the metadata)."""
        from .io import load_model

        return cls.from_fitted(load_model(path).state)

    def __repr__(self) -> str:
        state = self.__dict__.get("state_")
        fitted = "" if state is None else f", fitted on {len(state.X)} sequence(s)"
        return (
            f"GPDM(latent_dim={self.latent_dim!r}, dynamics={self.dynamics!r}, "
            f"order={self.order!r}, learning={self.learning!r}{fitted})"
        )


GPDM.__init__.__signature__ = _SIGNATURE


def _widened(masks: list[np.ndarray] | None, encoder) -> list[np.ndarray] | None:
    """Checked masks widened by ``encoder.missing_frames`` (unchanged without an encoder)."""
    if encoder is None or masks is None:
        return masks
    return [encoder.missing_frames(m) for m in masks]
