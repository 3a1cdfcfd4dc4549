"""Review the postures `smooth` inserted into a variation: list, approve, discard or replace them.

Positions are those shown by `list` (places in the record's posture list); give N, A-B, all or
pending. A discarded posture stays in the record (status "discarded") but is not played or written
to BVH; a replaced one takes another corpus frame, placed between the same two keyframes. `list` also
shows the transitions left abrupt, with their reason and fallback.

Examples:
  chaoperform edit v_smooth.json list
  chaoperform edit v_smooth.json approve 3-5 9
  chaoperform edit v_smooth.json discard 12 --bvh v_edited.bvh
  chaoperform edit v_smooth.json replace 7 data/cmu_salsa/61_02_scaled.bvh 840
"""

from __future__ import annotations

import argparse


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("record", metavar="RECORD.json", help="a smoothed variation record")
    parser.add_argument("action", choices=("list", "approve", "discard", "replace"))
    parser.add_argument("items", nargs="*", metavar="ARG",
                        help="approve/discard: positions (N, A-B, all, pending); replace: POSITION FILE FRAME")
    parser.add_argument("--out", metavar="OUT.json", help="write the edited record here (default: in place)")
    parser.add_argument("--bvh", metavar="OUT.bvh", help="also write the edited variation as BVH")


def run(args: argparse.Namespace) -> int:
    from chaoperform.chaos.record import load_record, save_record
    from chaoperform.corpus import edits
    from chaoperform.corpus.options import resolve_source
    from chaoperform.corpus.render import render
    from chaoperform.errors import InputError
    from chaoperform.motion.bvh import write_bvh
    from chaoperform.motion.io import load_motion

    record = load_record(args.record)
    if "smoothing" not in record:
        raise InputError(args.record, None, "not a smoothed record: run `chaoperform smooth` first")
    source = None
    if args.action == "list":
        lines = edits.listing(record)
        print("\n".join(lines) if lines else "no inserted postures and no abrupt transitions")
    elif args.action in ("approve", "discard"):
        if not args.items:
            raise InputError(args.action, None, "name the positions: N, A-B, all or pending")
        chosen = edits.select(record, args.items)
        edits.set_status(record, chosen, "approved" if args.action == "approve" else "discarded")
        print(f"{args.action.rstrip('e')}ed {len(chosen)} posture(s)")
    else:
        if len(args.items) != 3:
            raise InputError("replace", None, "give POSITION FILE FRAME, e.g. replace 7 corpus.bvh 840")
        try:
            position, frame = int(args.items[0]), int(args.items[2])
        except ValueError:
            raise InputError("replace", None, "POSITION and FRAME must be whole numbers") from None
        source = load_motion(resolve_source(record, args.record))
        edits.replace_posture(record, position, args.items[1], frame, source)
        print(f"replaced posture {position} with {args.items[1]}:{frame}")
    if args.action != "list":
        save_record(record, args.out or args.record)
    if args.bvh:
        source = source or load_motion(resolve_source(record, args.record))
        write_bvh(render(source, record), args.bvh)
    return 0
