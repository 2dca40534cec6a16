"""Run the WallMo SSP under fmpy's co-simulation master and bring the result into wallmo's form.

fmpy facts this module handles (fmpy 0.3.32, measured):

* ``simulate_ssp`` ignores the SSD's ParameterBindings: the parameter set is
  built here, with typed values (:func:`wallmo.system.ssp.format.fmpy_parameter_set`);
* it cannot set String parameters: a custom joystick profile is embedded in a
  per-run copy of the SSP's joystick FMU;
* it adds up the time step by step and runs while ``time < stop_time``: we ask
  for (n - 1/2) steps' worth so that exactly n steps are taken;
* the row it labels t holds the values at t + h: :func:`align_fmpy` relabels.
  fmpy records no row for the initial values, so an aligned result starts at
  t = h.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import math
import os
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...analysis import summary
from ...operation import scenarios
from ...signals import FIELDS, UNITS
from ...simulation import DTYPE
from ..presentation.text import one_line
from ..ssp.format import check_ssp, embed_profile_in_ssp, fmpy_parameter_set
from . import interrupts, substitute
from .resolved_scenario import ResolvedScenario, resolve

#: Source connector of every result field: (component, variable).
SOURCES: dict[str, tuple[str, str]] = {
    **{f"{s}{i}": ("plant", f"{s}{i}") for s in ("q", "qd", "tau", "sat", "stop") for i in (1, 2, 3)},
    "x": ("plant", "x"), "y": ("plant", "y"), "theta": ("plant", "theta"),
    **{k: ("controller", k) for k in ("x_ref", "y_ref", "theta_ref", "s", "s_dot", "lead")},
    **{k: ("joystick", k) for k in ("mode", "alpha", "knob")},
}


class RunError(RuntimeError):
    """A run that could not be done; the message is for the user, one line.

    ``data``: a run that failed part way holds the result of the steps it completed (rows from
    t = h, as a finished run's), else None.  ``detail``: what the message leaves out for the
    user's sake (e.g. the FMI call that failed and its status), else "".  ``run``: for a run
    that failed part way, its :class:`Run` record (the parameters, SSP and substitutes it ran
    with, the summary of the steps done), else None.
    """

    def __init__(self, message: str, data: np.ndarray | None = None, detail: str = "",
                 run: "Run | None" = None):
        super().__init__(message)
        self.data = data
        self.detail = detail
        self.run = run


@dataclass
class Run:
    """One co-simulation run: its inputs, aligned result and summary."""

    scenario: str
    strategy: str
    master: str
    step: float
    stop_time: float
    params: dict[str, Any]
    data: np.ndarray
    summary: dict[str, Any] = field(default_factory=dict)
    messages: str = ""
    #: Every parameter value the run used: the scenario's (payload, q0, s_max, step, stop_time,
    #: h_int, ...) and the typed 'component.variable' values given to the FMUs.
    used: dict[str, Any] = field(default_factory=dict)
    #: The SSP file that ran and its SHA-256 (of the file as given, before any per-run copy).
    ssp: str = ""
    ssp_sha256: str = ""
    #: The scenario as the run resolved it (its Scenario, with a given profile in place).
    resolved: ResolvedScenario | None = None


#: Most decimals a communication point is rounded to (steps with more are not rounded).
_TIME_DECIMALS_MAX = 12


def communication_points(n: int, step: float) -> np.ndarray:
    """The times k h [s], k = 1..n, rounded to the step's decimals, so that the result's time
    column reads 0.204 and not 0.20400000000000001 (the float product 204 * 0.001)."""
    t = (np.arange(n) + 1) * float(step)
    decimals = -Decimal(repr(float(step))).normalize().as_tuple().exponent
    return np.round(t, max(decimals, 0)) if decimals <= _TIME_DECIMALS_MAX else t


def align_fmpy(raw: np.ndarray, step: float) -> np.ndarray:
    """fmpy's result as a wallmo result: row k (labelled k h by fmpy) is at (k + 1) h."""
    out = np.zeros(len(raw), DTYPE)
    out["time"] = communication_points(len(raw), step)
    names = set(raw.dtype.names)
    for f, (comp, var) in SOURCES.items():
        key = f"{comp}.{var}"
        if key in names:
            out[f] = raw[key]
        elif (comp, var) in substitute.OPTIONAL_CONNECTORS:    # a substitute without it
            out[f] = np.nan
        else:
            raise RunError(f"fmpy's result has no column {key}: is the SSP a WallMo SSP?")
    return out


def unreadable_ssp(ssp: str | os.PathLike, error: Exception) -> str:
    """One line for an SSP that cannot be read: which archive is broken, and how."""
    try:
        with zipfile.ZipFile(ssp) as z:
            bad = z.testzip()
            if bad:
                return f"{ssp}: the archive is corrupt ({bad} fails its CRC check)"
            for name in z.namelist():
                if name.endswith(".fmu"):
                    try:
                        zipfile.ZipFile(io.BytesIO(z.read(name))).close()
                    except zipfile.BadZipFile as e:
                        return f"{ssp}: {name} is not a valid FMU (not a zip archive: {e})"
    except zipfile.BadZipFile as e:
        return f"{ssp}: not a zip archive, so not an SSP (corrupt or truncated?): {e}"
    except OSError as e:
        return f"{ssp}: cannot read: {e.strerror or e}"
    return f"{ssp}: cannot read the SSP: {type(error).__name__}: {error}"


def prepare_run(ssp: str | os.PathLike, scenario: str, strategy: str | int, step: float | None,
                stop_time: float | None, check: bool, params: dict[str, Any],
                fmus: Mapping[str, Path] | None = None
                ) -> tuple[Path, ResolvedScenario, dict[str, Any], int]:
    """(ssp path, the scenario resolved, the typed parameter values the run sets, number of
    steps) of a run, the SSP checked first if ``check``; ``step`` and ``stop_time`` are added to
    ``params``.  RunError on a problem.  The one place a run resolves its scenario: the masters
    hand the :class:`ResolvedScenario` down.

    ``fmus`` ({component: FMU path}) take their components' places (:mod:`.substitute`): each
    must fit the component's interface and have the parameters the run sets.

    ``params`` may hold ``profile``, the path of a joystick CSV (columns time, mode, alpha,
    knob) that replaces the scenario's stick; the run then lasts to its last row unless
    ``stop_time`` is given.  A given ``stop_time`` must be a whole number of steps.
    """
    ssp = Path(ssp)
    if not ssp.is_file():
        raise RunError(f"{ssp}: no such SSP file")
    if check:
        try:
            problems = check_ssp(ssp)
        except (zipfile.BadZipFile, OSError, KeyError, ValueError) as e:
            raise RunError(unreadable_ssp(ssp, e)) from None
        if problems:
            more = f" (and {len(problems) - 1} more: see `wallmo check {ssp}`)" if len(problems) > 1 else ""
            raise RunError(f"{ssp} is inconsistent: {problems[0]}{more}")
    if step is not None:
        params["step"] = step
    if stop_time is not None:
        params["stop_time"] = stop_time
    try:
        resolved = resolve(scenario, strategy, params)
    except ValueError as e:
        raise RunError(str(e)) from None
    sc, values = resolved.scenario, resolved.values
    if "stop_time" in params:
        n = _whole_steps(sc.stop_time, sc.step)
    elif resolved.profile_file is not None:        # play the whole profile
        n = max(1, math.ceil(sc.profile.end_time / sc.step - 1e-9))
    else:                                          # the scenario's end, at the nearest step
        n = sc.n_steps
    if n < 1:
        raise RunError(f"stop time {sc.stop_time:g} s is shorter than one step of {sc.step:g} s")
    too_many = scenarios.steps_problem(n, sc.step, sc.stop_time if "stop_time" in params
                                       else n * sc.step)
    if too_many:
        raise RunError(too_many)
    if fmus:
        if resolved.profile_file is not None and not substitute.has_variable(fmus, "joystick", "scenario"):
            raise RunError(f"the joystick {fmus['joystick']} plays its own stick: it has no 'scenario' "
                           "parameter to play a profile with")
        refuse_unreached(resolved, fmus)
        try:
            values = substitute.without_our_choices(values, fmus)
            substitute.refuse_misfits(ssp, fmus, values)
        except substitute.SubstitutionError as e:
            raise RunError(str(e)) from None
    return ssp, resolved, values, n


#: Parameters that reach the master, not a component (and the profile, checked on its own).
_MASTER_PARAMETERS = ("step", "stop_time", "profile")


def refuse_unreached(resolved: ResolvedScenario, fmus: Mapping[str, Path]) -> None:
    """RunError for a parameter of ``resolved`` that reaches no component with the substitutes
    ``fmus``: it only shapes the stick and the joystick plays its own (it has no 'scenario'
    parameter), or every FMU value it sets is one of our choices the substitutes lack
    (:data:`substitute.OUR_CHOICES`, e.g. setpoint_mode).  A parameter is judged by what it
    changes against the run without it: one given at its default changes nothing and passes."""
    own_stick = not substitute.has_variable(fmus, "joystick", "scenario")
    values = resolved.values
    kept = substitute.without_our_choices(values, fmus)
    for name, value in resolved.params.items():
        if name in _MASTER_PARAMETERS:
            continue
        try:
            without = resolved.without(name)
        except ValueError:          # the others need it: it reaches what it shapes
            continue
        values0 = without.values
        # joystick.scenario only says whether the built-in stick plays: the stick is judged below
        changed = {k for k in set(values) | set(values0) if values.get(k) != values0.get(k)} - {"joystick.scenario"}
        if changed and not changed & set(kept):
            raise RunError(f"parameter {name} = {value!r} reaches no component: it sets "
                           f"{', '.join(sorted(changed))}, which the substitutes "
                           f"({', '.join(str(p) for p in fmus.values())}) do not have")
        if not changed and own_stick and resolved.scenario.profile.to_csv() != without.scenario.profile.to_csv():
            raise RunError(f"parameter {name} = {value!r} reaches no component: it shapes the stick, "
                           f"and the joystick {fmus['joystick']} plays its own (it has no 'scenario' parameter)")


def _whole_steps(stop_time: float, step: float) -> int:
    """The number of steps in a stop time given by the user; RunError if it is not whole."""
    n = int(round(stop_time / step))
    if n >= 1 and abs(n * step - stop_time) > 1e-9 * max(step, stop_time):
        lo, hi = math.floor(stop_time / step), math.ceil(stop_time / step)
        options = " or ".join(f"{k * step:.12g} s" for k in (lo, hi) if k >= 1)
        raise RunError(f"stop time {stop_time:.12g} s is not a whole number of steps of {step:.12g} s: "
                       f"use {options}")
    return n


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file, hex."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def finish_run(master: str, ssp: Path, resolved: ResolvedScenario, values: dict[str, Any], data: np.ndarray,
               messages: str, fmus: Mapping[str, Path] | None = None, planned_steps: int | None = None) -> Run:
    """The Run of a finished co-simulation of ``resolved`` that set ``values`` (or of the steps
    done by one that failed part way): its summary and every parameter value it used (with
    ``fmus``, the substituted components' files and SHA-256 under "components").  Its strategy is
    :func:`substitute.controller_label`.  ``planned_steps``: of a failed run, the steps it was to
    make (its parameters' stop time)."""
    sc, params = resolved.scenario, resolved.params
    end = float(data["time"][-1]) if len(data) else 0.0
    planned = end if planned_steps is None else float(communication_points(planned_steps, sc.step)[-1])
    used = {**params, "payload": sc.payload, "q0": list(sc.q0), "s_max": list(sc.s_max),
            "step": sc.step, "stop_time": planned, "h_int": sc.h_int, "fmu_parameters": dict(values)}
    if fmus:
        used["components"] = {c: {"file": str(p), "sha256": file_sha256(p)} for c, p in fmus.items()}
    return Run(resolved.name, substitute.controller_label(resolved.strategy, fmus or {}), master, sc.step, end,
               dict(params), data, summary(data, sc.targets) if len(data) else {}, messages, used, ssp.name,
               file_sha256(ssp), resolved)


