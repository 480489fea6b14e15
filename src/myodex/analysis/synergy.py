"""Muscle synergies (paper: "Discussion on the role of synergies", appendix "Synergy probing").

A policy is played on a task (5 rollouts); the 39 muscle activations (MuJoCo's activation state,
0..1) over time form A (39 x T). Non-negative matrix factorisation A ~ W H gives k synergies: the
columns of W (39 muscle weights each), H their activation over time.

- VAF(k) = 100 (1 - ||A - W H||^2 / ||A||^2), for k = 1..K, per policy over all its tasks' data.
- Similar synergies between two tasks: each task's A is factorised alone with K synergies; a synergy
  of task i and one of task j are similar when the cosine of their W columns is >= 0.8. Synergies are
  paired one-to-one (the assignment maximising total similarity), so one synergy is never counted
  twice; the count is the number of pairs above the threshold. Reported as mean +- std over all task
  pairs and 10 NMF random seeds.

A "subject" is one (policy, task). Similarity is computed within groups: all single-task policies
together (experts, each played on its own task), and each multi-task policy alone (across its
tasks); the top-level mean +- std pools the pairs of every group.
"""

from __future__ import annotations

import csv
import json
import warnings
from dataclasses import dataclass, field
from itertools import combinations
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from myodex.env.rollout import rollout
from myodex.env.tracking import NUM_MUSCLES, TrackingBatch
from myodex.rl.policy import TrainedPolicy
from myodex.robots import get_robot
from myodex.tasks import Task

SIMILARITY_THRESHOLD = 0.8


def record_activations(policy: TrainedPolicy, task: Task, rollouts: int = 5, deterministic: bool = True,
                       seed: int = 0) -> np.ndarray:
    """Muscle activations (39 x total steps) of ``rollouts`` full episodes, concatenated in time."""
    get_robot(policy.train_config.env.robot).require_myohand("the muscle synergy analysis")
    batch = TrackingBatch([task] * rollouts, policy.train_config.env.for_evaluation(), seed=seed)
    rng = np.random.default_rng([seed, 3])
    traces: list[list[np.ndarray]] = [[] for _ in range(rollouts)]
    for done in rollout(batch, lambda observation: batch.step(policy.act(observation, deterministic, rng))):
        activation = batch.backend.act[:, -NUM_MUSCLES:]
        for i in np.flatnonzero(done.first_episode):
            traces[i].append(activation[i].copy())
    return np.clip(np.concatenate([np.array(t).T for t in traces], axis=1), 0.0, 1.0)


