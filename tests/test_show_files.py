"""Show files: the bundled shows load; every bad key or value is one line naming it (exit 2 from the CLI)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from chaoperform.errors import InputError
from chaoperform.ensemble.spec import is_ensemble, load_ensemble
from chaoperform.show import load_show
from tests.conftest import REPO

SHOWS = sorted((REPO / "shows").glob("*.toml"))

GOOD = """
[show]
figure = "marionette"
duration = 5
[pieces.pdb]
source = "{piece}"
keyframes = "all"
"""


def test_bundled_shows_load():
    names = {p.stem for p in SHOWS}
    assert {"demo", "salsa", "port_de_bras", "hexapod"} <= names
    for path in SHOWS:
        show = load_ensemble(path).show if is_ensemble(path) else load_show(path)
        assert show.pieces and show.opening in show.pieces
        for piece in show.pieces.values():
            assert piece.source.is_file() and piece.attribution
    demo = load_show(REPO / "shows" / "demo.toml")
    assert demo.bus.backend == "sim" and demo.figure == "marionette" and 5 <= demo.duration <= 15
    assert demo.preview is not None and demo.preview.suffix == ".mp4"
    salsa = load_show(REPO / "shows" / "salsa.toml")
    assert salsa.duration is None and set(salsa.pieces) == {"lead", "follow"}
    assert salsa.tempo.to_kpm(180) == 90 and salsa.midi.notes[41] == "piece follow" and salsa.midi.cc[1] == "tempo"


def write(tmp_path, text: str):
    piece = (REPO / "shows" / "pieces" / "port_de_bras.poses.json").as_posix()
    path = tmp_path / "show.toml"
    path.write_text(GOOD.format(piece=piece) + text)
    return path


@pytest.mark.parametrize("extra, field, words", [
    ("[show2]\n", "show2", "unknown key"),
    ("[tempo]\nkeyframes_per_minut = 30\n", "tempo.keyframes_per_minut", "unknown key"),
    ("[tempo]\nkeyframes_per_minute = -3\n", "tempo.keyframes_per_minute", ">= 0.1"),
    ("[tempo]\nkeyframes_per_minute = 30\nbpm = 120\n", "tempo.bpm", "not both"),
    ("[tempo]\nkeyframes_per_minute = 30\nrange = [40.0, 90.0]\n", "tempo.range", "contain"),
    ("[bus]\nbackend = \"usb\"\n", "bus.backend", "one of"),
    ("[bus]\nbaud = \"fast\"\n", "bus.baud", "integer"),
    ("[control]\nrate_hz = 5\n", "control.rate_hz", ">= 10"),
    ("[control]\nrealtime = 1\n", "control.realtime", "true or false"),
    ("[variation]\nsystem = \"chua\"\n", "variation.system", "unknown system"),
    ("[variation]\nparams = { sigmaa = 3.0 }\n", "variation.params", "no parameter"),
    ("[variation]\nperturbation = 0.1\nfaithful_for = 4\n", "variation.faithful_for", "not both"),
    ("[safety]\nsoft_start_speed = 1.5\n", "safety.soft_start_speed", "<= 1"),
    ("[osc]\nport = 70000\n", "osc.port", "<= 65535"),
    ("[midi]\nnotes = { 200 = \"hold\" }\n", "midi.notes.200", "0..127"),
    ("[midi]\nnotes = { 60 = \"jump\" }\n", "midi.notes.60", "one of"),
    ("[midi]\nnotes = { 60 = \"piece nowhere\" }\n", "midi.notes.60", "not a piece"),
    ("[midi]\ncc = { 1 = \"hold\" }\n", "midi.cc.1", "one of"),
])
def test_bad_values_name_the_key(tmp_path, extra, field, words):
    with pytest.raises(InputError) as err:
        load_show(write(tmp_path, extra))
    assert err.value.field == field
    assert words in err.value.message


def test_bad_show_header_values(tmp_path):
    path = tmp_path / "show.toml"
    path.write_text('[show]\nduration = -1\n[pieces.a]\nsource = "missing.bvh"\n')
    with pytest.raises(InputError) as err:
        load_show(path)
    assert err.value.field == "show.duration"
    path.write_text('[pieces.a]\nsource = "missing.bvh"\n')
    with pytest.raises(InputError) as err:
        load_show(path)
    assert err.value.field == "pieces.a.source" and "relative to the show file" in err.value.message
    path.write_text("[show]\ntitle = 'x'\n")
    with pytest.raises(InputError) as err:
        load_show(path)
    assert err.value.field == "pieces"
    path.write_text("[show\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_show(path)


def test_cli_reports_one_line_and_exit_2(tmp_path):
    path = write(tmp_path, "[tempo]\nbmp = 120\n")
    proc = subprocess.run([sys.executable, "-m", "chaoperform", "perform", str(path)], capture_output=True,
                          text=True, cwd=REPO, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "tempo.bmp" in lines[0] and "Traceback" not in proc.stderr
