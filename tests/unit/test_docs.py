"""Docs that quote the code's values: they must quote the current ones."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from wallmo.pathspeed import DEFAULT_TUNING
from wallmo.strategies import robust

DOCS = Path(__file__).resolve().parents[2] / "docs"


def test_mechanisms_quote_the_current_robust_tuning():
    """docs/mechanisms.md writes the tuning it describes as `name` = value: a RobustTuning field,
    or an upper-case constant of the robust strategy's module."""
    text = (DOCS / "mechanisms.md").read_text(encoding="utf-8")
    values = {f.name: getattr(DEFAULT_TUNING, f.name) for f in dataclasses.fields(DEFAULT_TUNING)}
    values.update({k: v for k, v in vars(robust).items() if k.isupper() and isinstance(v, float)})
    quoted = [(name, float(value)) for name, value in re.findall(r"`(\w+)` = ([0-9.]+)", text)]
    assert {name for name, _ in quoted} >= {"rho", "k_normal", "growth", "seed", "kappa", "eta",
                                            "DEMAND_RISE"}
    for name, value in quoted:
        assert name in values, f"docs/mechanisms.md quotes `{name}`, which RobustTuning and robust have not"
        assert value == values[name], \
            f"docs/mechanisms.md quotes `{name}` = {value:g}; the code has {values[name]:g}"
