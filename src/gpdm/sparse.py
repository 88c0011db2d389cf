"""Inducing-point GPs: Titsias's collapsed bound, DTC, and their predictor, in JAX alone.

For a GP term of the GPDM with inputs ``F (n, w)``, targets ``T (n, m)`` (columns independent
under one kernel ``k``), noise variance ``σ²`` and ``M`` inducing inputs ``U (M, w)``, let
``Q = K_fu K_uu⁻¹ K_uf``. The bound (Titsias 2009, Eq. 9, for ``m`` columns)

    V = m/2 [n ln 2π + ln|Q + σ² I|] + ½ tr((Q + σ² I)⁻¹ T Tᵀ) + m/(2σ²) (tr K_ff - tr Q)

is at least ``-ln N(T | 0, (K_ff + σ² I) ⊗ I_m)`` and equals it when ``U = F`` (then
``Q = K_ff``). With ``L Lᵀ = K_uu``, ``A = L⁻¹ K_uf / σ`` and ``L_B L_Bᵀ = B = I + A Aᵀ``:

    ln|Q + σ² I| = n ln σ² + 2 Σ ln diag L_B,     tr Q = σ² ‖A‖²,
    tr((Q + σ² I)⁻¹ T Tᵀ) = ‖T‖²/σ² - ‖c‖²,       c = L_B⁻¹ A T / σ,

so a value costs ``O(n M² + n M m)`` time and ``O(n M)`` memory; no ``n × n`` matrix is formed.
Its posterior predicts at new inputs with mean ``k(z, U) a``, ``a = L⁻ᵀ L_B⁻ᵀ c``, and variance
``k(z, z) - k(z, U) C k(U, z)``, ``C = K_uu⁻¹ - (K_uu + K_uf K_fu / σ²)⁻¹ = L⁻ᵀ (I - B⁻¹) L⁻¹``:
the form of the exact GP's ``K⁻¹ T`` and ``K⁻¹`` (`gpdm.predict.GPCache`), which it equals for
``U = F``.

DTC (``method="dtc"``) is ``-ln N(T | 0, (Q + σ² I) ⊗ I_m)``: ``V`` without its trace
term, so at most ``V`` and not a bound; exact in the limit as well (there ``tr Q = tr K_ff``);
its predictor is the same. The default, `DEFAULT_SPARSE_METHOD`, is DTC, chosen by measurement
(docs/sparse.md): under MAP learning the trace term lets the map's noise go to zero once its
kernel is wide enough for ``Q ≈ K_ff``, and the fills of new sequences were then 5-20 times
worse than the exact model's at M ≤ 64 (DTC: within 3% at M = 64); under balanced learning the
two were within a few percent of each other. Under the well-posed learning (`gpdm.priors`, the
default learning) the order turns: its noise floors keep the bound from that degeneracy, DTC's
value falls far below the exact objective, and Titsias's bound fills better (TPAMI's Table 2:
41.43 against DTC's 68.49 at M = 128, 69.71 against 76.52 at M = 64), so a sparse model's
default method is ``"vfe"`` there (`gpdm.settings`). FITC was not measured.

``K_uu`` is singular to rounding whenever inducing inputs lie close compared with the kernel's
width, so it always carries a jitter of `JITTER_FLOOR` times its mean diagonal: constant, so
the bound stays smooth (a jitter added only when the factorisation fails makes it jump, and
L-BFGS then stops early), and small enough that the bound is still exact in the limit to
1e-8 (tested). Inducing inputs that nearly coincide need more: the factorisation then adds a
jitter to its diagonal, tenfold from ``1e-10`` up to ``1e-6`` times its mean diagonal (as
`gpdm.linalg` does for the exact kernels), and reports it; beyond that the value is ``+inf``.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular

from .linalg import LN2PI, cholesky

#: the jitter K_uu always carries, in units of its mean diagonal (module docstring)
JITTER_FLOOR = 1e-10
#: the objectives a sparse model can learn with (`sparse_nll`), and the default under the
#: MAP-type learnings (the well-posed learning's is in `gpdm.settings`)
SPARSE_METHODS = ("vfe", "dtc")
DEFAULT_SPARSE_METHOD = "dtc"


def _factors(K_uu, K_uf, noise, T):
    """``(L⁻¹, A, L_B, c, jitter)`` of the module docstring. ``A = L⁻¹ K_uf / σ`` is a matrix
    product with the explicit ``L⁻¹`` (``M × M``), twice as fast under autodiff as a
    triangular solve with ``n`` right-hand sides."""
    eye = jnp.eye(K_uu.shape[0], dtype=K_uu.dtype)
    L, jitter = cholesky(K_uu + (JITTER_FLOOR * jnp.mean(jnp.diag(K_uu))) * eye)
    L_inv = solve_triangular(L, eye, lower=True)
    A = (L_inv @ K_uf) / jnp.sqrt(noise)
    L_B = jnp.linalg.cholesky(eye + A @ A.T)
    c = solve_triangular(L_B, A @ T, lower=True) / jnp.sqrt(noise)
    return L_inv, A, L_B, c, jitter


def sparse_nll(
    K_uu: jnp.ndarray,
    K_uf: jnp.ndarray,
    trace_ff: jnp.ndarray,
    noise: jnp.ndarray,
    T: jnp.ndarray,
    method: str = DEFAULT_SPARSE_METHOD,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """``(V, jitter)``: the bound of the module docstring (``method="vfe"``), or DTC's
    ``-ln N(T | 0, (Q + σ² I) ⊗ I_m)``, the same without the trace term (``"dtc"``).

    Args:
        K_uu: noise-free kernel of the inducing inputs ``(M, M)``.
        K_uf: their cross-kernel with the inputs ``(M, n)``.
        trace_ff: ``tr K_ff``, the sum of the noise-free kernel's diagonal over the inputs.
        noise: the noise variance ``σ²``.
        T: targets ``(n, m)``.
        method: ``"vfe"`` or ``"dtc"`` (`SPARSE_METHODS`).
    """
    n, m = T.shape
    _, A, L_B, c, jitter = _factors(K_uu, K_uf, noise, T)
    logdet = n * jnp.log(noise) + 2.0 * jnp.sum(jnp.log(jnp.diag(L_B)))
    quad = jnp.sum(T * T) / noise - jnp.sum(c * c)
    value = 0.5 * m * (n * LN2PI + logdet) + 0.5 * quad
    if method == "vfe":
        value = value + 0.5 * m * (trace_ff - noise * jnp.sum(A * A)) / noise
    return jnp.where(jnp.isfinite(jitter) & jnp.isfinite(value), value, jnp.inf), jitter


def posterior(
    K_uu: jnp.ndarray, K_uf: jnp.ndarray, noise: jnp.ndarray, T: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """``(C (M, M), a (M, m), jitter)``: the predictor of the module docstring."""
    L_inv, _, L_B, c, jitter = _factors(K_uu, K_uf, noise, T)
    a = L_inv.T @ solve_triangular(L_B.T, c, lower=False)
    B_half = solve_triangular(L_B, L_inv, lower=True)  # L_B⁻¹ L⁻¹
    C = L_inv.T @ L_inv - B_half.T @ B_half
    return 0.5 * (C + C.T), a, jitter
