"""The .poses.json format, keyframe choice and slerp resampling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from chaoperform.errors import InputError
from chaoperform.motion.io import load_motion, save_motion
from chaoperform.motion.keyframes import select_keyframes
from chaoperform.motion.motion import interpolate
from chaoperform.motion.quaternion import angle_between, slerp
from tests.conftest import PORT_DE_BRAS


def test_bundled_keyframed_piece_loads_and_round_trips(tmp_path):
    piece = load_motion(PORT_DE_BRAS)
    assert len(piece) == 12 and piece.skeleton.names[0] == "hip"
    save_motion(piece, tmp_path / "copy.poses.json")
    again = load_motion(tmp_path / "copy.poses.json")
    assert np.abs(again.rotations - piece.rotations).max() < 1e-9
    save_motion(piece, tmp_path / "copy.bvh")
    as_bvh = load_motion(tmp_path / "copy.bvh")
    assert angle_between(as_bvh.rotations, piece.rotations).max() < 1e-6


def _piece(tmp_path, postures, skeleton=None):
    doc = {"skeleton": skeleton or [{"name": "root", "parent": None}, {"name": "arm", "parent": "root", "offset": [1, 0, 0]}],
           "postures": postures}
    path = tmp_path / "p.poses.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "postures, skeleton, field",
    [
        ([{"rotations": {"arm": [0, 0, 0, 0]}}], None, "postures[0].rotations.arm"),
        ([{"rotations": {"leg": [0, 0, 0, 1]}}], None, "postures[0].rotations.leg"),
        ([{"rotations": {"arm": [0, 0, 1]}}], None, "postures[0].rotations.arm"),
        ([], None, "postures"),
        ([{"rotations": {}}], [{"name": "a", "parent": "b"}], "skeleton[0].parent"),
        ([{"root": [0, "x", 0]}], None, "postures[0].root"),
    ],
)
def test_bad_poses_name_the_field(tmp_path, postures, skeleton, field):
    with pytest.raises(InputError) as err:
        load_motion(_piece(tmp_path, postures, skeleton))
    assert err.value.field == field


def test_not_json_and_unknown_extension(tmp_path):
    bad = tmp_path / "x.poses.json"
    bad.write_text("{nope")
    with pytest.raises(InputError, match="not valid JSON"):
        load_motion(bad)
    with pytest.raises(InputError, match="unknown motion format"):
        load_motion(tmp_path / "x.txt")


def test_keyframe_choices_on_real_capture(cmu_motion):
    assert len(select_keyframes(cmu_motion, "all")) == 2101
    at_4hz = select_keyframes(cmu_motion, "4")
    assert len(at_4hz) == 71 and np.all(np.diff(at_4hz) == 30)  # 120 fps / 4 Hz, by time
    auto = select_keyframes(cmu_motion, "auto")
    assert 10 < len(auto) < 200 and np.all(np.diff(auto) >= 30)  # 0.25 s minimum gap at 120 fps
    with pytest.raises(InputError):
        select_keyframes(cmu_motion, "fast")
    with pytest.raises(InputError, match="at least 2"):
        select_keyframes(cmu_motion.select([0]), "all")


def test_auto_keyframes_sit_at_slow_moments(cmu_motion):
    from chaoperform.motion.keyframes import angular_speed, moving_average

    speed = moving_average(angular_speed(cmu_motion), 12)  # the 0.1 s smoothing the chooser uses
    auto = select_keyframes(cmu_motion, "auto")[1:-1]
    assert all(speed[f] <= speed[f - 15:f + 16].min() + 1e-9 for f in auto)  # a local pause, +-0.125 s
    assert np.mean(speed[auto] < np.median(speed)) > 0.75


def test_interpolate_plays_frames_in_order_with_slerp(cmu_motion):
    frames = [0, 500, 100]
    out = interpolate(cmu_motion, frames, 10)
    assert len(out) == 21
    for k, f in enumerate(frames):
        assert angle_between(out.rotations[10 * k], cmu_motion.rotations[f]).max() < 1e-6
    mid = slerp(cmu_motion.rotations[0], cmu_motion.rotations[500], 0.5)
    assert angle_between(out.rotations[5], mid).max() < 1e-6


def test_moving_average_and_minima_match_scipy():
    from scipy.ndimage import uniform_filter1d
    from scipy.signal import argrelmin

    from chaoperform.motion.keyframes import local_minima, moving_average

    x = np.random.default_rng(3).normal(size=500)
    for width in (1, 4, 7):
        assert np.allclose(moving_average(x, width), uniform_filter1d(x, width, mode="nearest"))
    assert np.array_equal(local_minima(x, 5), argrelmin(x, order=5)[0])
