"""Planner and safety gate wired together: keyframes in, gated setpoints out, one `tick(t)` per control period.

When the gate holds because of a collision it asks for a re-plan; `tick` then restarts the planner from the
held setpoint towards the next queued keyframe that the gate finds safe.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chaoperform.figure.gate import Intervention, SafeSetpoint, SafetyGate
from chaoperform.figure.planner import Planner


class GatedPlanner:
    """`planner` (push keyframes, tempo, hold, stop) feeding `gate`; `tick(t)` returns what may go to a bus."""

    def __init__(self, figure, rate_hz: float = 100.0, tempo: float = 60.0, gate: SafetyGate | None = None):
        self.figure = figure
        self.gate = SafetyGate(figure, rate_hz=rate_hz) if gate is None else gate
        self.planner = Planner(figure, rate_hz, tempo)

    def reset(self, angles, t: float) -> SafeSetpoint:
        """Start both stages at `angles` (e.g. the present position read from the bus)."""
        safe = self.gate.reset(angles, t)
        self.planner.reset(safe.angles, t)
        self.planned = safe.angles
        return safe

    def tick(self, t: float) -> tuple[SafeSetpoint, Intervention | None]:
        """Sample the planner at the tick's actual time t and gate it (`planned` keeps the raw sample)."""
        self.planned = self.planner.sample(t)
        safe, intervention = self.gate.filter(self.planned, t)
        if intervention is not None and intervention.replan:
            self.planner.replan(safe.angles, t, self.gate.is_safe)
        return safe, intervention


@dataclass(frozen=True)
class Performance:
    """A keyframe sequence as performed offline: planner output and what the gate let through."""

    times: np.ndarray  # (N,) s
    planned: np.ndarray  # (N, n) planner setpoints, before the gate
    gated: np.ndarray  # (N, n) after the gate
    interventions: tuple[Intervention, ...]


def perform(figure, keyframes, tempo: float, rate_hz: float = 100.0, beats=None, settle_s: float = 10.0,
            gate: SafetyGate | None = None) -> Performance:
    """Run a whole (K, n) keyframe sequence through planner and gate, starting at rest on keyframe 0.

    `beats` (K,): keyframe periods from the previous keyframe (default 1 each). Non-finite keyframes are
    refused (skipped); the output ends once the figure has settled.
    """
    keyframes = np.asarray(keyframes, dtype=float)
    if keyframes.ndim != 2 or len(keyframes) == 0:
        raise ValueError(f"expected keyframes of shape (K, n), got {keyframes.shape}")
    beats = np.ones(len(keyframes)) if beats is None else np.asarray(beats, dtype=float)
    control = GatedPlanner(figure, rate_hz, tempo, gate)
    planner = control.planner
    start = np.clip(np.nan_to_num(keyframes[0]), control.gate.lower, control.gate.upper)
    control.reset(start, 0.0)
    for angles, b in zip(keyframes[1:], beats[1:]):
        if np.all(np.isfinite(angles)):
            planner.push(angles, b)
    end = float(beats[1:].sum()) * 60.0 / planner.tempo + settle_s
    times, planned, gated, interventions = [0.0], [start], [control.gate.last.angles], []
    tick = 0
    while not planner.idle and times[-1] < end:
        tick += 1
        t = tick * planner.period
        safe, intervention = control.tick(t)
        if intervention is not None:
            interventions.append(intervention)
        planned.append(control.planned)
        gated.append(safe.angles)
        times.append(t)
    return Performance(np.asarray(times), np.asarray(planned), np.asarray(gated), tuple(interventions))
