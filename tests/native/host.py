"""Drive the native test host (wallmo_host.c) from the tests: compile it, unzip FMUs, write plans.

The host is a C program with no Python of its own: it dlopens each FMU's Linux binary as
native FMI masters do.  Unzipping (Python's zipfile) and reading modelDescription.xml and
the SSD (fmpy) are done here, before the host runs; the host gets a plain-text plan (see the
comment at the top of wallmo_host.c) and the FMUs' unzipped folders.
"""
from __future__ import annotations

import glob
import os
import re
import shlex
import shutil
import subprocess
import zipfile
from pathlib import Path

from fmpy import read_model_description

from wallmo.system import fmu_build
from wallmo.system.fmu_build import fmi_status
from wallmo.system.export import reference
from wallmo.system.masters.resolved_scenario import resolve
from wallmo.system.masters.run import SOURCES

SOURCE = Path(__file__).with_name("wallmo_host.c")
#: The hosts' platform layer, which each host includes.
PLATFORM_HEADER = Path(__file__).with_name("host_platform.h")
TYPES = {"Real": "R", "Integer": "I", "Boolean": "B"}


def headers() -> dict[str, bytes]:
    """The headers a host's source includes beside it (compile_c's ``headers``)."""
    return {PLATFORM_HEADER.name: PLATFORM_HEADER.read_bytes()}


def compile_host(dest: Path) -> Path:
    """The host compiled with the compiler the build uses (fmi_status.compiler)."""
    return fmi_status.compile_c(SOURCE, dest, flags=("-std=c99", "-O2", "-Wall", "-Wextra", "-pthread"),
                                libs=("-ldl", "-lpthread", "-lm"), headers=headers())


def unzip(archive: Path, folder: Path) -> Path:
    """``archive`` extracted into ``folder`` (created); returns ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(archive) as z:
        z.extractall(folder)
    return folder


def _value(v) -> str:
    return repr(float(v)) if not isinstance(v, bool) else str(int(v))


class Model:
    """One unzipped FMU: its folder and modelDescription.xml's variables."""

    def __init__(self, fmu: Path, folder: Path):
        self.folder = unzip(fmu, folder)
        self.md = read_model_description(str(fmu))
        self.identifier = self.md.coSimulation.modelIdentifier
        self.vars = {v.name: v for v in self.md.modelVariables}

    def ref(self, name: str) -> str:
        """'TYPE VR' of variable ``name``."""
        v = self.vars[name]
        return f"{TYPES[v.type]} {v.valueReference}"

    def fmu_line(self, key: str, instance: str) -> str:
        return f"fmu {key} {self.identifier} {self.md.guid} {instance} {self.folder}"

    def outputs(self) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == "output"]


def alone_plan(model: str, fmu: Path, folder: Path, plan: Path, steps: int | None = None,
               logging: bool = False) -> Path:
    """A plan running ``model`` alone on its reference case (fmus/<name>/: its documented
    input CSV, the default parameters and the reference's step), as tests/fmu/test_reference.py
    does with fmpy; ``steps`` cuts it short."""
    from fmpy.util import read_csv

    case = reference.CASES[model]
    step = reference.reference_step(read_csv(str(reference.reference_path(fmu_build.ROOT, model))))
    m = Model(fmu, folder)
    stop = case.stop_time if steps is None else steps * step
    lines = [m.fmu_line("a", model), "master alone", f"time 0.0 {stop!r} {step!r}", f"logging {int(logging)}"]
    csv = reference.input_path(fmu_build.ROOT, model)
    if case.inputs is not None:
        header = [h.strip('"') for h in csv.read_text().splitlines()[0].split(",")]
        lines.append(f"inputs {csv}")
        lines += [f"input a {m.ref(name)} {header.index(name)}"
                  for name in m.vars if m.vars[name].causality == "input"]
    lines += [f"output a {m.ref(name)} {name}" for name in m.outputs()]
    plan.write_text("\n".join(lines) + "\n")
    return plan


