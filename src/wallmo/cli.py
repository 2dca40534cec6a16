"""The ``wallmo`` command: build, check, run, compare and plot WallMo scenarios.

    wallmo run [SCENARIO] [--strategy nominal|paper|robust] [--master fmpy|libcosim] [--step H] [--stop-time T]
               [--h-int H] [--profile FILE.csv] [--fmu COMPONENT=FILE ...] [--out DIR]
    wallmo compare SCENARIO [same options as run, but --strategy]
    wallmo sweep [--scenario ...] [--strategy ...] [--payload KG ...] [--step H ...] [--sample N]
    wallmo study [--out DIR]
    wallmo check FILE.ssp [--fmu COMPONENT=FILE ...] [--scenario S] [--set NAME=VALUE ...] [--strict]
    wallmo fmu add-units FILE.fmu --as COMPONENT [-o OUT.fmu | --in-place]
    wallmo accept [--fmu COMPONENT=FILE ...] [--strategy S] [--quick] [-k EXPR] [--junitxml FILE] [--out DIR]
    wallmo build [--force]
    wallmo export DIR
    wallmo scenarios

Errors are one line on stderr, never a traceback: exit status 1 for a value the run
refuses, 2 for options that cannot be parsed (unknown option, a number that is not one).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from .control.controller import STRATEGY_IDS
from .operation import scenarios
from .robot.params import H_INT_MAX, H_INT_MIN, PAYLOAD_RANGE
from .system.masters import MASTERS
from .system.masters.interrupts import INTERRUPTED, INTERRUPTED_LINE
from .system.presentation.text import table_cell

#: Summary rows shown, with their labels ("{scenario}": the scenario's name, for the rows of a
#: scenario with rail targets: install, operator).
SUMMARY_ROWS = [
    ("max_path_error_mm", "max path error [mm]"),
    ("max_angle_error_mrad", "max angle error [mrad]"),
    scenarios.LIFT_TIME,
    ("duration_s", "duration [s]"),
    ("moving_time_s", "time moving (s_dot != 0) [s]"),
    ("time_at_limit_1_s", "time at torque limit, joint 1 [s]"),
    ("time_at_limit_2_s", "time at torque limit, joint 2 [s]"),
    ("time_at_limit_3_s", "time at torque limit, joint 3 [s]"),
    ("end_stop_1_s", "time at an end stop, joint 1 [s]"),
    ("end_stop_2_s", "time at an end stop, joint 2 [s]"),
    ("end_stop_3_s", "time at an end stop, joint 3 [s]"),
    ("leader_switches", "leader switches"),
    ("max_switches_per_s", "leader switches in any 1 s"),
    ("nan_values", "NaN values"),
    ("target_miss_mm", "{scenario}: panel top from its rail target [mm]"),
    ("final_theta_mrad", "{scenario}: final panel angle [mrad]"),
    ("targets_hit", f"{{scenario}}: targets hit ({scenarios.POSITION_TOLERANCE * 1e3:g} mm, "
                    f"{scenarios.ANGLE_TOLERANCE * 1e3:g} mrad)"),
    ("seated_s", "{scenario}: at the rail targets from [s]"),
]


class CliError(Exception):
    """A user-facing error: printed as one line, exit status 1."""


#: Exit status of options that cannot be parsed (argparse's convention).
USAGE_STATUS = 2
#: pytest's exit status when it collected no test (pytest.ExitCode.NO_TESTS_COLLECTED).
NO_TESTS_STATUS = 5
#: Options that set a scenario parameter, by parameter name.
PARAMETER_OPTIONS = {"step": "--step", "stop_time": "--stop-time", "payload": "--payload",
                     "s_max": "--s-max", "h_int": "--h-int", "profile": "--profile"}
#: Files a run or compare writes, as glob patterns: those an earlier run into the same --out left
#: and this one did not write are removed (other files in the folder are the user's).
RUN_OUTPUTS = ("results.csv", "results.units.csv", "results_*.csv", "tracking.png", "joints.png",
               "compare.png")


def format_summary(summaries: dict[str, dict[str, Any]], scenario: str) -> str:
    """A table of a run of ``scenario``: one row per figure of merit, one column per strategy."""
    names = list(summaries)
    rows = [(label.format(scenario=scenario), [summaries[n].get(key) for n in names])
            for key, label in SUMMARY_ROWS if any(key in summaries[n] for n in names)]
    w0 = max(len(r[0]) for r in rows)
    widths = [max(len(n), *(len(summary_cell(r[1][k])) for r in rows)) for k, n in enumerate(names)]
    lines = [" " * w0 + "  " + "  ".join(n.rjust(w) for n, w in zip(names, widths))]
    for label, vals in rows:
        lines.append(label.ljust(w0) + "  " + "  ".join(summary_cell(v).rjust(w) for v, w in zip(vals, widths)))
    return "\n".join(lines)


def summary_cell(v: Any) -> str:
    """A figure of merit as a cell of :func:`format_summary`: "-" for one the run has not, "not
    reported" for NaN (the path error of a controller that outputs no reference)."""
    if v is None:
        return "-"
    return "not reported" if isinstance(v, float) and math.isnan(v) else table_cell(v)


