"""Helpers shared by the three WallMo FMU slaves (the one copy; build_fmus.py bundles it).

Each slave imports it with one plain line,
``from wallmo_fmu_support import ...  # bundled under a private name by build_fmus.py``:

* in the source tree (build_fmus.load_slave, the tests) that is this file, as the
  module ``wallmo_fmu_support`` (build_fmus registers it from its path);
* in an FMU, build_fmus.py bundles this file in resources/ as
  ``_wallmo_fmu_support_<sha256 of its content, 16 hex>.py`` and rewrites that one
  line of the staged slave to import the private name.  pythonfmu puts every FMU's
  resources/ on the one sys.path: FMUs with the same content may share the module
  (harmless, it is the same code), a different version always has another name,
  and the project's plain ``wallmo_fmu_support`` is never picked up by an FMU;
* pythonfmu 0.7.0 finds the slave class by running the slave file again inside the
  already imported module's namespace (whose unzip folder may be gone by then): a
  plain import is served from sys.modules, so that is harmless.

Besides the helpers (Var, declare, load_core, load_defaults, default_experiment, range_error,
first_error, range_checks, checked_error, failure, step_error, log_error, log_warning) this holds
the FMI glue the slaves share: WallMoSlave (parameter check at exit_initialization_mode, input and
step checks in do_step) and CoreStateSlave (FMU state get/set of a core object).
"""
from __future__ import annotations

import importlib
import importlib.util
import json
import math
import sys
from abc import ABCMeta
from pathlib import Path
from typing import Any, NamedTuple, Optional

from pythonfmu import (Boolean, DefaultExperiment, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability,
                       Integer, Real, String)
from pythonfmu.enums import Fmi2Status

#: Folder of the bundled core inside the FMU's resources (never named ``wallmo``:
#: pythonfmu puts resources/ on the host's sys.path).
CORE_DIR = "_wallmo_core"
#: The FMU's defaults in its resources, written by the build from the default scenario (the
#: plant and the controller bundle no scenarios): {"scenario": its name, "start": {parameter:
#: start value}, "experiment": {"start_time", "stop_time", "step_size"} [s]}.
DEFAULTS_FILE = "wallmo_defaults.json"
#: The core modules these helpers use, as ``core.<name>`` (the build bundles them in every FMU).
CORE_MODULES = ("robot.params",)


class Var(NamedTuple):
    """One FMU variable: the single place for its type, causality, unit, range and description."""

    name: str
    type: str  #: "Real", "Integer", "Boolean" or "String"
    causality: str  #: "parameter", "input" or "output"
    description: str
    unit: Optional[str] = None  #: unit symbol (FMI UnitDefinitions name), Real only
    min: Optional[float] = None  #: inclusive lower bound, or None
    max: Optional[float] = None  #: inclusive upper bound, or None


def per_joint(core, name: str, type: str, causality: str, description: str,
              units: Optional[tuple] = None, bounds: Optional[tuple] = None) -> list[Var]:
    """Three Vars, one per joint: ``{i}`` in ``name`` is the joint number (1-3), ``{joint}`` in
    ``description`` e.g. "q2 (prismatic)"; ``units`` and ``bounds`` = (mins, maxs) are per joint."""
    p = core.robot.params
    return [Var(name.format(i=i + 1), type, causality,
                description.format(joint=f"{p.JOINT_NAMES[i]} ({p.JOINT_KINDS[i]})"),
                None if units is None else units[i],
                None if bounds is None else bounds[0][i], None if bounds is None else bounds[1][i])
            for i in range(3)]


_VAR_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


def declare(slave: Fmi2Slave, variables: tuple[Var, ...]) -> None:
    """Register ``variables`` with pythonfmu (attributes of the same name must exist).

    Parameters are fixed; Integer/Boolean variables are discrete; outputs are
    initial=exact, so their start value is the attribute's value now.
    """
    for v in variables:
        kw: dict[str, Any] = {"causality": getattr(Fmi2Causality, v.causality), "description": v.description}
        if v.causality == "parameter":
            kw["variability"] = Fmi2Variability.fixed
        elif v.type in ("Integer", "Boolean"):
            kw["variability"] = Fmi2Variability.discrete
        if v.causality == "output":
            kw["initial"] = Fmi2Initial.exact
        slave.register_variable(_VAR_TYPES[v.type](v.name, **kw))


