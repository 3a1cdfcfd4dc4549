"""Calibrated legality on real takes, joint-wise bridges within the corpus's per-joint one-beat changes,
fallbacks that keep the tempo. Records are built directly (unvaried = the take's own keyframe order)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from chaoperform import record as variation
from chaoperform.cli import main
from chaoperform.corpus.calibration import QUANTILES, calibrate
from chaoperform.corpus.posture import features, find_pelvis
from chaoperform.corpus.render import played, render
from chaoperform.corpus.sources import match_skeleton
from chaoperform.motion.io import load_motion
from chaoperform.motion.keyframes import select_keyframes
from chaoperform.motion.quaternion import angle_between
from tests.conftest import CMU_FOLLOW, CMU_LEAD

PARAMS = {"system": "lorenz", "system_params": {}, "x0": [1.0, 1.0, 1.0], "perturbation": 0.0, "x0_variation": [1.0, 1.0, 1.0],
          "skip": 8, "step": 0.01, "transient": 1000, "seed": 0, "faithful_for": None, "lyapunov": None}


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CHAOPERFORM_CACHE", str(tmp_path_factory.getbasetemp() / "corpus-cache"))


def record_of(take: Path, order: list[int] | None, out: Path, rate: str = "4") -> Path:
    """A record of ``take`` at ``rate`` keyframes/s playing ``order`` (default: unvaried)."""
    motion = load_motion(take)
    frames = select_keyframes(motion, rate)
    order = list(range(len(frames))) if order is None else order
    source = variation.Source(str(take), [int(f) for f in frames], motion.frame_time, rate)
    variation.save(variation.Record.of_variation(source, variation.Parameters(**PARAMS, length=len(order)), order), out)
    return out


def smoothed(record: Path, out: Path, corpus: list[Path], *extra: str) -> variation.Record:
    assert main(["smooth", str(record), "--corpus", *map(str, corpus), "--out", str(out), *extra]) == 0
    return variation.load(out)


@pytest.mark.parametrize("held, rest", [(CMU_LEAD, CMU_FOLLOW), (CMU_FOLLOW, CMU_LEAD)])
def test_unvaried_held_out_take_is_legal_and_barely_touched(held, rest, tmp_path, capsys):
    out = smoothed(record_of(held, None, tmp_path / "o.json"), tmp_path / "s.json", [rest])
    m = out.smoothing.metrics
    assert m["legal_before"] >= 0.9 and m["original_legal"] == m["legal_before"]
    assert m["insertions"] <= 0.05 * len(out.postures)
    cal = out.smoothing.settings.calibration
    assert cal["quantile"] in QUANTILES and cal["held_out"] and cal["jump_deg"] > 0
    err = capsys.readouterr().err
    assert "calibration: radius" in err and "original legal" in err


def test_calibration_picks_the_least_quantile_that_keeps_held_out_takes_legal():
    rng = np.random.default_rng(0)
    calm, lively = rng.uniform(0, 0.2, 4000), rng.uniform(0, 0.4, 4000)
    cal = calibrate([calm, lively], ["calm", "lively"])
    assert cal.quantile == 1.0  # the calm take's jumps cannot vouch for the lively one
    assert min(h["legal"] for h in cal.held_out) < cal.target
    same = calibrate([calm, rng.uniform(0, 0.2, 4000)], ["a", "b"])
    assert same.quantile < 1.0 and min(h["legal"] for h in same.held_out) >= same.target
    single = calibrate([lively], ["one"])
    assert [h["take"] for h in single.held_out] == ["one (first half)", "one (second half)"]


def corpus_joint_limits(record: variation.Record, skeleton) -> np.ndarray:
    """Each joint's largest one-beat change of its feature rotation, measured here from the corpus files."""
    limits = np.zeros(len(skeleton))
    for g in record.smoothing.settings.corpus:
        for f in g.files:
            m = match_skeleton(load_motion(f), skeleton)
            h = max(1, int(round(record.smoothing.settings.step_s / m.frame_time)))
            feats = features(m)
            limits = np.maximum(limits, angle_between(feats[:-h], feats[h:]).max(axis=0))
    return limits


def test_jointwise_bridges_keep_every_joint_within_its_corpus_one_beat_change(tmp_path):
    order = list(np.random.default_rng(1).permutation(71))
    out = smoothed(record_of(CMU_LEAD, order, tmp_path / "r.json"), tmp_path / "j.json", [CMU_LEAD, CMU_FOLLOW],
                   "--method", "jointwise")
    variation.from_json(out.to_json(), "j.json")
    source = load_motion(CMU_LEAD)
    limits = corpus_joint_limits(out, source.skeleton)
    keys = played(source, out)
    shown = features(replace(source, rotations=keys.rotations, root_positions=keys.translations[:, 0].copy(),
                             positions=None))
    touching = [t for t in range(len(shown) - 1) if keys.inserted[t] or keys.inserted[t + 1]]
    assert len(touching) >= 10
    for t in touching:
        assert np.all(angle_between(shown[t], shown[t + 1]) <= limits + 1e-5), t
    # every joint names where it came from, and equals that frame (the pelvis up to heading)
    pelvis = source.skeleton.names[find_pelvis(source.skeleton)]
    files: dict[str, object] = {}
    inserted = [p for p in out.postures if p.inserted]
    assert inserted and all(p.corpus is None and p.nearest is not None for p in inserted)
    for p in inserted:
        for name, origin in p.joints.items():
            if origin.get("synthesised") or name == pelvis:
                continue
            m = files.setdefault(origin["file"], match_skeleton(load_motion(origin["file"]), source.skeleton))
            j = source.skeleton.names.index(name)
            got = np.array(p.posture["rotations"][name])
            assert np.degrees(angle_between(got, m.rotations[origin["frame"], j])) < 1e-3
        m = files.setdefault(p.nearest["file"], match_skeleton(load_motion(p.nearest["file"]), source.skeleton))
        assert p.nearest["distance_deg"] >= 0


@pytest.mark.parametrize("fallback", ["slerp", "hold"])
def test_fallbacks_keep_the_tempo(fallback, tmp_path):
    order = list(np.random.default_rng(2).permutation(71))
    out = smoothed(record_of(CMU_LEAD, order, tmp_path / "r.json"), tmp_path / "s.json", [CMU_FOLLOW],
                   "--fallback", fallback, "--max-bridge", "1")
    flagged = [p for p in out.postures if p.abrupt is not None]
    assert flagged and all(p.abrupt.fallback == fallback for p in flagged)
    source = load_motion(CMU_LEAD)
    steps = int(round(np.median(np.diff(out.source.keyframe_frames))))
    assert len(render(source, out)) == (len(out.postures) - 1) * steps + 1
    assert played(source, out).beats[1:].sum() == len(out.postures) - 1
