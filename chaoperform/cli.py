"""The `chaoperform` command: discovers subcommands in chaoperform.commands."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from types import ModuleType

from chaoperform import __version__, commands
from chaoperform.errors import InputError

DESCRIPTION = """\
chaoperform makes endless chaotic variations of a movement piece (Bradley & Stuart, Chaos 8:800, 1998)
and performs them live on servo puppets: postures are mapped onto the Voronoi cells of a chaotic
attractor, a nearby trajectory visits them in a new order, abrupt transitions are bridged through a
corpus, and every setpoint is checked in MuJoCo before it reaches Dynamixel, Feetech or simulated servos.
"""


def _command_modules() -> list[ModuleType]:
    found = []
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        found.append(importlib.import_module(f"{commands.__name__}.{info.name}"))
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="chaoperform", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"chaoperform {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in _command_modules():
        cmd = sub.add_parser(
            module.NAME, help=module.HELP, description=module.__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.configure(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except InputError as err:
        print(f"chaoperform: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("chaoperform: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