def load_core(resources: str, fmu: str):
    """The core bundled in ``resources/_wallmo_core``, imported under a private name.

    The name ``_wallmo_core_<fmu>_<bundle id>`` never collides with the host's
    ``wallmo`` (which sys.modules would otherwise hand out silently), nor with
    another build of the core.
    """
    root = Path(resources) / CORE_DIR
    bundle_id = (root / "BUNDLE_ID").read_text(encoding="utf-8").strip()
    name = f"_wallmo_core_{fmu}_{bundle_id}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            name, root / "__init__.py", submodule_search_locations=[str(root)])
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
            for path in sorted(root.rglob("*.py")):   # eager: the unzip folder may go away
                parts = path.relative_to(root).with_suffix("").parts
                parts = parts[:-1] if parts[-1] == "__init__" else parts
                if parts:
                    importlib.import_module(".".join((name, *parts)))
        except BaseException:
            for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
                del sys.modules[key]
            raise
    return sys.modules[name]


def load_defaults(resources: str) -> dict:
    """The FMU's defaults (DEFAULTS_FILE) in ``resources``."""
    return json.loads((Path(resources) / DEFAULTS_FILE).read_text(encoding="utf-8"))


def default_experiment(defaults: dict) -> DefaultExperiment:
    """modelDescription.xml's DefaultExperiment from the FMU's ``defaults``: the default scenario
    (install) as wallmo runs it, so that a tool run without options (``fmpy simulate
    WallMoPlant.fmu``) runs the documented case."""
    ex = defaults["experiment"]
    return DefaultExperiment(start_time=ex["start_time"], stop_time=ex["stop_time"], step_size=ex["step_size"])


def range_error(v: Var, value: Any) -> Optional[str]:
    """A message naming variable, value and allowed range if ``value`` is not allowed, else None."""
    unit = f" {v.unit}" if v.unit and v.unit != "1" else ""     # "1": dimensionless
    if v.type in ("Real", "Integer") and not math.isfinite(value):
        return f"{v.name} = {value!r}{unit} is not a finite number"
    lo = -math.inf if v.min is None else v.min
    hi = math.inf if v.max is None else v.max
    if v.type in ("Real", "Integer") and not lo <= value <= hi:
        return f"{v.name} = {value!r}{unit} is outside the allowed range [{lo:g}, {hi:g}]{unit}"
    return None


def first_error(slave: Fmi2Slave, variables: tuple[Var, ...], causality: str) -> Optional[str]:
    """The first range_error among the variables of ``causality``, or None."""
    for v in variables:
        if v.causality == causality:
            msg = range_error(v, getattr(slave, v.name))
            if msg:
                return msg
    return None


#: Largest finite double: a range check against it refuses +-inf and NaN as well.
_FINITE_MAX = sys.float_info.max


def range_checks(variables: tuple[Var, ...], causality: str) -> tuple[tuple[str, float, float, Var], ...]:
    """(name, lo, hi, var) of each Real or Integer variable of ``causality``, in table order:
    a value passes range_error exactly when ``lo <= value <= hi`` (an open end is the largest
    finite double, so NaN and +-inf fail too).  Boolean and String variables have no range."""
    out = []
    for v in variables:
        if v.causality == causality and v.type in ("Real", "Integer"):
            lo = -_FINITE_MAX if v.min is None or not math.isfinite(v.min) else v.min
            hi = _FINITE_MAX if v.max is None or not math.isfinite(v.max) else v.max
            out.append((v.name, lo, hi, v))
    return tuple(out)


def checked_error(slave: Fmi2Slave, checks: tuple[tuple[str, float, float, Var], ...]) -> Optional[str]:
    """first_error over the precomputed ``checks`` of :func:`range_checks` (the same message):
    the one comparison per variable of a do_step's inputs."""
    for name, lo, hi, v in checks:
        value = getattr(slave, name)
        if not lo <= value <= hi:
            msg = range_error(v, value)
            if msg:
                return msg
    return None


