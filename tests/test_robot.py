"""The one robot interface (issue #27, item 1): every preset and shipped model file loads as a
``Robot`` with the same Function names; the thesis's file is the thesis preset; ``gaitopt
model`` prints one summary for both.

Tolerances: the same robot from two sources 1e-12 (the same arithmetic up to summation
order); physics invariants at random states 1e-9 (a linear solve); the input matrix's power
balance by central differences 1e-7.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitopt import SpecError, load_robot
from gaitopt.app.cli import main
from gaitopt.model.biped import BipedModel
from gaitopt.model.chain import ChainModel
from gaitopt.model.robot import Robot, robots_dir, summarize

ROBOTS = ["thesis", "rabbit", *sorted(p.stem for p in robots_dir().glob("*.toml"))]
THESIS_FILE = Path(__file__).resolve().parent.parent / "problems" / "robots" / "thesis.toml"


def _state(robot, rng, scale=0.3):
    return rng.uniform(-scale, scale, robot.n), rng.uniform(-1.0, 1.0, robot.n)


@pytest.mark.parametrize("name", ROBOTS)
def test_every_robot_has_the_interface_and_its_physics(name, rng):
    """D symmetric positive definite; transition = relabel ∘ impact (two Functions against
    a third); relabelling twice is the identity.  (Energy and angular momentum through the
    impact are tested per family: tests/test_model.py, tests/test_chain.py.)"""
    r = load_robot(name)
    assert isinstance(r, Robot)
    assert len(r.coordinate_names) == len(r.joint_names) == len(r.actuated) == r.n
    assert r.input_matrix.shape == (r.n, sum(r.actuated))
    for _ in range(3):
        x, dx = _state(r, rng)
        D = np.array(r.mass_matrix(x))
        assert np.allclose(D, D.T, atol=1e-12) and np.linalg.eigvalsh(D).min() > 0
        dx_plus = np.array(r.impact_full(x, dx)[0]).ravel()
        x_r, dx_r = (np.array(v).ravel() for v in r.relabel(x, dx_plus))
        x_t, dx_t = (np.array(v).ravel() for v in r.transition(x, dx))
        np.testing.assert_allclose(x_t, x_r, atol=1e-9)
        np.testing.assert_allclose(dx_t, dx_r, atol=1e-9)
        back = [np.array(v).ravel() for v in r.relabel(*r.relabel(x, dx))]
        np.testing.assert_allclose(np.r_[back[0], back[1]], np.r_[x, dx], atol=1e-12)


@pytest.mark.parametrize("name", ["kneed-walker", "compass-gait", "thesis"])
def test_the_input_matrix_does_the_joint_torques_work(name, rng):
    """Power balance: (B u)ᵀ ẋ = Σ_k u_k φ̇_k over the motors, φ the motors' joint angles,
    φ̇ by central differences of the joint positions' angles along ẋ (not by B)."""
    r = load_robot(name)
    x, dx = _state(r, rng)
    u = rng.uniform(-5, 5, r.input_matrix.shape[1])

    def joint_angles(xx):
        if isinstance(r, BipedModel):
            return xx                              # relative angles are the joint angles
        from gaitopt.model.chain import joint_map
        return np.array(joint_map(r)[0](xx)).ravel()
    h = 1e-6
    rate = (joint_angles(x + h * dx) - joint_angles(x - h * dx)) / (2 * h)
    motors = [k for k, a in enumerate(r.actuated) if a]
    assert float((r.input_matrix @ u) @ dx) == pytest.approx(float(u @ rate[motors]), abs=1e-7)


def test_the_thesis_file_is_the_thesis_preset(rng):
    preset, file = load_robot("thesis"), load_robot(THESIS_FILE)
    assert type(preset) is type(file) is BipedModel
    for _ in range(3):
        q, dq = rng.uniform(-0.3, 0.3, 5), rng.uniform(-1, 1, 5)
        for f in ("mass_matrix", "gravity", "swing_foot"):
            np.testing.assert_allclose(np.array(getattr(file, f)(q)),
                                       np.array(getattr(preset, f)(q)), atol=1e-12)
        for f in ("bias", "energy", "impact", "transition"):
            a, b = getattr(file, f)(q, dq), getattr(preset, f)(q, dq)
            for va, vb in zip(a if isinstance(a, tuple) else (a,),
                              b if isinstance(b, tuple) else (b,)):
                np.testing.assert_allclose(np.array(va), np.array(vb), atol=1e-12)
    a, b = summarize(preset), summarize(file)
    assert a.source == "thesis" and b.source == str(THESIS_FILE)
    assert {**vars(a), "source": ""} == {**vars(b), "source": ""}


