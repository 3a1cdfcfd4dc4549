"""The real-time show runtime: soft start, performance, latching stop sequence, re-arm — one loop, one gate.

Phases (a latched state machine):

  soft_start -> run -> braking -> safe_pose -> settle -> stopped --(rearm)--> soft_start ...
                  \\_________ stop request: key, OSC, MIDI, signal, duration, monitor, bus fault

soft_start reads the present positions, turns torque on and ramps to the driver's first pose at a fraction
of each servo's max speed. run samples the driver (planner fed by the look-ahead, or a replayed log).
braking decelerates every joint from its present velocity within its max acceleration; safe_pose ramps to
the figure's safe pose; settle waits (bounded) until the servos report they are there; then servos whose
figure entry says on_stop = "torque_off" lose torque, the others hold, and Torque Enable is read back from
every servo: the safe_state event and the summary say per servo what was confirmed, and what could not be
(a lost port: the servos may still hold torque). A stopped show exits, or waits `rearm_window` seconds for
a rearm cue (only after an operator's stop). Every setpoint of every phase goes through the one SafetyGate,
and only its SafeSetpoints reach the bus worker.

A servo found outside the figure's limits at start is torqued on where it is (goal = its real position)
and brought inside by the soft-start ramp (the gate lets it move only towards its limits); one more than
START_OUTSIDE_MAX rad outside refuses the start (StartRefused) before any torque is on.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from chaoperform.buses.base import Bus, PortLost
from chaoperform.figure.gate import SafetyGate
from chaoperform.figure.planner import Planner
from chaoperform.live.busworker import BusWorker, Written
from chaoperform.live.clock import RT_PRIORITY, Pacer, leave_realtime, make_realtime, promote_threads
from chaoperform.live.cues.base import Cue, CueBoard
from chaoperform.live.log import ShowLog
from chaoperform.live.monitor import Monitor
from chaoperform.live.outcome import ExitCode, StopKind

SETTLE_TOLERANCE = 0.05     # rad: the servos count as at the safe pose within this
SETTLE_TIMEOUT_S = 2.0
STOP_TIMEOUT_S = 30.0
RELEASE_TIMEOUT_S = 1.0     # torque-off commands, then the torque read-back, are each awaited this long
MIN_RAMP_S = 0.3
PEAK_RATIO = 1.875          # a minimum-jerk move peaks at 1.875 x its mean speed
START_OUTSIDE_MAX = 1.5708  # rad (90 deg): a servo further outside its limits at start refuses the start


class StartRefused(Exception):
    """The show cannot start safely (raised before any torque is on); the message is one line for the operator."""


class Driver(Protocol):
    """What the runtime performs: the live piece (planner + look-ahead) or a replayed log."""

    def first_pose(self) -> np.ndarray:
        """The pose soft start ramps to (blocks until it is known)."""

    def begin(self, position: np.ndarray, t: float) -> None:
        """Soft start arrived at `position` at time t: start performing from there."""

    def sample(self, t: float) -> np.ndarray:
        """Raw setpoint at the tick's actual time t (the gate comes after)."""

    def replan(self, position: np.ndarray, t: float, is_safe) -> None:
        """The gate held at `position`: re-plan towards the next safe target."""

    def cue(self, cue: Cue, t: float) -> str | None:
        """Apply a cue; return None if accepted, else why not."""

    def derate(self, factor: float, t: float) -> None:
        """Scale the tempo (1 = as cued)."""

    def finished(self) -> bool:
        """Nothing more to perform (a replay that reached its end)."""

    @property
    def inserted(self) -> bool:
        """The figure is moving towards an inserted (corpus-bridged) posture."""

    def status(self) -> dict:
        """Fields for the operator display and the log."""


@dataclass(frozen=True)
class Settings:
    rate_hz: float = 100.0
    spin_us: float = 200.0
    realtime: bool = True
    state_every: int = 5
    soft_start_speed: float = 0.25
    safe_pose_speed: float = 0.25
    derate_tempo: float = 0.5
    rearm_window: float = 0.0
    stale_timeout: float = 0.5
    duration: float | None = None
    thresholds: dict = field(default_factory=dict)
    keep_setpoints_s: float = 600.0     # most recent setpoints kept in memory for the preview
    log_on_error: str = "continue"      # an unwritable log: "continue" (on the display, loudly) or "stop"