#: How pythonfmu 0.7.0 logs a Python exception of a slave (with fmi2Fatal): the FMI call and the
#: C API call that raised, then on the next line the exception (its repr; libcosim's message has
#: it on the same line).
_PYTHONFMU_EXCEPTION = re.compile(r"Fatal py exception encountered: \[(\w+)\]\s*PyObject_\w+\s+(.*)", re.S)


def exception_said(text: str) -> str:
    """``text`` as one line; a Python exception pythonfmu logged is shown as the exception and
    the FMI call it ended ("RuntimeError('...') (raised in doStep)")."""
    m = _PYTHONFMU_EXCEPTION.search(text.strip())
    if m is None:
        return one_line(text)
    lines = [x for x in m.group(2).strip().splitlines() if x.strip()]
    return one_line(f"{text[:m.start()]}{lines[-1] if lines else 'a Python exception'} (raised in {m.group(1)})")


def logged_error(log: Sequence[tuple[str, int, str]], component: str = "") -> str:
    """The last error (or fatal) message in ``log`` ((instance, FMI status, text) as
    :func:`fmu_logger` records them), ``component``'s if it logged one, as one line; a Python
    exception that pythonfmu logged is shown as the exception and the FMI call it ended; "" if
    none."""
    from fmpy.fmi2 import fmi2Error

    # a message logged with fmi2Error or fmi2Fatal says why a call failed
    errors = [(who, text) for who, status, text in log if status >= fmi2Error]
    own = [text for who, text in errors if who == component] or [text for _, text in errors]
    return exception_said(own[-1]) if own else ""


