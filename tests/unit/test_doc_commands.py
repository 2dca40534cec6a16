"""Every `wallmo ...` command the README and docs/*.md show still parses with the real parser
(``wallmo.cli.parser()``, parsed and not run), docs/cli.md's synopsis names every option, and
``--help`` of every subcommand works.

Where a command is shown decides how strictly it is read:

* a command line (a shell code block, or inline code with arguments) must parse as it stands;
  upper-case placeholders (``DIR``, ``H``, ``X.fmu``, ``<scenario>``) stand for any value;
* a synopsis line (one with ``[OPTION ...]``) and inline code that only names a command or its
  options (```wallmo compare```, ```wallmo run --strategy```) must name a subcommand and options
  it has.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from wallmo.cli import parser

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SYNOPSIS_PAGE = ROOT / "docs" / "cli.md"

#: A fenced code block: its language and its body.
FENCE = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.S | re.M)
#: Languages whose blocks are shell command lines (with prompts, comments and output lines).
SHELL = {"", "sh", "shell", "bash", "console", "text"}
#: A value that stands for any: FILE, DIR, H, KG, COMPONENT=FILE, X.fmu, FILE.csv, <scenario>.
PLACEHOLDER = re.compile(r"^(<[\w-]+>|[A-Z][A-Z0-9_]*(=[A-Z][A-Z0-9_]*)?(\.[a-z]+)?)$")
#: How the program is called: wallmo, .venv/bin/wallmo, python -m wallmo.
PROGRAM = re.compile(r"^(\S*/)?wallmo$")
SEPARATORS = {"|", "||", "&&", ";", "&"}


def shell_lines(block: str) -> list[str]:
    """The logical lines of a shell block: continuations joined (after a backslash, and a
    synopsis line that goes on indented with `[`), a `$ ` prompt removed."""
    lines = []
    for line in block.replace("\\\n", " ").split("\n"):
        if lines and re.match(r"\s+\[", line):
            lines[-1] = re.sub(r"\s#.*", "", lines[-1]) + " " + line
        else:
            lines.append(re.sub(r"^\s*\$\s", "", line))
    return lines


def commands_in(line: str) -> list[list[str]]:
    """The arguments after `wallmo` of each wallmo command in one shell line (pipes, `&&`, `;`
    separate commands; `#` starts a comment)."""
    if not re.search(r"(^|[\s/;&|])wallmo\s", line):
        return []               # output lines such as "wallmo: error: ..." or "build/WallMo.ssp: ..."
    words = line.split(" #")[0].split()
    if any(w.startswith("[") for w in words):    # a synopsis: `|` there separates alternatives
        start = next(i for i, w in enumerate(words) if PROGRAM.match(w))
        return [words[start + 1:]]
    lexer = shlex.shlex(line, posix=True, punctuation_chars="|&;")
    lexer.whitespace_split = True
    tokens, found, segment = list(lexer), [], []
    for token in [*tokens, ";"]:
        if token not in SEPARATORS:
            segment.append(token)
            continue
        while segment and re.fullmatch(r"[A-Za-z_]\w*=.*", segment[0]):   # VAR=value wallmo ...
            segment.pop(0)
        if segment[:2] in (["python", "-m"], ["python3", "-m"]):
            segment = segment[2:]
        if segment and PROGRAM.match(segment[0]):
            found.append(segment[1:])
        segment = []
    return found


def shown_commands() -> list[tuple[str, str, list[str]]]:
    """(where, how, arguments) of every wallmo command the pages show; how is "command",
    "synopsis" or "names"."""
    shown = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for fence in FENCE.finditer(text):
            if fence.group(1) not in SHELL:
                continue
            for line in shell_lines(fence.group(2)):
                for args in commands_in(line):
                    how = "synopsis" if any(a.startswith("[") for a in args) else "command"
                    shown.append((f"{page.name}: {line.strip()}", how, args))
        prose = FENCE.sub("", text)
        for span in re.findall(r"`([^`]+)`", prose):
            span = " ".join(span.split())
            for args in commands_in(span):
                names = (args and PLACEHOLDER.match(args[0])) or all(a.startswith("-") for a in named_command(args)[2])
                how = "names" if names else "command"
                shown.append((f"{page.name}: `{span}`", how, args))
    return shown


def subcommands(ap: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def every_subcommand(ap: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """(path, parser) of every subcommand, nested ones (`fmu add-units`) included."""
    for name, sub in subcommands(ap).items():
        yield (*path, name), sub
        yield from every_subcommand(sub, (*path, name))


def named_command(args: list[str]) -> tuple[tuple[str, ...], argparse.ArgumentParser, list[str]]:
    """The subcommand path at the start of args, its parser and the arguments after it."""
    ap, path = parser(), ()
    while args and args[0] in subcommands(ap):
        ap, path, args = subcommands(ap)[args[0]], (*path, args[0]), args[1:]
    return path, ap, args


class AnyValue(list):
    """Choices that also admit a placeholder."""

    def __contains__(self, value) -> bool:
        return (isinstance(value, str) and bool(PLACEHOLDER.match(value))) or super().__contains__(value)


def accepting_placeholders(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The parser with every typed or restricted argument also taking a placeholder as its value."""
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                accepting_placeholders(sub)
            continue
        if action.type is not None:
            convert = action.type
            action.type = lambda text, convert=convert: text if PLACEHOLDER.match(text) else convert(text)
            action.type.__name__ = getattr(convert, "__name__", "value")   # argparse's error names it
        if action.choices is not None:
            action.choices = AnyValue(action.choices)
    return ap


