"""Corpus-smoothing options shared by `smooth` and `vary`, and the one call that applies them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from chaoperform.corpus.discretise import Discretiser
    from chaoperform.corpus.model import CorpusModel
    from chaoperform.corpus.smoother import Smoother
    from chaoperform.corpus.sources import Genre
    from chaoperform.motion.motion import Motion

# The choices and defaults live here so that building the CLI parser imports nothing heavy.
METHODS = ("path", "jointwise")
WEIGHTS = ("none", "nll")
FALLBACKS = ("slerp", "hold")
KINDS = ("cluster", "exact", "library")
DEFAULT_JOINT_THRESHOLD_DEG = 15.0


def add_arguments(parser: argparse.ArgumentParser, required: bool = False) -> None:
    """--corpus and the smoothing options (vary adds them too; its own --seed seeds the smoother)."""
    g = parser.add_argument_group("corpus smoothing")
    g.add_argument("--corpus", action="append", nargs="+", metavar="PATH", required=required,
                   help="corpus files, folders or globs of one genre (.bvh/.poses.json); repeat --corpus for "
                        "another genre; the first path may be named: --corpus martial=takes/")
    g.add_argument("--mix", type=float, nargs="+", metavar="W", help="one weight per --corpus genre (style mixing)")
    g.add_argument("--method", choices=METHODS, default="path", help="whole-body corpus path or joint-wise chains (path)")
    g.add_argument("--weights", choices=WEIGHTS, default="nll", help="edge costs: hops or -log-likelihood (nll)")
    g.add_argument("--temperature", type=float, default=0.0, metavar="T",
                   help="0: always the best path; T > 0: draw among the k best, p ~ exp(-(cost - best)/T)")
    g.add_argument("--k-paths", type=int, default=5, metavar="K", help="paths drawn among when T > 0 (5)")
    g.add_argument("--max-bridge", type=int, default=8, metavar="N", help="most postures inserted per transition (8)")
    g.add_argument("--fallback", choices=FALLBACKS, default="slerp",
                   help="when no bridge exists, within the beat: slerp (default) or hold half of it, then move")
    g.add_argument("--discretise", choices=KINDS, default="cluster",
                   help="postures as clusters (default), exact symbols, or a --library of named postures")
    g.add_argument("--threshold", type=_threshold, default=None, metavar="DEG|auto",
                   help="cluster radius, a weighted RMS joint angle; auto (default): bisect 8..33 deg for the finest "
                        "whose posture graph keeps 90%% of the source's keyframes in one connected component")
    g.add_argument("--states", type=int, metavar="K", help="cluster into K states (k-center) instead of a radius")
    g.add_argument("--library", metavar="FILE.poses.json", help="named reference postures for --discretise library")
    g.add_argument("--joint-threshold", type=float, default=DEFAULT_JOINT_THRESHOLD_DEG, metavar="DEG",
                   help=f"per-joint state radius for --method jointwise ({DEFAULT_JOINT_THRESHOLD_DEG:g})")
    g.add_argument("--match-limit", type=float, default=45.0, metavar="DEG",
                   help="a keyframe farther than this from every corpus posture is flagged, not bridged (45)")
    g.add_argument("--joint-map", metavar="FILE", help='JSON {"corpus joint": "source joint"} for other skeletons')
    g.add_argument("--no-cache", action="store_true", help="rebuild the corpus graph instead of using the cache")


def _threshold(text: str) -> float | None:
    if text.strip().lower() == "auto":
        return None
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give an angle in degrees or auto") from None


def discretiser_from_args(args: argparse.Namespace):
    from chaoperform.corpus.discretise import Cluster, Exact, Library
    from chaoperform.errors import InputError

    if args.discretise == "exact":
        return Exact()
    if args.discretise == "library":
        if not args.library:
            raise InputError("--library", None, "--discretise library needs --library FILE.poses.json")
        return Library(args.library)
    return Cluster(args.threshold if args.states is None else None, args.states)


def period_of(record: dict) -> float:
    """The keyframe period in seconds: the source's median keyframe spacing."""
    import numpy as np

    frames = np.asarray(record["source"]["keyframe_frames"])
    return float(np.median(np.diff(frames))) * float(record["source"]["frame_time"])