@contextlib.contextmanager
def fmu_logger(log: list[tuple[str, int, str]], instances: set[str]):
    """Within this, the FMUs fmpy's SSP master instantiates as one of ``instances`` log with
    logging on, through a logger callback that appends (instance, FMI status, message) to
    ``log``.  fmpy instantiates with logging off, and a pythonfmu slave then keeps a Python
    exception's text to itself: only "fmi2DoStep failed with status 4" would reach the user."""
    import fmpy.ssp.simulation as fmpy_ssp
    from fmpy import calloc, free
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    def logger(component, instance, status, category, message):
        log.append((instance.decode("utf-8", "replace"), int(status), message.decode("utf-8", "replace")))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    proxied = _logger_proxy(callbacks)

    class FMU2LoggedSlave(FMU2Slave):      # fmpy finds the FMI functions by the "FMU2" prefix
        def instantiate(self, visible=False, callbacks_=None, loggingOn=False):
            if self.instanceName in instances:
                return super().instantiate(visible, callbacks, True)
            return super().instantiate(visible, callbacks_, loggingOn)

    original = fmpy_ssp.FMU2Slave
    fmpy_ssp.FMU2Slave = FMU2LoggedSlave
    try:
        yield log
    finally:
        fmpy_ssp.FMU2Slave = original
        if proxied:
            _logger_proxy(_fmpy_default_logger())


