"""Result folders are whole runs or absent: written as a temporary sibling, moved into
place at the end, never mixed with an old run, never leaving partial folders; readers
want complete results; files get the user's umask; the model travels with the gait."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gaitopt.app import io
from gaitopt.app.cli import main
from gaitopt.core.errors import SpecError

ROOT = Path(__file__).resolve().parent.parent
CASE4 = str(ROOT / "problems" / "thesis-case4.toml")


def _leftovers(parent: Path):
    return [p.name for p in parent.iterdir() if p.name.endswith((".partial", ".old"))]


def test_a_failed_run_leaves_the_old_result_untouched(tmp_path):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["manifest"]) == {p.name for p in out.iterdir()} - {"summary.json"}
    assert summary["model_params"]["m"][2] == pytest.approx(14.79)
    with pytest.raises(KeyboardInterrupt):
        with io.result_folder(out) as tmp:
            (tmp / "summary.json").write_text("{}")
            raise KeyboardInterrupt
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    assert _leftovers(tmp_path) == []


@pytest.mark.slow          # 3 s: two solves; CI runs the slow checks too
def test_a_second_run_replaces_the_first_whole(tmp_path):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 0
    (out / "angles.png").unlink()                   # a damaged old result
    assert main(["design", CASE4, "--out", str(out), "-q", "--set", "design.speed=1.4"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["problem"]["resolved"]["design"]["speed"] == 1.4
    assert (out / "angles.png").is_file() and _leftovers(tmp_path) == []


def test_a_folder_with_other_files_is_never_replaced(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "my notes" and len(list(out.iterdir())) == 1


def test_files_get_the_users_umask(tmp_path):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 0
    mask = os.umask(0)
    os.umask(mask)
    for p in out.iterdir():
        assert p.stat().st_mode & 0o777 == 0o666 & ~mask, p


@pytest.mark.parametrize("bad,why", [("", "empty output path"),
                                     ("FILE/sub", "under a file"),
                                     ("FILE", "not a folder")])
def test_output_locations_are_checked_before_any_work(tmp_path, capsys, monkeypatch, bad,
                                                     why):
    import gaitopt.nlp.solve as solve
    monkeypatch.setattr(solve, "build_nlp", lambda *a, **k: pytest.fail("NLP was built"))
    f = tmp_path / "file.txt"
    f.write_text("x")
    out = bad.replace("FILE", str(f))
    assert main(["optimize", "walk-0.4m", "--out", out, "-q"]) == 2
    err = capsys.readouterr().err
    assert why in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_a_folder_holding_only_a_gait_is_not_a_result(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 0
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "gait.npz").write_bytes((out / "gait.npz").read_bytes())
    rc = main(["simulate", "ctc", "--gait", str(partial), "--out", str(tmp_path / "s"), "-q"])
    assert rc == 2 and "not a complete result folder" in capsys.readouterr().err
    assert main(["simulate", "ctc", "--gait", str(out), "--steps", "1", "--pinned-stance",
                 "--out", str(tmp_path / "s"), "-q"]) == 0


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_simulate_takes_the_true_robot_from_the_gait(tmp_path):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q", "--set",
                 "params.m=[2.0, 5.0, 15.0, 5.0, 2.0]"]) == 0
    assert main(["simulate", "ctc", "--gait", str(out), "--steps", "1", "--pinned-stance",
                 "--out", str(tmp_path / "s"), "-q"]) == 0
    s = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert s["model_params"]["m"] == [2.0, 5.0, 15.0, 5.0, 2.0]


@pytest.mark.slow          # 3 s: a solve and a refusal; CI runs the slow checks too
def test_a_guess_made_with_other_parameters_is_refused(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["design", CASE4, "--out", str(out), "-q", "--set",
                 "params.m=[2.0, 5.0, 15.0, 5.0, 2.0]"]) == 0
    rc = main(["optimize", "walk-0.4m", "--out", str(tmp_path / "o"), "-q",
               "--set", 'nlp.initial_guess.source="file"',
               "--set", f'nlp.initial_guess.file="{out}"', "--set", "nlp.intervals=8",
               "--set", 'nlp.ipopt.compile="off"'])
    err = capsys.readouterr().err
    assert rc == 2 and "nlp.initial_guess.file" in err and "other model parameters" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_a_killed_run_leaves_no_result_and_its_leftovers_are_cleaned(tmp_path):
    out = tmp_path / "r"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "gaitopt", "energy", CASE4, CASE4,
                             str(ROOT / "problems" / "thesis-case1.toml"), "--out", str(out),
                             "-q"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 30
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists()                           # no partial result under its name
    assert main(["design", CASE4, "--out", str(out), "-q"]) == 0
    assert _leftovers(tmp_path) == []                 # the dead run's folder was removed


def test_sigint_ends_cleanly_with_nothing_written(tmp_path):
    out = tmp_path / "r"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "gaitopt", "energy", CASE4, CASE4, CASE4,
                             "--out", str(out), "-q"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 30
    while not any(p.name.endswith(".partial") for p in tmp_path.iterdir()):
        assert time.time() < deadline and proc.poll() is None
        time.sleep(0.02)
    # CasADi's C code may swallow a SIGINT that arrives inside a call: repeat it, slowly
    # (a repeat that lands while the handled interrupt shuts Python down ends it with -2)
    deadline = time.time() + 60
    while proc.poll() is None and time.time() < deadline:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
    _, err = proc.communicate(timeout=60)
    assert "interrupted" in err and "Traceback" not in err
    assert proc.returncode == 130 or proc.returncode == -signal.SIGINT
    assert not out.exists() and _leftovers(tmp_path) == []


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_ctrl_c_during_the_parallel_start_energy_scan(tmp_path):
    """Ctrl-C reaches the whole process group (the CLI and its two scan workers): the
    CLI stops at once, says so, and writes nothing; the workers do not report it too, and
    none is left behind."""
    out = tmp_path / "r"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "gaitopt", "design", CASE4, "--set",
                             "injection.start_energy=auto", "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    time.sleep(1.5)                                  # inside the grid of the scan
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.time()
    out_text, err = proc.communicate(timeout=60)
    assert time.time() - t0 < 5.0
    assert proc.returncode == 130 and "interrupted" in err
    assert "Traceback" not in err and "ForkPoolWorker" not in err + out_text
    assert not out.exists() and _leftovers(tmp_path) == []
    with pytest.raises(ProcessLookupError):          # the group is gone: no worker left
        os.killpg(proc.pid, 0)


def test_require_complete_accepts_a_result_inside_a_complete_report(tmp_path):
    with io.result_folder(tmp_path / "rep") as tmp:
        (tmp / "walk").mkdir()
        io.write_json(tmp / "walk" / "summary.json", {})
        io.write_text(tmp / "walk" / "gait.npz", "x")
        io.write_json(tmp / "summary.json", {})
    io.require_complete(tmp_path / "rep" / "walk", "gait.npz")
    (tmp_path / "rep" / "walk" / "gait.npz").write_text("changed")
    with pytest.raises(SpecError):
        io.require_complete(tmp_path / "rep" / "walk", "gait.npz")


@pytest.mark.slow          # several seconds; CI runs the slow checks too
def test_a_compile_killed_midway_heals_on_the_next_run(tmp_path):
    """SIGKILL while the first compile of a closed loop runs (empty cache): the next run
    compiles again, works, and leaves no temporary library behind."""
    cache = tmp_path / "cache"
    env = {**os.environ, "MPLBACKEND": "Agg", "GAITOPT_CACHE": str(cache)}
    argv = [sys.executable, "-m", "gaitopt", "simulate", "ctc", "--gait",
            str(ROOT / "problems" / "thesis-case4.toml"), "--steps", "1", "--pinned-stance",
            "-q"]
    proc = subprocess.Popen(argv + ["--out", str(tmp_path / "a")], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    while not (cache.is_dir() and list(cache.glob(".*.tmp"))):
        if proc.poll() is not None or time.time() > deadline:
            pytest.skip("the compile finished before it could be interrupted")
        time.sleep(0.005)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (tmp_path / "a").exists()
    done = subprocess.run(argv + ["--out", str(tmp_path / "b")], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert not list(cache.glob(".*.tmp")) and (tmp_path / "b" / "summary.json").is_file()