def ssp_plan(ssp: Path, scenario: str, strategy: str, folder: Path, plan: Path, n: int | None = None,
             logging: bool = False) -> Path:
    """A plan running the SSP's three FMUs coupled as its SSD connects them (Jacobi, the
    scenario's step, every connector 0 at the first step), with the run's parameters, for
    the scenario's ``n`` steps; records wallmo's result fields."""
    from fmpy.ssp.ssd import find_components, get_connections, read_ssd

    from wallmo.operation import scenarios

    sc = scenarios.get(scenario)
    n = n if n is not None else int(round(sc.stop_time / sc.step))
    unzipped = unzip(ssp, folder / "ssp")
    ssd = read_ssd(str(ssp))
    models = {c.name: Model(unzipped / c.source, folder / c.name) for c in find_components(ssd.system)}
    lines = [m.fmu_line(name, name) for name, m in models.items()]
    lines += ["master jacobi", f"time 0.0 {(n - 0.5) * sc.step!r} {sc.step!r}", f"logging {int(logging)}"]
    for key, value in resolve(scenario, strategy, {}).values.items():
        comp, var = key.split(".", 1)
        lines.append(f"param {comp} {models[comp].ref(var)} {_value(value)}")
    for a, b in get_connections(ssd.system):
        lines.append(f"connect {a.parent.name} {models[a.parent.name].ref(a.name)} "
                     f"{b.parent.name} {models[b.parent.name].ref(b.name)}")
    lines += [f"output {comp} {models[comp].ref(var)} {field}" for field, (comp, var) in SOURCES.items()]
    plan.write_text("\n".join(lines) + "\n")
    return plan


def run(host: Path, *args: str | os.PathLike, cwd: Path, env: dict[str, str] | None = None,
        timeout: float = 600) -> subprocess.CompletedProcess:
    """The host run as ``env -i [env...] host args`` (a clean environment: no PYTHONPATH,
    no venv on PATH, nothing of the caller's) in the working folder ``cwd``."""
    assignments = [f"{k}={v}" for k, v in (env or {}).items()]
    return subprocess.run(["/usr/bin/env", "-i", *assignments, str(host), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def machine_pythons() -> list[str]:
    """Every CPython shared library of this machine: those the dynamic loader finds by the
    standard names (ldconfig's cache) and those of the installations in the usual places."""
    out = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True).stdout
    found = {m.group(1) for m in re.finditer(r"libpython3[.\d]*\.so[.\d]* .*=> (\S+)", out)}
    for pattern in ("/root/.pyenv/versions/*/lib/libpython*.so*", "/usr/lib/*/libpython*.so*",
                    "/usr/lib/libpython*.so*", "/usr/local/lib/libpython*.so*", "/opt/*/lib/libpython*.so*"):
        found.update(glob.glob(pattern))
    return sorted(p for p in found if Path(p).is_file() and not Path(p).is_symlink())


def system_libraries(*sonames: str) -> list[str]:
    """The files the dynamic loader resolves ``sonames`` to (ldconfig's cache), symlinks followed."""
    out = subprocess.run(["/sbin/ldconfig", "-p"], capture_output=True, text=True).stdout
    return sorted({os.path.realpath(m.group(2)) for m in re.finditer(r"^\s*(\S+) .*=> (\S+)", out, re.M)
                   if m.group(1) in sonames})


def can_hide() -> bool:
    """Whether this machine lets a test hide files in a private mount namespace (``unshare -rm``)."""
    return shutil.which("unshare") is not None and subprocess.run(["unshare", "-rm", "true"]).returncode == 0


def run_hidden(host: Path, *args: str | os.PathLike, cwd: Path, hide: list[str],
               env: dict[str, str] | None = None, timeout: float = 600) -> subprocess.CompletedProcess:
    """:func:`run` in a private mount namespace in which each file of ``hide`` is /dev/null
    (``unshare -rm``; the caller checks :func:`can_hide`)."""
    binds = " && ".join(f"mount --bind /dev/null {shlex.quote(path)}" for path in hide) or "true"
    assignments = " ".join(shlex.quote(f"{k}={v}") for k, v in (env or {}).items())
    script = f'{binds} && exec /usr/bin/env -i {assignments} "$0" "$@"'
    return subprocess.run(["unshare", "-rm", "sh", "-c", script, str(host), *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def instantiate_in_fmpy(fmu: Path, folder: Path, instance: str = "joystick") -> None:
    """``fmu`` unzipped into ``folder``, instantiated (logging on) and freed by fmpy in this
    Python process; the front end's messages go to this process's stdout."""
    from fmpy.fmi2 import FMU2Slave

    m = Model(fmu, folder)
    slave = FMU2Slave(guid=m.md.guid, unzipDirectory=str(m.folder), modelIdentifier=m.identifier,
                      instanceName=instance)
    slave.instantiate(loggingOn=True)
    slave.freeInstance()
