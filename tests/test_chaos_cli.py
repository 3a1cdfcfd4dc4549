"""`chaoperform vary`, `analyze` and `plot-attractor` on the CMU salsa piece, and their bad-input errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from chaoperform.chaos.coverage import covering_skip
from chaoperform.chaos.metrics import first_divergence
from chaoperform.chaos.partition import displaced
from chaoperform import record as variation
from chaoperform.chaos.systems import get_system
from chaoperform.cli import main
from chaoperform.motion.io import load_motion
from chaoperform.motion.quaternion import angle_between
from tests.conftest import CMU_LEAD, PORT_DE_BRAS

SALSA = str(CMU_LEAD)


def test_perturb_zero_reproduces_the_source_record_and_bvh(tmp_path, cmu_motion, capsys):
    out, bvh = tmp_path / "v.json", tmp_path / "v.bvh"
    assert main(["vary", SALSA, "--keyframes", "all", "--perturb", "0", "--out", str(out), "--bvh", str(bvh)]) == 0
    assert "2101 postures" in capsys.readouterr().out
    record = variation.load(out)
    assert record.source_indices() == list(range(2101))
    assert record.source.keyframe_frames == list(range(2101)) and record.parameters.perturbation == 0.0
    played = load_motion(bvh)
    assert len(played) == 2101 and played.frame_time == pytest.approx(cmu_motion.frame_time)
    assert angle_between(played.rotations, cmu_motion.rotations).max() < 1e-6
    assert np.abs(played.root_positions - cmu_motion.root_positions).max() < 1e-6


def test_default_variation_of_key_postures(tmp_path, cmu_motion):
    out, bvh = tmp_path / "v.json", tmp_path / "v.bvh"
    assert main(["vary", SALSA, "--length", "100", "--out", str(out), "--bvh", str(bvh)]) == 0
    record = variation.load(out)
    p = record.parameters
    frames = record.source.keyframe_frames
    n = len(frames)
    assert record.source.keyframes == "auto" and 20 < n < 60
    assert p.faithful_for == n / 4 and 0.85 < p.lyapunov < 0.95 and p.length == 100
    assert p.skip == covering_skip(n, get_system("lorenz"))
    assert p.x0_variation == displaced(np.array(p.x0), p.perturbation).tolist()
    indices = record.source_indices()
    assert p.faithful_achieved == first_divergence(indices) == record.resemblance["first_divergence"]
    assert len(indices) == 100 and indices != list(range(n)) + indices[n:]
    played = load_motion(bvh)
    steps = round(float(np.median(np.diff(frames))))
    assert len(played) == 99 * steps + 1
    # every keyframe of the variation appears in the BVH at its beat
    for beat in (0, 1, 50, 99):
        source_frame = frames[indices[beat]]
        assert angle_between(played.rotations[beat * steps], cmu_motion.rotations[source_frame]).max() < 1e-5


def test_default_amount_on_a_long_piece_stops_at_double_precision(tmp_path, capsys):
    out = tmp_path / "v.json"
    assert main(["vary", SALSA, "--keyframes", "all", "--out", str(out)]) == 0  # N/4 = 525 > ~340 trackable
    p = variation.load(out).parameters
    assert p.faithful_for == 2101 / 4 and 250 < p.faithful_achieved < 420 and p.skip == 8
    assert f"first divergence from the original {p.faithful_achieved} (asked 525.25)" in capsys.readouterr().out


def test_keyframed_piece_uses_every_posture_by_default(tmp_path):
    out = tmp_path / "v.json"
    assert main(["vary", str(PORT_DE_BRAS), "--length", "48", "--out", str(out), "--bvh", str(tmp_path / "v.bvh")]) == 0
    record = variation.load(out)
    assert record.source.keyframes == "all" and len(record.source.keyframe_frames) == 12
    indices = record.source_indices()
    assert set(indices) <= set(range(12)) and indices[12:] != list(range(12)) * 3
    assert len(load_motion(tmp_path / "v.bvh")) == 48  # one source frame per posture


def test_faithful_for_and_vector_perturbation(tmp_path):
    out = tmp_path / "v.json"
    assert main(["vary", SALSA, "--keyframes", "all", "--faithful-for", "120", "--out", str(out)]) == 0
    record = variation.load(out)
    first = first_divergence(record.source_indices())
    assert 120 / 1.2 <= first <= 120 * 1.2 and record.parameters.faithful_achieved == first
    assert main(["vary", SALSA, "--keyframes", "4", "--perturb", "0.5,-0.5,0.25", "--system", "rossler",
                 "--param", "c=5.7", "--skip", "20", "--out", str(out)]) == 0
    p = variation.load(out).parameters
    assert p.perturbation == [0.5, -0.5, 0.25] and p.x0_variation == [1.5, 0.5, 1.25]
    assert p.system == "rossler" and p.skip == 20


def test_analyze_table_and_json(tmp_path, capsys):
    out = tmp_path / "v.json"
    main(["vary", SALSA, "--keyframes", "all", "--perturb", "1e-3", "--out", str(out)])
    capsys.readouterr()
    assert main(["analyze", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    metrics = report["metrics"]
    assert report["keyframes"] == 2101 and set(metrics["2-gram"]) == {"variation", "random shuffle", "block shuffle (8)"}
    assert metrics["2-gram"]["variation"] > 0.7 > 0.01 > metrics["2-gram"]["random shuffle"]
    assert main(["analyze", str(out), "--block", "16"]) == 0
    table = capsys.readouterr().out
    assert "same position" in table and "block shuffle (16)" in table


def test_plot_attractor_from_record_and_source(tmp_path):
    out = tmp_path / "v.json"
    main(["vary", SALSA, "--keyframes", "4", "--perturb", "0.1", "--out", str(out)])
    for argv in (["plot-attractor", str(out), "--out", str(tmp_path / "r.png")],
                 ["plot-attractor", str(out), "--plane", "xz", "--out", str(tmp_path / "p.png")],
                 ["plot-attractor", SALSA, "--keyframes", "4", "--plane", "xy", "--out", str(tmp_path / "s.png")]):
        assert main(argv) == 0
        png = (tmp_path / argv[-1].rsplit("/", 1)[-1]).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


@pytest.mark.parametrize("argv, says", [
    (["vary", "missing.bvh"], "missing.bvh"),
    (["vary", SALSA, "--length", "0"], "--length"),
    (["vary", SALSA, "--length", "-3"], "--length"),
    (["vary", SALSA, "--keyframes", "0.01"], "keyframes"),
    (["vary", SALSA, "--perturb", "tiny"], "--perturb"),
    (["vary", SALSA, "--perturb", "1,2"], "--perturb"),
    (["vary", SALSA, "--system", "chua"], "--system"),
    (["vary", SALSA, "--param", "r"], "--param"),
    (["vary", SALSA, "--param", "rho=28"], "rho"),
    (["vary", SALSA, "--keyframes", "all", "--faithful-for", "5000"], "--faithful-for"),
    (["vary", SALSA, "--faithful-for", "36"], "whole piece"),
    (["vary", SALSA, "--keyframes", "all", "--faithful-for", "900"], "nearest is"),
    (["vary", SALSA, "--step", "0"], "--step"),
    (["analyze", SALSA], "60_02_scaled.bvh"),
    (["analyze", "missing.json"], "missing.json"),
    (["plot-attractor", "missing.json"], "missing.json"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, argv, says):
    if argv[0] != "analyze":
        argv = [*argv, "--out", str(tmp_path / "out.json" if argv[0] == "vary" else tmp_path / "out.png")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err


def test_bad_bvh_file_as_a_whole_process(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    run = subprocess.run([sys.executable, "-m", "chaoperform", "vary", str(bad), "--out", str(tmp_path / "v.json")],
                         capture_output=True, text=True)
    assert run.returncode == 2 and run.stderr.count("\n") == 1 and "broken.bvh" in run.stderr
    assert not (tmp_path / "v.json").exists()
