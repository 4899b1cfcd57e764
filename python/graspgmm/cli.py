"""Command-line interface: ``graspgmm <subcommand> ...``.

Each subcommand is one module of :mod:`graspgmm.commands` (:data:`COMMANDS`); this module
only builds the parser from them and maps errors to exit codes.

Every error a user can cause is one line on stderr, ``graspgmm <cmd>: error: ...``, and exit
status 2 (:func:`main` is the one place that maps them): a bad option, the project's errors
(:class:`graspgmm.GraspGmmError` and the ``ValueError`` subclasses of ``graspgmm``'s modules:
mesh, hand, dataset, generation, output-path errors), an ``OSError`` on a file, and a missing
optional extra (:class:`graspgmm.extras.MissingExtraError`). Any other exception is a bug and
keeps its traceback. Each handler checks its extras and its output paths before any work.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from pathlib import Path

from graspgmm.extras import MissingExtraError, extra_of, require

__all__ = ["COMMANDS", "build_parser", "main", "user_error", "version"]

#: The subcommands, in ``--help`` order: each a module of :mod:`graspgmm.commands` with
#: ``HELP``, ``NEEDS`` (the extras it needs whatever its options), ``add_arguments(parser)``
#: and ``run(args) -> int``.
COMMANDS = ("generate", "fit", "evaluate", "demo", "view", "table", "catalog", "bench", "loop")


def _command(name: str):
    return importlib.import_module(f"graspgmm.commands.{name}")


def _require_for(module) -> None:
    """Raise :class:`MissingExtraError` unless the extras of a command are installed."""
    for extra in module.NEEDS:
        require(extra)


def _handler(module) -> Callable:
    def handler(args: argparse.Namespace) -> int:
        _require_for(module)
        return module.run(args)

    return handler


class _Parser(argparse.ArgumentParser):
    """An argparse parser whose usage errors are one line (the usage stays in ``--help``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _unavailable(needs: tuple, exc: ImportError) -> Callable:
    """The handler of a subcommand whose options could not be built without an extra."""

    def handler(args: argparse.Namespace) -> int:
        for extra in needs:
            require(extra)
        raise exc  # not a module of an extra: a broken install, shown as it is

    return handler


def version() -> str:
    """The installed distribution's version, else the package's ``__version__``."""
    from importlib import metadata

    try:
        return metadata.version("graspgmm")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        import graspgmm

        return graspgmm.__version__


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every registered subcommand.

    A subcommand whose options need a missing extra (``evaluate`` imports scipy to build them)
    still appears; running it reports the extra to install.
    """
    parser = _Parser(
        prog="graspgmm",
        description="Real-time grasp planning for multi-fingered hands from a Gaussian mixture "
        "of stable grasps (Huang, El-Khoury, Li, Billard).",
    )
    parser.add_argument("--version", action="version", version=f"graspgmm {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = _command(name)  # light: a command imports what it runs on inside its functions
        tail = getattr(module, "DESCRIPTION_TAIL", "")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP + tail)
        handler = _handler(module)
        try:
            module.add_arguments(p)
        except ImportError as exc:  # the imports come first: no option was added yet
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            handler = _unavailable(module.NEEDS, exc)
        p.set_defaults(run_command=handler)
    return parser


def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def _raised_here(exc: BaseException) -> bool:
    """Whether ``exc`` comes from a ``raise`` statement of this package: one of its checks, not
    an error of numpy, scipy or a C function called from it (a bug, e.g. mismatched shapes)."""
    import linecache

    tb = exc.__traceback__
    last = None
    while tb is not None:
        last = tb
        tb = tb.tb_next
    if last is None:
        return False
    filename = last.tb_frame.f_code.co_filename
    try:
        Path(filename).resolve().relative_to(_package_dir())
    except ValueError:
        return False
    return linecache.getline(filename, last.tb_lineno).lstrip().startswith("raise")


def user_error(exc: BaseException) -> str | None:
    """The one-line message of an error the user caused, or None for a bug.

    User errors: :class:`graspgmm.extras.MissingExtraError` and an ``ImportError`` of an
    extra's module; :class:`graspgmm.GraspGmmError`; a ``ValueError`` of a class defined in
    this package, or a plain ``ValueError`` from a ``raise`` statement of its own (a check); an
    ``OSError`` (a file that cannot be read or written). A ``ValueError`` raised inside a
    dependency or a C function, or any other exception, is a bug and keeps its traceback.
    """
    import graspgmm

    if isinstance(exc, MissingExtraError):
        return str(exc)
    if isinstance(exc, ImportError):
        extra = extra_of(exc.name)
        if extra is None:
            return None
        return f"{exc.name} cannot be imported ({exc}): pip install 'graspgmm[{extra}]'"
    if isinstance(exc, OSError):
        return str(exc)
    if isinstance(exc, graspgmm.GraspGmmError):
        return str(exc)
    if isinstance(exc, ValueError):
        module = type(exc).__module__
        if module == "graspgmm" or module.startswith("graspgmm."):
            return str(exc)
        if type(exc) is ValueError and _raised_here(exc):
            return str(exc)
    return None


def _one_line(text: str) -> str:
    return " ".join(text.split()) or "(no message)"


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit code (2 on bad input, with one line on stderr)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run_command(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except Exception as exc:
        message = user_error(exc)
        if message is None:
            raise
        print(f"graspgmm {args.command}: error: {_one_line(message)}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
