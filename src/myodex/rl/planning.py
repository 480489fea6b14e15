"""Demonstrations by trajectory optimisation: action sequences found by the cross-entropy method over a
piecewise-linear (knot) parameterisation, rolled out in large batches through the batched environment: open loop
over the whole episode, then optionally refined window by window (receding horizon,
``PlanConfig.receding_window``). The arm's knots start at 0 where action 0 already carries the arm along the reference
(``arm_action`` "grasp" or "object", either robot), else at the demonstrated (reference ``robot``) shoulder
trajectory (MyoHand); the hand's at ``closure`` on the robot's hand-closing actuators (muscles or flexion servos).

Sequences live in the policy's own action space, so a plan is directly a behaviour-cloning target
(``TrainConfig.demonstrations``: PPO starts from a policy fitted to plans, ``replay_plan``). The score is the environment's return plus ``success_bonus`` per step within 1 cm and ``lift_bonus`` per step lifted
with the reference, from t = 0 at the pre-grasp, as the paper evaluates.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import asdict, dataclass

import numpy as np

from myodex.env.config import EnvConfig
from myodex.env.plans import Plan, load_plans
from myodex.env.rollout import rollout
from myodex.env.tracking import NUM_ARM, TrackingBatch
from myodex.robots import get_robot
from myodex.tasks import CONTROL_DT, Task


@dataclass(frozen=True)
class PlanConfig:
    knots: int = 9  # control knots over the horizon, linearly interpolated
    population: int = 64
    elites: int = 8
    iterations: int = 15
    shoulder_std: float = 0.15  # initial std of the knots (action units)
    muscle_std: float = 0.4
    min_std: float = 0.03
    success_bonus: float = 1.0  # per step within the success distance
    lift_bonus: float = 2.0  # per step the reference is lifted, times the fraction of its height reached
    closure: float = 0.2  # initial action on the hand-closing actuators (TCDM: +0.2 on the fingers)
    seed: int = 0
    # Receding-horizon refinement of the open-loop plan (0: none): CEM over a residual on the next
    # ``receding_window`` steps, from the state the plan so far reaches, then the window moves on by
    # ``receding_stride``. The open-loop search scores the whole episode at once, so it trades one phase for
    # another (a lift at the wrong time); a window scores only what the next steps change.
    receding_window: int = 0
    receding_stride: int = 10
    receding_iterations: int = 8
    receding_knots: int = 4  # residual knots over a window
    receding_std: float = 0.1  # initial std of the residual knots (action units)
    # Robust scoring: every candidate is played ``noise_copies`` times, all but the first with Gaussian action noise
    # of std ``action_noise`` added at every step (the same draws for every candidate: common random numbers), and
    # scored by the mean. A plan scored noise-free alone can be a knife edge through the contacts: the Adroit duck's
    # receding plan (S 0.761) scores 0.337 with noise of std 0.01 and 0.084 with 0.05, the exploration a residual
    # policy on it trains with (docs/adroit.md). Costs ``noise_copies`` times the rollouts.
    action_noise: float = 0.0
    noise_copies: int = 1

    def __post_init__(self):
        for name in ("knots", "population", "elites", "iterations", "receding_stride", "receding_iterations",
                     "receding_knots", "noise_copies"):
            if getattr(self, name) < 1:
                raise ValueError(f"plan {name} must be at least 1, got {getattr(self, name)}")
        if self.receding_window < 0:
            raise ValueError(f"plan receding_window must be 0 (no refinement) or a number of steps, got {self.receding_window}")
        if self.action_noise < 0 or (self.action_noise > 0) != (self.noise_copies > 1):
            raise ValueError(f"plan action_noise (a std >= 0) and noise_copies (>= 2 with noise, 1 without) go together, "
                             f"got action_noise={self.action_noise}, noise_copies={self.noise_copies}")
        if self.elites > self.population:
            raise ValueError(f"plan elites ({self.elites}) cannot exceed the population ({self.population})")


def check_plan_settings(plan: Plan, env: EnvConfig) -> None:
    """A plan is open loop, so it does what it scored only where it was made: ``env``'s evaluation settings must be
    the plan's (a setting the plan's metadata predates reads as it was then: ``stored_env_config``)."""
    from myodex.rl.config import config_differences, stored_env_config

    differing = config_differences({"env": asdict(stored_env_config(plan.env))}, {"env": asdict(env.for_evaluation())})
    if differing:
        raise ValueError(f"the plan for {plan.task} was made with other environment settings ({', '.join(differing)}); "
                         f"make it again with this run's --recipe and --env (myodex plan)")


def check_action_plans(env: EnvConfig) -> None:
    """``env.action_plan``'s plans were made under ``env`` without it (they are what the policy's residual adds to)."""
    if env.action_plan:
        for plan in load_plans(env.action_plan).values():
            check_plan_settings(plan, dataclasses.replace(env, action_plan=""))


def replay_plan(plan: Plan, env: EnvConfig, copies: int = 1, noise: float = 0.0,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(samples, obs) raw observations and (samples, actions) the plan's actions at them: ``plan`` replayed from
    t = 0 under ``env``'s evaluation settings, which must be the ones it was made for (a plan is open loop:
    elsewhere it does something else). ``copies`` - 1 more replays play the plan with Gaussian action noise
    ``noise`` (DART's perturbed demonstrations): states beside the plan's, labelled with its action at that step."""
    from myodex.tasks import get_task

    check_plan_settings(plan, env)
    evaluated = env.for_evaluation()
    batch = TrackingBatch([get_task(plan.task)] * copies, evaluated, seed=seed)
    batch.reset(np.arange(copies))
    rng = np.random.default_rng(seed)
    live = np.ones(copies, dtype=bool)
    observations, actions = [], []
    for action in plan.actions.astype(float):
        observation = batch.observe()
        observations.append(observation[live])
        actions.append(np.repeat(action[None], live.sum(), axis=0))
        played = np.clip(action + noise * rng.standard_normal((copies, len(action))), -1.0, 1.0)
        played[0] = action
        result = batch.step(played)
        live &= ~(result.terminated | result.truncated)
        if not live.any():
            break
    return np.concatenate(observations), np.concatenate(actions).astype(np.float32)


