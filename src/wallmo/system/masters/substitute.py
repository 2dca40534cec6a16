"""Component substitution: a user's FMU in the place of the SSP's plant, controller or joystick.

A candidate fits a component when every connector the SSD wires to that
component exists in the candidate with the same causality, type and unit (the
SSD's unit, else the unit of our FMU's variable), and every parameter the run
sets on the component exists as a parameter or input of the same type and
within the candidate's range.  Extra variables are allowed: the SSD does not
name them, so no master touches them and they keep their start values.  The
connectors of :data:`OPTIONAL_CONNECTORS` may be missing (a warning).

The run then uses a copy of the SSP whose archive member of that component
(``resources/<Model>.fmu``) holds the candidate's bytes, and whose SSD leaves out
the optional connectors the candidate lacks, so both masters see the same system
with the component swapped.
"""
from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any, Mapping, NamedTuple

from ...analysis import REFERENCE_FIELDS
from ..ssp.format import (COMPONENTS, MODEL_DESCRIPTION, NS, SSD_NAME, _model_variables, _ssv_value_element,
                  variable_unit, check_parameters, connector_problem, parse_xml, read_zip, ssd_connectors,
                  unit_not_declared, write_zip)
from ..presentation.text import error_line, one_line

#: (component, connector) a substitute may lack: the controller's reference, which no other
#: component reads and no verdict depends on (it is recorded and shown only).  A run without it
#: records NaN in its place, and the path error against it is then not reported.
OPTIONAL_CONNECTORS = frozenset(("controller", f) for f in REFERENCE_FIELDS)


class SubstitutionError(ValueError):
    """A --fmu COMPONENT=FILE that cannot be used; the message is one line."""


def parse_fmu_option(text: str) -> tuple[str, Path]:
    """(component, path) of ``COMPONENT=FILE`` (SubstitutionError if it is not one)."""
    comp, sep, path = text.partition("=")
    comp = comp.strip()
    if not sep or not path:
        raise SubstitutionError(f"--fmu {text!r}: expected COMPONENT=FILE, COMPONENT one of {', '.join(COMPONENTS)}")
    return checked_component(comp), Path(path)


def checked_component(comp: str) -> str:
    """``comp`` if it is a component of the SSP (SubstitutionError otherwise)."""
    if comp not in COMPONENTS:
        raise SubstitutionError(f"no component {comp!r} to substitute; the SSP's components are "
                                f"{', '.join(COMPONENTS)}")
    return comp


def normalise(fmus: Mapping[str, str | os.PathLike] | None) -> dict[str, Path]:
    """{component: FMU path} checked for known components and existing, readable FMU files."""
    out = {}
    for comp, path in (fmus or {}).items():
        path = Path(path)
        if not path.is_file():
            raise SubstitutionError(f"{path}: no such FMU file (for the {checked_component(comp)})")
        problem = unreadable_fmu(path)
        if problem:
            raise SubstitutionError(f"{problem} (for the {checked_component(comp)})")
        out[checked_component(comp)] = path
    return out


def unreadable_fmu(path: str | os.PathLike) -> str | None:
    """Why the file ``path`` is not an FMU whose modelDescription.xml can be read (one line
    starting with the path), or None if it is one."""
    try:
        with zipfile.ZipFile(path) as zf:
            if MODEL_DESCRIPTION not in zf.namelist():
                return f"{path}: not an FMU: the archive has no {MODEL_DESCRIPTION}"
        _model_variables(Path(path).read_bytes())
    except zipfile.BadZipFile as e:
        return f"{path}: not a zip archive, so not an FMU (corrupt or truncated?): {e}"
    except OSError as e:
        return f"{path}: cannot read: {e.strerror or e}"
    except Exception as e:      # fmpy's parser: lxml's XMLSyntaxError, its own ValueErrors, ...
        return f"{path}: its {MODEL_DESCRIPTION} cannot be read: {error_line(e)}"
    return None


class Fit(NamedTuple):
    """How a candidate fits a component: ``problems`` (mismatches: the run is refused) and
    ``warnings`` (connectors whose unit the candidate does not declare, the optional connectors
    it lacks), one line each, each starting with the FMU's path; ``units_not_declared``: how many
    of the warnings are a unit not declared (``wallmo fmu add-units`` adds those)."""

    problems: list[str]
    warnings: list[str]
    units_not_declared: int = 0