def failure(e: Exception) -> str:
    """Log text of an exception caught in an FMI call (slaves never let one escape:
    pythonfmu 0.7.0 turns it into fmi2Fatal and then frees its Python objects twice in
    fmi2FreeInstance, which corrupts the host interpreter)."""
    return str(e) if isinstance(e, ValueError) else f"internal error: {type(e).__name__}: {e}"


def step_error(current_time: float, step_size: float) -> Optional[str]:
    """A message if (current_time, step_size) is not a valid communication step, else None."""
    if not (math.isfinite(current_time) and math.isfinite(step_size) and step_size > 0):
        return f"communication step t = {current_time!r} s, h = {step_size!r} s: need finite t and h > 0 s"
    return None


def log_error(slave: Fmi2Slave, msg: str) -> None:
    """Log an error (status fmi2Error: the FMI front end makes the call return fmi2Error and
    passes the message to the master's logger even without loggingOn) and also write it to
    stderr, for masters without a logger and for the unwrapped Windows binary."""
    slave.log(msg, status=Fmi2Status.error)
    print(f"{slave.modelName} '{slave.instance_name}': error: {msg}", file=sys.stderr, flush=True)


def log_warning(slave: Fmi2Slave, msg: str) -> None:
    """Log a warning (status fmi2Warning: the call goes on and returns as it would; the master's
    logger gets it with logging on) and write it to stderr, where a user sees it without."""
    slave.log(msg, status=Fmi2Status.warning)
    print(f"{slave.modelName} '{slave.instance_name}': warning: {msg}", file=sys.stderr, flush=True)


def _drop_repeated_path(entry: str) -> None:
    """Keep one copy of ``entry`` on sys.path: pythonfmu 0.7.0 inserts the resources folder
    at every instantiation, and a host's every failed import would search it each time."""
    while sys.path.count(entry) > 1:
        sys.path.reverse()
        sys.path.remove(entry)      # the last copy
        sys.path.reverse()


#: References to slave modules' dicts, one per class statement that SlaveClass answered with
#: the existing class (see there).
_DICT_REFS: list = []


class SlaveClass(ABCMeta):
    """Metaclass of the WallMo slaves: each slave class is made once per module.

    pythonfmu 0.7.0 finds the slave class at every fmi2Instantiate by running the
    slave file again, in the module's globals with fresh locals (findClass in
    PySlaveInstance.cpp).  Every run made a new class, which it then kept alive
    (it never releases the lists of the classes' MROs): about 15 kB and one more
    subclass of CoreStateSlave per instance.  It also releases one reference to
    the module's dict, which it only borrowed (Py_DECREF of PyModule_GetDict).
    So a class statement that runs again in a module that already has that
    class returns the existing class, and the module's dict gets one reference
    to make up for the one findClass takes away.
    """

    def __new__(mcls, name, bases, namespace, **kwargs):
        scope = sys._getframe(1).f_globals          # where the class statement runs
        existing = scope.get(name)
        if isinstance(existing, mcls) and existing.__qualname__ == namespace.get("__qualname__"):
            cell = namespace.get("__classcell__")   # methods using super() of the dropped body
            if cell is not None:
                cell.cell_contents = existing
            _DICT_REFS.append(scope)
            return existing
        return super().__new__(mcls, name, bases, namespace, **kwargs)


def end_of_slave_file(local_ns: dict, global_ns: dict, slave: str) -> None:
    """Call last in a slave file as ``end_of_slave_file(locals(), globals(), "<class name>")``.

    In pythonfmu's re-run of the file (see SlaveClass; locals are not the
    module's globals there) this drops every class but the slave from the
    locals, because findClass keeps a list alive for each class it finds.
    In a normal import it does nothing.
    """
    if local_ns is global_ns:
        return
    for key in [k for k, v in local_ns.items() if isinstance(v, type) and k != slave]:
        del local_ns[key]


