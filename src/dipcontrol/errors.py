"""Exceptions raised by dipcontrol for bad input (the CLI turns them into one ``error:`` line),
and the warning of an old spelling kept for one release (:func:`warn_deprecated`)."""

from __future__ import annotations

import warnings


class DipcontrolError(ValueError):
    """Base class of dipcontrol's input errors: the message is one line saying what to fix."""


class ParameterError(DipcontrolError):
    """An invalid physical parameter (names the field, the value and the rule)."""


class ConfigError(DipcontrolError):
    """A malformed or inconsistent configuration (file, dictionary or command-line flag)."""


class DesignError(DipcontrolError):
    """A controller or estimator cannot be designed from the given model and weights or poles."""


def warn_deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    """Warn (:class:`DeprecationWarning`) that ``old`` goes in the next release; use ``new``.

    ``stacklevel`` counts from this function (3: the caller of the function that calls it).
    """
    warnings.warn(
        f"{old} is deprecated and will be removed in the next release; {new}",
        DeprecationWarning,
        stacklevel=stacklevel,
    )
