"""Each FMU's DefaultExperiment: a tool run without options runs the documented case (install)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import read_model_description

from wallmo.system import fmu_build
from wallmo.operation import scenarios

MODELS = tuple(fmu_build.SLAVES)


@pytest.mark.parametrize("model", MODELS)
def test_default_experiment_is_the_install_scenario(built, model):
    ex = read_model_description(str(built[model])).defaultExperiment
    install = scenarios.get(scenarios.DEFAULT_SCENARIO)
    assert ex is not None
    assert float(ex.startTime) == 0.0 and float(ex.stepSize) == scenarios.STEP == 1e-3
    assert float(ex.stopTime) == 5.802 == round(install.n_steps * install.step, 12)


def test_fmpy_simulate_runs_the_plant_by_default(built, tmp_path):
    """`fmpy simulate WallMoPlant.fmu` with no options: to 5.802 s, the arm held at its start."""
    out = tmp_path / "plant.csv"
    fmpy = Path(sys.executable).with_name("fmpy")
    p = subprocess.run([str(fmpy), "simulate", str(built["WallMoPlant"]), "--output-file", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = out.read_text().splitlines()
    assert rows[-1].startswith("5.802,")


def test_h_int_minimum_excludes_zero(built):
    """FMI has no open bounds: h_int's declared minimum is the smallest step allowed, not 0."""
    md = read_model_description(str(built["WallMoPlant"]))
    h_int = next(v for v in md.modelVariables if v.name == "h_int")
    assert 0.0 < float(h_int.min) <= 1e-6 and float(h_int.start) >= float(h_int.min)
