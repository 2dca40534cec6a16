"""Each FMU alone reproduces its reference result in fmus/<name>/, whose readme is up to date.

After an intended change of an FMU's behaviour or interface, rewrite them with
`python build_fmus.py --reference` and review the diff.
"""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv

from wallmo.system import fmu_build
from wallmo.system.export import reference
from wallmo.system.masters.run import units_path

MODELS = tuple(fmu_build.SLAVES)
REGENERATE = "if the change is intended, run `python build_fmus.py --reference` and review the diff"


def _close(a: np.ndarray, b: np.ndarray) -> list[str]:
    """Columns of two results that differ (floats beyond 1e-9 relative, others at all)."""
    bad = []
    for n in a.dtype.names:
        x, y = a[n], b[n]
        if a.dtype[n].kind == "f":
            if not np.allclose(x, y, rtol=1e-9, atol=1e-12):
                bad.append(n)
        elif not np.array_equal(x.astype(np.int64), y.astype(np.int64)):
            bad.append(n)
    return bad


@pytest.mark.parametrize("model", MODELS)
def test_fmu_alone_reproduces_its_reference_result(built, model):
    ref = read_csv(str(reference.reference_path(fmu_build.ROOT, model)))
    got = reference.simulate(model, built[model])
    assert got.dtype.names == ref.dtype.names, REGENERATE
    assert np.array_equal(got["time"], ref["time"]), REGENERATE
    assert not _close(got, ref), f"{model}: {_close(got, ref)} differ; {REGENERATE}"
    outputs = {v.name for v in read_model_description(str(built[model])).modelVariables if v.causality == "output"}
    assert set(ref.dtype.names) == {"time"} | outputs
    assert ref["time"][0] == 0.0 and ref["time"][-1] == pytest.approx(reference.CASES[model].stop_time, abs=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_reference_input_is_the_documented_one(built, model):
    path = reference.input_path(fmu_build.ROOT, model)
    want = reference.input_array(model, built[model])
    if want is None:
        assert not path.exists()
        return
    got = read_csv(str(path))
    assert got.dtype.names == want.dtype.names and not _close(got, want), REGENERATE


@pytest.mark.parametrize("model", MODELS)
def test_reference_csvs_carry_the_fmus_units(built, model):
    md = read_model_description(str(built[model]))
    want = {"time": "s", **{v.name: (v.unit if v.type == "Real" else "1") for v in md.modelVariables}}
    for csv in (reference.reference_path(fmu_build.ROOT, model), reference.input_path(fmu_build.ROOT, model)):
        if not csv.exists():
            continue
        rows = units_path(csv).read_text().splitlines()
        assert rows[0] == "column,unit"
        units = dict(r.split(",", 1) for r in rows[1:])
        assert list(units) == list(read_csv(str(csv)).dtype.names)
        assert units == {k: want[k] for k in units}


@pytest.mark.parametrize("model", MODELS)
def test_readme_lists_every_variable_as_the_fmu_declares_it(built, model):
    path = reference.readme_path(fmu_build.ROOT, model)
    text = path.read_text()
    assert reference.readme_with_table(text, reference.variable_table(built[model])) == text, REGENERATE
    for v in read_model_description(str(built[model])).modelVariables:
        assert f"| `{v.name}` |" in text
    for section in ("## Equations", "## Variables", "## Assumptions", "## Reference result"):
        assert section in text
    assert f"{model}_ref.csv" in text


def test_readme_table_markers_are_required():
    with pytest.raises(ValueError, match="markers"):
        reference.readme_with_table("# no markers\n", "| table |")
