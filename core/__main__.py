"""``mocap-gapfill <command>`` (installed) or ``python -m core <command>`` (from the checkout root).

Errors end in one line, never a traceback.

Python warnings (numpy's RuntimeWarnings from degenerate numerics, library deprecations) are not
shown: a user sees the command's own lines only. Pass ``-W`` (or set ``PYTHONWARNINGS``) to see them.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from ._version import version
from .cli import ArgumentParser

# Each module defines add_parser(subparsers); the parser's ``run`` default does the work.
COMMANDS = ("info", "gaps", "fill", "batch", "prior", "bench", "evaluate")


def program() -> str:
    """The command's name in usage lines: ``python -m core`` in a checkout, else the installed command."""
    return "python -m core" if __package__ == "core" else "mocap-gapfill"


def main(argv: list[str] | None = None) -> int:
    with warnings.catch_warnings():
        if not sys.warnoptions:  # -W / PYTHONWARNINGS given: the developer wants to see them
            warnings.simplefilter("ignore")
        return _main(argv)


class _LazyVersion(argparse._VersionAction):
    """``--version``, with the version looked up only when asked for (not at every start)."""

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = f"%(prog)s {version()}"
        super().__call__(parser, namespace, values, option_string)


def build_parser(argv: list[str] | None = None) -> ArgumentParser:
    """The command line: the full parser of the command ``argv`` names (every command's when it names
    none, e.g. for ``--help``), and a bare entry for each other command."""
    parser = ArgumentParser(prog=program(), description="Mocap Gap Fill: fill gaps in C3D marker data.",
                            epilog=f"'{program()} COMMAND --help' lists a command's options and their defaults.")
    parser.add_argument("--version", action=_LazyVersion, help="print the version and exit")
    subparsers = parser.add_subparsers(dest="command", required=True)
    wanted = _command([] if argv is None else argv)
    for name in COMMANDS:
        if wanted in (None, name):
            importlib.import_module(f".cli.{name}", __package__).add_parser(subparsers)
        else:  # another command's parser (and what it imports) is not needed to run this one
            subparsers.add_parser(name)
    return parser


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    from .errors import C3DError, MarkerSetError

    try:
        return int(args.run(args) or 0)
    except BrokenPipeError:  # output piped into `head` and closed early: not an error
        sys.stderr.close()
        return 0
    except (C3DError, MarkerSetError, OSError, ValueError) as error:
        print("error: " + " ".join(str(error).split()), file=sys.stderr)  # one line, whatever the message
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


def _command(argv: list[str]) -> str | None:
    """The command named by ``argv`` (its first word, when it is one of ``COMMANDS``), else None."""
    first = next((word for word in argv if not word.startswith("-")), None)
    return first if first in COMMANDS and not (argv and argv[0] in ("-h", "--help")) else None


if __name__ == "__main__":
    sys.exit(main())
