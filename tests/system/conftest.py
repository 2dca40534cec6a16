"""Fixtures of the system tests: candidate FMUs a user might bring (tests/candidates.py)."""
from __future__ import annotations

from pathlib import Path

import pytest

from tests import candidates as c


@pytest.fixture(scope="session")
def candidates(built, tmp_path_factory) -> dict[str, Path]:
    """{name: FMU path}: a renamed copy of our controller, copies with a missing input, a wrong
    unit and a missing parameter, a controller and a failing joystick of their own, and that
    joystick without our 'scenario' parameter (it plays its own stick)."""
    out = tmp_path_factory.mktemp("candidates")
    ctrl = built["WallMoController"]
    found = {
        "renamed": c.renamed_copy(ctrl, out / "MyController.fmu", "MyController"),
        "missing_input": c.edited_copy(ctrl, out / "NoQ2.fmu",
                                       lambda r: c.variable(r, "q2").set("name", "q2_measured")),
        "wrong_unit": c.edited_copy(ctrl, out / "RadQ2.fmu", lambda r: c.variable(r, "q2")[0].set("unit", "rad")),
        "missing_parameter": c.edited_copy(built["WallMoPlant"], out / "NoPayload.fmu",
                                           lambda r: c.variable(r, "payload").set("name", "mass")),
        "plain": c.build_slave(c.PLAIN_CONTROLLER, "PlainController", ctrl, out / "PlainController.fmu"),
        "failing": c.build_slave(c.FAILING_JOYSTICK, "FailingJoystick", built["WallMoJoystick"],
                                 out / "FailingJoystick.fmu", front_end=True),
    }
    found["own_stick"] = c.edited_copy(found["failing"], out / "OwnStick.fmu",
                                       lambda r: c.variable(r, "scenario").set("name", "session"))
    return found


@pytest.fixture(scope="module")
def bad_fmus(built, tmp_path_factory) -> Path:
    """A folder of files that are not FMUs: not_a_zip.fmu, truncated.fmu (half of our controller)
    and no_md.fmu (a zip without modelDescription.xml)."""
    import zipfile

    d = tmp_path_factory.mktemp("bad_fmus")
    (d / "not_a_zip.fmu").write_bytes(b"not an FMU at all\n")
    data = built["WallMoController"].read_bytes()
    (d / "truncated.fmu").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(d / "no_md.fmu", "w") as z:
        z.writestr("resources/readme.txt", "no model description here")
    return d
