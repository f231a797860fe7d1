"""``lfsynth`` command line: render, scenes, dataset, estimate, evaluate, capture, groundtruth,
info, validate, import, export, preview, demo.

Exit codes: 0 ok, 1 a check failed (validate), 2 bad usage or bad input (one line on stderr,
no traceback), 3 an internal error, 130 interrupted (Ctrl-C, SIGINT), 143 terminated (SIGTERM;
129 for SIGHUP): the last line then says what was left (a light field's ``OUT.partial`` that
the same command resumes, or nothing).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import warnings

from lfsynth.cli import analysis, capture, dataset, files, groundtruth, render
from lfsynth.cli.common import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK
from lfsynth.core import __version__, limits, quiet, signals
from lfsynth.core.errors import InputError
from lfsynth.core.outputs import NO_ROOM

#: The sub-commands' parsers, in the order ``lfsynth --help`` lists them.
COMMAND_PARSERS = (
    render.add_render_parser,
    dataset.add_dataset_parser,
    render.add_scenes_parser,
    analysis.add_estimate_parser,
    analysis.add_evaluate_parser,
    capture.add_parser,
    groundtruth.add_parser,
    files.add_info_parser,
    files.add_validate_parser,
    files.add_import_parser,
    files.add_export_parser,
    files.add_preview_parser,
    render.add_demo_parser,
)


def build_parser() -> argparse.ArgumentParser:
    """The ``lfsynth`` parser: the global options, then every command (:data:`COMMAND_PARSERS`)."""
    parser = _Parser(
        prog="lfsynth",
        description="Light-field datasets with exact ground truth.",
        epilog="Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input (one line naming the "
        "file), 3 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"lfsynth {__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an internal error (anywhere on the command line)",
    )
    parser.add_argument(
        "--verbose",
        action="store_true",
        help="let libraries (libpng, Open3D, Dr.Jit) print their warnings",
    )
    parser.add_argument(
        "--max-pixels",
        metavar="N",
        help="largest image, raw or view in pixels (default 2**28; env LFSYNTH_MAX_PIXELS)",
    )
    parser.add_argument(
        "--max-views",
        metavar="N",
        help="most views of a light field (default 4096; env LFSYNTH_MAX_VIEWS)",
    )
    parser.add_argument(
        "--max-total-pixels",
        metavar="N",
        help="most pixels of all the images of one input together (default 2**30; env "
        "LFSYNTH_MAX_TOTAL_PIXELS)",
    )
    parser.add_argument(
        "--read-timeout",
        metavar="S",
        help="seconds an HDF5 file's structure may take to read (default 60)",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in COMMAND_PARSERS:
        add(sub)
    return parser


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"lfsynth: warning: {message}", file=sys.stderr)


def _stopped(args, signum: int, before) -> int:
    """The last line and exit code (128 + the signal's number) of a command stopped by a signal
    (``before``: :func:`_output_state` when it started)."""
    if signum == signal.SIGINT:
        print(f"lfsynth: interrupted{_left_behind(args, before)}", file=sys.stderr)
    else:
        print(
            f"lfsynth: terminated by {signal.Signals(signum).name}{_left_behind(args, before)}",
            file=sys.stderr,
        )
    return 128 + signum


def _output_state(args) -> tuple | None:
    """``(exists, mtime_ns)`` of the command's output, None when it has none."""
    output = getattr(args, "output", None)
    if not (isinstance(output, str) and output):
        return None
    try:
        return True, os.lstat(output).st_mtime_ns
    except OSError:
        return False, 0


def _left_behind(args, before) -> str:
    """What a stopped command leaves, for its last line: the partial light field that the same
    command resumes, an output folder it was filling (a dataset, resumed the same way), or
    nothing."""
    if before is None:
        return ""
    output = args.output
    if os.path.isfile(output + ".partial"):
        return f"; {output}.partial holds what was written and the same command resumes it"
    if _output_state(args) != before:
        return f"; {output} holds what was written so far and the same command resumes it"
    return "; nothing was written"


def _run_with_warnings(args, verbose: bool) -> int:
    """Run the command; its warnings are shown (one line each) only when it succeeds, after
    it, so that a failure is one line. Floating-point warnings of numerical libraries are shown
    only with ``--verbose``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        code = args.run(args)
    seen = set()
    for w in caught:
        text = str(w.message)
        if text in seen or (issubclass(w.category, RuntimeWarning) and not verbose):
            continue
        seen.add(text)
        _one_line_warning(text, w.category, w.filename, w.lineno)
    return code


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (the usage itself is ``--help``)."""

    def error(self, message: str):
        print(f"lfsynth: error: {self.prog}: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


#: Options of the top-level command, accepted anywhere on the command line.
GLOBAL_FLAGS = ("--debug", "--verbose")
GLOBAL_VALUES = ("--max-pixels", "--max-views", "--read-timeout", "--max-total-pixels")
_NEGATIVE = re.compile(r"^-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """Every option string of ``parser`` and its sub-commands that takes a value."""
    found = set()
    for action in parser._actions:  # noqa: SLF001 - argparse keeps no public list
        if isinstance(action, argparse._SubParsersAction):  # noqa: SLF001
            for sub in action.choices.values():
                found |= _value_options(sub)
        elif action.option_strings and action.nargs != 0:
            found.update(action.option_strings)
    return found


def _prepare_argv(argv: list[str], parser: argparse.ArgumentParser) -> tuple[list[str], dict]:
    """Take the global options out of ``argv`` wherever they stand, and glue a value that
    starts with a minus (``--grid -3x3``, ``--range -4:4``) to its option so that the option's
    own check reports it, not argparse's "expected one argument"."""
    options: dict = {}
    rest: list[str] = []
    takes_value = _value_options(parser)
    i = 0
    while i < len(argv):
        token = argv[i]
        name, eq, value = token.partition("=")
        if token in GLOBAL_FLAGS:
            options[token[2:].replace("-", "_")] = True
        elif name in GLOBAL_VALUES:
            if not eq:
                if i + 1 >= len(argv):
                    parser.error(f"argument {name}: expected one argument")
                value = argv[i + 1]
                i += 1
            options[name[2:].replace("-", "_")] = value
        elif token in takes_value and i + 1 < len(argv) and _NEGATIVE.match(argv[i + 1]):
            rest.append(f"{token}={argv[i + 1]}")
            i += 1
        else:
            rest.append(token)
        i += 1
    return rest, options


def _configure(options: dict) -> None:
    """Apply the global options: limits (:mod:`lfsynth.core.limits`) and native chatter."""
    quiet.VERBOSE = bool(options.get("verbose"))
    values = {}
    for key, kind, minimum in (
        ("max_pixels", int, 1),
        ("max_views", int, 1),
        ("read_timeout", float, 1e-9),
        ("max_total_pixels", int, 1),
    ):
        if key in options:
            option = "--" + key.replace("_", "-")
            try:
                value = kind(options[key])
                if not value >= minimum or not math.isfinite(value):
                    raise ValueError
            except (TypeError, ValueError):
                raise InputError(
                    option,
                    f"{options[key]!r}: expected a positive "
                    f"{'integer' if kind is int else 'number'}",
                ) from None
            values[key] = value
    limits.configure(
        values.get("max_pixels"),
        values.get("max_views"),
        values.get("read_timeout"),
        values.get("max_total_pixels"),
    )


def _internal_error(exc: BaseException) -> int:
    where = ""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is not None:
        where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}"
    text = str(exc).splitlines()[0][:200] if str(exc) else ""
    print(
        f"lfsynth: internal error: {type(exc).__name__}{': ' + text if text else ''}{where} (run "
        "again with --debug for the traceback)",
        file=sys.stderr,
    )
    return EXIT_INTERNAL


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``lfsynth`` command; returns the exit code.

    Every failure ends in one line on stderr: ``lfsynth: error: <path>: <problem>`` (exit 2)
    for bad input or bad usage, ``lfsynth: internal error: ...`` (exit 3) for a bug, with the
    traceback under ``--debug``; ``lfsynth: interrupted; ...`` (130) or ``lfsynth: terminated by
    SIGTERM; ...`` (143) when stopped, naming what was left.
    """
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        argv, options = _prepare_argv(argv, parser)
    except SystemExit as exc:
        return int(exc.code or 0)
    debug = bool(options.get("debug"))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors (one line, see _Parser)
        return int(exc.code or 0)
    warnings.showwarning = _one_line_warning
    before = _output_state(args)
    try:
        with signals.unwind():
            _configure(options)
            return _run_with_warnings(args, bool(options.get("verbose")))
    except KeyboardInterrupt:
        return _stopped(args, signal.SIGINT, before)
    except signals.Terminated as exc:
        return _stopped(args, exc.signum, before)
    except BaseException as exc:  # noqa: BLE001 - a signal's exception wrapped by a library
        if signals.stopped_by is not None:
            return _stopped(args, signals.stopped_by, before)
        return _failed(exc, debug, getattr(args, "output", None))
    finally:
        _configure({})  # the process-wide bounds and chatter setting are this command's only


def _failed(exc: BaseException, debug: bool, output: str | None = None) -> int:
    """The one line and exit code of a command that raised ``exc``; with ``debug`` an internal
    error is raised again (its traceback shown). Exceptions that are not errors (SystemExit)
    pass on. A write that found no room and named no file is the command's ``output``'s."""
    if isinstance(exc, InputError):
        print(f"lfsynth: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(exc, BrokenPipeError):  # e.g. `lfsynth info x.h5 | head -1`: the reader went away
        _silence_stdout()
        return EXIT_OK
    if not isinstance(exc, Exception) or debug:
        raise exc
    if isinstance(exc, OSError) and (exc.filename or (exc.errno in NO_ROOM and output)):
        print(f"lfsynth: error: {exc.filename or output}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if isinstance(exc, MemoryError):
        print(
            "lfsynth: error: out of memory: the input needs more memory than this machine has "
            "(see --max-pixels, --max-views)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    return _internal_error(exc)


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail again."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
