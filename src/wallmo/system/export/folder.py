"""``wallmo export DIR``: the portable FMUs and the SSP for other tools, in the FMI Cross-Check layout.

    DIR/WallMoPlant.fmu, WallMoController.fmu, WallMoJoystick.fmu    the portable FMUs
    DIR/WallMo.ssp                                                   the SSP that holds them
    DIR/fmus/2.0/cs/<platform>/wallmo/<version>/<Model>/             for linux64 and win64:
        <Model>.fmu, <Model>_ref.csv, <Model>_in.csv (if it has inputs), <Model>_ref.opt, README.md
    DIR/SHA256SUMS                                                   every file's SHA-256, written last

The layout is the one the FMI Cross-Check rules give for an exporting tool (fmpy's
``fmpy.cross_check.validate_vendor_repo`` checks it; the export refuses to publish a layout it
finds a problem in).  The reference results and inputs are the fmus/<name>/ ones, a checkout's
or a wheel's copies (:mod:`wallmo.system.export.reference`), the ``_ref.opt`` is made from the
reference itself.  The FMUs come from a portable build (``build_all(..., portable=True)``) into
<checkout>/build/portable (an installed wallmo: its folder in the per-user cache), incremental
like the default build, which ``wallmo run`` uses and never pays for this one.
"""
from __future__ import annotations

import contextlib
import glob
import hashlib
import os
import shutil
from pathlib import Path
from typing import Mapping, Sequence

#: The platforms of the layout (each gets the same portable FMU, which carries both).
PLATFORMS = ("linux64", "win64")
#: The exporting tool's name in the layout.
TOOL = "wallmo"
FMI_VERSION = "2.0"
FMI_TYPE = "cs"
#: The checksum list (``sha256sum -c SHA256SUMS``), written last: a folder holding it holds a
#: complete export, and a new export into that folder replaces exactly the files it lists.
MANIFEST = "SHA256SUMS"
#: The portable build's folder, under the checkout's build/ (apart from the default build).
PORTABLE_BUILD = Path("build") / "portable"


class ExportError(ValueError):
    """An export that cannot be made; the message is for the user, one line."""


def model_folder(platform: str, version: str, model: str) -> Path:
    """A model's folder in the layout, relative to the export's folder."""
    return Path("fmus", FMI_VERSION, FMI_TYPE, platform, TOOL, version, model)


def listed_files(out: Path) -> list[str] | None:
    """The files (relative paths) an earlier export into ``out`` wrote, None if it has no
    :data:`MANIFEST`."""
    try:
        text = (out / MANIFEST).read_text(encoding="utf-8")
    except (FileNotFoundError, NotADirectoryError):
        return None
    return [line.split("  ", 1)[1] for line in text.splitlines() if "  " in line]


def folder_problem(out: Path) -> str | None:
    """Why the export cannot go into folder ``out``, or None.  It may be new, empty or an
    earlier export (every file in it listed in its :data:`MANIFEST`); anything else is
    someone's other files, which an export neither mixes with nor removes."""
    from ..masters.run import output_folder_problem

    if out.exists() and not out.is_dir():
        return f"{out}: exists and is not a folder"
    if out.is_dir():
        present = sorted(str(p.relative_to(out)) for p in out.rglob("*") if not p.is_dir())
        listed = set(listed_files(out) or ()) | {MANIFEST}
        other = [p for p in present if p not in listed]
        if other and (out / MANIFEST).is_file():
            return (f"{out}: holds {len(other)} file(s) an earlier export did not write (e.g. {other[0]}); "
                    "give a new or empty folder, or one wallmo export wrote")
        if other:
            return (f"{out}: is not empty and holds no earlier export (e.g. {other[0]}); "
                    "give a new or empty folder, or one wallmo export wrote")
    return output_folder_problem(out, keep=False)


def readme(model: str, platform: str, version: str, fmu: Path, has_input: bool, opt: Mapping[str, float]) -> str:
    """README.md of a model's folder in the layout: what the FMU is, its files and how the
    reference was made; nothing of the build machine."""
    import zipfile

    from fmpy import read_model_description

    from .reference import CASES

    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as zf:
        binaries = sorted({n.split("/")[1] for n in zf.namelist() if n.startswith("binaries/") and n.count("/") > 1})
    step, stop = opt["StepSize"], opt["StopTime"]
    files = [f"* `{model}.fmu`: the FMU; its readme is `documentation/index.html` inside it (what it "
             "models, every variable, the equations and what the target machine needs)."]
    if has_input:
        files.append(f"* `{model}_in.csv`: the input of the reference run (continuous signals linear "
                     "between rows, as the rules say).")
    files += [f"* `{model}_ref.csv`: the reference result: every output at every communication point.",
              f"* `{model}_ref.opt`: its start and stop time, communication step and output interval."]
    run = (f"fmpy simulate {model}.fmu --stop-time {stop:g} --output-interval {step:g}"
           + (f" --input-file {model}_in.csv" if has_input else "") + " --output-file out.csv")
    return "\n".join([
        f"# {model}", "",
        f"{md.description}.", "",
        f"An FMI {md.fmiVersion} co-simulation FMU exported by {TOOL} {version}, in the folder of the "
        f"{platform} platform (the same file is in the folder of each platform it was exported for; "
        f"it holds the binaries of {', '.join(binaries)}). What the target machine needs is in "
        "its readme.", "",
        "## Files", "", *files, "",
        "## Reference result", "",
        f"{model} alone with {CASES[model].description}, no parameter set, from 0 to {stop:g} s "
        f"at a {step * 1e3:g} ms communication step: the step fmpy takes from the FMU's "
        "DefaultExperiment for this stop time, and the StepSize of the `_ref.opt`. The FMUs step "
        "with fixed steps and use no tolerance (RelTol is there because the rules require it). "
        "fmpy reproduces the reference with", "",
        "```", run, "```", "",
        "and `python -m fmpy.cross_check.validate_vendor_repo` in the export's folder checks the layout.",
        ""])


