"""WallMo SSP files at run time: parameter sets, fmpy's parameter_set, checks, profile embedding.

fmpy's SSP master ignores the SSD's ParameterBindings and turns Boolean .ssv
strings into True, so :func:`fmpy_parameter_set` builds the typed parameter
set it needs from :func:`fmu_values` or :func:`read_ssv`.  fmpy also
silently wires a dangling connection to a wrong source: :func:`check_ssp`
checks an SSP before it runs.  The build (:mod:`wallmo.system.fmu_build`) uses the same functions to
write the SSP.
"""
from __future__ import annotations

import functools
import hashlib
import io
import math
import os
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any

from ...operation.joystick import Profile

SSD_NAME = "SystemStructure.ssd"
#: The member of an FMU archive that describes it (FMI 2.0).
MODEL_DESCRIPTION = "modelDescription.xml"
#: SSP component name -> FMU model name (the order is the SSD's and fmpy's stepping order).
COMPONENTS = {"plant": "WallMoPlant", "controller": "WallMoController", "joystick": "WallMoJoystick"}
#: Name of the embedded profile inside the joystick FMU's resources (the slave's DEFAULT_PROFILE).
PROFILE_NAME = "default_profile.csv"
#: Fixed timestamp of every zip entry (deterministic archives).
ZIP_DATE = (1980, 1, 1, 0, 0, 0)
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}


def _package():
    """The wallmo package itself (the core whose scenarios define the parameter values)."""
    import wallmo.operation.scenarios  # noqa: F401  (makes wallmo.operation.scenarios an attribute)
    import wallmo

    return wallmo


