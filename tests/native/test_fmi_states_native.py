"""The FMI state-machine table (tests/fmu/fmi_states.py) run by a native C host.

tests/native/fmi_states_host.c calls every co-simulation function in every state of each FMU
from C, as native masters do, and prints each status, the messages and the state afterwards;
the expectations are the same table the fmpy run (tests/fmu/test_fmi_states.py) checks.  The
host runs in a clean environment (tests/native/host.run), so each FMU finds its Python itself.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import read_model_description

from wallmo.system import fmu_build
from tests.fmu.fmi_states import (ERROR, ERROR_STATE, FATAL_STATE, INIT, INSTANTIATED, STATES, STEP, TABLE,
                                  TERMINATED, WARNING, expected)
from tests.native import host as native
from wallmo.system.fmu_build import fmi_status

SOURCE = Path(__file__).with_name("fmi_states_host.c")
#: The host's short names of the states (plan words).
WORDS = {INSTANTIATED: "instantiated", INIT: "init", STEP: "step", TERMINATED: "terminated",
         ERROR_STATE: "error", FATAL_STATE: "fatal"}
STATE_OF = {w: s for s, w in WORDS.items()}


def compile_host(dest: Path) -> Path:
    """The host compiled with the build's C compiler (it links no Python)."""
    return fmi_status.compile_c(SOURCE, dest, flags=("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror"),
                                libs=("-ldl",), headers=native.headers())


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("native") / "fmi_states_host")


def plan(fmu: Path, folder: Path, path: Path) -> Path:
    """The plan: every state x every function of the table, for ``fmu`` unzipped in ``folder``."""
    native.unzip(fmu, folder)
    md = read_model_description(str(fmu))
    lines = [f"fmu {folder} {md.coSimulation.modelIdentifier} {md.guid}"]
    for type in ("Real", "Integer", "Boolean", "String"):
        first = next((v for v in md.modelVariables if v.type == type), None)
        if first is not None:
            lines.append(f"var {type[0]} {first.valueReference}")
        source = next((v for v in md.modelVariables if v.type == type and v.causality == "input"), None)
        if source is not None:
            lines.append(f"input {type[0]} {source.valueReference}")
    lines += [f"case {WORDS[state]} {function}" for state in STATES for function in TABLE]
    path.write_text("\n".join(lines) + "\n")
    return path


def parse(stdout: str) -> list[dict]:
    """One record per case: state, function, status, after, log (during the call), free."""
    cases, log, free = [], [], None
    for line in stdout.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "log":
            status, _, text = rest.partition(" ")
            log.append((int(status), text))
        elif kind == "result":
            state, function, status, after = rest.split(" ")
            free = []
            cases.append({"state": STATE_OF[state], "function": function, "status": int(status),
                          "after": STATE_OF[after], "log": log, "free": free})
            log = []
        elif kind == "free":
            status, _, text = rest.partition(" ")
            free.append((int(status), text))
    return cases


@pytest.mark.parametrize("model", tuple(fmu_build.SLAVES))
def test_every_function_in_every_state_natively(built, host, tmp_path, model):
    """As tests/fmu/test_fmi_states.py, from C: the standard's status, the refusal message, the
    state afterwards, and a clean free, for every function in every state."""
    p = plan(built[model], tmp_path / "fmu", tmp_path / "plan.txt")
    proc = native.run(host, p, cwd=tmp_path)
    assert proc.returncode == 0, (proc.stderr[-3000:], proc.stdout[-3000:])
    problems = table_problems(parse(proc.stdout))
    assert not problems, "\n".join(problems)


