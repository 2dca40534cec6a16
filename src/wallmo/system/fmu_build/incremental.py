"""Building the FMUs and WallMo.ssp deterministically and incrementally.

Zip entries are sorted with fixed timestamps, the GUID is derived from a hash of the inputs,
and there is no generation date.  An artefact is rebuilt only when the hash of its inputs
(stored in ``<out>/.wallmo_build.json``) changes; the inputs include this build code.
"""
from __future__ import annotations

import functools
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import uuid
from pathlib import Path

from filelock import FileLock

from ..ssp.format import check_ssp, read_zip, write_zip
from . import fmi_status
from .bundle import CORE_DIR, DEFAULTS_FILE, MANIFEST, SLAVE_IMPORTS, check_imports, core_bundle_id, core_files, \
    digest, manifest, refuse, stage_slave_source, support_module_name, support_problems
from .defaults import defaults_json
from .documentation import documentation_entries
from .loaders import initial_dependencies, load_bundled_core, variables
from .model_description import postprocess_model_description
from .runtime import runtime_entries, runtime_id
from .sources import BUILD_ROOT, CHECKOUT, CORE_SRC, FMI_STATUS_SRC, READMES, SLAVES, SUPPORT, require_sources
from .ssd import pack_ssp, ssp_sources, sync_ssp_sources

SSP_NAME = "WallMo.ssp"
STATE_FILE = ".wallmo_build.json"
LOCK_FILE = ".wallmo_build.lock"


def build_code() -> list[bytes]:
    """The source of this build package, file by file (part of every artefact's inputs)."""
    return [p.read_bytes() for p in sorted(Path(__file__).parent.glob("*.py"))]


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _load_state(out_dir: Path) -> dict:
    try:
        return json.loads((out_dir / STATE_FILE).read_text())
    except (OSError, ValueError):
        return {}


def _save_state(out_dir: Path, state: dict) -> None:
    """Written to a temporary file and renamed: an interrupted build leaves the old state."""
    tmp = out_dir / (STATE_FILE + ".tmp")
    tmp.write_text(json.dumps(state, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, out_dir / STATE_FILE)


def _up_to_date(state: dict, path: Path, inputs: str) -> bool:
    entry = state.get(path.name)
    return (entry is not None and entry.get("inputs") == inputs and path.is_file()
            and entry.get("sha256") == file_sha256(path))


def _pythonfmu_version() -> str:
    import pythonfmu
    return pythonfmu.__version__


def fmu_inputs_hash(model: str, core_src: Path = CORE_SRC, windows: bool = False,
                    portable: bool = False) -> str:
    """Hash of everything an FMU is built from (``windows``: with the Windows front end;
    ``portable``: with both front ends and the bundled runtimes): of the core, the modules it
    bundles and its defaults (a module it does not bundle is no input)."""
    windows = windows or portable
    chunks = [model.encode(), SLAVES[model].read_bytes(), SUPPORT.read_bytes(), *build_code(),
              _pythonfmu_version().encode(), FMI_STATUS_SRC.read_bytes(), fmi_status.compiler_id().encode(),
              (fmi_status.windows_compiler_id() if windows else "win64: pythonfmu's DLL").encode(),
              (f"portable: {runtime_id('linux64')}; {runtime_id('win64')}" if portable
               else str(fmi_status.build_python_library())).encode()]
    for rel, data in core_files(model, core_src):
        chunks += [rel.encode(), data]
    chunks.append(defaults_json(model, load_bundled_core(core_src)))
    return digest(chunks)


def fmu_file_inputs(model: str, inputs: str) -> str:
    """Hash of everything ``<model>.fmu`` is made from: what its GUID is made from
    (``inputs``, :func:`fmu_inputs_hash`) and its documentation, which is not part of the GUID."""
    return digest([inputs.encode(), READMES[model].read_bytes()])


@functools.lru_cache(maxsize=None)
def _say_once(line: str) -> None:
    print(line, file=sys.stderr)


def _windows_front_end(model_description: bytes) -> bytes | None:
    """The Windows front end for the FMU whose modelDescription.xml is ``model_description``,
    None (said once per process on stderr) if there is no compiler for it."""
    if fmi_status.windows_compiler() is None:
        _say_once(fmi_status.no_windows_compiler_line())
        return None
    return fmi_status.compile_library(FMI_STATUS_SRC, model_description, "win64")


def build_fmu(model: str, out_dir: Path | str = "build", force: bool = False,
              core_src: Path = CORE_SRC, _state: dict | None = None, rebuilt: list[str] | None = None,
              windows: bool = False, portable: bool = False) -> Path:
    """Build ``out_dir/<model>.fmu`` unless it is up to date; return its path.  The file's
    name is appended to ``rebuilt`` if it was built.  With ``windows`` its binaries/win64 is
    the front end too (zig's first Windows compile takes minutes: only a build for other
    tools asks for it); without, pythonfmu's own DLL.  ``portable`` (implies ``windows``):
    each platform also carries its CPython runtime (:mod:`.runtime`), and nothing of the
    build machine (no recorded Python path) is in the FMU."""
    require_sources()
    windows = windows or portable
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{model}.fmu"
    state = _load_state(out_dir) if _state is None else _state
    inputs = fmu_inputs_hash(model, core_src, windows, portable)
    file_inputs = fmu_file_inputs(model, inputs)
    if not force and _up_to_date(state, dest, file_inputs):
        return dest
    check_imports([(str(SLAVES[model]), SLAVES[model].read_bytes()), (str(SUPPORT), SUPPORT.read_bytes())],
                  allowed=SLAVE_IMPORTS, dynamic=True)
    refuse(support_problems(SUPPORT.read_bytes(), str(SUPPORT)))
    with tempfile.TemporaryDirectory(prefix="wallmo_fmu_") as tmp:
        tmp = Path(tmp)
        stage = tmp / "stage"
        core_dir = stage / CORE_DIR
        files = core_files(model, core_src)
        for rel, data in files:
            (core_dir / rel).parent.mkdir(parents=True, exist_ok=True)
            (core_dir / rel).write_bytes(data)
        (core_dir / "BUNDLE_ID").write_text(core_bundle_id(model, core_src) + "\n")
        (core_dir / MANIFEST).write_bytes(manifest(files))
        defaults = stage / DEFAULTS_FILE
        defaults.write_bytes(defaults_json(model, load_bundled_core(core_src)))
        # the slave imports the helpers bundled beside it under their private name
        support_data = SUPPORT.read_bytes()
        private = support_module_name(support_data)
        support = stage / f"{private}.py"
        support.write_bytes(support_data)
        script = stage / SLAVES[model].name
        script.write_bytes(stage_slave_source(SLAVES[model].read_bytes().decode("utf-8"), private,
                                              str(SLAVES[model])).encode("utf-8"))
        raw = tmp / f"{model}.fmu"
        # pythonfmu's builder imports the script by module name and edits sys.path:
        # run it in a fresh interpreter so repeated builds never see a stale module.
        code = ("import sys; from pythonfmu import FmuBuilder; "
                "FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=sys.argv[3:], "
                "canGetAndSetFMUstate=True, canSerializeFMUstate=True)")
        proc = subprocess.run([sys.executable, "-c", code, str(script), str(raw), str(core_dir), str(support),
                               str(defaults)],
                              cwd=tmp, capture_output=True, text=True)
        if proc.returncode != 0 or not raw.is_file():
            raise RuntimeError(f"pythonfmu failed to build {model}:\n{proc.stdout}\n{proc.stderr}")
        entries = {k: v for k, v in read_zip(raw).items() if "__pycache__" not in k}
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"urn:wallmo:{model}:{inputs}"))
    core = load_bundled_core(core_src)
    entries["modelDescription.xml"] = postprocess_model_description(
        entries["modelDescription.xml"], guid, variables(model, core), initial_dependencies(model, core))
    # the front end checks value references against the final modelDescription.xml
    md = entries["modelDescription.xml"]
    entries = fmi_status.wrap_binaries(entries, model, fmi_status.compile_library(FMI_STATUS_SRC, md),
                                       None if portable else fmi_status.build_python_library(),
                                       _windows_front_end(md) if windows else None)
    if portable:
        for platform in ("linux64", "win64"):
            entries.update(runtime_entries(platform))
    entries.update(documentation_entries(model, READMES[model]))
    write_zip(dest, entries)
    state[dest.name] = {"inputs": file_inputs, "sha256": file_sha256(dest)}
    if rebuilt is not None:
        rebuilt.append(dest.name)
    if _state is None:
        _save_state(out_dir, state)
    return dest


