"""The ``gait.npz`` format: a :class:`~gaitopt.core.gait.Gait` as named arrays, and back.

Reading is validated (missing arrays, shapes, NaN) with errors naming the file and the
array; writing goes through :func:`gaitopt.app.io.write_gait` (atomic).
"""
from __future__ import annotations

import hashlib
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from gaitopt.core.errors import SpecError
from gaitopt.core.gait import Gait, HeelStrike, Injection


def gait_arrays(gait: Gait) -> dict[str, np.ndarray]:
    """The arrays of ``gait.npz``: t (n,); q, dq, ddq, tau (n, c) (c coordinates: the
    five-link robot's 5); K, P, V (n,); foot (n, 2); the injections (inj_t, inj_dV,
    inj_dq_jump); heel-strike state if any; a chain robot's model-file record
    (``robot_json``)."""
    width = gait.q.shape[1]
    arrays = {"t": gait.t, "q": gait.q, "dq": gait.dq, "ddq": gait.ddq, "tau": gait.tau,
              "K": gait.K, "P": gait.P, "V": gait.V, "foot": gait.foot,
              "inj_t": np.array([i.t for i in gait.injections]),
              "inj_dV": np.array([i.dV for i in gait.injections]),
              "inj_dq_jump": np.array([i.dq_jump for i in gait.injections]).reshape(-1, width),
              "source": np.array(gait.source), "status": np.array(gait.status)}
    for k, v in gait.info.items():
        if isinstance(v, np.ndarray) and k in ("grf", "t_fine", "q_fine", "dq_fine", "ddq_fine",
                                               "tau_fine", "V_fine", "grf_fine"):
            arrays[k] = v
    if "robot_record" in gait.info:                # a chain robot's gait: its robot
        arrays["robot_json"] = np.array(json.dumps(gait.info["robot_record"]))
    if gait.info.get("slope"):
        arrays["slope"] = np.array(float(gait.info["slope"]))
    if gait.info.get("step_height"):              # stairs: what a closed loop must walk
        arrays["step_height"] = np.array(float(gait.info["step_height"]))
    hzd = gait.info.get("hzd")
    if hzd is not None:                          # an HZD gait's virtual constraints
        arrays["hzd_alpha"] = np.asarray(hzd["alpha"], float)
        arrays["hzd_theta_range"] = np.array([hzd["theta_plus"], hzd["theta_minus"]], float)
    hs = gait.heel_strike
    if hs is not None:
        arrays.update(hs_q=hs.q, hs_dq_minus=hs.dq_minus, hs_dq_plus=hs.dq_plus,
                      hs_q_next=hs.q_next, hs_dq_next=hs.dq_next, hs_impulse=hs.impulse)
    arrays["checksums_json"] = np.array(json.dumps(checksums(arrays)))
    return arrays


def _fingerprint(a) -> str:
    a = np.asarray(a)
    h = hashlib.sha256(f"{a.dtype.str}{a.shape}".encode())
    h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def checksums(arrays: dict) -> dict[str, str]:
    """A fingerprint of each array (its bytes, dtype and shape), written beside them so that
    a file whose arrays were swapped or edited afterwards is detected when it is read."""
    return {k: _fingerprint(v) for k, v in arrays.items() if k not in ("checksums_json",
                                                                        "params_json")}


def _check_fingerprints(d: dict, source: str) -> None:
    """Every array the file's checksums_json lists is there, with the bytes it was written
    with (a file without checksums, from before them or another tool, is read as it is)."""
    if "checksums_json" not in d:
        return
    try:
        want = json.loads(str(d["checksums_json"]))
        assert isinstance(want, dict)
    except (ValueError, AssertionError):
        raise SpecError("checksums_json is not a checksum record", source=source,
                        key="checksums_json") from None
    for k, fp in want.items():
        if k not in d or _fingerprint(d[k]) != fp:
            raise SpecError("does not match the checksum written with it: the file's arrays "
                            "were swapped or edited after gaitopt wrote them (if on purpose, "
                            "drop checksums_json)", source=source, key=k)


