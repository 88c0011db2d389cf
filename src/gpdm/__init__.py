"""gpdm: Gaussian Process Dynamical Models (Wang, Fleet & Hertzmann, NIPS 2005).

A GPDM learns, from a few high-dimensional sequences, a low-dimensional latent space with
nonlinear Gaussian-process dynamics and a Gaussian-process map back to the observations, with
the parameters of both mappings marginalised out.
"""

import importlib

from . import interrupts  # noqa: F401  first of all: its start-up signal handler precedes JAX

# isort: split
from . import datasets, io, mocap
from .errors import InputError, NotFittedError
from .linalg import CholeskyError, JitterWarning
from .model import GPDM
from .objective import neg_log_posterior
from .search import SearchResult, fit_each, search
from .settings import Settings
from .version import __version__


def __getattr__(name: str):
    """``gpdm.plots`` on first use, so that ``import gpdm`` does not import matplotlib."""
    if name == "plots":
        return importlib.import_module(".plots", __name__)
    raise AttributeError(f"module 'gpdm' has no attribute {name!r}")


__all__ = [
    "GPDM",
    "CholeskyError",
    "InputError",
    "JitterWarning",
    "NotFittedError",
    "SearchResult",
    "Settings",
    "__version__",
    "datasets",
    "fit_each",
    "io",
    "mocap",
    "neg_log_posterior",
    "plots",
    "search",
]
