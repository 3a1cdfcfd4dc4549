"""Edit a smoothed variation: review the corpus postures `smooth` inserted, and edit the variation itself.

Positions are places in the record's posture list, as `list all` shows them; give N or A-B (approve and
discard also take all or pending, meaning inserted postures). Verbs:
  list [all]          inserted postures and transitions left abrupt (all: every posture)
  approve POS...      accept inserted postures
  discard POS...      any posture or range: kept in the record with status "discarded", not played
  replace POS FILE FRAME   another corpus frame for an inserted posture, placed between the same keyframes
  cut POS... | copy POS... then paste POS   move or repeat a phrase (paste inserts before POS)
  bridge POS          bridge the transition from keyframe POS to the next played posture through the corpus
  fix POS...          keep these postures as they are when the record is smoothed again
  undo                take back the last edit
Every edit is logged in the record ("edits": verb, args, time) and can be undone.

Examples:
  chaoperform edit s.json list all
  chaoperform edit s.json fix 0-5
  chaoperform edit s.json cut 6-8
  chaoperform edit s.json paste 0
  chaoperform edit s.json undo
  chaoperform edit s.json discard 12 --bvh s_edited.bvh
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import TYPE_CHECKING

from chaoperform.errors import InputError

if TYPE_CHECKING:
    from chaoperform.motion.motion import Motion
    from chaoperform.record import Record

NAME = "edit"
HELP = "review inserted corpus postures and edit the variation (discard, cut/copy/paste, bridge, fix, undo)"
VERBS = ("list", "approve", "discard", "replace", "cut", "copy", "paste", "bridge", "fix", "undo")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("record", metavar="RECORD.json", help="a smoothed variation record")
    parser.add_argument("action", choices=VERBS)
    parser.add_argument("items", nargs="*", metavar="ARG",
                        help="positions (N, A-B; approve/discard also all, pending); replace: POSITION FILE FRAME; "
                             "paste, bridge: POSITION")
    parser.add_argument("--out", metavar="OUT.json", help="write the edited record here (default: in place)")
    parser.add_argument("--bvh", metavar="OUT.bvh", help="also write the edited variation as BVH")


def _one(items: list[str], verb: str) -> int:
    if len(items) != 1 or not items[0].isdigit():
        raise InputError(verb, None, f"give one position, e.g. {verb} 4")
    return int(items[0])


def _change(args: argparse.Namespace, record: Record, source_of: Callable[[], Motion]) -> Callable[[Record], str]:
    """The function that makes the requested edit (returns its message)."""
    from chaoperform.corpus import edits, phrases

    verb, items = args.action, args.items
    if verb == "approve" or (verb == "discard" and any(t in ("all", "pending") for t in items)):
        if not items:
            raise InputError(verb, None, "name the positions: N, A-B, all or pending")
        chosen = edits.select(record, items)
        status = "approved" if verb == "approve" else "discarded"
        return lambda r: (edits.set_status(r, chosen, status), f"{status} {len(chosen)} posture(s)")[1]
    if verb in ("discard", "cut", "copy", "fix"):
        chosen = phrases.positions(record, items)
        act = {"discard": phrases.discard, "cut": phrases.cut, "copy": phrases.copy_phrase, "fix": phrases.fix}[verb]
        return lambda r: act(r, chosen)
    if verb == "paste":
        at = _one(items, verb)
        return lambda r: phrases.paste(r, at)
    if verb == "bridge":
        from chaoperform.corpus.metrics import smoother_from_record

        at = _one(items, verb)
        phrases.positions(record, items)
        make, source = smoother_from_record(record, source_of())
        return lambda r: phrases.bridge(r, at, make(), source.skeleton, source.positions is not None)
    if len(items) != 3:
        raise InputError("replace", None, "give POSITION FILE FRAME, e.g. replace 7 corpus.bvh 840")
    try:
        position, frame = int(items[0]), int(items[2])
    except ValueError:
        raise InputError("replace", None, "POSITION and FRAME must be whole numbers") from None
    source = source_of()
    return lambda r: (edits.replace_posture(r, position, items[1], frame, source),
                      f"replaced posture {position} with {items[1]}:{frame}")[1]


def run(args: argparse.Namespace) -> int:
    from chaoperform import record as variation
    from chaoperform.corpus import edits, phrases
    from chaoperform.corpus.render import render
    from chaoperform.motion.bvh import write_bvh
    from chaoperform.motion.io import load_motion
    from chaoperform.outputs import Outputs

    outputs = Outputs(("--out", None if args.action == "list" else args.out or args.record), ("--bvh", args.bvh))
    record = variation.load(args.record)
    if record.smoothing is None:
        raise InputError(args.record, None, "not a smoothed record: run `chaoperform smooth` first")
    loaded = []

    def source_of() -> Motion:
        if not loaded:
            loaded.append(load_motion(record.source.path(args.record)))
        return loaded[0]

    if args.action == "list":
        lines = edits.listing(record, every=args.items == ["all"])
        print("\n".join(lines) if lines else "no inserted postures and no abrupt transitions")
    elif args.action == "undo":
        print(phrases.undo(record))
    else:
        print(phrases.logged(record, args.action, args.items, _change(args, record, source_of)))
    with outputs:
        if "--out" in outputs:
            outputs.write("--out", lambda path: variation.write(record, path))
        if args.bvh:
            played = render(source_of(), record)
            outputs.write("--bvh", lambda path: write_bvh(played, path))
    return 0