def arm_guess(batch: TrackingBatch, task: Task) -> np.ndarray:
    """(horizon, 6) the arm knots' start: 0 where action 0 carries the arm (``arm_action`` "grasp" or "object"),
    else the demonstrated shoulder (the MyoHand's; the Adroit has no demonstrated arm)."""
    if batch.config.arm_action != "pregrasp":
        return np.zeros((task.horizon, NUM_ARM))
    get_robot(batch.config.robot).require_myohand(
        "the planner's demonstrated arm (arm_action='pregrasp'; arm_action='grasp' plans around the grasp's arm path)")
    return demonstrated_shoulder(batch, task)


def demonstrated_shoulder(batch: TrackingBatch, task: Task) -> np.ndarray:
    """(horizon, 6) shoulder actions that follow the demonstrated arm trajectory from the pre-grasp."""
    times = np.arange(1, task.horizon + 1) * CONTROL_DT
    target = task.reference.hand_qpos_at(times)[:, :NUM_ARM]
    offset = target - task.reference.hand_qpos_at(0.0)[:NUM_ARM]
    scale = batch.config.arm_action_scale * batch._arm_half_range
    return np.clip(offset / scale, -1.0, 1.0)


def _expand(knots: np.ndarray, horizon: int) -> np.ndarray:
    """(P, K, 45) knots -> (P, horizon, 45) actions, linear between knots spread over the horizon."""
    at = np.linspace(0, knots.shape[1] - 1, horizon)
    lower = np.floor(at).astype(int)
    upper = np.minimum(lower + 1, knots.shape[1] - 1)
    fraction = (at - lower)[None, :, None]
    return knots[:, lower] * (1 - fraction) + knots[:, upper] * fraction


