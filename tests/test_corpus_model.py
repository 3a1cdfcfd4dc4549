"""Corpus model on real motion capture: features, distance, discretisations, posture graph, joint tables, cache."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from chaoperform.corpus import cache
from chaoperform.corpus.discretise import Cluster, Exact, Library
from chaoperform.corpus.graph import count_graph
from chaoperform.corpus.jointwise import JointModel, body_tree, fit_tables, modelled_joints
from chaoperform.corpus.model import CorpusModel, build_model
from chaoperform.corpus.service import open_model
from chaoperform.corpus.posture import distance, features, find_pelvis, joint_weights, nearest
from chaoperform.corpus.sources import Genre, load_corpus, match_skeleton, parse_genres
from chaoperform.errors import InputError
from chaoperform.motion.io import load_motion
from chaoperform.motion.quaternion import angle_between, multiply
from chaoperform.motion.skeleton import Skeleton
from tests.conftest import CMU_FOLLOW, CMU_LEAD, PORT_DE_BRAS


@pytest.fixture(scope="module")
def salsa():
    genres = [Genre("salsa", [str(CMU_FOLLOW), str(CMU_LEAD)])]
    corpus = load_corpus(genres)
    return corpus, np.concatenate([features(m) for m in corpus.motions]), joint_weights(corpus.skeleton)


def test_weights_follow_subtree_bone_length(salsa):
    corpus, _, w = salsa
    names = corpus.skeleton.names
    assert math.isclose(w.sum(), 1.0)
    assert names[int(np.argmax(w))] == "hip"
    assert w[names.index("lShldr")] > w[names.index("lForeArm")] > w[names.index("lHand")] > w[names.index("lIndex1")]
    assert w[names.index("leftEye")] < 0.01 * w[names.index("hip")]  # only its end site hangs below an eye


def test_pelvis_found_by_name_or_as_first_root_with_children(bandai_dir):
    assert load_motion(CMU_LEAD).skeleton.names[find_pelvis(load_motion(CMU_LEAD).skeleton)] == "hip"
    bandai = load_motion(bandai_dir / "dataset-1_kick_normal_001.bvh").skeleton
    assert bandai.names[find_pelvis(bandai)] == "Hips"  # below Bandai's joint_Root
    snake = Skeleton(("tail", "seg1", "seg2"), (-1, 0, 1), np.zeros((3, 3)), ((),) * 3)
    assert find_pelvis(snake) == 0


def test_distance_is_sign_invariant_and_a_weighted_rms_angle(salsa):
    corpus, feats, w = salsa
    a, b = feats[100], feats[400]
    assert math.isclose(distance(a, -b, w), distance(a, b, w), rel_tol=1e-12)
    theta = angle_between(a, b)
    rms = math.sqrt(float(np.sum(w * theta ** 2)))
    assert abs(distance(a, b, w) - rms) < 0.02 * rms + 1e-9  # chordal form agrees to ~1 % at these angles


def test_features_ignore_the_heading():
    motion = load_motion(CMU_LEAD)
    turned = motion.select(np.arange(0, 400, 40))
    spin = Rotation.from_euler("y", 73, degrees=True).as_quat()
    turned.rotations[:, 0] = multiply(spin, turned.rotations[:, 0])
    before = features(motion.select(np.arange(0, 400, 40)))
    assert angle_between(features(turned), before).max() < 1e-6


@pytest.mark.parametrize("threshold", [8.0, 16.0])
def test_cluster_threshold_keeps_every_frame_within_radius_of_its_exemplar(salsa, threshold):
    corpus, feats, w = salsa
    sym = Cluster(threshold).fit(feats, w, corpus.skeleton)
    d = distance(feats, feats[sym.exemplars[sym.labels]], w)
    assert d.max() <= math.radians(threshold) + 1e-9
    assert 20 < len(sym.exemplars) < len(feats) / 5
    assert np.array_equal(sym.labels, nearest(feats, sym.centers, w)[0])  # as new postures are matched


def test_cluster_k_gives_k_states_and_nearest_labels(salsa):
    corpus, feats, w = salsa
    sym = Cluster(None, k=40).fit(feats, w, corpus.skeleton)
    assert len(sym.exemplars) == 40 and len(np.unique(sym.labels)) == 40
    brute = np.argmin([distance(feats[::97], c, w) for c in sym.centers], axis=0)
    assert np.array_equal(sym.labels[::97], brute)


def test_nearest_shortlist_agrees_with_exact_search(salsa):
    corpus, feats, w = salsa
    centers = feats[::7]  # 600 centers x 4202 frames x 43 joints: takes the shortlist route
    idx, dist = nearest(feats, centers, w)
    exact = np.array([np.argmin(distance(centers, f, w)) for f in feats[::50]])
    assert np.mean(idx[::50] == exact) > 0.98
    assert np.allclose(dist[::50], [distance(centers[e], f, w) for e, f in zip(exact, feats[::50])], atol=1e-3)


def test_exact_symbols_on_a_keyframed_piece_reusing_postures():
    piece = load_motion(PORT_DE_BRAS)
    reused = piece.select([0, 1, 2, 0, 3, 1, 0])
    feats = features(reused)
    sym = Exact().fit(feats, joint_weights(reused.skeleton), reused.skeleton)
    assert sym.labels.tolist() == [0, 1, 2, 0, 3, 1, 0]
    assert sym.exemplars.tolist() == [0, 1, 2, 4]


def test_library_assigns_each_frame_to_the_nearest_named_posture(salsa):
    corpus, feats, w = salsa
    sym = Library(str(PORT_DE_BRAS)).fit(feats, w, corpus.skeleton)
    assert sym.names[0] == "rest" and len(sym.names) == 12
    lib = load_motion(PORT_DE_BRAS)
    cols = [corpus.skeleton.index(n) for n in lib.skeleton.names]
    wl = np.zeros_like(w)
    wl[cols] = w[cols]
    wl /= wl.sum()
    for f in range(0, len(feats), 300):
        d = [distance(feats[f], c, wl) for c in sym.centers]
        assert sym.labels[f] == int(np.argmin(d))


def test_graph_counts_successions_and_probabilities_sum_to_one(salsa):
    corpus, feats, w = salsa
    labels = Cluster(12.0).fit(feats, w, corpus.skeleton).labels
    n = int(labels.max()) + 1
    bounds = [(0, 2101), (2101, 4202)]
    g = count_graph(labels, n, bounds, [30, 30], [0, 1], [Genre("follow", [], 1.0), Genre("lead", [], 1.0)])
    pairs = [(labels[f], labels[f + 30]) for s, e in bounds for f in range(s, e - 30)]
    moves = [p for p in pairs if p[0] != p[1]]
    assert g.counts.sum() == len(moves) and g.holds.sum() == len(pairs) - len(moves)
    out = np.zeros(n)
    np.add.at(out, g.u, g.probability)
    assert np.allclose(out[out > 0], 1.0)
    assert all(d["nll"] >= 0 for _, _, d in g.graph.edges(data=True))
    a, b = moves[0]
    assert g.legal(a, b) and g.nll(a, b) == pytest.approx(-math.log(g.p(a, b)))
    rng = np.random.default_rng(0)
    src, dst = rng.integers(0, n, 300), rng.integers(0, n, 300)
    src, dst = np.concatenate([src, [a]]), np.concatenate([dst, [b]])
    keep = src != dst
    assert np.allclose(g.nll_many(src[keep], dst[keep]), [g.nll(x, y) for x, y in zip(src[keep], dst[keep])])


def test_style_mixing_weights_the_genres_probabilities(salsa):
    corpus, feats, w = salsa
    labels = Cluster(12.0).fit(feats, w, corpus.skeleton).labels
    n = int(labels.max()) + 1
    args = (labels, n, [(0, 2101), (2101, 4202)], [30, 30], [0, 1])
    follow = count_graph(*args, [Genre("follow", [], 1.0), Genre("lead", [], 0.0)])
    lead = count_graph(*args, [Genre("follow", [], 0.0), Genre("lead", [], 1.0)])
    mixed = count_graph(*args, [Genre("follow", [], 0.3), Genre("lead", [], 0.7)])
    only_follow = set(follow.graph.edges) - set(lead.graph.edges)
    assert only_follow and set(follow.graph.edges) <= set(mixed.graph.edges)
    shared = 0
    for u, v in mixed.graph.edges:
        in_f, in_l = follow.graph.out_degree(u) > 0, lead.graph.out_degree(u) > 0
        shared += in_f and in_l
        expected = (0.3 * in_f * follow.p(u, v) + 0.7 * in_l * lead.p(u, v)) / (0.3 * in_f + 0.7 * in_l)
        assert mixed.p(u, v) == pytest.approx(expected)
    assert shared >= 5  # lead and follow share a few postures (6 at 12 deg), where the mix blends them


def test_body_tree_is_rooted_at_the_pelvis_for_any_topology(bandai_dir):
    skel = load_motion(bandai_dir / "dataset-1_punch_normal_001.bvh").skeleton
    w = joint_weights(skel)
    order, up = body_tree(skel, modelled_joints(w))
    assert skel.names[order[0]] == "Hips" and up[order[0]] == -1
    assert "joint_Root" not in [skel.names[j] for j in order]  # folded into the pelvis, weight 0
    assert skel.names[up[skel.index("LowerArm_L")]] == "UpperArm_L"
    for j in order[1:]:
        assert order.index(up[j]) < order.index(j)  # parents come first: built root down


def test_joint_tables_are_distributions_and_bridges_follow_them(salsa):
    corpus, feats, w = salsa
    tables = fit_tables(feats, w, corpus.skeleton, [(0, 2101), (2101, 4202)], [30, 30])
    model = JointModel(tables)
    rows = list(model.distributions())
    assert len(rows) > 1000 and any(ctx is not None for _, ctx, _, _ in rows)
    for _, _, _, p in rows:
        assert abs(p.sum() - 1.0) < 1e-9
    a, b = model.assign(feats[200]), model.assign(feats[1500])
    start, end = feats[200], feats[1500]
    found = next(model.bridges(a, b, 12, start, end, np.full(len(w), np.pi)), None)  # no per-joint bound
    assert found is not None
    states = found.states
    assert np.array_equal(states[0, model.order], a[model.order]) and np.array_equal(states[-1, model.order], b[model.order])
    assert -np.inf < found.log_likelihood < 0
    total = 0.0
    for j in model.order:
        for t in range(len(states) - 1):
            s, s2 = states[t, j], states[t + 1, j]
            hit = model.cond.get((j, states[t, model.up[j]], states[t + 1, model.up[j]])) if model.up[j] >= 0 else None
            if hit is not None and s in hit[0]:
                lp = hit[1][list(hit[0]).index(s), s2]
            else:
                lp = model.base[j][s, s2]
            assert np.isfinite(lp)
            total += lp
    assert total == pytest.approx(found.log_likelihood)


def test_skeleton_mismatch_names_the_missing_joints(bandai_dir):
    bandai = load_motion(bandai_dir / "dataset-1_kick_normal_001.bvh")
    with pytest.raises(InputError, match="missing joints hip, abdomen"):
        match_skeleton(bandai, load_motion(CMU_LEAD).skeleton)


def test_empty_corpus_and_missing_paths_are_input_errors(tmp_path):
    (tmp_path / "notes.txt").write_text("no motion here")
    with pytest.raises(InputError, match="corpus is empty"):
        parse_genres([[str(tmp_path)]])
    with pytest.raises(InputError, match="no such file"):
        parse_genres([[str(tmp_path / "absent.bvh")]])
    with pytest.raises(InputError, match="one weight per"):
        parse_genres([[str(CMU_LEAD)]], [0.5, 0.5])


def test_cache_round_trips_and_a_corrupt_entry_is_rebuilt(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CHAOPERFORM_CACHE", str(tmp_path))
    source = load_motion(CMU_LEAD)
    genres = [Genre("salsa", [str(CMU_FOLLOW)])]
    model, cached = open_model(genres, source, Cluster(14.0), 0.25)
    assert not cached
    again, cached = open_model(genres, source, Cluster(14.0), 0.25)
    assert cached and np.array_equal(again.centers, model.centers) and again.files == [str(CMU_FOLLOW)]
    assert np.array_equal(again.tables.rows, model.tables.rows)
    entry = next(tmp_path.glob("corpus-*.npz"))
    data = bytearray(entry.read_bytes())
    data[len(data) // 2] ^= 0xFF
    entry.write_bytes(bytes(data))
    rebuilt, cached = open_model(genres, source, Cluster(14.0), 0.25)
    assert not cached and "corrupt" in capsys.readouterr().err
    assert np.array_equal(rebuilt.centers, model.centers)
    _, cached = open_model(genres, source, Cluster(14.0), 0.5)  # another keyframe period: another key
    assert not cached


def test_model_arrays_are_validated(salsa):
    corpus, _, _ = salsa
    model = build_model(load_corpus([Genre("lead", [str(CMU_LEAD)])]), Cluster(16.0), 0.25)
    arrays = model.to_arrays()
    assert CorpusModel.from_arrays(arrays).meta == model.meta
    arrays["ex_rot"] = arrays["ex_rot"][:-1]
    with pytest.raises(ValueError):
        CorpusModel.from_arrays(arrays)
    assert json.loads(str(model.to_arrays()["meta"]))["corpus_nll"] > 0
    assert cache.cache_dir().name


@settings(deadline=None, max_examples=40)
@given(st.lists(st.integers(0, 7), min_size=2, max_size=200), st.integers(1, 4),
       st.lists(st.floats(0.0, 1.0), min_size=2, max_size=2).filter(lambda w: sum(w) > 0))
def test_any_label_sequence_gives_distributions_and_nonnegative_weights(labels, step, mix):
    labels = np.array(labels)
    half = len(labels) // 2
    g = count_graph(labels, 8, [(0, half), (half, len(labels))], [step, step], [0, 1],
                    [Genre("a", [], mix[0]), Genre("b", [], mix[1])])
    out = np.zeros(8)
    np.add.at(out, g.u, g.probability)
    assert np.all((np.abs(out - 1.0) < 1e-9) | (out == 0.0))
    assert all(d["nll"] >= 0.0 for _, _, d in g.graph.edges(data=True))
    assert g.counts.sum() + g.holds.sum() == sum(max(0, n - step) for n in (half, len(labels) - half))


@settings(deadline=None, max_examples=40)
@given(st.lists(st.floats(-1, 1), min_size=24, max_size=24).filter(lambda v: min(np.linalg.norm(np.reshape(v, (2, 3, 4)), axis=-1).ravel()) > 0.1))
def test_distance_is_a_symmetric_sign_blind_metric_on_random_postures(values):
    q = np.reshape(values, (2, 3, 4))
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = np.array([0.5, 0.3, 0.2])
    a, b = q
    assert distance(a, a, w) < 1e-6
    assert distance(a, b, w) == pytest.approx(distance(b, a, w))
    assert distance(a, b * np.array([[-1], [1], [-1]]), w) == pytest.approx(distance(a, b, w))
    assert distance(a, b, w) <= np.pi + 1e-9
