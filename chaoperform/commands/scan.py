"""List the servos on a bus: id, model, firmware.

Pings every id (or the ones given with --ids) with a short timeout and prints those that answer. Use it
after wiring a chain, to check ids before writing a figure file, or to find a servo that stopped answering.
Nothing is written to the servos.

Examples:
  chaoperform scan --bus dynamixel --port /dev/ttyUSB0
  chaoperform scan --bus dynamixel --port /dev/ttyUSB0 --baud 57600 --protocol 1 --ids 1-20
  chaoperform scan --bus dynamixel --port /dev/ttyUSB0 --baud all --ids 1      # a new servo at any baud
  chaoperform scan --bus feetech --port /dev/ttyACM0 --json
With --json the output is a JSON list of objects: {"id", "model", "model_name", "firmware", "baud"}.
"""

from __future__ import annotations

import argparse
import json
import sys

from rich.console import Console
from rich.table import Table

from chaoperform.buses import open_bus
from chaoperform.buses.base import BusError
from chaoperform.errors import InputError

ID_RANGE = {"dynamixel": (0, 252), "feetech": (0, 253)}
# `--baud all`: factory defaults first (X series ship at 57600, AX at 1 M, STS at 1 M), then the usual others.
COMMON_BAUDS = {"dynamixel": (57600, 1000000, 115200, 2000000, 3000000, 4000000, 9600),
                "feetech": (1000000, 500000, 115200, 57600, 250000, 128000, 38400)}


def parse_ids(text: str, kind: str) -> list[int]:
    """`1-6,9,12` -> [1, 2, 3, 4, 5, 6, 9, 12]."""
    low_id, high_id = ID_RANGE[kind]
    ids: set[int] = set()
    try:
        for part in filter(None, text.split(",")):
            first, _, last = part.partition("-")
            ids.update(range(int(first), int(last or first) + 1))
    except ValueError:
        raise InputError("--ids", None, f"{text!r}: expected ids like 1-6,9") from None
    if not ids or min(ids) < low_id or max(ids) > high_id:
        raise InputError("--ids", None, f"{text!r}: ids must lie in {low_id}-{high_id}")
    return sorted(ids)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bus", required=True, choices=sorted(ID_RANGE), help="servo family")
    parser.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0 (or an emulator's pty)")
    parser.add_argument("--baud", default="1000000",
                        help="baud rate, a comma-separated list, or all (factory defaults first); default 1000000")
    parser.add_argument("--protocol", type=float, default=2.0, choices=(1.0, 2.0),
                        help="Dynamixel protocol: 2 (X series, default) or 1 (AX/MX)")
    parser.add_argument("--model", help="Feetech series model used for decoding (default STS3215)")
    parser.add_argument("--ids", help="ids to ping, e.g. 1-20 (default: all)")
    parser.add_argument("--timeout", type=float, default=10.0, metavar="MS",
                        help="wait this long for each id's reply (default 10 ms; more for slow adapters)")
    parser.add_argument("--json", action="store_true", help="print a JSON list instead of a table")


def parse_bauds(text: str, kind: str) -> list[int]:
    """`1000000`, `57600,1000000` or `all` (the factory defaults first)."""
    if text == "all":
        return list(COMMON_BAUDS[kind])
    try:
        return [int(b) for b in text.split(",") if b]
    except ValueError:
        raise InputError("--baud", None, f"{text!r}: expected a baud rate, a comma-separated list, or all") from None


def run(args: argparse.Namespace) -> int:
    ids = parse_ids(args.ids, args.bus) if args.ids else list(range(ID_RANGE[args.bus][0], ID_RANGE[args.bus][1] + 1))
    bauds = parse_bauds(args.baud, args.bus)
    options: dict[str, object] = {"scan_timeout_ms": args.timeout}
    if args.bus == "dynamixel":
        options["protocol"] = args.protocol
    if args.model:
        options["model"] = args.model
    console = Console(stderr=True)
    rows = []
    try:
        for baud in bauds:
            with open_bus(args.bus, None, args.port, baud, **options) as bus:
                with console.status(f"pinging {len(ids)} id(s) on {args.port} at {baud} baud", spinner="dots"):
                    found = bus.scan(ids)
            rows += [{"id": s.id, "model": s.model, "model_name": s.model_name, "firmware": s.firmware, "baud": baud}
                     for s in found]
    except BusError as err:
        print(f"chaoperform scan: {type(err).__name__}: {err}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(rows))
        return 0
    table = Table(title=f"{args.bus} servos on {args.port}")
    for column in ("id", "model", "model name", "firmware", "baud"):
        table.add_column(column)
    for row in rows:
        table.add_row(*(str(row[k]) for k in ("id", "model", "model_name", "firmware", "baud")))
    Console().print(table if rows else f"no servo answered on {args.port} at {', '.join(map(str, bauds))} baud")
    return 0
