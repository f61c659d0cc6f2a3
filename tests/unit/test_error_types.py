"""Error types and exit codes: one mapping, no magic codes at raise sites, flags worded only by the option types."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from teachrepeat import errors
from teachrepeat.errors import (DeviceError, ExitCode, FitError, InputFileError, LinkError, OptionError, OutputRefused,
                                ProfileError, StoppedError, TeachRepeatError, ValueRefused, WriteFailed, exit_code_of)

PACKAGE = Path(__file__).resolve().parents[2] / "teachrepeat"
FLAG = re.compile(r"(?<![\w-])--[a-z]")

#: Where a flag may be worded: the composition root and the option types.
FLAG_WORDERS = {"cli.py", "runtime/options.py", "calibrate/options.py"}

#: Messages below the option types that name a flag as the remedy ("... --accept-undrivable writes it
#: anyway"), not as the subject of a check: (file, the literal's flag-naming part).
REMEDIES = {
    ("calibrate/compass.py", "--mode 2d"),
    ("pathio.py", "--accept-undrivable"),
    ("pathio.py", "--accept-base-shift"),
    ("runtime/basecheck.py", "--accept-base-shift"),
    ("report/__init__.py", "--force"),
    ("learnio.py", "--forget"),
    ("learnio.py", "--force"),
}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path.relative_to(PACKAGE).as_posix(), ast.parse(path.read_text(encoding="utf-8"))


def _raises(tree):
    return [n for n in ast.walk(tree) if isinstance(n, ast.Raise) and n.exc is not None]


def _strings(node):
    return [n.value for n in ast.walk(node) if isinstance(n, ast.Constant) and isinstance(n.value, str)]


def test_no_raise_below_the_option_types_words_a_flag():
    found = []
    for name, tree in _modules():
        if name in FLAG_WORDERS:
            continue
        for r in _raises(tree):
            for text in _strings(r.exc):
                for m in FLAG.finditer(text):
                    flag = re.match(r"--[a-z][a-z0-9-]*(?: 2d)?", text[m.start():]).group(0)
                    if (name, flag) not in REMEDIES:
                        found.append(f"{name}:{r.lineno}: {text!r}")
    assert found == []


def _is_code(node) -> bool:
    if isinstance(node, ast.Constant) and isinstance(node.value, int) and not isinstance(node.value, bool):
        return True
    if isinstance(node, ast.Name) and node.id.startswith("EXIT_"):
        return True
    return isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "ExitCode"


def test_no_raise_site_passes_an_exit_code_or_raises_the_base_type():
    error_names = {n for n in dir(errors) if isinstance(getattr(errors, n), type)
                   and issubclass(getattr(errors, n), TeachRepeatError)} | {"FitRefused", "Quit", "NothingRecorded"}
    found = []
    for name, tree in _modules():
        for r in _raises(tree):
            call = r.exc
            if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id in error_names):
                continue
            if call.func.id == "TeachRepeatError":
                found.append(f"{name}:{r.lineno}: the base type raised")
            if any(_is_code(a) for a in call.args) or any(k.arg == "exit_code" for k in call.keywords):
                found.append(f"{name}:{r.lineno}: an exit code passed")
    assert found == []


@pytest.mark.parametrize("kind, code", [
    (TeachRepeatError, ExitCode.INPUT), (OptionError, ExitCode.INPUT), (InputFileError, ExitCode.INPUT),
    (ProfileError, ExitCode.INPUT), (OutputRefused, ExitCode.INPUT), (WriteFailed, ExitCode.INPUT),
    (ValueRefused, ExitCode.INPUT), (DeviceError, ExitCode.DEVICE), (LinkError, ExitCode.DEVICE),
    (StoppedError, ExitCode.STOPPED), (FitError, ExitCode.FIT),
])
def test_each_error_type_has_one_exit_code(kind, code):
    assert exit_code_of(kind) is code


def test_the_packages_own_error_types_follow_the_mapping():
    from teachrepeat.calibrate import FitRefused
    from teachrepeat.calibrate.flows import Quit
    from teachrepeat.runtime.recorder import NothingRecorded

    assert (exit_code_of(FitRefused), exit_code_of(Quit), exit_code_of(NothingRecorded)) == (
        ExitCode.FIT, ExitCode.STOPPED, ExitCode.STOPPED)
    assert StoppedError("x").exit_code is ExitCode.STOPPED and ProfileError(["p"]).exit_code is ExitCode.INPUT
    with pytest.raises(KeyError):
        exit_code_of(ValueError)


def test_the_cli_maps_every_ending_in_one_place():
    import typer

    from teachrepeat.cli import _click, ending_code, ending_lines

    click = _click()
    assert ending_code(LinkError("no boot")) == ExitCode.DEVICE
    assert ending_code(StoppedError("refused")) == ExitCode.STOPPED
    assert ending_code(OptionError("--k must be")) == ExitCode.INPUT
    assert ending_code(click.UsageError("no such option")) == ExitCode.INPUT
    assert ending_code(click.NoArgsIsHelpError.__new__(click.NoArgsIsHelpError)) == ExitCode.OK
    assert ending_code(typer.Abort()) == ExitCode.STOPPED
    assert ending_code(KeyboardInterrupt()) == ExitCode.STOPPED
    assert ending_code(typer.Exit(3)) == 3
    assert ending_lines(InputFileError("a\nb"), str) == ["a", "b"]
    assert ending_lines(click.UsageError("no such option"), str) == ["no such option  (see --help)"]
    assert ending_lines(typer.Abort(), str) == ["aborted"]
    with pytest.raises(TypeError):
        ending_code(ValueError("a bug: a traceback"))
