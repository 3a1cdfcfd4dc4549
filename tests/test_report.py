"""`chaoperform report LOG --out report.html`: a self-contained page of plots from a real show log; a bad log
is one line naming the file and field, exit 2, and no output file."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest
from hypothesis import given, settings, strategies as st

from chaoperform.console.report import load_report, render
from chaoperform.errors import InputError
from tests.conftest import REPO


def chaoperform(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "chaoperform", *args], cwd=REPO, capture_output=True, text=True,
                          timeout=180)


@pytest.fixture(scope="module")
def show_log(tmp_path_factory):
    """A short demo on the simulated marionette (its own log: setpoints, readings, keyframes, cues, summary)."""
    log = tmp_path_factory.mktemp("report") / "show.jsonl"
    proc = chaoperform("perform", "shows/demo.toml", "--duration", "3", "--no-osc", "--no-preview", "--log", str(log))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return log


def test_report_is_a_self_contained_page_of_plots(show_log, tmp_path):
    out = tmp_path / "report.html"
    proc = chaoperform("report", str(show_log), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    page = out.read_text(encoding="utf-8")
    titles = re.findall(r'aria-label="([^"]+)"', page)
    assert titles[:3] == ["Tick lateness", "Servo temperatures", "Servo loads (|load|)"]
    assert any(t.startswith("Gate interventions") for t in titles) and any(t.startswith("Cues") for t in titles)
    assert "Variation: keyframe index of the original" in titles
    assert not re.search(r"<script|https?://(?!www\.w3\.org/2000/svg)", page), "no scripts, nothing fetched"
    report = load_report(show_log)
    lines = [json.loads(l) for l in show_log.read_text().splitlines()]
    assert len(report.lateness) == sum(r["type"] == "setpoint" for r in lines)
    assert len(report.keyframes) == sum(r["type"] == "keyframe" for r in lines) > 2
    assert set(report.readings) == set(lines[0]["ids"])
    assert "stop" in page and "run" in page


def test_refused_cues_are_listed(show_log, tmp_path):
    lines = show_log.read_text().splitlines()
    cue = {"type": "cue", "t": 1.0, "cue": "tempo", "value": "1e6", "source": "console 127.0.0.1:1",
           "accepted": False, "note": "tempo 1e+06 outside the show's range"}
    edited = tmp_path / "edited.jsonl"
    edited.write_text("\n".join(lines[:5] + [json.dumps(cue)] + lines[5:]) + "\n")
    page = render(load_report(edited), "edited")
    assert "Refused cues" in page and "outside the show&#x27;s range" in page


@pytest.mark.parametrize("line, field", [
    ({"type": "setpoint", "t": "soon", "tick": 1, "phase": "run", "angles": None}, "angles"),
    ({"type": "reading", "t": 1.0, "servos": 3}, "servos"),
    ({"type": "reading", "t": 1.0, "servos": [{"id": 1, "temperature": "hot"}]}, "servos.temperature"),
    ({"type": "keyframe", "t": 1.0, "index": [2]}, "index"),
    ({"type": "cue", "t": None}, "t"),
])
def test_bad_log_is_one_line_exit_2_and_no_output(show_log, tmp_path, line, field):
    bad = tmp_path / "bad.jsonl"
    bad.write_text("\n".join(show_log.read_text().splitlines()[:3] + [json.dumps(line)]) + "\n")
    out = tmp_path / "out.html"
    proc = chaoperform("report", str(bad), "--out", str(out))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and str(bad) in proc.stderr and field in proc.stderr
    assert not out.exists() and not list(tmp_path.glob(".out.html*"))


def test_not_a_log(tmp_path):
    for text in ("", "not json\n{}\n", '{"type": "setpoint"}\n'):
        path = tmp_path / "x.jsonl"
        path.write_text(text)
        with pytest.raises(InputError):
            load_report(path)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.dictionaries(st.sampled_from(["type", "t", "servos", "index", "kind", "cue", "late_us"]),
                                st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5)
                                | st.lists(st.dictionaries(st.sampled_from(["id", "temperature", "load"]),
                                                           st.none() | st.floats() | st.text(max_size=3)),
                                           max_size=2), max_size=5), max_size=6))
def test_any_records_are_a_report_or_one_input_error(tmp_path_factory, records):
    path = tmp_path_factory.mktemp("fuzz") / "log.jsonl"
    header = {"type": "header", "format": "chaoperform.showlog/1", "figure": "f", "servos": ["a"], "ids": [1],
              "rate_hz": 100.0}
    path.write_text("\n".join(json.dumps(r) for r in [header, {"type": "setpoint", "t": 0.0, "angles": [0.0]},
                                                      *records]) + "\n")
    try:
        report = load_report(path)
    except InputError as err:
        assert str(path) in str(err) and "\n" not in str(err)
        return
    assert render(report, "fuzz").startswith("<!doctype html>")
