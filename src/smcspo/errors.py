"""Errors meant for people: each carries what to tell the user and the exit status.

The command line catches :class:`SmcspoError` and prints its message without a
traceback; everything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class SmcspoError(Exception):
    """Base class of the errors the command line reports without a traceback."""

    exit_code: int = 2


class ScenarioError(SmcspoError):
    """A scenario (or sweep) file that cannot be accepted.

    Parameters
    ----------
    file : str
        The file the value came from (or ``"<built-in>"``/``"<override>"``).
    key : str
        Dotted key of the offending field, e.g. ``"observer.slave.eps0_deg"``.
    message : str
        What is wrong and what is allowed.
    """

    exit_code = 2

    def __init__(self, file: str, key: str, message: str):
        self.file = str(file)
        self.key = key
        self.message = message
        where = f"{self.file}: {key}" if key else self.file
        super().__init__(f"{where}: {message}")


class DivergenceError(SmcspoError):
    """The simulation left the physical range (raised only where a caller asks)."""

    exit_code = 1
