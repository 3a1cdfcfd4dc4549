"""One figure's panel of the console: a JSON-ready snapshot of a running show, read from the runtime.

`Panel.snapshot()` runs on the console's thread (10 times a second) and only reads what the runtime already
keeps for the terminal display: phase and clock, the driver's status, pacer lateness, the bus worker's last
servo states, the monitor's limits and level, gate counts, the cue log and the last gated setpoint (drawn by
`FigureView`). It never calls into the control loop and never waits on it. An ensemble conductor can feed
the console one Panel per figure (see `chaoperform.console.server.ConsoleServer`).
"""

from __future__ import annotations

import math

import numpy as np

from chaoperform.console.view import FigureView
from chaoperform.live.monitor import LEVELS, STAGES
from chaoperform.live.runtime import Runtime

LATENESS_WINDOW = 1000      # ticks the lateness percentiles cover (10 s at 100 Hz)
CUE_LOG = 12                # cue log entries in a snapshot (the runtime keeps as many)


def _number(value: object, digits: int = 3) -> float | None:
    """A finite float rounded for the page, or None (JSON has no NaN)."""
    if value is None or isinstance(value, bool):
        return None
    number = float(value)
    return round(number, digits) if math.isfinite(number) else None


def _stage(limits: dict[str, float], quantity: str, value: float | None) -> str:
    """The monitor level a single reading of one servo reaches ("ok", "warn", "slow" or "stop")."""
    if value is None:
        return "ok"
    reached = [stage for stage in STAGES if value >= limits[f"{quantity}_{stage}"]]
    return reached[-1] if reached else "ok"


class Panel:
    """The console's view of one runtime (one figure)."""

    def __init__(self, name: str, runtime: Runtime) -> None:
        self.name = name
        self.runtime = runtime
        self.view = FigureView(runtime.figure)
        figure = runtime.figure
        self.servos = [{"id": int(s.id), "name": s.name, "lower": _number(s.lower), "upper": _number(s.upper)}
                       for s in figure.servos]

    def describe(self) -> dict:
        """What does not change during the show: figure, servos with limits, geoms to draw."""
        return {"name": self.name, "figure": self.runtime.figure.name, "servos": self.servos,
                "shapes": self.view.shapes()}

    def snapshot(self) -> dict:
        r = self.runtime
        d = r.driver.status()
        late = r.pacer.stats(window=LATENESS_WINDOW)
        kept = r.keep[-1] if r.keep else None
        angles = np.asarray(kept[1] if kept is not None else r.gate.last.angles, dtype=float)
        return {
            "name": self.name, "phase": r.phase, "t": _number(r.t), "tick": r.tick,
            "piece": d.get("piece"), "keyframe": d.get("keyframe"), "heading_for": d.get("heading_for"),
            "inserted": bool(kept[2]) if kept is not None else False,
            "tempo": _number(d.get("tempo")), "tempo_unit": d.get("tempo_unit", ""), "derate": _number(d.get("derate")),
            "system": d.get("system"), "mode": d.get("mode"),
            "lateness": {"p50_us": _number(late["p50_us"], 1), "p99_us": _number(late["p99_us"], 1),
                         "max_us": _number(late["max_us"], 1), "missed": int(late["missed"]),
                         "ticks": int(late["ticks"])},
            "monitor": {"level": r.monitor.level, "reasons": list(r.monitor.reasons[:4])},
            "interventions": dict(r.gate.counts), "fault": r.fault, "stop_reason": r.stop_reason,
            "refused": r.board.refused, "final_note": r.final_note if r.final_state else "",
            "servos": self._servos(), "cues": self._cues(),
            "angles": [_number(a, 4) for a in angles], "pose": self.view.pose(angles),
        }

    def _servos(self) -> list[dict]:
        """Per servo: temperature (°C), smoothed |load| (fraction), position (rad), faults and monitor level."""
        r = self.runtime
        limits, states = r.monitor.limits, dict(r.worker.states)
        ids = [info["id"] for info in self.servos]
        if not all(i in states for i in ids):
            return [{"id": i, "level": "ok"} for i in ids]
        positions = r.figure.from_ticks(np.array([states[i].position for i in ids]))
        out = []
        for sid, position in zip(ids, positions):
            state = states[sid]
            load = r.monitor.load.get(sid, None if state.load is None else abs(float(state.load)))
            level = max(_stage(limits, "temperature", state.temperature), _stage(limits, "load", load),
                        "stop" if state.hardware_error else "ok", key=LEVELS.index)
            out.append({"id": sid, "temperature": _number(state.temperature, 1), "load": _number(load),
                        "position": _number(position), "faults": list(state.hardware_error_names), "level": level})
        return out

    def _cues(self) -> list[dict]:
        return [{"t": _number(t), "cue": what, "source": source, "note": note or ""}
                for t, what, source, note in list(self.runtime.cue_log)[-CUE_LOG:]]
