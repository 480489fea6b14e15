"""Training (stable-baselines3 PPO, SAC; sb3-contrib TQC, CrossQ) of single-task experts and the multi-task MyoDex agent.

One "iteration" is ``samples_per_iteration`` (4096) samples: for PPO one rollout plus its update, so
budgets read like the paper's; the off-policy learners (SAC, TQC, CrossQ: ``myodex.rl.algorithms``)
update as they go and are evaluated and checkpointed on the same grid, their replay buffer saved
beside each checkpoint. A multi-task run binds each environment of the batch to one task
(balanced), so every iteration gathers experience from all tasks; metrics are kept per task.

The loop is ``model.learn`` in chunks that end where something must happen: an evaluation (rows in
metrics.csv), a checkpoint, or the end of the budget. Running the same command again resumes from
the latest checkpoint (see myodex.rl.run_dir for the crash-safety rules).
"""

from __future__ import annotations

import os
import sys
import time
import dataclasses
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import VecNormalize

from myodex.env.backend import default_thread_count
from myodex.env.vec_env import MyoDexVecEnv, assign_tasks
from myodex.rl.algorithms import (build_model, is_off_policy, reset_log_std, standardise_advantages_by_task,
                                  zero_action_mean)
from myodex.rl.checkpoint import CheckpointError, ObservationStats, read_checkpoint, save_checkpoint
from myodex.rl.config import PPOConfig, TrainConfig, learning_rate_at, log_std_ceiling, log_std_decay_start
from myodex.rl.evaluation import EVAL_SEED_OFFSET, MODES, evaluate
from myodex.rl.policy import TrainedPolicy
from myodex.rl.run_dir import RunDirectory, under_root
from myodex.tasks import resolve_tasks

@dataclass
class TrainResult:
    run_dir: Path
    iteration: int
    wall_time_s: float
    final_metrics: list[dict[str, Any]]
    stopped: bool = False  # ended by config's stopping rule (possibly at the budget's last evaluation)


def make_training_env(config: TrainConfig) -> VecNormalize:
    tasks = resolve_tasks(config.tasks)
    venv = MyoDexVecEnv(assign_tasks(tasks, config.num_envs), config.env, seed=config.seed)
    return VecNormalize(venv, training=True, norm_obs=config.ppo.normalize_observations, norm_reward=False,
                        clip_obs=config.ppo.clip_observations, gamma=config.ppo.gamma)


def observation_stats(env: VecNormalize) -> ObservationStats:
    rms = env.obs_rms
    return ObservationStats(rms.mean.copy(), rms.var.copy(), float(rms.count), env.clip_obs, env.norm_obs)


def restore_observation_stats(env: VecNormalize, stats: ObservationStats) -> None:
    env.obs_rms.mean, env.obs_rms.var, env.obs_rms.count = stats.mean.copy(), stats.var.copy(), stats.count


def restore_training_state(env: VecNormalize, stats: ObservationStats, header: dict, path: Path) -> None:
    """What a checkpoint holds of the training env besides the model: the observation statistics and the grasp
    curriculum (checkpoints before it have none: the frontier starts again at the full grasp)."""
    restore_observation_stats(env, stats)
    if "grasp_curriculum" in header:
        try:
            env.venv.batch.curriculum.restore(header["grasp_curriculum"])
        except ValueError as error:
            raise CheckpointError(f"{path}: {error}") from None


