"""Compute the Adroit pre-grasps (``src/myodex/data/adroit_pregrasps.json``) by retargeting the MyoHand's.

For every task (or ``--tasks``): the MyoHand's repaired pre-grasp under the default physics,
retargeted onto the Adroit by ``myodex.env.retarget.retarget`` (keypoint DLS IK, then pushed out of
penetration). Stores per task the 36-value qpos and the residuals; prints a summary table.

    PYTHONPATH=src python scripts/adroit_pregrasps.py               # all tasks (about 5 s each, one core)
    PYTHONPATH=src python scripts/adroit_pregrasps.py --tasks duck-lift --out /tmp/x.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from myodex import physics
from myodex.env.muscle_hold import repaired_pregrasp
from myodex.env.retarget import KEYPOINT_NAMES, retarget
from myodex.robots import ROBOTS
from myodex.system import write_atomic
from myodex.tasks import resolve_tasks

OUT = Path(__file__).resolve().parents[1] / "src" / "myodex" / "data" / "adroit_pregrasps.json"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", default="all")
    parser.add_argument("--out", default=str(OUT))
    args = parser.parse_args()
    out = Path(args.out)
    stored = json.loads(out.read_text())["tasks"] if out.is_file() else {}
    adroit = ROBOTS["adroit"]
    config = physics.PhysicsConfig()
    for task in resolve_tasks(args.tasks):
        start = time.perf_counter()
        myohand, model = physics.load_model(task.object, config), physics.load_model(task.object, config, "adroit")
        result = retarget(myohand, repaired_pregrasp(task.name, config), model, adroit.robot_dofs,
                          model.body(task.object).id)
        stored[task.name] = {
            "qpos": [round(float(v), 6) for v in result.qpos],
            "residual_mm": dict(zip(KEYPOINT_NAMES, (1000 * result.residual).round(2).tolist())),
            "residual_ik_mm": dict(zip(KEYPOINT_NAMES, (1000 * result.residual_ik).round(2).tolist())),
            "penetration_mm": round(1000 * result.penetration, 2),
            "self_penetration_mm": round(1000 * result.self_penetration, 2),
            "tendon_violation_mm": round(1000 * result.tendon_violation, 3),
        }
        print(f"{task.name:26s} mean {1000 * result.residual.mean():5.1f} mm  max {1000 * result.residual.max():5.1f} mm  "
              f"tips {1000 * result.residual[:5].mean():5.1f} mm  penetration {1000 * result.penetration:4.1f} / self {1000 * result.self_penetration:4.1f} mm  "
              f"({time.perf_counter() - start:.1f} s)", flush=True)
        document = {"source": "scripts/adroit_pregrasps.py: the MyoHand's repaired pre-grasp (default physics) "
                              "retargeted onto the Adroit (myodex.env.retarget)",
                    "keypoints": list(KEYPOINT_NAMES), "tasks": dict(sorted(stored.items()))}
        out.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(out, json.dumps(document, indent=1).encode())
    residual = np.array([[v for v in stored[name]["residual_mm"].values()] for name in stored])
    print(f"{len(stored)} tasks: mean keypoint residual {residual.mean():.1f} mm (median task "
          f"{np.median(residual.mean(axis=1)):.1f}, worst task {residual.mean(axis=1).max():.1f}); "
          f"fingertips {residual[:, :5].mean():.1f} mm -> {out}")


if __name__ == "__main__":
    main()
