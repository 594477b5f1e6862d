"""How much `plans` says: -q (warnings, errors and results only), the default (progress bars and info
lines too) or -v (debug lines too), through Python's `logging` under the `plans_py` logger.

A command's result (a table, "wrote X") is printed on stdout with click.echo whatever the level; what
it says on the way (info, warnings, debug) goes to stderr through `log`, one line each, and progress
bars are hidden by -q (`progress_hidden`). Library code logs to `logging.getLogger(__name__)`, which is
a child of `plans_py`, so it follows the same level.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable

import click

ROOT = "plans_py"
QUIET, NORMAL, VERBOSE = -1, 0, 1
_LEVELS = {QUIET: logging.WARNING, NORMAL: logging.INFO, VERBOSE: logging.DEBUG}
# The flag a child `plans` process (a stage of `plans reproduce`) is given to say as much as its parent.
FLAGS = {QUIET: ("-q",), NORMAL: (), VERBOSE: ("-v",)}

_state = {"verbosity": NORMAL}
log = logging.getLogger(ROOT)


class _LineHandler(logging.Handler):
    """One line per record on the current sys.stderr (looked up at each record, so a test's or click's
    captured stream gets it), written through tqdm so that a progress bar on screen is not broken."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            line = self.format(record).replace("\n", " ")
            from tqdm import tqdm

            tqdm.write(line, file=sys.stderr)
        except Exception:  # a logging call never raises into the command
            self.handleError(record)


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        message = record.getMessage()
        if record.levelno >= logging.ERROR:
            return f"Error: {message}"
        if record.levelno >= logging.WARNING:
            return f"warning: {message}"
        if record.levelno < logging.INFO:
            return f"debug: {message} ({record.name})"
        return message


def set_verbosity(verbosity: int) -> None:
    """Set the level of the `plans_py` logger and whether progress bars show (QUIET, NORMAL, VERBOSE)."""
    _state["verbosity"] = verbosity
    log.setLevel(_LEVELS[verbosity])


# Installed on import, not by the CLI only: a warning of code called without the CLI (a test, a script)
# still reaches stderr as its one line, whatever handlers the root logger has.
if not any(isinstance(handler, _LineHandler) for handler in log.handlers):
    _handler = _LineHandler()
    _handler.setFormatter(_Formatter())
    log.addHandler(_handler)
    log.propagate = False  # one line per record, not a second one from a root handler
set_verbosity(NORMAL)


def verbosity() -> int:
    return _state["verbosity"]


def progress_hidden() -> bool:
    """Whether progress bars are hidden (-q): pass as tqdm's `disable`."""
    return _state["verbosity"] == QUIET


def child_flags() -> tuple[str, ...]:
    """`plans` options that give a child `plans` process this process's verbosity."""
    return FLAGS[_state["verbosity"]]


def say(line: str) -> None:
    """A `log=` callback for library code that prints plain lines: "warning: ..." is a warning (always
    shown), anything else an info line (hidden by -q)."""
    if line.startswith("warning: "):
        log.warning(line.removeprefix("warning: "))
    else:
        log.info(line)


def _chosen(verbose: bool, quiet: bool) -> int | None:
    if verbose and quiet:
        raise click.UsageError("-v/--verbose and -q/--quiet exclude each other")
    return VERBOSE if verbose else QUIET if quiet else None


def _option_callback(name: str) -> Callable[[click.Context, click.Parameter, bool], None]:
    def callback(ctx: click.Context, param: click.Parameter, value: bool) -> None:
        # ctx.meta is shared by the group's and the command's contexts: one entry per context.
        chosen = ctx.meta.setdefault(("plans_py.runtime.logs", id(ctx)), {})
        chosen[name] = value
        if "verbose" in chosen and "quiet" in chosen:
            level = _chosen(chosen["verbose"], chosen["quiet"])
            # A command's own -v/-q overrides the group's; a command without either keeps the group's.
            if level is not None or ctx.parent is None:
                set_verbosity(NORMAL if level is None else level)

    return callback


def verbosity_options() -> list[click.Option]:
    """-v/--verbose and -q/--quiet, as options of one command (or of the group)."""
    return [
        click.Option(["-v", "--verbose"], is_flag=True, expose_value=False, is_eager=True,
                     callback=_option_callback("verbose"), help="Also print debug lines."),
        click.Option(["-q", "--quiet"], is_flag=True, expose_value=False, is_eager=True,
                     callback=_option_callback("quiet"),
                     help="Print only results, warnings and errors: no progress bars or info lines."),
    ]


def add_verbosity_options(command: click.Command) -> None:
    """Give `command` (and, for a group, every command under it) -v and -q, once."""
    names = {name for param in command.params for name in getattr(param, "opts", ())}
    if "--verbose" not in names:
        command.params.extend(verbosity_options())
    if isinstance(command, click.Group):
        for sub in command.commands.values():
            add_verbosity_options(sub)