def read_gait(path: str | Path) -> Gait:
    """A Gait from ``gait.npz`` (or a result folder holding one); SpecError if missing/corrupt."""
    path = Path(path)
    if path.is_dir():
        path = path / "gait.npz"
    source = str(path)
    if not path.is_file():
        raise SpecError("no such gait file (expected gait.npz or a result folder)", source=source)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise SpecError(f"not a readable gait.npz ({exc.__class__.__name__})",
                        source=source) from None
    required = ("t", "q", "dq", "ddq")
    if "theta" in d and "q" not in d:
        raise SpecError("a chain robot's gait from an older gaitopt (theta without q and the "
                        "robot's record): solve it again with gaitopt chain-gait, or give "
                        "its problem file to --gait", source=source, key="theta")
    for k in required:
        if k not in d:
            raise SpecError("missing array; expected t, q, dq, ddq", source=source, key=k)
    robot = _robot(d, source)
    width = _width(robot.get("robot_record"))
    n = d["t"].shape[0]
    if d["t"].ndim != 1 or n < 2 or any(d[k].shape != (n, width) for k in ("q", "dq", "ddq")):
        raise SpecError(f"arrays have inconsistent shapes (t (n,), q/dq/ddq (n, {width}))",
                        source=source, key="q")
    for k in required:
        if not np.issubdtype(d[k].dtype, np.number) or not np.isfinite(d[k]).all():
            raise SpecError("contains NaN, inf or non-numbers", source=source, key=k)
    _check_arrays(d, n, source, width)
    _check_fingerprints(d, source)           # swaps that every shape and value check passes
    zeros5, zeros1 = np.zeros((n, width)), np.zeros(n)
    injections = tuple(Injection(t=float(t), dV=float(v), dq_jump=tuple(j), kind="recorded",
                                 monitor_before=math.nan, monitor_after=math.nan)
                       for t, v, j in zip(d.get("inj_t", []), d.get("inj_dV", []),
                                          d.get("inj_dq_jump", np.zeros((0, width)))))
    heel = None
    if "hs_q" in d:
        heel = HeelStrike(t=float(d["t"][-1]), q=d["hs_q"], dq_minus=d["hs_dq_minus"],
                          dq_plus=d["hs_dq_plus"], q_next=d["hs_q_next"],
                          dq_next=d["hs_dq_next"], impulse=d["hs_impulse"],
                          old_stance_foot_vy=math.nan, physical=True, reason="recorded")
    return Gait(t=d["t"], q=d["q"], dq=d["dq"], ddq=d["ddq"], tau=d.get("tau", zeros5),
                K=d.get("K", zeros1), P=d.get("P", zeros1), V=d.get("V", zeros1),
                foot=d.get("foot", np.zeros((n, 2))), injections=injections, heel_strike=heel,
                status=str(d.get("status", "heel_strike")), source=str(d.get("source", "file")),
                info={"file": source, **{k: d[k] for k in ("t_fine", "q_fine", "dq_fine",
                                                           "ddq_fine", "tau_fine", "grf")
                                         if k in d}, **_params(d, source),
                      **_hzd(d, source, width),
                      **robot,
                      **_slope(d, source), **_step_height(d, source)})


def _terrain_scalar(d: dict, source: str, key: str, limit: float, what: str) -> dict:
    """``{key: value}`` of a gait's terrain (its slope [rad], its stairs' step height [m]),
    checked: a finite number with |value| <= limit."""
    if key not in d:
        return {}
    v = d[key]
    if not (np.issubdtype(v.dtype, np.number) and v.shape == () and np.isfinite(v)
            and abs(float(v)) <= limit):
        raise SpecError(f"expected {what}, |{key}| <= {limit}", source=source, key=key)
    return {key: float(v)}


def _step_height(d: dict, source: str) -> dict:
    """``{"step_height": h}`` of a gait designed for stairs [m]."""
    return _terrain_scalar(d, source, "step_height", 0.3, "the stairs' step height in m")


def _slope(d: dict, source: str) -> dict:
    """``{"slope": γ}`` of a gait made on a slope [rad]."""
    return _terrain_scalar(d, source, "slope", 0.5, "the ground's slope in rad")