def _logger_proxy(callbacks) -> bool:
    """Give ``callbacks`` (fmi2CallbackFunctions) fmpy's native logger proxy, which formats a
    message's printf arguments as fmpy's default logger does; False if this platform has none
    (the messages then come unformatted).  The proxy holds one logger for the whole process (the
    last one given), fmpy's default callbacks' too: :func:`fmu_logger` gives it back fmpy's
    after its run, else every later FMU with fmpy's default callbacks would log into a stale list."""
    try:
        from ctypes import byref

        from fmpy.logging import addLoggerProxy
        addLoggerProxy(byref(callbacks))
    except Exception:
        return False
    return True


#: fmpy's default logger as a C callback, made once and kept: the proxy calls it.
_FMPY_DEFAULT_LOGGER: list = []


def _fmpy_default_logger():
    """New fmi2CallbackFunctions whose logger is fmpy's default (it prints the message); new
    each time, as the proxy puts itself in the place of the logger it is given."""
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, printLogMessage

    if not _FMPY_DEFAULT_LOGGER:
        _FMPY_DEFAULT_LOGGER.append(fmi2CallbackLoggerTYPE(printLogMessage))
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _FMPY_DEFAULT_LOGGER[0]
    return callbacks


def fmu_error(e: Exception, stderr: str, stdout: str = "", component: str = "",
              log: Sequence[tuple[str, int, str]] = ()) -> tuple[str, str]:
    """(one line for the user, the FMI plumbing) of a failed FMI call: the line says what the
    FMU said (the last error a slave wrote to stderr, which names the model and instance, else
    the last error it logged through :func:`fmu_logger`'s ``log``, else the last error fmpy's
    logger printed) and names ``component``; the plumbing is the failed call and its status
    (fmpy's exception), the line itself only when the FMU said nothing."""
    said_in_log = logged_error(log, component)
    lines = (stderr.strip().splitlines() or ([said_in_log] if said_in_log else [])
             or [line.partition("] ")[2] for line in stdout.strip().splitlines()
                 if line.startswith(("[ERROR] ", "[FATAL] "))])
    call = one_line(e).rstrip(".")          # fmpy's text ends in a full stop: the line goes on
    said = one_line(lines[-1]) if lines else call
    if component and f"'{component}'" not in said:
        said = f"{component}: {said}"
    return said, call