def write_layout(out: Path, fmus: Mapping[str, Path], version: str,
                 platforms: Sequence[str] = PLATFORMS) -> list[Path]:
    """Write the export into the (empty) folder ``out`` from the built ``fmus`` ({model name or
    'ssp': path}): the FMUs, the SSP and the cross-check layout of ``platforms``; returns the
    paths written, :data:`MANIFEST` last.  ExportError if fmpy finds a problem in the layout."""
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
    from fmpy.util import read_csv, read_ref_opt_file

    from . import reference
    from ..fmu_build import ROOT, SLAVES

    written = []
    for path in fmus.values():
        written.append(Path(shutil.copyfile(path, out / path.name)))
    problems = []
    for platform in platforms:
        for model in SLAVES:
            folder = out / model_folder(platform, version, model)
            folder.mkdir(parents=True)
            ref_csv = reference.reference_path(ROOT, model)
            in_csv = reference.input_path(ROOT, model)
            opt = folder / f"{model}_ref.opt"
            opt.write_text(reference.ref_opt(read_csv(str(ref_csv)), str(ref_csv)))
            files = [Path(shutil.copyfile(fmus[model], folder / f"{model}.fmu")),
                     Path(shutil.copyfile(ref_csv, folder / ref_csv.name)), opt]
            if in_csv.is_file():
                files.append(Path(shutil.copyfile(in_csv, folder / in_csv.name)))
            text = readme(model, platform, version, fmus[model], in_csv.is_file(), read_ref_opt_file(str(opt)))
            (folder / "README.md").write_text(text, encoding="utf-8")
            written += [*files, folder / "README.md"]
            problems += validate_test_fmu(str(folder))
    if problems:
        raise ExportError(f"fmpy's cross-check finds {len(problems)} problem(s) in the layout: "
                          + problems[0].replace(str(out) + os.sep, ""))
    written.append(write_manifest(out, written))
    return written


def write_manifest(out: Path, files: Sequence[Path]) -> Path:
    """:data:`MANIFEST` in ``out``: ``<sha256>  <path relative to out>`` per file, sorted."""
    lines = sorted(f"{hashlib.sha256(p.read_bytes()).hexdigest()}  {p.relative_to(out).as_posix()}\n"
                   for p in files)
    path = out / MANIFEST
    path.write_text("".join(lines), encoding="utf-8")
    return path


def build_portable() -> dict[str, Path]:
    """The portable FMUs and SSP, built into <checkout>/build/portable (an installed wallmo:
    build/portable of its folder in the per-user cache) if anything changed (ExportError if
    there is no compiler for the Windows front end)."""
    from ..fmu_build import fmi_status
    from ..fmu_build import BUILD_ROOT, build_all

    if fmi_status.windows_compiler() is None:
        raise ExportError(f"cannot export the win64 FMUs: {fmi_status.no_windows_compiler_line()}")
    return build_all(BUILD_ROOT / PORTABLE_BUILD, portable=True)


def export(out: str | os.PathLike, version: str, platforms: Sequence[str] = PLATFORMS,
           fmus: Mapping[str, Path] | None = None) -> list[Path]:
    """Export into folder ``out`` (see the module's docstring); return the paths written.
    ``fmus`` ({model name or 'ssp': path}) defaults to the portable build; ``platforms`` to
    linux64 and win64.  The folder is checked first (:func:`folder_problem`); the files are
    written into a staging folder inside it and renamed into place, the manifest last, and
    an earlier export's files this one does not write are removed.  ExportError (one line)
    if the export cannot be made."""
    from ..masters.run import publish_outputs

    out = Path(out)
    unknown = [p for p in platforms if p not in PLATFORMS]
    if unknown or not platforms:
        raise ExportError(f"platform {unknown[0] if unknown else '(none)'!r}: one of {', '.join(PLATFORMS)}")
    problem = folder_problem(out)
    if problem:
        raise ExportError(problem)
    fmus = build_portable() if fmus is None else fmus
    earlier = listed_files(out) or []
    written = publish_outputs(out, lambda stage: write_layout(stage, fmus, version, platforms),
                              stale=[glob.escape(p) for p in earlier], marker=MANIFEST)
    remove_empty_folders(out / "fmus")
    return written


def remove_empty_folders(top: Path) -> None:
    """Remove the folders under ``top`` (and ``top``) left empty by an earlier export's removed
    files: fmpy's layout check would take an empty model folder for an FMU's."""
    if not top.is_dir():
        return
    for folder in sorted((p for p in top.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
        with contextlib.suppress(OSError):
            folder.rmdir()
    with contextlib.suppress(OSError):
        top.rmdir()
