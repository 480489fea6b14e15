"""What do the objects weigh, as shipped and with ``PhysicsConfig.object_mass="collision"``? The compiled body
mass under both settings, how much of the shipped mass is the render mesh (its own solid at MuJoCo's default
density, on top of the convex decomposition at myosuite's 1250 kg/m^3), and how far the centre of mass moves.

    python benchmarks/object_masses.py [--tasks all] [--robot myohand] [--out FILE]
"""

from __future__ import annotations

import argparse

import numpy as np

from myodex import physics
from myodex.bench import write_record
from myodex.physics import PhysicsConfig
from myodex.tasks import resolve_tasks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="all", help="tasks whose objects to weigh (a set or a comma list)")
    parser.add_argument("--robot", default="myohand", choices=["myohand", "adroit"])
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    objects = sorted({task.object for task in resolve_tasks(args.tasks)})
    print(f"{'object':16s} | shipped (kg) | collision (kg) | render mesh share of shipped | COM moves (mm)")
    rows = []
    for name in objects:
        masses, centres = {}, {}
        for setting in ("myosuite", "collision"):
            model = physics.load_model(name, PhysicsConfig(object_mass=setting), robot=args.robot)
            masses[setting] = float(model.body_mass[model.body(name).id])
            centres[setting] = model.body_ipos[model.body(name).id]
        share = 1.0 - masses["collision"] / masses["myosuite"]
        com_shift = float(np.linalg.norm(centres["collision"] - centres["myosuite"]))
        rows.append({"object": name, "shipped_kg": masses["myosuite"], "collision_kg": masses["collision"],
                     "render_mesh_share": share, "com_shift_m": com_shift})
        print(f"{name:16s} | {masses['myosuite']:12.3f} | {masses['collision']:14.3f} | {100 * share:27.1f} % "
              f"| {1000 * com_shift:14.1f}")
    shares = sorted(row["render_mesh_share"] for row in rows)
    print(f"{len(rows)} objects: the render mesh is {100 * shares[0]:.0f}-{100 * shares[-1]:.0f} % of the shipped mass "
          f"(median {100 * shares[len(shares) // 2]:.0f} %); the centre of mass moves up to "
          f"{1000 * max(row['com_shift_m'] for row in rows):.1f} mm")
    write_record(args.out, {"robot": args.robot, "rows": rows})


if __name__ == "__main__":
    main()