def parse_value(text: str) -> Any:
    """A --set value: JSON (``[1.1, 0.8, 0.47]``, ``null``), else a Python literal (the tuples
    ``wallmo scenarios`` prints, ``None``), else the text itself; :data:`UNSET`, as ``wallmo
    scenarios`` prints a parameter without a value, is None."""
    import ast

    if text.strip() == UNSET:
        return None
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return ast.literal_eval(text.strip())
    except (ValueError, SyntaxError, MemoryError, RecursionError):
        return text


def _scenario_params(args: argparse.Namespace) -> dict[str, Any]:
    """The run's parameters from the options and every --set NAME=VALUE (a name given twice is an error)."""
    params: dict[str, Any] = {}
    for key in PARAMETER_OPTIONS:
        value = getattr(args, key, None)
        if value is not None:
            params[key] = value
    for item in args.set or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise CliError(f"--set {item!r}: expected NAME=VALUE")
        if key in params:
            by = PARAMETER_OPTIONS.get(key) if getattr(args, key, None) is not None else "--set"
            raise CliError(f"--set {item!r}: {key} is already given by {by}")
        params[key] = parse_value(value)
    return params


def _ssp_path(args: argparse.Namespace) -> Path:
    if args.ssp:
        if not Path(args.ssp).is_file():
            raise CliError(f"{args.ssp}: no such SSP file")
        return Path(args.ssp)
    from .api import default_ssp
    return default_ssp()


def _fmus(args: argparse.Namespace) -> dict[str, Path]:
    """{component: FMU path} of every --fmu COMPONENT=FILE (a component given twice is an error)."""
    from .system.masters.substitute import SubstitutionError, parse_fmu_option

    out: dict[str, Path] = {}
    for item in getattr(args, "fmu", None) or []:
        try:
            comp, path = parse_fmu_option(item)
        except SubstitutionError as e:
            raise CliError(str(e)) from None
        if comp in out:
            raise CliError(f"--fmu {item!r}: the {comp} is already given ({out[comp]})")
        out[comp] = path
    return out


def _runner(master: str):
    """The run function of a co-simulation master (CliError if it is not installed)."""
    from .api import runner
    from .system.masters.run import RunError

    try:
        return runner(master)
    except RunError as e:
        raise CliError(f"--{e}") from None


def _run_all(args: argparse.Namespace, strategies: Sequence[str]):
    """{strategy: api.Result}; a run that fails part way ends the list (its Result has ``error``)."""
    from . import api
    from .system.presentation.progress import RunProgress

    _runner(args.master)
    ssp = _ssp_path(args)
    params = _scenario_params(args)
    fmus = _fmus(args)
    results = {}
    for strategy in strategies:
        with RunProgress(strategy if len(strategies) > 1 else args.scenario) as bar:
            try:        # keyed by the controller's name: a substitute's is its own (its model name)
                r = api.run(args.scenario, strategy, args.master, ssp=ssp, fmus=fmus, progress=bar.update,
                            **params)
                results[r.strategy] = r
            except api.RunFailed as e:
                results[e.result.strategy] = e.result
                break
    return results


