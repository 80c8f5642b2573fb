"""The ``vfsensor`` command. Each subcommand lives in a module of this package that
defines ``register(subparsers)``; errors print one line and exit non-zero."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn

from vfsensor.errors import VfsensorError, VfsensorWarning

COMMANDS = ["simulate", "calibrate", "residual", "estimate", "validate", "localize", "demo", "bench", "robots", "plot",
            "config"]


class _Parser(argparse.ArgumentParser):
    """argparse's parser, whose usage errors are one line too (exit status 2, as argparse's)."""

    def error(self, message: str) -> NoReturn:
        if message.endswith("expected one argument"):  # a value such as -1:0,0,0 reads as an option
            message += " (a value that starts with '-' goes as --option=VALUE)"
        print(f"{self.prog}: error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser with every subcommand, or with the command ``only`` alone."""
    parser = _Parser(prog="vfsensor", description=(
        "A virtual force sensor: contact detection, location and force from a robot's "
        "joint signals and an optional depth camera."),
        epilog="Every command also takes --config FILE.toml: options from a file (vfsensor config --print-defaults).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS if only is None else [only]:
        importlib.import_module(f"vfsensor.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status (0 success, 1 bad input, 2 usage)."""
    from vfsensor.cli.config import commands, config_arguments, split_config

    tokens = list(sys.argv[1:] if argv is None else argv)
    command = None
    try:
        config, tokens = split_config(tokens)
        # A command given first, without a configuration file, needs its own parser alone (the
        # others cost start-up time); the top-level help, usage errors and --config need them all.
        first = tokens[0] if tokens else None
        parser = build_parser(first if config is None and first in COMMANDS and first != "config" else None)
        command = next((a for a in tokens if a in commands(parser)), None)
        if config is not None and command is not None:  # the file's options first: the command line wins
            i = tokens.index(command) + 1
            tokens = tokens[:i] + config_arguments(config, parser, command) + tokens[i:]
    except VfsensorError as exc:
        return _fail(command or "config", str(exc))
    args = parser.parse_args(tokens)
    args.parser = parser
    args.config_file = config  # an input too: no output may replace it
    with _notes(getattr(args, "verbose", False)):
        return _run(args)


@contextlib.contextmanager
def _notes(verbose: bool) -> Iterator[None]:
    """With ``verbose``, the model's notes (INFO: the joints locked because they are off the
    arm) on stderr, for the command's run; without, warnings only (Python's default)."""
    if not verbose:
        yield
        return
    import logging

    log = logging.getLogger("vfsensor")
    handler, level = logging.StreamHandler(sys.stderr), log.level
    handler.setFormatter(logging.Formatter("%(message)s"))
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(level)


def _run(args: argparse.Namespace) -> int:
    """Run the parsed command: its errors as one line and an exit status."""

    def show(message: Warning | str, category: type[Warning], *rest: Any, **kw: Any) -> None:
        # one line, like the errors, above any progress bar; another library's warning (NumPy's
        # overflow, say) too, named by its kind, without Python's file and source lines
        kind = "" if issubclass(category, VfsensorWarning) else f"{category.__name__}: "
        line = f"vfsensor {args.command}: warning: {kind}{one_line(str(message))}"
        tqdm = sys.modules.get("tqdm")  # loaded only if a bar was shown
        if tqdm is not None:
            tqdm.tqdm.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr)

    previous: dict[int, Any] = {}
    try:  # a termination unwinds as an interrupt does: no temporary output is left behind
        for signum in TERMINATING:
            previous[signum] = signal.signal(signum, _terminate)
    except ValueError:  # (not the main thread: signals are not ours to set)
        pass
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", VfsensorWarning)  # the readers warn once per kind and file
            warnings.showwarning = show
            args.run(args)
    except VfsensorError as exc:
        return _fail(args.command, str(exc), exc, args)
    except BrokenPipeError as exc:  # the reader went away (``| head``): nothing more to say
        _release(exc)
        sys.stderr.close()
        return 0
    except OSError as exc:
        return _fail(args.command, f"{exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), exc, args)
    except KeyboardInterrupt as exc:  # the shell's statuses: 128 + the signal's number
        signum = exc.signum if isinstance(exc, _Terminated) else signal.SIGINT
        _release(exc)
        _remove_own_temporaries(args)
        what = "interrupted" if signum == signal.SIGINT else f"terminated ({signal.Signals(signum).name})"
        print(f"vfsensor {args.command}: {what}", file=sys.stderr)
        return 128 + signum
    except Exception as exc:
        mujoco = sys.modules.get("mujoco")  # rendering without an OpenGL backend, say
        if mujoco is None or not isinstance(exc, mujoco.FatalError):
            raise
        return _fail(args.command, f"MuJoCo: {exc} (headless rendering needs Mesa's EGL: 'make system' installs "
                                   f"it; MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} chooses the backend)", exc, args)
    finally:
        for signum, handler in previous.items():  # (None: set outside Python, cannot be put back: the default)
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)
    return 0


# Signals that end a run as SIGTERM does: a supervisor stopping the job, a closed terminal
# (SIGHUP), Ctrl-\ (SIGQUIT, whose default core dump would leave the temporary output behind).
TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP", "SIGQUIT") if hasattr(signal, name))


class _Terminated(KeyboardInterrupt):
    """A terminating signal (``signum``), unwound as Ctrl-C is."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminate(signum: int, frame: Any) -> None:
    raise _Terminated(signum)


def one_line(message: str) -> str:
    """``message`` on one line: the context other libraries put on further lines (YAML's
    marks, xacro's include stack) joined to it."""
    lines: list[str] = []
    for line in (raw.strip() for raw in message.splitlines()):
        if line.startswith("^") and lines:  # a "^" marker under a quoted source line: the mark before names the place
            lines.pop()
        elif line:
            lines.append(line)
    return " | ".join(lines) if lines else message.strip()


def _remove_own_temporaries(args: argparse.Namespace) -> None:
    """Remove what this run began writing for its output and left (see ``remove_own``)."""
    out = getattr(args, "out", None)
    if isinstance(out, str) and out.strip():
        from vfsensor.io.table import remove_own

        remove_own(Path(out).resolve())  # (a bag's writer works beside the resolved path)
        remove_own(out)


def _release(exc: BaseException) -> None:
    """Finish the readers and writers the failed run left open (the frames of ``exc``'s
    traceback hold their generators) while the interpreter is whole: a native reader thread
    (PyArrow's) still running when the process exits aborts it (SIGABRT, "terminate called
    without an active exception")."""
    import gc

    exc.__traceback__ = None
    for linked in (exc.__cause__, exc.__context__):
        if linked is not None:
            linked.__traceback__ = None
    gc.collect()


def _fail(command: str, message: str, exc: BaseException | None = None,
          args: argparse.Namespace | None = None) -> int:
    """Print one error line (after clearing any progress bar left on the terminal) and
    release what the failed run held (see ``_release``)."""
    if exc is not None:
        _release(exc)
    if args is not None:
        _remove_own_temporaries(args)
    tqdm = sys.modules.get("tqdm")  # loaded only if a bar was shown
    for bar in list(getattr(tqdm.tqdm, "_instances", []) if tqdm is not None else []):
        bar.close()
    print(f"vfsensor {command}: error: {one_line(message)}", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
