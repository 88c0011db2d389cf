"""The Gaussian-process data term and its gradient, with the factorisation done by LAPACK.

Both halves of the GPDM objective have the form of a zero-mean matrix-normal density,

    -ln N(Z | 0, K ⊗ I_m) = n m/2 ln 2π + m/2 ln|K| + ½ tr(K⁻¹ Z Zᵀ),      K (n, n), Z (n, m)

(Eqs. 5 and 9 of the paper). Its gradient needs the full ``K⁻¹``:

    ∂/∂K = ½ (m K⁻¹ - K⁻¹ Z Zᵀ K⁻¹),      ∂/∂Z = K⁻¹ Z.

JAX has no inverse-from-Cholesky routine, and building ``K⁻¹`` from triangular solves costs
about three times the flops of LAPACK's ``potrf`` + ``potri``. So on a CPU the factorisation
runs on the host through scipy's LAPACK (a ``pure_callback``), and the gradient is a
hand-written VJP; everything around it (the kernels and their derivatives) stays in JAX. When
JAX's default device is a GPU the same values come from JAX's own Cholesky factorisation and
triangular solves (`cholesky`; no host round trip), with the same VJP; both paths agree to
rounding (tested on CPU).

Cholesky failures are handled on purpose: the factorisation retries with a jitter on the
diagonal, growing tenfold from ``1e-10`` up to ``1e-6`` times the mean diagonal, and reports
the jitter it used. If even that fails (or ``K`` is not finite) the value is ``+inf`` and the
gradient NaN, so an optimiser's line search backs off and a direct caller can raise.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

JITTER_START = 1e-10
JITTER_MAX = 1e-6
LN2PI = math.log(2 * math.pi)


class CholeskyError(np.linalg.LinAlgError):
    """A kernel matrix could not be factorised, even with the largest allowed jitter."""


class JitterWarning(RuntimeWarning):
    """A kernel matrix needed a diagonal jitter to be factorised."""


def _host_inverse(K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``([ln|K|, jitter], U)`` for a symmetric positive definite ``K``, via potrf/potri.

    ``U`` holds the upper triangle of ``K⁻¹`` (zeros below), C-ordered. LAPACK works on
    Fortran-ordered arrays; since ``K`` is symmetric, its transpose view is used in and out,
    so no matrix is transposed or copied in memory beyond what LAPACK itself needs.
    """
    from scipy.linalg import lapack  # on first use: importing scipy.linalg takes 0.4 s

    n = K.shape[0]
    KF = K.T  # Fortran-ordered view of the same (symmetric) matrix
    scale = float(np.mean(np.diag(K)))
    if not (np.isfinite(scale) and scale > 0):
        return _failed(n)
    jitter = 0.0
    while True:
        A = KF if jitter == 0.0 else np.asfortranarray(KF + jitter * np.eye(n))
        c, info = lapack.dpotrf(A, lower=1, clean=1)
        if info == 0:
            break
        jitter = JITTER_START * scale if jitter == 0.0 else 10.0 * jitter
        if jitter > JITTER_MAX * scale * (1 + 1e-9):
            return _failed(n)
    logdet = 2.0 * np.sum(np.log(np.diag(c)))
    inv, info = lapack.dpotri(c, lower=1, overwrite_c=1)
    if info != 0 or not np.isfinite(logdet):
        return _failed(n)
    return np.array([logdet, jitter]), inv.T  # lower triangle, Fortran → upper, C-ordered


def _failed(n: int) -> tuple[np.ndarray, np.ndarray]:
    """What `_host_inverse` returns for a matrix it cannot factorise (built only then: an
    ``(n, n)`` NaN array made on every call cost 0.18 ms of a 1.6 ms factorisation at n = 289)."""
    return np.array([np.inf, np.nan]), np.full((n, n), np.nan)


def _as_words(a: np.ndarray) -> np.ndarray:
    """float64 ``(...)`` → its bits as uint32 ``(..., 2)``, without a copy when contiguous.

    A callback's float64 arguments and results are cast to float32 when it runs on a thread
    where JAX's 64-bit mode is off (the mode is local to the calling thread), so they cross
    the host boundary as unsigned words, which pass unchanged.
    """
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a.view(np.uint32).reshape((*a.shape, 2))


def _from_words(u) -> np.ndarray:
    """Inverse of :func:`_as_words`."""
    u = np.ascontiguousarray(u, dtype=np.uint32)
    return u.view(np.float64).reshape(u.shape[:-1])


#: the jitters tried on a diagonal, in units of its mean (0, then JITTER_START up to JITTER_MAX)
_JITTERS = (
    0.0,
    *(JITTER_START * 10.0**k for k in range(round(math.log10(JITTER_MAX / JITTER_START)) + 1)),
)


