"""Kernels of the GPDM, with hyperparameters in the paper's order.

Map kernel (Eq. 6), ``beta = (β1, β2, β3)``::

    k_Y(x, x') = β1 exp(-β2/2 ‖x - x'‖²) + δ(x, x') / β3

Dynamics kernels (``alpha`` in the paper's order), on the dynamics input ``z``:
``z = x_t`` for order 1, ``z = [x_t, x_{t-1}]`` (stacked, ``2d`` wide) for order 2.

=================  ==========================================================  =========
name               k_X(z, z')                                                  alpha
=================  ==========================================================  =========
``"rbf"``          α1 exp(-α2/2 ‖z - z'‖²) + δ/α3                              3
``"linear"``       α1 zᵀz' + δ/α2                                              2
``"linear+rbf"``   α1 exp(-α2/2 ‖z - z'‖²) + α3 zᵀz' + δ/α4   (Eq. 10)         4
=================  ==========================================================  =========

For order 2 the plain kernels use one width and one linear scale on the stacked input, as
the reference implementation does. With ``ard=True`` they follow Eq. 13 instead: separate
widths and linear scales for the ``x_t`` and ``x_{t-1}`` blocks, e.g. for ``"linear+rbf"``
``α1 exp(-α2/2 ‖x_t - x_τ‖² - α3/2 ‖x_{t-1} - x_{τ-1}‖²) + α4 x_tᵀx_τ + α5 x_{t-1}ᵀx_{τ-1}
+ δ/α6`` (six α's). The last α is always the noise precision.

All functions are pure JAX and take arrays of shape ``(n, width)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax.numpy as jnp

DYNAMICS_KERNELS = ("rbf", "linear", "linear+rbf")

#: default map hyperparameters (β1, β2, β3) of the reference implementation
DEFAULT_BETA = (1.0, 1.0, math.e)

#: TPAMI's fixed dynamics hyperparameters for ``"linear+rbf"`` (α1..α4), for ``fix_dynamics``
TPAMI_ALPHA = (0.009, 0.2, 0.001, 1e6)


def sq_dist(A: jnp.ndarray, B: jnp.ndarray) -> jnp.ndarray:
    """Squared Euclidean distances ``(n, m)`` between the rows of ``A (n, k)`` and ``B (m, k)``.

    Computed from differences, not from ``‖a‖² + ‖b‖² - 2aᵀb``, so it is exactly zero (and
    has a zero, finite gradient) for coincident points and never negative. The sum runs over
    the (few) coordinates one ``(n, m)`` slice at a time: XLA compiles that to vectorised loops,
    where a reduction over the last axis of an ``(n, m, k)`` array runs about twice as long
    (it dominates the gradient of a trajectory density in HMC).
    """
    out = jnp.zeros((A.shape[0], B.shape[0]), dtype=jnp.result_type(A, B))
    for k in range(A.shape[1]):
        diff = A[:, k, None] - B[None, :, k]
        out = out + diff * diff
    return out


def gemm_sq_dist(A: jnp.ndarray, B: jnp.ndarray) -> jnp.ndarray:
    """`sq_dist` as ``‖a‖² + ‖b‖² - 2aᵀb`` (one matrix product), clipped at 0.

    About twice as fast as `sq_dist` under autodiff for many points against a few (the sparse
    model's cross-kernels, `gpdm.sparse`), but off by rounding of order ``1e-16 ‖a‖ ‖b‖``, so
    not exactly zero for coincident points.
    """
    aa = jnp.sum(A * A, axis=1)[:, None]
    bb = jnp.sum(B * B, axis=1)[None, :]
    return jnp.maximum(aa + bb - 2.0 * (A @ B.T), 0.0)


def map_cross(X1: jnp.ndarray, X2: jnp.ndarray, beta: jnp.ndarray, dist=sq_dist) -> jnp.ndarray:
    """Noise-free map kernel ``β1 exp(-β2/2 ‖x - x'‖²)`` of Eq. 6, shape ``(n1, n2)``;
    ``dist`` computes the squared distances (`sq_dist`, or `gemm_sq_dist`)."""
    return beta[0] * jnp.exp(-0.5 * beta[1] * dist(X1, X2))


def map_gram(X: jnp.ndarray, beta: jnp.ndarray) -> jnp.ndarray:
    """Map kernel matrix ``K_Y (n, n)`` of Eq. 6, including the noise ``I / β3``."""
    return map_cross(X, X, beta) + jnp.eye(X.shape[0]) / beta[2]


@dataclass(frozen=True)
class DynamicsKernel:
    """One of the dynamics kernels of the module docstring.

    Attributes:
        name: ``"rbf"``, ``"linear"`` or ``"linear+rbf"``.
        order: 1 (input ``x_t``) or 2 (input ``[x_t, x_{t-1}]``).
        ard: for order 2, separate widths and linear scales per block (Eq. 13).
    """

    name: str
    order: int = 1
    ard: bool = False

    @property
    def n_blocks(self) -> int:
        """Number of blocks with their own width / linear scale (1, or 2 for Eq. 13)."""
        return 2 if (self.ard and self.order == 2) else 1

    @property
    def param_names(self) -> tuple[str, ...]:
        """Meaning of each α, in the paper's order."""
        b = self.n_blocks
        suffix = ("",) if b == 1 else (" (x_t)", " (x_t-1)")
        names: list[str] = []
        if "rbf" in self.name:
            names.append("rbf scale")
            names += [f"rbf inverse width{s}" for s in suffix]
        if "linear" in self.name:
            names += [f"linear scale{s}" for s in suffix]
        names.append("noise precision")
        return tuple(names)

    @property
    def n_alpha(self) -> int:
        """Number of hyperparameters α."""
        return len(self.param_names)

    def default_alpha(self) -> tuple[float, ...]:
        """The reference implementation's initial α (RBF scale 0.1, width 1, linear 0.9, e)."""
        b = self.n_blocks
        out: list[float] = []
        if "rbf" in self.name:
            out += [0.1] + [1.0] * b
        if "linear" in self.name:
            out += [0.9] * b
        out.append(math.e)
        return tuple(out)

    def cross(self, Z1: jnp.ndarray, Z2: jnp.ndarray, alpha: jnp.ndarray, dist=sq_dist):
        """Noise-free kernel ``(n1, n2)`` between dynamics inputs ``Z1 (n1, w)`` and
        ``Z2 (n2, w)``; ``dist`` computes the squared distances (`sq_dist`, `gemm_sq_dist`)."""
        b = self.n_blocks
        d = Z1.shape[1] // b
        blocks1 = [Z1[:, i * d : (i + 1) * d] for i in range(b)]
        blocks2 = [Z2[:, i * d : (i + 1) * d] for i in range(b)]
        K = 0.0
        i = 0
        if "rbf" in self.name:
            scale, widths = alpha[0], alpha[1 : 1 + b]
            i = 1 + b
            expo = sum(widths[j] * dist(blocks1[j], blocks2[j]) for j in range(b))
            K = scale * jnp.exp(-0.5 * expo)
        if "linear" in self.name:
            K = K + sum(alpha[i + j] * (blocks1[j] @ blocks2[j].T) for j in range(b))
        return K

    def diag(self, Z: jnp.ndarray, alpha: jnp.ndarray) -> jnp.ndarray:
        """The noise-free kernel's diagonal ``k(z_i, z_i)`` ``(n,)`` at inputs ``Z (n, w)``."""
        b = self.n_blocks
        d = Z.shape[1] // b
        out = jnp.zeros(Z.shape[0], dtype=Z.dtype)
        i = 0
        if "rbf" in self.name:
            out, i = out + alpha[0], 1 + b
        if "linear" in self.name:
            blocks = [Z[:, j * d : (j + 1) * d] for j in range(b)]
            out = out + sum(alpha[i + j] * jnp.sum(blocks[j] ** 2, axis=1) for j in range(b))
        return out

    def gram(self, Z: jnp.ndarray, alpha: jnp.ndarray) -> jnp.ndarray:
        """Dynamics kernel matrix ``K_X (n, n)``, including the noise ``I / α_last``."""
        return self.cross(Z, Z, alpha) + jnp.eye(Z.shape[0]) / alpha[-1]
