"""Command line of avservo: ``python -m avservo <command> ...``.

Commands:

- ``paper``: run the paper's Section V scenario (``avservo.paper_scenario()``), write its
  arrays (``paper.npz``) and figures, print a summary.
- ``run NAME``: run any scenario of ``avservo.scenarios()`` ("paper", or a Section IV chain
  preset with several feature points), or ``run --urdf FILE --tip LINK --point FRAME`` (or
  ``--mjcf``) the user's own arm through :func:`avservo.scenario_for`; write its arrays and
  figures, print a summary.
- ``compare NAME`` (or ``compare --urdf ...``): run the paper's controller and the baselines on
  the same plant, sensors and actuators (a comparison preset, any scenario, or the user's arm,
  in the sampled-data loop), print the table and, with ``--out``, write it (CSV, Markdown) and
  the overlay figures.

Names are accepted with ``-`` or ``_`` between words (``paper-realistic`` is
``paper_realistic``); an unknown one gets the nearest names ("did you mean").

On a terminal a progress bar follows every phase that takes more than a second (the runs,
from the simulated time the core reports, and the writing, by files; :mod:`avservo.cli.progress`);
the summary's wall time covers both.

Exit codes (:data:`EXIT_CODES`): 0 success; 1 the run diverged (the rows before are written to
OUT/NAME_partial.npz) or a file could not be written; 2 a bad command line or configuration
value; 130 interrupted by Ctrl-C (the rows computed so far are written as for a divergence).

The parser is built from one ``_add_<command>`` function per subcommand, each registering its
sub-parser and a handler ``handler(args) -> int``; adding a command means adding one such
function to ``_COMMANDS``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from .common import _EXIT_INTERRUPTED, _EXIT_USAGE, EXIT_CODES, PROG, _exit_codes_epilog
from .compare import _add_compare
from .output import _err
from .paper import _add_paper
from .run import _add_run

__all__ = ["build_parser", "main", "EXIT_CODES"]

# ----------------------------------------------------------------------------------- parser

#: One function per subcommand; each adds its sub-parser and sets ``handler``.
_COMMANDS: tuple[Callable[[Any], None], ...] = (_add_paper, _add_compare, _add_run)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("avservo")
    except Exception:  # noqa: BLE001 - not installed as a distribution (e.g. a source tree)
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m avservo``, one sub-parser per command."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description=(
            "Adaptive visual tracking control of a robot with uncertain depth, kinematics "
            "and dynamics (Cheah, Liu, Slotine): run scenarios, write arrays and figures."
        ),
        epilog=f"Run '{PROG} COMMAND --help' for the options of a command. " + _exit_codes_epilog(),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(title="commands", dest="command", metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse exits 2)
        return exc.code if isinstance(exc.code, int) else _EXIT_USAGE
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return _EXIT_USAGE
    try:
        return int(handler(args))
    except KeyboardInterrupt:  # before or between the steps that keep their partial results
        _err("interrupted")
        return _EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
