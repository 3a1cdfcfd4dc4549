"""Bad input from a file or the command line: one line naming the file and field, exit code 2, no traceback,
no hang, and no output file written or clobbered. The loaders are fuzzed from the bundled files."""

from __future__ import annotations

import errno
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaoperform import record as variation
from chaoperform.cli import main
from chaoperform.errors import InputError
from chaoperform.figure.definition import load_figure
from chaoperform.motion.poses import read_poses
from chaoperform.outputs import Outputs
from chaoperform.show import load_show

REPO = Path(__file__).resolve().parents[1]
PIECE = REPO / "shows" / "pieces" / "port_de_bras.poses.json"
DEMO = REPO / "shows" / "demo.toml"
MARIONETTE = REPO / "robots" / "marionette.toml"
GOOD = "a good file from an earlier run\n"
FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                          HealthCheck.too_slow])


def refused(capsys, argv: list[str], *says: str) -> str:
    """Run the CLI; assert exit 2 and one stderr line that names every one of ``says``."""
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for word in says:
        assert str(word) in err, err
    return err


@pytest.fixture
def good(tmp_path) -> Path:
    """An output file from an earlier, successful run that a failing run must leave alone."""
    path = tmp_path / "ok.json"
    path.write_text(GOOD)
    return path


# --- TOML writing for the fuzzed files (tomllib only reads) ----------------------------------------------
def toml_string(text: str) -> str:
    """A TOML basic string: JSON's escapes, but astral characters raw (TOML has no surrogate escapes)."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{toml_string(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_text(data: dict) -> str:
    lines = [f"{toml_string(k)} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for key, table in data.items():
        if isinstance(table, dict):
            lines.append(f"[{toml_string(key)}]")
            lines += [f"{toml_string(k)} = {toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


# --- outputs ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("where, says", [("missing/x.json", "does not exist"), (".", "folder"),
                                         ("/dev/full", "not a regular file")])
def test_vary_out_that_cannot_be_written(tmp_path, capsys, where, says):
    out = where if where.startswith("/") else tmp_path / where
    refused(capsys, ["vary", PIECE, "--out", out], "--out", says)


def test_a_failing_second_output_leaves_the_first_untouched(tmp_path, capsys, good):
    refused(capsys, ["vary", PIECE, "--out", good, "--bvh", tmp_path / "missing" / "x.bvh"], "--bvh", "missing")
    assert good.read_text() == GOOD
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.json"]


def test_outputs_appear_together_or_not_at_all(tmp_path):
    """A full disk on the second file: neither target changes and no temporary is left behind."""
    first, second = tmp_path / "a.json", tmp_path / "b.bvh"
    first.write_text(GOOD)

    def full(path: Path) -> None:
        path.write_text("half")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(InputError, match="b.bvh: --bvh: cannot write: No space left"):
        with Outputs(("--out", first), ("--bvh", second)) as outputs:
            outputs.write("--out", lambda path: path.write_text("new record"))
            outputs.write("--bvh", full)
    assert first.read_text() == GOOD and not second.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]
    with Outputs(("--out", first), ("--bvh", second)) as outputs:
        outputs.write("--out", lambda path: path.write_text("new record"))
        outputs.write("--bvh", lambda path: path.write_text("motion"))
    assert first.read_text() == "new record" and second.read_text() == "motion"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.bvh"]


def test_same_file_for_two_outputs(capsys, good):
    refused(capsys, ["vary", PIECE, "--out", good, "--bvh", good], "--bvh", "also the --out")
    assert good.read_text() == GOOD


def test_smooth_and_plot_write_nothing_into_a_missing_folder(tmp_path, capsys, good):
    record = tmp_path / "v.json"
    assert main(["vary", str(PIECE), "--out", str(record)]) == 0
    capsys.readouterr()
    refused(capsys, ["smooth", record, "--corpus", PIECE, "--out", good, "--bvh", tmp_path / "no" / "s.bvh"], "--bvh")
    refused(capsys, ["plot-attractor", record, "--out", tmp_path / "no" / "a.png"], "--out")
    assert good.read_text() == GOOD


# --- unreadable inputs -----------------------------------------------------------------------------------
@pytest.mark.parametrize("content", [b"\x00\x01\xff\xfe\x80 binary", b'title = "\xff\xfe"\n'])
def test_show_file_that_is_garbage(tmp_path, capsys, content):
    show = tmp_path / "bad.toml"
    show.write_bytes(content)
    refused(capsys, ["perform", show], "bad.toml")


def test_inputs_that_are_folders(tmp_path, capsys, good):
    folder = tmp_path / "x.poses.json"
    folder.mkdir()
    refused(capsys, ["vary", folder, "--out", good], "x.poses.json", "folder")
    (tmp_path / "s.toml").mkdir()
    refused(capsys, ["perform", tmp_path / "s.toml"], "s.toml", "folder")
    (tmp_path / "f.toml").mkdir()
    refused(capsys, ["check", tmp_path / "f.toml", PIECE], "f.toml", "folder")
    assert good.read_text() == GOOD


def test_piece_of_binary_garbage(tmp_path, capsys, good):
    piece = tmp_path / "junk.poses.json"
    piece.write_bytes(b"\xff\xfe\x00garbage")
    refused(capsys, ["vary", piece, "--out", good], "junk.poses.json")
    assert good.read_text() == GOOD


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their permissions")
def test_piece_without_read_permission(tmp_path, capsys, good):
    piece = tmp_path / "locked.poses.json"
    piece.write_text(PIECE.read_text())
    piece.chmod(0)
    refused(capsys, ["vary", piece, "--out", good], "locked.poses.json")


# --- CLI values ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, field", [
    (["check", "marionette", PIECE, "--rate", "0"], "--rate"),
    (["check", "marionette", PIECE, "--rate", "1e9"], "--rate"),
    (["check", "marionette", PIECE, "--rate", "nan"], "--rate"),
    (["check", "marionette", PIECE, "--tempo", "nan"], "--tempo"),
    (["check", "marionette", PIECE, "--tempo", "-5"], "--tempo"),
    (["check", "marionette", PIECE, "--tempo", "1e-300"], "--tempo"),
    (["check", "marionette", PIECE, "--tempo", "inf"], "--tempo"),
    (["check", "marionette", PIECE, "--tempo", "0.2", "--rate", "1000"], "--tempo"),  # 3.3e6 setpoints
    (["check", "marionette", REPO / "data" / "cmu_salsa" / "60_02_scaled.bvh", "--keyframes", "1e9"], "--keyframes"),
    (["check", "marionette", PIECE, "--frames", "-1"], "--frames"),
    (["preview", PIECE, "--out", "x.png", "--width", "1000000"], "--width"),
    (["preview", PIECE, "--out", "x.png", "--fps", "nan"], "--fps"),
    (["perform", DEMO, "--osc-port", "-1"], "--osc-port"),
    (["perform", DEMO, "--osc-port", "70000"], "--osc-port"),
    (["perform", DEMO, "--osc-port", "12.5"], "--osc-port"),
    (["perform", DEMO, "--duration", "inf"], "--duration"),
    (["perform", DEMO, "--duration", "nan"], "--duration"),
    (["perform", DEMO, "--duration", "-1"], "--duration"),
    (["perform", DEMO, "--duration", "1e9"], "--duration"),
    (["perform", DEMO, "--baud", "0"], "--baud"),
    (["perform", DEMO, "--log", "/dev/full"], "--log"),
    (["replay", "missing.jsonl", "--osc-port", "70000"], "--osc-port"),
    (["vary", PIECE, "--transient", "10000000000"], "--transient"),
    (["vary", PIECE, "--transient", "1e10"], "--transient"),
    (["vary", PIECE, "--skip", "-1"], "--skip"),
    (["vary", PIECE, "--step", "inf"], "--step"),
    (["vary", PIECE, "--seed", "-1"], "--seed"),
    (["vary", PIECE, "--length", "1000000000000"], "--length"),
    (["vary", PIECE, "--length", "1000000", "--skip", "1000"], "--length"),  # 1e9 RK4 steps
    (["vary", PIECE, "--faithful-for", "nan"], "--faithful-for"),
])
def test_out_of_range_options(tmp_path, capsys, good, argv, field):
    if argv[0] in ("vary",):
        argv = [*argv, "--out", good]
    if argv[0] == "perform":
        argv = [*argv, "--no-preview", *([] if "--log" in argv else ["--log", tmp_path / "l.jsonl"])]
    refused(capsys, argv, field)
    assert good.read_text() == GOOD


def test_one_line_as_a_whole_process(tmp_path, good):
    """The same through `python -m chaoperform`: nothing on stdout, one line on stderr, exit 2."""
    run = subprocess.run([sys.executable, "-m", "chaoperform", "vary", str(PIECE), "--out", str(good),
                          "--bvh", str(tmp_path / "missing" / "x.bvh")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr.count("\n") == 1 and "x.bvh" in run.stderr and "--bvh" in run.stderr
    assert good.read_text() == GOOD


# --- figure files ----------------------------------------------------------------------------------------
def figure_data() -> dict:
    data = tomllib.loads(MARIONETTE.read_text())
    data["mjcf"] = str((MARIONETTE.parent / data["mjcf"]).resolve())
    data["mjcf_free"] = str((MARIONETTE.parent / data["mjcf_free"]).resolve())
    return data


def write_figure(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "fig.toml"
    path.write_text(toml_text(data))
    return path


@pytest.mark.parametrize("change, field", [
    (lambda d: d["servo"][0].update(id=253), "servo.r_sho_pitch.id"),
    (lambda d: d["servo"][0].update(id=254), "servo.r_sho_pitch.id"),
    (lambda d: d["servo"][0].update(id=-1), "servo.r_sho_pitch.id"),
    (lambda d: d["servo_defaults"].update(ticks_per_rev=1_000_000, zero_offset=500_000), "ticks_per_rev"),
    (lambda d: d["servo"][2].update(model="XM430-W999"), "servo.r_sho_roll.model"),
    (lambda d: d["servo_defaults"].update(model="STS3215"), "model"),
    (lambda d: d["bus"].update(model="XM430-W999"), "bus.model"),
    (lambda d: d["bus"].update(baud=0), "bus.baud"),
    (lambda d: d["safety"].update(stale_timeout=0.0), "safety.stale_timeout"),
    (lambda d: d["safety"].update(stale_timeout=1e9), "safety.stale_timeout"),
    (lambda d: d["servo_defaults"].update(max_speed=1e300), "max_speed"),
    (lambda d: d["servo"][1].update(id=[1, 2]), "servo.l_sho_pitch.id"),
    (lambda d: d["servo_defaults"].update(sign=True), "sign"),
])
def test_bad_figure_fields(tmp_path, capsys, change, field):
    data = figure_data()
    change(data)
    refused(capsys, ["check", write_figure(tmp_path, data), PIECE], "fig.toml", field)


# --- show files ------------------------------------------------------------------------------------------
def show_data() -> dict:
    data = tomllib.loads(DEMO.read_text())
    for piece in data["pieces"].values():
        piece["source"] = str((DEMO.parent / piece["source"]).resolve())
    return data


@pytest.mark.parametrize("section, key, value", [
    ("safety", "stale_timeout", 0.0),
    ("safety", "stale_timeout", 1e9),
    ("safety", "rearm_window", 1e12),
    ("safety", "temperature_stop", 1e308),
    ("variation", "transient", 10_000_000_000),
    ("variation", "skip", 10**30),
    ("variation", "step", math.inf),
    ("show", "duration", math.inf),
    ("show", "duration", 1e9),
    ("osc", "port", 70000),
    ("control", "rate_hz", 1e9),
    ("tempo", "keyframes_per_minute", 1e308),
    ("tempo", "keyframes_per_minute", [60]),
    ("bus", "baud", 0),
    ("show", "figure", {"name": "marionette"}),
])
def test_bad_show_fields(tmp_path, capsys, section, key, value):
    data = show_data()
    data.setdefault(section, {})[key] = value
    show = tmp_path / "s.toml"
    show.write_text(toml_text(data))
    refused(capsys, ["perform", show, "--no-preview", "--log", tmp_path / "l.jsonl"], "s.toml", f"{section}.{key}")


def test_a_diverging_step_names_variation_step(tmp_path, capsys):
    data = show_data()
    data["variation"]["step"] = 0.9
    show = tmp_path / "s.toml"
    show.write_text(toml_text(data))
    err = refused(capsys, ["perform", show, "--no-preview", "--log", tmp_path / "l.jsonl"], "s.toml", "variation.step")
    assert "--" not in err.split("error:", 1)[1]


def test_log_that_cannot_be_written(tmp_path, capsys):
    data = show_data()
    data["show"]["log"] = str(tmp_path)
    show = tmp_path / "s.toml"
    show.write_text(toml_text(data))
    refused(capsys, ["perform", show, "--no-preview"], "show.log", "folder")


# --- .poses.json -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("quaternion", [[1e308, 0, 0, 0], [1e308, 1e308, 0, 0], [1e-300, 0, 0, 0], [0, 0, 0, 0]])
def test_quaternion_far_from_unit_is_refused(tmp_path, capsys, good, quaternion):
    doc = json.loads(PIECE.read_text())
    joint = doc["skeleton"][1]["name"]
    doc["postures"][0]["rotations"][joint] = quaternion
    piece = tmp_path / "q.poses.json"
    piece.write_text(json.dumps(doc))
    refused(capsys, ["vary", piece, "--out", good], "q.poses.json", f"postures[0].rotations.{joint}")
    assert good.read_text() == GOOD


# --- fuzzing the loaders from real files -----------------------------------------------------------------
JUNK = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=6),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=5,
)


@st.composite
def mutated(draw, document):
    """``document`` with one place (chosen by walking down) replaced by junk, deleted, or given an unknown key."""
    doc = json.loads(json.dumps(document))
    node = doc
    while True:
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        if not keys:
            break
        key = draw(st.sampled_from(keys))
        child = node[key]
        if isinstance(child, (dict, list)) and child and draw(st.booleans()):
            node = child
            continue
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            node[key] = draw(JUNK)
        elif action == "delete":
            del node[key]
        elif isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=6))] = draw(JUNK)
        else:
            node.append(draw(JUNK))
        break
    return doc


def without_none(value):
    """TOML has no null: drop None values (the mutation then is a deletion)."""
    if isinstance(value, dict):
        return {k: without_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list):
        return [without_none(v) for v in value if v is not None]
    return value


def accepted_or_refused(load) -> None:
    try:
        load()
    except InputError as err:
        assert "\n" not in str(err)


@FUZZ
@given(doc=mutated(show_data()))
def test_fuzzed_show_files(tmp_path, doc):
    path = tmp_path / "fuzz.toml"
    path.write_text(toml_text(without_none(doc)))
    accepted_or_refused(lambda: load_show(path))


@FUZZ
@given(doc=mutated(figure_data()))
def test_fuzzed_figure_files(tmp_path, doc):
    path = tmp_path / "fuzz.toml"
    path.write_text(toml_text(without_none(doc)))
    accepted_or_refused(lambda: load_figure(path))


@FUZZ
@given(doc=mutated(json.loads(PIECE.read_text())))
def test_fuzzed_poses_files(tmp_path, doc):
    path = tmp_path / "fuzz.poses.json"
    path.write_text(json.dumps(doc))
    accepted_or_refused(lambda: read_poses(path))


@pytest.fixture(scope="module")
def record_doc(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("record") / "v.json"
    assert main(["vary", str(PIECE), "--out", str(out)]) == 0
    return json.loads(out.read_text())


def test_fuzzed_records(tmp_path, record_doc):
    @FUZZ
    @given(doc=mutated(record_doc))
    def check(doc):
        path = tmp_path / "fuzz.json"
        path.write_text(json.dumps(doc))
        accepted_or_refused(lambda: variation.load(path))

    check()