def score_sequences(batch: TrackingBatch, actions: np.ndarray, config: PlanConfig) -> tuple[np.ndarray, list[dict]]:
    """Score (P,) and episode metrics of each env of ``batch`` playing its own (horizon, 45) sequence."""
    batch.reset(np.arange(batch.num_envs))
    horizon = actions.shape[1]
    score = np.zeros(batch.num_envs)
    metrics: list[dict] = [{}] * batch.num_envs
    lift_threshold = batch._lift_threshold
    start_height = batch._start_height
    next_step = itertools.count()
    for t, done in enumerate(rollout(batch, lambda _: batch.step(actions[:, next(next_step)]), steps=horizon)):
        live = done.first_episode
        object_pos = batch.geometry().object_pos
        target, _ = batch.target_pose(batch.step_count)
        error = np.linalg.norm(object_pos - target, axis=1)
        lifted = target[:, 2] >= lift_threshold
        reached = np.clip((object_pos[:, 2] - start_height) / np.maximum(target[:, 2] - start_height, 1e-6), 0.0, 1.0)
        step_score = (done.result.reward + config.success_bonus * (error < batch.config.success_distance)
                      + config.lift_bonus * lifted * reached)
        score += np.where(live, step_score, 0.0)
        ended = done.ended if t < horizon - 1 else np.arange(batch.num_envs)
        for i in ended[live[ended]]:
            metrics[i] = batch.episode_metrics(i)
        if not live.any():
            break
    return score, metrics


def score_candidates(batch: TrackingBatch, actions: np.ndarray, config: PlanConfig,
                     rng: np.random.Generator) -> tuple[np.ndarray, list[dict]]:
    """(P,) scores of P candidate (horizon, A) sequences and the episode metrics of each played noise-free:
    ``score_sequences`` on ``config.noise_copies`` copies of each (``batch`` holds P x copies envs), the copies after
    the first with ``config.action_noise``, averaged (``PlanConfig``, robust scoring)."""
    copies = config.noise_copies
    if copies == 1:
        return score_sequences(batch, actions, config)
    noise = config.action_noise * rng.standard_normal((copies,) + actions.shape[1:])
    noise[0] = 0.0
    played = np.clip(np.repeat(actions, copies, axis=0) + np.tile(noise, (len(actions), 1, 1)), -1.0, 1.0)
    score, metrics = score_sequences(batch, played, config)
    return score.reshape(len(actions), copies).mean(axis=1), metrics[::copies]


def cem_search(batch: TrackingBatch, shoulder_guess: np.ndarray, config: PlanConfig, log=None,
               label: str = "") -> tuple[float, np.ndarray, dict]:
    """Open-loop CEM: each env of ``batch`` plays its own knot sequence from its reset for
    ``len(shoulder_guess)`` steps; the knots start at ``shoulder_guess`` ((steps, 6) arm actions) and
    ``config.closure`` on the robot's hand-closing actuators. Returns the best score, its (steps, actions)
    sequence and its episode metrics (``batch`` holds ``population`` x ``noise_copies`` envs: ``score_candidates``)."""
    rng = np.random.default_rng(config.seed)
    noise_rng = np.random.default_rng([config.seed, 2])
    horizon = len(shoulder_guess)
    knot_at = np.round(np.linspace(0, horizon - 1, config.knots)).astype(int)
    mean = np.zeros((config.knots, batch.action_size))
    mean[:, :NUM_ARM] = shoulder_guess[knot_at]
    mean[:, get_robot(batch.config.robot).closing_actuator_ids(batch.backend.models[0])] = config.closure
    std = np.full_like(mean, config.muscle_std)
    std[:, :NUM_ARM] = config.shoulder_std
    best_score, best_actions, best_metrics = -np.inf, None, None
    for iteration in range(config.iterations):
        knots = np.clip(mean + std * rng.standard_normal((config.population,) + mean.shape), -1.0, 1.0)
        knots[0] = mean  # the current mean is always evaluated
        actions = _expand(knots, horizon)
        score, metrics = score_candidates(batch, actions, config, noise_rng)
        order = np.argsort(score)[::-1]
        if score[order[0]] > best_score:
            best_score, best_actions, best_metrics = float(score[order[0]]), actions[order[0]], metrics[order[0]]
        elites = knots[order[:config.elites]]
        mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), config.min_std)
        if log:
            log(f"{label} iteration {iteration + 1}/{config.iterations}: best S {best_metrics['success']:.3f} "
                f"max lift {best_metrics['max_lift'] * 100:.1f} cm, elite mean score {score[order[:config.elites]].mean():.1f}")
    return best_score, best_actions, best_metrics


