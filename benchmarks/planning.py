"""Trajectory optimisation per task (issue 10, lever e2): what `myodex plan`'s CEM reaches from the pre-grasp under
a recipe's action map, at what compute, and how each plan fails.

Each task is planned as `myodex plan` plans it (open loop over spline knots, then the receding-horizon refinement
where `--plan receding_window=W` asks for it), and its plan is played once from t = 0 under the evaluation protocol
for the episode's metrics. The verdict names the failure: ended early (the object left the 0.25 m limit), held or
slid on the table (never 2 cm up), or lifted off its reference (up, but not tracked on the lifted frames).

    python benchmarks/planning.py [--tasks duck-lift,stamp-stamp1,mug-drink3,cup-drink1] [--recipe R]
        [--plan KEY=VALUE ...] [--out FILE]

Prints a table; writes JSON only where ``--out FILE`` says.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from myodex.bench import write_record
from myodex.env import TrackingBatch
from myodex.env.plans import Plan
from myodex.overrides import apply_overrides
from myodex.rl.planning import PlanConfig, plan_task, score_sequences
from myodex.rl.recipes import DEFAULT_RECIPE, get_recipe
from myodex.tasks import resolve_tasks

PANEL = "duck-lift,stamp-stamp1,mug-drink3,cup-drink1"


def verdict(metrics: dict, horizon: int, lift_height: float) -> str:
    if metrics["success"] >= 0.8 and not metrics["lifted_success"] < 0.5:
        return "solved"
    if metrics["episode_length"] < horizon:
        return "ended early"
    if metrics["max_lift"] < lift_height:
        return "held or slid on the table"
    return "lifted off its reference"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=PANEL)
    parser.add_argument("--recipe", default=DEFAULT_RECIPE, help="the action map and physics planned under")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override")
    parser.add_argument("--plan", action="append", default=[], metavar="KEY=VALUE",
                        help="PlanConfig override, e.g. receding_window=15")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()

    tasks = resolve_tasks(args.tasks)
    env = apply_overrides(get_recipe(args.recipe).env_config(), args.env)
    config = apply_overrides(PlanConfig(), args.plan)
    rows = []
    print(f"recipe {args.recipe}, plan {' '.join(args.plan) or 'defaults'}")
    print(f"{'task':16s} {'S':>6s} {'lifted S':>8s} {'max lift':>8s} {'off table':>9s} {'steps':>7s} "
          f"{'rollouts':>8s} {'minutes':>7s}  verdict")
    for task in tasks:
        plan = plan_task(task, env, config)
        played = TrackingBatch([task], env.for_evaluation(), seed=config.seed)  # once from t = 0, as evaluated
        metrics = score_sequences(played, plan.actions[None].astype(float), config)[1][0]
        row = {"task": task.name, "success": metrics["success"], "lifted_success": metrics["lifted_success"],
               "max_lift_m": metrics["max_lift"], "steps_off_table": metrics["steps_off_table"],
               "episode_length": metrics["episode_length"], "horizon": task.horizon, "rollouts": plan.rollouts,
               "samples": plan.samples, "minutes": plan.seconds / 60, "verdict": verdict(metrics, task.horizon, env.reward.lift_height),
               "planned_success": plan.success}
        rows.append(row)
        lifted = "-" if np.isnan(row["lifted_success"]) else f"{row['lifted_success']:.3f}"
        print(f"{task.name:16s} {row['success']:6.3f} {lifted:>8s} {row['max_lift_m'] * 100:6.1f}cm "
              f"{row['steps_off_table']:9.0f} {row['episode_length']:3d}/{task.horizon:<3d} {row['rollouts']:8d} "
              f"{row['minutes']:7.1f}  {row['verdict']}")
    write_record(args.out, {"recipe": args.recipe, "env": args.env, "plan": args.plan, "rows": rows,
                            "machine": platform.node(), "date": time.strftime("%Y-%m-%d %H:%M:%S")})


if __name__ == "__main__":
    main()
