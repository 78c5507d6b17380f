"""User-facing errors.

Every error a user can cause by bad input (a malformed file, an unknown cell, a bad option)
is a :class:`WorminatorError` whose message names what is wrong and where. The CLI prints
it as one line and exits non-zero, without a traceback.
"""

from __future__ import annotations


class WorminatorError(Exception):
    """An error caused by input: its message is meant for the user, on one line."""


class ConnectomeError(WorminatorError):
    """A connectome file or dataset could not be read or is invalid."""


class SelectionError(WorminatorError):
    """A cell selection names a cell or group that does not exist."""


class SimulationError(WorminatorError):
    """The simulation cannot continue (for example, an integer accumulator would overflow)."""


class ConfigError(WorminatorError):
    """A configuration file or option is invalid."""
