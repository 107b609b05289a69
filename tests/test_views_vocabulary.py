"""The scan's bag of visual words: word assignment, vectors and the ranking's recall."""

from __future__ import annotations

import numpy as np
import pytest

from core.sim.camera import render_panorama
from core.sim.lighting import Lighting
from core.views.posediff import extract_features, pose_difference
from core.views.scan import StoredViewIndex, scan
from core.views.vocabulary import QUANTUM, Vocabulary
from core.world import load_world


@pytest.fixture(scope="module")
def world():
    return load_world()


def _feat(world, pose):
    return extract_features(render_panorama(world, pose, Lighting.neutral()))


@pytest.fixture(scope="module")
def stored(world):
    """Features of 30 panoramas at random topological nodes with random headings."""
    rng = np.random.default_rng(11)
    xy = np.asarray(world.nodes.xy)
    return [_feat(world, (*xy[i], rng.uniform(-np.pi, np.pi)))
            for i in rng.choice(len(xy), size=30, replace=False)]  # fmt: skip


def test_each_feature_gets_its_nearest_word_by_hamming_distance(stored):
    vocab, _ = Vocabulary.sample(stored, np.random.default_rng(0), size=300)
    words = (-0.5 * vocab.right[:-3].T).astype(np.uint8)  # (W, 256) bits
    assert len(vocab) == 300 and set(np.unique(words)) <= {0, 1}
    for f in stored[:3]:
        bits = np.unpackbits(f.descriptors, axis=1)  # (F, 256), as extract_features keeps
        ham = (bits[:, None, :] != words[None, :, :]).sum(axis=2)  # (F, W) reference
        got = vocab.assign(f)
        assert np.array_equal(ham[np.arange(len(bits)), got], ham.min(axis=1))
        assert np.array_equal(got, ham.argmin(axis=1))  # the first word on ties


def test_vectors_are_unit_and_words_seen_everywhere_weigh_nothing(stored):
    vocab, vectors = Vocabulary.sample(stored, np.random.default_rng(0))
    df = np.zeros(len(vocab), np.int64)
    for f in stored:
        df[np.unique(vocab.assign(f))] += 1
    assert np.allclose(vocab.idf, np.log(31.0 / (df + 1.0)), atol=1e-6)
    assert vocab.idf.min() >= 0.0
    assert np.allclose(vectors, np.stack([vocab.vector(f) for f in stored]), atol=1e-6)
    assert np.allclose(np.linalg.norm(vectors, axis=1), 1.0, atol=1e-3)  # rounded entries
    assert (vectors >= 0).all()
    # A view is its own best match.
    assert np.array_equal(np.argmax(vectors @ vectors.T, axis=1), np.arange(len(stored)))


def test_the_rankings_cosines_are_exact_in_any_summation_order(world, stored):
    """The vectors' entries are multiples of QUANTUM, so the float32 product the ranking
    takes (a BLAS kernel, which differs by CPU) is exact: it equals the float64 sum, and the
    sum taken backwards. Unrounded vectors gave other last bits."""
    index = StoredViewIndex.build(stored, np.random.default_rng(0))
    current = index.vocabulary.vector(_feat(world, (9.0, 4.0, 0.3)))
    assert np.array_equal(np.round(index.vectors / QUANTUM) * QUANTUM, index.vectors)
    products = index.vectors.astype(np.float64) * current.astype(np.float64)
    blas = index.vectors @ current
    assert np.array_equal(blas, products.sum(axis=1))
    assert np.array_equal(blas, np.cumsum(products[:, ::-1], axis=1)[:, -1])
    raw = np.sqrt(np.arange(1, 1025, dtype=np.float32))
    raw /= np.float32(np.linalg.norm(raw))
    assert raw @ raw != (raw.astype(np.float64) ** 2)[::-1].sum()


def test_the_same_seed_draws_the_same_vocabulary(stored):
    a, _ = Vocabulary.sample(stored, np.random.default_rng(4))
    b, _ = Vocabulary.sample(stored, np.random.default_rng(4))
    c, _ = Vocabulary.sample(stored, np.random.default_rng(5))
    assert np.array_equal(a.right, b.right) and np.array_equal(a.idf, b.idf)
    assert not np.array_equal(a.right, c.right)


def test_a_panorama_without_features_ranks_every_view(world, stored):
    index = StoredViewIndex.build(stored, np.random.default_rng(0))
    blank = extract_features(np.full((120, 720), 128, np.uint8))
    assert len(blank.descriptors) == 0
    assert not index.vocabulary.vector(blank).any()
    assert np.array_equal(index.ranking(blank), np.arange(len(stored)))
    assert scan(blank, index, top_k=4) == {}


def test_the_ranking_puts_most_feasible_views_first(world, stored):
    """Over 12 poses near random nodes, the best-ranked of 30 stored views hold most of the
    views the full pose difference finds feasible: measured 0.63 of them in the best 8 and
    0.78 in the best 12, where a random ranking holds 8/30 and 12/30 (and the best possible,
    with 5.6 feasible views per pose, 0.79 and 1.0)."""
    index = StoredViewIndex.build(stored, np.random.default_rng(0))
    rng = np.random.default_rng(12)
    xy = np.asarray(world.nodes.xy)
    feasible, found8, found12 = 0, 0, 0
    for i in rng.choice(len(xy), size=12, replace=False):
        pose = (xy[i][0] + rng.uniform(-0.3, 0.3), xy[i][1] + rng.uniform(-0.3, 0.3),
                rng.uniform(-np.pi, np.pi))  # fmt: skip
        current = _feat(world, pose)
        truth = {k for k, v in enumerate(stored) if pose_difference(v, current).feasible}
        order = index.ranking(current).tolist()
        feasible += len(truth)
        found8 += len(truth & set(order[:8]))
        found12 += len(truth & set(order[:12]))
        assert set(scan(current, index, top_k=8)) == truth & set(order[:8])
    assert feasible >= 40
    assert found8 / feasible >= 0.5
    assert found12 / feasible >= 0.65
