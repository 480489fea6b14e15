"""Does the lift test give the Adroit's action 0 a grasp that carries? Kinematic (v2) against lift-tested (v6) grasps.

Per task: the lift test's own numbers (``env/lift_test.py``: the mean height of the object over the hold after the
hand closes from the pre-grasp and the arm rises 10 cm, halved while it still touches the table; v2's grasp and the
search's best) and one episode of action 0 under a recipe's environment (``--recipe``, default ``adroit-grip-lift``,
with its start and weight curricula off: a pre-grasp start, the full object weight), once with its grasp_synthesis
and once with v2's: the hand closes on the grasp while the reference object rests, the arm carries it along the
reference. Deterministic (no timing), so it may run beside training. About 15-40 s per task on one core.

    python benchmarks/adroit_lift_test.py [--tasks adroit14] [--recipe adroit-grip-lift] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import write_record
from myodex.env import EnvConfig, MyoDexVecEnv
from myodex.env.grasp_synthesis import LIFT_TESTED_VERSIONS, synthesised_grasp
from myodex.overrides import apply_overrides
from myodex.rl.recipes import RECIPES
from myodex.tasks import resolve_tasks

PLAIN_START = ("grasp_init=0", "held_init=0", "object_weight=1", "substeps=5", "num_threads=1")


def action_zero(task: str, config: EnvConfig) -> dict:
    """One episode of action 0: the paper's metrics and the lift."""
    env = MyoDexVecEnv([resolve_tasks(task)[0]], config, seed=0)
    env.reset()
    while True:
        _, _, done, infos = env.step(np.zeros((1, env.batch.action_size), np.float32))
        if done[0]:
            return infos[0]["episode_metrics"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="adroit14")
    parser.add_argument("--recipe", default="adroit-grip-lift")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    tested = apply_overrides(EnvConfig(), list(RECIPES[args.recipe].env) + list(PLAIN_START))
    if tested.robot != "adroit" or tested.grasp_synthesis not in LIFT_TESTED_VERSIONS:
        raise SystemExit(f"--recipe {args.recipe} is not a lift-tested Adroit recipe (robot=adroit, grasp_synthesis "
                         f"one of {sorted(LIFT_TESTED_VERSIONS)})")
    kinematic = apply_overrides(tested, [f"grasp_synthesis={LIFT_TESTED_VERSIONS[tested.grasp_synthesis]}"])
    rows = []
    print(f"Adroit, {args.recipe} (pre-grasp start, full weight): the lift test (cm) and one episode of action 0")
    print(f"{'task':18s} {'v2 lift':>8s} {'v6 lift':>8s} {'push':>6s} | {'action 0, v2: S, max lift, off table':>38s} | "
          f"{'v6: S, max lift, off table':>28s}")
    for task in resolve_tasks(args.tasks):
        parts = synthesised_grasp(task.name, tested.physics, tested.pregrasp, "adroit", version=tested.grasp_synthesis)[1]
        before, after = action_zero(task.name, kinematic), action_zero(task.name, tested)
        row = {"task": task.name, **{k: parts[k] for k in ("kinematic_lift_cm", "lift_cm", "push_cm")},
               **{f"{name}_{k}": m[k] for name, m in (("v2", before), ("v6", after))
                  for k in ("success", "max_lift", "steps_off_table", "episode_length")}}
        rows.append(row)
        print(f"{task.name:18s} {row['kinematic_lift_cm']:8.1f} {row['lift_cm']:8.1f} {row['push_cm']:6.1f} | "
              f"{row['v2_success']:20.3f} {100 * row['v2_max_lift']:7.1f}cm {row['v2_steps_off_table']:5d} | "
              f"{row['v6_success']:10.3f} {100 * row['v6_max_lift']:7.1f}cm {row['v6_steps_off_table']:5d}", flush=True)
    lifted = {name: sum(r[f"{name}_steps_off_table"] > 0 for r in rows) for name in ("v2", "v6")}
    print(f"action 0 takes the object off the table on {lifted['v2']} of {len(rows)} tasks with v2's grasp, "
          f"{lifted['v6']} with v6's; the lift test lifts (> 1 cm) {sum(r['kinematic_lift_cm'] > 1 for r in rows)} "
          f"with v2's, {sum(r['lift_cm'] > 1 for r in rows)} with v6's")
    write_record(args.out, {"settings": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
