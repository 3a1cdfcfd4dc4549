"""One pipeline from one spec: vary's options and a show's piece build the same parts; a show chooses its
corpus discretisation."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from chaoperform.commands import vary
from chaoperform.errors import InputError
from chaoperform.figure.definition import load_figure
from chaoperform.live.piece import PieceSource, pipeline_spec
from chaoperform.pipeline import Pipeline
from chaoperform.show import load_show

SHOWS = Path(__file__).resolve().parents[1] / "shows"


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CHAOPERFORM_CACHE", str(tmp_path_factory.getbasetemp() / "pipeline-cache"))


def vary_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    vary.configure(parser)
    return parser.parse_args([*argv, "--out", "unused.json"])


def test_vary_options_and_the_show_describe_the_same_pipeline():
    show = load_show(SHOWS / "demo.toml")
    piece = show.pieces["port_de_bras"]
    live = Pipeline(replace(pipeline_spec(piece, show.variation), smoothing=None))
    skip = [] if show.variation.skip is None else ["--skip", str(show.variation.skip)]   # None: both derive it
    cli = Pipeline(vary.pipeline_spec(vary_args(str(piece.source), "--keyframes", piece.keyframes, *skip,
                                                "--perturb", str(live.perturbation))))
    assert np.array_equal(live.frames, cli.frames) and live.period_s == cli.period_s
    assert np.array_equal(live.partition.generators, cli.partition.generators)
    assert np.array_equal(live.stream().take(40), cli.stream().take(40))


@pytest.mark.parametrize("kind", ["exact", "cluster"])
def test_a_show_chooses_the_discretisation(kind, tmp_path):
    text = (SHOWS / "demo.toml").read_text().replace('smoothing = "path"', f'smoothing = "path"\ndiscretise = "{kind}"')
    (tmp_path / "pieces").symlink_to(SHOWS / "pieces")
    (tmp_path / "show.toml").write_text(text)
    show = load_show(tmp_path / "show.toml")
    assert show.pieces["port_de_bras"].discretise == kind
    source = PieceSource(show.pieces["port_de_bras"], show.variation, load_figure(show.figure))
    assert source.smoother.model.meta["discretisation"]["kind"] == kind


@pytest.mark.parametrize("extra, field", [('discretise = "library"', "pieces.port_de_bras.library"),
                                          ('discretise = "voronoi"', "pieces.port_de_bras.discretise")])
def test_a_bad_discretisation_is_one_line(extra, field, tmp_path):
    text = (SHOWS / "demo.toml").read_text().replace('smoothing = "path"', f'smoothing = "path"\n{extra}')
    (tmp_path / "pieces").symlink_to(SHOWS / "pieces")
    (tmp_path / "show.toml").write_text(text)
    with pytest.raises(InputError, match=field) as err:
        load_show(tmp_path / "show.toml")
    assert "\n" not in str(err.value)
