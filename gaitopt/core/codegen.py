"""Generate C for CasADi Functions, compile it, cache it, load it back.

This is the only module that writes C or calls a compiler.  Generated sources
and shared libraries live in a user cache directory (``$GAITOPT_CACHE`` or
``$XDG_CACHE_HOME/gaitopt`` or ``~/.cache/gaitopt``), keyed by a hash of the
generated code, so a library is compiled once per distinct set of Functions.
The compiler is called with an argument list, never through a shell.  The cache heals
itself: a library is used only when its manifest (a hash written after it compiled and
loaded) matches; a damaged one is rebuilt once; an unusable cache, a failed build or no
compiler at all fall back to the in-process Functions with one warning line.
"""
from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Iterable

import casadi as ca
import numpy as np

log = logging.getLogger(__name__)


class CacheUnavailable(Exception):
    """The compile cache cannot be created or written."""


_warned: set[str] = set()


def warn_once(message: str) -> None:
    """One line on standard error (through logging), once per message per process."""
    if message not in _warned:
        _warned.add(message)
        log.warning(message)


def cache_dir() -> Path:
    """Directory for generated C and compiled libraries (created on demand);
    CacheUnavailable when it cannot be made (a file in the way, no permission)."""
    root = os.environ.get("GAITOPT_CACHE")
    if root:
        path = Path(root)
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        path = Path(base) / "gaitopt"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CacheUnavailable(f"compile cache {path}: {exc.strerror or exc}") from None
    if not path.is_dir():
        raise CacheUnavailable(f"compile cache {path} is not a folder")
    return path


def find_compiler() -> str | None:
    """Path of the system C compiler ($CC, cc, gcc or clang), or None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    return None


def generate_source(functions: Iterable[ca.Function], name: str, out_dir: Path,
                    with_header: bool = True) -> tuple[Path, Path | None]:
    """Write ``name.c`` (and ``name.h``) for ``functions`` into ``out_dir``; return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": with_header, "casadi_real": "double"})
    for fn in functions:
        gen.add(fn)
    with tempfile.TemporaryDirectory(dir=out_dir) as tmp:
        gen.generate(tmp + os.sep)
        produced = [Path(tmp) / f"{name}.c"] + ([Path(tmp) / f"{name}.h"] if with_header else [])
        final = []
        for src in produced:
            dst = out_dir / src.name
            os.replace(src, dst)         # atomic within one filesystem
            final.append(dst)
    return final[0], (final[1] if with_header else None)


def _die_with_parent() -> None:
    """In the compiler's process (Linux): be killed when gaitopt dies, even by SIGKILL, so
    that no compiler outlives the run that started it (and its temporary file is then the
    dead run's, which the next build removes)."""
    try:
        import ctypes
        import signal
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGKILL))  # PDEATHSIG
    except (OSError, AttributeError):
        pass


def _compile(source: Path, library: Path, compiler: str, flags: list[str]) -> None:
    tmp_lib = library.with_name(f".{library.name}.{os.getpid()}.tmp")
    cmd = [compiler, *flags, "-shared", "-fPIC", str(source), "-o", str(tmp_lib), "-lm"]
    log.debug("compiling: %s", cmd)
    # its own process group: an interrupt kills the driver and the passes it started
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True,
                            preexec_fn=_die_with_parent if sys.platform == "linux" else None)
    try:
        _, stderr = proc.communicate()
        if proc.returncode != 0:
            raise RuntimeError(f"C compiler failed ({proc.returncode}): "
                               f"{stderr.strip()[:2000]}")
        os.replace(tmp_lib, library)
    except BaseException:
        _kill_group(proc.pid)
        proc.wait()
        raise
    finally:
        tmp_lib.unlink(missing_ok=True)


def _kill_group(pgid: int) -> None:
    import signal
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def _kill_orphans(root: Path) -> None:
    """The compiler passes of runs that were killed (SIGKILL gives a run no chance to stop
    them; the driver dies with it, its passes need not): every process whose command line
    names a temporary library in ``root`` of a process that is gone (Linux /proc)."""
    import re
    import signal
    pattern = re.compile(re.escape(str(root)) + r"/\.[^/\s]*?\.(\d+)\.tmp")
    for proc in Path("/proc").glob("[0-9]*"):
        try:
            m = pattern.search((proc / "cmdline").read_bytes().decode(errors="replace"))
            if m and not Path(f"/proc/{m.group(1)}").exists():
                os.kill(int(proc.name), signal.SIGKILL)
        except (OSError, ValueError):
            pass


