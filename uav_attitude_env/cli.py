"""Command line: ``uav-attitude <command> ...``.

Each command lives in its own module, which exposes ``register(subparsers)``; that
function adds an ``argparse`` sub-parser and sets ``func`` to the handler. Modules are
imported only to register, so they must keep heavy imports (torch, SB3, minari) inside
the handler.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: (module path) of every command provider, in help order.
COMMAND_MODULES = (
    "uav_attitude_env.rollout",
    "uav_attitude_env.benchmark",
    "uav_attitude_env.reproduction",
    "uav_attitude_env.evaluation.cli",
    "uav_attitude_env.data.cli",
    "agents.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="uav-attitude", description="Cooperative multi-UAV attitude control benchmark."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in COMMAND_MODULES:
        try:
            module = importlib.import_module(mod)
        except ModuleNotFoundError as e:  # optional part not installed / not present
            if e.name and mod.startswith(e.name):
                continue
            raise
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
