"""Each FMU's documentation/index.html is its readme (fmus/<name>/readme.md) as an HTML page,
and the documentation changes nothing else in the FMU."""
from __future__ import annotations

import zipfile

import pytest
from fmpy import read_model_description

from wallmo.system import fmu_build
from wallmo.system.fmu_build import documentation

MODELS = tuple(fmu_build.SLAVES)


def entries(fmu) -> dict[str, bytes]:
    with zipfile.ZipFile(fmu) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


@pytest.mark.parametrize("model", MODELS)
def test_every_fmu_carries_its_readme_as_documentation_index_html(built, model):
    page = entries(built[model])[documentation.INDEX_HTML]
    readme = fmu_build.READMES[model].read_text(encoding="utf-8")
    assert page == documentation.index_html(model, readme)
    text = page.decode("utf-8")
    assert text.startswith("<!DOCTYPE html>") and f"<title>{model}</title>" in text and '<meta charset="utf-8">' in text
    assert f"<h1>{model}</h1>" in text and "<table>" in text
    for v in read_model_description(str(built[model])).modelVariables:        # the variable table
        assert f"<td><code>{v.name}</code></td>" in text
    assert str(fmu_build.ROOT) not in text and "<script" not in text and "<link" not in text


def test_a_readme_edit_changes_the_documentation_only(built, tmp_path, monkeypatch):
    """Neither modelDescription.xml (its GUID included) nor any other entry follows the readme;
    the edit is a build input (the FMU is rebuilt)."""
    model = "WallMoController"
    out = tmp_path / "build"
    fmu_build.build_fmu(model, out)
    before = entries(out / f"{model}.fmu")
    edited = tmp_path / "readme.md"
    edited.write_text(fmu_build.READMES[model].read_text(encoding="utf-8") + "\n## Added\n\nA new section.\n")
    monkeypatch.setitem(fmu_build.READMES, model, edited)
    rebuilt: list[str] = []
    fmu_build.build_fmu(model, out, rebuilt=rebuilt)
    after = entries(out / f"{model}.fmu")
    assert rebuilt == [f"{model}.fmu"]
    assert set(after) == set(before)
    assert [n for n in after if after[n] != before[n]] == [documentation.INDEX_HTML]
    assert b"<h2>Added</h2>" in after[documentation.INDEX_HTML]
    assert before == entries(built[model])        # the same as the session's build
