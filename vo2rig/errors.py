"""The root of vo2rig's exceptions: every exception class vo2rig defines derives from
`Vo2rigError`, so `except Vo2rigError` catches any failure vo2rig itself reports.

`code` names the kind of failure in one word (`invalid_parameter`, `record_io`, `driver`,
...): a class sets its own, and a class whose instances carry the daemon's reply code (the
API's `RigError`, the client's `ClientError`) sets it per instance. A class keeps the builtin
base its callers catch it by as a second base (`ConfigError` is also a `ValueError`,
`DriverError` a `RuntimeError`). Every one pickles whatever its constructor's arguments
(`__reduce__` below), so it crosses a process boundary intact: a worker process's failure
is the parent's, with its class, message and attributes. This module is the lowest layer:
it imports nothing.
"""

from __future__ import annotations


class Vo2rigError(Exception):
    """Any failure vo2rig reports; `code` names its kind (module doc)."""

    code: str = "error"

    def __reduce__(self) -> tuple[object, ...]:
        # the default (cls(*args)) calls __init__ with the message alone, which fails for a
        # class whose constructor takes other arguments (ConfigError's source, path, message)
        return _rebuild, (type(self), self.args, dict(self.__dict__))


def _rebuild(cls: type[Vo2rigError], args: tuple[object, ...],
             state: dict[str, object]) -> Vo2rigError:
    """An exception unpickled without calling its constructor: its args and attributes."""
    exc = cls.__new__(cls, *args)
    exc.args = args
    exc.__dict__.update(state)
    return exc
