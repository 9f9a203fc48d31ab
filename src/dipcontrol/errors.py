"""Exceptions raised by dipcontrol for bad input (the CLI turns them into one ``error:`` line)."""

from __future__ import annotations


class DipcontrolError(ValueError):
    """Base class of dipcontrol's input errors: the message is one line saying what to fix."""


class ParameterError(DipcontrolError):
    """An invalid physical parameter (names the field, the value and the rule)."""


class ConfigError(DipcontrolError):
    """A malformed or inconsistent configuration (file, dictionary or command-line flag)."""


class DesignError(DipcontrolError):
    """A controller or estimator cannot be designed from the given model and weights or poles."""
