"""Settings: every option that decides what a GPDM learns, in one frozen, checked record.

`Settings` is the one list of them: the `gpdm.GPDM` constructor takes exactly its fields, model
files store them (`Settings.to_json`, `Settings.from_json`), and ``gpdm info`` shows them.
Options that only change how a fit is watched (a progress bar, a callback) are not settings.

Learning methods (``learning``; TPAMI §4, ``../shared/paper/tpami-notes.md``):

=============  ===============================================================================
``"map"``      the NIPS paper's MAP: X, α, β and W maximise the posterior of Eq. 15
``"balanced"`` TPAMI's B-GPDM: the same with the dynamics term weighted by ``balance``
               (default ``"auto"`` = D/d)
``"fixed"``    TPAMI's fixed α: the dynamics hyperparameters held at ``fix_dynamics``
               (default `gpdm.kernels.TPAMI_ALPHA` for first-order linear+RBF dynamics)
``"two_stage"`` TPAMI's two-stage MAP: first α, β and W with X integrated out by Monte
               Carlo EM (`gpdm.two_stage`; ``two_stage_samples`` HMC samples of X per
               E-step, ``two_stage_iterations`` outer iterations), then X by MAP with them held
=============  ===============================================================================

``learning=None`` (the default) picks the learning that the other options imply:
``"fixed"`` when ``fix_dynamics`` holds values (or True), ``"balanced"`` when ``balance`` is
not 1, else the default learning `DEFAULT_LEARNING`. A ``balance`` or ``fix_dynamics`` that
does not belong to an explicitly named learning is an error.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, fields

import numpy as np

from .errors import InputError
from .kernels import DEFAULT_BETA, TPAMI_ALPHA, DynamicsKernel
from .sparse import DEFAULT_SPARSE_METHOD, SPARSE_METHODS
from .validate import (
    check_choice,
    check_count,
    check_w_prior,
    make_kernel,
    positive_float,
    positive_vector,
    resolve_balance,
)

LEARNINGS = ("map", "balanced", "fixed", "two_stage", "well_posed")
DEFAULT_LEARNING = "well_posed"
W_UPDATES = ("gradient", "closed_form")
#: ``"linear"``: the observed frames' latent points are linear functions of their poses
#: (`gpdm.init.span_basis`); ``"none"``: every latent point free
BACK_CONSTRAINTS = ("none", "linear")
#: ``"omit"``: channels constant on every observed frame stay out of the map term (their data
#: term is zero, so their share of ``D/2 ln|K_Y|`` only rewards a smaller ``K_Y``, i.e. less
#: map noise); ``"keep"``: every channel counts, as in the reference implementation
CONSTANT_CHANNELS = ("omit", "keep")
INITS = ("pca", "random")
#: the widest box for the hyperparameters: outside it the kernel matrices overflow
HYPER_RANGE = (1e-100, 1e100)
#: TPAMI's R (HMC samples of X per E-step) and I (outer EM iterations) for ``"two_stage"``
TWO_STAGE_SAMPLES, TWO_STAGE_ITERATIONS = 50, 10
#: the noise floors of ``"well_posed"``: dynamics noise std over the mean latent step, map
#: noise std over the standardised signal (`gpdm.priors`); 0.1 for the map is the level of
#: frame-level jitter in motion capture (the content above 10 Hz of the 25 CMU walks at 60 Hz
#: is 5-14% of the signal, median 11%), which a map should not learn
DYNAMICS_FLOOR, MAP_FLOOR = 0.1, 0.1
#: a sparse model's objective when none is given, by learning (docs/sparse.md, measured on
#: TPAMI's Table 2): Titsias's bound under ``"well_posed"``, whose noise floors keep it from the
#: degeneracy it has under MAP, DTC under the others
WELL_POSED_SPARSE_METHOD = "vfe"
#: L-BFGS-B's ``ftol`` when none is given: the well-posed learning stops at a relative decrease
#: of 1e-8 per iteration (about 1e-4 nats for a walk; docs/model.md), the others at 1e-10
FTOL, WELL_POSED_FTOL = 1e-10, 1e-8
#: L-BFGS iterations when ``max_iter`` is None: the well-posed learning stops at its optimum
#: (the walks of ``benchmarks/generation.py`` in 155-351 iterations, up to 2750 with free
#: latents), so its budget is only a guard; the others have no finite optimum and run to it
MAX_ITER, WELL_POSED_MAX_ITER = 1000, 5000
#: the candidates of ``dynamics_choice`` under ``"well_posed"``, in the order ``"auto"`` tries
#: them (`gpdm.choice`), with the α each holds for first-order linear+RBF dynamics (None:
#: learned), in the well-posed learning's unit-scale latents: ``"held"`` TPAMI's fixed values
#: with the noise precision 1e4 (a dynamics noise std of 0.01, a few percent of a latent
#: step), ``"tpami"`` TPAMI's own (1e6)
HELD_ALPHA = {"learned": None, "held": (*TPAMI_ALPHA[:3], 1e4), "tpami": TPAMI_ALPHA}
DYNAMICS_CHOICES = ("auto", *HELD_ALPHA)


def _optional_tuple(value):
    """Lists and arrays as tuples (hashable, JSON-like); other values unchanged."""
    if isinstance(value, list | tuple | np.ndarray):
        return tuple(float(v) for v in np.asarray(value, dtype=np.float64).ravel())
    return value


@dataclass(frozen=True)
class Settings:
    """Every result-deciding option of a GPDM (see the `gpdm.GPDM` docstring for each).

    Construction checks each value on its own; checks that need the data (``latent_dim``
    against D) happen in `Settings.resolve`.
    """

    latent_dim: int = 3
    dynamics: str | None = "linear+rbf"
    order: int = 1
    velocity: bool = False
    dt: float = 1.0
    ard: bool = False
    inducing: int | None = None
    sparse_method: str | None = None
    learning: str | None = None
    balance: float | str | None = None
    fix_dynamics: bool | tuple[float, ...] | None = None
    w_prior_variance: float | None = 1e6
    fix_beta1: bool = True
    hyper_bounds: tuple[float, float] = (1e-6, 1e6)
    alpha_init: tuple[float, ...] | None = None
    beta_init: tuple[float, ...] | None = None
    w_update: str = "gradient"
    w_every: int = 10
    init: str = "pca"
    back_constraint: str | None = None
    constant_channels: str | None = None
    seed: int = 0
    max_iter: int | None = None
    ftol: float | None = None
    gtol: float = 1e-6
    two_stage_gaps: bool | str = "auto"
    two_stage_samples: int = TWO_STAGE_SAMPLES
    two_stage_iterations: int = TWO_STAGE_ITERATIONS
    dynamics_floor: float = DYNAMICS_FLOOR
    map_floor: float = MAP_FLOOR
    dynamics_choice: str | None = None

    def __post_init__(self) -> None:
        for name in ("fix_dynamics", "alpha_init", "beta_init", "hyper_bounds"):
            object.__setattr__(self, name, _optional_tuple(getattr(self, name)))
        check_count(self.latent_dim, "latent_dim")
        kernel = self.kernel
        for name in ("velocity", "ard", "fix_beta1"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise InputError(f"{name}: expected True or False, got {getattr(self, name)!r}")
        positive_float(self.dt, "dt", "a positive time step")
        check_w_prior(self.w_prior_variance)
        if len(self.hyper_bounds) != 2:
            raise InputError(f"hyper_bounds: expected (low, high), got {self.hyper_bounds!r}")
        low, high = (positive_float(v, "hyper_bounds") for v in self.hyper_bounds)
        if not (HYPER_RANGE[0] <= low < high <= HYPER_RANGE[1]):
            raise InputError(
                f"hyper_bounds: expected (low, high) with {HYPER_RANGE[0]:g} <= low < high <= "
                f"{HYPER_RANGE[1]:g} (beyond, the kernels overflow), got {(low, high)}"
            )
        if self.beta_init is not None:
            positive_vector(self.beta_init, 3, "beta_init", ("β1", "β2", "β3"))
        if self.alpha_init is not None and kernel is not None:
            positive_vector(self.alpha_init, kernel.n_alpha, "alpha_init", kernel.param_names)
        check_choice(self.w_update, W_UPDATES, "w_update")
        check_choice(self.init, INITS, "init")
        if self.back_constraint is not None:
            check_choice(self.back_constraint, BACK_CONSTRAINTS, "back_constraint")
        if self.constant_channels is not None:
            check_choice(self.constant_channels, CONSTANT_CHANNELS, "constant_channels")
        if self.dynamics_choice is not None:
            check_choice(self.dynamics_choice, DYNAMICS_CHOICES, "dynamics_choice")
        check_count(self.w_every, "w_every")
        check_count(self.seed, "seed", least=0)
        if self.max_iter is not None:
            check_count(self.max_iter, "max_iter")
        if self.ftol is not None:
            positive_float(self.ftol, "ftol")
        positive_float(self.gtol, "gtol")
        check_count(self.two_stage_samples, "two_stage_samples", least=2)
        check_count(self.two_stage_iterations, "two_stage_iterations")
        positive_float(self.dynamics_floor, "dynamics_floor", "a positive fraction of a step")
        positive_float(self.map_floor, "map_floor", "a positive fraction of the signal")
        if self.two_stage_gaps not in (True, False, "auto"):
            raise InputError(
                f"two_stage_gaps: expected True, False or 'auto', got {self.two_stage_gaps!r}"
            )
        method = self._learning_parts()[0]  # checks learning, balance and fix_dynamics together
        if self.inducing is not None and self.sparse_method is None:  # stored as resolved
            object.__setattr__(self, "sparse_method", _default_sparse_method(method))
        if self.sparse_method is not None:
            check_choice(self.sparse_method, SPARSE_METHODS, "sparse_method")
            if self.inducing is None:
                raise InputError(
                    f"sparse_method={self.sparse_method!r}: applies to a sparse model; give "
                    "inducing=M too, or leave sparse_method out"
                )
        if self.inducing is not None:
            check_count(self.inducing, "inducing")
            if method == "two_stage" or self.w_update == "closed_form":
                what = "learning='two_stage'" if method == "two_stage" else "w_update='closed_form'"
                raise InputError(
                    f"inducing={self.inducing}: a sparse model does not support {what} yet; "
                    "use inducing=None (the exact model) or another setting"
                )

    # ------------------------------------------------------------- derived values

    @property
    def kernel(self) -> DynamicsKernel | None:
        """The dynamics kernel, or None for the GPLVM (``dynamics=None``)."""
        return make_kernel(self.dynamics, self.order, self.ard)

    @property
    def sparse(self) -> str:
        """The objective of a sparse model's GP terms (the default for an exact model, where
        it is not used)."""
        return self.sparse_method or _default_sparse_method(self.method)

    @property
    def max_iterations(self) -> int:
        """The most L-BFGS iterations of a fit: ``max_iter``, or the learning's default."""
        if self.max_iter is not None:
            return self.max_iter
        return WELL_POSED_MAX_ITER if self.method == "well_posed" else MAX_ITER

    @property
    def latent_constraint(self) -> str:
        """The back-constraint of a fit: ``back_constraint``, or the learning's default."""
        if self.back_constraint is not None:
            return self.back_constraint
        return "linear" if self.method == "well_posed" else "none"

    @property
    def omits_constant(self) -> bool:
        """Whether constant channels stay out of the map term: ``constant_channels``, or the
        learning's default (``"omit"`` for ``"well_posed"`` and ``"two_stage"``; the published
        learnings ``"map"``, ``"balanced"`` and ``"fixed"`` count every channel, as the
        reference implementation)."""
        if self.constant_channels is not None:
            return self.constant_channels == "omit"
        return self.method in ("well_posed", "two_stage")

    @property
    def candidates(self) -> tuple[str, ...]:
        """The ``dynamics_choice`` candidates a fit tries, in order (`gpdm.choice`): under
        ``"well_posed"`` with first-order linear+RBF dynamics (where `HELD_ALPHA` is defined),
        all of `HELD_ALPHA` for ``"auto"`` (the default) or the one named; else
        ``("learned",)`` (α as the learning treats it)."""
        choice = self.dynamics_choice or "auto"
        if self.method != "well_posed" or not self._holds_tpami_kernel():
            return ("learned",)
        return tuple(HELD_ALPHA) if choice == "auto" else (choice,)

    def _holds_tpami_kernel(self) -> bool:
        kernel = self.kernel
        return kernel is not None and kernel.name == "linear+rbf" and kernel.n_alpha == 4

    @property
    def method(self) -> str:
        """The learning method, ``learning`` or the one the options imply (module docstring)."""
        return self._learning_parts()[0]

    def _learning_parts(self) -> tuple[str, float | str, tuple[float, ...] | None]:
        """``(method, balance, held α or None)`` after the rules of the module docstring."""
        given_fixed = self.fix_dynamics not in (None, False)
        given_balance = self.balance is not None and not (
            not isinstance(self.balance, str) and _is_one(self.balance)
        )
        method = self.learning
        if method is None:
            method = "fixed" if given_fixed else "balanced" if given_balance else DEFAULT_LEARNING
        check_choice(method, LEARNINGS, "learning")
        kernel = self.kernel
        if kernel is None and method in ("fixed", "two_stage"):
            raise InputError(
                f"learning={method!r}: a model without dynamics (dynamics=None, the GPLVM) has "
                "no dynamics hyperparameters to hold or estimate; use learning='map' or give "
                "dynamics"
            )
        if given_balance and method != "balanced":
            raise InputError(
                f"balance={self.balance!r} belongs to learning='balanced', not {method!r}; "
                "drop balance or set learning='balanced'"
            )
        em_options = (self.two_stage_samples, self.two_stage_iterations) != (
            TWO_STAGE_SAMPLES,
            TWO_STAGE_ITERATIONS,
        )
        if em_options and method != "two_stage":
            raise InputError(
                f"two_stage_samples and two_stage_iterations belong to learning='two_stage', "
                f"not {method!r}; leave them at their defaults or set learning='two_stage'"
            )
        if (self.dynamics_floor, self.map_floor) != (DYNAMICS_FLOOR, MAP_FLOOR) and (
            method != "well_posed"
        ):
            raise InputError(
                f"dynamics_floor and map_floor belong to learning='well_posed', not {method!r}; "
                "leave them at their defaults or set learning='well_posed'"
            )
        if self.back_constraint == "linear" and method == "two_stage":
            raise InputError(
                "back_constraint='linear' does not go with learning='two_stage', whose HMC "
                "samples every latent point freely; leave back_constraint unset or use another "
                "learning"
            )
        if self.dynamics_choice is not None and method != "well_posed":
            raise InputError(
                f"dynamics_choice belongs to learning='well_posed', not {method!r}; drop "
                "dynamics_choice or set learning='well_posed'"
            )
        if HELD_ALPHA.get(self.dynamics_choice) and not self._holds_tpami_kernel():
            raise InputError(
                f"dynamics_choice={self.dynamics_choice!r} holds α at values defined for "
                "first-order linear+RBF "
                f"dynamics, not {self.dynamics!r} (order {self.order}{', ard' if self.ard else ''}"
                "); use dynamics_choice='learned', or learning='fixed' with fix_dynamics"
            )
        if given_fixed and method != "fixed":
            raise InputError(
                f"fix_dynamics belongs to learning='fixed', not {method!r}; drop fix_dynamics "
                "or set learning='fixed'"
            )
        balance: float | str = 1.0
        if method == "balanced":
            balance = "auto" if self.balance is None else self.balance
            if not isinstance(balance, str):
                positive_float(balance, "balance", "a positive number or 'auto'")
            elif balance != "auto":
                raise InputError(f"balance: expected a positive number or 'auto', got {balance!r}")
        held = None
        if method == "fixed":
            held = self._held_alpha(kernel)
        elif method == "well_posed" and HELD_ALPHA.get(self.dynamics_choice):
            held = HELD_ALPHA[self.dynamics_choice]
        return method, balance, held

    def _held_alpha(self, kernel: DynamicsKernel) -> tuple[float, ...]:
        if isinstance(self.fix_dynamics, tuple):
            values = self.fix_dynamics
            name = "fix_dynamics"
        elif self.fix_dynamics is True:
            values = self.alpha_init or kernel.default_alpha()
            name = "alpha_init"
        elif kernel.name == "linear+rbf" and kernel.n_alpha == len(TPAMI_ALPHA):
            values, name = TPAMI_ALPHA, "fix_dynamics"
        else:
            raise InputError(
                f"learning='fixed': TPAMI's fixed values are for first-order linear+RBF "
                f"dynamics; for {kernel.name!r} (order {kernel.order}) give "
                f"fix_dynamics=({', '.join(kernel.param_names)})"
            )
        return tuple(positive_vector(values, kernel.n_alpha, name, kernel.param_names))

    def resolve(self, D: int) -> Resolved:
        """The numbers a fit on ``D``-channel data uses: balance factor, initial α and β."""
        if not 1 <= self.latent_dim < D:
            raise InputError(
                f"latent_dim: expected 1 <= latent_dim < D = {D} (the number of channels), "
                f"got {self.latent_dim}; a latent space is only useful when smaller than the data"
            )
        method, balance, held = self._learning_parts()
        kernel = self.kernel
        beta = np.asarray(DEFAULT_BETA if self.beta_init is None else self.beta_init, float)
        if kernel is None:
            alpha = np.ones(0)
        elif held is not None:
            alpha = np.asarray(held)
        else:
            alpha = np.asarray(self.alpha_init or kernel.default_alpha(), dtype=np.float64)
        return Resolved(
            method=method,
            balance=resolve_balance(balance, D, self.latent_dim),
            alpha0=alpha,
            beta0=beta,
            free_alpha=kernel is not None and held is None,
            free_beta=(not self.fix_beta1, True, True),
            standardize=method != "map",
            ftol=self.ftol or (WELL_POSED_FTOL if method == "well_posed" else FTOL),
            max_iter=self.max_iterations,
            back_constraint=self.latent_constraint,
        )

    # ------------------------------------------------------------- changes and files

    def replace(self, **changes) -> Settings:
        """A copy with some settings changed (checked again)."""
        return dataclasses.replace(self, **changes)

    def to_json(self) -> dict:
        """The settings as JSON values (tuples become lists), ``learning`` as resolved (the
        default learning may change between versions; a file says which one it learned)."""
        out = {f.name: _jsonable(getattr(self, f.name)) for f in fields(self)}
        out["learning"] = self.method
        return out

    @classmethod
    def from_json(cls, data: dict) -> Settings:
        """Settings from `to_json`'s dict; missing names take their defaults.

        Unknown names are an error. Model files of format 1 and 2 stored only the model
        settings of their time (no learning, bounds or tolerances): those load with the
        defaults of today, and ``learning`` follows from their ``balance`` and
        ``fix_dynamics`` as for ``learning=None``; ``fix_dynamics=False`` meant "learn α".
        Sparse models saved before ``sparse_method`` existed learned with Titsias's bound.
        Files that stored ``learning`` as None were written when the default learning was
        ``"map"``, and load as such; files without ``back_constraint`` learned free latents, and
        files without ``constant_channels`` counted every channel, and well-posed files without
        ``dynamics_choice`` learned α.
        """
        if not isinstance(data, dict):
            raise InputError(f"settings: expected a JSON object, got {type(data).__name__}")
        values = dict(data)
        if values.get("fix_dynamics") is False:
            values["fix_dynamics"] = None
        if values.get("learning") is None:  # written before ``learning`` was stored resolved
            values["learning"] = _learning_before_well_posed(values)
        if "back_constraint" not in values:  # written before it existed: free latents
            values["back_constraint"] = "none"
        if "constant_channels" not in values:  # written before it existed: every channel
            values["constant_channels"] = "keep"
        if "dynamics_choice" not in values and values.get("learning") == "well_posed":
            values["dynamics_choice"] = "learned"  # written before the choice: α learned
        if values.get("inducing") is not None and "sparse_method" not in values:
            values["sparse_method"] = "vfe"
        return settings_from(values)


