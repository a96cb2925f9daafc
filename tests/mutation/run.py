"""Apply the curated mutants one at a time and run the tests that should catch each.

    python tests/mutation/run.py                 # all mutants, 2 at a time
    python tests/mutation/run.py --only NAME,... # some of them
    python tests/mutation/run.py --jobs 1 --list # what there is

Each worker tests in its own copy of the repository (made once: gaitopt/, tests/,
problems, controllers, pyproject.toml) with PYTHONPATH pointing there, so the checkout
is never modified and an interrupted run leaves nothing behind.  A mutant is *killed*
when its tests fail (pytest exit 1) or time out, *survives* when they pass; anything else
(a mutant that no longer applies, a collection error) is reported as an error, not as a
kill.  Writes ``mutation-report.json`` (``--out``) and prints the score.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutants import MUTANTS, Mutant  # noqa: E402

COPY = ("gaitopt", "tests", "problems", "controllers", "pyproject.toml")


def _make_copy(dest: Path) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_symlink():
            os.symlink(os.readlink(src), dest / name)
        elif src.is_dir():
            shutil.copytree(src, dest / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dest / name)


def _run_one(m: Mutant, tree: Path, timeout: float) -> dict:
    path = tree / m.path
    text = path.read_text()
    if text.count(m.old) != 1:
        return {"name": m.name, "result": "error",
                "detail": f"the code to mutate occurs {text.count(m.old)} times in {m.path}"}
    path.write_text(text.replace(m.old, m.new))
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    t0 = time.perf_counter()
    try:
        marks = ["-m", "slow or not slow"] if m.slow else []     # its tests include slow ones
        proc = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p",
                               "no:cacheprovider", *marks, *m.tests], cwd=tree, env=env,
                              capture_output=True, text=True, timeout=timeout)
        rc, tail = proc.returncode, (proc.stdout + proc.stderr).strip().splitlines()[-3:]
    except subprocess.TimeoutExpired:
        rc, tail = -1, [f"timed out after {timeout:.0f} s"]
    finally:
        path.write_text(text)
    result = {0: "survived", 1: "killed", -1: "killed"}.get(rc, "error")
    return {"name": m.name, "path": m.path, "result": result, "returncode": rc,
            "seconds": round(time.perf_counter() - t0, 1), "tail": tail, "why": m.why}


def _check_mapping() -> None:
    """The copy must be what the tests import (not the installed checkout)."""
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "gaitopt").mkdir()
        (Path(tmp) / "gaitopt" / "__init__.py").write_text("WHERE = 'copy'\n")
        out = subprocess.run([sys.executable, "-c", "import gaitopt; print(gaitopt.__file__)"],
                             env={**os.environ, "PYTHONPATH": tmp}, cwd="/",
                             capture_output=True, text=True).stdout.strip()
        if not out.startswith(tmp):
            sys.exit(f"mutation: PYTHONPATH does not take precedence over the installed "
                     f"gaitopt ({out}); install it non-editable or run from a plain venv")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated mutant names")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=600.0, help="per mutant [s]")
    ap.add_argument("--out", default="mutation-report.json")
    ap.add_argument("--list", action="store_true")
    a = ap.parse_args(argv)
    chosen = list(MUTANTS)
    if a.only:
        names = set(a.only.split(","))
        unknown = names - {m.name for m in MUTANTS}
        if unknown:
            print(f"mutation: unknown mutants {sorted(unknown)}", file=sys.stderr)
            return 2
        chosen = [m for m in MUTANTS if m.name in names]
    if a.list:
        for m in chosen:
            print(f"{m.name:40s} {m.path}")
        return 0
    _check_mapping()
    results: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="gaitopt-mutation-") as tmp:
        trees = []
        for k in range(max(1, a.jobs)):
            tree = Path(tmp) / f"w{k}"
            tree.mkdir()
            _make_copy(tree)
            trees.append(tree)
        free = list(trees)

        def work(m: Mutant) -> dict:
            tree = free.pop()
            try:
                r = _run_one(m, tree, a.timeout)
            finally:
                free.append(tree)
            print(f"[{len(results) + 1}/{len(chosen)}] {r['result']:8s} {m.name} "
                  f"({r.get('seconds', 0)} s)", flush=True)
            results.append(r)
            return r
        with ThreadPoolExecutor(max_workers=len(trees)) as pool:
            list(pool.map(work, chosen))
    killed = sum(r["result"] == "killed" for r in results)
    errors = [r["name"] for r in results if r["result"] == "error"]
    survivors = [r["name"] for r in results if r["result"] == "survived"]
    score = killed / max(1, len(results) - len(errors))
    report = {"mutants": len(results), "killed": killed, "survived": survivors,
              "errors": errors, "score": score, "results": sorted(results, key=lambda r: r["name"])}
    Path(a.out).write_text(json.dumps(report, indent=1))
    print(f"mutation score {killed}/{len(results) - len(errors)} = {score:.0%}; "
          f"survivors: {', '.join(survivors) or 'none'}"
          + (f"; errors: {', '.join(errors)}" if errors else ""))
    return 0 if not errors else 1


if __name__ == "__main__":
    sys.exit(main())