class WallMoSlave(Fmi2Slave, metaclass=SlaveClass):
    """FMI glue common to the WallMo slaves, around one core object ``self._model``.

    A subclass calls ``super().__init__(fmu_tag, variables, **kwargs)`` (this loads
    ``self._core`` and the table ``self._vars``, and sets the parameters of the default
    scenario from the FMU's defaults), sets its other variables' attributes,
    calls ``self._declare()`` and defines

    * ``_make()``: the core object from the parameter values (raises ValueError on bad ones),
    * ``_publish(model)``: copies the core object's outputs to the output attributes,
    * ``_advance(t, h)``: advances ``self._model`` over the step [t, t + h] and publishes
      (a ValueError, raised before the model changes, refuses the step with its message).

    Every slave takes any communication step h > 0, and h may change from call to call.

    No FMI call ever raises (see failure()).  A problem is reported with
    log_error() (status fmi2Error) and the call goes on normally: a bad parameter
    at exit_initialization_mode, after which every do_step fails again; a bad
    input or step makes that do_step return False and leaves the model as it
    was.  The FMUs' FMI front end (fmus/common/wallmo_fmi2_status.c) turns a
    call that reported an error into fmi2Error; pythonfmu's library alone
    would give fmi2OK and fmi2Discard.
    """

    def __init__(self, fmu_tag: str, variables, **kwargs):
        super().__init__(**kwargs)
        _drop_repeated_path(self.resources)
        self._core = load_core(self.resources, fmu_tag)
        defaults = load_defaults(self.resources)
        self.default_experiment = default_experiment(defaults)
        for name, value in defaults["start"].items():    # the parameters the default scenario sets
            setattr(self, name, value)
        self._vars: tuple[Var, ...] = variables(self._core)
        self._model = None
        self._failed: Optional[str] = None
        #: do_step's input checks, made once (the variable table is fixed)
        self._input_checks = range_checks(self._vars, "input")

    def _declare(self) -> None:
        """Publish the default core object's outputs (the start values) and register the variables."""
        self._publish(self._make())
        declare(self, self._vars)

    def exit_initialization_mode(self):
        self._failed = first_error(self, self._vars, "parameter")
        if self._failed is None:
            try:
                self._model = self._make()
                self._publish(self._model)
            except Exception as e:
                self._failed = failure(e)
        if self._failed is not None:
            log_error(self, self._failed)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed is not None:
            msg = f"initialisation failed: {self._failed}"
        elif self._model is None:
            msg = "do_step called before exit_initialization_mode"
        else:
            msg = checked_error(self, self._input_checks) or step_error(current_time, step_size)
        if msg is None:
            try:
                self._advance(current_time, step_size)
                return True
            except Exception as e:
                msg = failure(e)
        log_error(self, f"t = {current_time:g} s: {msg}")
        return False

    def _get_fmu_state(self):
        """pythonfmu's state (every registered variable, parameters included) plus whether the
        core object exists and why initialisation failed; subclasses add hidden state."""
        state = super()._get_fmu_state()
        state["_failed"] = self._failed
        state["_initialised"] = self._model is not None
        return state

    def _set_fmu_state(self, state):
        """Restore the variables, then remake the core object from the restored parameters (so a
        state restores into any instance of this FMU) and hand it its saved hidden state."""
        state = dict(state)
        initialised = bool(state.pop("_initialised", False))
        hidden = state.pop("_core_state", None)
        try:
            super()._set_fmu_state(state)           # unknown keys (e.g. _failed) become attributes
            self._model = None
            if initialised and self._failed is None:
                self._model = self._make()
                self._restore_hidden(hidden)
        except Exception as e:        # never raise (see failure()); refuse to step instead
            self._failed = f"cannot restore the FMU state: {failure(e)}"
            log_error(self, self._failed)

    def _restore_hidden(self, hidden) -> None:
        """Give the remade core object the hidden state saved with it (none by default)."""


class CoreStateSlave(WallMoSlave):
    """A WallMoSlave whose FMU state also holds the core object's ``get_state()``."""

    def _get_fmu_state(self):
        state = super()._get_fmu_state()
        state["_core_state"] = None if self._model is None else [float(v) for v in self._model.get_state()]
        return state

    def _restore_hidden(self, hidden) -> None:
        if hidden is not None:
            self._model.set_state(tuple(hidden))
            self._publish(self._model)
