"""The simulated back end: the figure's MuJoCo model, its position actuators driven in servo ticks.

A show runs on it unchanged: ids, ticks and errors are those of the figure's real bus. The model is stepped
to wall-clock time on every call (realtime=True; a caller that falls more than `max_lag_s` behind skips the
rest rather than stalling), or only by `advance(seconds)` (realtime=False, for tests and offline renders).
Torque off zeroes a servo's actuator gains, so the figure sags under gravity; torque on first makes the goal
the present position, as the real drivers do. Load is the actuator force over its force range; temperature
follows a first-order model (2 degC/s at full load, 60 s cooling to 25 degC). Profiles: velocity in ticks/s and
acceleration in ticks/s^2 shape the actuator setpoint (0 = unlimited). `frames()` gives qpos samples at
`frame_rate` for a preview after the show.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from chaoperform.buses.base import Bus, BusTimeout, PortLost, ServoInfo, ServoState
from chaoperform.errors import InputError

AMBIENT_C = 25.0
HEAT_C_PER_S = 2.0
COOL_TAU_S = 60.0
UNLIMITED = 1e12  # ticks/s or ticks/s^2 standing for "no limit" (finite, so the profile math has no NaNs)


class SimBus(Bus):
    kind = "sim"

    def __init__(self, figure, *, realtime: bool = True, pose: np.ndarray | None = None,
                 frame_rate: float = 30.0, max_lag_s: float = 0.25, max_frames: int = 108_000) -> None:
        self.figure = figure
        self.realtime = realtime
        self.frame_rate = frame_rate
        self.max_lag_s = max_lag_s
        self._pose = np.asarray(figure.safe_pose if pose is None else pose, dtype=float)
        self._index = {s.id: i for i, s in enumerate(figure.servos)}
        self._frames: deque[tuple[float, np.ndarray]] = deque(maxlen=max_frames)
        self._lock = threading.Lock()
        self._model = None

    # -- model ------------------------------------------------------------------------------------------

    def open(self) -> None:
        import mujoco

        if self._model is not None:
            return
        model = self.figure.load_model()
        data = mujoco.MjData(model)
        self._qpos = self.figure.qpos_addresses(model)
        joints = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, s.joint) for s in self.figure.servos]
        self._dof = model.jnt_dofadr[joints]
        driven = {int(model.actuator_trnid[a, 0]): a for a in range(model.nu)
                  if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
        missing = [s.name for s, j in zip(self.figure.servos, joints) if j not in driven]
        if missing:
            raise InputError(self.figure.mjcf_path, "actuator", f"no actuator drives the joints of {missing}")
        self._act = np.array([driven[j] for j in joints])
        self._gain = model.actuator_gainprm[self._act, 0].copy()
        self._bias = model.actuator_biasprm[self._act, :3].copy()
        force = model.actuator_forcerange[self._act, 1]
        self._force_scale = np.where(model.actuator_forcelimited[self._act] & (force > 0), force, self._gain)
        self._rad_per_tick = np.array([2 * np.pi / s.ticks_per_rev for s in self.figure.servos])

        data.qpos[self._qpos] = self._pose
        mujoco.mj_forward(model, data)
        n = len(self.figure.servos)
        self._goal = self.figure.to_ticks(self._pose)
        self._setpoint = self._pose.copy()
        self._setpoint_vel = np.zeros(n)
        self._max_vel = np.full(n, UNLIMITED)
        self._max_acc = np.full(n, UNLIMITED)
        self._torque = np.zeros(n, dtype=bool)
        self._temperature = np.full(n, AMBIENT_C)
        self._mujoco, self._model, self._data = mujoco, model, data
        self._apply_torque()
        self._frames.clear()
        self._frames.append((0.0, data.qpos.copy()))
        self._start = time.monotonic()

    def close(self) -> None:
        with self._lock:
            self._model = None

    def advance(self, seconds: float) -> None:
        """Step the model `seconds` further (what realtime mode does to catch up with the wall clock)."""
        with self._lock:
            self._check_open()
            self._step_for(seconds)

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """(times (F,) in s, qpos (F, nq)) sampled at `frame_rate` since open."""
        with self._lock:
            if not self._frames:
                return np.zeros(0), np.zeros((0, 0))
            times, qpos = zip(*self._frames)
            return np.array(times), np.array(qpos)

    @property
    def model(self):
        return self._model

    @property
    def data(self):
        return self._data

    def _check_open(self) -> None:
        if self._model is None:
            raise PortLost("simulated bus is not open")

    def _sync(self) -> None:
        self._check_open()
        if not self.realtime:
            return
        lag = (time.monotonic() - self._start) - self._data.time
        if lag > self.max_lag_s:
            self._start += lag - self.max_lag_s
            lag = self.max_lag_s
        self._step_for(lag)

    def _step_for(self, seconds: float) -> None:
        model, data = self._model, self._data
        dt = model.opt.timestep
        next_frame = self._frames[-1][0] + 1.0 / self.frame_rate if self._frames else 0.0
        for _ in range(int(round(seconds / dt))):
            self._shape_setpoint(dt)
            data.ctrl[self._act] = self._setpoint
            self._mujoco.mj_step(model, data)
            load = self._load()
            self._temperature += (HEAT_C_PER_S * load ** 2 - (self._temperature - AMBIENT_C) / COOL_TAU_S) * dt
            if data.time >= next_frame:
                self._frames.append((data.time, data.qpos.copy()))
                next_frame = data.time + 1.0 / self.frame_rate

    def _shape_setpoint(self, dt: float) -> None:
        """Move the actuator setpoint toward the goal within the profile's velocity and acceleration."""
        goal = self.figure.from_ticks(self._goal)
        max_vel, max_acc = self._max_vel * self._rad_per_tick, self._max_acc * self._rad_per_tick
        error = goal - self._setpoint
        speed = np.minimum.reduce([max_vel, np.sqrt(2 * max_acc * np.abs(error)), np.abs(error) / dt])
        wanted = np.sign(error) * speed
        self._setpoint_vel = np.clip(wanted, self._setpoint_vel - max_acc * dt, self._setpoint_vel + max_acc * dt)
        self._setpoint = self._setpoint + self._setpoint_vel * dt

    def _apply_torque(self) -> None:
        on = self._torque
        self._model.actuator_gainprm[self._act, 0] = np.where(on, self._gain, 0.0)
        self._model.actuator_biasprm[self._act, :3] = np.where(on[:, None], self._bias, 0.0)

    def _load(self) -> np.ndarray:
        return self._data.actuator_force[self._act] / self._force_scale * np.array(
            [s.sign for s in self.figure.servos])

    def _present(self) -> np.ndarray:
        return self.figure.to_ticks(self._data.qpos[self._qpos])

    def _indices(self, ids: Iterable[int]) -> list[int]:
        try:
            return [self._index[int(i)] for i in ids]
        except KeyError as err:
            raise BusTimeout(f"simulated bus: no servo {err.args[0]} on the figure {self.figure.name}") from None

    # -- Bus interface ------------------------------------------------------------------------------------

    def ping(self, servo_id: int) -> ServoInfo:
        with self._lock:
            self._sync()
            i = self._indices([servo_id])[0]
            return ServoInfo(servo_id, 0, self.figure.servos[i].model)

    def scan(self, ids: Iterable[int]) -> list[ServoInfo]:
        with self._lock:
            self._sync()
            return [ServoInfo(i, 0, self.figure.servos[self._index[i]].model)
                    for i in sorted(set(ids)) if i in self._index]

    def set_torque(self, ids: Iterable[int], enabled: bool) -> None:
        with self._lock:
            self._sync()
            idx = self._indices(ids)
            if enabled:
                present = self.figure.from_ticks(self._present())
                off = [i for i in idx if not self._torque[i]]
                self._goal[off] = self._present()[off]
                self._setpoint[off] = present[off]
                self._setpoint_vel[off] = 0.0
            self._torque[idx] = bool(enabled)
            self._apply_torque()

    def read_torque(self, ids: Iterable[int]) -> dict[int, bool]:
        ids = [int(i) for i in ids]
        with self._lock:
            return {i: bool(self._torque[j]) for i, j in zip(ids, self._indices(ids))}

    def write_goals(self, goals: Mapping[int, int]) -> None:
        with self._lock:
            self._sync()
            idx = self._indices(goals)
            self._goal[idx] = [int(v) for v in goals.values()]

    def read_state(self, ids: Sequence[int], *, timeout_ms: float | None = None) -> dict[int, ServoState]:
        with self._lock:
            self._sync()
            idx = self._indices(ids)
            present, load, now = self._present(), self._load(), time.monotonic()
            return {servo_id: ServoState(servo_id, int(present[i]), temperature=round(float(self._temperature[i]), 1),
                                         load=float(np.clip(load[i], -1.0, 1.0)), time=now)
                    for servo_id, i in zip(ids, idx)}

    def set_profile(self, ids: Iterable[int], velocity: int, acceleration: int) -> None:
        with self._lock:
            self._sync()
            idx = self._indices(ids)
            self._max_vel[idx] = velocity if velocity > 0 else UNLIMITED
            self._max_acc[idx] = acceleration if acceleration > 0 else UNLIMITED
