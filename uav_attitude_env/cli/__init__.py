"""Command line: ``uav-attitude <command> ...``.

Each command lives in its own module, which exposes ``register(subparsers)``; that
function adds an ``argparse`` sub-parser and sets ``func`` to the handler. Modules are
imported only to register, so they must keep heavy imports (torch, SB3, minari) inside
the handler. Commands of other packages (``train`` from ``uav_attitude_env.agents``) are
declared in the ``uav_attitude_env.commands`` entry-point group
(:mod:`uav_attitude_env.registry`).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from uav_attitude_env.registry import command_registrars

#: (module path) of every command provider, in help order.
COMMAND_MODULES = (
    "uav_attitude_env.cli.rollout",
    "uav_attitude_env.cli.benchmark",
    "uav_attitude_env.cli.reproduce",
    "uav_attitude_env.cli.evaluate",
    "uav_attitude_env.cli.data",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="uav-attitude", description="Cooperative multi-UAV attitude control benchmark."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in COMMAND_MODULES:
        importlib.import_module(mod).register(sub)
    for _name, register in command_registrars():
        register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; exit codes: 0 done, 1 a check failed, 2 an error (one line on
    stderr), 130 interrupted (Ctrl-C, one line)."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except KeyboardInterrupt:  # while parsing or importing; handlers catch their own
        from uav_attitude_env.cli.args import interrupted

        interrupted("uav-attitude")


if __name__ == "__main__":
    sys.exit(main())
