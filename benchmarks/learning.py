"""The learning study: recipes x tasks x seeds at a sample budget, then a summary of what each learned.

Every run is a ``myodex train --recipe R --tasks T --seed S --samples N [--env KEY=VALUE ...]`` in
``RUN_ROOT/<recipe>-<task>-s<seed>`` (``--name`` changes the pattern),
run through the experiment runner (idempotent: finished runs are skipped, interrupted ones resume from
their last checkpoint, so the same command continues a study on a fresh machine). ``--summary-only``
skips training. The summary (Markdown table + curves of deterministic S, E and max lift over samples and
over wall time) goes to ``--out`` (default: RUN_ROOT/summary.md); nothing is written into tracked files
unless ``--out`` points there.

    python benchmarks/learning.py --recipes paper,shaped --tasks duck-lift,mug-drink3 --seeds 0 \\
        --samples 300000 --run-root runs/study --workers 2 [--env KEY=VALUE ...] [--name PATTERN] \\
        [--stop-at-success 0.8 [--stop-at-lifted-success 0.5]] [--summary-only] [--out FILE]

A run counts as solved at its first evaluation with deterministic S >= 0.8 and, where the reference lifts,
deterministic lifted S >= 0.5 (issue 10's target: sliding along the resting frames is not solving).

The seventeenth session's runs on the corrected masses at a 4 ms step, for example:

    python benchmarks/learning.py --recipes shaped-grasp-arm-annealed --tasks duck-lift,stamp-stamp1,cup-drink1 \\
        --samples 2500000 --env num_threads=1 --env substeps=5 --name "collision-mass-annealed-4ms-{task}-s{seed}" \\
        --run-root docs/results/learning --summary-only
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from myodex.experiments.jobs import TrainJob
from myodex.experiments.runner import run_plan
from myodex.experiments.specs import Plan, Run
from myodex.rl.recipes import get_recipe
from myodex.rl.run_dir import RunDirectory
from myodex.tasks import resolve_tasks

SOLVED = 0.8  # deterministic S
LIFTED_SOLVED = 0.5  # deterministic lifted S, where the reference lifts
MILESTONES = (100_000, 300_000, 500_000, 1_000_000, 2_500_000)  # samples at which S is reported


NAME = "{recipe}-{task}-s{seed}"  # run directory under RUN_ROOT


def run_name(recipe: str, task: str, seed: int, pattern: str = NAME) -> str:
    return pattern.format(recipe=recipe, task=task, seed=seed)


def plan(recipes, tasks, seeds, samples: int, eval_every: int, env=(), pattern: str = NAME,
         stop_at_success: float | None = None, stop_at_lifted_success: float | None = None) -> Plan:
    runs = Plan(spec="learning", scale=1.0, tasks=list(tasks))
    for recipe in recipes:
        for task in tasks:
            for seed in seeds:
                config = get_recipe(recipe).train_config(task, samples=samples, seed=seed, eval_every=eval_every,
                                                         checkpoint_every=eval_every, eval_episodes=5, env=env,
                                                         stop_at_success=stop_at_success,
                                                         stop_at_lifted_success=stop_at_lifted_success)
                runs.add(Run(run_name(recipe, task, seed, pattern), TrainJob(config)))
    return runs


def is_solved(row: dict) -> bool:
    """A deterministic evaluation row that solves its task: S >= 0.8 and, where the reference lifts, lifted S >= 0.5."""
    return row["success"] >= SOLVED and not row["lifted_success"] < LIFTED_SOLVED  # NaN: no lifted frame


def summarise(root: Path, recipes, tasks, seeds, pattern: str = NAME) -> tuple[list[dict], list[str]]:
    rows, lines = [], []
    lines += ["| recipe | task | seed | samples | wall (min) | samples to solved | minutes to solved | "
              + " | ".join(f"S @ {m / 1e6:g}M" for m in MILESTONES) + " | best S | max lift @ best (cm) | lifted S @ best | final S | final stochastic S / max lift (cm) / steps off table / lifted S |",
              "|" + "---|" * (11 + len(MILESTONES))]
    for recipe in recipes:
        for task in tasks:
            for seed in seeds:
                path = root / run_name(recipe, task, seed, pattern)
                rows_all = RunDirectory(path).read_metrics() if path.exists() else []
                det = [r for r in rows_all if r["mode"] == "deterministic"]
                stoch = [r for r in rows_all if r["mode"] == "stochastic"]
                if not det:
                    continue
                det.sort(key=lambda r: r["samples"])
                solved = next((r for r in det if is_solved(r)), None)
                best = max(det, key=lambda r: (r["success"], -r["samples"]))
                at = {m: next((r["success"] for r in reversed(det) if r["samples"] <= m), np.nan) if det[-1]["samples"] >= m else np.nan
                      for m in MILESTONES}
                row = {"recipe": recipe, "task": task, "seed": seed, "samples": det[-1]["samples"],
                       "wall_min": det[-1]["wall_time_s"] / 60, "curve": det}
                rows.append(row)
                to_solve = (f"{solved['samples']:,}", f"{solved['wall_time_s'] / 60:.0f}") if solved else ("-", "-")
                lines.append(
                    f"| {recipe} | {task} | {seed} | {row['samples']:,} | {row['wall_min']:.0f} | {to_solve[0]} | {to_solve[1]} | "
                    + " | ".join("-" if np.isnan(v) else f"{v:.3f}" for v in at.values())
                    + f" | {best['success']:.3f} | {best['max_lift'] * 100:.1f} | {best['lifted_success']:.2f} | {det[-1]['success']:.3f} | "
                    + (f"{stoch[-1]['success']:.3f} / {stoch[-1]['max_lift'] * 100:.1f} / {stoch[-1]['steps_off_table']:.1f} / "
                       f"{stoch[-1]['lifted_success']:.2f} |" if stoch else "- |"))
    return rows, lines


def plot(rows: list[dict], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("success", 1.0, "deterministic S"), ("object_error", 1000.0, "deterministic E (mm)"),
              ("max_lift", 100.0, "max lift (cm)"))
    fig, axes = plt.subplots(2, len(panels), figsize=(18, 8))
    for row in rows:
        label = f"{row['recipe']} {row['task']} s{row['seed']}"
        curve = row["curve"]
        for col, (key, scale, name) in enumerate(panels):
            y = [r[key] * scale for r in curve]
            axes[0, col].plot([r["samples"] / 1e6 for r in curve], y, label=label)
            axes[1, col].plot([r["wall_time_s"] / 60 for r in curve], y, label=label)
            axes[0, col].set_xlabel("samples (millions)")
            axes[1, col].set_xlabel("wall time (min)")
            for ax in axes[:, col]:
                ax.set_ylabel(name)
                ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--recipes", default="paper,shaped")
    parser.add_argument("--tasks", default="duck-lift,stamp-stamp1,mug-drink3,cup-drink1")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--samples", type=int, default=300_000)
    parser.add_argument("--eval-every", type=int, default=10, help="iterations between evaluations")
    parser.add_argument("--run-root", default="runs/study")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                        help="EnvConfig override on top of every recipe (repeatable), as on myodex train")
    parser.add_argument("--name", default=NAME, help=f"run directory pattern (default {NAME!r})")
    parser.add_argument("--stop-at-success", type=float, metavar="S",
                        help="end each run at its first evaluation with deterministic S >= S (e.g. 0.8, solved)")
    parser.add_argument("--stop-at-lifted-success", type=float, metavar="L",
                        help="and with deterministic lifted S >= L where the reference lifts (e.g. 0.5)")
    parser.add_argument("--summary-only", action="store_true")
    parser.add_argument("--out", help="summary Markdown (default: RUN_ROOT/summary.md; curves beside it)")
    args = parser.parse_args()
    recipes = [get_recipe(name).name for name in args.recipes.split(",")]
    tasks = [t.name for t in resolve_tasks(args.tasks)]
    seeds = [int(s) for s in args.seeds.split(",")]
    root = Path(args.run_root)
    if not args.summary_only:
        study = plan(recipes, tasks, seeds, args.samples, args.eval_every, args.env, args.name, args.stop_at_success,
                     args.stop_at_lifted_success)
        run_plan(study, root, workers=args.workers)
    rows, lines = summarise(root, recipes, tasks, seeds, args.name)
    out = Path(args.out) if args.out else root / "summary.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    figure = plot(rows, out.with_suffix(".png")) if rows else None
    text = "\n".join(lines + (["", f"![curves]({figure.name})"] if figure else [])) + "\n"
    out.write_text(text)
    print(text)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