@dataclass
class Summary:
    phase_times: dict[str, float]
    lateness: dict[str, float]
    superseded: int
    bus_writes: int
    bus_errors: int
    stale_holds: int
    interventions: dict[str, int]
    cues: int
    stop_reason: str
    stop_latency_ticks: float | None
    cpu_fraction: float
    wall_s: float
    realtime: str
    final_state: dict[str, str]         # servo id -> what the read-back after the last stop confirmed
    final_note: str
    outcome: str                        # a StopKind value
    exit_code: int
    fault: str | None = None
    log_error: str | None = None


def ramp_beats(start: np.ndarray, end: np.ndarray, max_speed: np.ndarray, fraction: float) -> float:
    """Seconds (= beats at 60/min) for a minimum-jerk move whose peak stays under fraction x max speed."""
    return max(MIN_RAMP_S, float(np.max(PEAK_RATIO * np.abs(end - start) / (fraction * max_speed))))


class Brake:
    """Decelerate every joint from (q0, v0) at its max acceleration, evaluated at the actual time."""

    def __init__(self, q0: np.ndarray, v0: np.ndarray, accel: np.ndarray, t0: float) -> None:
        self.q0, self.v0, self.t0 = q0.copy(), v0.copy(), t0
        self.a = -np.sign(v0) * accel
        self.stop_after = np.abs(v0) / accel

    def sample(self, t: float) -> np.ndarray:
        tau = np.minimum(max(t - self.t0, 0.0), self.stop_after)
        return self.q0 + self.v0 * tau + 0.5 * self.a * tau * tau

    def done(self, t: float) -> bool:
        return t - self.t0 >= float(self.stop_after.max(initial=0.0))