def write_zip(path: Path, entries: dict[str, bytes]) -> None:
    """Write ``entries`` (arcname -> bytes) sorted, with fixed timestamps and modes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w") as zf:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith((".so", ".dll", ".dylib")) else 0o644) << 16
            info.create_system = 3
            zf.writestr(info, entries[name], compresslevel=9)
    os.replace(tmp, path)


def read_zip(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist() if not i.is_dir()}


def embed_profile(joystick_fmu: Path | str, csv_path: Path | str, out_fmu: Path | str) -> Path:
    """Copy the joystick FMU with ``csv_path`` embedded as its default profile.

    The copy's ``scenario`` parameter defaults to 0, so a bare run (and fmpy,
    which cannot set the String profile_file) plays the embedded CSV.  The CSV
    is validated first (ValueError names file and line).
    """
    csv_path, out_fmu = Path(csv_path), Path(out_fmu)
    Profile.from_csv(csv_path)
    csv = csv_path.read_bytes()
    entries = read_zip(Path(joystick_fmu))
    from lxml import etree

    root = etree.fromstring(entries["modelDescription.xml"], etree.XMLParser(remove_blank_text=True))
    sv = root.find("ModelVariables/ScalarVariable[@name='scenario']")
    if sv is None:
        raise ValueError(f"{joystick_fmu} is not a WallMoJoystick FMU (no 'scenario' variable)")
    sv[0].set("start", "0")
    root.set("guid", str(uuid.uuid5(uuid.NAMESPACE_URL,
                                    f"urn:wallmo:embedded:{root.get('guid')}:{hashlib.sha256(csv).hexdigest()}")))
    entries["modelDescription.xml"] = etree.tostring(root, pretty_print=True, xml_declaration=True,
                                                     encoding="UTF-8")
    entries[f"resources/{PROFILE_NAME}"] = csv
    write_zip(out_fmu, entries)
    return out_fmu


def embed_profile_in_ssp(ssp: Path | str, csv_path: Path | str, out_ssp: Path | str) -> Path:
    """Copy an SSP with its joystick FMU replaced by one playing ``csv_path`` by default.

    Run the copy with 'joystick.scenario' = 0 (the copy's default) for the CSV to play.
    """
    entries = read_zip(Path(ssp))
    name = f"resources/{COMPONENTS['joystick']}.fmu"
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.fmu", Path(tmp) / "out.fmu"
        src.write_bytes(entries[name])
        entries[name] = embed_profile(src, csv_path, dst).read_bytes()
    write_zip(Path(out_ssp), entries)
    return Path(out_ssp)


def fmu_values(sc, joystick_id: int | None) -> dict[str, Any]:
    """Typed SSP parameter values ('component.variable' -> value) of Scenario ``sc``.

    ``joystick_id``: the id by which the joystick FMU plays it (its built-in stick, or an
    operator in the loop told the task), None if the joystick plays a profile embedded in it.
    The controller strategy is not part of a scenario: set 'controller.strategy'.
    """
    values: dict[str, Any] = {f"plant.q{i + 1}_0": float(sc.q0[i]) for i in range(3)}
    values["plant.payload"] = float(sc.payload)
    values["plant.h_int"] = float(sc.h_int)
    values["plant.setpoint_mode"] = values["controller.setpoint_mode"] = int(sc.setpoint_mode)
    for key, v in zip(("move", "slide", "lift"), sc.s_max):
        values[f"controller.s_max_{key}"] = float(v)
    if joystick_id is not None:
        values["joystick.scenario"] = joystick_id
    if sc.operator is not None:
        # the operator in the loop plays no profile: the joystick is told the task and speeds
        values["joystick.rail_x"] = float(sc.operator.rail_x)
        values["joystick.seat_y"] = float(sc.operator.seat_y)
        values["joystick.reaction_delay"] = float(sc.operator.delay)
        for key in ("move", "slide", "lift"):      # the speeds the operator expects: the controller's
            values[f"joystick.s_max_{key}"] = values[f"controller.s_max_{key}"]
    return values


def scenario_values(name: str, core=None) -> dict[str, Any]:
    """:func:`fmu_values` of the built-in scenario ``name`` with its defaults, as the SSP's
    parameter sets hold them (``core``: the core whose scenarios define them, by default the
    package).  A run's values, with its parameters, are :mod:`.resolved_scenario`'s."""
    core = core if core is not None else _package()
    return fmu_values(core.operation.scenarios.get(name), core.operation.scenarios.SCENARIO_ID.get(name))


def _ssv_value_element(value: Any) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        return "Real", repr(value)
    if isinstance(value, str):
        return "String", value
    raise TypeError(f"unsupported parameter value {value!r}")


def ssv_text(name: str, values: dict[str, Any]) -> bytes:
    """An SSP 1.0 parameter set (.ssv) holding ``values``."""
    from lxml import etree

    root = etree.Element(f"{{{NS['ssv']}}}ParameterSet", nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]},
                         version="1.0", name=name)
    params = etree.SubElement(root, f"{{{NS['ssv']}}}Parameters")
    for key, value in values.items():
        p = etree.SubElement(params, f"{{{NS['ssv']}}}Parameter", name=key)
        kind, text = _ssv_value_element(value)
        etree.SubElement(p, f"{{{NS['ssv']}}}{kind}", value=text)
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def _typed(kind: str, text: str | None, where: str) -> Any:
    """The Python value of an SSV value element ``kind`` (Real, Integer, Boolean, String)."""
    if kind == "Real":
        return float(text)
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise ValueError(f"{where}: Boolean value {text!r} is not true/false")
        return text in ("true", "1")
    if kind == "String":
        return text
    raise ValueError(f"{where}: unsupported parameter type {kind}")


def parameter_set_entries(parameter_set) -> list[tuple[str, str, str | None, int]]:
    """(name, value kind, value text, source line) of each parameter of an ssv:ParameterSet element."""
    from lxml import etree

    out = []
    for p in parameter_set.iterfind("ssv:Parameters/ssv:Parameter", NS):
        elem = p[0] if len(p) else None
        kind = etree.QName(elem).localname if elem is not None else None
        out.append((p.get("name"), kind, None if elem is None else elem.get("value"), p.sourceline))
    return out


def read_ssv(path: Path | str) -> dict[str, Any]:
    """Typed values of an .ssv file ('component.variable' -> float/int/bool/str)."""
    from lxml import etree

    root = etree.parse(str(path)).getroot()
    return {name: _typed(kind, text, f"{path}: {name}") for name, kind, text, _ in parameter_set_entries(root)}


def fmpy_parameter_set(values: dict[str, Any]):
    """The ``parameter_set`` argument of fmpy.ssp.simulation.simulate_ssp, with typed values.

    fmpy matches each name's 'component.' prefix and converts with float/int/
    (value != 0.0); it cannot set Strings, so they are refused here.
    """
    from fmpy.ssp.ssd import Parameter, ParameterSet

    params = []
    for name, value in values.items():
        if isinstance(value, str):
            raise ValueError(f"{name}: fmpy's SSP master cannot set String parameters; "
                             "embed the profile with embed_profile() instead")
        kind, _ = _ssv_value_element(value)
        params.append(Parameter(name=name, type=kind, value=value))
    return ParameterSet(name="wallmo", parameters=params)


@functools.lru_cache(maxsize=None)
def _schema(name: str):
    """One of the SSP 1.0 XML schemas fmpy ships (e.g. SystemStructureDescription.xsd)."""
    import fmpy.ssp
    from lxml import etree

    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def _validate(doc, schema: str) -> list[str]:
    """Problems of an XML element against a schema, each 'line N: message' (empty if valid)."""
    s = _schema(schema)
    if s.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in s.error_log]


def validate_ssd(ssd: bytes) -> list[str]:
    """Problems of an SSD against fmpy's SSP 1.0 XSD (empty if valid)."""
    from lxml import etree

    return _validate(etree.fromstring(ssd), "SystemStructureDescription.xsd")


def validate_ssv(ssv: bytes) -> list[str]:
    """Problems of a parameter set (.ssv) against fmpy's SSP 1.0 XSD (empty if valid)."""
    from lxml import etree

    return _validate(etree.fromstring(ssv), "SystemStructureParameterValues.xsd")


def component_bindings(root) -> list[tuple[str, str, Any]]:
    """(component, where, ssv:ParameterSet element or source path) of each component-level
    ParameterBinding of an SSD root element: inline ParameterValues, or a ``source`` .ssv."""
    out = []
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        for b in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            where = f"{SSD_NAME} line {b.sourceline}"
            if b.get("source"):
                out.append((comp.get("name"), where, b.get("source")))
            for ps in b.iterfind("ssd:ParameterValues/ssv:ParameterSet", NS):
                out.append((comp.get("name"), where, ps))
    return out


def bind_parameters(ssd: bytes, values: dict[str, Any], name: str = "wallmo") -> bytes:
    """The SSD with each component's ParameterBindings replaced by one inline parameter set,
    ``name``, holding that component's entries of ``values`` ('component.variable' -> value).

    Component-level bindings are the ones libcosim applies (it ignores system-level ones,
    fmpy ignores both); names inside are the component's variable names.
    """
    from lxml import etree

    root = etree.fromstring(ssd, etree.XMLParser(remove_blank_text=True))
    comps = {c.get("name"): c for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}
    per_comp: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        comp, _, var = key.partition(".")
        if comp not in comps or not var:
            raise ValueError(f"parameter {key!r}: no component {comp!r} in the SSD")
        per_comp.setdefault(comp, {})[var] = value
    ssd_ns, ssv_ns = f"{{{NS['ssd']}}}", f"{{{NS['ssv']}}}"
    for comp_name, comp in comps.items():
        for old in comp.findall("ssd:ParameterBindings", NS):
            comp.remove(old)
        if comp_name not in per_comp:
            continue
        pbs = etree.Element(ssd_ns + "ParameterBindings")
        pv = etree.SubElement(etree.SubElement(pbs, ssd_ns + "ParameterBinding"), ssd_ns + "ParameterValues")
        ps = etree.SubElement(pv, ssv_ns + "ParameterSet", version="1.0", name=name)
        params = etree.SubElement(ps, ssv_ns + "Parameters")
        for var, value in per_comp[comp_name].items():
            kind, text = _ssv_value_element(value)
            etree.SubElement(etree.SubElement(params, ssv_ns + "Parameter", name=var), ssv_ns + kind, value=text)
        conns = comp.find("ssd:Connectors", NS)
        if conns is not None:                 # the XSD's order: Connectors, ..., ParameterBindings
            conns.addnext(pbs)
        else:
            comp.insert(0, pbs)
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def bound_values(ssp: Path | str) -> dict[str, Any]:
    """Typed values ('component.variable' -> value) of the SSD's component-level bindings."""
    from lxml import etree

    out: dict[str, Any] = {}
    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read(SSD_NAME))
        for comp, where, ps in component_bindings(root):
            if isinstance(ps, str):
                ps = etree.fromstring(zf.read(ps))
            for name, kind, text, _ in parameter_set_entries(ps):
                out[f"{comp}.{name}"] = _typed(kind, text, f"{where}: {name}")
    return out


