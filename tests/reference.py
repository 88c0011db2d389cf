"""Readers for the original implementation's reference values (../shared/reference)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import gpdm

#: the reference's model tags → (dynamics, order, velocity)
SETTINGS = {
    "205": ("linear+rbf", 1, False),
    "201": ("rbf", 1, False),
    "202": ("linear", 1, False),
    "015": ("linear+rbf", 2, True),
    "011": ("rbf", 2, True),
    "012": ("linear", 2, True),
}


def load(path: Path) -> np.ndarray:
    """A reference CSV as a float64 array (1-D for one-line files)."""
    arr = np.loadtxt(path, delimiter=",", ndmin=2)
    return arr[0] if arr.shape[0] == 1 else arr


def alpha_to_paper(dynamics: str, thetad: np.ndarray) -> np.ndarray:
    """The reference's θd order ↔ the paper's α order (its README, "Parameter order").

    Each permutation is its own inverse, so this maps both ways.
    """
    if dynamics == "linear+rbf":
        return thetad[[2, 1, 0, 3]]
    if dynamics == "rbf":
        return thetad[[1, 0, 2]]
    return thetad


def beta_to_paper(theta: np.ndarray) -> np.ndarray:
    """θ = [β2, β1, β3] → β = (β1, β2, β3)."""
    return theta[[1, 0, 2]]


def unpack_params(params: np.ndarray, N: int, d: int, dynamics: str):
    """``params_<tag>.csv`` → (X (N, d), α paper order, β paper order)."""
    X = params[: N * d].reshape(d, N).T
    theta = np.exp(params[N * d : N * d + 3])
    thetad = np.exp(params[N * d + 3 :])
    return X, alpha_to_paper(dynamics, thetad), beta_to_paper(theta)


def fitted_model(walk130: Path, tag: str) -> gpdm.GPDM:
    """The reference's learned model ``walk130/fit-<tag>`` as a GPDM (``from_state``).

    The poses are ``init/Y.csv + init/Ymean.csv`` in data units, centred by ``fit-<tag>/Ymean``.
    """
    dynamics, order, velocity = SETTINGS[tag]
    fit = walk130 / f"fit-{tag}"
    Y = load(walk130 / "init" / "Y.csv") + load(walk130 / "init" / "Ymean.csv")
    return gpdm.GPDM.from_state(
        Y,
        load(fit / "X.csv"),
        alpha_to_paper(dynamics, load(fit / "thetad.csv")),
        beta_to_paper(load(fit / "theta.csv")),
        load(fit / "w.csv"),
        mean=load(fit / "Ymean.csv"),
        dynamics=dynamics,
        order=order,
        velocity=velocity,
        learning="map",  # the reference implementation's
    )