class Runtime:
    """Runs one show on one bus. `run()` blocks until the show has stopped and returns a Summary."""

    def __init__(self, figure, bus: Bus, driver: Driver, board: CueBoard, log: ShowLog,
                 settings: Settings, gate: SafetyGate | None = None) -> None:
        self.figure = figure
        self.bus = bus
        self.driver = driver
        self.board = board
        self.log = log
        self.s = settings
        self.gate = SafetyGate(figure, rate_hz=settings.rate_hz) if gate is None else gate
        self.monitor = Monitor(figure, settings.thresholds)
        self.worker = BusWorker(bus, figure, settings.state_every, settings.stale_timeout,
                                on_written=self._written)
        self.pacer = Pacer(settings.rate_hz, settings.spin_us)
        self.ids = [int(i) for i in figure.ids]
        self.max_speed = np.asarray(figure.max_speed, dtype=float)
        self.max_accel = np.asarray(figure.max_accel, dtype=float)
        self.safe_pose = np.asarray(figure.safe_pose, dtype=float)
        self.torque_off_ids = [int(s.id) for s in figure.servos if s.on_stop == "torque_off"]
        # without fresh servo status the monitor cannot protect: a protective stop after this long
        self.status_timeout = max(settings.stale_timeout, 5 * settings.state_every / settings.rate_hz)
        self._phase_wall = 0.0      # wall time the current phase began
        self.phase = "idle"
        self.phase_times: dict[str, float] = {}
        self.tick = 0
        self.t = 0.0
        self.cue_log: deque[tuple[float, str, str, str | None]] = deque(maxlen=12)
        self.cues_seen = 0
        self.stop_reason = ""
        self.stop_kind: StopKind | None = None
        self._kinds: dict[Cue, StopKind] = {}      # the stops the runtime itself requested
        self.stop_final = False
        self.stop_tick: int | None = None
        self.stop_latency_ticks: float | None = None
        self.fault: str | None = None
        self.velocity = np.zeros(len(self.ids))
        self.keep = deque(maxlen=max(1, int(settings.keep_setpoints_s * settings.rate_hz)))
        self._source = None          # the planner / brake of the current phase
        self._phase_t0 = 0.0
        self._stop_wall = 0.0
        self._stop_requested_at = 0.0
        self._derate = 1.0
        self._pending: threading.Event | None = None
        self._arming = False
        self._stop_note = ""
        self._stopped_at = 0.0
        self._stale_seen = 0
        self._superseded_seen = 0
        self._states_seen = 0.0
        self._log_error_seen = False
        self._confirming = False
        self._release_t0 = 0.0
        self.final_state: dict[str, str] = {}
        self.final_note = "the show never stopped"
        self.realtime_note = ""

    # --- the loop ----------------------------------------------------------------------------------
    def run(self) -> Summary:
        wall0, cpu0 = time.perf_counter(), time.process_time()
        self._event("servo_protection", changes=self.bus.configure_protection(self.figure))
        present = self._read_present()
        self._check_start(present)
        first = np.asarray(self.driver.first_pose(), dtype=float)
        self.worker.start()
        previous = self._install_signals()
        try:
            self._arm(present, 0.0).wait(2.0)
            rt = make_realtime(self.s.realtime)
            self.realtime_note = rt.note
            if rt.fifo:
                helpers = promote_threads(t for t in threading.enumerate() if t is not threading.current_thread())
                self.realtime_note += f"; {helpers} helper threads FIFO {RT_PRIORITY - 10}"
            self._soft_start(first, 0.0)      # after the set-up pauses above: the status watch starts here
            t0 = self.pacer.start()
            self.log.record("event", 0.0, event="clock", note=rt.note, monotonic_t0=t0 * 1e-9)
            while self.phase != "done":
                now = self.pacer.wait()
                self.t = t = (now - t0) * 1e-9
                self.tick += 1
                try:
                    self._step(t)
                except Exception as err:   # a software fault takes the stop path like a bus fault
                    if self.phase not in ("soft_start", "run") or self.fault is not None:
                        raise
                    self.fault = f"software: {type(err).__name__}: {err}"
                    self._event("fault", error=self.fault)
                    self._request_stop(StopKind.PROTECTIVE, f"fault: {self.fault}")
        finally:
            leave_realtime()
            self._restore_signals(previous)
            self.worker.close()
        wall = time.perf_counter() - wall0
        return self._summary(wall, (time.process_time() - cpu0) / max(wall, 1e-9))

    def _step(self, t: float) -> None:
        self._cues(t)
        self._watch(t)
        if self.board.stop_requested and self.phase in ("soft_start", "run"):
            self._begin_brake(t)
        if self.phase in ("releasing", "stopped", "rearming"):
            self._idle_phase(t)
            return
        if self.phase in ("braking", "safe_pose", "settle") and time.perf_counter() - self._stop_wall > STOP_TIMEOUT_S:
            self._finish_stop(t, note="stop sequence timed out")
            return
        raw = self._source.sample(t)
        safe, intervention = self.gate.filter(raw, t)
        if intervention is not None:
            self.log.record("intervention", t, kind=intervention.kind, joints=intervention.joints,
                            geoms=intervention.geoms, detail=intervention.detail, phase=self.phase)
            if intervention.replan and self.phase == "run":
                self.driver.replan(safe.angles, t, self.gate.is_safe)
        self.worker.submit(safe, self.tick)
        self.log.setpoint(t, self.tick, self.phase, safe.angles, self.pacer.last_late_ns)
        if self.keep and t > self.keep[-1][0]:
            self.velocity = (safe.angles - self.keep[-1][1]) / (t - self.keep[-1][0])
        self.keep.append((t, safe.angles, self.phase == "run" and self.driver.inserted))
        self._advance(t)

    def _advance(self, t: float) -> None:
        """Phase transitions that depend on where the current phase's source has got to."""
        if self.phase == "soft_start" and self._source.idle:
            self._enter("run", t)
            self.driver.begin(self.gate.last.angles.copy(), t)
            self.driver.derate(self._derate, t)
            self._source = self.driver
        elif self.phase == "run":
            if self.s.duration is not None and t >= self.s.duration:
                self._request_stop(StopKind.END, "duration")
            elif self.driver.finished():
                self._request_stop(StopKind.END, "end of replay")
        elif self.phase == "braking" and self._source.done(t):
            self._enter("safe_pose", t)
            ramp = Planner(self.figure, self.s.rate_hz, 60.0)
            ramp.reset(self.gate.last.angles, t)
            ramp.push(self.safe_pose, ramp_beats(self.gate.last.angles, self.safe_pose, self.max_speed,
                                                 self.s.safe_pose_speed))
            self._source = ramp
        elif self.phase == "safe_pose" and self._source.idle:
            self._enter("settle", t)
            self._pending = self.worker.command("read")
        elif self.phase == "settle":
            if self._at_safe_pose() or t - self._phase_t0 > SETTLE_TIMEOUT_S or self.worker.fault:
                self._finish_stop(t)

    # --- phases ------------------------------------------------------------------------------------
    def _enter(self, phase: str, t: float, **fields) -> None:
        self.phase = phase
        self._phase_t0 = t
        self._phase_wall = time.perf_counter()
        self.phase_times.setdefault(phase, round(t, 4))
        self._event(phase, **fields)

    def _soft_start(self, target: np.ndarray, t: float) -> None:
        ramp = Planner(self.figure, self.s.rate_hz, 60.0)
        start = self.gate.last.angles
        ramp.reset(start, t)
        ramp.push(target, ramp_beats(start, target, self.max_speed, self.s.soft_start_speed))
        self._source = ramp
        self._enter("soft_start", t, present=start, target=target)

    def _begin_brake(self, t: float) -> None:
        cue = self.board.stop_cue
        self.stop_reason = cue.source if cue is not None else "stop"
        self.stop_kind = self._kinds.get(cue, StopKind.OPERATOR) if cue is not None else StopKind.OPERATOR
        self.stop_final = self.stop_kind.final or self.s.rearm_window <= 0
        self.stop_tick = self.tick
        self._stop_wall = time.perf_counter()
        self._stop_requested_at = cue.time if cue is not None else time.perf_counter()
        self._event("stop_requested", reason=self.stop_reason)
        v = np.clip(self.velocity, -self.max_speed, self.max_speed)
        self._source = Brake(self.gate.last.angles.copy(), v, self.max_accel, t)
        self._enter("braking", t)

    def _finish_stop(self, t: float, note: str = "") -> None:
        """Safe pose reached: release the servos declared torque_off (after the last goal, in bus order)."""
        release = self.torque_off_ids and not isinstance(self.worker.fault, PortLost)
        self._pending = self.worker.command("torque_off", self.torque_off_ids) if release else None
        self.worker.resting = True
        self._stop_note = note
        self._confirming = False
        self._release_t0 = t
        self._enter("releasing", t)

    def _idle_phase(self, t: float) -> None:
        """The phases without setpoints; bus commands are awaited without blocking the loop."""
        done = self._pending is None or self._pending.is_set()
        if self.phase == "releasing":
            if not (done or t - self._release_t0 > RELEASE_TIMEOUT_S):
                return
            if not self._confirming and not isinstance(self.worker.fault, PortLost):
                self._confirming, self._release_t0 = True, t    # then read Torque Enable back from every servo
                self.worker.torque = None
                self._pending = self.worker.command("read_torque", list(self.ids))
                return
            read_back = self.worker.torque if done and self._confirming else None
            self._pending = None
            self._enter("stopped", t)
            self._stopped_at = t
            self._confirm(read_back)
        elif self.phase == "rearming":
            if not done:
                return
            if not self._arming:            # the read is in: goals := present, then torque on
                self._pending = self._arm(self._present_from_states(), t)
                self._arming = True
            else:
                self._arming = False
                self._pending = None
                self._soft_start(np.asarray(self.driver.first_pose(), dtype=float), t)
        elif self.stop_final or t - self._stopped_at >= self.s.rearm_window:
            self.phase = "done"

    def _rearm(self, t: float) -> str | None:
        if self.phase != "stopped":
            return f"can only re-arm a stopped show (now {self.phase})"
        if self.stop_final:
            return f"the stop ({self.stop_reason}) cannot be re-armed"
        self.board.rearm()
        self.stop_reason, self.stop_kind, self.stop_tick = "", None, None
        self.phase = "rearming"
        self._pending = self.worker.command("read")
        self._event("rearm")
        return None

    # --- cues, monitor and faults ------------------------------------------------------------------
    def _cues(self, t: float) -> None:
        for refused in self.board.drain_refusals():     # refused on the input threads, with the reason
            self.cue_log.append((t, refused.describe(), refused.source, refused.reason))
            self.log.record("cue", t, cue=refused.name, value=refused.raw, source=refused.source, accepted=False,
                            note=refused.reason, latency_s=time.perf_counter() - refused.time)
        dropped_cues, dropped_refusals = self.board.take_dropped()
        if dropped_cues or dropped_refusals:
            self._event("cues_dropped", cues=dropped_cues, refusals=dropped_refusals,
                        note="more cues arrived than the loop takes: the oldest waiting were dropped")
        for cue in self.board.drain():
            self.cues_seen += 1
            if cue.name == "stop":
                note = None if cue is self.board.stop_cue else "already stopping"
                if self.phase == "stopped" and cue is not self.board.stop_cue:
                    self.stop_final, note = True, "exit now (no re-arm)"
            elif cue.name == "rearm":
                note = self._rearm(t)
            elif self.phase != "run":
                note = f"ignored while {self.phase}"
            else:
                note = self.driver.cue(cue, t)
            self.cue_log.append((t, cue.describe(), cue.source, note))
            self.log.record("cue", t, cue=cue.name, value=cue.value, source=cue.source,
                            accepted=note is None, note=note or "", latency_s=time.perf_counter() - cue.time)

    def _watch(self, t: float) -> None:
        self._watch_log(t)
        w = self.worker
        if w.fault is not None and self.fault is None:
            self.fault = f"{type(w.fault).__name__}: {w.fault}"
            self._event("bus_fault", error=self.fault)
            self._request_stop(StopKind.PROTECTIVE, f"fault: {self.fault}")
        if self.phase in ("soft_start", "run"):
            silent = time.perf_counter() - max(w.oldest_state_time, self._phase_wall)   # the stalest servo
            if silent > self.status_timeout and not self.board.stop_requested:
                self._event("monitor", level="stop", reasons=[f"no servo status for {silent:.2f} s"])
                self._request_stop(StopKind.PROTECTIVE, f"monitor: no servo status for {silent:.2f} s")
        if w.superseded != self._superseded_seen:
            self._event("superseded", count=w.superseded - self._superseded_seen,
                        note="the bus thread had not written the previous setpoint yet")
            self._superseded_seen = w.superseded
        if w.stale_events != self._stale_seen:
            self._stale_seen = w.stale_events
            self._event("stale_hold", note="no fresh setpoint: servos hold their last goal")
        if w.states_time != self._states_seen and w.states:
            self._states_seen = w.states_time
            states = w.states
            self.log.record("reading", t, servos=[
                {"id": s.id, "position": s.position, "temperature": s.temperature, "load": s.load,
                 "voltage": s.voltage, "error": s.hardware_error} for s in states.values()])
            before = self.monitor.level
            assessment = self.monitor.assess(states)
            if assessment.level != before:
                self._event("monitor", level=assessment.level, reasons=assessment.reasons)
                if assessment.level == "stop":
                    self._request_stop(StopKind.PROTECTIVE, "monitor: " + "; ".join(assessment.reasons))
                else:
                    self._derate = self.s.derate_tempo if assessment.level == "slow" else 1.0
                    if self.phase == "run":
                        self.driver.derate(self._derate, t)

    def _watch_log(self, t: float) -> None:
        """An unwritable log is told at once (stderr, the operator display) and stops the show if so set."""
        error = self.log.error
        if error is None or self._log_error_seen:
            return
        self._log_error_seen = True
        stop = self.s.log_on_error == "stop"
        print(f"chaoperform: WARNING: cannot write the show log {self.log.path} ({error}); "
              + ("stopping the show (log_on_error = \"stop\")" if stop
                 else "the show goes on UNLOGGED (log_on_error = \"continue\")"), file=sys.stderr, flush=True)
        self.cue_log.append((t, "log lost", "log", error))
        if stop:
            self._request_stop(StopKind.PROTECTIVE, f"log: cannot write {self.log.path}: {error}")

    def _request_stop(self, kind: StopKind, reason: str) -> None:
        cue = Cue("stop", source=reason)
        self._kinds[cue] = kind
        self.board.request_stop(cue)

    def _written(self, written: Written) -> None:
        """Bus-worker callback: the first stop-sequence write gives the stop latency."""
        if self.stop_tick is not None and self.stop_latency_ticks is None and written.tick >= self.stop_tick:
            self.stop_latency_ticks = (written.sent - self._stop_requested_at) * self.s.rate_hz

    def status_message(self) -> tuple:
        """(phase, show time, piece, keyframe index or -1, tempo, inserted 0/1, cues refused, the last refusal
        or "") for an OSC /status reply."""
        d = self.driver.status()
        index = d.get("keyframe")
        return (self.phase, round(float(self.t), 3), str(d.get("piece", "")), -1 if index is None else int(index),
                float(d.get("tempo", 0.0)), int(bool(d.get("inserted"))), self.board.refused,
                self.board.last_refusal_text())

    # --- helpers -----------------------------------------------------------------------------------
    def _read_present(self) -> np.ndarray:
        states = self.bus.read_state(self.ids)
        self.worker.take_states(states)
        return self._present_from_states()

    def _present_from_states(self) -> np.ndarray:
        states = self.worker.states
        return np.asarray(self.figure.from_ticks(np.array([states[i].position for i in self.ids])), dtype=float)

    def _at_safe_pose(self) -> bool:
        if self._pending is not None and not self._pending.is_set():
            return False
        present = self._present_from_states()
        return bool(np.all(np.abs(present - self.safe_pose) <= SETTLE_TOLERANCE))

    def _arm(self, present: np.ndarray, t: float) -> threading.Event:
        """Goals := present positions (through the gate), then torque on: nothing moves when torque comes."""
        self.worker.command("goals", self.gate.reset(present, t))
        self._event("torque_on", ids=list(self.ids))
        return self.worker.command("torque_on", list(self.ids))

    def _event(self, event: str, **fields) -> None:
        self.log.record("event", self.t, event=event, **fields)

    def _install_signals(self) -> dict:
        if threading.current_thread() is not threading.main_thread():
            return {}
        previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):   # SIGHUP: the terminal went away
            previous[sig] = signal.signal(sig, lambda s, f: self._request_stop(
                StopKind.SIGNAL, f"signal {signal.Signals(s).name}"))
        return previous

    @staticmethod
    def _restore_signals(previous: dict) -> None:
        for sig, handler in previous.items():
            signal.signal(sig, handler)

    def _check_start(self, present: np.ndarray) -> None:
        """Refuse (before any torque is on) when a servo is more than START_OUTSIDE_MAX outside its limits."""
        lower, upper = self.gate.lower, self.gate.upper
        outside = np.maximum(lower - present, present - upper)
        for i in np.flatnonzero(outside > START_OUTSIDE_MAX):
            servo = self.figure.servos[i]
            ticks = self.worker.states[int(servo.id)].position
            raise StartRefused(
                f"servo {servo.id} ({servo.name}) is at {present[i]:.3f} rad ({ticks} ticks), {outside[i]:.3f} rad "
                f"outside its limits [{lower[i]:.3f}, {upper[i]:.3f}] (more than {START_OUTSIDE_MAX:.2f} rad): "
                f"check its calibration, or move it back by hand with torque off")

    def _confirm(self, read_back: dict[int, bool] | None) -> None:
        """Per servo, what the read-back confirmed after a stop; the safe_state event says it, and what not."""
        final = {}
        for i in self.ids:
            off_wanted = i in self.torque_off_ids
            on = None if read_back is None else read_back.get(i)
            final[str(i)] = ("not confirmed" if on is None else
                             ("torque off" if off_wanted else "torque off (was to hold)") if not on else
                             ("TORQUE STILL ON" if off_wanted else "holding"))
        unconfirmed = [i for i in self.ids if final[str(i)] == "not confirmed"]
        if isinstance(self.worker.fault, PortLost):
            note = "port lost: nothing could be read back, the servos may still hold torque"
        elif read_back is None:
            note = f"no torque read-back within {RELEASE_TIMEOUT_S:g} s: the servos may still hold torque"
        elif unconfirmed:
            note = f"servos {', '.join(map(str, unconfirmed))} did not answer the read-back: they may still hold torque"
        else:
            note = "confirmed by a read-back of every servo"
        self.final_state, self.final_note = final, note
        groups = {state: [i for i in self.ids if final[str(i)] == state] for state in set(final.values())}
        self._event("safe_state", read_back=groups, note=note, stop_note=self._stop_note)

    def _exit_code(self) -> ExitCode:
        """The stop's own code, raised to a protective stop by a fault or an unconfirmed torque-off."""
        unsafe = any(self.final_state.get(str(i)) != "torque off" for i in self.torque_off_ids)
        if self.fault is not None or unsafe or self.stop_kind is None:
            return ExitCode.PROTECTIVE
        return self.stop_kind.exit_code

    def _summary(self, wall: float, cpu: float) -> Summary:
        lateness = self.pacer.stats()
        code = self._exit_code()
        return Summary(
            phase_times=self.phase_times, lateness=lateness, superseded=self.worker.superseded,
            bus_writes=self.worker.writes, bus_errors=self.worker.errors, stale_holds=self.worker.stale_events,
            interventions=dict(self.gate.counts), cues=self.cues_seen, stop_reason=self.stop_reason,
            stop_latency_ticks=self.stop_latency_ticks, cpu_fraction=cpu, wall_s=wall,
            realtime=self.realtime_note, final_state=self.final_state, final_note=self.final_note,
            outcome=(self.stop_kind or StopKind.PROTECTIVE).value, exit_code=int(code), fault=self.fault,
            log_error=self.log.error,
        )