@dataclass(frozen=True)
class Resolved:
    """What `Settings.resolve` gives a fit.

    Attributes:
        method: the learning method; balance: the factor ``b`` on the dynamics term;
        alpha0, beta0: initial (or held) hyperparameters, paper order;
        free_alpha: α is learned; free_beta: which of (β1, β2, β3) are learned;
        standardize: learn on the data divided by one scale (`gpdm.fit.learn`): every
            learning but ``"map"``, which is the NIPS paper's objective in the data's units.
        ftol: L-BFGS-B's relative-decrease tolerance (``ftol``, or the learning's default).
        max_iter: the most L-BFGS iterations (``max_iter``, or the learning's default).
        back_constraint: ``back_constraint``, or the learning's default (``"linear"`` for
            ``"well_posed"``, else ``"none"``).
    """

    method: str
    balance: float
    alpha0: np.ndarray
    beta0: np.ndarray
    free_alpha: bool
    free_beta: tuple[bool, bool, bool]
    standardize: bool
    ftol: float
    max_iter: int
    back_constraint: str


def _default_sparse_method(method: str) -> str:
    return WELL_POSED_SPARSE_METHOD if method == "well_posed" else DEFAULT_SPARSE_METHOD


def _learning_before_well_posed(values: dict) -> str:
    """The learning that ``learning=None`` meant while the default was ``"map"``."""
    if values.get("fix_dynamics") not in (None, False):
        return "fixed"
    balance = values.get("balance")
    if balance is not None and (isinstance(balance, str) or not _is_one(balance)):
        return "balanced"
    return "map"


def _is_one(value) -> bool:
    try:
        return float(value) == 1.0
    except (TypeError, ValueError):
        return False


def _jsonable(value):
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


#: the setting names, in order: the constructor's keywords and the model files' keys
NAMES: tuple[str, ...] = tuple(f.name for f in fields(Settings))


def settings_from(values: dict) -> Settings:
    """`Settings` from a dict of names, raising `InputError` for an unknown name."""
    unknown = sorted(set(values) - set(NAMES))
    if unknown:
        raise InputError(
            f"unknown setting(s) {', '.join(map(repr, unknown))}; expected some of "
            f"{', '.join(NAMES)}"
        )
    return Settings(**values)
