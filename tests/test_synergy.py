import csv
import json

import numpy as np
import pytest

from myodex.analysis.synergy import (
    analyse, factorise, record_activations, similar_synergy_count, synergies_needed, vaf, vaf_curve, write_outputs,
)
from myodex.rl import PPOConfig, TrainConfig, TrainedPolicy, train
from myodex.tasks import get_task
from pngcheck import LINE_COLOURS, colour_pixels, read_png


def _planted(k, steps=400, seed=0, w=None):
    rng = np.random.default_rng(seed)
    w = rng.uniform(0, 1, (39, k)) * (rng.uniform(0, 1, (39, k)) > 0.5) if w is None else w
    h = rng.uniform(0, 1, (k, steps))
    return w, h, w @ h


def test_vaf_of_an_exact_factorisation_is_100_and_known_rank_is_recovered():
    w, h, a = _planted(3)
    assert vaf(a, w, h) == pytest.approx(100.0)
    curve = vaf_curve(a, 6)
    assert curve[2] > 99.9 and curve[0] < 95.0
    assert synergies_needed(curve, 99.0) == 3
    assert synergies_needed([50, 60], 90.0) is None


def test_similarity_counts_planted_shared_synergies():
    rng = np.random.default_rng(1)
    shared = np.zeros((39, 2))
    shared[0:5, 0], shared[5:10, 1] = 1.0, 1.0
    only_a = np.zeros((39, 2))
    only_a[10:15, 0], only_a[15:20, 1] = 1.0, 1.0
    only_b = np.zeros((39, 2))
    only_b[20:25, 0], only_b[25:30, 1] = 1.0, 1.0
    w_a, w_b = np.hstack([shared, only_a]), np.hstack([only_b, shared])[:, ::-1]
    assert similar_synergy_count(w_a, w_b) == 2
    assert similar_synergy_count(w_a, w_a) == 4
    # recovered by NMF from activations, not just from the planted bases
    a = w_a @ rng.uniform(0, 1, (4, 300))
    b = w_b @ rng.uniform(0, 1, (4, 300))
    assert similar_synergy_count(factorise(a, 4, 0)[0], factorise(b, 4, 0)[0]) == 2


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    run = tmp_path_factory.mktemp("syn")
    config = TrainConfig(tasks="mouse-lift,cylindersmall-lift", iterations=1, num_envs=4, eval_every=0, eval_episodes=1,
                         ppo=PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=1))
    train(config, run, progress=False)
    return TrainedPolicy.load(run)


def test_real_rollout_activations(tiny_policy):
    task = get_task("cylindersmall-lift")
    acts = record_activations(tiny_policy, task, rollouts=2, deterministic=False)
    assert acts.shape[0] == 39 and acts.shape[1] >= 2 * 5
    assert acts.min() >= 0.0 and acts.max() <= 1.0 and acts.max() > 0.01
    assert acts.shape[1] <= 2 * task.horizon


def test_analyse_writes_every_number(tiny_policy, tmp_path):
    result = analyse([("tiny", tiny_policy, [get_task("mouse-lift"), get_task("cylindersmall-lift")])],
                     rollouts=1, max_synergies=4, similarity_synergies=3, seeds=2, deterministic=False)
    path = write_outputs(result, tmp_path)
    data = json.loads(path.read_text())
    policy = data["policies"][0]
    assert len(policy["vaf"]) == 4 and all(0 <= v <= 100 for v in policy["vaf"]) and policy["vaf"][-1] >= policy["vaf"][0] - 1
    assert {"n_synergies_vaf80", "n_synergies_vaf90"} <= set(policy)
    assert data["similarity_groups"][0]["pairs"] == 1 and 0 <= data["similar_synergies_mean"] <= 3
    # the tables hold the numbers of synergy.json
    with open(tmp_path / "vaf.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["policy"], int(r["k"])) for r in rows] == [(policy["policy"], k) for k in range(1, 5)]
    np.testing.assert_allclose([float(r["vaf"]) for r in rows], policy["vaf"], atol=1e-4)
    group = data["similarity_groups"][0]
    with open(tmp_path / "similarity.csv", newline="") as handle:
        pairs = list(csv.DictReader(handle))
    assert [(p["group"], p["a"], p["b"]) for p in pairs] == [(group["group"], c["a"], c["b"]) for c in group["pair_counts"]]
    np.testing.assert_allclose([float(p["similar_synergies_mean"]) for p in pairs], [c["mean"] for c in group["pair_counts"]],
                               atol=1e-4)
    # the figures are complete PNGs of their figure size that show the data
    vaf_png = read_png(tmp_path / "vaf.png", (660, 440))  # 6 x 4 in at 110 dpi
    assert colour_pixels(vaf_png, LINE_COLOURS[0]) > 150  # the policy's VAF curve (and its legend entry)
    n = len(group["subjects"])
    matrix_png = read_png(tmp_path / "similarity_0.png", (round((1.2 + 0.45 * n) * 110), round((0.8 + 0.45 * n) * 110)))
    import matplotlib

    for value in {v for row in group["matrix"] for v in row if v == v}:  # NaN: the diagonal, left blank
        cell = matplotlib.colors.to_hex(matplotlib.colormaps["viridis"](value / group["synergies"]))
        assert colour_pixels(matrix_png, cell, tolerance=3) > 200, (value, cell)  # its matrix cells in its colour