#: How a run sets up its SSP (:func:`run_fmpy`'s ``setup``): "run" unpacks it for this run
#: and removes everything after; "worker" keeps the unpacked SSP and FMUs and each embedded
#: profile's SSP copy for the later runs of this process (a sweep's worker); "legacy" is
#: "run" with a profile embedded whenever any parameter is given, as runs did before (kept so
#: that bench.perf can measure what the other two save).
SETUPS = ("run", "worker", "legacy")


def ssp_with_profile(ssp: Path, resolved: ResolvedScenario, tmp: Path, fmus: Mapping[str, Path] | None = None,
                     setup: str = "run") -> Path:
    """``ssp``, or a copy in ``tmp`` with the components of ``fmus`` substituted and whose
    joystick FMU plays the profile of ``resolved`` when it needs one other than the built-in
    (:attr:`ResolvedScenario.needs_embedded_profile`; an operator scenario's joystick plays the
    operator, not a profile); a substituted joystick without our ``scenario``
    parameter plays its own stick.  With ``setup`` "worker" the copy of each profile is made
    once per process (see :data:`SETUPS`)."""
    if fmus:
        ssp = substitute.substituted_ssp(ssp, fmus, tmp / "substituted.ssp")
    sc = resolved.scenario
    embed = resolved.needs_embedded_profile
    if setup == "legacy":           # as runs did before: whenever a parameter is given
        embed = embed or (bool(resolved.params) and sc.operator is None)
    if not embed or not substitute.has_variable(fmus or {}, "joystick", "scenario"):
        return ssp
    if setup == "worker" and not fmus:
        return _worker_profile_ssp(ssp, sc.profile.to_csv())
    csv = tmp / "profile.csv"
    sc.profile.to_csv(csv)
    return embed_profile_in_ssp(ssp, csv, tmp / "profile.ssp")


#: This process's cache folder of "worker" set-ups (made on first use, removed at exit).
_WORKER_DIR: list[Path] = []
#: SSP copies with an embedded profile: (SSP file key, profile SHA-256) -> copy; a few at a time.
_PROFILE_SSPS: dict[tuple, Path] = {}
_PROFILE_SSPS_MAX = 8
#: Unpacked archives (the SSP and its FMUs): file key -> folder.
_UNPACKED: dict[tuple, str] = {}
#: fmpy's model descriptions of the unpacked FMUs: (file key, fmpy's validation options) -> it.
_MODEL_DESCRIPTIONS: dict[tuple, Any] = {}


def _worker_dir() -> Path:
    if not _WORKER_DIR:
        import atexit

        _WORKER_DIR.append(Path(tempfile.mkdtemp(prefix="wallmo_worker_")))
        atexit.register(clear_worker_cache)
    return _WORKER_DIR[0]


def clear_worker_cache() -> None:
    """Remove what "worker" set-ups kept in this process (done at its exit; call it before
    ending a process with os._exit, and never while a run is going on)."""
    for folder in _WORKER_DIR:
        shutil.rmtree(folder, ignore_errors=True)
    _WORKER_DIR.clear()
    _UNPACKED.clear()
    _MODEL_DESCRIPTIONS.clear()
    _PROFILE_SSPS.clear()


def _file_key(path: str | os.PathLike) -> tuple:
    """A file's identity for the caches: its real path, size and modification time [ns]."""
    st = os.stat(path)
    return (os.path.realpath(path), st.st_size, st.st_mtime_ns)


def _worker_profile_ssp(ssp: Path, csv_text: str) -> Path:
    """``ssp`` with the profile ``csv_text`` embedded in its joystick, made once per process."""
    key = (_file_key(ssp), hashlib.sha256(csv_text.encode()).hexdigest())
    path = _PROFILE_SSPS.get(key)
    if path is not None and path.is_file():
        return path
    if len(_PROFILE_SSPS) >= _PROFILE_SSPS_MAX:      # start afresh (between runs, never during one)
        clear_worker_cache()
    folder = _worker_dir()
    csv = folder / f"profile_{key[1][:16]}.csv"
    csv.write_text(csv_text, encoding="utf-8")
    path = embed_profile_in_ssp(ssp, csv, folder / f"profile_{key[1][:16]}.ssp")
    _PROFILE_SSPS[key] = path
    return path


