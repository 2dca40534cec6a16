"""Run the WallMo SSP under libcosim (the ``libcosimpy`` wheel), in-process, into wallmo's result form.

libcosim facts this module relies on (libcosimpy 0.0.6, measured):

* it reads the SSD's OSP FixedStepAlgorithm annotation and applies each component's
  *first* component-level ParameterBinding itself (it ignores system-level ones, and an
  unknown name only logs a warning: :func:`wallmo.system.ssp.format.check_ssp` runs first);
* its C API cannot choose among parameter sets, nor does wallmo set values behind its back:
  a run whose parameters differ from what the SSP's bindings and the FMU defaults give
  runs a per-run copy whose bindings hold the run's values
  (:func:`wallmo.system.ssp.format.rebind_ssp`).  The install scenario runs WallMo.ssp unchanged;
* it starts every input at the connected output's initialised value (fmpy: 0.0); the
  controller ignores its first step's inputs, so the results agree;
* time is an integer number of nanoseconds, so the step must be a whole number of ns;
* an FMU that fails its initialisation (fmi2Error) makes libcosim abort the whole process
  (a ``cosim::error`` escapes a worker thread): each FMU is therefore initialised once under
  fmpy with the run's values first, and a failure is a RunError with the FMU's message;
* after step k its last-value observer holds the values at (k + 1) h: row k of the result
  is at t = (k + 1) h, as in fmpy's aligned result.
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ...operation import scenarios
from ...simulation import DTYPE
from . import interrupts
from .run import (SOURCES, Run, RunError, checked_substitutes, communication_points, exception_said, finish_run,
                  fmu_error, prepare_run, ssp_with_profile)
from ..presentation.text import one_line
from ..ssp.format import COMPONENTS, bound_values, fmu_variables, rebind_ssp
from .substitute import OPTIONAL_CONNECTORS

NS_PER_S = 1_000_000_000


def _start_value(v) -> Any:
    """The typed start value of an fmpy ModelVariable (None if it has none)."""
    if v.start is None:
        return None
    if v.type == "Real":
        return float(v.start)
    if v.type in ("Integer", "Enumeration"):
        return int(v.start)
    if v.type == "Boolean":
        return v.start in (True, "true", "1")
    return v.start


def applies_unchanged(ssp: str | os.PathLike, values: dict[str, Any]) -> bool:
    """Whether libcosim, running ``ssp`` as it is, starts from ``values`` ('component.variable'
    -> value): each is the SSD's component-level binding or, if unbound, the FMU's default."""
    bound = bound_values(ssp)
    fmus = fmu_variables(ssp)
    for key, value in values.items():
        comp, _, var = key.partition(".")
        have = bound[key] if key in bound else _start_value(fmus[comp][var])
        if have != value or type(have) is not type(value):
            return False
    return True


def run_libcosim(ssp: str | os.PathLike, scenario: str = scenarios.DEFAULT_SCENARIO,
                 strategy: str | int = "nominal", step: float | None = None,
                 stop_time: float | None = None, check: bool = True,
                 progress: Callable[[int, int], None] | None = None,
                 fmus: Mapping[str, str | os.PathLike] | None = None, **params: Any) -> Run:
    """Run ``scenario`` on the packed SSP under libcosim; return the result (rows from t = h).

    Arguments as :func:`wallmo.system.masters.run.run_fmpy`.
    """
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import get_last_error_message

    fmus = checked_substitutes(fmus)
    ssp, resolved, values, n = prepare_run(ssp, scenario, strategy, step, stop_time, check, params, fmus)
    sc = resolved.scenario
    step_ns = int(round(sc.step * NS_PER_S))
    if abs(step_ns - sc.step * NS_PER_S) > 1e-3 or step_ns < 1:
        raise RunError(f"step {sc.step} s is not a whole number of nanoseconds (libcosim's time unit)")
    log_output_level(CosimLogLevel.FATAL)      # FMU errors come back in the RunError, on one line
    messages = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="wallmo_libcosim_") as tmp:
        run_ssp = ssp_with_profile(ssp, resolved, Path(tmp), fmus)
        if not applies_unchanged(run_ssp, values):
            run_ssp = rebind_ssp(run_ssp, values, Path(tmp) / "run.ssp")
        with contextlib.redirect_stderr(messages), interrupts.deferred():
            _initialise_each(run_ssp, values, Path(tmp), messages)
            try:
                ex = CosimExecution.from_ssp_file(str(run_ssp), step_size=step_ns)
            except AssertionError:
                raise RunError(f"libcosim cannot load {ssp}: {one_line(get_last_error_message())}") from None
            # The execution holds the observer by a raw pointer and its FMUs live in tmp: it is
            # destroyed here, before both, on every path.  Left to the garbage collector (a
            # failed run's traceback keeps this frame alive), it was destroyed at some later
            # moment and crashed the process (seen as a segfault in a later test).
            observer = CosimObserver.create_last_value()
            try:
                data, done = _simulate(ex, observer, n, sc.step, progress)
                last = one_line(get_last_error_message()) if done < n else ""
            finally:
                del ex
                del observer
            if done < n:
                detail = messages.getvalue().strip().splitlines()
                said = one_line(detail[-1]) if detail else component_said(last)
                raise RunError(f"{said}; stopped at t = {done * sc.step:.6g} s, after {done} of {n} steps",
                               data[:done], f"libcosim: {last}",
                               finish_run("libcosim", ssp, resolved, values, data[:done], messages.getvalue(),
                                          fmus, n))
    return finish_run("libcosim", ssp, resolved, values, data, messages.getvalue(), fmus)


def component_said(last_error: str) -> str:
    """What a component said, from libcosim's last error message ("Simulation error: joystick:
    Model error: stick lost at t = 0.1 s" -> "joystick: stick lost at t = 0.1 s"); the message
    itself if it is not of that form, "a step failed" if it is empty."""
    m = re.fullmatch(r"(?:[\w ]+ error: )?(\w+): Model error: (.+)", last_error)
    return f"{m[1]}: {exception_said(m[2])}" if m else last_error or "a step failed"


def _initialise_each(ssp: Path, values: dict[str, Any], tmp: Path, messages: io.StringIO) -> None:
    """Initialise every FMU of ``ssp`` once under fmpy with its share of ``values``; RunError
    with the FMU's message if one fails (libcosim would abort the process instead)."""
    import fmpy.fmi2 as fmi2
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException

    logged: list[str] = []
    callbacks = fmi2.fmi2CallbackFunctions()        # the FMUs' log goes to ``logged``, not stdout
    callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(
        lambda env, name, status, category, message: logged.append(message.decode(errors="replace")))
    callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
    callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
    fmus = fmu_variables(ssp)
    with zipfile.ZipFile(ssp) as zf:
        sources = {c: COMPONENTS[c] for c in fmus}
        for comp, model in sources.items():
            path = tmp / f"init_{model}.fmu"
            path.write_bytes(zf.read(f"resources/{model}.fmu"))
            md_vars = fmus[comp]
            md = read_model_description(str(path), validate=False)     # a substitute's own identifier
            fmu = fmi2.FMU2Slave(guid=md.guid, modelIdentifier=md.coSimulation.modelIdentifier,
                            unzipDirectory=extract(str(path), str(tmp / f"init_{model}")), instanceName=comp)
            interrupts.checkpoint()
            fmu.instantiate(callbacks=callbacks)
            try:
                fmu.setupExperiment(startTime=0.0)
                for key, value in values.items():
                    c, _, var = key.partition(".")
                    if c == comp:
                        v = md_vars[var]
                        setter = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Boolean": fmu.setBoolean,
                                  "String": fmu.setString}[v.type]
                        setter([v.valueReference], [value.encode() if v.type == "String" else value])
                fmu.enterInitializationMode()
                fmu.exitInitializationMode()
                fmu.terminate()
            except FMICallException as e:
                said, call = fmu_error(e, messages.getvalue().strip() or "\n".join(logged), "", comp)
                raise RunError(f"{said} (before the first step)", None, call) from None
            finally:
                fmu.freeInstance()


