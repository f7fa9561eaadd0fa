"""The ``vcb`` command: ``vcb <command> [--preset NAME | --config FILE.toml] [--out DIR] [--json]``.

Each command lives in ``vcb_jax.cli.<name>`` with ``register(subparsers)``; bad input
exits with status 2 and a one-line message, never a traceback. Ctrl-C (SIGINT) and SIGTERM end
a command with status 130 and 143 and one line; what it was writing is discarded
(``vcb_jax.io.OutputFolder``), so --out keeps the previous complete run.
"""

from __future__ import annotations

import argparse
import atexit
import importlib
import os
import signal
import sys
import tomllib
from pathlib import Path

from vcb_jax import io
from vcb_jax.io import write_json as write_json  # the one JSON writer, for the commands

COMMANDS = ("modes", "simulate", "identify", "paper", "fit", "montecarlo")


class UsageError(Exception):
    """Bad command-line input: reported in one line, exit status 2."""


EXIT_INTERRUPTED = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""Exit status after a signal: 128 + its number, as shells report it."""


def output_folder(args, main: str, *, inputs=(), writes=()) -> io.OutputFolder:
    """The run's --out folder, checked before any work (``io.OutputFolder``); a folder that
    cannot be used is a usage error."""
    try:
        return io.OutputFolder(args.out, main, inputs=inputs, writes=writes)
    except io.OutputError as exc:
        raise UsageError(str(exc)) from None


def add_scenario_options(p: argparse.ArgumentParser, *, default_preset: str | None = "jiubao"):
    """--preset / --config / --out / --json, shared by every command."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", default=None, help=f"built-in scenario (default {default_preset}): "
                   "yang2004, beam30, jiubao")
    g.add_argument("--config", type=Path, default=None, help="TOML scenario file")
    p.add_argument("--out", type=Path, default=Path("vcb-out"), help="output folder (default ./vcb-out)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(default_preset=default_preset)


def scenario_from_args(args):
    """(Scenario, settings) from --preset or --config."""
    from vcb_jax import presets
    from vcb_jax.cli import config

    if args.config is not None:
        if not args.config.exists():
            raise UsageError(f"--config {args.config}: no such file")
        try:
            return config.load(args.config)
        except tomllib.TOMLDecodeError as exc:
            raise UsageError(f"--config {args.config}: not valid TOML ({exc})") from None
    name = args.preset or args.default_preset
    if name is None:
        raise UsageError("give --preset NAME or --config FILE.toml")
    try:
        return presets.get(name), {"simulation": {}, "roughness": {}}
    except ValueError as exc:
        raise UsageError(f"--preset: {exc}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vcb", description="Vehicle crossing a slip composite "
                                     "girder bridge: modes, crossings, drive-by identification.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"vcb_jax.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"vcb_jax.cli.{name}":
                raise
            continue
        module.register(sub)
    return parser


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (UsageError, ValueError) as exc:
        print(f"vcb {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # main() called in-process (a notebook, a script): Ctrl-C
        print(f"vcb {args.command}: interrupted (SIGINT); the output folder keeps its previous "
              "complete run", file=sys.stderr)
        return EXIT_INTERRUPTED[signal.SIGINT]


def _exit_now(signum, frame):
    """The console script's SIGINT/SIGTERM handler: remove what is being written, say so in one
    line and end the process at once. Raising KeyboardInterrupt instead can land in a callback
    that swallows it (JAX's gc hook) or race XLA's threads at teardown."""
    io.discard_unfinished()
    command = next((a for a in sys.argv[1:] if not a.startswith("-")), "")
    os.write(2, f"vcb {command}: interrupted ({signal.Signals(signum).name}); the output folder "
                "keeps its previous complete run\n".encode())
    os._exit(EXIT_INTERRUPTED[signum])


def entry() -> None:
    """The ``vcb`` console script: ``main`` with SIGINT and SIGTERM ending the process at once
    (exit 130 / 143, one line, no partial files: ``io.OutputFolder`` commits a run as a whole
    with both signals held back)."""
    for s in EXIT_INTERRUPTED:
        signal.signal(s, _exit_now)
    code = main()
    # End here, with the handlers still in place: the interpreter's teardown restores the
    # default handlers first, and a signal then would kill the process mid-teardown.
    atexit._run_exitfuncs()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry()
