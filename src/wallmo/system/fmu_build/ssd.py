"""ssp/SystemStructure.ssd and ssp/<scenario>.ssv generated from the slaves' variable tables and
:mod:`wallmo.operation.scenarios` (the one source of every number), and the SSP archive packed from them."""
from __future__ import annotations

from pathlib import Path

from ...operation.scenarios import SCENARIO_IDS
from ..ssp.format import COMPONENTS, NS, SSD_NAME, bind_parameters, scenario_values, ssv_text, write_zip
from .loaders import load_bundled_core, variables
from .model_description import UNITS
from .sources import SSP_SRC

#: Scenarios that get a .ssv parameter set: those the joystick FMU knows by id.
SSV_SCENARIOS = tuple(SCENARIO_IDS.values())


def connections(tables: dict[str, tuple]) -> list[tuple[str, str, str, str]]:
    """(start component, output, end component, input): each input wired to the same-named output.

    Raises ValueError if an input has no such output, or more than one.
    """
    out = []
    for comp, table in tables.items():
        for v in table:
            if v.causality != "input":
                continue
            sources = [(c, w) for c, t in tables.items() if c != comp
                       for w in t if w.causality == "output" and w.name == v.name]
            if len(sources) != 1:
                raise ValueError(f"input {comp}.{v.name} has {len(sources)} same-named outputs")
            (src, w), = sources
            if w.type != v.type:
                raise ValueError(f"{src}.{w.name} ({w.type}) -> {comp}.{v.name} ({v.type}): types differ")
            out.append((src, v.name, comp, v.name))
    return out


def ssd_text(core=None) -> bytes:
    """SystemStructure.ssd (SSP 1.0) generated from the slaves' tables and the install scenario:
    connectors with their units, the connections, each component's parameter binding (the
    install scenario's values), the OSP fixed-step annotation libcosim reads."""
    from lxml import etree

    core = core if core is not None else load_bundled_core()
    install = core.operation.scenarios.get("install")
    tables = {comp: variables(model, core) for comp, model in COMPONENTS.items()}
    used_units: set[str] = set()
    ssd, ssc = f"{{{NS['ssd']}}}", f"{{{NS['ssc']}}}"
    root = etree.Element(ssd + "SystemStructureDescription", nsmap=NS, version="1.0", name="WallMo")
    system = etree.SubElement(root, ssd + "System", name="WallMo",
                              description="WallMo glass-panel mounting robot: joystick -> controller -> plant")
    elements = etree.SubElement(system, ssd + "Elements")
    for comp, model in COMPONENTS.items():
        c = etree.SubElement(elements, ssd + "Component", name=comp,
                             type="application/x-fmu-sharedlibrary", source=f"resources/{model}.fmu")
        conns = etree.SubElement(c, ssd + "Connectors")
        for v in tables[comp]:
            if v.causality in ("input", "output"):
                k = etree.SubElement(conns, ssd + "Connector", name=v.name, kind=v.causality)
                t = etree.SubElement(k, ssc + v.type)
                if v.type == "Real" and UNITS[v.unit].base is not None:   # SSP units need SI exponents
                    t.set("unit", v.unit)
                    used_units.add(v.unit)
    conns = etree.SubElement(system, ssd + "Connections")
    for a, av, b, bv in connections(tables):
        etree.SubElement(conns, ssd + "Connection", startElement=a, startConnector=av,
                         endElement=b, endConnector=bv)
    units = etree.SubElement(root, ssd + "Units")
    for name in sorted(used_units):
        u = etree.SubElement(units, ssc + "Unit", name=name)
        etree.SubElement(u, ssc + "BaseUnit", {k: str(e) for k, e in sorted(UNITS[name].base.items())})
    de = etree.SubElement(root, ssd + "DefaultExperiment", startTime="0.0", stopTime=repr(float(install.stop_time)))
    ann = etree.SubElement(etree.SubElement(de, ssd + "Annotations"), ssc + "Annotation",
                           type="com.opensimulationplatform")
    algo = etree.SubElement(ann, f"{{{NS['osp']}}}Algorithm")
    etree.SubElement(algo, f"{{{NS['osp']}}}FixedStepAlgorithm", baseStepSize=repr(float(install.step)))
    # the FMUs' defaults are the install scenario, and so are the component-level bindings
    # (which libcosim applies; fmpy is given its parameter set by wallmo)
    return bind_parameters(etree.tostring(root), scenario_values("install", core), "install")


def ssp_sources(core=None) -> dict[str, bytes]:
    """File name -> content of everything in ssp/ (the SSD and one .ssv per scenario)."""
    core = core if core is not None else load_bundled_core()
    out = {SSD_NAME: ssd_text(core)}
    for name in SSV_SCENARIOS:
        out[f"{name}.ssv"] = ssv_text(name, scenario_values(name, core))
    return out


def sync_ssp_sources(ssp_dir: Path | str = SSP_SRC, core=None) -> list[Path]:
    """Regenerate ssp/ from the core and the slaves; write only files whose content changed."""
    ssp_dir = Path(ssp_dir)
    ssp_dir.mkdir(parents=True, exist_ok=True)
    changed = []
    for name, data in ssp_sources(core).items():
        path = ssp_dir / name
        if not path.is_file() or path.read_bytes() != data:
            path.write_bytes(data)
            changed.append(path)
    return changed


def pack_ssp(fmus: dict[str, Path], out: Path, sources: dict[str, bytes]) -> Path:
    """Write the SSP archive from the ssp/ sources (name -> bytes) and the built FMUs (model -> path)."""
    entries = {SSD_NAME: sources[SSD_NAME]}
    for model, path in fmus.items():
        entries[f"resources/{model}.fmu"] = Path(path).read_bytes()
    for name, data in sources.items():
        if name.endswith(".ssv"):
            entries[f"resources/{name}"] = data
    write_zip(out, entries)
    return out


