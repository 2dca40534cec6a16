"""``wallmo fmu add-units``: a candidate FMU with the SSD's units on the connectors that declare none.

pythonfmu 0.7.0 cannot declare a variable's unit, so an FMU built with it alone has none;
``wallmo check`` then warns "unit not declared" for each connector.  This writes a copy
(or, asked to, the file itself) whose modelDescription.xml gives each such connector the unit
the SSD gives it (else the unit of our FMU's variable of that name), with the unit defined in
UnitDefinitions (copied from our FMU, whose definitions carry the base units), as FMI 2.0
asks.  Every other archive member is copied as it is, and the result must pass fmpy's
validation.  The GUID stays: the FMU's binary is the same.
"""
from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path

from ..ssp.format import COMPONENTS, MODEL_DESCRIPTION
from .substitute import SubstitutionError, checked_component, connectors, validation_problems

#: The elements of fmiModelDescription that come before UnitDefinitions (FMI 2.0's schema order).
_BEFORE_UNITS = ("ModelExchange", "CoSimulation")


def with_units(model_description: bytes, units: dict[str, str], definitions: dict[str, object]
               ) -> tuple[bytes, list[str]]:
    """(``model_description`` with ``units`` (variable name -> unit) set on each Real variable
    of that name that declares no unit, the names it set).  ``definitions`` are lxml Unit
    elements by name to copy into UnitDefinitions (a bare <Unit name=...> for one not there)."""
    import copy

    from lxml import etree

    root = etree.fromstring(model_description)
    added = []
    for sv in root.iterfind("ModelVariables/ScalarVariable"):
        real = sv.find("Real")
        unit = units.get(sv.get("name"))
        if unit is None or real is None or real.get("unit") is not None or real.get("declaredType") is not None:
            continue
        real.set("unit", unit)
        added.append(sv.get("name"))
    if added:
        defs = root.find("UnitDefinitions")
        if defs is None:
            defs = etree.Element("UnitDefinitions")
            before = [e for e in root if e.tag in _BEFORE_UNITS]
            if before:
                before[-1].addnext(defs)
            else:
                root.insert(0, defs)
            defs.tail = before[-1].tail if before else None
        have = {u.get("name") for u in defs.iterfind("Unit")}
        for unit in sorted({units[n] for n in added} - have):
            defs.append(copy.deepcopy(definitions[unit]) if unit in definitions else etree.Element("Unit", name=unit))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8"), added


def _our_unit_definitions(ssp: Path, component: str) -> dict[str, object]:
    from lxml import etree

    with zipfile.ZipFile(ssp) as zf, zipfile.ZipFile(zf.open(f"resources/{COMPONENTS[component]}.fmu")) as ours:
        root = etree.fromstring(ours.read(MODEL_DESCRIPTION))
    return {u.get("name"): u for u in root.iterfind("UnitDefinitions/Unit")}


def add_units(fmu: str | os.PathLike, component: str, ssp: str | os.PathLike, out: str | os.PathLike
              ) -> list[str]:
    """Write ``out`` (may be ``fmu`` itself): ``fmu`` with the units of ``component``'s connectors
    in ``ssp`` set where it declares none; returns the variables given a unit.  Every other
    member is copied with its bytes and zip attributes.  SubstitutionError (one line) if the
    result fails fmpy's validation where ``fmu`` did not (nothing is written then)."""
    fmu, ssp, out = Path(fmu), Path(ssp), Path(out)
    component = checked_component(component)
    units = {name: unit for name, _, _, unit in connectors(ssp, component) if unit is not None}
    before = set(validation_problems(fmu))
    fd, tmp = tempfile.mkstemp(prefix=out.name + ".", suffix=".tmp", dir=out.parent)
    os.close(fd)
    added: list[str] = []
    try:
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(tmp, "w") as zout:
            for info in zin.infolist():
                data = zin.read(info)
                if info.filename == MODEL_DESCRIPTION:
                    data, added = with_units(data, units, _our_unit_definitions(ssp, component))
                zout.writestr(info, data)
        os.chmod(tmp, fmu.stat().st_mode & 0o777)
        new = [p.replace(tmp, str(out)) for p in validation_problems(tmp)
               if p.replace(tmp, str(fmu)) not in before]
        if new:
            raise SubstitutionError(f"{out}: not written, the result fails fmpy's validation: {new[0]}")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return added
