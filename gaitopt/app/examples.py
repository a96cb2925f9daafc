"""The built-in problem and controller files: where they are, their names, and copies for
editing (``gaitopt examples``).  A command's FILE argument may name a built-in
(``gaitopt design thesis-case4``, ``gaitopt simulate ctc --gait walk-control``)."""
from __future__ import annotations

import os
import shutil
import tempfile
from importlib import resources
from pathlib import Path

from gaitopt.core.errors import SpecError
from gaitopt.core.tables import read_toml

KINDS = ("problems", "controllers")


def examples_dir(kind: str) -> Path:
    """The installed folder of the built-in ``problems`` or ``controllers``."""
    if kind not in KINDS:
        raise ValueError(kind)
    path = Path(str(resources.files("gaitopt.examples") / kind))
    if not path.is_dir():
        raise SpecError(f"the built-in {kind}/ are missing from this installation; "
                        "reinstall gaitopt", source=str(path))
    return path


def builtin_names(kind: str) -> list[str]:
    return sorted(p.stem for p in examples_dir(kind).glob("*.toml"))


def resolve(arg: str, kind: str) -> str:
    """``arg`` itself if it is a file (or looks like a path), else the built-in of that
    name; SpecError listing the built-ins when it is neither."""
    path = Path(arg)
    if path.exists():
        return arg
    candidate = examples_dir(kind) / f"{arg}.toml"
    if len(path.parts) == 1 and candidate.is_file():
        return str(candidate)
    if len(path.parts) > 1 or path.suffix in (".toml", ".npz"):
        return arg                          # a path: the reader names what is missing
    raise SpecError(f"no such file, and no built-in {kind[:-1]} of that name; built-ins: "
                    f"{', '.join(builtin_names(kind))} (gaitopt examples lists them)",
                    source=arg)


def first_sentence(text: str) -> str:
    """The first sentence of a file's leading comment block (whole, never cut mid-way)."""
    lines = []
    for ln in text.splitlines():
        if not ln.startswith("#"):
            break
        lines.append(ln.lstrip("#").strip())
    block = " ".join(x for x in lines if x)
    for i, ch in enumerate(block):
        if ch != "." or (i + 1 < len(block) and block[i + 1] != " "):
            continue
        word = block[:i].split()[-1].lstrip("([").lower() if block[:i].split() else ""
        if word not in _ABBREVIATIONS:
            return block[:i + 1]
    return block


#: Words a period follows without ending the sentence.
_ABBREVIATIONS = {"e.g", "i.e", "al", "eq", "eqs", "fig", "figs", "cf", "vs", "approx",
                  "resp", "sec", "ch", "no"}


def listing() -> list[tuple[str, str, str]]:
    """(kind, name, description) of every built-in: kind ``problem``, ``controller`` or
    ``study`` (a controllers/ file with a [robustness] table), the description the first
    sentence of its leading comment."""
    rows = []
    for kind in KINDS:
        for p in sorted(examples_dir(kind).glob("*.toml")):
            data = read_toml(p)                        # every built-in is valid TOML
            label = "study" if "robustness" in data else kind[:-1]
            rows.append((label, p.stem, first_sentence(p.read_text(encoding="utf-8"))))
    return rows


def copy_examples(dest: Path) -> list[Path]:
    """Copy every built-in (with the schema READMEs) into ``dest/problems`` and
    ``dest/controllers``; refuses to overwrite an existing file, and checks the place
    before it copies.  All or nothing: the files are copied into a temporary folder beside
    ``dest`` and then moved into place; on a failure the ones moved are removed again."""
    if str(dest).strip() == "":
        raise SpecError("an empty folder name; give one, e.g. --copy my-files",
                        source="--copy")
    dest = Path(dest)
    from gaitopt.app.io import check_output_location
    if not dest.is_dir():                  # a file, under a file, not writable: refused now
        check_output_location(dest)
    planned = [(src, Path(kind) / src.name) for kind in KINDS
               for src in sorted(examples_dir(kind).iterdir()) if src.suffix in (".toml", ".md")]
    robots = examples_dir("problems") / "robots"          # the model files passive problems name
    planned += [(src, Path("problems") / "robots" / src.name)
                for src in sorted(robots.iterdir()) if src.suffix in (".toml", ".md")]
    clash = [str(dest / d) for _, d in planned if (dest / d).exists()]
    if clash:
        raise SpecError(f"would overwrite {clash[0]}" + (f" and {len(clash) - 1} more"
                                                         if len(clash) > 1 else ""),
                        source=str(dest))
    parent = dest.absolute().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".partial", dir=parent))
    except OSError as exc:
        raise SpecError(f"cannot write there ({exc.strerror or exc})", source=str(dest)) from None
    moved: list[Path] = []
    try:
        for src, rel in planned:
            (stage / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, stage / rel)
        for _, rel in planned:
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            os.replace(stage / rel, dest / rel)
            moved.append(dest / rel)
    except OSError as exc:
        for path in moved:
            path.unlink(missing_ok=True)
        raise SpecError(f"cannot copy there ({exc.strerror or exc}); nothing was copied",
                        source=str(dest)) from None
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return [dest / d for _, d in planned]


def cmd_examples(args) -> int:
    """``gaitopt examples [--copy DIR]``: list the built-in files, or copy them."""
    if args.copy is not None:
        for path in copy_examples(args.copy):
            print(path)
        return 0
    for kind, name, what in listing():
        print(f"{kind:<11} {name:<24} {what}")
    print("Use a name wherever a FILE is asked for (gaitopt design thesis-case4), or copy "
          "them for editing: gaitopt examples --copy DIR")
    return 0
