"""Where a command's words go: results on stdout, messages on stderr, and --quiet for the latter.

Results are what a command was asked for (tables, JSON, a check's report, a status record): they
go to stdout, so ``neuroctl eval ... --json | jq`` and redirections see only them.  Messages say
what happened on the way (a file written, a set point sent, a training summary): they go to
stderr, and ``--quiet`` (every command has it) silences them and the progress bars.  Errors are
always printed.
"""

from __future__ import annotations

import argparse
import sys

QUIET_HELP = "no progress bars and no messages on stderr (results and errors still print)"


def add_quiet_argument(p: argparse.ArgumentParser) -> None:
    if "--quiet" not in p._option_string_actions:
        p.add_argument("-q", "--quiet", action="store_true", help=QUIET_HELP)


def say(args: argparse.Namespace, text: str) -> None:
    """A message for the user on stderr, unless --quiet."""
    if not getattr(args, "quiet", False):
        print(text, file=sys.stderr, flush=True)


def progress(args: argparse.Namespace) -> bool:
    """Whether to draw progress bars."""
    return not getattr(args, "quiet", False)
