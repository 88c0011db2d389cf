"""Initial latent points: whitened PCA, as the reference implementation, or seeded noise."""

from __future__ import annotations

import numpy as np

from .errors import InputError


def pca_latents(Y: np.ndarray, latent_dim: int) -> np.ndarray:
    """Whitened PCA coordinates ``X = Y U diag(1/√λ)``, shape ``(N, latent_dim)``.

    ``Y (N, D)`` is centred; ``(λ, U)`` are the top eigenpairs of the sample covariance
    ``YᵀY / (N - 1)``, so each latent column has unit sample variance. Each eigenvector's sign
    is fixed so that its largest-magnitude entry is positive (LAPACK builds differ otherwise).
    """
    N = Y.shape[0]
    lam, U = np.linalg.eigh(Y.T @ Y / (N - 1))
    lam, U = lam[::-1], U[:, ::-1]
    rank = int(np.sum(lam > 1e-12 * max(lam[0], 1e-300)))
    if rank < latent_dim:
        raise InputError(
            f"latent_dim: the data vary in only {rank} independent direction(s) (of "
            f"{Y.shape[1]} channels, {N} frames), fewer than latent_dim = {latent_dim}; use "
            f"latent_dim <= {rank}"
        )
    lam, U = lam[:latent_dim], U[:, :latent_dim]
    U = U * np.sign(U[np.argmax(np.abs(U), axis=0), np.arange(latent_dim)])
    return Y @ U / np.sqrt(lam)


def span_basis(Y: np.ndarray) -> np.ndarray:
    """An orthonormal basis ``U (N, r)`` of the span of the columns of centred poses ``Y (N, D)``
    (the left singular vectors with singular values above ``1e-6`` of the largest, the
    tolerance of `pca_latents`). Latent points ``X = U C`` are linear functions of the poses,
    ``X = Y B``: the linear back-constraint (Lawrence & Quiñonero-Candela 2006), under which
    frames with nearly the same pose get nearly the same latent point."""
    U, sv, _ = np.linalg.svd(Y, full_matrices=False)
    return U[:, sv > 1e-6 * sv[0]]


def random_latents(n_frames: int, latent_dim: int, seed: int) -> np.ndarray:
    """Standard normal latent points ``(n_frames, latent_dim)`` from ``seed``."""
    return np.random.default_rng(seed).standard_normal((n_frames, latent_dim))


def interpolate_in_time(X: np.ndarray, missing: np.ndarray) -> np.ndarray:
    """Fill the rows of ``X (T, d)`` at ``missing`` frames by cubic-spline interpolation in time.

    The spline runs through the observed rows (a not-a-knot cubic; linear for two observed
    frames); frames before the first or after the last observed one take its value, since a
    cubic extrapolated over a long edge gap runs away. Observed rows are returned unchanged.
    """
    from scipy.interpolate import CubicSpline

    t_obs = np.flatnonzero(~missing)
    out = np.array(X, dtype=np.float64)
    t_miss = np.flatnonzero(missing)
    if t_miss.size == 0:
        return out
    if t_obs.size == 1:
        out[t_miss] = X[t_obs[0]]
        return out
    inside = t_miss[(t_miss > t_obs[0]) & (t_miss < t_obs[-1])]
    if inside.size:
        out[inside] = CubicSpline(t_obs, X[t_obs], axis=0)(inside)
    out[t_miss[t_miss < t_obs[0]]] = X[t_obs[0]]
    out[t_miss[t_miss > t_obs[-1]]] = X[t_obs[-1]]
    return out


def gaps(mask: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs ``[a, b)`` of True in a boolean mask (the gaps of missing frames)."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=int), [0]]))
    return [
        (int(a), int(b)) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1))
    ]
