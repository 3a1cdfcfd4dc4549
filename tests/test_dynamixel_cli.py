"""`chaoperform scan`, `emulate` and `calibrate` against the emulated Dynamixel bus."""

from __future__ import annotations

import io
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from chaoperform.buses.emulators.dynamixel import dynamixel_bus
from chaoperform.cli import main
from chaoperform.figure.definition import load_figure

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals need a POSIX system")
REPO = Path(__file__).resolve().parents[1]


def test_scan_json_lists_id_and_model(capsys):
    with dynamixel_bus([(3, "XM430-W350"), (7, "XL430-W250")]) as emu:
        assert main(["scan", "--bus", "dynamixel", "--port", emu.port, "--ids", "1-9", "--json",
                     "--timeout", "50"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert [(s["id"], s["model"], s["model_name"]) for s in found] == [(3, 1020, "XM430-W350"),
                                                                       (7, 1060, "XL430-W250")]


def test_scan_finds_factory_new_servos_at_any_baud(capsys):
    with dynamixel_bus([(1, "XM430-W350")], baud=57600) as emu:        # X series ship at 57600
        scan = ["scan", "--bus", "dynamixel", "--port", emu.port, "--ids", "1-2", "--json", "--timeout", "50"]
        assert main(scan) == 0
        assert json.loads(capsys.readouterr().out) == []                  # nobody hears 1 Mbps
        assert main([*scan, "--baud", "all"]) == 0
    assert [(s["id"], s["baud"]) for s in json.loads(capsys.readouterr().out)] == [(1, 57600)]


def test_scan_of_a_missing_port_is_one_line(capsys):
    assert main(["scan", "--bus", "dynamixel", "--port", "/dev/no-such-adapter", "--ids", "1"]) == 1
    err = capsys.readouterr().err
    assert "PortLost" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_emulate_prints_its_port_serves_the_figure_and_records(tmp_path):
    record = tmp_path / "bus.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "chaoperform", "emulate", "dynamixel", "--figure", "marionette",
                             "--fault", "drop:20", "--record", str(record)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/")
        scan = ["scan", "--bus", "dynamixel", "--port", port, "--ids", "1-21", "--json", "--timeout", "200"]
        out = subprocess.run([sys.executable, "-m", "chaoperform", *scan], capture_output=True, text=True,
                             timeout=60, cwd=REPO)
        assert [s["id"] for s in json.loads(out.stdout)] == list(range(1, 20)), out.stderr + record.read_text()[:1500]
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    events = [json.loads(line) for line in record.read_text().splitlines()]
    assert sum(e.get("instruction") == "PING" for e in events) == 21
    assert events[0]["event"] == "fault" and events[0]["kind"] == "drop"


def test_emulate_needs_a_figure_or_ids(capsys):
    assert main(["emulate", "dynamixel"]) == 2
    assert "--figure" in capsys.readouterr().err


@pytest.fixture
def figure_copy(tmp_path):
    """The marionette figure in a scratch folder, so its calibration file lands there."""
    (tmp_path / "robots").mkdir()
    shutil.copy(REPO / "robots" / "marionette.toml", tmp_path / "robots")
    shutil.copytree(REPO / "mjcf", tmp_path / "mjcf")
    return tmp_path / "robots" / "marionette.toml"


class Script:
    """stdin for an in-process command: lines written by the test while the command runs."""

    def __init__(self, monkeypatch) -> None:
        read, self._write = os.pipe()
        monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(os.fdopen(read, "rb")))

    def line(self, text: str = "") -> None:
        os.write(self._write, (text + "\n").encode())


def sync_reads(emu) -> int:
    return sum(e.get("instruction") == "SYNC_READ" for e in emu.events)


def wait_reads(emu, more: int = 2) -> None:
    target = sync_reads(emu) + more
    deadline = time.monotonic() + 10
    while sync_reads(emu) < target:
        assert time.monotonic() < deadline
        time.sleep(0.005)


def test_calibrate_measures_zero_range_and_is_applied_on_load(figure_copy, monkeypatch):
    figure = load_figure(figure_copy)
    servos = [(s.id, s.model) for s in figure.servos]
    zero = {s.id: 2048 + 5 * s.id for s in figure.servos}             # the horns sit a little off
    with dynamixel_bus(servos) as emu:
        for servo_id, ticks in zero.items():
            emu.move(servo_id, ticks)
        emu.servos[1].set("Torque_Enable", 1)
        script = Script(monkeypatch)
        script.line()                                                 # zero pose: Enter at once
        result: list[int] = []
        worker = threading.Thread(target=lambda: result.append(main(
            ["calibrate", str(figure_copy), "--port", emu.port, "--yes", "--flip", "l_el", "--rate", "200"])))
        worker.start()
        wait_reads(emu, 2)                                            # zero read + the measuring loop
        emu.move(5, zero[5] - 600)                                    # r_el through part of its range
        wait_reads(emu)
        emu.move(5, zero[5] + 900)
        wait_reads(emu)
        script.line()                                                 # end of the range sweep
        worker.join(timeout=20)
        assert result == [0]
        assert emu.servos[1].get("Torque_Enable") == 0                # torque went off first
    calibrated = load_figure(figure_copy)
    assert calibrated.calibration_path == figure_copy.with_name("marionette.calibration.toml")
    r_el, l_el = calibrated.servos[calibrated.index("r_el")], calibrated.servos[calibrated.index("l_el")]
    assert r_el.zero_offset == zero[5] and l_el.zero_offset == zero[6]
    assert l_el.sign == -figure.servos[figure.index("l_el")].sign
    original = figure.servos[figure.index("r_el")]
    assert r_el.lower == pytest.approx(max(original.lower, -600 * 2 * math.pi / 4096), abs=1e-4)
    assert r_el.upper == pytest.approx(min(original.upper, 900 * 2 * math.pi / 4096), abs=1e-4)
    unmoved = calibrated.servos[calibrated.index("r_knee")]
    assert (unmoved.lower, unmoved.upper) == (figure.servos[figure.index("r_knee")].lower,
                                              figure.servos[figure.index("r_knee")].upper)


def test_calibrate_detects_a_reversed_servo(figure_copy, monkeypatch):
    figure = load_figure(figure_copy)
    with dynamixel_bus([(s.id, s.model) for s in figure.servos]) as emu:
        script = Script(monkeypatch)
        script.line()                                                 # zero pose
        script.line()                                                 # no range sweep
        result: list[int] = []
        worker = threading.Thread(target=lambda: result.append(main(
            ["calibrate", str(figure_copy), "--port", emu.port, "--yes", "--servos", "r_el", "--detect-direction"])))
        worker.start()
        wait_reads(emu, 1)                                            # the zero pose is read
        emu.move(5, 2048 - 300)                                       # "positive" makes the ticks fall
        script.line()
        worker.join(timeout=20)
        assert result == [0]
    r_el = load_figure(figure_copy).servos[figure.index("r_el")]
    assert r_el.sign == -figure.servos[figure.index("r_el")].sign
