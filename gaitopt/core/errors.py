"""Exceptions that gaitopt raises for user mistakes and for solver failures.

The CLI turns :class:`SpecError` into a one-line message and exit code 2, and
:class:`SolverError` into a one-line message and exit code 1; neither prints a
traceback.
"""
from __future__ import annotations

import contextlib
import signal
import threading


class SpecError(ValueError):
    """A user-supplied specification (parameters, problem or controller file) is invalid.

    The message names the file (when known), the key and what was expected.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None):
        self.source = source
        self.key = key
        self.detail = message
        parts = []
        if source:
            parts.append(str(source))
        if key:
            parts.append(f"key '{key}'")
        prefix = ": ".join(parts)
        super().__init__(f"{prefix}: {message}" if prefix else message)

    def with_source(self, source: str) -> "SpecError":
        """Return the same error, now naming the file it came from."""
        return SpecError(self.detail, source=source, key=self.key)


class SolverError(RuntimeError):
    """A numerical solver failed on a well-formed problem (status and violation in the message)."""


_INTERRUPT = {"depth": 0, "count": 0, "previous": None}


def _record_interrupt(signum, frame) -> None:
    _INTERRUPT["count"] += 1
    raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_recorded():
    """Within this block a Ctrl-C is remembered as well as raised.  CasADi's numerical
    code (an IDAS or CVODES run, an Ipopt solve) runs Python's signal check inside its
    callbacks and turns the KeyboardInterrupt into a solver failure ("IDA_RES_FAIL"), so
    the code that turns solver failures into results asks :func:`interrupted` first.
    Nests; outside the main thread it only yields."""
    main = threading.current_thread() is threading.main_thread()
    if main and _INTERRUPT["depth"] == 0:
        _INTERRUPT["previous"] = signal.signal(signal.SIGINT, _record_interrupt)
        _INTERRUPT["count"] = 0
    _INTERRUPT["depth"] += main
    try:
        yield
    finally:
        _INTERRUPT["depth"] -= main
        if main and _INTERRUPT["depth"] == 0:
            signal.signal(signal.SIGINT, _INTERRUPT["previous"])


def interrupted(exc: BaseException | None = None) -> bool:
    """Was there a Ctrl-C inside the current :func:`interrupts_recorded` block (or does
    the error's message say so)?"""
    return _INTERRUPT["count"] > 0 or (isinstance(exc, RuntimeError)
                                       and "KeyboardInterrupt" in str(exc))