def _hzd(d: dict, source: str, width: int = 5) -> dict:
    """``{"hzd": {alpha, theta_plus, theta_minus, degree}}`` of an HZD gait, checked."""
    if "hzd_alpha" not in d and "hzd_theta_range" not in d:
        return {}
    a, tr = d.get("hzd_alpha"), d.get("hzd_theta_range")
    if a is None or tr is None:
        raise SpecError("an HZD gait needs both hzd_alpha and hzd_theta_range", source=source,
                        key="hzd_alpha" if a is None else "hzd_theta_range")
    if not (np.issubdtype(a.dtype, np.number) and a.ndim == 2 and a.shape[0] == width - 1
            and 3 <= a.shape[1] <= 13 and np.isfinite(a).all()):
        raise SpecError(f"expected {width - 1} x (M+1) finite Bezier coefficients (one row "
                        "per actuated joint), 2 <= M <= 12", source=source, key="hzd_alpha")
    if not (np.issubdtype(tr.dtype, np.number) and tr.shape == (2,) and np.isfinite(tr).all()
            and tr[1] > tr[0]):
        raise SpecError("expected (theta_plus, theta_minus), finite and increasing",
                        source=source, key="hzd_theta_range")
    return {"hzd": {"alpha": a.astype(float), "theta_plus": float(tr[0]),
                    "theta_minus": float(tr[1]), "degree": a.shape[1] - 1}}


def _robot(d: dict, source: str) -> dict:
    """``{"robot_record": {...}}`` from a chain robot's gait (its ``robot_json``: the
    model-file record it was solved for; checked when the gait's robot is built)."""
    if "robot_json" not in d:
        return {}
    try:
        record = json.loads(str(d["robot_json"]))
        if not (isinstance(record, dict) and isinstance(record.get("leg"), list)):
            raise ValueError
    except ValueError:
        raise SpecError("robot_json is not a robot record (a model file's [robot] table)",
                        source=source, key="robot_json") from None
    return {"robot_record": record}


def _width(record: dict | None) -> int:
    """The coordinates of a gait's robot: a chain's links (legs twice, the torso), or the
    five-link robot's 5."""
    if record is None:
        return 5
    return 2 * len(record["leg"]) + (1 if record.get("torso") else 0)


def _params(d: dict, source: str) -> dict:
    """``{"params": {...}}`` from the file's ``params_json`` (the model it was made with)."""
    if "params_json" not in d:
        return {}
    try:
        params = json.loads(str(d["params_json"]))
        if not all(k in params for k in ("m", "I", "l", "d", "g")):
            raise ValueError
    except ValueError:
        raise SpecError("params_json is not a parameter record", source=source,
                        key="params_json") from None
    return {"params": params}


#: Optional arrays and their shapes: (rows, columns); "n" = the samples, "f" = fine grid,
#: "w" = the robot's coordinates (the five-link robot's 5).
_OPTIONAL = {"tau": ("n", "w"), "K": ("n", None), "P": ("n", None), "V": ("n", None),
             "foot": ("n", 2), "grf": ("n", 2), "t_fine": ("f", None), "q_fine": ("f", "w"),
             "dq_fine": ("f", "w"), "ddq_fine": ("f", "w"), "tau_fine": ("f", "w"),
             "V_fine": ("f", None), "grf_fine": ("f", 2), "hs_q": ("w", None),
             "hs_dq_minus": ("w", None), "hs_dq_plus": ("w", None), "hs_q_next": ("w", None),
             "hs_dq_next": ("w", None), "hs_impulse": (2, None)}


def _check_arrays(d: dict, n: int, source: str, width: int = 5) -> None:
    """Every array gaitopt reads: shapes, finite values, time that does not run back."""
    if np.any(np.diff(d["t"]) < 0) or not d["t"][-1] > d["t"][0]:
        raise SpecError("time must not decrease and must end after it starts", source=source,
                        key="t")
    nf = d["t_fine"].shape[0] if "t_fine" in d and d["t_fine"].ndim == 1 else None
    for k, (rows, cols) in _OPTIONAL.items():
        if k not in d:
            continue
        a = d[k]
        want_rows = {"n": n, "f": nf, "w": width}.get(rows, rows)
        cols = width if cols == "w" else cols
        shape = (want_rows,) if cols is None else (want_rows, cols)
        if want_rows is None or a.shape != shape:
            raise SpecError(f"shape {a.shape}, expected {shape}", source=source, key=k)
        if not np.issubdtype(a.dtype, np.number) or not np.isfinite(a).all():
            raise SpecError("contains NaN, inf or non-numbers", source=source, key=k)
    if nf is not None:
        if nf < 2 or np.any(np.diff(d["t_fine"]) < 0) or not d["t_fine"][-1] > d["t_fine"][0]:
            raise SpecError("the fine time grid must have 2+ points, not decrease and end "
                            "after it starts", source=source, key="t_fine")
        missing = [k for k in ("q_fine", "dq_fine", "ddq_fine") if k not in d]
        if missing:
            raise SpecError(f"t_fine without {', '.join(missing)}", source=source,
                            key=missing[0])
