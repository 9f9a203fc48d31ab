"""Command-line interface: ``dipcontrol [--debug] <command> ...``.

Each command lives in its own module exposing ``add_parser(subparsers)`` and ``run(args)``;
:func:`main` parses, stores the argument list it was given on ``args.argv`` (the command that
``run`` and ``tune`` record in their files, see :func:`~dipcontrol.cli.common.command_line`)
and turns every exception into an exit code and at most one line on stderr.

What the command modules do: ``run``, ``compare``, ``tune``, ``analyze`` and ``swingup`` parse
their flags, call one function of :mod:`dipcontrol.workflows` (which simulates and writes the
results folder) and print a summary; ``tune`` also draws the search's progress on stderr.
``linearize`` calls the model (:meth:`~dipcontrol.model.plant.DoublePendulumCart.linearize`,
or :mod:`dipcontrol.model.symbolic` for the symbolic form) and ``report`` calls
:func:`dipcontrol.viz.report.build_report` directly: neither has a workflow.
``hardware`` holds two commands: ``emulate`` serves the device emulator
(:mod:`dipcontrol.hardware.server`) and ``hil`` runs the hardware loop
(:func:`dipcontrol.workflows.hil.run_hil`).
:mod:`dipcontrol.cli.common` turns the shared option groups into ``Params``, controllers and
rig effects.

The exit codes and the one-line errors are those of :func:`main`.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence

from dipcontrol import __version__
from dipcontrol.errors import DipcontrolError

COMMANDS = ("linearize", "run", "compare", "tune", "analyze", "swingup", "benchmark", "report", "hardware")
"""Command modules, in the order ``--help`` lists them."""

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
"""Exit codes (see :func:`main`)."""

REPORT_HINT = (
    "rerun with --debug for the traceback and report it to the dipcontrol maintainers "
    "with the command and 'dipcontrol --version'"
)
"""Where the one-line internal-error message sends the user."""


class UsageError(DipcontrolError):
    """A bad command line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse prints usage + message; we want one line
        raise UsageError(f"{message} (see '{self.prog} --help')")


def build_parser() -> argparse.ArgumentParser:
    """The ``dipcontrol`` argument parser, with one subparser per command of ``COMMANDS``."""
    parser = _Parser(
        prog="dipcontrol",
        description="Model, simulate and balance a double inverted pendulum on a cart.",
        epilog="exit codes: 0 success, 1 internal error (a bug; rerun with --debug), "
        "2 bad input, 130 interrupted (143: hil got SIGTERM)",
    )
    parser.add_argument("--version", action="version", version=f"dipcontrol {__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an error (for bug reports)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"dipcontrol.cli.{name}").add_parser(sub)
    return parser


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``dipcontrol`` with ``argv`` and return its exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit code:

        - 0, success. A simulation that falls or a tuning whose winner misses the constraints is
          still a success: the status is part of the output (``status: fell``), not an error.
        - 1, internal error: an exception dipcontrol did not expect, i.e. a bug. One line
          ``error: internal error: <Type>: <message>; ...`` asks to rerun with ``--debug`` (which
          prints the traceback) and to report it.
        - 2, bad input: a bad flag, value or file, an output folder that is not empty, an input
          that would need more memory or time than the machine has, or a file that cannot be
          written. One line ``error: <what to fix>``; nothing is written.
        - 130, interrupted (Ctrl-C); nothing half-written is left behind. ``hil`` also ends
          with 143 on SIGTERM (128 + the signal), and writes its folder when the signal came
          after arming.

    Notes
    -----
    No traceback reaches the user unless ``--debug`` is given (``dipcontrol --debug run ...``).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv  # until parsed: an error while building the parser
    try:
        args = build_parser().parse_args(argv)
        debug = args.debug
        args.argv = argv
        return int(args.handler(args) or EXIT_OK)
    except KeyboardInterrupt as exc:  # a signal (SIGINT, or SIGTERM where a command turns it into one)
        print(f"error: {_one_line(exc) or 'interrupted'}", file=sys.stderr)
        return int(getattr(exc, "exit_code", EXIT_INTERRUPTED))
    except (DipcontrolError, OSError) as exc:
        if debug and not isinstance(exc, UsageError):  # argparse's own frames help nobody
            traceback.print_exc()
        print(f"error: {_one_line(exc) or type(exc).__name__}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as exc:  # the last resort: a bug, said in one line unless --debug
        if debug:
            traceback.print_exc()
        message = _one_line(exc)
        kind = type(exc).__name__ + (f": {message}" if message else "")
        print(f"error: internal error: {kind}; {REPORT_HINT}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
