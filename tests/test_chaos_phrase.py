"""Choosing the system by phrase length (vary --phrase-length, a show's variation.phrase_length), and shows
sampling the attractor as vary does (derived skip) unless they set variation.skip."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from hypothesis import given
from hypothesis import strategies as st

from chaoperform.chaos.coverage import covering_skip
from chaoperform.chaos.integrate import Sampling
from chaoperform.chaos.partition import AttractorPartition
from chaoperform.chaos.phrase import MEASURED_RUN, parse_phrase, system_for_phrase
from chaoperform.chaos.stream import VariationStream
from chaoperform.chaos.systems import get_system
from chaoperform.ensemble.spec import is_ensemble, load_ensemble
from chaoperform.errors import InputError
from chaoperform.live.piece import pipeline_spec
from chaoperform.pipeline import Pipeline
from chaoperform.show import load_show
from tests.conftest import REPO
from tests.test_show_files import GOOD

PIECE = REPO / "shows" / "pieces" / "port_de_bras.poses.json"
SHOW = GOOD + "[variation]\n{variation}\n"


def _show(tmp_path, variation: str):
    path = tmp_path / "s.toml"
    path.write_text(SHOW.format(piece=PIECE.as_posix(), variation=variation))
    return load_show(path)


@pytest.mark.parametrize(("phrase", "system"), [
    ("short", "lorenz"), ("long", "rossler"), (1.0, "lorenz"), (2.4, "lorenz"), (3.7, "lorenz"),
    (3.8, "rossler"), (5.8, "rossler"), (40.0, "rossler")])
def test_nearest_measured_mean_run_by_ratio(phrase, system):
    assert system_for_phrase(phrase, ["lorenz", "rossler"]) == system


def test_only_the_systems_on_offer_are_chosen():
    assert system_for_phrase("long", ["lorenz"]) == "lorenz"
    with pytest.raises(InputError, match="no system on offer has a measured phrase length"):
        system_for_phrase(3.0, ["my.module:chua"])


@given(st.one_of(st.text(max_size=12), st.floats(allow_nan=True), st.integers(), st.booleans(), st.none()))
def test_parse_phrase_accepts_words_and_lengths_and_names_the_field_otherwise(value):
    try:
        phrase = parse_phrase(value, "show.toml", "variation.phrase_length")
    except InputError as err:
        assert err.field == "variation.phrase_length" and "phrase length" in str(err)
        return
    assert phrase in ("short", "long") or (isinstance(phrase, float) and phrase >= 1)


def test_vary_phrase_length_picks_the_system_and_records_it(tmp_path):
    out = tmp_path / "v.json"
    run = subprocess.run([sys.executable, "-m", "chaoperform", "vary", str(PIECE), "--phrase-length", "long",
                          "--out", str(out)], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    record = json.loads(out.read_text())
    assert record["parameters"]["system"] == "rossler"
    assert record["parameters"]["skip"] == covering_skip(12, get_system("rossler"))
    assert "rossler" in run.stdout


@pytest.mark.parametrize(("extra", "says"), [
    (["--phrase-length", "medium"], "--phrase-length: give short, long or a phrase length"),
    (["--phrase-length", "0.5"], "--phrase-length: give short, long or a phrase length"),
    (["--phrase-length", "4", "--system", "lorenz"], "not allowed with argument --phrase-length")])
def test_vary_bad_phrase_length_is_one_line_and_exit_2(tmp_path, extra, says):
    run = subprocess.run([sys.executable, "-m", "chaoperform", "vary", str(PIECE), *extra,
                          "--out", str(tmp_path / "v.json")], capture_output=True, text=True)
    assert run.returncode == 2 and says in run.stderr and len(run.stderr.strip().splitlines()) == 1, run.stderr
    assert not (tmp_path / "v.json").exists()


def test_show_phrase_length_chooses_among_the_declared_systems(tmp_path):
    assert _show(tmp_path, 'phrase_length = "long"').variation.system == "rossler"
    assert _show(tmp_path, "phrase_length = 2").variation.system == "lorenz"
    chosen = _show(tmp_path, 'phrase_length = "long"\nsystems = ["lorenz"]').variation
    assert chosen.system == "lorenz" and list(chosen.systems) == ["lorenz"]
    assert next(iter(_show(tmp_path, "phrase_length = 9").variation.systems)) == "rossler"  # its own first


@pytest.mark.parametrize(("variation", "field"), [
    ('phrase_length = "medium"', "variation.phrase_length"),
    ('phrase_length = "long"\nsystem = "lorenz"', "variation.phrase_length"),
    ("phrase_length = true", "variation.phrase_length")])
def test_show_bad_phrase_length_names_the_field(tmp_path, variation, field):
    with pytest.raises(InputError) as err:
        _show(tmp_path, variation)
    assert err.value.field == field and str(tmp_path / "s.toml") in str(err.value)


def test_show_derives_the_skip_as_vary_does_unless_it_sets_one(tmp_path):
    derived = _show(tmp_path, "faithful_for = 3")
    assert derived.variation.skip is None
    pipeline = Pipeline(pipeline_spec(derived.pieces["pdb"], derived.variation))
    assert pipeline.skip == covering_skip(12, get_system("lorenz")) != 8
    assert pipeline.partition.sampling.skip == pipeline.skip
    fixed = _show(tmp_path, "faithful_for = 3\nskip = 12")
    assert Pipeline(pipeline_spec(fixed.pieces["pdb"], fixed.variation)).partition.sampling.skip == 12
    for path in sorted((REPO / "shows").glob("*.toml")):  # the bundled shows leave it to the rule
        show = load_ensemble(path).show if is_ensemble(path) else load_show(path)
        assert show.variation.skip is None, path


def test_a_system_cue_re_derives_the_skip_only_when_asked():
    n = 36
    lorenz = get_system("lorenz")
    stream = VariationStream(AttractorPartition(n, Sampling(lorenz, skip=covering_skip(n, lorenz))), 1e-3)
    stream.set_system(get_system("rossler"), derive_skip=True)
    assert stream.partition.sampling.skip == covering_skip(n, get_system("rossler")) != covering_skip(n, lorenz)
    stream.set_system(lorenz)
    assert stream.partition.sampling.skip == covering_skip(n, get_system("rossler"))
    assert set(MEASURED_RUN) == {"lorenz", "rossler"}
