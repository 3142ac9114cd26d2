"""Exception types raised by evfleet; every message names the file, row or field at fault."""

import sys
import warnings


class EvfleetError(Exception):
    """Base class of all evfleet errors."""


class ConfigError(EvfleetError, ValueError):
    """A scenario or parameter value is missing, unknown or out of range."""


class DataError(EvfleetError, ValueError):
    """An input data file is missing, malformed or inconsistent."""


class ModelFileError(EvfleetError, ValueError):
    """A saved model file is unreadable or incompatible with the scenario."""


class SimulationError(EvfleetError, RuntimeError):
    """The simulator was asked to do something its rules forbid (an illegal transition or order)."""


class DependencyNotInstalled(EvfleetError, ImportError):
    """An optional extra is needed; the message gives the exact pip command."""

    def __init__(self, package: str, extra: str) -> None:
        super().__init__(
            f"{package} is not installed; install it with: pip install \"evfleet[{extra}]\""
        )
        self.package = package
        self.extra = extra


def show_warnings_as_lines() -> None:
    """Print each distinct warning once, as one `warning: ...` line on stderr, the way errors are printed.

    Python's default shows the source file, line number and code line of the `warnings.warn` call, which
    tell a user of the command line nothing. The CLI and its pool workers call this at start-up.
    """
    shown: set[str] = set()

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int, file: object = None,
             line: str | None = None) -> None:
        text = str(message)
        if text not in shown:
            shown.add(text)
            print(f"warning: {text}", file=sys.stderr, flush=True)

    warnings.showwarning = show