def rebind_ssp(ssp: Path | str, values: dict[str, Any], out_ssp: Path | str) -> Path:
    """Copy an SSP with its SSD's component-level bindings holding ``values`` (see bind_parameters)."""
    entries = read_zip(Path(ssp))
    entries[SSD_NAME] = bind_parameters(entries[SSD_NAME], values)
    write_zip(Path(out_ssp), entries)
    return Path(out_ssp)


def fmu_variables(ssp: Path | str) -> dict[str, dict[str, Any]]:
    """{component: {variable name: fmpy ModelVariable}} of every component FMU of a packed SSP."""
    from lxml import etree

    with zipfile.ZipFile(ssp) as zf:
        root = etree.fromstring(zf.read(SSD_NAME))
        return {c.get("name"): _model_variables(zf.read(c.get("source")))
                for c in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS)}


def _model_variables(fmu: bytes) -> dict[str, Any]:
    from fmpy import read_model_description

    return {v.name: v for v in read_model_description(io.BytesIO(fmu), validate=False).modelVariables}


def variable_unit(v) -> str | None:
    """The unit of an fmpy ModelVariable (its own, or its declared type's)."""
    return v.unit or (v.declaredType.unit if v.declaredType is not None else None)


def connector_problem(kind: str | None, type_: str | None, unit: str | None, v, source: str) -> str | None:
    """Why FMU variable ``v`` (an fmpy ModelVariable, None if ``source`` has none) cannot be an SSD
    connector of ``kind`` (input/output), ``type_`` (Real, ...) and ``unit`` (None: any); None if it can."""
    if v is None:
        return f"no such {kind or 'variable'} in {source}"
    if v.causality != kind or v.type != type_:
        return f"SSD says {kind} {type_}, FMU says {v.causality} {v.type}"
    if unit is not None and unit != variable_unit(v):
        return f"SSD says unit {unit}, FMU says {variable_unit(v) or 'no unit (not declared)'}"
    return None


