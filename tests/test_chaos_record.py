"""The variation record: round trip, the contract's fields, and validation naming the bad field."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaoperform.chaos.record import (FORMAT, PARAMETERS, build_record, load_record, partition_from_record,
                                      save_record, source_indices)
from chaoperform.chaos.stream import VariationStream
from chaoperform.errors import InputError

PARAMS = {"system": "lorenz", "system_params": {"sigma": 10.0, "r": 28.0, "b": 8.0 / 3.0}, "x0": [1.0, 1.0, 1.0],
          "perturbation": 1e-3, "x0_variation": [1.001, 1.0, 1.0], "skip": 8, "step": 0.01, "transient": 1000,
          "length": 5, "seed": 0, "faithful_for": None, "lyapunov": 0.9}
SOURCE = {"file": "piece.bvh", "keyframes": "4", "keyframe_frames": [0, 30, 60, 90, 120, 150], "frame_time": 1 / 120}


@pytest.fixture
def record() -> dict:
    return build_record(SOURCE, PARAMS, [0, 1, 2, 5, 3])


def test_round_trip(tmp_path, record):
    save_record(record, tmp_path / "v.json")
    loaded = load_record(tmp_path / "v.json")
    assert loaded == record and loaded["format"] == FORMAT and set(loaded["parameters"]) == set(PARAMETERS)
    assert loaded["postures"][3] == {"source_index": 5, "cell": 5}
    assert source_indices(loaded) == [0, 1, 2, 5, 3]
    assert loaded["parameters"]["system_params"]["b"] == 8.0 / 3.0  # floats round-trip exactly


def test_inserted_postures_are_valid(tmp_path, record):
    record["postures"].insert(3, {"source_index": None, "inserted": True, "corpus": {"file": "c.bvh", "frame": 7},
                                  "method": "path", "status": "pending"})
    save_record(record, tmp_path / "v.json")
    assert source_indices(load_record(tmp_path / "v.json")) == [0, 1, 2, None, 5, 3]


def test_partition_from_record_recomputes_the_variation(record):
    partition = partition_from_record(record)
    assert partition.n == 6
    assert np.array_equal(VariationStream(partition, 0.0).take(6), np.arange(6))


@pytest.mark.parametrize("corrupt, field", [
    (lambda r: r.update(format="other/1"), "format"),
    (lambda r: r.pop("source"), "source"),
    (lambda r: r["source"].update(keyframe_frames=[3]), "source.keyframe_frames"),
    (lambda r: r["source"].update(frame_time=-1), "source.frame_time"),
    (lambda r: r["parameters"].pop("skip"), "parameters.skip"),
    (lambda r: r.update(postures=[]), "postures"),
    (lambda r: r["postures"][2].update(source_index=6), r"postures\[2\].source_index"),
    (lambda r: r["postures"][1].update(source_index="1"), r"postures\[1\].source_index"),
    (lambda r: r["postures"][0].update(source_index=None), r"postures\[0\].inserted"),
    (lambda r: r["postures"][0].update(source_index=None, inserted=True, corpus={"file": "c"}),
     r"postures\[0\].corpus"),
])
def test_validation_names_the_field(tmp_path, record, corrupt, field):
    bad = copy.deepcopy(record)
    corrupt(bad)
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=field):
        load_record(tmp_path / "bad.json")


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_record(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text('{"format": ')
    with pytest.raises(InputError, match="line 1: not JSON"):
        load_record(tmp_path / "broken.json")


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(path=st.sampled_from([("format",), ("source",), ("source", "file"), ("source", "keyframe_frames"),
                             ("source", "frame_time"), ("parameters",), ("postures",), ("postures", 0),
                             ("postures", 1, "source_index"), ("postures", 2, "corpus")]),
       value=json_values)
def test_fuzzed_records_raise_only_input_errors(tmp_path, record, path, value):
    bad = copy.deepcopy(record)
    target = bad
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    (tmp_path / "fuzz.json").write_text(json.dumps(bad))
    try:
        load_record(tmp_path / "fuzz.json")
    except InputError:
        pass