@contextlib.contextmanager
def unpacked_once():
    """Within this, fmpy's SSP master reuses what it unpacked before in this process.

    fmpy's simulate_ssp unzips the SSP and then each of its FMUs into new temporary
    folders at every run, and deletes them at the end; that is most of a short run's
    set-up.  Here an archive unpacked before (same file, size and modification time) is
    handed out again and kept, in a folder of this process removed at its exit, and each
    FMU's modelDescription.xml is parsed once.  The FMUs are loaded from the same files
    every time, so a run is the same run.
    """
    import fmpy.ssp.simulation as fmpy_ssp

    original_extract, original_shutil = fmpy_ssp.extract, fmpy_ssp.shutil
    original_read = fmpy_ssp.read_model_description
    kept = set(_UNPACKED.values())

    def read_model_description(filename, validate=True, validate_variable_names=False,
                               validate_model_structure=False):
        # fmpy reads it, never changes it: one parse per FMU file
        key = (_file_key(filename), validate, validate_variable_names, validate_model_structure)
        md = _MODEL_DESCRIPTIONS.get(key)
        if md is None:
            md = _MODEL_DESCRIPTIONS[key] = original_read(filename, validate, validate_variable_names,
                                                          validate_model_structure)
        return md

    def extract(filename, unzipdir=None, include=None):
        if unzipdir is not None or include is not None:
            return original_extract(filename, unzipdir, include)
        key = _file_key(filename)
        folder = _UNPACKED.get(key)
        if folder is None or not os.path.isdir(folder):
            folder = str(original_extract(filename, tempfile.mkdtemp(dir=_worker_dir())))
            _UNPACKED[key] = folder
            kept.add(folder)
        return folder

    class _KeepUnpacked:
        """fmpy's shutil, whose rmtree leaves the kept folders alone."""

        def __getattr__(self, name):
            return getattr(original_shutil, name)

        @staticmethod
        def rmtree(path, *args, **kwargs):
            if str(path) not in kept:
                original_shutil.rmtree(path, *args, **kwargs)

    fmpy_ssp.extract, fmpy_ssp.shutil = extract, _KeepUnpacked()
    fmpy_ssp.read_model_description = read_model_description
    try:
        yield
    finally:
        fmpy_ssp.extract, fmpy_ssp.shutil = original_extract, original_shutil
        fmpy_ssp.read_model_description = original_read


@contextlib.contextmanager
def fmpy_steps(progress: Callable[[int, int], None] | None, n: int, first: str,
               rows: list[dict[str, Any]] | None = None):
    """Call ``progress(k, n)`` after fmpy's SSP master has stepped component ``first`` for the
    k-th time, and append to ``rows`` each step's outputs of every component ('component.variable'
    -> value) once all components have made that step.  fmpy's simulate_ssp has no callback and
    keeps its rows to itself until the end, so its module's do_step is wrapped for the duration
    (the one call it makes per component and step): a run that fails part way keeps its steps.
    Yields a dict whose "component" is the component last stepped ("starting": the one last
    instantiated and initialised, before any step).  The wrappers, and one of
    each FMU's instantiation, are where a deferred Ctrl-C is raised (:mod:`.interrupts`)."""
    import fmpy.ssp.simulation as fmpy_ssp

    stepping: dict[str, str] = {}
    original = fmpy_ssp.do_step
    original_instantiate = fmpy_ssp.instantiate_fmu

    def instantiate_fmu(component, *args, **kwargs):
        stepping["starting"] = component.name   # instantiated and initialised here
        interrupts.checkpoint()                 # the SSP was unpacked, or the FMU before came up
        original_instantiate(component, *args, **kwargs)
        interrupts.checkpoint()
    count = [0]
    components = {comp for comp, _ in SOURCES.values()}
    row: dict[str, Any] = {}
    stepped: set[str] = set()

    def do_step(component, time, step_size):
        stepping["component"] = component.name
        original(component, time, step_size)
        interrupts.checkpoint()
        if rows is not None:
            row.update({f"{component.name}.{c.name}": c.value for c in component.connectors
                        if c.kind == "output"})
            stepped.add(component.name)
            if stepped >= components:
                rows.append(dict(row))
                stepped.clear()
        if progress is not None and component.name == first:
            count[0] += 1
            progress(count[0], n)

    fmpy_ssp.do_step, fmpy_ssp.instantiate_fmu = do_step, instantiate_fmu
    try:
        yield stepping
    finally:
        fmpy_ssp.do_step, fmpy_ssp.instantiate_fmu = original, original_instantiate