def interface_report(ssp: str | os.PathLike, component: str, fmu: str | os.PathLike,
                     values: Mapping[str, Any] = {}, strict: bool = False) -> Fit:
    """How ``fmu`` fits ``component``'s place in ``ssp`` (see :class:`Fit`); with ``strict`` a
    unit not declared is a problem too.

    ``values`` are the run's typed parameter values ('component.variable' -> value); those of
    ``component`` must exist in the candidate.
    """
    component, fmu = checked_component(component), Path(fmu)
    try:
        candidate = _model_variables(Path(fmu).read_bytes())
    except (OSError, zipfile.BadZipFile, KeyError, ValueError) as e:
        return Fit([f"{fmu}: not a readable FMU: {e}"], [])
    problems, warnings, lacking = [], [], []
    for name, kind, type_, unit in connectors(ssp, component):
        v = candidate.get(name)
        problem = connector_problem(kind, type_, unit, v, fmu.name)
        if problem and unit_not_declared(unit, v) and not connector_problem(kind, type_, None, v, fmu.name):
            line = f"{fmu}: connector {component}.{name}: unit not declared (the SSD's is {unit})"
            (problems if strict else warnings).append(line)
        elif v is None and (component, name) in OPTIONAL_CONNECTORS:
            lacking.append(name)
        elif problem:
            problems.append(f"{fmu}: connector {component}.{name}: {problem}")
    units = len(warnings)
    if lacking:
        warnings.append(lacking_warning(fmu, component, lacking))
    entries = []
    for key, value in values.items():
        comp, _, var = key.partition(".")
        if comp == component:
            kind, text = _ssv_value_element(value)
            entries.append((var, kind, text, None))
    found: list[str] = []
    check_parameters(entries, lambda n: (component, n), str(fmu), {component: candidate}, found, set())
    return Fit(problems + [p.replace(f"({COMPONENTS[component]})", f"({fmu.name})") for p in found], warnings,
               units)


def lacking_warning(fmu: Path, component: str, names: list[str]) -> str:
    """The one line :func:`interface_report` warns with for the optional connectors ``names``
    that the candidate of ``component`` lacks (the controller's reference)."""
    return (f"{fmu}: the {component} outputs no reference ({', '.join(names)}): it runs, and the path "
            "error against its own reference (path_error_mm, angle_error_mrad, the summary's max path "
            "and angle error) is not reported; acceptance measures the panel against the scenario's path")


def connectors(ssp: str | os.PathLike, component: str) -> list[tuple[str, str | None, str | None, str | None]]:
    """(name, causality, type, unit) of each connector the SSD of ``ssp`` gives ``component``; the
    unit is the SSD's, else that of our FMU's variable of the name (None if neither has one)."""
    with zipfile.ZipFile(ssp) as zf:
        root = parse_xml(zf.read(SSD_NAME), SSD_NAME)
        ours = _model_variables(zf.read(f"resources/{COMPONENTS[component]}.fmu"))
    return [(name, kind, type_, unit if unit is not None or name not in ours else variable_unit(ours[name]))
            for name, kind, type_, unit, _ in ssd_connectors(root)[component]]


def interface_problems(ssp: str | os.PathLike, component: str, fmu: str | os.PathLike,
                       values: Mapping[str, Any] = {}) -> list[str]:
    """Why ``fmu`` cannot take ``component``'s place in ``ssp``: one line per mismatch, each
    starting with the FMU's path; empty if it fits (a unit not declared is no mismatch here:
    see :func:`interface_report`)."""
    return interface_report(ssp, component, fmu, values).problems


def validation_problems(fmu: str | os.PathLike) -> list[str]:
    """What fmpy's validation (schema, variable names, model structure, start values, units)
    rejects in ``fmu``, one line each starting with the FMU's path; empty if it passes.  The
    masters do not validate an FMU they run, so these do not stop a run."""
    from fmpy.validation import validate_fmu

    return [f"{fmu}: fmpy validate: {one_line(p)}" for p in validate_fmu(str(fmu))]


def check_candidates(ssp: str | os.PathLike, fmus: Mapping[str, Path],
                     values: Mapping[str, Any] = {}) -> list[str]:
    """Every mismatch of every candidate (see :func:`interface_problems`)."""
    return [p for comp, path in fmus.items() for p in interface_problems(ssp, comp, path, values)]