def open_model(genres: list[Genre], source: Motion, discretiser: Discretiser, step_s: float,
               joint_threshold_deg: float = DEFAULT_JOINT_THRESHOLD_DEG, joint_map_file: str | None = None,
               use_cache: bool = True, keyframes: list[int] | None = None) -> tuple[CorpusModel, bool]:
    """The corpus model for ``source``'s skeleton at keyframe period ``step_s``: cached or built.
    With ``keyframes`` (frames of the source), an auto discretisation connects those postures."""
    from chaoperform.corpus import cache
    from chaoperform.corpus.model import MODEL_FORMAT, build_model
    from chaoperform.corpus.posture import features
    from chaoperform.corpus.sources import content_hash, load_corpus, read_joint_map

    joint_map = read_joint_map(joint_map_file)
    files = [f for g in genres for f in g.files]
    skel = source.skeleton
    key = content_hash(files, {
        "format": MODEL_FORMAT, "code": code_version(), "files": files, "genres": [(g.name, len(g.files)) for g in genres],
        "skeleton": [list(skel.names), list(skel.parents)], "joint_map": joint_map,
        "discretisation": discretiser.params(), "step_s": round(step_s, 9), "joint_threshold": joint_threshold_deg,
        "anchors": None if keyframes is None else features(source.select(keyframes)).round(6).tolist(),
    })

    def build() -> CorpusModel:
        anchors = None if keyframes is None else features(source.select(keyframes))
        return build_model(load_corpus(genres, skel, joint_map), discretiser, step_s, joint_threshold_deg, anchors)

    model, cached = cache.load_or_build(key, build, use_cache)
    model.meta["genres"] = [{"name": g.name, "weight": g.weight, "files": len(g.files)} for g in genres]
    return model, cached


def code_version() -> str:
    """sha256 of this package's source: a cached model never outlives the code that built it."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def smoother_from_args(args: argparse.Namespace, source: Motion, record: dict) -> tuple[Smoother, dict]:
    """The Smoother the options describe for ``record``'s source, and the settings written to the record."""
    from chaoperform.corpus.smoother import Options, Smoother
    from chaoperform.corpus.sources import parse_genres

    genres = parse_genres(args.corpus, args.mix)
    options = Options(args.method, args.weights, args.temperature, args.k_paths, args.max_bridge,
                      getattr(args, "seed", 0) or 0, args.fallback, args.match_limit)
    step = period_of(record)
    model, cached = open_model(genres, source, discretiser_from_args(args), step, args.joint_threshold,
                               args.joint_map, not args.no_cache, record["source"]["keyframe_frames"])
    smoother = Smoother(model, source, record["source"]["keyframe_frames"], options)
    settings = {
        "corpus": [{"genre": g.name, "weight": g.weight, "files": g.files} for g in genres],
        "joint_map": args.joint_map, "method": options.method, "weights": options.weights,
        "temperature": options.temperature, "k_paths": options.k, "seed": options.seed,
        "max_bridge": options.max_bridge, "fallback": options.fallback, "match_limit_deg": options.match_limit_deg,
        "discretisation": model.meta["discretisation"], "calibration": model.meta["calibration"],
        "joint_threshold_deg": model.meta["joint_threshold_deg"],
        "step_s": step, "corpus_frames": model.meta["frames"],
        "graph": {"states": smoother.graph.graph.number_of_nodes(), "edges": smoother.graph.graph.number_of_edges()},
        "cached": cached,
    }
    return smoother, settings


def smooth_from_args(record: dict, source: Motion, args: argparse.Namespace) -> dict:
    """``record`` smoothed through the corpus the options name (unchanged when no --corpus is given)."""
    if not getattr(args, "corpus", None):
        return record
    from chaoperform.corpus.smoothing import smooth_record

    smoother, settings = smoother_from_args(args, source, record)
    smoothed = smooth_record(record, smoother, source.skeleton, source.positions is not None, settings)
    m = smoothed["smoothing"]["metrics"]
    cal = settings["calibration"]
    print(f"calibration: radius {settings['discretisation'].get('threshold_deg')} deg, one-beat jump "
          f"{cal['jump_deg']:.1f} deg (corpus q{cal['quantile']:g}); held out: "
          + ", ".join(f"{h['take']} {h['legal']:.3f}" for h in cal["held_out"]), file=sys.stderr)
    print(f"smoothing: {m['transitions']} transitions, original legal {m['original_legal']:.3f}, "
          f"variation legal {m['legal_before']:.3f} -> {m['legal_after']:.3f}, "
          f"{m['insertions']} postures inserted in {m['bridges']} bridges, {m['flagged']} flagged "
          f"({settings['graph']['states']} corpus states{', cached' if settings['cached'] else ''})", file=sys.stderr)
    return smoothed


def resolve_source(record: dict, record_path: str | Path) -> str:
    """The record's source file: as given when it exists from here, else beside the record."""
    given = record["source"]["file"]
    if Path(given).exists() or Path(given).is_absolute():
        return given
    beside = Path(record_path).parent / given
    return str(beside) if beside.exists() else given
