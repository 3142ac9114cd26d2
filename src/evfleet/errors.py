"""Exception types raised by evfleet; every message names the file, row or field at fault."""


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
