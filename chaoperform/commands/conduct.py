"""Conduct an ensemble show: offer each figure's node its part, start the show clock, forward cues.

The show file's [[figure]] tables name each figure, its node and its part; the conductor waits (up to
`ensemble.join_timeout`) for every node to join and finish its soft start, then starts all of them on one
show clock. OSC (the show's [osc] port), SIGINT/SIGTERM and the show's end reach every node; the operator
display lists each node's phase, and a node that dies or stops protectively is reported at once.
--console serves the operator console in the browser, one panel per figure (see docs/console.md).

Examples:
  chaoperform conduct shows/trio.toml                         # listens on the show's endpoint
  chaoperform conduct shows/trio.toml --listen tcp/0.0.0.0:7447 --duration 120 --osc-port 9000
  chaoperform conduct shows/trio.toml --console 127.0.0.1:8765   # the page: the printed address
"""

from __future__ import annotations

import argparse
from pathlib import Path

from chaoperform.commands.node import add_endpoints, check_endpoints
from chaoperform.commands.perform import DEFAULT_CONSOLE, _console_address, _duration
from chaoperform.live.outcome import EXIT_CODES_HELP


def configure(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EXIT_CODES_HELP
    parser.add_argument("show", help="ensemble show file (with [[figure]] tables), e.g. shows/trio.toml")
    add_endpoints(parser)
    parser.add_argument("--duration", type=_duration, metavar="SECONDS",
                        help="show length in seconds, or 'endless' (default: the show's)")
    parser.add_argument("--osc-port", type=int, metavar="PORT", help="UDP port for OSC cues (0 = any free port)")
    parser.add_argument("--no-osc", action="store_true", help="do not listen for OSC cues")
    parser.add_argument("--console", nargs="?", const=DEFAULT_CONSOLE, type=_console_address, metavar="HOST:PORT",
                        help=f"serve the operator console, one panel per figure (default {DEFAULT_CONSOLE}; "
                             "port 0 = any free)")
    parser.add_argument("--log", type=Path, metavar="FILE", help="the conductor's JSON-lines log")


def run(args: argparse.Namespace) -> int:
    from chaoperform.ensemble.conductor import Conductor
    from chaoperform.ensemble.spec import load_ensemble
    from chaoperform.errors import InputError

    check_endpoints(args)
    if args.osc_port is not None and not 0 <= args.osc_port <= 65535:
        raise InputError("--osc-port", None, f"must be 0..65535, got {args.osc_port}")
    conductor = Conductor(load_ensemble(args.show), listen=tuple(args.listen), connect=tuple(args.connect),
                          osc_port=args.osc_port, osc=not args.no_osc, console=args.console, log=args.log)
    if args.duration is not None:
        conductor.duration = None if args.duration == "endless" else args.duration
    return int(conductor.run())