def unit_not_declared(unit: str | None, v) -> bool:
    """Whether FMU variable ``v`` (an fmpy ModelVariable or None) declares no unit where the SSD's
    connector has ``unit``: pythonfmu 0.7.0 cannot declare units, so a candidate built with it
    alone has none; that is a warning, not a mismatch (``wallmo fmu add-units`` adds them)."""
    return v is not None and unit is not None and variable_unit(v) is None


def ssd_connectors(root) -> dict[str, list[tuple[str, str | None, str | None, str | None, int]]]:
    """{component: [(name, kind, type, unit or None, source line)]} of an SSD root element's connectors."""
    from lxml import etree

    out: dict[str, list] = {}
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        out[comp.get("name")] = [(k.get("name"), k.get("kind"), etree.QName(k[0]).localname if len(k) else None,
                                  k[0].get("unit") if len(k) else None, k.sourceline)
                                 for k in comp.iterfind("ssd:Connectors/ssd:Connector", NS)]
    return out


def check_parameters(entries, resolve, where: str, models, problems: list[str], bound: set) -> None:
    """Each parameter of a parameter set exists in its FMU as a parameter or input of the same
    type, within its range; ``resolve`` maps a name to (component, variable).  ``entries`` are
    (name, value kind, value text, source line or None) as :func:`parameter_set_entries` gives."""
    for name, kind, text, line in entries:
        loc = f"{where}{'' if line is None else f' line {line}'}: parameter {name}"
        comp, var = resolve(name)
        if comp not in models:
            problems.append(f"{loc}: no component {comp!r} in the SSD")
            continue
        v = models[comp].get(var)
        if v is None:
            problems.append(f"{loc}: component {comp} ({COMPONENTS.get(comp, '?')}) has no variable {var!r}")
            continue
        if v.causality not in ("parameter", "input"):
            problems.append(f"{loc}: {comp}.{var} is an {v.causality}, not a parameter or input")
            continue
        if kind != v.type:
            problems.append(f"{loc}: the set gives a {kind}, {comp}.{var} is {v.type}")
            continue
        bound.add((comp, var))
        try:
            value = _typed(kind, text, loc)
        except ValueError as e:
            problems.append(str(e))
            continue
        if kind in ("Real", "Integer"):
            lo = -math.inf if v.min is None else float(v.min)
            hi = math.inf if v.max is None else float(v.max)
            if not lo <= value <= hi:
                problems.append(f"{loc} = {value:g} is outside {comp}.{var}'s range [{lo:g}, {hi:g}]")