def _digest_file(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _manifest(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _valid(library: Path) -> bool:
    """A library whose manifest (written after it compiled and loaded) matches it."""
    man = _manifest(library)
    try:
        return library.is_file() and man.is_file() and man.read_text().strip() == \
            _digest_file(library)
    except OSError:
        return False


def _clean_dead_temporaries(root: Path) -> None:
    """Temporary libraries of compiles whose process is gone (killed mid-compile), and
    compiler passes such a compile left running."""
    if sys.platform == "linux":
        _kill_orphans(root)
    for tmp in root.glob(".*.tmp"):
        try:
            pid = int(tmp.name.rsplit(".", 2)[-2])
            os.kill(pid, 0)
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except (ValueError, IndexError, PermissionError, OSError):
            pass


def _build(library: Path, source: Path, compiler: str, flags, probe: str) -> None:
    """Compile ``source`` into ``library``, load it once (``probe`` names a Function in it)
    and only then write its manifest."""
    _compile(source, library, compiler, list(flags))
    ca.external(probe, str(library))            # raises if the library does not load
    man = _manifest(library)
    tmp = man.with_name(f".{man.name}.{os.getpid()}.tmp")
    tmp.write_text(_digest_file(library))
    os.replace(tmp, man)


def cached_library(name: str, digest: str, write_source, compiler: str, flags,
                   probe: str) -> Path | None:
    """The compiled library ``name_digest.so`` of the cache: reused when its manifest
    matches; built (``write_source(path)`` writes its C) when missing; rebuilt once when
    it is damaged (truncated, garbage, from another machine).  None, with one warning line,
    when the cache cannot be used or the build fails: callers fall back to in-process
    Functions."""
    try:
        root = cache_dir()
    except CacheUnavailable as exc:
        warn_once(f"gaitopt: {exc}; using in-process CasADi Functions (slower)")
        return None
    library = root / f"{name}_{digest}.so"
    if _valid(library):
        return library
    try:
        with _build_lock(root / f".{name}_{digest}.lock"):
            if _valid(library):             # another process built it while we waited
                return library
            return _build_cached(library, root, name, digest, write_source, compiler, flags,
                                 probe)
    except (OSError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        warn_once(f"gaitopt: cannot build {name} in the compile cache ({first}); using "
                  "in-process CasADi Functions (slower)")
    return None


@contextlib.contextmanager
def _build_lock(path: Path):
    """An exclusive lock (``flock``) while one process builds a library: concurrent workers
    sharing the cache wait and then load it instead of compiling it again."""
    with open(path, "a") as fh:
        try:
            import fcntl
            fcntl.flock(fh, fcntl.LOCK_EX)
        except (ImportError, OSError):      # no flock here: atomic renames still hold
            pass
        yield


def _build_cached(library: Path, root: Path, name: str, digest: str, write_source,
                  compiler: str, flags, probe: str) -> Path:
    """Build (or rebuild a damaged) ``library`` under the lock; raises on failure."""
    _clean_dead_temporaries(root)
    damaged = library.exists()
    for attempt in range(2):
        source = root / f"{name}_{digest}.c"
        write_source(source)
        try:
            _build(library, source, compiler, flags, probe)
            if damaged:
                log.info("rebuilt damaged cached library %s", library)
            return library
        except RuntimeError as exc:
            library.unlink(missing_ok=True)
            _manifest(library).unlink(missing_ok=True)
            if attempt == 1 or "C compiler failed" in str(exc):
                raise
    raise RuntimeError(f"could not build {library.name}")


def compile_functions(functions: Iterable[ca.Function], name: str, *,
                      flags: tuple[str, ...] = ("-O2",),
                      fallback: bool = True) -> dict[str, ca.Function]:
    """Compiled versions of ``functions`` (by name), loaded with ``casadi.external``.

    The generated C is hashed (with the compiler flags); a library with that hash in the
    cache is reused (:func:`cached_library`: checked against its manifest, rebuilt when
    damaged).  Without a compiler, with an unusable cache, or if compilation fails and
    ``fallback`` is true, the original Functions are returned, with one warning line.
    """
    functions = list(functions)
    compiler = find_compiler()
    if compiler is None:
        if not fallback:
            raise RuntimeError("no C compiler found (set $CC or install gcc)")
        warn_once("gaitopt: no C compiler found (set $CC or install gcc); using in-process "
                  "CasADi Functions (slower)")
        return {f.name(): f for f in functions}
    with tempfile.TemporaryDirectory() as tmp:          # the key: outside the cache
        src, _ = generate_source(functions, name, Path(tmp), with_header=False)
        code = src.read_bytes()
    digest = hashlib.sha256(code + " ".join(flags).encode()).hexdigest()[:16]
    library = cached_library(name, digest, lambda path: _write_atomic(path, code), compiler,
                             flags, functions[0].name())
    if library is None:
        if not fallback:
            raise RuntimeError(f"could not compile {name}")
        return {f.name(): f for f in functions}
    return {f.name(): ca.external(f.name(), str(library)) for f in functions}


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def compile_nlp(make_functions, name: str, key: str,
                flags: tuple[str, ...] = ("-O1",)) -> Path | None:
    """A compiled shared library of the Functions an ``nlpsol`` solver loads (objective,
    constraints, their derivatives, the Lagrangian Hessian, by the names it looks for),
    cached by ``key`` (a serialisation of the NLP): on a hit nothing is built; on a miss
    ``make_functions()`` builds them and their C is generated and compiled.  ``None``
    without a compiler, with an unusable cache, or when compilation fails."""
    compiler = find_compiler()
    if compiler is None:
        return None
    digest = hashlib.sha256(key.encode() + " ".join(flags).encode()).hexdigest()[:16]

    def write_source(path: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            generated, _ = generate_source(make_functions(), name, Path(tmp), with_header=False)
            _write_atomic(path, generated.read_bytes())
    return cached_library(name, digest, write_source, compiler, flags, "nlp_f")


def export_functions(functions: Iterable[ca.Function], name: str, out_dir: Path) -> list[Path]:
    """Write standalone C source and header of ``functions`` to ``out_dir`` (for a robot)."""
    src, hdr = generate_source(functions, name, Path(out_dir), with_header=True)
    return [p for p in (src, hdr) if p is not None]


class BufferedCall:
    """Calls a Function through ``Function.buffer()`` (about 0.3 µs of overhead instead of
    30 µs for an ordinary call from Python); returns copies of the outputs."""

    def __init__(self, fn: ca.Function):
        self.fn = fn
        self.args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.res = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        self.buf, self.trigger = fn.buffer()
        for i, a in enumerate(self.args):
            self.buf.set_arg(i, memoryview(a))
        for i, r in enumerate(self.res):
            self.buf.set_res(i, memoryview(r))

    def __call__(self, *args):
        for dst, src in zip(self.args, args):
            dst[:] = src
        self.trigger()
        return [r.copy() for r in self.res]
