"""The version of the gpdm package, in one place (read by the build, written in model files)."""

__version__ = "0.1.0"