def rows_as_result(rows: list[dict[str, Any]], step: float) -> np.ndarray:
    """The steps :func:`fmpy_steps` recorded, as an aligned result (row k at (k + 1) h)."""
    out = np.zeros(len(rows), DTYPE)
    out["time"] = communication_points(len(rows), step)
    for f, (comp, var) in SOURCES.items():
        out[f] = [r.get(f"{comp}.{var}", np.nan) for r in rows]
    return out


def run_fmpy(ssp: str | os.PathLike, scenario: str = scenarios.DEFAULT_SCENARIO,
             strategy: str | int = "nominal", step: float | None = None,
             stop_time: float | None = None, check: bool = True,
             progress: Callable[[int, int], None] | None = None,
             fmus: Mapping[str, str | os.PathLike] | None = None, setup: str = "run",
             **params: Any) -> Run:
    """Run ``scenario`` on the packed SSP under fmpy's master; return the aligned result.

    ``params`` are the scenario's parameters (e.g. ``payload=130``; ``profile``: a joystick
    CSV, see :func:`prepare_run`); ``step`` [s] and ``stop_time`` [s] default to the
    scenario's.  The SSP is checked first (fmpy silently runs a broken one).
    ``progress(k, n)`` is called after each step k of n.  ``fmus`` ({component: FMU path})
    replace components (see :func:`prepare_run`).  A failed FMI call is a RunError whose
    ``data`` holds the steps completed before it.  ``setup``: one of :data:`SETUPS`
    ("worker" for many runs in one process).
    """
    from fmpy.fmi1 import FMICallException
    from fmpy.ssp.simulation import simulate_ssp

    if setup not in SETUPS:
        raise ValueError(f"setup = {setup!r}; allowed: {', '.join(SETUPS)}")
    fmus = checked_substitutes(fmus)
    ssp, resolved, values, n = prepare_run(ssp, scenario, strategy, step, stop_time, check, params, fmus)
    sc = resolved.scenario
    messages = io.StringIO()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="wallmo_run_") as tmp:
        run_ssp = ssp_with_profile(ssp, resolved, Path(tmp), fmus, setup)
        logged = io.StringIO()                  # fmpy's logger prints the FMUs' messages
        log: list[tuple[str, int, str]] = []    # the candidates' messages, by our logger
        reuse = unpacked_once() if setup == "worker" and not fmus else contextlib.nullcontext()
        try:
            with contextlib.redirect_stderr(messages), contextlib.redirect_stdout(logged), reuse, \
                    fmu_logger(log, set(fmus)), interrupts.deferred(), \
                    fmpy_steps(progress, n, "plant", rows) as stepping:
                raw = simulate_ssp(str(run_ssp), stop_time=(n - 0.5) * sc.step, step_size=sc.step,
                                   parameter_set=fmpy_parameter_set(values))
        except FMICallException as e:
            done = len(rows)
            said, call = fmu_error(e, messages.getvalue(), logged.getvalue(),
                                   stepping.get("component", stepping.get("starting", "")), log)
            if "component" not in stepping:         # no step made: the run did not start
                raise RunError(f"{said} (before the first step)", None, call) from None
            data = rows_as_result(rows, sc.step)
            raise RunError(f"{said}; stopped at t = {done * sc.step:.6g} s, after {done} of {n} steps",
                           data, call, finish_run("fmpy", ssp, resolved, values, data, messages.getvalue(),
                                                  fmus, n)) from None
    if len(raw) != n:
        raise RunError(f"fmpy took {len(raw)} steps where {n} were expected")
    return finish_run("fmpy", ssp, resolved, values, align_fmpy(raw, sc.step), messages.getvalue(), fmus)


def checked_substitutes(fmus: Mapping[str, str | os.PathLike] | None) -> dict[str, Path]:
    """{component: FMU path}, checked (RunError naming a bad component or a missing file)."""
    try:
        return substitute.normalise(fmus)
    except substitute.SubstitutionError as e:
        raise RunError(str(e)) from None


