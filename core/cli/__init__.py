"""Sub-commands of ``mocap-gapfill`` / ``python -m core``, and the help layout they share."""
from __future__ import annotations

import argparse


class HelpFormatter(argparse.HelpFormatter):
    """Help that names every option's default: "(default X)" is added where the help text does not
    say it and the default is a value (an option whose absence means "none" or "off" says so itself)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (not action.option_strings or "default" in text or default is None or isinstance(default, bool)
                or default is argparse.SUPPRESS or default == [] or isinstance(action, argparse._VersionAction)):
            return text
        return f"{text} (default %(default)s)"


class ArgumentParser(argparse.ArgumentParser):
    """An argument parser with ``HelpFormatter`` and one-line errors; sub-command parsers are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        """An argument error is one line (``--help`` still gives the full usage)."""
        self.exit(2, f"error: {self.prog}: {' '.join(message.split())} (see {self.prog} --help)\n")