def factorise(activations: np.ndarray, k: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """NMF (scikit-learn, random init seeded so different seeds give different local optima)."""
    from sklearn.decomposition import NMF

    model = NMF(n_components=k, init="random", random_state=seed, max_iter=2000, tol=1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ConvergenceWarning on near-exact fits is harmless here
        w = model.fit_transform(activations)
    return w, model.components_


def vaf(activations: np.ndarray, w: np.ndarray, h: np.ndarray) -> float:
    residual = activations - w @ h
    return float(100.0 * (1.0 - np.sum(residual**2) / np.sum(activations**2)))


def vaf_curve(activations: np.ndarray, max_synergies: int, seed: int = 0) -> list[float]:
    return [vaf(activations, *factorise(activations, k, seed)) for k in range(1, max_synergies + 1)]


def synergies_needed(curve: Sequence[float], threshold: float) -> int | None:
    """Smallest k whose VAF reaches ``threshold`` percent (None: not within the curve)."""
    return next((k for k, value in enumerate(curve, 1) if value >= threshold), None)


def similar_synergy_count(w_a: np.ndarray, w_b: np.ndarray, threshold: float = SIMILARITY_THRESHOLD) -> int:
    """Synergies (columns) of ``w_a`` and ``w_b`` paired one-to-one with cosine >= ``threshold``."""
    from scipy.optimize import linear_sum_assignment

    a = w_a / np.maximum(np.linalg.norm(w_a, axis=0, keepdims=True), 1e-12)
    b = w_b / np.maximum(np.linalg.norm(w_b, axis=0, keepdims=True), 1e-12)
    cosine = a.T @ b
    rows, cols = linear_sum_assignment(-cosine)
    return int(np.sum(cosine[rows, cols] >= threshold))


@dataclass
class Subject:
    label: str  # policy label
    task: str
    activations: np.ndarray


@dataclass
class SynergyResult:
    policies: list[dict[str, Any]]
    similarity_groups: list[dict[str, Any]]
    similar_synergies_mean: float | None
    similar_synergies_std: float | None
    subjects: list[dict[str, Any]] = field(default_factory=list)


def similarity_between_tasks(subjects: Sequence[Subject], synergies: int, seeds: int) -> dict[str, Any]:
    """Counts of similar synergies for every pair of subjects on different tasks, over NMF seeds
    (``counts`` keeps every value so groups can be pooled)."""
    pairs = [(i, j) for i, j in combinations(range(len(subjects)), 2) if subjects[i].task != subjects[j].task]
    counts = np.zeros((seeds, len(pairs)))
    for seed in range(seeds):
        bases = [factorise(s.activations, synergies, seed)[0] for s in subjects]
        for p, (i, j) in enumerate(pairs):
            counts[seed, p] = similar_synergy_count(bases[i], bases[j])
    names = [f"{s.label}:{s.task}" for s in subjects]
    matrix = np.full((len(subjects), len(subjects)), np.nan)
    for p, (i, j) in enumerate(pairs):
        matrix[i, j] = matrix[j, i] = counts[:, p].mean()
    return {
        "synergies": synergies, "threshold": SIMILARITY_THRESHOLD, "seeds": seeds, "pairs": len(pairs),
        "similar_synergies_mean": float(counts.mean()) if pairs else None,
        "similar_synergies_std": float(counts.std()) if pairs else None,
        "per_seed_mean": counts.mean(axis=1).tolist() if pairs else [],
        "counts": counts.ravel().tolist(),
        "subjects": names, "matrix": matrix.tolist(),
        "pair_counts": [{"a": names[i], "b": names[j], "mean": float(counts[:, p].mean()), "std": float(counts[:, p].std())}
                        for p, (i, j) in enumerate(pairs)],
    }


def analyse(policies: Sequence[tuple[str, TrainedPolicy, Sequence[Task]]], rollouts: int = 5, max_synergies: int = 20,
            similarity_synergies: int = 12, seeds: int = 10, deterministic: bool = True, seed: int = 0) -> SynergyResult:
    """VAF curves per policy and cross-task synergy similarity over all (policy, task) subjects."""
    subjects: list[Subject] = []
    rows = []
    for label, policy, tasks in policies:
        mine = [Subject(label, t.name, record_activations(policy, t, rollouts, deterministic, seed)) for t in tasks]
        subjects += mine
        data = np.concatenate([s.activations for s in mine], axis=1)
        curve = vaf_curve(data, min(max_synergies, NUM_MUSCLES), seed)
        rows.append({"policy": label, "checkpoint": str(policy.path), "iteration": policy.iteration,
                     "tasks": [t.name for t in tasks], "steps": int(data.shape[1]), "vaf": curve,
                     "n_synergies_vaf80": synergies_needed(curve, 80.0), "n_synergies_vaf90": synergies_needed(curve, 90.0)})
    single = {label for label, _, tasks in policies if len(tasks) == 1}
    groups = [("single-task policies", [s for s in subjects if s.label in single])] if len(single) > 1 else []
    groups += [(label, [s for s in subjects if s.label == label]) for label, _, tasks in policies if len(tasks) > 1]
    similarity = []
    for name, members in groups:
        similarity.append({"group": name, **similarity_between_tasks(members, similarity_synergies, seeds)})
    pooled = [c for g in similarity for c in g["counts"]]
    summary = [{"policy": s.label, "task": s.task, "steps": int(s.activations.shape[1]),
                "mean_activation": float(s.activations.mean())} for s in subjects]
    return SynergyResult(rows, similarity, float(np.mean(pooled)) if pooled else None,
                         float(np.std(pooled)) if pooled else None, summary)


def write_outputs(result: SynergyResult, out: Path) -> Path:
    """synergy.json (every number), vaf.csv, similarity.csv, vaf.png and one similarity matrix per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    out.mkdir(parents=True, exist_ok=True)
    data = {"policies": result.policies, "similar_synergies_mean": result.similar_synergies_mean,
            "similar_synergies_std": result.similar_synergies_std,
            "similarity_groups": [{k: v for k, v in g.items() if k != "counts"} for g in result.similarity_groups],
            "subjects": result.subjects}
    (out / "synergy.json").write_text(json.dumps(data, indent=1))
    with open(out / "vaf.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["policy", "k", "vaf"])
        for row in result.policies:
            writer.writerows([row["policy"], k, round(v, 4)] for k, v in enumerate(row["vaf"], 1))
    with open(out / "similarity.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["group", "a", "b", "similar_synergies_mean", "similar_synergies_std"])
        for group in result.similarity_groups:
            writer.writerows([group["group"], p["a"], p["b"], round(p["mean"], 4), round(p["std"], 4)] for p in group["pair_counts"])
    fig, ax = plt.subplots(figsize=(6, 4))
    for row in result.policies:
        ax.plot(range(1, len(row["vaf"]) + 1), row["vaf"], marker=".", label=row["policy"])
    for level in (80, 90):
        ax.axhline(level, color="gray", ls="--", lw=0.8)
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlabel("number of synergies k")
    ax.set_ylabel("VAF (%)")
    ax.set_ylim(min(50, min(min(r["vaf"]) for r in result.policies)), 100.5)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "vaf.png", dpi=110)
    plt.close(fig)
    for index, group in enumerate(result.similarity_groups):
        matrix = np.array(group["matrix"], dtype=float)
        fig, ax = plt.subplots(figsize=(1.2 + 0.45 * len(matrix), 0.8 + 0.45 * len(matrix)))
        image = ax.imshow(matrix, cmap="viridis", vmin=0, vmax=group["synergies"])
        labels = [name.split(":", 1)[1] for name in group["subjects"]]
        ax.set_xticks(range(len(labels)), labels, rotation=90, fontsize=7)
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        fig.colorbar(image, ax=ax, label=f"similar synergies (cos >= {group['threshold']}) of {group['synergies']}")
        ax.set_title(f"{group['group']}: {group['similar_synergies_mean']:.2f} ± {group['similar_synergies_std']:.2f}", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / f"similarity_{index}.png", dpi=110)
        plt.close(fig)
    return out / "synergy.json"