def test_a_chain_file_stays_a_chain_and_rabbit_has_no_ankle_motor():
    kneed = load_robot("kneed-walker")
    assert isinstance(kneed, ChainModel) and kneed.name == "kneed-walker"
    assert summarize(kneed).family == "chain"
    rabbit = summarize(load_robot("rabbit"))
    assert rabbit.family == "five-link" and "stance ankle" not in rabbit.actuated
    assert len(rabbit.actuated) == 4


def test_a_bad_robot_name_or_file_is_one_clear_error(tmp_path):
    with pytest.raises(SpecError, match="not a robot preset") as exc:
        load_robot("no-such-robot")
    assert "kneed-walker" in str(exc.value)                # the shipped files are listed
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\n[[robot.leg]]\nm = 1.0\nl = -1.0\nc = 0.5\n")
    with pytest.raises(SpecError) as exc:
        load_robot(bad)
    assert "robot.leg[0].l" in str(exc.value) and "bad.toml" in str(exc.value)


def test_gaitopt_model_prints_one_summary_for_a_preset_and_its_file(capsys):
    assert main(["model", "--params", "thesis"]) == 0
    preset = capsys.readouterr().out.splitlines()
    assert main(["model", "--params", str(THESIS_FILE)]) == 0
    file = capsys.readouterr().out.splitlines()
    assert preset[0] == "gaitopt robot thesis (five-link, from thesis)"
    assert file[0] == f"gaitopt robot thesis (five-link, from {THESIS_FILE})"
    same = [ln for ln in preset[1:] if "build time" not in ln]
    assert same == [ln for ln in file[1:] if "build time" not in ln]
    assert any("cond(D) upright    : 178.6" in ln for ln in same)


def test_rabbits_model_file_is_the_rabbit_preset():
    """problems/robots/rabbit.toml (c from the foot-side joint, read from FROST's URDF) is
    the built-in preset exactly, a five-link robot without an ankle motor."""
    from gaitopt.model.params import BipedParams
    r, p = load_robot("rabbit"), load_robot(robots_dir() / "rabbit.toml")
    assert isinstance(p, BipedModel) and p.params == BipedParams.rabbit()
    assert p.actuated == r.actuated == (False, True, True, True, True)
    np.testing.assert_array_equal(p.input_matrix, np.eye(5)[:, 1:])
    assert summarize(p) == summarize(r).__class__(**{**vars(summarize(r)),
                                                     "source": p.source})


def _problem(tmp_path, body: str) -> Path:
    path = tmp_path / "p.toml"
    path.write_text(body)
    (tmp_path / "robots").mkdir(exist_ok=True)
    for name in ("rabbit", "kneed-walker"):
        (tmp_path / "robots" / f"{name}.toml").write_text(
            (robots_dir() / f"{name}.toml").read_text())
    (tmp_path / "robots" / "no-knee-motor.toml").write_text(   # RABBIT, stance knee idle
        (robots_dir() / "rabbit.toml").read_text().replace(
            "actuated = [false, true, true, true, true]",
            "actuated = [false, false, true, true, true]"))
    return path


HZD_HEAD = ('[problem]\nkind = "{kind}"\n[robot]\nfile = "robots/{robot}.toml"\n'
            '[nlp]\nstep_length = 0.4\nspeed = 0.6\n')


def test_a_five_link_problem_takes_its_robot_from_a_model_file(tmp_path):
    """``[robot] file`` gives the five-link parameters; RABBIT's file has no ankle motor,
    so a dynamic gait of it has no ankle torque unless the file asks for one."""
    from gaitopt.app.spec import load_problem
    from gaitopt.model.params import BipedParams
    spec = load_problem(_problem(tmp_path, HZD_HEAD.format(kind="dynamic", robot="rabbit")))
    assert spec.params == BipedParams.rabbit() and spec.nlp.ankle_torque is False


@pytest.mark.parametrize("body,key,words", [
    (HZD_HEAD.format(kind="dynamic", robot="kneed-walker"), "robot.file", "chain_gait"),
    (HZD_HEAD.format(kind="dynamic", robot="missing"), "robot.file", "no such model file"),
    (HZD_HEAD.format(kind="hzd", robot="no-knee-motor"), "robot.file", "both knees and hips"),
    (HZD_HEAD.format(kind="dynamic", robot="rabbit") + "ankle_torque = true\n",
     "nlp.ankle_torque", "no ankle motor"),
    (HZD_HEAD.format(kind="hzd", robot="rabbit") + '[params]\npreset = "thesis"\n',
     "robot.file", "not both")])
def test_a_bad_robot_file_of_a_five_link_problem_is_named(tmp_path, capsys, body, key, words):
    path = _problem(tmp_path, body)
    assert main(["optimize", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert key in err and words in err and "p.toml" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()
