"""Does a task learn sooner beside other tasks, or from a prior? Two runs of each task at the same samples of its own.

A multi-task run splits its envs between its tasks (``assign_tasks``: contiguous, counts differing by at most one), so
a task's own samples are the run's samples times its share of the envs. For each task of ``RUN`` this prints its
deterministic S (lifted S) at marks of its own samples in ``RUN`` and in the run ``--against`` names for it (a path
with ``{task}`` in it, e.g. each task's single-task run, or one run: another task set sharing some tasks), the own samples to each run's first solve (det S >=
the run's ``solved_success`` with lifted S >= ``--lifted``) and their ratio, and each run's best. A fine-tuning
against its scratch run is the one-task case.

    python benchmarks/own_samples.py RUN --against 'docs/results/learning/in-range-led-4ms-{task}-s0' \
        [--marks 0.2,0.3,0.4,0.5] [--lifted 0.5] [--out FILE]
"""

from __future__ import annotations

import argparse
from collections import Counter
from functools import cache
from pathlib import Path

from myodex.bench import write_record
from myodex.env.vec_env import assign_tasks
from myodex.rl import RunDirectory
from myodex.tasks import resolve_tasks


@cache
def curves(run: Path) -> tuple[float, dict[str, list[tuple[float, float, float]]]]:
    """The run's solved_success and, per task, the (own samples, det S, lifted S) of every deterministic evaluation,
    in order; a task's own samples are the run's times its fraction of the envs."""
    directory = RunDirectory(run)
    config = directory.stored_config()
    counts = Counter(task.name for task in assign_tasks(resolve_tasks(config["tasks"]), config["num_envs"]))
    share = {name: count / config["num_envs"] for name, count in counts.items()}
    out: dict[str, list[tuple[float, float, float]]] = {}
    for row in directory.read_metrics():
        if row["mode"] == "deterministic" and row["task"] in share:
            out.setdefault(row["task"], []).append((row["samples"] * share[row["task"]], row["success"],
                                                     row["lifted_success"]))
    return config["env"]["solved_success"], {task: sorted(points) for task, points in out.items()}


def at(points: list[tuple[float, float, float]], samples: float) -> tuple[float, float] | None:
    """The last evaluation at or before ``samples`` (None: none yet, or the run never got that far)."""
    if not points or points[-1][0] < samples:
        return None
    before = [p for p in points if p[0] <= samples]
    return (before[-1][1], before[-1][2]) if before else None


def first_solve(points, solved: float, lifted: float) -> float | None:
    return next((s for s, success, lift in points if success >= solved and lift >= lifted), None)


def cell(value: tuple[float, float] | None) -> str:
    return f"{value[0]:.2f} ({value[1]:.2f})" if value else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", help="the run directory to compare (multi-task, or a fine-tuning)")
    parser.add_argument("--against", required=True,
                        help="the other run of each task: a path with {task} in it, or one run for every shared task")
    parser.add_argument("--marks", default="0.2,0.3,0.4,0.5", help="own-sample marks, millions")
    parser.add_argument("--lifted", type=float, default=0.5, help="lifted S a solve also needs")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    run = Path(args.run)
    if not (run / "config.json").exists():
        parser.error(f"{run}: no config.json; give a training run's directory")
    marks = [float(m) * 1e6 for m in args.marks.split(",")]
    solved, mine = curves(run)
    print(f"own samples to a solve: det S >= {solved} with lifted S >= {args.lifted}; cells: "
          f"det S (lifted S), the other run | {run.name}")
    print(f"{'task':20s} | " + " | ".join(f"{m / 1e6:.2f}M" for m in marks) + " | solved at (other | this, ratio) | best")
    rows = []
    for task, points in mine.items():
        other_dir = Path(args.against.format(task=task))
        other_solved, others = curves(other_dir) if (other_dir / "config.json").exists() else (None, {})
        other = others.get(task)
        if not other:
            print(f"{task:20s} | no evaluation of it in {other_dir}")
            continue
        cells = [f"{cell(at(other, mark))} | {cell(at(points, mark))}" for mark in marks]
        solves = [first_solve(other, other_solved, args.lifted), first_solve(points, solved, args.lifted)]
        ratio = f", {solves[1] / solves[0]:.2f}x" if all(solves) else ""
        solved_cell = " | ".join(f"{s / 1e6:.2f}M" if s else "not" for s in solves) + ratio
        bests = [max(other, key=lambda p: p[1]), max(points, key=lambda p: p[1])]
        best_cell = " | ".join(f"{b[1]:.2f} at {b[0] / 1e6:.2f}M" for b in bests)
        print(f"{task:20s} | " + " || ".join(cells) + f" | {solved_cell} | {best_cell}", flush=True)
        rows.append({"task": task, "against": str(other_dir),
                     "at_marks": [{"own_samples": m, "other": at(other, m), "this": at(points, m)} for m in marks],
                     "solved_own_samples": {"other": solves[0], "this": solves[1]},
                     "best": {"other": bests[0], "this": bests[1]}})
    write_record(args.out, {"run": str(run), "against": args.against, "lifted": args.lifted, "rows": rows})


if __name__ == "__main__":
    main()
