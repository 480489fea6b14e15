"""``myodex`` command line. Machine-readable output (``--json``) is part of the contract."""

from __future__ import annotations

import argparse
import json
import signal
import sys
from typing import Sequence


def _cmd_tasks(args: argparse.Namespace) -> int:
    from myodex.tasks import resolve_tasks

    rows = []
    for task in resolve_tasks(args.set):
        pos_std, rot_std = task.spread
        rows.append({
            "name": task.name, "object": task.object, "horizon": task.horizon,
            "duration": round(task.duration, 3), "position_spread_m": round(pos_std, 5),
            "rotation_spread_rad": round(rot_std, 5),
        })
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(f"{'task':26s} {'object':15s} {'horizon':>7s} {'dur (s)':>7s} {'pos std (m)':>11s} {'rot std (rad)':>13s}")
    for r in rows:
        print(f"{r['name']:26s} {r['object']:15s} {r['horizon']:7d} {r['duration']:7.2f} "
              f"{r['position_spread_m']:11.4f} {r['rotation_spread_rad']:13.4f}")
    print(f"{len(rows)} tasks")
    return 0


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from myodex.bench import measure_env_throughput

    result = measure_env_throughput(args.tasks, num_envs=args.num_envs, seconds=args.seconds, seed=args.seed)
    if args.json:
        print(json.dumps(result.as_dict(), indent=1))
    else:
        print(f"tasks: {len(result.tasks)}  envs: {result.num_envs}  threads: {result.num_threads}  "
              f"measured: {result.seconds:.1f} s")
        print(f"batched env      {result.env_steps_per_s:10.0f} env-steps/s")
        print(f"physics ceiling  {result.physics_ceiling_steps_per_s:10.0f} env-steps/s")
        print(f"ratio            {result.ratio:10.1%}")
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    import numpy as np

    from myodex import make_env
    from myodex.env.tracking import ACTION_SIZE

    env = make_env(args.task)
    env.reset(seed=args.seed)
    renderer = None
    frames = []
    if args.video:
        from myodex.render import EpisodeRenderer

        renderer = EpisodeRenderer(env.task)

    def snapshot():
        if renderer is not None:
            target_pos, target_quat = env.batch.target_pose(env.batch.step_count)
            frames.append(renderer.frame(env.batch.backend.qpos[0], target_pos[0], target_quat[0]))

    snapshot()
    while True:
        if args.kinematic:
            _, _, terminated, truncated, info = env.step_kinematic()
        else:
            _, _, terminated, truncated, info = env.step(np.zeros(ACTION_SIZE))
        snapshot()
        if terminated or truncated:
            break
    metrics = info["episode_metrics"]
    if renderer is not None:
        from myodex.render import write_video

        renderer.close()
        metrics["video"] = str(write_video(frames, args.video))
    if args.json:
        print(json.dumps(metrics, indent=1))
    else:
        mode = "kinematic reference" if args.kinematic else "physics, zero action"
        print(f"{args.task} ({mode}): success {metrics['success']:.3f}  object error {metrics['object_error']:.4f} m  "
              f"orientation error {metrics['orientation_error']:.4f} rad  solved {metrics['solved']}  "
              f"steps {metrics['episode_length']}")
        if "video" in metrics:
            print(f"video: {metrics['video']} ({len(frames)} frames)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="myodex", description="MyoDM tasks and the MyoDex prior on the MyoHand")
    sub = parser.add_subparsers(dest="command", required=True)

    tasks = sub.add_parser("tasks", help="list tasks with horizon, duration and displacement spread")
    tasks.add_argument("--set", default="all", help="task set, task name or comma list (default: all)")
    tasks.add_argument("--json", action="store_true")
    tasks.set_defaults(func=_cmd_tasks)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True)
    bench_env = bench_sub.add_parser("env", help="batched env vs raw physics ceiling, same run")
    bench_env.add_argument("--tasks", default="myodex14")
    bench_env.add_argument("--num-envs", type=int, default=28)
    bench_env.add_argument("--seconds", type=float, default=10.0)
    bench_env.add_argument("--seed", type=int, default=0)
    bench_env.add_argument("--json", action="store_true")
    bench_env.set_defaults(func=_cmd_bench_env)

    play = sub.add_parser("play", help="play one episode and print the paper's metrics")
    play.add_argument("task")
    play.add_argument("--kinematic", action="store_true",
                      help="move the object exactly along its reference (metrics must be perfect)")
    play.add_argument("--video", help="write an mp4 of the episode (offscreen rendering)")
    play.add_argument("--seed", type=int, default=0)
    play.add_argument("--json", action="store_true")
    play.set_defaults(func=_cmd_play)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `myodex tasks | head` ends quietly
    args = build_parser().parse_args(argv)
    from myodex.tasks import UnknownTaskError

    try:
        return args.func(args)
    except UnknownTaskError as error:
        print(f"myodex: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
