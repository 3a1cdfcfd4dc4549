"""The variation record: round trip, the contract's fields, and validation naming the bad field."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaoperform import record as variation
from chaoperform.record import FORMAT, PARAMETERS, CorpusFrame, Parameters, Posture, Record, Source
from chaoperform.chaos.stream import VariationStream
from chaoperform.errors import InputError

PARAMS = {"system": "lorenz", "system_params": {"sigma": 10.0, "r": 28.0, "b": 8.0 / 3.0}, "x0": [1.0, 1.0, 1.0],
          "perturbation": 1e-3, "x0_variation": [1.001, 1.0, 1.0], "skip": 8, "step": 0.01, "transient": 1000,
          "length": 5, "seed": 0, "faithful_for": None, "lyapunov": 0.9}
SOURCE = {"file": "piece.bvh", "keyframes": "4", "keyframe_frames": [0, 30, 60, 90, 120, 150], "frame_time": 1 / 120}


@pytest.fixture
def typed() -> Record:
    return Record.of_variation(Source(**SOURCE), Parameters(**PARAMS), [0, 1, 2, 5, 3])


@pytest.fixture
def record(typed) -> dict:
    return typed.to_json()


def test_round_trip(tmp_path, typed):
    variation.save(typed, tmp_path / "v.json")
    loaded = variation.load(tmp_path / "v.json")
    stored = json.loads((tmp_path / "v.json").read_text())
    assert loaded == typed and stored["format"] == FORMAT and set(stored["parameters"]) == set(PARAMETERS)
    assert stored["postures"][3] == {"source_index": 5, "cell": 5}
    assert loaded.source_indices() == [0, 1, 2, 5, 3]
    assert loaded.parameters.system_params["b"] == 8.0 / 3.0  # floats round-trip exactly


def test_inserted_postures_are_valid(tmp_path, typed):
    typed.postures.insert(3, Posture(None, inserted=True, corpus=CorpusFrame("c.bvh", 7), method="path",
                                     status="pending"))
    typed.postures[4].status = "discarded"
    variation.save(typed, tmp_path / "v.json")
    loaded = variation.load(tmp_path / "v.json")
    assert loaded.source_indices() == [0, 1, 2, None, 5, 3]
    assert [p.source_index for p in loaded.playable_postures()] == [0, 1, 2, None, 3]
    assert loaded.postures[3].origin == CorpusFrame("c.bvh", 7)


def test_a_failed_save_keeps_the_earlier_file(tmp_path, typed, monkeypatch):
    variation.save(typed, tmp_path / "v.json")
    before = (tmp_path / "v.json").read_text()
    typed.postures.pop()
    monkeypatch.setattr(variation, "dumps", lambda record: (_ for _ in ()).throw(OSError(28, "No space left")))
    with pytest.raises(InputError, match="v.json: --out: cannot write"):
        variation.save(typed, tmp_path / "v.json")
    assert (tmp_path / "v.json").read_text() == before and [p.name for p in tmp_path.iterdir()] == ["v.json"]


def test_partition_from_record_recomputes_the_variation(typed):
    partition = typed.partition()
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
    (lambda r: r["postures"][1].update(status="maybe"), r"postures\[1\].status"),
    (lambda r: r["parameters"].update(skip=-1), "parameters.skip"),
    (lambda r: r.update(edits=[{"verb": "cut"}]), r"edits\[0\].args"),
])
def test_validation_names_the_field(tmp_path, record, corrupt, field):
    bad = copy.deepcopy(record)
    corrupt(bad)
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match=field):
        variation.load(tmp_path / "bad.json")


def test_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        variation.load(tmp_path / "missing.json")
    (tmp_path / "broken.json").write_text('{"format": ')
    with pytest.raises(InputError, match="line 1: not JSON"):
        variation.load(tmp_path / "broken.json")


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
        variation.load(tmp_path / "fuzz.json")
    except InputError:
        pass
