"""``wallmo accept``'s markdown summary: the cases' outcomes from pytest's JUnit XML, the reasons
and results the suite recorded, and a tracking plot for each failed run."""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass
class Outcome:
    """One case as pytest reported it: ``outcome`` passed, failed, error or skipped."""

    case: str
    outcome: str
    message: str = ""


def read_junit(path: str | Path) -> list[Outcome]:
    """The outcome of every test case in a JUnit XML report (case id: the parameter id)."""
    from lxml import etree

    out = []
    for tc in etree.parse(str(path)).getroot().iter("testcase"):
        name = tc.get("name", "")
        m = re.search(r"\[(.*)\]$", name)
        case = m.group(1) if m else name.removeprefix("test_")
        outcome, message = "passed", ""
        for kind in ("failure", "error", "skipped"):
            child = tc.find(kind)
            if child is not None:
                outcome = "failed" if kind == "failure" else kind
                message = (child.get("message") or "").splitlines()[0] if child.get("message") else ""
                break
        out.append(Outcome(case, outcome, message))
    return out


def _recorded(results: Path, case: str) -> dict[str, Any]:
    path = results / f"{case}.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def write_summary(junit: Path, results: Path, out: Path, about: dict[str, Any]) -> list[Path]:
    """Write ``out/summary.md`` (and ``out/plots/<case>.png`` per failed run); return the paths."""
    from ..system.presentation.plots import plot_tracking
    from ..system.masters.run import read_csv

    outcomes = read_junit(junit)
    written = []
    failed = [o for o in outcomes if o.outcome in ("failed", "error")]
    lines = ["# wallmo acceptance", ""]
    lines += [f"- {k}: {v}" for k, v in about.items()]
    lines += [f"- cases: {len(outcomes)}, passed {sum(o.outcome == 'passed' for o in outcomes)}, "
              f"failed {len(failed)}", f"- JUnit report: {junit}", "", "| case | result | reason |", "|---|---|---|"]
    for o in outcomes:
        reason = "; ".join(_recorded(results, o.case).get("failures", [])) or o.message
        lines.append(f"| {o.case} | {o.outcome} | {_cell(reason) if o.outcome != 'passed' else ''} |")
    plots = [o for o in failed if _recorded(results, o.case).get("csv")]
    if plots:
        lines += ["", "## Failed runs", ""]
        (out / "plots").mkdir(parents=True, exist_ok=True)
        for o in plots:
            data = read_csv(results / _recorded(results, o.case)["csv"])
            if len(data) < 2:
                continue
            png = out / "plots" / f"{o.case}.png"
            plot_tracking({about.get("strategy", "run"): data}, str(png), f"{o.case}: tool path against its reference")
            written.append(png)
            lines += [f"### {o.case}", "", _cell(o.message), "", f"![{o.case}](plots/{png.name})", ""]
    summary = out / "summary.md"
    summary.write_text("\n".join(lines) + "\n")
    return [summary, *written]
