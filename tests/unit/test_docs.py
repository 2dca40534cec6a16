"""Docs that quote the code's values must quote the current ones; the README stays a front door
that leads to every page of docs/, and the pages' links lead somewhere."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

from wallmo.control.pathspeed import DEFAULT_TUNING
from wallmo.control.strategies import robust

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
README = ROOT / "README.md"
#: The README is the front door: what wallmo is, how to start, where to read on; the reference
#: material is in docs/.
README_MAX_LINES = 150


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


def test_the_readme_is_a_front_door_that_lists_every_docs_page():
    text = README.read_text(encoding="utf-8")
    lines = text.count("\n")
    assert lines <= README_MAX_LINES, \
        f"README.md has {lines} lines (at most {README_MAX_LINES}): move reference material to docs/"
    listed = set(re.findall(r"^- \[docs/([\w.-]+\.md)\]\(docs/\1\)", text.split("## Read on", 1)[1], re.M))
    pages = {p.name for p in DOCS.glob("*.md")}
    assert pages <= listed, f"the README's Read on does not list {', '.join(sorted(pages - listed))}"


def test_every_relative_link_of_the_readme_and_docs_leads_to_a_file():
    for page in [README, *DOCS.glob("*.md")]:
        for target in re.findall(r"\]\(([^)\s#]+)(?:#[^)]*)?\)", page.read_text(encoding="utf-8")):
            if "://" not in target:
                assert (page.parent / target).exists(), f"{page.name} links to {target}, which is missing"
