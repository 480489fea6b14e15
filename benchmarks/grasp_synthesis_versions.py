"""What each version of the grasp search (``EnvConfig.grasp_synthesis``) finds: per robot, task and version,
the thumb's and fingers' distances to the object, the thumb-finger opposition measured by the object's
surface normals (v2's measure, also applied to v1's grasp), the deepest overlap between two hand geoms,
the largest tendon-limit violation (the Adroit's coupled finger joints), the search time and whether the posture is
v2's bit for bit (v4 differs from v2 only where v2's search met an undefined surface normal).

    python benchmarks/grasp_synthesis_versions.py [--cases myohand:cup-drink1,myohand:stamp-stamp1,adroit:duck-lift,adroit:stamp-stamp1] \
        [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import time

import mujoco
import numpy as np

from myodex import physics
from myodex.bench import write_record
from myodex.env import EnvConfig
from myodex.env.grasp_synthesis import SYNTHESIS_VERSIONS, GraspCost, synthesised_grasp
from myodex.env.muscle_hold import robot_start
from myodex.env.retarget import tendon_violation
from myodex.robots import get_robot
from myodex.tasks import get_task


def measure(robot: str, task_name: str, version: str) -> dict:
    config, task, hand = EnvConfig(), get_task(task_name), get_robot(robot)
    model = physics.load_model(task.object, config.physics, robot)
    began = time.perf_counter()
    qpos, parts = synthesised_grasp(task_name, config.physics, config.pregrasp, robot, version=version)
    seconds = time.perf_counter() - began
    by_normals = GraspCost(model, robot_start(task_name, config.physics, config.pregrasp, robot),
                           model.body(task.object).id, hand, "v2")
    hand_geoms = set(by_normals.hand_geoms)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_fwdPosition(model, data)
    overlap = max([-c.dist for c in data.contact[:data.ncon] if c.geom1 in hand_geoms and c.geom2 in hand_geoms], default=0.0)
    return {"robot": robot, "task": task_name, "version": version, "thumb_mm": parts["thumb_mm"],
            "fingers_mm": parts["fingers_mm"], "normal_cosines": by_normals(qpos[:hand.robot_dofs])[1]["thumb_finger_cosine"],
            "own_cosines": parts["thumb_finger_cosine"], "self_overlap_mm": 1000 * max(overlap, 0.0),
            "tendon_violation_mm": 1000 * max(tendon_violation(model, qpos), 0.0), "seconds": seconds, "qpos": qpos}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default="myohand:cup-drink1,myohand:stamp-stamp1,adroit:duck-lift,adroit:stamp-stamp1",
                        help="comma list of ROBOT:TASK")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    os.environ["MYODEX_CACHE"] = "off"  # the search time is measured: no result read from the disk cache
    cases = [case.split(":") for case in args.cases.split(",")]
    if any(len(case) != 2 for case in cases):
        parser.error("--cases takes ROBOT:TASK pairs, e.g. adroit:duck-lift")
    rows = [measure(robot, task, version) for robot, task in cases for version in SYNTHESIS_VERSIONS]
    v2 = {(row["robot"], row["task"]): row["qpos"] for row in rows if row["version"] == "v2"}
    for row in rows:
        row["same_as_v2"] = bool(np.array_equal(row.pop("qpos"), v2[row["robot"], row["task"]]))
    print(f"{'robot':8s} {'task':14s} {'ver':3s} {'thumb':>6s} {'fingers (mm)':>26s} {'normal cos':>13s} "
          f"{'own cos':>13s} {'overlap':>8s} {'tendon':>7s} {'s':>5s} {'= v2':>5s}")
    for row in rows:
        fingers = ", ".join(f"{k} {v:.1f}" for k, v in row["fingers_mm"].items())
        cosines = lambda values: " / ".join(f"{v:.2f}" for v in values)
        print(f"{row['robot']:8s} {row['task']:14s} {row['version']:3s} {row['thumb_mm']:6.1f} {fingers:>26s} "
              f"{cosines(row['normal_cosines']):>13s} {cosines(row['own_cosines']):>13s} {row['self_overlap_mm']:6.1f}mm "
              f"{row['tendon_violation_mm']:5.2f}mm {row['seconds']:5.1f} {'yes' if row['same_as_v2'] else 'no':>5s}")
    write_record(args.out, {"rows": rows})


if __name__ == "__main__":
    main()