def table_problems(cases: list[dict]) -> list[str]:
    """What in the host's ``cases`` (parse) differs from the table: one line per problem."""
    if len(cases) != len(STATES) * len(TABLE):
        return [f"{len(cases)} cases, want {len(STATES) * len(TABLE)}"]
    wrong = []
    for case in cases:
        state, function = case["state"], case["function"]
        want, then, allowed = expected(function, state)
        if case["status"] != want:
            wrong.append(f"{state} {function}: status {case['status']}, want {want} {case['log']}")
        refusal = f"{function} is not allowed in state {state}"
        if not allowed and (ERROR, refusal) not in case["log"]:
            wrong.append(f"{state} {function}: no '{refusal}' in {case['log']}")
        if allowed and want != ERROR and any(s >= ERROR for s, m in case["log"]):
            wrong.append(f"{state} {function}: error messages {case['log']}")
        if case["after"] != then:
            wrong.append(f"{state} {function}: state {case['after']} afterwards, want {then}")
        limit = WARNING if state != FATAL_STATE else ERROR
        if any(s >= limit for s, m in case["free"]):
            wrong.append(f"{state} {function}: freeing logged {case['free']}")
    return wrong


#: The FMU-state functions and the wrong pointers they are given (tests/native/fmi_states_host.c):
#: "itself" only where an fmi2FMUstate* is due (fmusim 0.0.39 passes the state itself to
#: fmi2FreeFMUstate), "never" and "other" (another instance's live state) everywhere.
MISUSES = ([(f, "itself") for f in ("fmi2FreeFMUstate", "fmi2GetFMUstate", "fmi2DeSerializeFMUstate")]
           + [(f, how) for how in ("never", "other")
              for f in ("fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
                        "fmi2SerializeFMUstate", "fmi2GetFMUstate", "fmi2DeSerializeFMUstate")])


@pytest.mark.parametrize("model", tuple(fmu_build.SLAVES))
def test_foreign_fmu_state_pointers_are_refused_natively(built, host, tmp_path, model):
    """A state function given a pointer the instance did not hand out (the state itself where
    its address is due, garbage never handed out, another instance's live state) returns
    fmi2Error with a logged message instead of reading through it, and both instances go on
    working, their own states intact."""
    p = plan(built[model], tmp_path / "fmu", tmp_path / "plan.txt")
    misuse_plan(p)
    proc = native.run(host, p, cwd=tmp_path)
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:], proc.stdout[-3000:])
    problems = misuse_problems(proc.stdout)
    assert not problems, "\n".join(problems)


def misuse_plan(plan_path: Path) -> Path:
    """The table's ``plan`` made a plan of the MISUSES instead of the cases."""
    head = [line for line in plan_path.read_text().splitlines() if not line.startswith("case ")]
    plan_path.write_text("\n".join(head + [f"misuse {f} {how}" for f, how in MISUSES]) + "\n")
    return plan_path


def misuse_problems(stdout: str) -> list[str]:
    """What in the host's output of a misuse plan differs from a refusal of every MISUSES
    case with fmi2Error, one logged message and both instances working afterwards."""
    records, current = {}, None
    for line in stdout.splitlines():
        kind, _, rest = line.partition(" ")
        if kind == "log":
            pending = records.setdefault("pending", [])
            status, _, message = rest.partition(" ")
            pending.append((int(status), message))
        elif kind == "misuse":
            function, how, status, works = rest.split(" ")
            current = records[function, how] = {"status": int(status), "works": works == "1",
                                                "log": records.pop("pending", []), "after": []}
        elif kind in ("check", "free") and current is not None:
            status, _, message = rest.partition(" ")
            current["after"].append((int(status), message))
    if sorted(k for k in records if k != "pending") != sorted(MISUSES):
        return [f"cases {sorted(k for k in records if k != 'pending')}, want {sorted(MISUSES)}"]
    wrong = []
    for (function, how), case in records.items():
        if (function, how) not in MISUSES:
            continue
        if case["status"] != ERROR:
            wrong.append(f"{function} {how}: status {case['status']}, want {ERROR}")
        said = [m for s, m in case["log"] if s == ERROR and m.startswith(function + ":")]
        if len(said) != 1 or not ("is not a live FMU state of this instance" in said[0]
                                  or "itself where the address" in said[0]):
            wrong.append(f"{function} {how}: logged {case['log']}")
        if not case["works"]:
            wrong.append(f"{function} {how}: an instance or its own state broke afterwards: {case['after']}")
        if any(s >= WARNING for s, m in case["after"]):
            wrong.append(f"{function} {how}: messages afterwards {case['after']}")
    return wrong
