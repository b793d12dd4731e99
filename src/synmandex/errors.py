"""The synmandex exception hierarchy.

Every error the package raises on purpose derives from :class:`SynmandexError`, so a caller
can catch them all at once, and each also derives from the closest built-in exception
(``ValueError``, ``FileNotFoundError``, ...) so generic handlers keep working.

Messages say what was expected and what came, and list valid choices where there are any.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence


class SynmandexError(Exception):
    """Base class of every error raised on purpose by synmandex."""


class ConfigError(SynmandexError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class ShapeError(SynmandexError, ValueError):
    """An array or tensor argument has the wrong shape, dtype or device."""


class NonFiniteError(SynmandexError, ValueError):
    """An input holds NaN or infinite values where finite values are required."""


class UnknownNameError(SynmandexError, LookupError):
    """A name (hand, object class, protocol, ...) is not one of the known choices."""

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        super().__init__(f"unknown {kind} {name!r}; known: {', '.join(self.known) or '(none)'}")

    def __str__(self) -> str:  # LookupError would otherwise quote the message
        return str(self.args[0])


class AssetNotFoundError(SynmandexError, FileNotFoundError):
    """A file or folder the caller named (mesh, description, checkpoint) does not exist."""


class DescriptionError(SynmandexError, ValueError):
    """A robot description (URDF, MJCF, hand YAML) is malformed or inconsistent."""


class MeshError(SynmandexError, ValueError):
    """A mesh cannot be loaded, or is broken in a way that cannot be repaired safely."""


class DatasetError(SynmandexError, ValueError):
    """An on-disk dataset is missing entries, has the wrong schema or is corrupt."""


class DatasetMismatchError(DatasetError):
    """An existing dataset was written with another run configuration (meta hash)."""


class DatasetCorruptError(DatasetError):
    """Stored objects no longer match what was committed (a deleted, truncated or edited file)
    or hold impossible values; ``problems`` lists each one, naming the object and array."""

    def __init__(self, message: str, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        super().__init__(message)


class CacheEntryError(SynmandexError, ValueError):
    """An on-disk cache entry cannot be read (truncated, another format, another layout); the
    cache treats it as a miss and writes it again."""


class SimulationError(SynmandexError, RuntimeError):
    """A simulation could not be built or became unstable."""


class ServiceError(SynmandexError, ConnectionError):
    """A remote service (an OpenAI-compatible chat server) could not be reached, timed out or
    refused the request; the message names the URL and what came back."""


class ReplyFormatError(SynmandexError, ValueError):
    """A service's reply is not in the format asked for (not JSON, missing or out-of-range fields)."""


class ServerError(SynmandexError, OSError):
    """A local server (the dataset viewer) cannot start: its port is in use, or the host is not
    an address of this machine."""


class OptionalDependencyError(SynmandexError, ImportError):
    """An optional dependency is needed for this feature; the message names the extra."""

    def __init__(self, module: str, extra: str, feature: str) -> None:
        self.module = module
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional dependency {module!r}; "
            f"install it with: pip install 'synmandex[{extra}]'"
        )


def check_choice(kind: str, name: str, known: Sequence[str]) -> str:
    """Return ``name`` if it is in ``known``, else raise :class:`UnknownNameError`."""
    if name not in known:
        raise UnknownNameError(kind, name, known)
    return name