class MalformedXml(ValueError):
    """An XML member of an SSP that is not well-formed; the message gives the member and line."""


def parse_xml(data: bytes, where: str):
    """The root element of ``data``; MalformedXml naming ``where`` and the line if it cannot be parsed."""
    from lxml import etree

    try:
        return etree.fromstring(data)
    except etree.XMLSyntaxError as e:
        raise MalformedXml(f"{where} line {e.lineno}: not well-formed XML: {e.msg}") from None


def check_ssp(ssp: Path | str) -> list[str]:
    """Problems of a packed SSP, each with its location; empty if all is well (see
    :func:`_check_ssp`); an XML member that is not well-formed is one problem, and the last."""
    try:
        return _check_ssp(ssp)
    except MalformedXml as e:
        return [str(e)]


def leaves_its_folder(member: str) -> bool:
    """Whether the zip member name ``member`` would be unpacked outside the archive's folder:
    an absolute path (``/x``, ``\\x``, ``C:x``) or one with a ``..`` part."""
    parts = member.replace("\\", "/").split("/")
    return member.startswith(("/", "\\")) or (len(member) > 1 and member[1] == ":") or ".." in parts


def _check_ssp(ssp: Path | str) -> list[str]:
    """Problems of a packed SSP, each with its location; empty if all is well.

    * no archive member leaves the archive's folder when unpacked (``../x``, ``/x``);
    * the SSD and every parameter set (inline in the SSD or a .ssv file in the archive) pass
      the SSP 1.0 XSD;
    * every component's FMU is in the archive; every connector exists in its FMU with the same
      causality, type and (if the SSD gives one) unit;
    * every connection joins a declared output to a declared input of the same type and unit;
    * every FMU input is fed by exactly one connection or bound by a parameter set;
    * every parameter a set names exists in its FMU, as a parameter or input, of the same type
      and within its range.  Component-level sets name the component's variables; system-level
      sets and the archive's resources/*.ssv name 'component.variable'.

    fmpy silently runs an SSP that breaks any of these (a dangling connection is wired to a
    wrong source; an unknown parameter is ignored): run this first.
    """
    problems: list[str] = []
    with zipfile.ZipFile(ssp) as zf:
        archive = set(zf.namelist())
        outside = [name for name in zf.namelist() if leaves_its_folder(name)]
        if outside:         # fmpy unpacks every member: refused before anything else is read
            return [f"{name}: an archive member whose path leaves the SSP's folder (absolute or "
                    "with '..'); refusing to unpack it" for name in outside]
        if SSD_NAME not in archive:
            return [f"{SSD_NAME}: not in the archive"]
        ssd = zf.read(SSD_NAME)
        root = parse_xml(ssd, SSD_NAME)
        problems += [f"{SSD_NAME} {p}" for p in _validate(root, "SystemStructureDescription.xsd")]
        models, declared = _check_connectors(zf, root, archive, problems)
        fed = _check_connections(root, models, declared, problems)
        bound = _check_component_sets(zf, root, archive, models, problems)
        _check_system_sets(zf, root, archive, models, problems, bound)
    _check_inputs_fed(models, fed, bound, problems)
    return problems


def _check_connectors(zf, root, archive: set[str], problems: list[str]):
    """Every component's FMU is in the archive and has each connector the SSD gives it, with
    the same causality, type and unit; returns (component -> its FMU's variables,
    (component, connector) -> declared kind)."""
    from lxml import etree

    models: dict[str, dict[str, Any]] = {}
    declared: dict[tuple[str, str], str] = {}
    connectors = ssd_connectors(root)
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        name, source = comp.get("name"), comp.get("source")
        if source not in archive:
            problems.append(f"{SSD_NAME} line {comp.sourceline}: component {name}: {source} is not in the SSP")
            continue
        try:
            models[name] = _model_variables(zf.read(source))
        except etree.XMLSyntaxError as e:
            problems.append(f"{source}: modelDescription.xml line {e.lineno}: not well-formed XML: {e.msg}")
            continue
        for kname, causality, kind, unit, line in connectors[name]:
            declared[(name, kname)] = causality
            problem = connector_problem(causality, kind, unit, models[name].get(kname), source)
            if problem:
                problems.append(f"{SSD_NAME} line {line}: connector {name}.{kname}: {problem}")
    return models, declared