class _TrainingMonitor(BaseCallback):
    """The exploration and learning-rate schedules and the lift curriculum (at the run's schedule position), the
    imitation term, the replay-buffer refill, per-task metrics of the training episodes to TensorBoard, and the
    progress bar (in iterations; an off-policy rollout is one batched step)."""

    def __init__(self, bar, config: TrainConfig, refill_until: int | None = None):
        super().__init__()
        self.bar, self.config, self.ppo, self.samples_per_iteration = bar, config, config.ppo, config.samples_per_iteration
        self.episodes: dict[str, list[dict[str, Any]]] = defaultdict(list)
        # each term's episode sum, so a run shows which incentive its return came from
        self.reward_keys = [f"reward/{term}" for term in config.env.reward.scales()]
        self.eval_success: float | None = None
        self.decay_start: int | None = None  # schedule position; set by train() from the run's evaluations
        self.refill_until = refill_until  # off-policy resume without its buffer: no updates before
        self.demonstrations: tuple[np.ndarray, np.ndarray] | None = None  # the cloned plans, set by train()

    def _on_rollout_start(self) -> None:
        """Apply the exploration schedule before the rollout, so its log-probabilities are the capped policy's,
        and the lift curriculum's object weight."""
        position = self.config.schedule_position(self.model.num_timesteps)
        if self.config.env.object_weight != 1.0:
            self.training_env.venv.batch.set_object_weight(self.config.env.object_weight_at(position))
        if self.config.clones_plans:  # a cloned policy: its actor waits until the critic has learned its returns
            learning = self.model.num_timesteps >= BC_CRITIC_ITERATIONS * self.samples_per_iteration
            for parameter in _actor_parameters(self.model.policy):
                parameter.requires_grad_(learning)
            if learning and self.ppo.imitation_rate > 0:
                iteration = self.model.num_timesteps // self.samples_per_iteration
                loss = imitate(self.model, self.training_env, self.ppo, self.demonstrations, iteration)
                self.logger.record("train/imitation_loss", loss)
        if self.ppo.final_learning_rate is not None:  # SB3 sets the optimiser's rate from lr_schedule in each update
            self.model.lr_schedule = ConstantSchedule(learning_rate_at(self.ppo, position))
        ceiling = log_std_ceiling(self.ppo, position, self.decay_start)
        if ceiling is not None:
            with torch.no_grad():
                self.model.policy.log_std.clamp_(max=ceiling)

    def _on_training_start(self) -> None:
        if self.refill_until is not None:
            self.model.gradient_steps = 0

    def _on_step(self) -> bool:
        if self.refill_until is not None and self.model.num_timesteps >= self.refill_until:
            self.model.gradient_steps = self.config.off_policy.gradient_steps  # refilled: updates resume
            self.refill_until = None
        for info in self.locals["infos"]:
            metrics = info.get("episode_metrics")
            if metrics is not None:
                self.episodes[metrics["task"]].append({**metrics, "physics_failure": info["physics_failure"]})
        return True

    def _on_rollout_end(self) -> None:
        if self.ppo.advantage_normalization == "task":  # PPO's only (TrainConfig refuses it for the others)
            # SB3 computed the advantages just before this hook and standardises each minibatch after it
            standardise_advantages_by_task(self.model.rollout_buffer.advantages,
                                           [task.name for task in self.training_env.venv.env_tasks])
        everything = [m for ms in self.episodes.values() for m in ms]
        for task, ms in self.episodes.items():
            for key in ("success", "object_error", "orientation_error", "max_lift", "steps_off_table",
                        "episode_length", *self.reward_keys):
                self.logger.record(f"train_task/{task}/{key}", float(np.mean([m[key] for m in ms])))
            starts = sorted({m["start"] for m in ms})
            if len(starts) > 1:  # mixed starts: does what the policy does from the others reach the pre-grasp's?
                for start in starts:
                    these = [m for m in ms if m["start"] == start]
                    self.logger.record(f"train_start/{task}/{start}/episodes", len(these))
                    for key in ("success", "max_lift", "steps_off_table", "reward/grip", "reward/lift"):
                        self.logger.record(f"train_start/{task}/{start}/{key}", float(np.mean([m[key] for m in these])))
        if self.config.env.grasp_schedule == "frontier":
            for task, level in self.training_env.venv.batch.grasp_frontier().items():
                self.logger.record(f"train_start/{task}/frontier", level)
        if everything:
            self.logger.record("train/success", float(np.mean([m["success"] for m in everything])))
            self.logger.record("train/physics_failure_rate", float(np.mean([m["physics_failure"] for m in everything])))
        if self.bar is not None and self.model.num_timesteps // self.samples_per_iteration > self.bar.n:
            rate = self.bar.format_dict.get("rate")
            postfix = {"samples/s": f"{rate * self.samples_per_iteration:.0f}" if rate else "-"}
            if everything:
                postfix["train S"] = f"{np.mean([m['success'] for m in everything]):.3f}"
            if self.eval_success is not None:
                postfix["eval S"] = f"{self.eval_success:.3f}"
            self.bar.set_postfix(postfix, refresh=False)
            self.bar.update(self.model.num_timesteps // self.samples_per_iteration - self.bar.n)
        self.episodes.clear()


def initialise_from_prior(model, env: VecNormalize, config: TrainConfig, run_root: Path) -> None:
    """Fine-tuning: policy, value function and observation statistics from the prior checkpoint
    (the optimizer starts fresh, as for any new PPO run). A relative ``init_from`` is relative to
    the run root, the run directory's parent."""
    prior = TrainedPolicy.load(under_root(run_root, config.init_from))
    try:
        model.policy.load_state_dict(prior.model.policy.state_dict())
    except RuntimeError as error:
        raise ValueError(f"{prior.path}: its network does not fit this run's ({error})") from None
    restore_observation_stats(env, prior.stats)
    if config.reset_log_std:
        if is_off_policy(config.algorithm):
            raise ValueError(f"reset_log_std is PPO's; {config.algorithm} learns its entropy")
        reset_log_std(model, config.ppo)
    if config.reset_action_mean:
        zero_action_mean(model)


BC_STEPS = 2000  # full-batch Adam steps fitting the policy's mean to the plans' actions
BC_LEARNING_RATE = 1e-3
BC_REPLAYS = 32  # replays of each plan: itself and 31 with action noise BC_NOISE, so the clone holds beside it
BC_NOISE = 0.1
BC_ROUNDS = 3  # normaliser updates (one iteration of steps each), each followed by a fit
# PPO iterations after cloning that update only the value function: with the untrained critic's advantages the
# first policy update undoes the clone (a lift of 17 cm to 1 cm in one iteration on the Adroit's duck-lift).
BC_CRITIC_ITERATIONS = 5
IMITATION_STEPS = 20  # per PPO iteration, with ppo.imitation_rate > 0


def _actor_parameters(policy) -> list:
    """The parameters of an SB3 actor-critic policy's action distribution (its critic's are the others)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]


def demonstration_data(config: TrainConfig, run: RunDirectory) -> tuple[np.ndarray, np.ndarray]:
    """Raw observations and the plans' actions at them: the replays of the plans in ``config.demonstrations``
    (or, with ``plan_demonstrations``, of plans made first), ``BC_REPLAYS`` each, all but one with action noise,
    labelled with the plan's action (deterministic in the run's seed, so a resumed run rebuilds the same set)."""
    from myodex.rl.planning import Plan, replay_plan

    if config.demonstrations:
        trained = {task.name for task in resolve_tasks(config.tasks)}
        plans = [Plan.load(under_root(run.path.parent, path)) for path in config.demonstrations]
        for path, plan in zip(config.demonstrations, plans):
            if plan.task not in trained:
                raise ValueError(f"{path}: a plan for {plan.task}, which this run does not train ({config.tasks})")
    else:
        plans = _plan_tasks(config, run)
    replays = [replay_plan(plan, config.env, BC_REPLAYS, BC_NOISE, config.seed) for plan in plans]
    return np.concatenate([o for o, _ in replays]), np.concatenate([a for _, a in replays])


def _fit_mean(model, env: VecNormalize, demonstrations: tuple[np.ndarray, np.ndarray], optimiser, steps: int) -> float:
    """``steps`` full-batch steps of the policy's mean toward the demonstrated actions (mean squared error), at
    their observations normalised as the policy sees them now; returns the last loss."""
    observations, actions = demonstrations
    inputs = torch.as_tensor(env.normalize_obs(observations), dtype=torch.float32, device=model.device)
    targets = torch.as_tensor(actions, device=model.device)
    for _ in range(steps):
        loss = torch.mean((model.policy.get_distribution(inputs).distribution.mean - targets) ** 2)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    return float(loss.detach())


def initialise_from_plans(model, env: VecNormalize, config: TrainConfig,
                          demonstrations: tuple[np.ndarray, np.ndarray]) -> float:
    """A warm start by behaviour cloning (the first half of DAPG): the policy's mean fitted to ``demonstrations``
    (``demonstration_data``). A clone of a few hundred states breaks when the normaliser's statistics move, so in
    each of ``BC_ROUNDS`` the normaliser first sees one iteration of the current policy's own (stochastic) training
    steps: the last fit is on inputs scaled as its first rollouts scale them. Returns the final loss."""
    optimiser = torch.optim.Adam(model.policy.parameters(), lr=BC_LEARNING_RATE)
    observation = env.venv.reset()
    for _ in range(BC_ROUNDS):
        for _ in range(config.n_steps):
            env.obs_rms.update(observation)
            action, _ = model.predict(env.normalize_obs(observation), deterministic=False)
            observation, *_ = env.venv.step(action)
        loss = _fit_mean(model, env, demonstrations, optimiser, BC_STEPS)
    return loss


def imitate(model, env: VecNormalize, ppo: PPOConfig, demonstrations: tuple[np.ndarray, np.ndarray],
            iteration: int) -> float:
    """DAPG's decaying imitation term, after a PPO update: ``IMITATION_STEPS`` steps of a fresh Adam at
    ``imitation_rate * imitation_decay ** iteration`` (Adam's steps scale with its rate, not with a loss weight)."""
    rate = ppo.imitation_rate * ppo.imitation_decay ** iteration
    return _fit_mean(model, env, demonstrations, torch.optim.Adam(model.policy.parameters(), lr=rate), IMITATION_STEPS)


def _plan_tasks(config: TrainConfig, run: RunDirectory) -> list:
    """``plan_demonstrations``: a plan of each task (``plan_task``, default ``PlanConfig``), kept in RUN/plans so a
    run that stops before its first checkpoint does not plan again."""
    from myodex.rl.planning import Plan, plan_task

    plans = []
    for task in resolve_tasks(config.tasks):
        path = run.path / "plans" / f"{task.name}.npz"
        if not path.exists():
            print(f"planning {task.name} (open-loop CEM from the pre-grasp) for the behaviour-cloned start", file=sys.stderr)
            plan = plan_task(task, config.env)
            plan.save(path)
            print(f"{task.name}: plan S {plan.success:.3f}, max lift {100 * plan.max_lift:.1f} cm "
                  f"({plan.rollouts * task.horizon:,} samples, {plan.seconds:.0f} s) -> {path}", file=sys.stderr)
        plans.append(Plan.load(path))
    return plans


def _due(iteration: int, every: int) -> bool:
    return every > 0 and iteration % every == 0


@dataclass
class _Session:
    """One training process on a run: the model, its env and where it stands."""

    config: TrainConfig
    run: RunDirectory
    env: VecNormalize
    model: Any  # an SB3 algorithm (myodex.rl.algorithms)
    iteration: int
    wall_before: float  # training seconds of earlier processes on this run
    resumed: bool
    refill_until: int | None = None  # off-policy: samples before which the replay buffer refills (no updates)
    # the cloned plans' replays: on a new run, and on a resumed one for the imitation term
    demonstrations: tuple[np.ndarray, np.ndarray] | None = None
    started: float = dataclasses.field(default_factory=time.perf_counter)

    def wall(self) -> float:
        return self.wall_before + time.perf_counter() - self.started


def _resume_or_build(config: TrainConfig, run: RunDirectory) -> _Session:
    """The run's latest checkpoint (model, normalisation, iteration, wall time), or a new model
    (from the prior for a fine-tuning); metrics rows past that point are dropped. A new run's wall time includes
    planning and cloning its demonstrations."""
    from myodex.rl.planning import check_action_plans

    began = time.perf_counter()
    check_action_plans(config.env)
    env = make_training_env(config)
    latest = run.latest_checkpoint()
    if latest is not None:
        model, stats, header = read_checkpoint(latest, env=env)
        restore_training_state(env, stats, header, latest)
        model.set_random_seed(config.seed + int(header["iteration"]))
        session = _Session(config, run, env, model, int(header["iteration"]), float(header["wall_time_s"]), True)
        if is_off_policy(config.algorithm):
            _restore_replay_buffer(session)
    else:
        model = build_model(env, config)
        if config.init_from:
            initialise_from_prior(model, env, config, run.path.parent)
        session = _Session(config, run, env, model, 0, 0.0, False, started=began)
    if config.clones_plans and (not session.resumed or config.ppo.imitation_rate > 0):
        session.demonstrations = demonstration_data(config, run)
    if not session.resumed and config.clones_plans:
        cloned = initialise_from_plans(model, env, config, session.demonstrations)
    run.truncate_metrics(session.iteration if session.resumed else -1)
    model.set_logger(configure(str(run.tensorboard_dir), ["tensorboard"]))
    if not session.resumed and config.clones_plans:
        model.logger.record("train/behaviour_cloning_loss", cloned)
        model.logger.dump(0)
    return session


def _stochastic_measures(rows: list[dict[str, Any]], config: TrainConfig,
                         lifted_frames: dict[str, int]) -> list[tuple[int, float]]:
    """(schedule position, the decay trigger's measure of the stochastic policy) of each evaluation in
    ``rows``, in order: mean S over the tasks, or the carry, each task's steps off the table over its
    reference's lifted frames (capped at 1; a reference that never lifts counts as carried, a row of a run
    older than the lift metrics as not carried)."""
    def carried(row: dict[str, Any]) -> float:
        lifted = lifted_frames.get(row["task"], 0)
        return min(1.0, np.nan_to_num(row["steps_off_table"]) / lifted) if lifted else 1.0

    by_carry = config.ppo.decay_trigger is not None and config.ppo.decay_trigger[0] == "carry"
    by_samples: dict[int, list[float]] = defaultdict(list)
    for row in rows:
        if row["mode"] == "stochastic":
            by_samples[int(row["samples"])].append(carried(row) if by_carry else row["success"])
    return [(config.schedule_position(samples), float(np.mean(m))) for samples, m in sorted(by_samples.items())]


def _decay_start(config: TrainConfig, run: RunDirectory, found: int | None, bar,
                 lifted_frames: dict[str, int]) -> int | None:
    """Where the exploration decay starts: once found it stays; until then it is looked for in the
    run's evaluations (so a resumed run finds the same sample)."""
    if found is not None:
        return found
    start = log_std_decay_start(config.ppo, _stochastic_measures(run.read_metrics(), config, lifted_frames))
    trigger = config.ppo.decay_trigger
    if start is not None and trigger is not None and bar is not None:
        unit = " per task" if config.schedule_samples == "task" and config.task_count > 1 else ""
        reached = {"success": "stochastic S", "carry": "the stochastic policy's carry"}[trigger[0]]
        bar.write(f"exploration decay starts at {start:,} samples{unit} ({reached} reached {trigger[1]})")
    return start


def _next_event(config: TrainConfig, iteration: int) -> int:
    """The next iteration at which to evaluate, checkpoint or stop."""
    events = [config.iterations] + [iteration + e - iteration % e for e in (config.eval_every, config.checkpoint_every) if e > 0]
    return min(events + [m for m in config.checkpoint_at if m > iteration])


def _evaluate(session: _Session, tasks) -> list[dict[str, Any]]:
    """The paper's evaluation of the current policy, appended to metrics.csv and TensorBoard."""
    config, model, spi = session.config, session.model, session.config.samples_per_iteration
    policy = TrainedPolicy(model, observation_stats(session.env), {"config": config.to_dict()})
    rows = evaluate(policy, tasks, episodes=config.eval_episodes, seed=config.seed + EVAL_SEED_OFFSET,
                    env_config=config.env)
    for row in rows:
        row.update(iteration=session.iteration, samples=session.iteration * spi, wall_time_s=round(session.wall(), 2))
    session.run.append_metrics(rows)
    for mode in MODES:
        mode_rows = [r for r in rows if r["mode"] == mode]
        for r in mode_rows:
            for key in ("success", "object_error", "orientation_error", "max_lift", "steps_off_table", "lifted_success"):
                model.logger.record(f"eval_{mode}/{r['task']}/{key}", r[key])
        model.logger.record(f"eval_{mode}/success", float(np.mean([r["success"] for r in mode_rows])))
        model.logger.record(f"eval_{mode}/solved", int(sum(r["solved"] for r in mode_rows)))
    model.logger.dump(step=session.iteration * spi)
    return rows


def _checkpoint(session: _Session) -> None:
    config, iteration = session.config, session.iteration
    header = {"iteration": iteration, "samples": iteration * config.samples_per_iteration,
              "wall_time_s": round(session.wall(), 2), "config": config.to_dict()}
    if config.env.grasp_schedule == "frontier":  # where the reverse curriculum stands, so a resume continues it
        header["grasp_curriculum"] = session.env.venv.batch.curriculum.competence.tolist()
    save_checkpoint(session.run.checkpoint_path(iteration), session.model, observation_stats(session.env), header)
    if is_off_policy(config.algorithm) and config.off_policy.save_replay_buffer:
        _save_replay_buffer(session)
    session.run.mark_latest(iteration, config.keep_checkpoints, config.checkpoint_at)


def _keep_best(session: _Session, rows: list[dict[str, Any]]) -> None:
    """Point best.json at this iteration's checkpoint if its evaluation (``rows``, possibly none) has the
    highest mean deterministic S so far: a policy can lose what it learned (a solved duck-lift fell from
    0.985 to 0.716 over its last 1.2M samples), and the checkpoints that held it would be pruned."""
    success = _mean_deterministic_success(rows)
    if success is not None:
        session.run.mark_best(session.iteration, success)


def _replay_buffer_path(run: RunDirectory, iteration: int) -> Path:
    return run.path / f"replay_buffer_iter_{iteration}.pkl"


def _save_replay_buffer(session: _Session) -> None:
    """The buffer beside the checkpoint of the same iteration (written then renamed; older ones removed).
    It is large (transitions x observation size): never commit it."""
    path = _replay_buffer_path(session.run, session.iteration)
    partial = path.with_name(f"{path.stem}.partial.pkl")
    session.model.save_replay_buffer(partial)
    os.replace(partial, path)
    for old in session.run.path.glob("replay_buffer_iter_*.pkl"):
        if old != path:
            old.unlink()


def _restore_replay_buffer(session: _Session) -> None:
    """The buffer saved with the resumed checkpoint; without one (deleted, or another machine), the
    run refills it: the current policy collects ``learning_starts`` samples before updates resume."""
    path = _replay_buffer_path(session.run, session.iteration)
    if path.is_file():
        try:
            session.model.load_replay_buffer(path)
        except Exception as error:  # noqa: BLE001 (a truncated or foreign pickle raises anything)
            raise CheckpointError(f"{path}: unreadable replay buffer ({type(error).__name__}: {error}); delete it "
                                  "and run the same command again to refill it with the current policy") from None
        return
    session.refill_until = session.model.num_timesteps + session.config.off_policy.learning_starts
    print(f"{session.run.path}: no replay buffer for iteration {session.iteration} ({path.name}); refilling it "
          f"with the current policy for {session.config.off_policy.learning_starts:,} samples before updates resume",
          file=sys.stderr)


def train(config: TrainConfig, run_dir: str | Path, progress: bool = True) -> TrainResult:
    """Train (or resume) the run in ``run_dir`` up to ``config.iterations``: PPO in chunks up to the
    next event, evaluating and checkpointing at the configured intervals and at the end."""
    run = RunDirectory(run_dir)
    run.prepare(config.to_dict(), upgrade=lambda stored: TrainConfig.from_dict(stored).to_dict())
    # The network updates use as many threads as the physics: torch's default (one per core) in each of
    # several concurrent runs given one physics thread each oversubscribes the cores.
    torch.set_num_threads(max(1, config.env.num_threads or default_thread_count()))
    tasks = resolve_tasks(config.tasks)
    session = _resume_or_build(config, run)
    spi = config.samples_per_iteration
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.iterations, initial=min(session.iteration, config.iterations), unit="it",
                   desc=f"train {config.tasks}", file=sys.stderr, dynamic_ncols=True)
    monitor = _TrainingMonitor(bar, config, session.refill_until)
    monitor.demonstrations = session.demonstrations
    final_rows: list[dict[str, Any]] = []
    if not session.resumed and config.eval_every > 0:
        final_rows = _evaluate(session, tasks)
        if bar is not None:
            bar.write(_summary(session.iteration, spi, final_rows))
    lifted_frames = session.env.venv.batch.lifted_frames()
    monitor.decay_start = _decay_start(config, run, None, bar, lifted_frames)
    stopped = False
    if session.resumed:  # a kill between the checkpoint and best.json; a run that already stopped stays stopped
        resumed_rows = [r for r in run.read_metrics() if r["iteration"] == session.iteration]
        _keep_best(session, resumed_rows)
        stopped = _reached_stop(config, resumed_rows)
    while not stopped and session.iteration < config.iterations:
        chunk = _next_event(config, session.iteration) - session.iteration
        session.model.learn(total_timesteps=chunk * spi, reset_num_timesteps=False, callback=monitor, progress_bar=False)
        session.iteration = iteration = session.model.num_timesteps // spi
        _check_finite(session.model, iteration, run)
        is_last = iteration >= config.iterations
        if _due(iteration, config.eval_every) or is_last:
            final_rows = _evaluate(session, tasks)
            monitor.eval_success = _mean_deterministic_success(final_rows)
            monitor.decay_start = _decay_start(config, run, monitor.decay_start, bar, lifted_frames)
            if bar is not None:
                bar.write(_summary(iteration, spi, final_rows))
        evaluated_now = [r for r in final_rows if r["iteration"] == iteration]
        stopped = _reached_stop(config, evaluated_now)
        if _due(iteration, config.checkpoint_every) or iteration in config.checkpoint_at or is_last or stopped:
            _checkpoint(session)
            _keep_best(session, evaluated_now)
        if stopped and bar is not None:
            bar.write(f"stopped at iteration {iteration}: reached {config.stop_rule}")
    if bar is not None:
        bar.close()
    session.env.close()
    if not final_rows:  # nothing left to train: report the run's last evaluation
        rows = run.read_metrics()
        final_rows = [r for r in rows if r["iteration"] == rows[-1]["iteration"]] if rows else []
    return TrainResult(run.path, session.iteration, session.wall(), final_rows, stopped)