def _write_outputs(results, out: Path, scenario: str) -> list[Path]:
    from .analysis import PATH_ERROR_UNITS
    from .api import summary_json
    from .signals import UNITS
    from .system.presentation.plots import plot_compare, plot_joints, plot_tracking
    from .system.masters.run import units_path, write_csv

    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, result in results.items():
        csv = out / ("results.csv" if len(results) == 1 else f"results_{name}.csv")
        written += [write_csv(result.table, csv, {**UNITS, **PATH_ERROR_UNITS}), units_path(csv)]
    data = {name: r.data for name, r in results.items() if len(r.data) > 1}
    label = f"{scenario} ({', '.join(results)})"
    if data:
        written.append(Path(plot_tracking(data, str(out / "tracking.png"),
                                          f"{label}: tool path against its reference")))
        written.append(Path(plot_joints(data, str(out / "joints.png"), label)))
    if len(data) > 1:
        written.append(Path(plot_compare(data, str(out / "compare.png"), f"{scenario}: strategies side by side")))
    summary_path = out / "summary.json"
    summary_path.write_text(summary_json(results))
    written.append(summary_path)
    return written


def _report_runs(args: argparse.Namespace, results) -> int:
    """Print the header and summary of ``results``, publish their outputs into --out; a run
    that failed part way has its completed steps written, and its error on stderr (status 1)."""
    from .system.masters.run import publish_outputs

    done = {n: r for n, r in results.items() if r.ok}
    failed = [r for r in results.values() if not r.ok]
    if done:
        first = next(iter(done.values())).run
        print(f"{args.scenario}: {', '.join(done)}, step {first.step:g} s, stop time {first.stop_time:g} s, "
              f"{first.master} master")
        print(format_summary({n: r.summary for n, r in done.items()}, args.scenario))
    if all(len(r.data) for r in results.values()):
        for p in publish_outputs(Path(args.out), lambda folder: _write_outputs(results, folder, args.scenario),
                                 stale=RUN_OUTPUTS):
            print(f"wrote {p}")
    if failed:
        steps = len(failed[0].data)
        raise CliError(f"{failed[0].strategy}: {failed[0].error}"
                       + (f"; the {steps} steps done are in {Path(args.out)}" if steps else ""))
    return 0


def cmd_run(args: argparse.Namespace) -> int:
    return _report_runs(args, _run_all(args, [args.strategy]))


def cmd_compare(args: argparse.Namespace) -> int:
    from .api import refuse_compare

    refuse_compare(_fmus(args))
    return _report_runs(args, _run_all(args, list(STRATEGY_IDS)))