def file_mode(mode: int = 0o666) -> int:
    """``mode`` under this process's umask: the mode open() gives a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask


def units_path(path: str | os.PathLike) -> Path:
    """The units sidecar of a result CSV: ``results.csv`` -> ``results.units.csv``."""
    path = Path(path)
    return path.with_name(path.stem + ".units.csv")


def write_csv(data: np.ndarray, path: str | os.PathLike, units: dict[str, str] | None = None) -> Path:
    """Write a result as CSV with fmpy's writer, atomically (temporary file renamed into place),
    and its units sidecar (:func:`units_path`: columns ``column,unit``, one row per column).

    Booleans are written as 0/1 so that fmpy's reader reads them back.  ``units`` (column ->
    unit) defaults to :data:`wallmo.UNITS`, the units of a wallmo result.
    """
    from fmpy.util import write_csv as fmpy_write_csv

    path = Path(path)
    units = UNITS if units is None else units
    missing = [n for n in data.dtype.names if n not in units]
    if missing:
        raise ValueError(f"{path}: no unit known for the column(s) {', '.join(missing)}")
    path.parent.mkdir(parents=True, exist_ok=True)
    out = data.astype([(n, np.int8 if data.dtype[n].kind == "b" else data.dtype[n])
                       for n in data.dtype.names])
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        os.chmod(tmp, file_mode())          # mkstemp makes it 0600; the result follows the umask
        fmpy_write_csv(tmp, out)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    units_path(path).write_text("column,unit\n" + "".join(f"{n},{units[n]}\n" for n in data.dtype.names))
    return path


#: The file whose presence marks a complete set of outputs in a folder: published last.
COMPLETE_MARKER = "summary.json"


def output_folder_problem(out: str | os.PathLike, keep: bool = True) -> str | None:
    """Why results cannot be written to folder ``out`` (created if missing), or None.  With
    ``keep`` False the folders made for the check are removed again, so that a run checked
    before it starts and then refused leaves no empty folder behind."""
    out = Path(out)
    made = [p for p in (out, *out.parents) if not p.exists()]     # the deepest first
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".wallmo-probe-", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        return f"cannot write to the output folder {out}: {e.strerror or e}"
    finally:
        if not keep:
            remove_empty_folders(made)
    return None


def remove_empty_folders(folders: Sequence[Path]) -> None:
    """Remove each of ``folders`` (the deepest first) that is still empty."""
    for folder in folders:
        with contextlib.suppress(OSError):      # not empty: someone else writes there now
            folder.rmdir()


def publish_outputs(out: str | os.PathLike, write, stale: Sequence[str] = (),
                    marker: str = COMPLETE_MARKER) -> list[Path]:
    """Write a run's outputs so that an interrupted run leaves nothing that looks complete.

    ``write(folder)`` writes the files into a private staging folder inside ``out``
    and returns their paths.  Then the old ``marker`` file is removed, and with it
    every file in ``out`` that matches a glob pattern of ``stale`` (an earlier run's
    outputs) and that this run does not write; every file is renamed into ``out``
    (each rename is atomic: no file is ever seen half written) and the marker comes
    last.  Returns the published paths.  If ``write`` fails, ``out`` is left as it was: the
    staging folder goes, and so do the folders made for it.
    """
    out = Path(out)
    made = [p for p in (out, *out.parents) if not p.exists()]     # the deepest first
    problem = output_folder_problem(out)
    if problem:
        raise RunError(problem)
    stage = Path(tempfile.mkdtemp(prefix=".wallmo-partial-", dir=out))
    try:
        try:
            staged = [Path(p) for p in write(stage)]
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            remove_empty_folders(made)
            raise
        staged.sort(key=lambda p: p.name == marker)
        with contextlib.suppress(FileNotFoundError):
            (out / marker).unlink()
        mine = {str(p.relative_to(stage)) for p in staged}
        for pattern in stale:
            for old in out.glob(pattern):
                if old.is_file() and str(old.relative_to(out)) not in mine:
                    old.unlink()
        published = []
        for p in staged:
            dest = out / p.relative_to(stage)
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, dest)
            published.append(dest)
        return published
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def read_csv(path: str | os.PathLike) -> np.ndarray:
    """Read a result CSV (see :func:`write_csv`) back into a wallmo structured array."""
    from fmpy.util import read_csv as fmpy_read_csv

    raw = fmpy_read_csv(path)
    out = np.zeros(raw.shape, DTYPE)
    for f in FIELDS:
        out[f] = raw[f]
    return out
