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
    also : sequence of (file, key, message), optional
        Further problems found in the same scenario, each reported on a line of its own
        after the first; :attr:`problems` holds them all, the first included.
    """

    exit_code = 2

    def __init__(self, file: str, key: str, message: str,
                 also: tuple[tuple[str, str, str], ...] = ()):
        self.file = str(file)
        self.key = key
        self.message = message
        self.problems = ((self.file, key, message), *((str(f), k, m) for f, k, m in also))
        super().__init__("\n  ".join(_where(f, k) + m for f, k, m in self.problems))


def _where(file: str, key: str) -> str:
    return f"{file}: {key}: " if key else f"{file}: "


class DivergenceError(SmcspoError):
    """The simulation left the physical range (raised only where a caller asks)."""

    exit_code = 1


class RuntimeSetupError(SmcspoError):
    """The real-time runtime cannot start as configured: a key file that others may
    read, an address to listen on without a key, a device that fails its contract."""

    exit_code = 2