def refine_receding(batch: TrackingBatch, actions: np.ndarray, config: PlanConfig, log=None,
                    label: str = "") -> tuple[float, np.ndarray, dict, int, int]:
    """Receding-horizon CEM on ``actions`` ((horizon, A), e.g. the open-loop plan): for each window
    [start, start + ``receding_window``), stepping by ``receding_stride``, every env of ``batch`` replays the plan up
    to ``start`` (the batch is deterministic, so all reach the same state) and then plays the plan plus its own
    residual (``receding_knots`` knots, linear between them); the best residual of ``receding_iterations`` CEM
    iterations, scored up to the window's end, is kept. The zero residual is always among the candidates, so no
    window scores worse than the plan it started from. Returns the refined plan's full score, the plan, its episode
    metrics, and the rollouts (most of them partial) and environment steps the refinement took."""
    rng = np.random.default_rng(config.seed + 1)
    noise_rng = np.random.default_rng([config.seed, 3])
    plan, horizon, rollouts, steps = actions.astype(float).copy(), len(actions), 0, 0
    for start in range(0, horizon, config.receding_stride):
        end = min(start + config.receding_window, horizon)
        mean = np.zeros((config.receding_knots, batch.action_size))
        std = np.full_like(mean, config.receding_std)
        best_score, best_window = -np.inf, plan[start:end].copy()
        for _ in range(config.receding_iterations):
            residual = mean + std * rng.standard_normal((config.population,) + mean.shape)
            residual[0] = mean  # zero in the first iteration: the plan as it stands
            candidates = np.repeat(plan[None, :end], config.population, axis=0)
            candidates[:, start:end] = np.clip(candidates[:, start:end] + _expand(residual, end - start), -1.0, 1.0)
            score, _ = score_candidates(batch, candidates, config, noise_rng)
            rollouts, steps = rollouts + batch.num_envs, steps + batch.num_envs * end
            order = np.argsort(score)[::-1]
            if score[order[0]] > best_score:
                best_score, best_window = float(score[order[0]]), candidates[order[0], start:end].copy()
            elites = residual[order[:config.elites]]
            mean, std = elites.mean(axis=0), np.maximum(elites.std(axis=0), config.min_std)
        plan[start:end] = best_window
        if log:
            log(f"{label} receding window {start}-{end}: score to step {end} {best_score:.1f}")
        if end == horizon:
            break
    score, metrics = score_candidates(batch, np.repeat(plan[None], config.population, axis=0), config, noise_rng)
    return float(score[0]), plan, metrics[0], rollouts + batch.num_envs, steps + batch.num_envs * horizon


def plan_task(task: Task, env: EnvConfig | None = None, config: PlanConfig = PlanConfig(),
              log=None) -> Plan:
    """CEM from the pre-grasp under the evaluation protocol (``EnvConfig.for_evaluation``: t = 0, the object at
    full weight, whatever starts the recipe trains from): open loop, then the receding-horizon refinement where
    ``config.receding_window`` asks for it (kept only where it scores higher); returns the best sequence and its
    metrics."""
    env = (env or EnvConfig()).for_evaluation()
    batch = TrackingBatch([task] * (config.population * config.noise_copies), env, seed=config.seed)
    start = time.perf_counter()
    score, actions, metrics = cem_search(batch, arm_guess(batch, task), config, log, task.name)
    rollouts = config.iterations * batch.num_envs
    samples = rollouts * task.horizon
    if config.receding_window:
        refined_score, refined, refined_metrics, more_rollouts, more_samples = refine_receding(
            batch, actions, config, log, task.name)
        rollouts, samples = rollouts + more_rollouts, samples + more_samples
        if refined_score > score:
            score, actions, metrics = refined_score, refined, refined_metrics
    return Plan(task=task.name, actions=actions.astype(np.float32), success=metrics["success"],
                max_lift=metrics["max_lift"], lifted_success=metrics["lifted_success"], score=score,
                rollouts=rollouts, seconds=time.perf_counter() - start, env=dataclasses.asdict(env), samples=samples)