def refuse_misfits(ssp: str | os.PathLike, fmus: Mapping[str, Path], values: Mapping[str, Any] = {}) -> None:
    """SubstitutionError with the first mismatch (and how many more) if a candidate does not fit."""
    problems = check_candidates(ssp, fmus, values)
    if problems:
        opts = " ".join(f"--fmu {c}={p}" for c, p in fmus.items())
        more = (f" (and {len(problems) - 1} more: see `wallmo check {ssp} {opts}`)" if len(problems) > 1 else "")
        raise SubstitutionError(f"{problems[0]}{more}")


def substituted_ssp(ssp: str | os.PathLike, fmus: Mapping[str, Path], out: str | os.PathLike) -> Path:
    """A copy of ``ssp`` at ``out`` with each component of ``fmus`` replaced by the candidate,
    and the optional connectors a candidate lacks left out of the SSD (both masters read every
    connector the SSD gives a component from its FMU)."""
    entries = read_zip(Path(ssp))
    lacking = set()
    for comp, path in fmus.items():
        entries[f"resources/{COMPONENTS[comp]}.fmu"] = Path(path).read_bytes()
        have = _model_variables(entries[f"resources/{COMPONENTS[comp]}.fmu"])
        lacking |= {(c, name) for c, name in OPTIONAL_CONNECTORS if c == comp and name not in have}
    if lacking:
        entries[SSD_NAME] = without_connectors(entries[SSD_NAME], lacking)
    write_zip(Path(out), entries)
    return Path(out)


def without_connectors(ssd: bytes, drop: set[tuple[str, str]]) -> bytes:
    """The SSD ``ssd`` without the connectors ``drop`` ((component, connector)), which no
    connection reads (:data:`OPTIONAL_CONNECTORS`)."""
    from lxml import etree

    root = parse_xml(ssd, SSD_NAME)
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for k in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            if (comp.get("name"), k.get("name")) in drop:
                k.getparent().remove(k)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


#: Parameters that choose one of our components' built-in behaviours: a substitute without
#: them has its own (its own control law; its own stick, e.g. a recorded session).
OUR_CHOICES = ("controller.strategy", "joystick.scenario", "plant.setpoint_mode", "controller.setpoint_mode")


def has_variable(fmus: Mapping[str, Path], component: str, name: str) -> bool:
    """Whether the substitute of ``component`` (if any) has a variable ``name``."""
    return component not in fmus or name in _model_variables(Path(fmus[component]).read_bytes())


def without_our_choices(values: dict[str, Any], fmus: Mapping[str, Path]) -> dict[str, Any]:
    """``values`` without the :data:`OUR_CHOICES` that a substituted component does not have."""
    drop = set()
    for key in OUR_CHOICES:
        comp, _, var = key.partition(".")
        if key in values and not has_variable(fmus, comp, var):
            drop.add(key)
    return {k: v for k, v in values.items() if k not in drop}


def model_name(fmu: str | os.PathLike) -> str:
    """The modelName of an FMU's modelDescription.xml."""
    from fmpy import read_model_description

    return read_model_description(str(fmu), validate=False).modelName


def controller_label(strategy: str, fmus: Mapping[str, Path]) -> str:
    """How results name the controller that ran: our ``strategy``; a substitute by its model
    name, with the strategy it was told if it has our 'strategy' parameter ("MyController-robust",
    also a file name: compare's results_<name>.csv), else alone: it ran its own law, not ours."""
    if "controller" not in fmus:
        return strategy
    name = model_name(fmus["controller"])
    return f"{name}-{strategy}" if has_variable(fmus, "controller", "strategy") else name


def compare_problem(fmus: Mapping[str, Path]) -> str | None:
    """Why ``compare`` (our controller under each strategy) cannot run with the substitutes
    ``fmus``: a controller without our 'strategy' parameter runs its own law whatever the
    strategy, so it would run the same law under three names; None if it can."""
    if has_variable(fmus, "controller", "strategy"):
        return None
    return (f"compare runs the controller under each of our strategies, and the controller {fmus['controller']} "
            "has no 'strategy' parameter (it runs its own law): run it once with `wallmo run` (wallmo.run)")