def cmd_sweep(args: argparse.Namespace) -> int:
    from .operation.joystick import Profile
    from .system.studies import sweep

    strategies = args.strategy or list(STRATEGY_IDS)
    steps = args.step or [scenarios.STEP]
    if args.sample is not None:
        if args.sample < 1:
            raise CliError(f"--sample {args.sample}: need at least 1 case")
        cases = sweep.sample(args.sample, args.scenario, strategies, steps, args.seed, h_int=args.h_int)
    else:
        payloads = args.payload or sweep.even_payloads(args.payloads)
        cases = sweep.grid(args.scenario, strategies, payloads, steps, h_int=args.h_int)
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: need at least 1 worker process")
    profile = None
    if args.profile:
        Profile.from_csv(args.profile)              # its file:line error before any case runs
        profile = Path(args.profile).read_text(encoding="utf-8-sig")
    cases = [sweep.with_master(c, args.master) for c in cases]
    sweep.check_cases(cases)
    _runner(args.master)                           # libcosim installed here (workers: see the rows)
    ssp = _ssp_path(args)
    out = Path(args.out)
    try:
        client = sweep.connect(args.scheduler, args.workers)
    except Exception as e:          # dask raises OSError, TimeoutError or RuntimeError here
        raise CliError(f"cannot reach the dask scheduler {args.scheduler}: {e}" if args.scheduler
                       else f"cannot start a Dask LocalCluster: {e}") from None
    where = args.scheduler or f"a LocalCluster of {len(client.scheduler_info()['workers'])} worker processes"
    print(f"sweep: {len(cases)} cases on {where}", flush=True)
    try:
        rows = sweep.run_sweep(cases, ssp, client, profile=profile)
    except KeyboardInterrupt:
        # dask's own tasks cut short (the SSP on its way to the workers, say) would each log
        # "Task exception was never retrieved" with a traceback as the client closes
        import logging

        logging.getLogger("asyncio").setLevel(logging.CRITICAL)
        raise
    finally:
        sweep.close_client(client)
    written = sweep.write_table(rows, out / "sweep.csv")
    written.append(sweep.plot_summary(rows, out / "sweep.png", "wallmo sweep"))
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows) - len(failed)} ok, {len(failed)} failed")
    for r in failed[:10]:
        print(f"  case {r['index']} ({r['scenario']}, {r['strategy']}, {r['payload']:g} kg, "
              f"{r['step']:g} s): {r['error']}")
    for p in written:
        print(f"wrote {p}")
    if failed:
        print(f"wallmo: error: {len(failed)} of {len(rows)} cases failed (see {out / 'sweep.csv'})",
              file=sys.stderr)
        return 1
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    from .system.studies.study import run_all

    for p in run_all(_ssp_path(args), Path(args.out), progress=print if args.verbose else None):
        print(f"wrote {p}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    import zipfile

    from .system.masters.run import unreadable_ssp
    from .system.ssp.format import check_ssp

    path = Path(args.ssp_file)
    if not path.is_file():
        raise CliError(f"{path}: no such file")
    try:
        problems = check_ssp(path)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as e:
        raise CliError(unreadable_ssp(path, e)) from None
    for p in problems:
        print(f"{path}: {p}")
    print(f"{path}: {len(problems)} problem(s)")
    fmus = _fmus(args)
    if fmus:
        from .api import interface_fit

        params = _scenario_params(args)
        for comp, fmu in fmus.items():
            fit = interface_fit(comp, fmu, path, args.scenario, args.strategy, args.strict, **params)
            for p in fit.problems:
                print(p)
            for w in fit.warnings:
                print(f"warning: {w}")
            warned = f", {len(fit.warnings)} warning(s)" if fit.warnings else ""
            if fit.units_not_declared:
                warned += (f" (`wallmo fmu add-units {fmu} --as {comp}` adds the SSD's units; --strict makes "
                           "a unit not declared a problem)")
            print(f"{fmu}: {len(fit.problems)} problem(s) as the {comp} in scenario {args.scenario}{warned}")
            problems += fit.problems
    return 1 if problems else 0


def cmd_fmu_add_units(args: argparse.Namespace) -> int:
    """A copy of a candidate FMU (or, with --in-place, the file itself) with the SSD's units on
    the connectors that declare none; it must pass fmpy's validation."""
    from .system.masters.fmu_units import add_units
    from .system.masters.substitute import SubstitutionError, normalise

    fmu = Path(args.fmu_file)
    out = fmu if args.in_place else Path(args.o) if args.o else fmu.with_name(f"{fmu.stem}-units.fmu")
    if not args.in_place and out.resolve() == fmu.resolve():
        raise CliError(f"-o {out}: that is the FMU itself; use --in-place to rewrite it")
    try:
        normalise({args.as_: fmu})
        added = add_units(fmu, args.as_, _ssp_path(args), out)
    except SubstitutionError as e:
        raise CliError(str(e)) from None
    except OSError as e:
        raise CliError(f"cannot write {out}: {e.strerror or e}") from None
    print(f"wrote {out}: units on {len(added)} connector(s) of the {args.as_}"
          + (f" ({', '.join(added)})" if added else " (every connector had one)") + "; fmpy validate: ok")
    return 0


def cmd_accept(args: argparse.Namespace) -> int:
    """The acceptance suite under pytest in a child process (a crashing FMU ends that one, not
    this), then summary.md with a plot per failed run; the status is pytest's (1: a case failed)."""
    import importlib.util
    import subprocess
    import tempfile

    from .acceptance.cases import quick
    from .acceptance.report import write_summary
    from .system.masters import interrupts
    from .system.masters.run import file_sha256

    if importlib.util.find_spec("pytest") is None:
        raise CliError("wallmo accept runs its cases with pytest, which is not installed (pip install pytest)")
    fmus = _fmus(args)
    for comp, path in fmus.items():
        if not path.is_file():
            raise CliError(f"--fmu {comp}={path}: no such FMU file")
    ssp = _ssp_path(args)
    out = Path(args.out)
    results = out / "cases"
    junit = Path(args.junitxml) if args.junitxml else out / "junit.xml"
    if args.junitxml:                   # refused now, not after the suite has run
        from .system.masters.run import output_folder_problem

        problem = (f"--junitxml {junit}: is a folder, not a file" if junit.is_dir()
                   else output_folder_problem(junit.parent, keep=False))
        if problem:
            raise CliError(problem.replace("the output folder", "the --junitxml folder"))
    out.mkdir(parents=True, exist_ok=True)          # pytest's --rootdir
    select = [f"({' or '.join(quick(fmus))})"] if args.quick else []
    select += [f"({args.k})"] if args.k else []
    with tempfile.TemporaryDirectory(prefix="wallmo_accept_") as tmp:
        ini = Path(tmp) / "pytest.ini"        # the suite's own settings, not those of the folder it runs in
        ini.write_text("[pytest]\n")
        # --basetemp: pytest's own numbered folders, which it prunes, are the user's, not the suite's
        cmd = [sys.executable, "-m", "pytest", "-c", str(ini), "--rootdir", str(out), "-p", "no:cacheprovider",
               "--basetemp", str(Path(tmp) / "basetemp"),
               "-p", "wallmo.acceptance.plugin", "--pyargs", "wallmo.acceptance", "-rfE",
               f"--junitxml={junit}", "--wallmo-results", str(results), "--wallmo-strategy", args.strategy,
               "--wallmo-master", args.master, "--wallmo-ssp", str(ssp)]
        cmd += [x for comp, path in fmus.items() for x in ("--wallmo-fmu", f"{comp}={path.resolve()}")]
        cmd += ["-k", " and ".join(select)] if select else []
        cmd += [a for k, a in enumerate(args.pytest_args) if k or a != "--"]
        if results.is_dir():
            for old in results.glob("*"):
                old.unlink()
        sys.stdout.flush()
        with interrupts.children_ignore_sigint():      # Ctrl-C ends the suite from here, in one line
            suite = subprocess.Popen(cmd)
        try:
            status = suite.wait()
        finally:
            if suite.poll() is None:
                suite.kill()
                suite.wait()
    if status == NO_TESTS_STATUS:
        raise CliError(f"-k {args.k!r} matches no acceptance case{' of --quick' if args.quick else ''} "
                       "(docs/acceptance.md lists them)" if args.k
                       else f"pytest collected no acceptance case (status {status})")
    if not junit.is_file():
        raise CliError(f"pytest ended with status {status} before writing {junit}")
    about = {"strategy": args.strategy, "master": args.master, "SSP": f"{ssp} (SHA-256 {file_sha256(ssp)[:16]})"}
    about.update({comp: f"{path} (SHA-256 {file_sha256(path)[:16]})" for comp, path in fmus.items()})
    for p in write_summary(junit, results, out, about):
        print(f"wrote {p}")
    print(f"wrote {junit}")
    return status


def cmd_build(args: argparse.Namespace) -> int:
    """The built files, the core modules each FMU bundles, and what was rebuilt (or that
    everything was up to date)."""
    from .system.fmu_build import bundle_summary
    from .system.fmu_build.project import ensure_built

    rebuilt: list[str] = []
    paths = ensure_built(force=args.force, rebuilt=rebuilt)
    for p in paths.values():
        print(p)
    for line in bundle_summary():
        print(line)
    print(f"rebuilt {', '.join(rebuilt)}" if rebuilt else f"up to date: nothing to rebuild in {paths['ssp'].parent}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """The portable FMUs, the SSP and the FMI Cross-Check layout in DIR; each file written."""
    from .api import export

    for p in export(args.folder):
        print(f"wrote {p}")
    return 0


#: How ``wallmo scenarios`` prints a parameter without a value (and --set reads it back).
UNSET = "-"


def cmd_scenarios(args: argparse.Namespace) -> int:
    """Each scenario's parameters with their defaults, as --set takes them; a default that
    follows from the others is shown as the value it takes (scenarios.defaults)."""
    for name in scenarios.BUILDERS:
        params = ", ".join(f"{k}={UNSET if v is None else repr(v)}" for k, v in scenarios.defaults(name).items())
        print(f"{name}: {params}")
    print(f"(h_int and install's stop_time as the other defaults make them: h_int follows the step, "
          f"at most {scenarios.H_INT:g} s; {UNSET}: not set, hold={UNSET} keeps the stick deflected "
          "to the stop time and hold's s_max is unused)")
    return 0


class ArgumentParser(argparse.ArgumentParser):
    """argparse, but an option error is one line (and exit status 2, argparse's), and an
    option no parser knows is reported by the subcommand's parser, which points to its help."""

    def error(self, message: str):
        # argparse leaves an unknown option to the top parser, whose help does not list it
        sub = self._subcommand_parser() if message.startswith("unrecognized arguments") else None
        if sub is not None:
            sub.error(message)
        self.exit(USAGE_STATUS, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")

    def parse_known_args(self, args: Sequence[str] | None = None, namespace: Any = None):
        parsed, extras = super().parse_known_args(args, namespace)
        self._parsed = parsed           # for error(): the subcommand parse_args found
        return parsed, extras

    def _subcommand_parser(self) -> argparse.ArgumentParser | None:
        """The parser of the subcommand the last parse found, if this parser has subcommands."""
        command = getattr(getattr(self, "_parsed", None), "command", None)
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(command)
        return None


def parser() -> argparse.ArgumentParser:
    ap = ArgumentParser(prog="wallmo", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)

    def master_option(p: argparse.ArgumentParser) -> None:
        p.add_argument("--master", default="fmpy", choices=list(MASTERS),
                       help="co-simulation master (default: fmpy; libcosim needs libcosimpy)")

    def profile_option(p: argparse.ArgumentParser, lasts: str) -> None:
        p.add_argument("--profile", metavar="FILE.csv",
                       help="play this joystick CSV (columns time, mode, alpha, knob) instead of the "
                       f"scenario's stick; {lasts}")

    def fmu_option(p: argparse.ArgumentParser) -> None:
        p.add_argument("--fmu", action="append", metavar="COMPONENT=FILE",
                       help="put this FMU in the place of the SSP's plant, controller or joystick "
                       "(checked against the component's interface first; repeatable)")

    def h_int_option(p: argparse.ArgumentParser) -> None:
        p.add_argument("--h-int", type=float, metavar="H",
                       help=f"the plant's internal RK4 step [s], in [{H_INT_MIN:g}, {H_INT_MAX:g}] "
                       f"(default: min(step, {scenarios.H_INT * 1e3:g} ms))")

    def scenario_options(p: argparse.ArgumentParser) -> None:
        master_option(p)
        fmu_option(p)
        p.add_argument("--step", type=float, help="communication step [s] (default: the scenario's, 1 ms)")
        p.add_argument("--stop-time", type=float,
                       help=f"stop time [s], a whole number of steps, at most {scenarios.MAX_STEPS:,} "
                       "steps (default: the scenario's)")
        h_int_option(p)
        p.add_argument("--payload", type=float, help="mass of link 3 with its glass [kg] (default 90)")
        p.add_argument("--s-max", type=float,
                       help="the primitive's maximum path speed [m/s or rad/s] (default: the scenario's, "
                       "see `wallmo scenarios`); for install use --set s_max=[MOVE,SLIDE,LIFT]")
        profile_option(p, "the run lasts to its last row unless --stop-time is given")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="any other scenario parameter, the value as JSON or as `wallmo scenarios` "
                       "prints it (see `wallmo scenarios`)")
        p.add_argument("--ssp", help="run this SSP file instead of building build/WallMo.ssp")
        p.add_argument("--out", default="out", help="output folder (default: out/)")

    run = sub.add_parser("run", help="run a scenario: summary, results.csv and plots")
    run.add_argument("scenario", nargs="?", default=scenarios.DEFAULT_SCENARIO,
                     help=f"one of {', '.join(scenarios.BUILDERS)} (default: {scenarios.DEFAULT_SCENARIO})")
    run.add_argument("--strategy", default="nominal", choices=list(STRATEGY_IDS),
                     help="the controller's strategy (default: nominal)")
    scenario_options(run)
    run.set_defaults(func=cmd_run)

    cmp_ = sub.add_parser("compare", help="run a scenario with every strategy, side by side")
    cmp_.add_argument("scenario", help=f"one of {', '.join(scenarios.BUILDERS)}")
    scenario_options(cmp_)
    cmp_.set_defaults(func=cmd_compare)

    kg = "-".join(f"{m:g}" for m in PAYLOAD_RANGE)
    swp = sub.add_parser("sweep", help="run a grid or random sample of cases on Dask: payload x "
                         "scenario x strategy x step; one table and a summary plot")
    swp.add_argument("--scenario", nargs="+", default=["lift"], choices=list(scenarios.BUILDERS),
                     help="scenarios (default: lift)")
    swp.add_argument("--strategy", nargs="+", choices=list(STRATEGY_IDS),
                     help="strategies (default: all)")
    master_option(swp)
    swp.add_argument("--payload", nargs="+", type=float, metavar="KG", help="payloads [kg] of the grid")
    swp.add_argument("--payloads", type=int, default=4, metavar="N",
                     help=f"without --payload: N payloads evenly over {kg} kg (default 4)")
    swp.add_argument("--step", nargs="+", type=float, metavar="H",
                     help="communication steps [s] (default: 1 ms)")
    h_int_option(swp)
    profile_option(swp, "each case lasts to its last row")
    swp.add_argument("--sample", type=int, metavar="N",
                     help=f"N random cases instead of the grid: payload uniform in {kg} kg")
    swp.add_argument("--seed", type=int, default=0, help="seed of --sample (default 0)")
    swp.add_argument("--workers", type=int, metavar="N",
                     help="worker processes of the LocalCluster (default: one per CPU)")
    swp.add_argument("--scheduler", metavar="ADDRESS",
                     help="run on this existing dask.distributed scheduler instead (e.g. tcp://host:8786)")
    swp.add_argument("--ssp", help="run this SSP file instead of building build/WallMo.ssp")
    swp.add_argument("--out", default="out", help="output folder (default: out/)")
    swp.set_defaults(func=cmd_sweep)

    sty = sub.add_parser("study", help="the saturation study: every case x strategy on the SSP, "
                         "the time-optimal comparison; writes docs/results.md and its figures")
    sty.add_argument("--out", default="docs", help="output folder (default: docs/)")
    sty.add_argument("--ssp", help="run this SSP file instead of building build/WallMo.ssp")
    sty.add_argument("--verbose", action="store_true", help="print each run as it finishes")
    sty.set_defaults(func=cmd_study)

    chk = sub.add_parser("check", help="check an SSP before running it, and FMUs to substitute in it")
    chk.add_argument("ssp_file")
    fmu_option(chk)
    chk.add_argument("--scenario", default=scenarios.DEFAULT_SCENARIO, choices=list(scenarios.BUILDERS),
                     help="check the candidates against the parameter values `wallmo run SCENARIO` "
                     f"sets (default: {scenarios.DEFAULT_SCENARIO})")
    chk.add_argument("--strategy", default="nominal", choices=list(STRATEGY_IDS),
                     help="our controller's strategy the run would set (default: nominal)")
    chk.add_argument("--set", action="append", metavar="NAME=VALUE",
                     help="a scenario parameter as `wallmo run --set` takes it")
    chk.add_argument("--strict", action="store_true",
                     help="a connector whose unit the candidate does not declare is a problem, not a warning")
    chk.set_defaults(func=cmd_check)

    acc = sub.add_parser("accept", help="the acceptance suite: fixed scenarios and pass/fail criteria, "
                         "with your FMUs in place of ours (pytest; JUnit XML and summary.md)")
    fmu_option(acc)
    acc.add_argument("--strategy", default="robust", choices=list(STRATEGY_IDS),
                     help="strategy of our controller (default robust; a substitute controller without "
                     "a 'strategy' parameter uses its own law)")
    master_option(acc)
    acc.add_argument("--ssp", help="run this SSP file instead of building build/WallMo.ssp")
    acc.add_argument("--out", default="accept", help="output folder: summary.md, plots/, cases/, junit.xml "
                     "(default: accept/)")
    acc.add_argument("--junitxml", metavar="FILE", help="write pytest's JUnit XML here (default: OUT/junit.xml)")
    acc.add_argument("-k", metavar="EXPR", help="only the cases matching this pytest -k expression")
    acc.add_argument("--quick", action="store_true", help="a quick subset: one case of each kind")
    acc.add_argument("pytest_args", nargs=argparse.REMAINDER,
                     help="after --: further pytest options (e.g. -- -x -v)")
    acc.set_defaults(func=cmd_accept)

    fmu = sub.add_parser("fmu", help="tools for a candidate FMU")
    fmu_sub = fmu.add_subparsers(dest="fmu_command", required=True, parser_class=ArgumentParser)
    units = fmu_sub.add_parser("add-units", help="write the FMU with the SSD's units on the connectors of "
                               "COMPONENT that declare none (pythonfmu cannot declare units)")
    units.add_argument("fmu_file", metavar="FILE.fmu")
    units.add_argument("--as", dest="as_", required=True, metavar="COMPONENT",
                       help="the component it takes the place of: plant, controller or joystick")
    where = units.add_mutually_exclusive_group()
    where.add_argument("-o", metavar="OUT.fmu", help="write here (default: FILE-units.fmu beside FILE.fmu)")
    where.add_argument("--in-place", action="store_true", help="rewrite FILE.fmu itself")
    units.add_argument("--ssp", help="take the units from this SSP instead of build/WallMo.ssp")
    units.set_defaults(func=cmd_fmu_add_units)

    bld = sub.add_parser("build", help="build the FMUs and build/WallMo.ssp if anything changed")
    bld.add_argument("--force", action="store_true")
    bld.set_defaults(func=cmd_build)

    exp = sub.add_parser("export", help="the FMUs and the SSP for other tools: portable FMUs (linux64, "
                         "win64), WallMo.ssp and the FMI Cross-Check layout",
                         description="Write into DIR the portable FMUs (linux64 and win64), WallMo.ssp "
                         "holding them, and the FMI Cross-Check layout fmus/2.0/cs/<platform>/wallmo/"
                         "<version>/<Model>/ (the FMU, <Model>_ref.csv, <Model>_in.csv, <Model>_ref.opt, "
                         "README.md), then SHA256SUMS. DIR may be new, empty or an earlier export (which "
                         "is replaced); a folder holding other files is refused. The first export "
                         "compiles the Windows front end with zig (minutes on a new machine).")
    exp.add_argument("folder", metavar="DIR", help="the export's folder")
    exp.set_defaults(func=cmd_export)

    lst = sub.add_parser("scenarios", help="list the scenarios and their parameters")
    lst.set_defaults(func=cmd_scenarios)
    return ap


class StdoutGuard:
    """sys.stdout that outlives its reader: once the pipe is closed (``wallmo run | head -1``),
    further output is discarded and the command finishes its work quietly, with its own status,
    instead of failing with "Broken pipe"."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._discard()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._discard()

    def _discard(self) -> None:
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)      # what is still buffered goes there too
        os.dup2(devnull, self._stream.fileno())
        os.close(devnull)

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def main(argv: Sequence[str] | None = None) -> int:
    from .system.fmu_build.sources import ProjectError
    from .system.masters.run import RunError

    if not isinstance(sys.stdout, StdoutGuard):
        sys.stdout = StdoutGuard(sys.stdout)
    args = parser().parse_args(argv)
    try:
        if getattr(args, "out", None):          # fail before a run, not after it
            from .system.masters.run import output_folder_problem
            problem = output_folder_problem(args.out, keep=False)    # made when there is output
            if problem:
                raise CliError(problem)
        return args.func(args)
    except (CliError, RunError, ProjectError, ValueError, OSError) as e:
        print(f"wallmo: error: {e}", file=sys.stderr)
        return 1
    except ImportError as e:           # a dependency missing from this installation
        print(f"wallmo: error: {e}; install wallmo with its dependencies (pip install -e .)",
              file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(INTERRUPTED_LINE, file=sys.stderr)
        return INTERRUPTED


if __name__ == "__main__":
    sys.exit("wallmo: run the command as `wallmo` or `python -m wallmo`")