def _guid(fmu: bytes) -> str:
    from fmpy import read_model_description

    return read_model_description(io.BytesIO(fmu), validate=False).guid


def _simulate(ex, observer, n: int, step: float,
              progress: Callable[[int, int], None] | None = None) -> tuple[np.ndarray, int]:
    """(result, steps done): n steps of ``ex``, recording SOURCES after each (then
    ``progress(k, n)``); fewer steps done than n if a step failed (the rows after are zeros)."""
    ex.add_observer(observer)
    slaves = {s.name.decode(): s.index for s in ex.slave_infos()}
    refs = {comp: {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(i)}
            for comp, i in slaves.items()}
    readers = {0: observer.last_real_values, 1: observer.last_integer_values, 3: observer.last_boolean_values}
    groups: dict[tuple[str, int], list[tuple[str, int]]] = {}
    absent = []
    for field, (comp, var) in SOURCES.items():
        if comp in refs and var in refs[comp]:
            ref, kind = refs[comp][var]
            groups.setdefault((comp, kind), []).append((field, ref))
        elif (comp, var) in OPTIONAL_CONNECTORS:       # a substitute without it
            absent.append(field)
        else:
            raise RunError(f"libcosim's {comp} has no variable {var}: is the SSP a WallMo SSP?")
    data = np.zeros(n, DTYPE)
    data["time"] = communication_points(n, step)
    for field in absent:
        data[field] = np.nan
    for k in range(n):
        if not ex.step():
            return data, k
        interrupts.checkpoint()
        row = data[k]
        for (comp, kind), fields in groups.items():
            got = readers[kind](slaves[comp], [ref for _, ref in fields])
            for (field, _), value in zip(fields, got):
                row[field] = value
        if progress is not None:
            progress(k + 1, n)
    return data, n
