"""Every command's --help prints and exits 0 (argparse help strings are %-formatted: a stray % crashes),
fits an 80-column terminal and names the default of every option that takes a value."""
import argparse
import os
import subprocess
import sys

import pytest

from conftest import ROOT
from core.__main__ import build_parser
from core.cli import HelpFormatter

COMMANDS = [[], ["info"], ["gaps"], ["fill"], ["batch"], ["prior"], ["prior", "build"], ["prior", "info"],
            ["evaluate"], ["bench"], ["bench", "io"], ["bench", "fill"], ["bench", "corrupt"], ["bench", "batch"],
            ["bench", "realmask"]]


@pytest.mark.parametrize("command", COMMANDS, ids=lambda c: " ".join(c) or "top")
def test_help_prints_and_fits_80_columns(command):
    env = dict(os.environ, COLUMNS="80")
    done = subprocess.run([sys.executable, "-m", "core", *command, "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert "usage: python -m core" in done.stdout
    assert "Traceback" not in done.stderr
    wide = [line for line in done.stdout.splitlines() if len(line) > 80]
    assert not wide, wide


def parsers(parser: argparse.ArgumentParser, path=()):
    """(command path, parser) of the command line and every sub-command, depth first."""
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, (*path, name))


def test_every_command_is_listed_and_formatted_alike():
    found = {path for path, _ in parsers(build_parser([]))}
    assert {tuple(c) for c in COMMANDS} <= found
    assert all(isinstance(p.formatter_class, type) and issubclass(p.formatter_class, HelpFormatter)
               for _, p in parsers(build_parser([])))


def test_every_option_with_a_value_names_its_default():
    missing = []
    for path, parser in parsers(build_parser([])):
        formatter = parser._get_formatter()
        for action in parser._actions:
            takes_value = action.option_strings and action.nargs != 0 and not isinstance(
                action, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction))
            if not takes_value:
                continue
            text = formatter._get_help_string(action) or ""
            if "default" not in text and "required" not in text:
                missing.append(f"{' '.join(path)} {action.option_strings[-1]}: {text!r}")
    assert not missing, missing


def test_the_formatter_adds_a_value_default_and_leaves_none_to_the_text():
    parser = argparse.ArgumentParser(formatter_class=HelpFormatter, prog="x")
    parser.add_argument("--runs", type=int, default=5, help="runs per timing")
    parser.add_argument("--limit", type=float, default=None, help="a limit (default: none)")
    parser.add_argument("--flag", action="store_true", help="a switch")
    text = parser.format_help()
    assert "runs per timing (default 5)" in text and "(default: none)" in text
    assert "a switch (default" not in text and "(default None)" not in text