def build_all(out_dir: Path | str = "build", force: bool = False, sync_sources: bool = True,
              rebuilt: list[str] | None = None, windows: bool = False,
              portable: bool = False) -> dict[str, Path]:
    """Build the three FMUs and WallMo.ssp into ``out_dir`` (if relative, in BUILD_ROOT: the
    checkout, or an installed wallmo's folder in the per-user cache); rebuild only what
    changed.  With ``sync_sources`` also refresh the generated files in a checkout's ssp/ (an
    installed wallmo's copies are the wheel's and stay as installed; the build reads none of
    them, it packs the SSP from what it generates).  Returns {model name or 'ssp': path}; the
    names of the files built are appended to ``rebuilt`` (none: everything was up to date).  ``windows``: the
    FMUs' binaries/win64 is the front end too; ``portable``: both platforms carry their
    CPython runtime (see :func:`build_fmu`).  A folder holds one kind of build: the FMUs
    of a portable build are rebuilt by a plain one into the same folder, and back.
    """
    require_sources()
    out_dir = Path(out_dir)
    if not out_dir.is_absolute():
        out_dir = BUILD_ROOT / out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    with FileLock(out_dir / LOCK_FILE):     # another process building into the same folder waits
        return _build_all(out_dir, force, sync_sources, [] if rebuilt is None else rebuilt, windows, portable)


def _build_all(out_dir: Path, force: bool, sync_sources: bool, rebuilt: list[str],
               windows: bool, portable: bool) -> dict[str, Path]:
    state = _load_state(out_dir)
    paths = {model: build_fmu(model, out_dir, force, _state=state, rebuilt=rebuilt, windows=windows,
                              portable=portable)
             for model in SLAVES}
    sources = ssp_sources()
    if sync_sources and CHECKOUT is not None:
        sync_ssp_sources()
    ssp = out_dir / SSP_NAME
    inputs = digest(build_code()
                    + [x for name in sorted(sources) for x in (name.encode(), sources[name])]
                    + [state[p.name]["sha256"].encode() for p in paths.values()])
    if force or not _up_to_date(state, ssp, inputs):
        pack_ssp(paths, ssp, sources)
        problems = check_ssp(ssp)
        if problems:
            raise RuntimeError(f"{ssp} is inconsistent:\n  " + "\n  ".join(problems))
        state[ssp.name] = {"inputs": inputs, "sha256": file_sha256(ssp)}
        rebuilt.append(ssp.name)
    _save_state(out_dir, state)
    paths["ssp"] = ssp
    return paths