def _check_connections(root, models, declared, problems: list[str]) -> dict[tuple[str, str], int]:
    """Every connection joins a declared output to a declared input of the same type and unit;
    returns how many connections feed each (component, input)."""
    fed: dict[tuple[str, str], int] = {}
    for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS):
        a = (c.get("startElement"), c.get("startConnector"))
        b = (c.get("endElement"), c.get("endConnector"))
        loc = f"{SSD_NAME} line {c.sourceline}: connection {a[0]}.{a[1]} -> {b[0]}.{b[1]}"
        if None in a or None in b:
            problems.append(f"{loc}: both ends need an element (libcosim requires it)")
            continue
        for end, want in ((a, "output"), (b, "input")):
            if declared.get(end) != want:
                problems.append(f"{loc}: {end[0]}.{end[1]} is not a declared {want} connector")
        va, vb = models.get(a[0], {}).get(a[1]), models.get(b[0], {}).get(b[1])
        if va is not None and vb is not None:
            if va.type != vb.type:
                problems.append(f"{loc}: type mismatch, {va.type} -> {vb.type}")
            elif variable_unit(va) != variable_unit(vb):
                problems.append(f"{loc}: unit mismatch, {variable_unit(va)} -> {variable_unit(vb)}")
        fed[b] = fed.get(b, 0) + 1
    return fed


def _check_component_sets(zf, root, archive: set[str], models, problems: list[str]) -> set[tuple[str, str]]:
    """Each component-level parameter set is in the archive, valid, and names parameters of its
    component's FMU; returns the (component, variable) pairs they bind."""
    bound: set[tuple[str, str]] = set()
    for comp, where, ps in component_bindings(root):
        if isinstance(ps, str):
            if ps not in archive:
                problems.append(f"{where}: parameter set {ps} is not in the SSP")
                continue
            where, ps = ps, parse_xml(zf.read(ps), ps)
            problems += [f"{where} {p}" for p in _validate(ps, "SystemStructureParameterValues.xsd")]
        else:
            where = SSD_NAME
            problems += [f"{SSD_NAME} {p}" for p in _validate(ps, "SystemStructureParameterValues.xsd")]
        check_parameters(parameter_set_entries(ps), lambda n, c=comp: (c, n), where, models, problems, bound)
    return bound


def _check_system_sets(zf, root, archive: set[str], models, problems: list[str], bound: set) -> None:
    """The system-level parameter sets and the archive's resources/*.ssv are valid and name
    'component.variable' of the FMUs; a system-level binding adds to ``bound``."""
    from lxml import etree

    system_sets = [b.get("source") for b in root.iterfind("ssd:System/ssd:ParameterBindings/"
                                                          "ssd:ParameterBinding", NS) if b.get("source")]
    archive_sets = sorted(n for n in archive if n.startswith("resources/") and n.endswith(".ssv"))
    for source in dict.fromkeys(system_sets + archive_sets):
        if source not in archive:
            problems.append(f"{SSD_NAME}: system parameter set {source} is not in the SSP")
            continue
        data = zf.read(source)
        errors = _validate(parse_xml(data, source), "SystemStructureParameterValues.xsd")
        problems += [f"{source} {p}" for p in errors]
        if not errors:
            ps = etree.fromstring(data)
            check_parameters(parameter_set_entries(ps), lambda n: tuple(n.split(".", 1)) if "." in n
                              else ("", n), source, models, problems,
                              bound if source in system_sets else set())


def _check_inputs_fed(models, fed, bound, problems: list[str]) -> None:
    """Every FMU input is fed by exactly one connection or bound by a parameter set."""
    for comp, variables in models.items():
        for v in variables.values():
            if v.causality != "input":
                continue
            n = fed.get((comp, v.name), 0)
            if n > 1:
                problems.append(f"input {comp}.{v.name} is fed by {n} connections (need 1)")
            elif n == 0 and (comp, v.name) not in bound:
                problems.append(f"input {comp}.{v.name} is fed by 0 connections and bound by no parameter "
                                f"set: it would stay at its start value {v.start}")