def parse_error(args: list[str]) -> str | None:
    """None if the real parser takes args, else its one-line error."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            accepting_placeholders(parser()).parse_args(args)
        except SystemExit as e:         # --help exits with 0
            return (err.getvalue().strip() or f"exit status {e.code}") if e.code else None
    return None


def option_names(text: str) -> set[str]:
    return set(re.findall(r"(?<![\w-])(--?[A-Za-z][\w-]*)", text))


def naming_error(args: list[str]) -> str | None:
    """None if args start with a subcommand and every option they name is one of its options
    (of every subcommand, after a placeholder such as `wallmo COMMAND --help`)."""
    if args and PLACEHOLDER.match(args[0]):
        unknown = {o for _, sub in every_subcommand(parser()) for o in option_names(" ".join(args[1:]))
                   if o not in sub._option_string_actions}
        return f"not every command has {', '.join(sorted(unknown))}" if unknown else None
    path, ap, rest = named_command(args)
    if not path or subcommands(ap):
        return f"no such command: wallmo {' '.join(args[:2])}"
    unknown = option_names(" ".join(rest)) - set(ap._option_string_actions)
    return f"wallmo {' '.join(path)} has no option {', '.join(sorted(unknown))}" if unknown else None


SHOWN = shown_commands()


def test_the_pages_show_commands_of_each_kind():
    """The extraction finds what is there: the README's two uses' commands, docs/cli.md's
    synopsis, and prose that names commands."""
    hows = {how for _, how, _ in SHOWN}
    assert hows == {"command", "synopsis", "names"}
    shown = {" ".join(args) for _, _, args in SHOWN}
    assert {"run", "accept --fmu controller=MyController.fmu --junitxml report.xml --out accept",
            "export DIR", "fmu add-units X.fmu --as controller", "compare"} <= shown
    assert len(SHOWN) > 50


@pytest.mark.parametrize("where,how,args", SHOWN, ids=[w for w, _, _ in SHOWN])
def test_every_command_shown_parses(where, how, args):
    problem = parse_error(args) if how == "command" else naming_error(args)
    assert problem is None, f"{where}: {problem}"


@pytest.mark.parametrize("args", [["run", "lift", "--made-up", "1"], ["run", "--step", "abc"],
                                  ["check"], ["fmu", "add-units", "X.fmu"], ["run", "--strategy", "fast"]])
def test_a_command_the_parser_refuses_is_reported(args):
    """The check can fail: an unknown option, a bad value, a missing argument."""
    assert parse_error(args) is not None


def test_naming_an_option_a_command_has_not_is_reported():
    assert naming_error(["run", "--made-up"]) == "wallmo run has no option --made-up"
    assert naming_error(["frobnicate"]) is not None and naming_error(["fmu"]) is not None


def test_the_synopsis_names_every_option_of_every_command():
    """docs/cli.md's synopsis is complete: each subcommand has a line and names all its options."""
    block = next(f.group(2) for f in FENCE.finditer(SYNOPSIS_PAGE.read_text(encoding="utf-8"))
                 if re.search(r"^wallmo \w+ \[", f.group(2), re.M))
    synopsis = {}
    for line in shell_lines(block):
        for args in commands_in(line):
            path, _, rest = named_command(args)
            synopsis.setdefault(path, set()).update(option_names(" ".join(rest)))
    for path, sub in every_subcommand(parser()):
        if subcommands(sub):
            continue                    # `wallmo fmu` only groups its tools
        assert path in synopsis, f"docs/cli.md's synopsis has no line for wallmo {' '.join(path)}"
        options = {o for o in sub._option_string_actions if o not in ("-h", "--help")}
        assert options <= synopsis[path], \
            f"docs/cli.md's synopsis of wallmo {' '.join(path)} lacks {', '.join(sorted(options - synopsis[path]))}"


@pytest.mark.parametrize("path", [p for p, _ in every_subcommand(parser())], ids=" ".join)
def test_help_of_every_subcommand(path):
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit) as e:
        parser().parse_args([*path, "--help"])
    assert e.value.code == 0
    assert out.getvalue().startswith(f"usage: wallmo {' '.join(path)}")
