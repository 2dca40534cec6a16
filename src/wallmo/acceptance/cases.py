"""The acceptance cases and their criteria, as plain functions (pytest drives them: test_acceptance)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .. import api
from ..operation import scenarios
from ..robot.params import DEFAULT
from ..system.studies import cases as study_cases
from .criteria import (AtRest, EffortsWithinLimits, Finite, MeasuredRun, NoEndStop, OnPath, Reaches, Seated,
                       Travels)

#: Seat tolerances of install: panel top from its seat [m], panel angle [rad].
SEAT_POSITION = scenarios.POSITION_TOLERANCE
SEAT_ANGLE = scenarios.ANGLE_TOLERANCE
#: Largest path error of a saturation case [m] (the study's goal, 1.5 mm).
PATH_ERROR = scenarios.POSITION_TOLERANCE
#: Largest angle error of a saturation case [rad] (the seat's angle tolerance).
ANGLE_ERROR = scenarios.ANGLE_TOLERANCE
#: Where a released stroke must come to rest: between these shares of the distance its stick
#: asked for (docs/acceptance.md: what our strategies reach, and why).
TRAVEL_SHARE = (0.1, 1.5)
#: A released stroke runs this long here [s] (the study's 0.4 s and time to come to rest), and is
#: at rest when its speed along the path stays below REST_SPEED [m/s or rad/s] over the run's
#: last REST_WINDOW [s].
REST_RUN, REST_SPEED, REST_WINDOW = 0.6, 2e-3, 0.1
#: Invalid plant states the controller must hold still on: (q, qd) [rad, m, rad], [rad/s, m/s, rad/s].
INVALID_STATES = (
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),          # what a master sends before its first exchange
    (tuple(hi + 0.5 for hi in DEFAULT.q_max), (0.0, 0.0, 0.0)),
    (tuple(lo - 0.5 for lo in DEFAULT.q_min), (0.0, 0.0, 0.0)),
)


@dataclass(frozen=True)
class RunCase:
    """A scenario run on the SSP and the criteria its result must meet."""

    id: str
    scenario: str
    params: dict[str, Any] = field(default_factory=dict, hash=False)
    study_case: study_cases.StudyCase | None = None
    #: what its run must meet (wallmo.acceptance.criteria)
    criteria: tuple = ()
    kind: str = "run"

    def run_params(self, bounds: dict[float, dict[str, float]] | None) -> dict[str, Any]:
        """The scenario parameters (a study case's, changed by ``params``); a Lift-up stroke lasts
        1.3 times its time-optimal time."""
        if self.study_case is None:
            return dict(self.params)
        b = bounds[self.study_case.payload]["free"] if self.study_case.timed else None
        return self.study_case.params(b, **self.params)


@dataclass(frozen=True)
class ProbeCase:
    """A check of one component FMU on its own (run in a separate process)."""

    id: str
    probe: str              #: "startup-hold" or "bad-inputs"
    component: str
    kind: str = "probe"


def _stroke_id(c: study_cases.StudyCase) -> str:
    return f"{c.name}-{c.payload:g}kg"


#: What every run must meet.
EVERY_RUN = (NoEndStop(), Finite(), EffortsWithinLimits())


def stroke_criteria(c: study_cases.StudyCase) -> tuple:
    """A stroke stays on its path and makes the progress its stick asks for: with the stick held
    (Lift up) the panel rises LIFT_DISTANCE within the run (LIFT_WINDOW times the time-optimal
    time); with the stick released it comes to rest, near the distance the stick asked for."""
    progress = ((Reaches(scenarios.LIFT_DISTANCE),) if c.timed
                else (Travels(*TRAVEL_SHARE), AtRest(REST_SPEED, REST_WINDOW)))
    return (OnPath(PATH_ERROR, ANGLE_ERROR), *progress, *EVERY_RUN)


CASES: list[RunCase | ProbeCase] = (
    [RunCase("install", "install", criteria=(Seated(SEAT_POSITION, SEAT_ANGLE), *EVERY_RUN))]
    + [RunCase(_stroke_id(c), c.primitive, {} if c.timed else {"stop_time": REST_RUN}, c, stroke_criteria(c))
       for c in study_cases.cases()]
    + [ProbeCase("startup-hold", "startup-hold", "controller")]
    + [ProbeCase(f"bad-inputs-{comp}", "bad-inputs", comp) for comp in ("plant", "controller", "joystick")]
)
#: A quick subset: one case of each kind.
QUICK = ("interface", "install", "lift+3-130kg", "startup-hold", "bad-inputs-controller")


def quick(components) -> tuple[str, ...]:
    """The quick subset for a run with candidates for ``components``: QUICK and the bad-input
    probe of each candidate (a joystick candidate is probed, not only our controller)."""
    return QUICK + tuple(f"bad-inputs-{c}" for c in components if f"bad-inputs-{c}" not in QUICK)


def run_failures(case: RunCase, result: api.Result) -> list[str]:
    """The criteria ``result`` (a finished run of ``case``) misses, one short text each (empty:
    the case passes)."""
    run = MeasuredRun(result.run.resolved.scenario, result.data)
    return [f for criterion in case.criteria for f in criterion.failures(run)]
