"""An ensemble's panels: one per figure, drawn from the status its node publishes to the conductor.

A `NodePanel` reads only the conductor's view of one node (`NodeView`: the last status message, and whether
the node is gone) and the conductor's cue log; the figure is drawn from the last gated setpoint the node
reported (`angles`, rad, servo order). A node that dies shows at once as phase "gone", level "stop".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from chaoperform.console.panel import CUE_LOG, FigurePanel
from chaoperform.console.servos import number

CueEntry = tuple[float, str, str, str, str]     # show time (s), cue, source, refusal reason ("" if taken), target


class NodeState(Protocol):
    """What the conductor knows of one node (`chaoperform.ensemble.conductor.NodeView`)."""

    node: str
    status: dict[str, Any]

    @property
    def phase(self) -> str: ...

    @property
    def gone(self) -> bool: ...


class NodePanel(FigurePanel):
    """One figure of an ensemble, as its node last reported it."""

    def __init__(self, name: str, figure, node: NodeState, cue_log: Sequence[CueEntry], tempo_unit: str) -> None:
        super().__init__(name, figure)
        self.node, self.cue_log, self.tempo_unit = node, cue_log, tempo_unit

    def snapshot(self) -> dict:
        s, gone = self.node.status, self.node.gone
        angles = self._angles(s.get("angles"))
        monitor = s.get("monitor") if isinstance(s.get("monitor"), dict) else {"level": "ok", "reasons": []}
        if gone:
            monitor = {"level": "stop", "reasons": [f"node {self.node.node} died"]}
        servos = [row for row in s.get("servos") or [] if isinstance(row, dict)]
        if gone or not servos:
            servos = [{"id": info["id"], "level": "stop" if gone else "ok"} for info in self.servos]
        return {
            "name": self.name, "phase": self.node.phase, "t": number(s.get("show_time")), "tick": None,
            "piece": s.get("piece"), "keyframe": s.get("keyframe"), "heading_for": None,
            "inserted": bool(s.get("inserted")), "tempo": number(s.get("tempo")), "tempo_unit": self.tempo_unit,
            "derate": number(s.get("derate", 1.0)), "system": s.get("system"), "mode": None,
            "lateness": {"p50_us": None, "p99_us": number(s.get("lateness_p99_us"), 1),
                         "max_us": number(s.get("lateness_max_us"), 1), "missed": int(s.get("missed") or 0),
                         "ticks": None},
            "monitor": monitor, "interventions": s.get("interventions") or {},
            "fault": s.get("fault") or s.get("error"), "stop_reason": s.get("stop_reason"), "refused": 0,
            "final_note": "", "servos": servos, "cues": self._cues(),
            "angles": None if angles is None else [number(a, 4) for a in angles],
            "pose": [] if angles is None else self.view.pose(angles),
        }

    def _angles(self, raw: object) -> np.ndarray | None:
        """The reported setpoint, if it is one for this figure (finite, one angle per servo)."""
        try:
            angles = np.asarray(raw, dtype=float)
        except (TypeError, ValueError):
            return None
        ok = angles.shape == (len(self.servos),) and bool(np.isfinite(angles).all())
        return angles if ok else None

    def _cues(self) -> list[dict]:
        mine = [entry for entry in list(self.cue_log) if entry[4] in ("*", self.name)]
        return [{"t": number(t), "cue": cue, "source": source, "note": note}
                for t, cue, source, note, _ in mine[-CUE_LOG:]]
