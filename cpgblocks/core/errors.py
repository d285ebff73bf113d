"""One exception type per family. Messages name the block, port or parameter, the bad value and
what is allowed."""


class CpgBlocksError(Exception):
    """Base of every error raised by cpgblocks."""


class DiagramError(CpgBlocksError):
    """A diagram that cannot be compiled: unknown or unconnected port, loop, size, period."""


class ParameterError(CpgBlocksError, ValueError):
    """A parameter or start value outside its declared range, or of the wrong shape."""


class SimulationError(CpgBlocksError):
    """A run that cannot proceed: bad inputs, bad step, or a non-finite state."""


class UsageError(CpgBlocksError):
    """A bad command line or model reference: the command-line exits with code 2."""


class FmuError(CpgBlocksError):
    """FMU export, build, validation or import failure."""


class WriteError(CpgBlocksError, OSError):
    """A file or folder that cannot be written (a full or read-only disk, a file where a folder
    is needed): names the path and what was kept."""


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM stopped a command. Code on the way out may set ``kept`` (what it left
    on disk) for the one line the command-line prints."""

    def __init__(self, signum: int):
        super().__init__(f"signal {signum}")
        self.signum = signum


class MissingExtraError(CpgBlocksError, ImportError):
    """An optional extra (``pip install 'cpgblocks[NAME]'``) is needed but not installed."""


def check_choice(what: str, value, allowed, error: type[CpgBlocksError] = ParameterError):
    """``value`` if it is one of ``allowed``, else ``error`` naming ``what``, the value and the
    allowed ones (e.g. ``check_choice("RSCell: inhibition", x, ("authors", "printed"))``)."""
    if value not in allowed:
        raise error(f"{what} {value!r} is not one of {', '.join(map(str, allowed))}")
    return value
