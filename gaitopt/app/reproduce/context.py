"""The shared state of ``gaitopt reproduce``: where to write, how finely, the report being
built, and the artefacts one stage hands to the next (each computed on demand, so every
stage can run alone with ``--only``)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from gaitopt.app.report import Report
from gaitopt.app.examples import examples_dir
from gaitopt.app.results import gait_summary
from gaitopt.app.spec import load_problem
from gaitopt.core.gait import Gait
from gaitopt.model.biped import BipedModel


def repo_dir(name: str) -> Path:
    """The built-in ``problems/`` or ``controllers/`` (installed with the package)."""
    return examples_dir(name)


@dataclass
class ReproduceContext:
    """Attributes:
        out: the report folder.
        quick: coarse meshes and fewer steps.
        report: the report being built; summary: its ``summary.json``.
        say: progress reporter.
        designed: the four designed thesis gaits in order of speed (set by the design
            stage, or designed on demand: only the fast one).
        fast: the fast case's design summary row (step_period, energy_input,
            repeatability_error, ...).
        periodic: the walk-control gait (set by the periodic stage, or solved on demand;
            None if it failed).
    """

    out: Path
    quick: bool
    report: Report
    summary: dict
    say: Callable[[str], None]
    designed: list[Gait] | None = None
    fast: dict | None = None
    periodic: Gait | None = None
    _periodic_done: bool = field(default=False, repr=False)

    def folder(self, section: str, name: str) -> Path:
        """A new folder for one result of a section, ``out/section/name``."""
        path = self.out / section / name
        path.mkdir(parents=True)
        return path

    @property
    def problems(self) -> Path:
        return repo_dir("problems")

    @property
    def controllers(self) -> Path:
        return repo_dir("controllers")

    @property
    def nlp_overrides(self) -> list[str]:
        return (['nlp.intervals=16', 'nlp.ipopt.compile="off"', 'nlp.ipopt.max_iter=400']
                if self.quick else [])

    @property
    def steps(self) -> int:
        return 4 if self.quick else 10

    def fast_design(self) -> tuple[Gait, dict]:
        """The fast thesis case (Vp = 1.4502 m/s), designed by IDAS, and its summary row."""
        if self.designed is None:
            spec = load_problem(self.problems / "thesis-case4.toml")
            model = BipedModel(spec.params)
            from gaitopt.design import design_gait
            gait = design_gait(spec, model)
            self.designed, self.fast = [gait], gait_summary(gait, model)
        return self.designed[-1], self.fast

    def periodic_reference(self) -> Gait | None:
        """The periodic walk-control gait, solved if the periodic stage has not run."""
        if not self._periodic_done:
            from gaitopt.nlp.solve import solve_problem
            spec = load_problem(self.problems / "walk-control.toml", self.nlp_overrides)
            _, res = solve_problem(spec)
            self.set_periodic(res)
        return self.periodic

    def set_periodic(self, res) -> None:
        self._periodic_done = True
        if res is not None and res.ipopt_converged:
            self.periodic = res.gait
