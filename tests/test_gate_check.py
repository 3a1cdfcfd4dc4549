"""`chaoperform check` on the real CMU salsa piece and a variation of it: violations before and after the gate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from chaoperform.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "cmu_salsa"
SALSA = DATA / "60_02_scaled.bvh"


def _json(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_check_source_json(capsys):
    rep = _json(capsys, ["check", "marionette", str(SALSA), "--keyframes", "4", "--json"])
    assert rep["keyframes"] == 71 and rep["inserted"] == 0
    assert rep["tempo_kpm"] == pytest.approx(240.0, rel=0.01)  # 4 keyframes per second
    stages = rep["stages"]
    before, planned, gated = stages["keyframes"], stages["planned"], stages["gated"]
    assert before["frames"] == 71
    # real salsa arms reach past the marionette's shoulder-roll range (the retargeter clamps them onto the
    # servo limit, inside the gate's margin) and its right arm crosses the torso
    assert before["limit_frames"] > 10 and before["collision_frames"] > 0
    assert {j["joint"] for j in before["joints"]} >= {"l_sho_roll", "r_sho_roll"}
    assert planned["limit_frames"] == 0  # the planner aims inside the margin ...
    assert planned["collision_frames"] > before["collision_frames"]  # ... but passes through the torso
    assert 1000 < gated["frames"] <= planned["frames"]  # a collision hold skips to the next safe keyframe
    assert gated["limit_frames"] == gated["collision_frames"] == gated["invalid_frames"] == 0
    assert rep["interventions"]["collision"] > 0 and "limit" not in rep["interventions"]
    listed = rep["violating_keyframes"]
    assert len(listed) == before["frames"] - before["ok_frames"]
    assert all(v["joints"] or v["contacts"] for v in listed)


def test_check_record_and_table(tmp_path, capsys):
    record = tmp_path / "v.json"
    assert main(["vary", str(SALSA), "--out", str(record), "--faithful-for", "5"]) == 0
    capsys.readouterr()
    rep = _json(capsys, ["check", "marionette", str(record), "--json"])
    source = _json(capsys, ["check", "marionette", str(SALSA), "--keyframes", "auto", "--json"])
    assert rep["keyframes"] == json.loads(record.read_text())["parameters"]["length"]
    assert rep["stages"]["gated"]["ok_frames"] == rep["stages"]["gated"]["frames"]
    assert rep["tempo_kpm"] == pytest.approx(source["tempo_kpm"], rel=0.05)  # the piece's own pace
    assert main(["check", "marionette", str(record), "--frames", "3"]) == 0
    out = capsys.readouterr().out
    assert "violations" in out and "keyframes" in out and "gate interventions" in out


def test_check_bad_input_is_one_line(tmp_path, capsys):
    assert main(["check", "marionette", str(tmp_path / "missing.bvh")]) == 2
    assert main(["check", "no_such_figure", str(SALSA)]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something else"}')
    assert main(["check", "marionette", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(line.startswith("chaoperform: error:") for line in err)


def test_check_smoothed_record_plays_stored_postures_and_skips_discarded(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CHAOPERFORM_CACHE", str(tmp_path / "cache"))
    varied, smoothed = tmp_path / "v.json", tmp_path / "s.json"
    assert main(["vary", str(SALSA), "--out", str(varied), "--keyframes", "4"]) == 0
    # the keyframes in a seeded random order: the calibrated legality accepts most moves of a Lorenz variation
    # of these takes, so jumps to bridge are made on purpose
    raw = json.loads(varied.read_text())
    order = np.random.default_rng(1).permutation(len(raw["source"]["keyframe_frames"]))
    raw["postures"] = [{"source_index": int(i), "cell": int(i)} for i in order]
    varied.write_text(json.dumps(raw))
    assert main(["smooth", str(varied), "--corpus", str(DATA), "--method", "jointwise", "--out", str(smoothed)]) == 0
    capsys.readouterr()
    record = json.loads(smoothed.read_text())
    inserted = [i for i, p in enumerate(record["postures"]) if p.get("inserted")]
    assert inserted and all("posture" in record["postures"][i] for i in inserted)
    rep = _json(capsys, ["check", "marionette", str(smoothed), "--json"])
    assert rep["keyframes"] == len(record["postures"]) and rep["inserted"] == len(inserted)
    assert rep["stages"]["gated"]["ok_frames"] == rep["stages"]["gated"]["frames"]
    record["postures"][inserted[0]]["status"] = "discarded"
    smoothed.write_text(json.dumps(record))
    edited = _json(capsys, ["check", "marionette", str(smoothed), "--json"])
    assert edited["keyframes"] == rep["keyframes"] - 1 and edited["inserted"] == rep["inserted"] - 1
