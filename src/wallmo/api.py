"""wallmo's Python API: run scenarios on the WallMo SSP, with your own FMUs in place of ours.

    import wallmo

    r = wallmo.run("lift", strategy="robust", payload=130.0)
    r.summary["max_path_error_mm"]          # figures of merit, units in their names
    r.table                                 # the result as results.csv holds it
    r.provenance                            # what produced it (SSP hash, every parameter)
    wallmo.run("install", fmus={"controller": "My.fmu"})       # a substitute controller
    wallmo.check_fmu("controller", "My.fmu")                    # its interface mismatches
    wallmo.export("for-others")             # portable FMUs, SSP, FMI Cross-Check layout

The command line (``wallmo run``, ``compare``, ``check --fmu``) is built on these
calls.  Every quantity is SI unless its name says otherwise (``_mm``, ``_mrad``).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from . import analysis
from .control.controller import STRATEGY_IDS
from .operation import scenarios
from .robot.params import DEFAULT, RobotParams
from .signals import FIELDS, UNITS
from .system.masters import MASTERS as MASTER_TABLE, run_function
from .system.masters.run import Run, RunError

__all__ = ["MASTERS", "FIELDS", "UNITS", "Result", "RunError", "RunFailed", "run", "compare", "check_fmu",
           "path_error", "targets", "target_miss", "targets_hit", "efforts_within_limits", "end_stop_time",
           "nan_values", "summary_json", "export"]

#: The co-simulation masters a run can use (their table: wallmo.system.masters.MASTERS).
MASTERS = tuple(MASTER_TABLE)


@dataclass
class Result:
    """One run: ``data`` (the aligned result, rows from t = h; fields of :data:`wallmo.FIELDS`,
    units :data:`wallmo.UNITS`), ``summary`` (figures of merit, the unit in each key's name),
    ``provenance`` (scenario, strategy, master, SSP file and SHA-256, every parameter value,
    substituted components, wallmo version) and ``run`` (the lower-level record).  ``error`` is
    None for a finished run; a run that failed part way (:class:`RunFailed`) has the one-line
    reason there and the steps it completed in ``data``."""

    scenario: str
    strategy: str
    master: str
    data: np.ndarray
    summary: dict[str, Any]
    provenance: dict[str, Any]
    run: Run | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the run finished."""
        return self.error is None

    @property
    def table(self) -> np.ndarray:
        """The result with path error columns (path_error_mm, angle_error_mrad) and the
        reference NaN before the controller's first one: what results.csv holds."""
        return analysis.result_table(self.data)

    def path_error(self) -> tuple[np.ndarray, np.ndarray]:
        """(position error [m], angle error [rad]) of every row (see :func:`path_error`)."""
        return path_error(self)


class RunFailed(RunError):
    """A run that failed part way (e.g. a component returned fmi2Error): ``result`` holds what it
    completed, with ``result.error`` the one-line reason."""

    def __init__(self, message: str, result: Result, detail: str = ""):
        super().__init__(message, result.data, detail)
        self.result = result


def runner(master: str) -> Callable[..., Run]:
    """The run function of a master (RunError for an unknown one, or one not installed)."""
    try:
        return run_function(master)
    except ValueError as e:
        raise RunError(str(e)) from None


def default_ssp() -> Path:
    """The built WallMo.ssp (in this checkout's build/, or an installed wallmo's folder in the
    per-user cache), built first if anything changed (RunError if this installation has no FMU
    sources to build from)."""
    from .system.fmu_build.project import ensure_built
    from .system.fmu_build.sources import ProjectError

    try:
        return ensure_built()["ssp"]
    except ProjectError as e:
        raise RunError(str(e)) from None


def run(scenario: str = scenarios.DEFAULT_SCENARIO, strategy: str = "nominal", master: str = "fmpy", *,
        ssp: str | os.PathLike | None = None, fmus: Mapping[str, str | os.PathLike] | None = None,
        progress: Callable[[int, int], None] | None = None, **params: Any) -> Result:
    """Run ``scenario`` with the controller ``strategy`` ("nominal", "paper", "robust") on the SSP
    under ``master`` ("fmpy" or "libcosim").

    ``params`` are the scenario's parameters (``wallmo scenarios`` lists them): e.g.
    ``payload`` [kg], ``step`` [s] (communication step), ``stop_time`` [s], ``h_int`` [s],
    ``s_max`` [m/s or rad/s], ``q0`` [rad, m, rad], ``profile`` (a joystick CSV path).
    ``ssp`` defaults to the built WallMo.ssp (:func:`default_ssp`).  ``fmus`` ({"plant" | "controller" |
    "joystick": FMU path}) take those components' places; each is checked against the
    component's interface first (:func:`check_fmu`).  ``progress(k, n)`` is called after step
    k of n.  Raises RunError (one-line message) if the run cannot start (an unknown master,
    scenario, strategy or component, a bad file, a value a component refuses before the first
    step), :class:`RunFailed` (with the completed steps) if it fails part way.
    """
    runner_ = runner(master)
    ssp = Path(ssp) if ssp is not None else default_ssp()
    try:
        record = runner_(ssp, scenario, strategy, progress=progress, fmus=fmus, **params)
    except RunError as e:
        if e.data is None:
            raise
        data, record = e.data, e.run
        if record is not None:      # the whole provenance of the run, and the steps it did
            partial = Result(scenario, record.strategy, master, data, record.summary,
                             {**provenance({record.strategy: record}), "error": str(e)}, record, str(e))
        else:
            partial = Result(scenario, strategy, master, data, analysis.summary(data) if len(data) else {},
                             {"scenario": scenario, "strategy": strategy, "master": master,
                              "wallmo_version": wallmo_version(), "error": str(e)}, None, str(e))
        raise RunFailed(str(e), partial, e.detail) from None
    if scenario == "lift":
        record.summary[scenarios.LIFT_TIME[0]] = analysis.lift_time(record.data)
    return Result(scenario, record.strategy, master, record.data, record.summary,
                  provenance({record.strategy: record}), record)


def compare(scenario: str, strategies: Sequence[str] | None = None, master: str = "fmpy", *,
            ssp: str | os.PathLike | None = None, fmus: Mapping[str, str | os.PathLike] | None = None,
            progress: Callable[[str], Callable[[int, int], None] | None] | None = None,
            **params: Any) -> dict[str, Result]:
    """{strategy: Result} of ``scenario`` run with each of ``strategies`` (default: all), the
    other arguments as :func:`run`; ``progress(strategy)`` may return each run's step callback."""
    if "strategy" in params:
        raise TypeError("compare() runs every strategy (or those of `strategies`) and takes no "
                        "`strategy`: use strategies=[...], or wallmo.run(..., strategy=...) for one")
    refuse_compare(fmus)
    ssp = Path(ssp) if ssp is not None else default_ssp()
    return {s: run(scenario, s, master, ssp=ssp, fmus=fmus, progress=progress(s) if progress else None,
                   **params)
            for s in (strategies or list(STRATEGY_IDS))}


def refuse_compare(fmus: Mapping[str, str | os.PathLike] | None) -> None:
    """RunError if ``compare`` cannot run with the substitutes ``fmus``: a controller without our
    'strategy' parameter would run its own law three times under three names."""
    from .system.masters import substitute
    from .system.masters.run import checked_substitutes

    problem = substitute.compare_problem(checked_substitutes(fmus))
    if problem:
        raise RunError(problem)


def check_fmu(component: str, fmu: str | os.PathLike, ssp: str | os.PathLike | None = None,
              scenario: str = scenarios.DEFAULT_SCENARIO, strategy: str = "nominal", *,
              strict: bool = False, **params: Any) -> list[str]:
    """Why ``fmu`` cannot take ``component``'s ("plant", "controller", "joystick") place in the
    SSP: one line per mismatch (a connector the SSD wires that is missing or differs in
    causality, type or unit; a parameter the run of ``scenario`` with ``params`` sets that is
    missing, of another type or out of the candidate's range; what fmpy's validation rejects).
    Empty if it fits.  A connector whose unit the FMU does not declare (pythonfmu cannot) is a
    UserWarning "unit not declared", or with ``strict`` a mismatch.  RunError (one line) for an
    unknown component, scenario or parameter, or a file that is not an FMU or not a readable SSP."""
    import warnings

    fit = interface_fit(component, fmu, ssp, scenario, strategy, strict, **params)
    for line in fit.warnings:
        warnings.warn(line, UserWarning, stacklevel=2)
    return fit.problems


def interface_fit(component: str, fmu: str | os.PathLike, ssp: str | os.PathLike | None = None,
                  scenario: str = scenarios.DEFAULT_SCENARIO, strategy: str = "nominal",
                  strict: bool = False, **params: Any):
    """:func:`check_fmu`'s findings as a :class:`wallmo.system.masters.substitute.Fit` (problems, warnings),
    for the parameter values a run of ``scenario`` with ``params`` would use."""
    import zipfile

    from .system.masters import substitute
    from .system.masters.resolved_scenario import resolve
    from .system.masters.run import checked_substitutes, refuse_unreached, unreadable_ssp

    ssp = Path(ssp) if ssp is not None else default_ssp()
    if not ssp.is_file():
        raise RunError(f"{ssp}: no such SSP file")
    fmus = checked_substitutes({component: fmu})
    try:
        resolved = resolve(scenario, strategy, params)
    except ValueError as e:
        raise RunError(str(e)) from None
    try:
        fit = substitute.interface_report(ssp, component, fmus[component],
                                          substitute.without_our_choices(resolved.values, fmus), strict)
    except (OSError, KeyError, zipfile.BadZipFile) as e:
        raise RunError(unreadable_ssp(ssp, e)) from None
    fit.problems.extend(substitute.validation_problems(fmus[component]))
    try:                    # a parameter the run would refuse as reaching nothing
        refuse_unreached(resolved, fmus)
    except RunError as e:
        fit.problems.append(f"{fmus[component]}: {e}")
    return fit


def export(out: str | os.PathLike) -> list[Path]:
    """Write the FMUs and the SSP for other tools into folder ``out``: the portable FMUs
    (linux64 and win64), WallMo.ssp holding them and the FMI Cross-Check layout
    ``fmus/2.0/cs/<platform>/wallmo/<version>/<Model>/`` (the FMU, its reference result,
    input, ``_ref.opt`` and README.md), with SHA256SUMS last; return the paths written.
    ``out`` may be new, empty or an earlier export, which is replaced.  RunError (one line)
    if it cannot be made: another folder's files in ``out``, ``out`` not writable, no
    FMU sources to build from, no compiler for the Windows front end."""
    from .system.export.folder import ExportError
    from .system.export.folder import export as export_to
    from .system.fmu_build.sources import ProjectError

    try:
        return export_to(out, wallmo_version())
    except (ExportError, ProjectError, OSError) as e:
        raise RunError(str(e)) from None


# -- what a test asserts on ------------------------------------------------------------

def _data(result: Result | np.ndarray) -> np.ndarray:
    return result.data if isinstance(result, Result) else result


def path_error(result: Result | np.ndarray, p: RobotParams = DEFAULT) -> tuple[np.ndarray, np.ndarray]:
    """(position error [m], angle error [rad]) of every row: the tool pose's distance from the
    active primitive's path (Lift: |x - x_ref|, Move: |y - y_ref|, Slide: along the y(theta)
    relation; hold: the pose).  NaN on the rows before the controller's first reference."""
    return analysis.path_error(_data(result), p)


def targets(scenario: str, **params: Any) -> dict[str, float]:
    """A scenario's target values (install: rail_x [m] and seat_y [m] of the panel top, theta
    [rad]); empty for a scenario without targets."""
    return dict(scenarios.get(scenario, **{k: v for k, v in params.items() if k != "profile"}).targets)


def target_miss(result: Result | np.ndarray, scenario_targets: Mapping[str, float]) -> tuple[float, float]:
    """(distance [m] of the final panel top from (rail_x, seat_y), final |theta - theta target| [rad])."""
    end = _data(result)[-1]
    miss = math.hypot(float(end["x"]) - scenario_targets["rail_x"], float(end["y"]) - scenario_targets["seat_y"])
    return miss, abs(float(end["theta"]) - scenario_targets.get("theta", 0.0))


def targets_hit(result: Result | np.ndarray, scenario_targets: Mapping[str, float],
                position: float = scenarios.POSITION_TOLERANCE,
                angle: float = scenarios.ANGLE_TOLERANCE) -> bool:
    """Whether the run ends seated: :func:`target_miss` within ``position`` [m] and ``angle`` [rad]."""
    miss, dth = target_miss(result, scenario_targets)
    return miss <= position and dth <= angle


def efforts_within_limits(result: Result | np.ndarray, p: RobotParams = DEFAULT, rtol: float = 1e-9) -> bool:
    """Whether every applied drive effort |tau_i| stays within its limit tau_max_i [N.m, N, N.m]
    (relative tolerance ``rtol`` for rounding)."""
    data = _data(result)
    return all(bool(np.all(np.abs(data[f"tau{i + 1}"]) <= p.tau_max[i] * (1 + rtol))) for i in range(3))


def end_stop_time(result: Result | np.ndarray) -> float:
    """Time [s] any joint spends at an end stop (sum over the joints)."""
    s = analysis.summary(_data(result))
    return sum(s[f"end_stop_{i}_s"] for i in (1, 2, 3))


def nan_values(result: Result | np.ndarray) -> int:
    """Number of non-finite values in the result's floating-point columns (a substitute
    controller's reference that it does not output is not counted: see analysis.reported)."""
    return analysis.nan_values(_data(result))


# -- provenance and summary.json -------------------------------------------------------

def json_value(v: Any) -> Any:
    """``v`` for strict JSON: an infinite or NaN number is null (JSON has neither), numpy scalars
    are plain numbers, tuples are lists."""
    if isinstance(v, dict):
        return {str(k): json_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_value(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):    # a numpy scalar
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def wallmo_version() -> str:
    """The installed wallmo's version."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("wallmo")
    except PackageNotFoundError:
        from . import __version__
        return __version__


def provenance(runs: Mapping[str, Run]) -> dict[str, Any]:
    """What produced a set of runs: scenario, strategies, master, SSP (file name and SHA-256),
    every parameter value used, substituted components (file and SHA-256) and the wallmo version."""
    from .system.masters.run import file_sha256

    first = next(iter(runs.values()))
    used = {k: v for k, v in first.used.items() if k not in ("fmu_parameters", "components")}
    out = {"wallmo_version": wallmo_version(), "scenario": first.scenario, "strategies": list(runs),
           "master": first.master, "ssp": {"file": first.ssp, "sha256": first.ssp_sha256},
           "parameters": used,
           "fmu_parameters": {n: r.used.get("fmu_parameters", {}) for n, r in runs.items()}}
    if "components" in first.used:
        out["components"] = first.used["components"]
    if used.get("profile") is not None:
        out["profile_sha256"] = file_sha256(used["profile"])
    return out


def summary_json(results: Mapping[str, Result]) -> str:
    """summary.json of one or more runs: one object per strategy (the figures of merit; null:
    never reached or not defined) and ``provenance`` (with ``error`` for a failed run); strict JSON."""
    doc: dict[str, Any] = {n: r.summary for n, r in results.items()}
    records = {n: r.run for n, r in results.items() if r.run is not None}
    doc["provenance"] = (provenance(records) if len(records) == len(results)
                         else dict(next(iter(results.values())).provenance))
    errors = [r.error for r in results.values() if r.error]
    if errors:
        doc["provenance"]["error"] = errors[0]
    return json.dumps(json_value(doc), indent=1, sort_keys=True, allow_nan=False, default=str) + "\n"
