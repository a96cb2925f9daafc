"""Standard error silenced at the file-descriptor level, for C libraries that print."""
from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def stderr_silenced():
    """Silence standard error (while IDAS runs: SUNDIALS prints every expected failure
    while an impasse is bracketed; gaitopt reports the outcome itself).  Both file
    descriptor 2 and Python's ``sys.stderr`` (where CasADi's messages go when it is not
    fd 2: pytest, notebooks) are silenced."""
    with open(os.devnull, "w") as sink, contextlib.redirect_stderr(sink):
        try:
            sys.__stderr__.flush()
            saved = os.dup(2)
        except (OSError, ValueError, AttributeError):
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 2)
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            os.close(devnull)
