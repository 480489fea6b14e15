"""``myodex`` command line. Machine-readable output (``--json``) is part of the contract."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import signal
import sys
from pathlib import Path
from typing import Sequence


def _cmd_tasks(args: argparse.Namespace) -> int:
    from myodex.robots import adroit_pregrasps, get_robot
    from myodex.tasks import resolve_tasks

    robot = get_robot(args.robot)
    retargeted = adroit_pregrasps() if robot.name == "adroit" else None
    rows = []
    for task in resolve_tasks(args.set):
        if retargeted is not None and task.name not in retargeted:
            continue  # no Adroit pre-grasp for it (scripts/adroit_pregrasps.py)
        pos_std, rot_std = task.spread
        row = {
            "name": task.name, "object": task.object, "horizon": task.horizon,
            "duration": round(task.duration, 3), "position_spread_m": round(pos_std, 5),
            "rotation_spread_rad": round(rot_std, 5),
        }
        if retargeted is not None:
            residual = list(retargeted[task.name]["residual_mm"].values())
            row["retarget_residual_mm"] = round(sum(residual) / len(residual), 2)
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    extra = f" {'retarget (mm)':>13s}" if retargeted is not None else ""
    print(f"{'task':26s} {'object':15s} {'horizon':>7s} {'dur (s)':>7s} {'pos std (m)':>11s} {'rot std (rad)':>13s}{extra}")
    for r in rows:
        extra = f" {r['retarget_residual_mm']:13.1f}" if retargeted is not None else ""
        print(f"{r['name']:26s} {r['object']:15s} {r['horizon']:7d} {r['duration']:7.2f} "
              f"{r['position_spread_m']:11.4f} {r['rotation_spread_rad']:13.4f}{extra}")
    print(f"{len(rows)} tasks" + (f" with an Adroit pre-grasp (mean keypoint residual in mm)" if retargeted is not None else ""))
    return 0


def _cmd_bench_env(args: argparse.Namespace) -> int:
    from myodex.bench import compare_physics, measure_env_throughput
    from myodex.env import EnvConfig
    from myodex.physics import PhysicsConfig
    from myodex.overrides import apply_overrides
    from myodex.robots import get_robot

    config = apply_overrides(EnvConfig(), args.env)
    if args.compare_physics:
        get_robot(config.robot).require_myohand("--compare-physics (myosuite's scene, a scripted muscle squeeze)")
        configs = {"this": config, "myosuite": dataclasses.replace(config, physics=PhysicsConfig.myosuite())}
        rows = compare_physics(args.tasks, configs, num_envs=args.num_envs, seconds=args.seconds, seed=args.seed)
        _print_physics_comparison(rows, config.physics, args.json)
        return 0
    result = measure_env_throughput(args.tasks, num_envs=args.num_envs, seconds=args.seconds, seed=args.seed,
                                    config=config)
    if args.json:
        print(json.dumps(dataclasses.asdict(result), indent=1))
    else:
        print(f"tasks: {len(result.tasks)}  envs: {result.num_envs}  threads: {result.num_threads}  "
              f"measured: {result.seconds:.1f} s")
        print(f"batched env      {result.env_steps_per_s:10.0f} env-steps/s")
        print(f"physics ceiling  {result.physics_ceiling_steps_per_s:10.0f} env-steps/s")
        print(f"ratio            {result.ratio:10.1%}")
    return 0


def _print_physics_comparison(rows: list[dict], physics, as_json: bool) -> None:
    if as_json:
        print(json.dumps({"physics": dataclasses.asdict(physics), "rows": rows}, indent=1))
        return
    print(f"this = {physics}")
    rates = {(r["workload"], r["physics"]): r["steps_per_s"] for r in rows}
    print(f"{'workload':10s} {'this':>12s} {'myosuite':>12s} {'this/myosuite':>14s}   (physics steps/s)")
    for workload in dict.fromkeys(r["workload"] for r in rows):
        ours, theirs = rates[workload, "this"], rates[workload, "myosuite"]
        print(f"{workload:10s} {ours:12.0f} {theirs:12.0f} {ours / theirs:14.2f}")


def _print_episode(label: str, metrics: dict, frames: list, trace: list[dict], as_json: bool) -> None:
    from myodex.render import missed_steps

    if as_json:
        print(json.dumps(metrics, indent=1))
        return
    print(f"{label}: success {metrics['success']:.3f}  object error {metrics['object_error']:.4f} m  "
          f"orientation error {metrics['orientation_error']:.4f} rad  solved {metrics['solved']}  "
          f"steps {metrics['episode_length']}")
    if "trace" in metrics:
        runs = missed_steps(trace)
        missed = sum(last - first + 1 for first, last in runs)
        spans = ", ".join(f"{first}-{last}" if last > first else f"{first}" for first, last in runs) or "none"
        print(f"trace: {metrics['trace']} ({len(trace)} steps; outside the success distance: {missed}, steps {spans})")
    if "video" in metrics:
        print(f"video: {metrics['video']} ({len(frames)} frames)")


def _record(task, step, batch, video: str | None, trace_path: str | None = None) -> tuple[dict, list, list[dict]]:
    from myodex.render import EpisodeRenderer, record_episode, write_trace, write_video

    renderer = EpisodeRenderer(task, batch.config.physics, robot=batch.config.robot) if video else None
    metrics, frames, trace = record_episode(batch, step, renderer)
    if renderer is not None:
        renderer.close()
        metrics["video"] = str(write_video(frames, video))
    if trace_path:
        metrics["trace"] = str(write_trace(trace, trace_path))
    return metrics, frames, trace


class _RobotOption(argparse.Action):
    """``--robot NAME``: the same as ``--env robot=NAME`` (appended to the command's ``--env`` list)."""

    def __call__(self, parser, namespace, value, option_string=None):
        setattr(namespace, "env", [*(getattr(namespace, "env", None) or []), f"robot={value}"])


def _robot_option(parser: argparse.ArgumentParser) -> None:
    """``--robot`` on a command with ``--env`` (call after adding ``--env``)."""
    from myodex.robots import ROBOTS

    parser.add_argument("--robot", action=_RobotOption, dest="env", default=argparse.SUPPRESS, choices=sorted(ROBOTS),
                        metavar="NAME", help=f"robot: {' or '.join(sorted(ROBOTS))} (default myohand; = --env robot=NAME)")


def _cmd_play(args: argparse.Namespace) -> int:
    import numpy as np

    from myodex.env import TrackingBatch

    from myodex.env import EnvConfig
    from myodex.overrides import apply_overrides

    task = _single_task(args.task)
    batch = TrackingBatch([task], apply_overrides(EnvConfig(), args.env), seed=args.seed)
    zero = np.zeros((1, batch.action_size))
    step = (lambda _: batch.step_kinematic()) if args.kinematic else (lambda _: batch.step(zero))
    metrics, frames, trace = _record(task, step, batch, args.video, args.trace)
    mode = "kinematic reference" if args.kinematic else "physics, zero action"
    _print_episode(f"{task.name} ({mode})", metrics, frames, trace, args.json)
    return 0


def _single_task(name: str):
    from myodex.tasks import resolve_tasks

    tasks = resolve_tasks(name)
    if len(tasks) != 1:
        raise ValueError(f"{name!r} names {len(tasks)} tasks; give exactly one task")
    return tasks[0]


def _cmd_recipes(args: argparse.Namespace) -> int:
    from myodex.rl.recipes import DEFAULT_RECIPES, RECIPES

    def default_for(name: str) -> list[str]:
        return [robot for robot, recipe in DEFAULT_RECIPES.items() if recipe == name]

    if args.json:
        print(json.dumps([{**dataclasses.asdict(r), "default_for": default_for(r.name)} for r in RECIPES.values()], indent=1))
        return 0
    for recipe in RECIPES.values():
        robots = ", ".join(default_for(recipe.name))
        print(f"{recipe.name}{f' (default: {robots})' if robots else ''}: {recipe.summary}")
        if recipe.algorithm != "ppo":
            print(f"  algorithm {recipe.algorithm}")
        if recipe.plan_demonstrations:
            print("  starts from a behaviour clone of a plan of each task (plan_demonstrations)")
        for label, overrides in (("env", recipe.env), ("ppo", recipe.ppo), ("off-policy", recipe.off_policy)):
            if overrides:
                print(f"  --{label} " + f" --{label} ".join(overrides))
    print("Every other setting: the defaults of EnvConfig, PPOConfig and OffPolicyConfig (docs/environment.md, "
          "docs/training.md).")
    return 0


def _cmd_priors(args: argparse.Namespace) -> int:
    from myodex.rl.priors import shipped_policies

    entries = shipped_policies()
    if args.json:
        print(json.dumps(entries, indent=1))
        return 0
    for name, entry in entries.items():
        print(f"{name} ({entry['tasks']}): {entry['summary']}")
    print("Use a name wherever a checkpoint is accepted (eval, render, synergy, finetune --prior, distill "
          "--experts) or myodex.load_prior(NAME); model cards: docs/prior.md.")
    return 0


def _cmd_plan(args: argparse.Namespace) -> int:
    from myodex.overrides import apply_overrides
    from myodex.rl.planning import PlanConfig, plan_task
    from myodex.rl.recipes import default_recipe, get_recipe

    task = _single_task(args.task)
    env = apply_overrides(get_recipe(args.recipe or default_recipe(args.env)).env_config(), args.env)
    config = apply_overrides(PlanConfig(), args.plan)
    plan = plan_task(task, env, config, log=None if args.quiet else print)
    path = plan.save(args.out)
    print(f"{task.name}: S {plan.success:.3f}  max lift {plan.max_lift * 100:.1f} cm  lifted S {plan.lifted_success:.3f}  "
          f"({plan.rollouts} rollouts, {plan.samples:,} samples, {plan.seconds:.0f} s) -> {path}")
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import TrainJob, relative_to_root
    from myodex.rl.recipes import default_recipe, get_recipe

    recipe = get_recipe(args.recipe or default_recipe(args.env))
    config = recipe.train_config(args.tasks, args.iterations, args.samples, args.env, args.ppo, args.off_policy,
                                 demonstrations=tuple(relative_to_root(p, args.run_dir) for p in args.demonstrations),
                                 schedule_samples=args.schedule_samples, **_run_options(args))
    return _run_job(TrainJob(config), args)


def _cmd_finetune(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import FinetuneJob, relative_to_root

    job = FinetuneJob(prior=relative_to_root(args.prior, args.run_dir), task=args.task, iterations=args.iterations,
                      samples=args.samples, recipe=args.recipe, env=tuple(args.env), ppo=tuple(args.ppo),
                      off_policy=tuple(args.off_policy), reset_log_std=args.reset_log_std,
                      reset_action_mean=args.reset_action_mean, **_run_options(args))
    return _run_job(job, args)


def _cmd_distill(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import DistillJob, relative_to_root
    from myodex.rl.config import DistillConfig

    config = DistillConfig(experts=tuple(relative_to_root(e, args.run_dir) for e in args.experts),
                           samples_per_expert=args.samples_per_expert, epochs=args.epochs, batch_size=args.batch_size,
                           learning_rate=args.learning_rate, seed=args.seed, eval_episodes=args.eval_episodes)
    return _run_job(DistillJob(config), args)


def _cmd_run(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import read_job

    return _run_job(read_job(args.run_dir), args)


def _run_job(job, args: argparse.Namespace) -> int:
    """The one path of train / finetune / distill / run: execute the job, print its summary and table."""
    from myodex.experiments.jobs import execute

    outcome = execute(job, args.run_dir, progress=not args.no_progress)
    print(outcome.summary)
    if job.kind in ("train", "finetune", "distill"):
        _print_metric_table([r for r in outcome.rows if r["mode"] == "deterministic"])
    elif job.kind == "eval":
        _print_metric_table(outcome.rows)
    return 0


def _run_options(args: argparse.Namespace) -> dict:
    return dict(seed=args.seed, num_envs=args.num_envs, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                checkpoint_every=args.checkpoint_every, checkpoint_at=tuple(args.checkpoint_at),
                stop_at_success=args.stop_at_success, stop_at_lifted_success=args.stop_at_lifted_success)


def _experiment_plan(args: argparse.Namespace):
    from myodex.experiments.runner import RECIPE_OF_OLDER_ROOTS, read_manifest
    from myodex.experiments.specs import PlanOptions, plan_experiment

    root = Path(args.run_root or f"runs/{args.spec}")
    scale, tasks, recipe = args.scale, args.tasks, args.recipe
    robots: dict[str, str] = {}  # each checkpoint given -> its robot
    given = {"prior": args.prior and _root_relative(args.prior, root, "--prior", robots),
             "teachers": args.teachers and tuple(_root_relative(t, root, "--teachers", robots)
                                                 for t in args.teachers.split(",")),
             "env": args.env and tuple(args.env), "stop_at_success": args.stop_at_success,
             "stop_at_lifted_success": args.stop_at_lifted_success, "reset_action_mean": args.reset_action_mean,
             "student": False if args.no_student else None}
    stored: dict = {}
    try:  # the values this root was started with, else the defaults
        manifest = read_manifest(root)
        if manifest["spec"] == args.spec:
            scale = manifest["scale"] if scale is None else scale
            tasks = ",".join(manifest["tasks"]) if tasks is None else tasks
            recipe = manifest.get("recipe", RECIPE_OF_OLDER_ROOTS) if recipe is None else recipe
            stored = manifest.get("options", {})
    except FileNotFoundError:
        pass
    options = PlanOptions.from_dict({**stored, **{k: v for k, v in given.items() if v is not None}})
    plan = plan_experiment(args.spec, scale, tasks, recipe, options)
    for path, robot in robots.items():  # another robot's policy would fail only when its first run starts
        if robot != plan.robot:
            raise ValueError(f"{path} is a {robot} policy, but this plan's runs are on the {plan.robot} (recipe "
                             f"{plan.recipe}): give {plan.robot} checkpoints, or the {robot}'s recipe (--robot {robot})")
    return root, plan


def _root_relative(path: str, root: Path, flag: str, robots: dict[str, str]) -> str:
    """A checkpoint the user named (relative to the current directory), relative to the run root; loaded
    first, so that a missing or unreadable one is named now rather than when its runs start (its robot goes
    into ``robots``, for the same reason)."""
    from myodex.experiments.jobs import relative_to
    from myodex.rl.checkpoint import CheckpointError
    from myodex.rl.policy import TrainedPolicy

    try:
        robots[f"{flag} {path}"] = TrainedPolicy.load(path).train_config.env.robot
    except CheckpointError as error:
        raise CheckpointError(f"{flag} {error}") from None
    return relative_to(path, root)


def _cmd_experiment_run(args: argparse.Namespace) -> int:
    from myodex.experiments.runner import run_plan, select_runs

    root, plan = _experiment_plan(args)
    only = args.only.split(",") if args.only else ()
    selected = select_runs(plan, only)  # what the exit code counts (run_plan refuses a pattern matching nothing)
    states = run_plan(plan, root, workers=args.workers, ray_address=args.ray_address, only=only)
    states = {name: state for name, state in states.items() if name in selected}
    counts = {s: sum(v == s for v in states.values()) for s in ("done", "failed", "blocked")}
    print(f"{root}: {counts['done']}/{len(states)} done, {counts['failed']} failed, {counts['blocked']} blocked"
          + (f" (of the {len(selected)} runs --only selects)" if only else ""))
    return 0 if counts["done"] == len(states) else 1


def _cmd_experiment_status(args: argparse.Namespace) -> int:
    from myodex.experiments.runner import plan_status, run_progress

    root, plan = _experiment_plan(args)
    states = plan_status(root, plan)
    if args.json:
        print(json.dumps(states, indent=1))
        return 0
    print(f"{plan.spec} at scale {plan.scale:g}, recipe {plan.recipe}, in {root}")
    width = max(len(run.name) for run in plan.runs)
    for run in plan.runs:
        progress = run_progress(root, run)
        print(f"  {states[run.name]:8s} {run.name:{width}s}  {progress}".rstrip())
    print("  " + ", ".join(f"{s}: {sum(v == s for v in states.values())}" for s in ("done", "running", "failed", "pending")))
    return 0


def _cmd_experiment_save(args: argparse.Namespace) -> int:
    from myodex.experiments.archive import save_root

    saved = save_root(args.run_root, args.dest)
    print(f"saved {saved.runs} runs of {args.run_root} to {args.dest} ({saved.bytes / 1e6:.1f} MB), "
          f"{len(saved.checkpoints)} checkpoint(s) kept to resume or start from:")
    for path in saved.checkpoints:
        print(f"  {path}")
    if saved.removed:
        print(f"removed {len(saved.removed)} stale file(s) of an older save: {', '.join(map(str, saved.removed))}")
    if saved.skipped:
        print(f"not saved: {', '.join(saved.skipped)} (run directories that {args.run_root}'s plan does not name)")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from myodex.experiments.report import write_report
    from myodex.experiments.specs import SPECS

    root = Path(args.source)
    if not root.is_dir() and args.source in SPECS:
        root = Path(f"runs/{args.source}")
    report = write_report(root, args.out)
    print(f"wrote {report}")
    return 0


def _cmd_synergy(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import SynergyJob, execute

    job = SynergyJob(checkpoints=tuple(args.checkpoints), out=args.out, tasks=args.tasks, rollouts=args.rollouts,
                     max_synergies=args.max_synergies, similarity_synergies=args.similarity_synergies,
                     seeds=args.seeds, deterministic=not args.stochastic)
    outcome = execute(job)
    print(f"{'policy':40s} {'tasks':>5s} {'VAF@k=1':>8s} {'k(80%)':>7s} {'k(90%)':>7s}")
    for row in outcome.rows:
        print(f"{row['policy']:40s} {len(row['tasks']):5d} {row['vaf'][0]:8.1f} {str(row['n_synergies_vaf80']):>7s} "
              f"{str(row['n_synergies_vaf90']):>7s}")
    print(outcome.summary)
    return 0


def _print_metric_table(rows: list[dict]) -> None:
    import numpy as np

    print(f"{'task':26s} {'mode':13s} {'success':>7s} {'obj err (m)':>11s} {'orient (rad)':>12s} {'solved':>6s} "
          f"{'max lift (m)':>12s} {'off table':>9s} {'lifted S':>8s}")
    for r in rows:
        print(f"{r['task']:26s} {r['mode']:13s} {r['success']:7.3f} {r['object_error']:11.4f} "
              f"{r['orientation_error']:12.4f} {str(r['solved']):>6s} {r['max_lift']:12.4f} {r['steps_off_table']:9.1f} "
              f"{r['lifted_success']:8.3f}")
    if len(rows) > 1:
        print(f"{'mean':26s} {'':13s} {np.mean([r['success'] for r in rows]):7.3f} "
              f"{np.mean([r['object_error'] for r in rows]):11.4f} {np.mean([r['orientation_error'] for r in rows]):12.4f} "
              f"{sum(r['solved'] for r in rows):3d}/{len(rows)} {np.mean([r['max_lift'] for r in rows]):12.4f} "
              f"{np.mean([r['steps_off_table'] for r in rows]):9.1f} {np.nanmean([r['lifted_success'] for r in rows]):8.3f}")


def _cmd_eval(args: argparse.Namespace) -> int:
    from myodex.experiments.jobs import EvalJob, execute

    mode = "stochastic" if args.stochastic else "expected" if args.expected else "deterministic"
    job = EvalJob(checkpoint=args.checkpoint, tasks=args.tasks, episodes=args.episodes, mode=mode,
                  obs_noise_mm=args.obs_noise_mm, seed=args.seed, env=tuple(args.env), out=args.out)
    outcome = execute(job)
    if args.json:
        print(json.dumps(outcome.rows, indent=1))
    else:
        print(outcome.summary)
        _print_metric_table(outcome.rows)
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    import numpy as np

    from myodex.env import TrackingBatch
    from myodex.rl import TrainedPolicy

    from myodex.overrides import apply_overrides

    if not (args.out or args.trace):
        raise ValueError("render writes a video (--out FILE.mp4), a per-step trace (--trace FILE.csv) or both: give one")
    policy = TrainedPolicy.load(args.checkpoint)
    task = _single_task(args.task)
    batch = TrackingBatch([task], apply_overrides(policy.train_config.env.for_evaluation(), args.env), seed=args.seed)
    rng = np.random.default_rng(args.seed)
    metrics, frames, trace = _record(task, lambda obs: batch.step(policy.act(obs, not args.stochastic, rng)), batch,
                                     args.out, args.trace)
    _print_episode(f"{task.name} ({policy.path.name}, {'stochastic' if args.stochastic else 'deterministic'})",
                   metrics, frames, trace, args.json)
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from myodex.plotting import plot_learning_curves

    out = plot_learning_curves(args.run_dir, args.out, mode=args.mode)
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from myodex.experiments.jobs import EvalJob, SynergyJob
    from myodex.rl.config import SCHEDULE_UNITS, DistillConfig, TrainConfig
    from myodex.rl.recipes import DEFAULT_RECIPES

    recipe_defaults = ", ".join(f"{recipe} on the {robot}" for robot, recipe in DEFAULT_RECIPES.items())
    parser = argparse.ArgumentParser(prog="myodex", description="MyoDM tasks and the MyoDex prior on the MyoHand")
    sub = parser.add_subparsers(dest="command", required=True)

    tasks = sub.add_parser("tasks", help="list tasks with horizon, duration and displacement spread")
    tasks.add_argument("--set", default="all", help="task set, task name or comma list (default: all)")
    tasks.add_argument("--json", action="store_true")
    tasks.add_argument("--robot", default="myohand", help="adroit: only tasks with an Adroit pre-grasp, with its residual")
    tasks.set_defaults(func=_cmd_tasks)

    bench = sub.add_parser("bench", help="benchmarks")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True)
    bench_env = bench_sub.add_parser("env", help="batched env vs raw physics ceiling, same run")
    bench_env.add_argument("--tasks", default="myodex14")
    bench_env.add_argument("--num-envs", type=int, default=28)
    bench_env.add_argument("--seconds", type=float, default=10.0)
    bench_env.add_argument("--seed", type=int, default=0)
    bench_env.add_argument("--json", action="store_true")
    bench_env.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override (repeatable)")
    bench_env.add_argument("--compare-physics", action="store_true",
                           help="physics steps/s of these settings vs myosuite's scene, random and grasp-like controls")
    _robot_option(bench_env)
    bench_env.set_defaults(func=_cmd_bench_env)

    play = sub.add_parser("play", help="play one episode and print the paper's metrics")
    play.add_argument("task")
    play.add_argument("--kinematic", action="store_true",
                      help="move the object exactly along its reference (metrics must be perfect)")
    play.add_argument("--video", help="write an mp4 of the episode (offscreen rendering)")
    play.add_argument("--trace", help="per-step CSV: position error (mm), orientation error (deg), object and target height (cm), on table, within the success distance")
    play.add_argument("--seed", type=int, default=0)
    play.add_argument("--json", action="store_true")
    play.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override (repeatable)")
    _robot_option(play)
    play.set_defaults(func=_cmd_play)

    recipes = sub.add_parser("recipes", help="the named training recipes and every setting each one changes")
    recipes.add_argument("--json", action="store_true")
    recipes.set_defaults(func=_cmd_recipes)
    priors = sub.add_parser("priors", help="the trained policies shipped with the package")
    priors.add_argument("--json", action="store_true")
    priors.set_defaults(func=_cmd_priors)

    plan = sub.add_parser("plan", help="a demonstration by trajectory optimisation (open-loop CEM from the pre-grasp)")
    plan.add_argument("task")
    plan.add_argument("--out", required=True, help="where the plan goes (.npz: actions + metrics)")
    plan.add_argument("--recipe", help=f"environment settings of this recipe (default: {recipe_defaults})")
    plan.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override (repeatable)")
    _robot_option(plan)
    plan.add_argument("--plan", action="append", default=[], metavar="KEY=VALUE",
                      help="PlanConfig override (repeatable): knots, population, elites, iterations, receding_window "
                           "(refine the plan window by window: docs/training.md), ...")
    plan.add_argument("--quiet", action="store_true")
    plan.set_defaults(func=_cmd_plan)

    train = sub.add_parser("train", help="PPO: a single-task expert or the multi-task agent (resumes a run)")
    train.add_argument("--tasks", required=True, help="task, set (e.g. myodex14) or comma list")
    _training_options(train)
    train.add_argument("--recipe", help=f"training recipe (default: {recipe_defaults}; `myodex recipes`)")
    train.add_argument("--demonstrations", action="append", default=[], metavar="PLAN",
                       help="a plan (myodex plan --out) to behaviour-clone the new policy to first (repeatable)")
    train.add_argument("--schedule-samples", choices=SCHEDULE_UNITS, default=_defaults(TrainConfig)["schedule_samples"],
                       help="what the recipe's curriculum and exploration schedules count on several tasks: each "
                            "task's samples (task, default) or the run's (run)")
    train.set_defaults(func=_cmd_train)

    finetune = sub.add_parser("finetune", help="training that starts from a prior (policy, value, normalisation) on a task "
                              "or a set")
    finetune.add_argument("--prior", required=True, help="checkpoint, a run directory for its latest, or a shipped policy's name")
    finetune.add_argument("--task", required=True, help="the task to fine-tune on (or a set or comma list: a "
                          "multi-task continuation of the prior)")
    finetune.add_argument("--reset-log-std", action="store_true",
                          help="restart exploration at ppo.log_std_init (default: keep the prior's)")
    finetune.add_argument("--reset-action-mean", action="store_true",
                          help="zero the prior's action-mean layer: start at action 0 (the recipe's arm path and "
                               "muscle hold) on the prior's features and value function")
    _training_options(finetune)
    finetune.add_argument("--recipe", help="training recipe (default: the prior's; `myodex recipes`)")
    finetune.set_defaults(func=_cmd_finetune)

    distill = sub.add_parser("distill", help="behaviour-cloned student of expert runs (paper appendix)")
    distill.add_argument("--experts", nargs="+", required=True, help="expert run directories (or checkpoints)")
    distill.add_argument("--run-dir", required=True)
    defaults = _defaults(DistillConfig)
    distill.add_argument("--samples-per-expert", type=int, default=defaults["samples_per_expert"])
    distill.add_argument("--epochs", type=int, default=defaults["epochs"])
    distill.add_argument("--batch-size", type=int, default=defaults["batch_size"])
    distill.add_argument("--learning-rate", type=float, default=defaults["learning_rate"], help="Adadelta learning rate")
    distill.add_argument("--eval-episodes", type=int, default=defaults["eval_episodes"])
    distill.add_argument("--seed", type=int, default=defaults["seed"])
    distill.add_argument("--no-progress", action="store_true")
    distill.set_defaults(func=_cmd_distill)

    run = sub.add_parser("run", help="start or resume the typed run stored in RUN_DIR/run.json (any kind)")
    run.add_argument("run_dir")
    run.add_argument("--no-progress", action="store_true")
    run.set_defaults(func=_cmd_run)

    evaluate = sub.add_parser("eval", help="the paper's metrics of a checkpoint, per task (zero-shot works alike)")
    evaluate.add_argument("checkpoint", help="iter_<N>.zip, a run directory for its latest checkpoint, or a shipped policy's name")
    evaluate.add_argument("--tasks", help="task, set or comma list (default: the tasks it was trained on)")
    defaults = _defaults(EvalJob)
    evaluate.add_argument("--episodes", type=int, default=defaults["episodes"])
    modes = evaluate.add_mutually_exclusive_group()
    modes.add_argument("--stochastic", action="store_true", help="sample from the policy")
    modes.add_argument("--expected", action="store_true",
                       help="noise-free with the expected control under the policy's noise (not the paper's protocol)")
    evaluate.add_argument("--obs-noise-mm", type=float, default=defaults["obs_noise_mm"],
                          help="Gaussian noise (std) on the observed object position")
    evaluate.add_argument("--seed", type=int, default=defaults["seed"])
    evaluate.add_argument("--json", action="store_true")
    evaluate.add_argument("--out", help="also write the JSON rows to this file")
    evaluate.add_argument("--env", action="append", default=[], metavar="KEY=VALUE",
                          help="EnvConfig override on the checkpoint's own (repeatable), e.g. arm_dynamics=myosuite")
    _robot_option(evaluate)
    evaluate.set_defaults(func=_cmd_eval)

    render = sub.add_parser("render", help="offscreen video of a policy rollout, target drawn as a ghost, and/or its per-step trace")
    render.add_argument("checkpoint", help="iter_<N>.zip, a run directory for its latest checkpoint, or a shipped policy's name")
    render.add_argument("--task", required=True)
    render.add_argument("--out", help="video path (.mp4)")
    render.add_argument("--trace", help="per-step CSV: position error (mm), orientation error (deg), object and target height (cm), on table, within the success distance")
    render.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--json", action="store_true")
    render.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override (repeatable)")
    _robot_option(render)
    render.set_defaults(func=_cmd_render)

    experiment = sub.add_parser("experiment", help="the paper's experiments: run a spec, show its status, save a lean copy")
    experiment_sub = experiment.add_subparsers(dest="experiment_command", required=True)
    for name, func, text in (("run", _cmd_experiment_run, "run every run of a spec not done yet (idempotent)"),
                             ("status", _cmd_experiment_status, "done / running / failed / pending per run")):
        command = experiment_sub.add_parser(name, help=text)
        command.add_argument("spec", help="transfer, multitask, checkpoints, num-tasks, diversity, zero-shot, robustness, smoke")
        command.add_argument("--run-root", help="directory of the spec's runs (default: runs/SPEC)")
        command.add_argument("--scale", type=float, help="fraction of the paper's budget (default: the root's, else 0.01; smoke: 1)")
        command.add_argument("--tasks", help="replace the spec's task list (task, set or comma list)")
        command.add_argument("--recipe", help="recipe of its experts, priors and fine-tunings (default: the root's, else "
                                              "the robot's default recipe; paper-myosuite: the paper's exact setup)")
        # The options below are remembered by the root like --scale; each one given replaces the root's.
        command.add_argument("--prior", help="an existing myodex14 prior (checkpoint, run directory or shipped name) "
                                             "instead of training one")
        command.add_argument("--teachers", help="comma list of existing experts (run directories or checkpoints) to "
                                                "distil the myodex14 student from, instead of training 14")
        command.add_argument("--env", action="append", metavar="KEY=VALUE",
                             help="EnvConfig override of every train and fine-tune run (repeatable), e.g. substeps=5")
        _robot_option(command)
        command.add_argument("--stop-at-success", type=float, help="experts and fine-tunings stop at this deterministic success")
        command.add_argument("--stop-at-lifted-success", type=float, help="... and this success while the object is lifted")
        command.add_argument("--reset-action-mean", action="store_true", default=None,
                             help="fine-tunings start at action 0 on their source's features")
        command.add_argument("--no-student", action="store_true", default=None,
                             help="leave out the distilled student and the experts it needs (transfer, multitask; "
                                  "the paper's AdroitDex comparison has none)")
        if name == "run":
            command.add_argument("--workers", type=int, default=1, help="runs at once (each gets cores / workers threads)")
            command.add_argument("--ray-address", help="run on Ray: a cluster address, or 'local' to start Ray here")
            command.add_argument("--only", metavar="PATTERNS",
                                 help="comma list of run-name patterns (e.g. 'expert-*') to run now, with what they "
                                      "depend on; the other runs wait (see `experiment status`)")
        else:
            command.add_argument("--json", action="store_true")
        command.set_defaults(func=func)

    save = experiment_sub.add_parser("save", help="copy a run root's metrics, logs and the checkpoints it still needs "
                                                  "(to resume) into DEST, e.g. to commit it")
    save.add_argument("run_root", help="the experiment's run root")
    save.add_argument("dest", help="where the lean copy goes (an older save there is updated)")
    save.set_defaults(func=_cmd_experiment_save)

    synergy = sub.add_parser("synergy", help="muscle synergies (NMF): VAF curves and cross-task similarity")
    synergy.add_argument("checkpoints", nargs="+", help="checkpoints or run directories (experts: one per task)")
    synergy.add_argument("--tasks", help="tasks to play every policy on (default: each policy's own tasks)")
    defaults = _defaults(SynergyJob)
    synergy.add_argument("--rollouts", type=int, default=defaults["rollouts"])
    synergy.add_argument("--max-synergies", type=int, default=defaults["max_synergies"], help="VAF curve for k = 1..K")
    synergy.add_argument("--similarity-synergies", type=int, default=defaults["similarity_synergies"],
                         help="synergies per task for the similarity count")
    synergy.add_argument("--seeds", type=int, default=defaults["seeds"], help="NMF random seeds for the similarity count")
    synergy.add_argument("--stochastic", action="store_true", help="sample actions (default: the mean action)")
    synergy.add_argument("--out", required=True)
    synergy.set_defaults(func=_cmd_synergy)

    report = sub.add_parser("report", help="Markdown report with tables and figures of an experiment run root")
    report.add_argument("source", help="experiment run root, or a spec name (its default root runs/SPEC)")
    report.add_argument("--out", required=True)
    report.set_defaults(func=_cmd_report)

    plot = sub.add_parser("plot", help="learning curves of a run: success and object error per task over samples")
    plot.add_argument("run_dir")
    plot.add_argument("--out", help="PNG path (default: RUN_DIR/curves.png)")
    plot.add_argument("--mode", choices=("deterministic", "stochastic", "expected"), default="deterministic")
    plot.set_defaults(func=_cmd_plot)
    return parser


def _defaults(cls) -> dict:
    """A config dataclass's defaults, so the CLI never writes one a second time."""
    return {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}


def _training_options(parser: argparse.ArgumentParser) -> None:
    from myodex.rl.config import TrainConfig

    defaults = _defaults(TrainConfig)
    budget = parser.add_mutually_exclusive_group()
    budget.add_argument("--iterations", type=int,
                        help=f"PPO iterations of samples_per_iteration samples (default {defaults['iterations']}, the paper's)")
    budget.add_argument("--samples", type=int, help="budget in samples (rounded up to whole iterations)")
    parser.add_argument("--run-dir", required=True, help="run directory; the same command again resumes it")
    parser.add_argument("--seed", type=int, default=defaults["seed"])
    parser.add_argument("--num-envs", type=int, default=defaults["num_envs"], help="parallel environments (divides 4096)")
    parser.add_argument("--eval-every", type=int, default=defaults["eval_every"],
                        help="iterations between evaluations (0: only at the end)")
    parser.add_argument("--eval-episodes", type=int, default=defaults["eval_episodes"], help="episodes per task and mode")
    parser.add_argument("--checkpoint-every", type=int, default=defaults["checkpoint_every"],
                        help="iterations between resumable checkpoints")
    parser.add_argument("--checkpoint-at", type=_int_list, default=(), help="iterations whose checkpoints are kept, e.g. 2500,7500,12500")
    parser.add_argument("--stop-at-success", type=float, metavar="S",
                        help="end at the first evaluation whose mean deterministic S reaches S (0.8: solved); "
                             "default: the whole budget")
    parser.add_argument("--stop-at-lifted-success", type=float, metavar="L",
                        help="with --stop-at-success (or alone): the mean deterministic lifted S, over the tasks "
                             "whose reference lifts, must reach L too (0.5: a lift, not a slide)")
    parser.add_argument("--env", action="append", default=[], metavar="KEY=VALUE", help="EnvConfig override (repeatable)")
    _robot_option(parser)
    parser.add_argument("--ppo", action="append", default=[], metavar="KEY=VALUE", help="PPOConfig override (repeatable)")
    parser.add_argument("--off-policy", action="append", default=[], metavar="KEY=VALUE",
                        help="OffPolicyConfig override for the SAC / TQC / CrossQ recipes (repeatable)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _int_list(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(part) for part in text.split(",") if part.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None


class Terminated(KeyboardInterrupt):
    """SIGTERM (a cluster's preemption, ``kill``, a dying experiment runner) ends a command like Ctrl-C:
    finished work stays (checkpoints are atomic) and the message says how to resume."""


def _terminate(signum, frame) -> None:
    raise Terminated()


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)  # `myodex tasks | head` ends quietly
    signal.signal(signal.SIGTERM, _terminate)
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    from myodex.rl.checkpoint import CheckpointError
    from myodex.rl.run_dir import ConfigMismatchError
    from myodex.tasks import UnknownTaskError

    try:
        return args.func(args)
    except (UnknownTaskError, CheckpointError, ConfigMismatchError, ValueError, FileNotFoundError) as error:
        print(f"myodex: error: {error}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"\nmyodex: terminated (SIGTERM){_resume_hint(args, argv)}", file=sys.stderr)
        return 128 + signal.SIGTERM
    except KeyboardInterrupt:
        print(f"\nmyodex: interrupted{_resume_hint(args, argv)}", file=sys.stderr)
        return 130


def _resume_hint(args: argparse.Namespace, argv: Sequence[str]) -> str:
    """For a training command (or ``run`` of a training job): its last checkpoint and the command that resumes it."""
    if getattr(args, "run_dir", None) is None or args.command not in ("train", "finetune", "run"):
        return ""
    from myodex.experiments.jobs import read_job
    from myodex.rl.run_dir import RunDirectory

    if args.command == "run" and read_job(args.run_dir).kind not in ("train", "finetune", "distill"):
        return ""  # an evaluation or synergy run writes no checkpoints

    latest = RunDirectory(args.run_dir).latest_checkpoint() if Path(args.run_dir).exists() else None
    return (f"; last checkpoint {latest}; run the same command again to resume from it: myodex {shlex.join(argv)}"
            if latest else "; no checkpoint was written yet")


if __name__ == "__main__":
    sys.exit(main())
