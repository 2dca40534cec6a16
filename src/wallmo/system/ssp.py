"""WallMo SSP files at run time: parameter sets, fmpy's parameter_set, checks, profile embedding.

fmpy's SSP master ignores the SSD's ParameterBindings and turns Boolean .ssv
strings into True, so :func:`fmpy_parameter_set` builds the typed parameter
set it needs from :func:`scenario_values` or :func:`read_ssv`.  fmpy also
silently wires a dangling connection to a wrong source: :func:`check_ssp`
checks an SSP before it runs.  ``build_fmus.py`` uses the same functions to
write the SSP.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
import zipfile
from pathlib import Path
from typing import Any

from ..joystick import Profile

SSD_NAME = "SystemStructure.ssd"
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
    import wallmo.scenarios  # noqa: F401  (makes wallmo.scenarios an attribute)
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


def scenario_values(name: str, core=None, **params: Any) -> dict[str, Any]:
    """Typed SSP parameter values ('component.variable' -> value) of a scenario.

    ``params`` are the scenario builder's keywords (see wallmo.scenarios.get).
    The controller strategy is not part of a scenario: set 'controller.strategy'.
    """
    core = core if core is not None else _package()
    sc = core.scenarios.get(name, **params)
    ids = {v: k for k, v in core.scenarios.SCENARIO_IDS.items()}
    values: dict[str, Any] = {f"plant.q{i + 1}_0": float(sc.q0[i]) for i in range(3)}
    values["plant.payload"] = float(sc.payload)
    values["plant.h_int"] = float(sc.h_int)
    for key, v in zip(("move", "slide", "lift"), sc.s_max):
        values[f"controller.s_max_{key}"] = float(v)
    if name in ids and not params:
        values["joystick.scenario"] = ids[name]
    return values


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


def read_ssv(path: Path | str) -> dict[str, Any]:
    """Typed values of an .ssv file ('component.variable' -> float/int/bool/str)."""
    from lxml import etree

    out: dict[str, Any] = {}
    root = etree.parse(str(path)).getroot()
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        elem = p[0]
        kind, text = etree.QName(elem).localname, elem.get("value")
        if kind == "Real":
            out[p.get("name")] = float(text)
        elif kind == "Integer":
            out[p.get("name")] = int(text)
        elif kind == "Boolean":
            if text not in ("true", "false", "1", "0"):
                raise ValueError(f"{path}: {p.get('name')}: Boolean value {text!r} is not true/false")
            out[p.get("name")] = text in ("true", "1")
        elif kind == "String":
            out[p.get("name")] = text
        else:
            raise ValueError(f"{path}: {p.get('name')}: unsupported parameter type {kind}")
    return out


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


def validate_ssd(ssd: bytes) -> list[str]:
    """Problems of an SSD against fmpy's SSP 1.0 XSD (empty if valid)."""
    import fmpy.ssp
    from lxml import etree

    schema = etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / "SystemStructureDescription.xsd"))
    doc = etree.fromstring(ssd)
    if schema.validate(doc):
        return []
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


def check_ssp(ssp: Path | str) -> list[str]:
    """Problems of a packed SSP: XSD validity, and every connector and connection end
    existing in its FMU with matching type and causality (fmpy silently wires a
    dangling connection to a wrong source).  Empty if all is well.
    """
    from lxml import etree
    from fmpy import read_model_description

    problems = []
    with zipfile.ZipFile(ssp) as zf:
        ssd = zf.read(SSD_NAME)
        problems += validate_ssd(ssd)
        root = etree.fromstring(ssd)
        models = {}
        with tempfile.TemporaryDirectory() as tmp:
            for comp in root.iterfind(".//ssd:Elements/ssd:Component", NS):
                name, source = comp.get("name"), comp.get("source")
                if source not in zf.namelist():
                    problems.append(f"component {name}: {source} is not in the SSP")
                    continue
                path = Path(tmp) / Path(source).name
                path.write_bytes(zf.read(source))
                md = read_model_description(str(path), validate=False)
                models[name] = {v.name: v for v in md.modelVariables}
                for k in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
                    v = models[name].get(k.get("name"))
                    kind = etree.QName(k[0]).localname if len(k) else None
                    if v is None:
                        problems.append(f"connector {name}.{k.get('name')}: no such variable in {source}")
                    elif v.causality != k.get("kind") or v.type != kind:
                        problems.append(f"connector {name}.{k.get('name')}: SSD says {k.get('kind')} {kind}, "
                                        f"FMU says {v.causality} {v.type}")
    declared = {(c.get("name"), k.get("name")): k.get("kind")
                for c in root.iterfind(".//ssd:Elements/ssd:Component", NS)
                for k in c.iterfind("ssd:Connectors/ssd:Connector", NS)}
    fed = {}
    for c in root.iterfind(".//ssd:Connections/ssd:Connection", NS):
        a = (c.get("startElement"), c.get("startConnector"))
        b = (c.get("endElement"), c.get("endConnector"))
        if None in a or None in b:
            problems.append(f"connection {a} -> {b}: both ends need an element (libcosim requires it)")
            continue
        for end, want in ((a, "output"), (b, "input")):
            if declared.get(end) != want:
                problems.append(f"connection {a[0]}.{a[1]} -> {b[0]}.{b[1]}: {end[0]}.{end[1]} "
                                f"is not a declared {want} connector")
        va, vb = models.get(a[0], {}).get(a[1]), models.get(b[0], {}).get(b[1])
        if va is not None and vb is not None and va.type != vb.type:
            problems.append(f"connection {a[0]}.{a[1]} -> {b[0]}.{b[1]}: {va.type} -> {vb.type}")
        fed[b] = fed.get(b, 0) + 1
    for end, kind in sorted(declared.items()):
        if kind == "input" and fed.get(end, 0) != 1:
            problems.append(f"input {end[0]}.{end[1]} is fed by {fed.get(end, 0)} connections (need 1)")
    return problems