def cholesky(K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(L, jitter)``: the lower Cholesky factor of ``K + jitter I``, in JAX alone, for the
    smallest jitter of the module docstring that makes it succeed (a NaN factor and
    ``jitter = inf`` when none does). Differentiable in ``K``; the jitter is chosen outside the
    gradient. ``K`` is factorised once when it needs no jitter (almost always); only a failed
    factorisation starts the search."""
    scale = jnp.mean(jnp.diag(K))
    jitters = scale * jnp.asarray(_JITTERS)
    eye = jnp.eye(K.shape[0], dtype=K.dtype)
    last = len(_JITTERS) - 1
    L0 = jnp.linalg.cholesky(K)

    def jittered(_):
        def fails(i):
            A = jax.lax.stop_gradient(K) + jitters[jnp.minimum(i, last)] * eye
            return ~jnp.all(jnp.isfinite(jnp.linalg.cholesky(A)))

        i = jax.lax.while_loop(lambda i: (i <= last) & fails(i), lambda i: i + 1, 1)
        jitter = jnp.where(i <= last, jitters[jnp.minimum(i, last)], jnp.inf)
        return jnp.linalg.cholesky(K + jnp.where(i <= last, jitter, 0.0) * eye), jitter

    L, jitter = jax.lax.cond(
        jnp.all(jnp.isfinite(L0)), lambda _: (L0, jnp.zeros((), K.dtype)), jittered, None
    )
    ok = jnp.isfinite(jitter) & jnp.isfinite(scale) & (scale > 0)
    return jnp.where(ok, L, jnp.nan), jnp.where(ok, jitter, jnp.inf)


def on_accelerator() -> bool:
    """Whether JAX's default device is a GPU (or TPU): there the factorisation runs in JAX
    (`cholesky`), not through a host callback to LAPACK, which would copy every kernel
    matrix to the host and back."""
    return jax.default_backend() != "cpu"


def _jax_logdet_inverse_upper(K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """`_logdet_inverse_upper` in JAX alone (the accelerator path)."""
    L, jitter = cholesky(K)
    logdet = jnp.where(jnp.isfinite(jitter), 2.0 * jnp.sum(jnp.log(jnp.diag(L))), jnp.inf)
    L_inv = jax.scipy.linalg.solve_triangular(L, jnp.eye(K.shape[0], dtype=K.dtype), lower=True)
    return logdet, jnp.triu(L_inv.T @ L_inv), jitter


def _logdet_inverse_upper(K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """``(ln|K|, U, jitter)``, ``U`` the upper triangle of ``K⁻¹`` (see `logdet_inverse`):
    by LAPACK on the host, or on an accelerator in JAX (`on_accelerator`).

    Under ``jax.vmap`` (the M-step of `gpdm.two_stage` maps over its samples) the host gets
    the whole batch in one callback and factorises its members in turn, rather than one
    callback per member (a tenth less time per evaluation of that M-step's map term on the
    walkers of `benchmarks/two_stage.py`).
    """
    if on_accelerator():
        return _jax_logdet_inverse_upper(K)
    n = K.shape[0]

    def host(words):
        K = _from_words(words)  # (n, n), or (..., n, n) for a batch
        members = [_host_inverse(k) for k in K.reshape(-1, n, n)]
        scalars = np.stack([m[0] for m in members]).reshape(*K.shape[:-2], 2)
        upper = np.stack([m[1] for m in members]).reshape(K.shape)
        return _as_words(scalars), _as_words(upper)

    shapes = (
        jax.ShapeDtypeStruct((2, 2), jnp.uint32),
        jax.ShapeDtypeStruct((n, n, 2), jnp.uint32),
    )
    words = jax.lax.bitcast_convert_type(K.astype(jnp.float64), jnp.uint32)
    scalars, upper = jax.pure_callback(host, shapes, words, vmap_method="expand_dims")
    scalars = jax.lax.bitcast_convert_type(scalars, jnp.float64)
    upper = jax.lax.bitcast_convert_type(upper, jnp.float64)
    return scalars[0], upper, scalars[1]


def _symmetric(U: jnp.ndarray) -> jnp.ndarray:
    """The symmetric matrix whose upper triangle is ``U``."""
    return U + U.T - jnp.diag(jnp.diag(U))


def logdet_inverse(K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """``(ln|K|, K⁻¹, jitter)`` for a symmetric positive definite ``K (n, n)``, under jit.

    ``jitter`` is the value added to the diagonal to make the Cholesky factorisation succeed
    (0 almost always); on failure ``ln|K| = +inf`` and ``K⁻¹`` is NaN.
    """
    logdet, U, jitter = _logdet_inverse_upper(K)
    return logdet, _symmetric(U), jitter


@jax.custom_vjp
def gaussian_nll(K: jnp.ndarray, Z: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(-ln N(Z | 0, K ⊗ I_m), jitter)`` for ``K (n, n)`` and ``Z (n, m)``; see module doc."""
    value, _, jitter = _nll_forward(K, Z)
    return value, jitter


def _nll_forward(K, Z):
    n, m = Z.shape
    logdet, U, jitter = _logdet_inverse_upper(K)
    # K⁻¹ Z from its upper triangle: (U + Uᵀ - diag U) Z, without forming K⁻¹
    A = U @ Z + U.T @ Z - jnp.diag(U)[:, None] * Z
    value = 0.5 * n * m * LN2PI + 0.5 * m * logdet + 0.5 * jnp.sum(Z * A)
    value = jnp.where(jnp.isfinite(logdet), value, jnp.inf)
    return value, (U, A), jitter


def _nll_fwd(K, Z):
    value, res, jitter = _nll_forward(K, Z)
    return (value, jitter), res


def _nll_bwd(res, cotangents):
    """Cotangent of ``K``, valid for symmetric ``K``: ``½ g (m (2U - diag U) - A Aᵀ)``.

    For a symmetric ``K`` only ``G + Gᵀ`` matters to the chain rule, so the upper triangle of
    ``m K⁻¹`` counted twice (its diagonal once) gives the same gradient as the full matrix.
    """
    U, A = res
    g = cotangents[0]
    m = A.shape[1]
    dK = (0.5 * g) * (m * (2.0 * U - jnp.diag(jnp.diag(U))) - A @ A.T)
    return dK, g * A


gaussian_nll.defvjp(_nll_fwd, _nll_bwd)
