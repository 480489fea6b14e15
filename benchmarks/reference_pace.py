"""How soon and how fast does each reference move its object? The time a policy has to close a grasp.

An episode starts at t = 0 at the pre-grasp, and the object leaves the table when its reference does: the policy must
have closed a grasp that holds by then. Per task, from the reference object trajectory alone: its frames, the first
frame with the object 2 cm above its start (``lift_height``, where ``lifted_success`` starts counting), the first
frame 25 cm from its start (the evaluation's ``object_fail_distance``: an object left on the table has failed by then),
and the object's peak speed. With ``--run RUN`` the run's last deterministic evaluation is joined per task (episode
length, S, highest lift), to see which tasks end early.

    python benchmarks/reference_pace.py [--tasks myodex14] [--run docs/results/learning/RUN] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex.bench import write_record
from myodex.env.config import EnvConfig
from myodex.rl import RunDirectory
from myodex.tasks import resolve_tasks

LIFT_HEIGHT = EnvConfig().reward.lift_height  # where lifted_success starts counting (m)
FAIL_DISTANCE = EnvConfig().object_fail_distance  # the evaluation's termination distance (m)


def first_frame(mask: np.ndarray) -> int | None:
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None


def pace(task) -> dict:
    reference = task.reference
    position = reference.object_pose_at(reference.times)[0]
    rise = position[:, 2] - position[0, 2]
    travel = np.linalg.norm(position - position[0], axis=1)
    speed = np.linalg.norm(np.diff(position, axis=0), axis=1) / np.diff(reference.times)
    return {"task": task.name, "frames": len(reference.times),
            "first_lifted_frame": first_frame(rise >= LIFT_HEIGHT),
            "first_far_frame": first_frame(travel > FAIL_DISTANCE),
            "peak_speed_m_s": float(speed.max())}


def last_evaluation(run: RunDirectory) -> dict[str, dict]:
    """Per task, the last deterministic evaluation row of a run (empty: none yet)."""
    rows = [r for r in run.read_metrics() if r["mode"] == "deterministic"]
    last = max((r["iteration"] for r in rows), default=None)
    return {r["task"]: r for r in rows if r["iteration"] == last}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="myodex14")
    parser.add_argument("--run", default=None, help="a run directory whose last evaluation to join")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    evaluation = last_evaluation(RunDirectory(args.run)) if args.run else {}
    if args.run and not evaluation:
        parser.error(f"--run {args.run}: no deterministic evaluation in its metrics.csv (give a training run's directory)")
    header = f"{'task':20s} | frames | 2 cm up at | 25 cm away at | peak speed"
    print(header + (" | run: episode length, S, highest lift" if evaluation else ""))
    rows = []
    for task in resolve_tasks(args.tasks):
        row = pace(task)
        line = (f"{task.name:20s} | {row['frames']:6d} | {str(row['first_lifted_frame']):>10s} | "
                f"{str(row['first_far_frame']):>13s} | {row['peak_speed_m_s']:6.2f} m/s")
        if task.name in evaluation:
            r = evaluation[task.name]
            row["run"] = {"episode_length": r["episode_length"], "success": r["success"], "max_lift_m": r["max_lift"]}
            line += f" | {row['run']['episode_length']:4.0f}, {row['run']['success']:.2f}, {100 * row['run']['max_lift_m']:.0f} cm"
        rows.append(row)
        print(line, flush=True)
    write_record(args.out, {"tasks": args.tasks, "run": args.run, "rows": rows})


if __name__ == "__main__":
    main()
