"""Property: whatever goes in, nothing unsafe comes out of retarget -> planner -> gate.

Over 100 000 postures (uniform, beyond the limits, deliberately self-colliding, on the limit edges, NaN,
and random source-skeleton rotations through the real Retargeter) are performed on the marionette; an
independent check with its own MuJoCo model, data, collision pass and limit test then re-examines every
setpoint that came out of the gate.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from chaoperform.figure.control import GatedPlanner
from chaoperform.figure.definition import load_figure
from chaoperform.figure.retarget import Retargeter
from chaoperform.motion.io import load_motion

SALSA = Path(__file__).resolve().parents[1] / "data" / "cmu_salsa" / "60_02_scaled.bvh"
RATE = 100.0
TEMPO = 3000.0  # keyframes per minute: a new adversarial target every 2 ticks
BLOCK = 20  # postures of one kind in a row, so the setpoints really get to the colliding region
DIRECT = 0.15  # share of blocks sent to the gate without the planner

# Deliberate self-collisions (servo name -> angle); noise is added around them.
COLLIDING = (
    {"l_sho_pitch": -2.6, "l_sho_roll": -0.4, "l_el": 2.3},  # left hand into the torso
    {"r_sho_pitch": 2.6, "r_sho_roll": 0.4, "r_el": -2.3},  # right hand into the torso
    {"l_hip_roll": 0.35, "r_hip_roll": -0.35},  # legs crossed
    {"l_hip_roll": -0.9, "r_hip_roll": 0.9},  # legs spread into the hanging arms
    {"l_hip_pitch": -1.5, "l_knee": 2.2, "l_sho_roll": 0.2, "l_el": 1.5},  # knee up into the forearm
)


class IndependentCheck:
    """Its own model, data and limit test: shares nothing with the gate but the figure files."""

    def __init__(self, figure) -> None:
        self.model = mujoco.MjModel.from_xml_path(str(figure.mjcf_path))
        self.model.geom_gap[:] = figure.safety.clearance
        self.data = mujoco.MjData(self.model)
        self.clearance = figure.safety.clearance
        joints = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, s.joint) for s in figure.servos]
        self.adr = self.model.jnt_qposadr[joints]
        rng = self.model.jnt_range[joints]
        m = figure.safety.joint_margin
        self.lo = np.maximum(figure.lower, rng[:, 0]) + m - 1e-12
        self.hi = np.minimum(figure.upper, rng[:, 1]) - m + 1e-12

    def outside(self, q: np.ndarray) -> bool:
        return not (np.all(np.isfinite(q)) and np.all(q >= self.lo) and np.all(q <= self.hi))

    def colliding(self, q: np.ndarray) -> bool:
        self.data.qpos[self.adr] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_collision(self.model, self.data)
        n = self.data.ncon
        return n > 0 and bool(np.any(self.data.contact.dist[:n] < self.clearance))


def adversarial_postures(figure, rng: np.random.Generator) -> dict[str, np.ndarray]:
    lo, hi, n = figure.lower, figure.upper, len(figure)
    margin = figure.safety.joint_margin
    colliding = []
    for template in COLLIDING:
        base = figure.safe_pose.copy()
        for name, value in template.items():
            base[figure.index(name)] = value
        colliding.append(base + rng.normal(0, 0.08, (5_000, n)))
    edges = rng.choice([0.0, 1.0], (6_000, n)) * (hi - lo) + lo
    edges += rng.choice([-margin, 0.0, margin], (6_000, n)) + rng.normal(0, 1e-9, (6_000, n))
    nan = rng.uniform(lo, hi, (1_000, n))
    nan[np.arange(1_000), rng.integers(0, n, 1_000)] = rng.choice([np.nan, np.inf, -np.inf], 1_000)
    return {
        "uniform": rng.uniform(lo, hi, (42_000, n)),
        "beyond": rng.uniform(lo - 1.0, hi + 1.0, (25_000, n)),
        "colliding": np.vstack(colliding),
        "edges": edges,
        "nan": nan,
    }


def retargeted_postures(figure, rng: np.random.Generator, count: int) -> np.ndarray:
    """Random rotations of every CMU joint (and jitter around real salsa frames) through the Retargeter."""
    motion = load_motion(SALSA)
    retargeter = Retargeter(figure, motion.skeleton, source=str(SALSA))
    J = len(motion.skeleton)
    random_rot = Rotation.random(count // 2 * J, random_state=rng.integers(1 << 31)).as_quat().reshape(-1, J, 4)
    frames = motion.rotations[rng.integers(0, len(motion), count - len(random_rot))]
    jitter = Rotation.from_rotvec(rng.normal(0, 0.6, frames.shape[:-1] + (3,)).reshape(-1, 3))
    jittered = (jitter * Rotation.from_quat(frames.reshape(-1, 4))).as_quat().reshape(frames.shape)
    return np.array([retargeter.retarget(q) for q in np.concatenate([random_rot, jittered])])


@pytest.mark.slow
def test_nothing_unsafe_leaves_the_gate():
    figure = load_figure("marionette")
    rng = np.random.default_rng(20261213)
    sets = adversarial_postures(figure, rng)
    sets["retargeted"] = retargeted_postures(figure, rng, 4_000)
    total = sum(len(v) for v in sets.values())
    assert total >= 100_000

    check = IndependentCheck(figure)
    # the input really is adversarial: many postures collide or leave the limits before the gate
    sample = {k: v[rng.choice(len(v), 500, replace=False)] for k, v in sets.items()}
    assert np.mean([check.colliding(q) for q in sample["colliding"]]) > 0.3
    assert np.mean([check.outside(q) for q in sample["beyond"]]) > 0.9
    assert np.mean([check.colliding(q) for q in sample["uniform"]]) > 0.03

    control = GatedPlanner(figure, RATE, TEMPO)
    control.reset(figure.safe_pose, 0.0)
    postures = np.vstack(list(sets.values()))
    out, refused = [], 0
    t, tick = 0.0, 0
    period = 1.0 / RATE
    blocks = np.array_split(np.arange(len(postures)), len(postures) // BLOCK)
    for b in rng.permutation(len(blocks)):
        # most blocks go through the planner; some go straight to the gate, as a buggy planner would send them
        direct = rng.random() < DIRECT
        for k in blocks[b]:
            if direct:
                t += period
                safe, _ = control.gate.filter(postures[k], t)
                out.append(safe.angles)
                continue
            try:
                control.planner.push(postures[k])
            except ValueError:
                refused += 1  # NaN / inf never enter the planner
                safe, _ = control.gate.filter(postures[k], t)  # nor pass the gate when sent directly
                out.append(safe.angles)
                continue
            while len(control.planner.queue) > 2:
                tick += 1
                t += period * (2.5 if tick % 97 == 0 else 1.0)  # now and then a late tick
                safe, _ = control.tick(t)
                out.append(safe.angles)
    assert 0 < refused < 1_000  # the rest of the NaN postures went to the gate directly

    out = np.asarray(out)
    assert len(out) >= 150_000
    outside = sum(check.outside(q) for q in out)
    colliding = sum(check.colliding(q) for q in out)
    assert outside == 0
    assert colliding == 0
    steps = np.abs(np.diff(out, axis=0))
    assert np.all(steps <= figure.max_speed * 2 * period + 1e-9)  # never a jump
    counts = control.gate.counts
    assert counts["collision"] > 1_000 and counts["limit"] > 1_000 and counts["step"] > 1_000
    assert counts["invalid"] == 1_000