def _mean_deterministic_success(rows: list[dict[str, Any]]) -> float | None:
    """Mean deterministic S over one evaluation's rows (None: no deterministic row)."""
    success = [r["success"] for r in rows if r["mode"] == "deterministic"]
    return float(np.mean(success)) if success else None


def _reached_stop(config: TrainConfig, rows: list[dict[str, Any]]) -> bool:
    """Whether one evaluation's rows (possibly none) reach the stopping rule: ``config.stop_at_success`` on the
    mean deterministic S and ``config.stop_at_lifted_success`` on the mean deterministic lifted S of the tasks
    whose reference lifts (no such task: met); an unset threshold is no condition, both unset never stop."""
    success = _mean_deterministic_success(rows)
    if success is None or config.stop_rule is None:
        return False
    lifted = [r["lifted_success"] for r in rows if r["mode"] == "deterministic" and np.isfinite(r["lifted_success"])]
    return ((config.stop_at_success is None or success >= config.stop_at_success)
            and (config.stop_at_lifted_success is None or not lifted
                 or float(np.mean(lifted)) >= config.stop_at_lifted_success))


class TrainingDiverged(ValueError):
    """The policy or value network became non-finite; the run keeps its last good checkpoint."""


def _check_finite(model, iteration: int, run: RunDirectory) -> None:
    """Stop before a diverged network is evaluated or saved (PPO's loss is non-finite once it is)."""
    bad = [name for name, p in model.policy.named_parameters() if not torch.isfinite(p).all()]
    if bad:
        latest = run.latest_checkpoint()
        raise TrainingDiverged(
            f"training diverged by iteration {iteration}: non-finite parameters {bad[:3]}; the run keeps its last good "
            f"checkpoint ({latest or 'none'}). Lower --ppo learning_rate or max_grad_norm, or resume from it.")


def _summary(iteration: int, spi: int, rows: list[dict[str, Any]]) -> str:
    parts = [f"iter {iteration} ({iteration * spi:,} samples)"]
    for mode in MODES:
        mode_rows = [r for r in rows if r["mode"] == mode]
        if not mode_rows:
            continue
        parts.append(f"{mode[:5]} S {np.mean([r['success'] for r in mode_rows]):.3f} "
                     f"E {np.mean([r['object_error'] for r in mode_rows]) * 100:.1f} cm "
                     f"solved {sum(r['solved'] for r in mode_rows)}/{len(mode_rows)}")
    return " | ".join(parts)
