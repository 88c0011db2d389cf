"""The exceptions gpdm raises for bad input, which the ``gpdm`` command reports as user errors.

Every check of what a user passes (arrays, options, files) raises `InputError`, a
``ValueError``, with a message that names the argument or file, what was expected, what was
got and what to try. Anything else that escapes gpdm is a bug, and the command says so.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: an argument, option, array or file that gpdm cannot use as given."""


class NotFittedError(InputError, AttributeError):
    """A learned attribute or method of a model that has not been fitted yet."""
