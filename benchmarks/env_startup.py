"""How long a process takes to build its environment, with the grasp searches' disk cache cold and warm.

Each measurement is a fresh ``python`` process that builds a recipe's training environment for the tasks (every
search its grasps need: synthesis, and on the Adroit's lift-tested recipes the lift test) and prints the seconds
from its start. The first process finds an empty cache (``MYODEX_CACHE`` in a temporary directory) and fills it; the
next ones read it, as a resumed run, an evaluation or the next run of an experiment does. Ratios are within one run.

    python benchmarks/env_startup.py [--tasks adroit14] [--recipe adroit-grip-lift-quiet] [--repeats 2] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from myodex.bench import write_record

BUILD = """
import json, sys, time
began = time.perf_counter()
from myodex.env import EnvConfig, MyoDexVecEnv
from myodex.overrides import apply_overrides
from myodex.rl.recipes import RECIPES
from myodex.tasks import resolve_tasks
config = apply_overrides(EnvConfig(), list(RECIPES[sys.argv[2]].env) + ["num_threads=1"])
MyoDexVecEnv(resolve_tasks(sys.argv[1]), config, seed=0).reset()
print(json.dumps({"seconds": time.perf_counter() - began}))
"""


def build_seconds(tasks: str, recipe: str, cache: str) -> float:
    env = {**os.environ, "MYODEX_CACHE": cache, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", BUILD, tasks, recipe], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="adroit14")
    parser.add_argument("--recipe", default="adroit-grip-lift-quiet")
    parser.add_argument("--repeats", type=int, default=2, help="warm processes after the cold one")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1 (the warm processes compared with the cold one)")
    with tempfile.TemporaryDirectory(prefix="myodex_cache_") as cache:
        cold = build_seconds(args.tasks, args.recipe, cache)
        warm = [build_seconds(args.tasks, args.recipe, cache) for _ in range(args.repeats)]
    best = min(warm)
    print(f"{args.recipe} on {args.tasks}: seconds to a built environment in a fresh process")
    print(f"{'cache':8s} {'seconds':>8s} {'x cold':>7s}")
    print(f"{'cold':8s} {cold:8.1f} {1.0:7.2f}")
    for seconds in warm:
        print(f"{'warm':8s} {seconds:8.1f} {seconds / cold:7.3f}")
    write_record(args.out, {"tasks": args.tasks, "recipe": args.recipe, "cold_s": cold, "warm_s": warm,
                            "warm_over_cold": best / cold})


if __name__ == "__main__":
    main()
