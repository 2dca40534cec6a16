"""build_fmus: valid, self-contained, deterministic and incremental FMUs."""
from __future__ import annotations

import shutil
import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import build_fmus

MODELS = tuple(build_fmus.SLAVES)


@pytest.mark.parametrize("model", MODELS)
def test_fmu_validates(built, model):
    assert validate_fmu(str(built[model])) == []


@pytest.mark.parametrize("model", MODELS)
def test_core_is_bundled_without_host_only_modules(built, model):
    names = zipfile.ZipFile(built[model]).namelist()
    bundled = {n[len("resources/_wallmo_core/"):] for n in names if n.startswith("resources/_wallmo_core/")}
    expected = {rel for rel, _ in build_fmus.core_files()}
    assert expected <= bundled and bundled - expected == {"BUNDLE_ID"}
    assert "cli.py" not in bundled and not any(n.startswith(("cosim/", "system/")) for n in bundled)
    # never a folder named like the host package: resources/ goes on the host's sys.path
    assert not any(n.startswith("resources/wallmo/") for n in names)
    assert not any("__pycache__" in n for n in names)


@pytest.mark.parametrize("model", MODELS)
def test_units_ranges_and_descriptions_come_from_the_slave_table(built, model, core):
    table = {v.name: v for v in build_fmus.variables(model, core)}
    md = read_model_description(str(built[model]))
    assert {v.name for v in md.modelVariables} == set(table)
    for v in md.modelVariables:
        t = table[v.name]
        assert v.description == t.description and v.causality == t.causality and v.type == t.type
        assert v.unit == (t.unit if v.type == "Real" else None)
        if t.min is not None:
            assert float(v.min) == t.min
        if v.type in ("Integer", "Boolean"):
            assert v.variability == ("fixed" if v.causality == "parameter" else "discrete")
        if v.causality == "output":
            assert v.initial == "exact" and v.start is not None


def test_guid_is_stable_and_no_generation_date(built):
    for model in MODELS:
        md = read_model_description(str(built[model]))
        inputs = build_fmus.fmu_inputs_hash(model)
        assert md.guid == str(build_fmus.uuid.uuid5(build_fmus.uuid.NAMESPACE_URL, f"urn:wallmo:{model}:{inputs}"))
        assert md.generationDateAndTime is None


def test_build_is_deterministic(built, tmp_path):
    again = build_fmus.build_all(tmp_path, force=True, sync_sources=False)
    for key, path in built.items():
        assert again[key].read_bytes() == path.read_bytes(), key
    with zipfile.ZipFile(built["ssp"]) as zf:
        assert {i.date_time for i in zf.infolist()} == {build_fmus.ZIP_DATE}


def test_build_is_idempotent(built):
    before = {k: (p.stat().st_mtime_ns, p.read_bytes()) for k, p in built.items()}
    again = build_fmus.build_all(built["ssp"].parent, sync_sources=False)
    assert {k: (p.stat().st_mtime_ns, p.read_bytes()) for k, p in again.items()} == before


def test_only_changed_inputs_rebuild(tmp_path):
    core = tmp_path / "core"
    shutil.copytree(build_fmus.CORE_SRC, core, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "out"
    first = build_fmus.build_fmu("WallMoJoystick", out, core_src=core)
    stamp = first.stat().st_mtime_ns
    assert build_fmus.build_fmu("WallMoJoystick", out, core_src=core).stat().st_mtime_ns == stamp
    guid = read_model_description(str(first)).guid
    with open(core / "params.py", "a") as f:
        f.write("\n# changed\n")
    second = build_fmus.build_fmu("WallMoJoystick", out, core_src=core)
    assert read_model_description(str(second)).guid != guid


def test_core_with_host_only_import_is_refused(tmp_path):
    core = tmp_path / "core"
    shutil.copytree(build_fmus.CORE_SRC, core, ignore=shutil.ignore_patterns("__pycache__"))
    (core / "extra.py").write_text("import fmpy\n")
    with pytest.raises(ValueError, match="fmpy"):
        build_fmus.core_files(core)
    (core / "extra.py").unlink()
    (core / "cli.py").write_text("import fmpy\n")          # skipped, so fine
    (core / "cosim").mkdir()
    (core / "cosim" / "__init__.py").write_text("from fmpy import simulate_fmu\n")
    assert not any(rel.startswith(("cli", "cosim")) for rel, _ in build_fmus.core_files(core))


@pytest.mark.parametrize("model", MODELS)
def test_shared_helpers_are_bundled_beside_the_slave(built, model):
    with zipfile.ZipFile(built[model]) as zf:
        assert zf.read("resources/wallmo_fmu_support.py") == build_fmus.SUPPORT.read_bytes()
        assert f"resources/{build_fmus.SLAVES[model].name}" in zf.namelist()


def test_shared_helpers_are_an_fmu_input(tmp_path, monkeypatch):
    before = {model: build_fmus.fmu_inputs_hash(model) for model in MODELS}
    changed = tmp_path / build_fmus.SUPPORT.name
    changed.write_bytes(build_fmus.SUPPORT.read_bytes() + b"\n# changed\n")
    monkeypatch.setattr(build_fmus, "SUPPORT", changed)
    assert all(build_fmus.fmu_inputs_hash(model) != before[model] for model in MODELS)
