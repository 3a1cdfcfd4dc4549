"""Write a self-contained HTML report of a show log: lateness, servo temperatures and loads, gate
interventions, cues and the variation's keyframes against show time (inline SVG; opens with no network).

Examples:
  chaoperform report out/demo.log.jsonl --out out/demo.report.html
"""

from __future__ import annotations

import argparse
from pathlib import Path

from chaoperform.outputs import Outputs


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, help="show log written by perform or replay (JSON lines)")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="the report, e.g. report.html")


def run(args: argparse.Namespace) -> int:
    from chaoperform.console.report import load_report, render

    with Outputs(("--out", args.out)) as outputs:
        page = render(load_report(args.log), str(args.log))
        outputs.write("--out", lambda path: path.write_text(page, encoding="utf-8"))
    print(f"wrote {args.out}")
    return 0
