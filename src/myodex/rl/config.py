"""Typed training configuration. Defaults are the paper's (appendix table); where it is silent, the
settings of the code it builds on, each with its source (docs/training.md lists them)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Iterable

import numpy as np

from myodex import __version__
from myodex.env.config import EnvConfig, RewardConfig
from myodex.overrides import from_fields
from myodex.physics import PhysicsConfig


PAPER_ITERATIONS = 12_500  # the paper's budget of the prior, the experts and every fine-tuning ("convergence assumed at 12.5k")


@dataclass(frozen=True)
class PPOConfig:
    samples_per_iteration: int = 4096  # paper; = n_steps * num_envs
    gamma: float = 0.95  # paper
    gae_lambda: float = 0.95  # paper
    vf_coef: float = 0.5  # paper (c1)
    ent_coef: float = 0.001  # paper (c2)
    clip_range: float = 0.2  # paper
    batch_size: int = 256  # paper
    n_epochs: int = 5  # paper
    policy_layers: tuple[int, ...] = (256, 128)  # paper
    value_layers: tuple[int, ...] = (256, 128)  # paper
    learning_rate: float = 1e-5  # TCDM experiments/agent/ppo.yaml; myosuite hydra_myo_sb3_ppo_config.yaml
    activation: str = "tanh"  # SB3 default, kept by TCDM's ActorCriticPolicy
    log_std_init: float = -1.6  # TCDM ppo.yaml (std 0.2)
    # Log std of the shoulder actions (the first NUM_ARM) at the start; None: log_std_init. With the
    # full shoulder range (arm_action_scale=1) a std of 0.05 moves the arm as little as std 0.2 does at
    # a quarter of the range, while the mean can still reach every joint limit (docs/learning.md).
    arm_log_std_init: float | None = None
    # Exploration schedule: the policy's log std is capped at log_std_init until log_std_decay_start
    # samples, then by a line down to final_log_std over log_std_decay_samples more (then constant).
    # None: the std is learned freely (paper). With log_std_decay_success, the decay waits (from
    # log_std_decay_start on) for the first evaluation whose stochastic mean S reaches that value: the
    # noise shrinks only once the noisy policy has found the behaviour (docs/learning.md). With
    # log_std_decay_carry it waits for the noisy policy to carry the object: off the table on at least that
    # fraction of the reference's lifted frames (mean over the tasks, each capped at 1), the lift that
    # single-task runs found 0.1-1.1M samples before they tracked.
    final_log_std: float | None = None
    log_std_decay_start: int = 0
    log_std_decay_samples: int = 1_000_000
    log_std_decay_success: float | None = None
    log_std_decay_carry: float | None = None
    # Generalised state-dependent exploration (gSDE, Raffin et al. 2022; SB3 ``use_sde``): the noise is a
    # linear map of the policy's last hidden features whose weights are redrawn every sde_sample_freq
    # steps (-1: once per rollout), so it is correlated across muscles and held over time, as a sustained
    # grip or lift needs (Lattice's argument for MyoHand). log_std_init is then the log std of those
    # weights; the action std is that times the feature norm (measured values: docs/training.md).
    use_sde: bool = False
    sde_sample_freq: int = 4
    # DAPG's decaying imitation term (Rajeswaran et al. 2018), on runs that start from a behaviour clone of plans:
    # after every PPO update the policy's mean takes IMITATION_STEPS Adam steps toward the demonstrations at
    # learning rate imitation_rate * imitation_decay ** iteration, so PPO improves on the plans without walking
    # away from their grasp in its first updates. 0: no term (the clone is only the start).
    imitation_rate: float = 0.0
    imitation_decay: float = 0.95
    max_grad_norm: float = 0.5  # SB3 default, kept by TCDM
    # KL control (SB3 ``target_kl``): an update's epochs stop at the first minibatch whose approximate KL from the
    # rollout's policy exceeds 1.5 x this. None: every epoch runs (paper). Multi-task runs measured KL 0.2-1.25 per
    # update where single-task ones were at 0.06-0.18 (docs/prior.md), clipping is then no longer a trust region.
    target_kl: float | None = None
    # How advantages are standardised before the policy loss: "batch" (SB3, TCDM, the paper: over each minibatch) or
    # "task" (first over each task's envs of the rollout, to mean 0 and std 1, then as "batch"), so that every task
    # weighs the same in an update. In two rollouts of the myodex14 prior (iteration 4900) a task's advantage std ran
    # from 3.0 (airplane-pass1) to 26.9 (wineglass-drink2): four tasks made 57 % of the summed |advantage|, the four
    # that the default recipe solves alone (stamp-stamp1, mug-drink3, train-play1, airplane-pass1) 14 %
    # (docs/learning.md, "Thirty-first session"). On one task the two are the same.
    advantage_normalization: str = "batch"
    normalize_observations: bool = True  # myosuite agents/sb3_job_script.py: VecNormalize(norm_obs=True)
    clip_observations: float = 10.0  # same source (clip_obs=10)
    # Learning-rate schedule: learning_rate until lr_decay_start samples (the run's schedule position, as for the
    # exploration schedule), then a line down to final_learning_rate over lr_decay_samples more, then constant.
    # None: constant (paper). Smaller steps once a task is found keep PPO from stepping off it, the role the
    # exploration decay plays for the noise (a solved duck-lift fell from 0.985 to 0.716 at a constant rate).
    final_learning_rate: float | None = None
    lr_decay_start: int = 0
    lr_decay_samples: int = 1_000_000

    def __post_init__(self):
        if self.final_learning_rate is not None and not 0 < self.final_learning_rate <= self.learning_rate:
            raise ValueError(f"final_learning_rate={self.final_learning_rate} must be in (0, learning_rate="
                             f"{self.learning_rate}]: the schedule only lowers the learning rate")
        if self.lr_decay_samples < 1 or self.lr_decay_start < 0:
            raise ValueError("lr_decay_samples must be >= 1 and lr_decay_start >= 0")
        if self.final_log_std is not None and self.final_log_std > self.log_std_init:
            raise ValueError(f"final_log_std={self.final_log_std} must not exceed log_std_init={self.log_std_init}: "
                             "the schedule only shrinks exploration")
        if self.target_kl is not None and not self.target_kl > 0:
            raise ValueError(f"target_kl must be > 0 (or None: no KL limit), got {self.target_kl}")
        if self.log_std_decay_samples < 1 or self.log_std_decay_start < 0:
            raise ValueError("log_std_decay_samples must be >= 1 and log_std_decay_start >= 0")
        if self.decay_trigger is not None and self.final_log_std is None:
            raise ValueError(f"log_std_decay_{self.decay_trigger[0]} needs final_log_std (the std the decay ends at)")
        if self.log_std_decay_success is not None and self.log_std_decay_carry is not None:
            raise ValueError("the exploration decay waits for one trigger: log_std_decay_success or "
                             "log_std_decay_carry, not both")
        if self.log_std_decay_carry is not None and not 0 < self.log_std_decay_carry <= 1:
            raise ValueError(f"log_std_decay_carry is a fraction of the reference's lifted frames in (0, 1], "
                             f"got {self.log_std_decay_carry}")
        if self.arm_log_std_init is not None and not np.isfinite(self.arm_log_std_init):
            raise ValueError(f"arm_log_std_init must be a finite log std, got {self.arm_log_std_init}")
        if self.use_sde and self.final_log_std is not None:
            raise ValueError("final_log_std caps a per-action log std; with use_sde the log std is per feature "
                             "and action, so the exploration schedule is not available (drop one of them)")
        if self.sde_sample_freq == 0 or self.sde_sample_freq < -1:
            raise ValueError(f"sde_sample_freq must be -1 (once per rollout) or a number of steps >= 1, "
                             f"got {self.sde_sample_freq}")
        if self.imitation_rate < 0 or not 0 < self.imitation_decay <= 1:
            raise ValueError(f"imitation_rate must be >= 0 and imitation_decay in (0, 1], got {self.imitation_rate} "
                             f"and {self.imitation_decay}")
        if self.advantage_normalization not in ADVANTAGE_NORMALIZATIONS:
            raise ValueError(f"advantage_normalization must be one of {list(ADVANTAGE_NORMALIZATIONS)}, "
                             f"got {self.advantage_normalization!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}")
        if self.samples_per_iteration % self.batch_size:
            raise ValueError(
                f"samples_per_iteration={self.samples_per_iteration} is not a multiple of batch_size={self.batch_size}"
            )


    @property
    def decay_trigger(self) -> tuple[str, float] | None:
        """What the exploration decay waits for: ("success" | "carry", threshold), None: a fixed start."""
        if self.log_std_decay_success is not None:
            return "success", self.log_std_decay_success
        if self.log_std_decay_carry is not None:
            return "carry", self.log_std_decay_carry
        return None


ACTIVATIONS = ("tanh", "relu", "elu")
ADVANTAGE_NORMALIZATIONS = ("batch", "task")
# The learners: on-policy PPO (the paper's), off-policy SAC (stable-baselines3), TQC and CrossQ (sb3-contrib).
ALGORITHMS = ("ppo", "sac", "tqc", "crossq")
SCHEDULE_UNITS = ("task", "run")


@dataclass(frozen=True)
class OffPolicyConfig:
    """SAC / TQC / CrossQ settings (stable-baselines3's defaults unless noted). One update step per
    ``train_freq`` batched env steps does ``gradient_steps`` gradient steps, so with 32 envs the
    defaults make 8 / 32 = 0.25 updates per sample. Evaluation and checkpoints still come every
    ``ppo.samples_per_iteration`` samples (one "iteration"), as for PPO."""

    learning_rate: float = 3e-4
    buffer_size: int = 1_000_000  # transitions
    learning_starts: int = 10_000  # samples of the initial policy before the first update (SB3: 100)
    batch_size: int = 256
    tau: float = 0.005  # target network averaging (CrossQ has no target network)
    gamma: float = 0.99
    train_freq: int = 1  # batched env steps between updates
    gradient_steps: int = 8
    policy_layers: tuple[int, ...] = (256, 256)
    critic_layers: tuple[int, ...] = (256, 256)
    ent_coef: str = "auto"  # "auto" (learned, SB3) or a float as text, e.g. "0.01"
    policy_delay: int = 3  # CrossQ only: critic updates per actor update (sb3-contrib's default)
    save_replay_buffer: bool = True  # beside every checkpoint, so a resumed run continues exactly

    def __post_init__(self):
        if min(self.buffer_size, self.batch_size, self.train_freq, self.gradient_steps, self.policy_delay) < 1:
            raise ValueError("buffer_size, batch_size, train_freq, gradient_steps and policy_delay must be >= 1")
        if self.ent_coef != "auto":
            try:
                float(self.ent_coef.removeprefix("auto_"))
            except ValueError:
                raise ValueError(f"ent_coef must be 'auto', 'auto_<init>' or a number, got {self.ent_coef!r}") from None


def log_std_decay_start(ppo: PPOConfig, evaluations: Iterable[tuple[int, float]] = ()) -> int | None:
    """The sample count at which the exploration decay starts: ``ppo.log_std_decay_start``, or with a
    trigger (``ppo.decay_trigger``) the first of ``evaluations`` ((samples, the trigger's measure of the
    stochastic policy) in order) at or after it that reaches the threshold (None: not reached yet)."""
    if ppo.decay_trigger is None:
        return ppo.log_std_decay_start
    threshold = ppo.decay_trigger[1]
    return next((samples for samples, measure in evaluations
                 if samples >= ppo.log_std_decay_start and measure >= threshold), None)


def log_std_ceiling(ppo: PPOConfig, samples: int, decay_start: int | None) -> float | None:
    """The exploration schedule's cap on the policy's log std after ``samples``, for a decay that
    started at ``decay_start`` (None: not started; see ``log_std_decay_start``). None: no cap."""
    if ppo.final_log_std is None:
        return None
    if decay_start is None:
        return ppo.log_std_init
    progress = min(1.0, max(0.0, samples - decay_start) / ppo.log_std_decay_samples)
    return ppo.log_std_init + progress * (ppo.final_log_std - ppo.log_std_init)


def learning_rate_at(ppo: PPOConfig, samples: int) -> float:
    """PPO's learning rate after ``samples`` (schedule position) under ``ppo``'s learning-rate schedule."""
    if ppo.final_learning_rate is None:
        return ppo.learning_rate
    progress = min(1.0, max(0.0, samples - ppo.lr_decay_start) / ppo.lr_decay_samples)
    return ppo.learning_rate + progress * (ppo.final_learning_rate - ppo.learning_rate)


@dataclass(frozen=True)
class TrainConfig:
    """One training run. ``tasks`` is what the user typed (task, set or comma list); the resolved
    names are stored beside it so a run stays reproducible if a set's definition changes."""

    tasks: str
    iterations: int = PAPER_ITERATIONS
    num_envs: int = 32
    seed: int = 0
    eval_every: int = 50  # iterations; 0 disables periodic evaluation (the final one still runs)
    eval_episodes: int = 5  # per task and per mode (deterministic, stochastic)
    checkpoint_every: int = 50  # iterations, for resuming; only the newest `keep_checkpoints` are kept
    keep_checkpoints: int = 2
    checkpoint_at: tuple[int, ...] = ()  # kept forever (e.g. the paper's 2500, 7500, 12500, 37500)
    # End the run at the first periodic evaluation whose mean deterministic S reaches this (0.8: the paper's
    # "solved"), checkpointed there; None trains the whole budget. A stopping rule, so it may change on resume.
    stop_at_success: float | None = None
    # With it (or alone), that evaluation's mean deterministic lifted S, over the tasks whose reference lifts, must
    # reach this too (issue 10's target: 0.5), so that a slide along the resting frames does not end the run.
    stop_at_lifted_success: float | None = None
    init_from: str | None = None  # checkpoint to start from (fine-tuning), relative to the run root; None: from scratch
    reset_log_std: bool = False  # fine-tuning: restart exploration at ppo.log_std_init instead of the prior's
    # Fine-tuning: zero the prior's action-mean layer, so the tuned policy starts at action 0 (the recipe's own start:
    # the arm's path, the muscles' hold) on the prior's features and value function, not at the prior's actions.
    reset_action_mean: bool = False
    # Plans (myodex plan, .npz) the new PPO policy is behaviour-cloned to before training, relative to the run root;
    # plan_demonstrations: without them, plan each task first (myodex.rl.planning, kept in RUN/plans) and clone those
    demonstrations: tuple[str, ...] = ()
    plan_demonstrations: bool = False
    recipe: str = "paper"  # the named recipe env and ppo started from (myodex.rl.recipes); runs before recipes: paper
    algorithm: str = "ppo"  # one of ALGORITHMS; the off-policy ones read off_policy (ppo: its iteration size only)
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    off_policy: OffPolicyConfig = field(default_factory=OffPolicyConfig)
    # What the recipes' sample schedules (the lift curriculum's object weight, the exploration decay) count:
    # "task", the samples each task got (the run's / its number of tasks), so that a schedule measured on one
    # task keeps its meaning on myodex14; "run", the run's own samples (multi-task runs before this option).
    schedule_samples: str = "task"

    def __post_init__(self):
        if self.iterations < 1:
            raise ValueError("iterations must be >= 1")
        if self.schedule_samples not in SCHEDULE_UNITS:
            raise ValueError(f"schedule_samples must be one of {SCHEDULE_UNITS}, got {self.schedule_samples!r}")
        if self.ppo.samples_per_iteration % self.num_envs:
            divisors = [k for k in (8, 16, 32, 64, 128) if self.ppo.samples_per_iteration % k == 0]
            raise ValueError(
                f"samples_per_iteration={self.ppo.samples_per_iteration} must be a multiple of "
                f"num_envs={self.num_envs}; try --num-envs {' / '.join(map(str, divisors))}"
            )
        if min(self.eval_every, self.checkpoint_every, self.eval_episodes - 1, self.keep_checkpoints - 1) < 0:
            raise ValueError("eval_every and checkpoint_every must be >= 0, eval_episodes and keep_checkpoints >= 1")
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm must be one of {ALGORITHMS}, got {self.algorithm!r}")
        if self.algorithm != "ppo" and self.ppo.final_log_std is not None:
            raise ValueError(f"the exploration schedule (ppo.final_log_std) is PPO's; {self.algorithm} learns its "
                             "entropy (off_policy.ent_coef)")
        if self.algorithm != "ppo" and self.ppo.final_learning_rate is not None:
            raise ValueError(f"the learning-rate schedule (ppo.final_learning_rate) is PPO's; {self.algorithm} takes "
                             "a constant off_policy.learning_rate")
        if self.algorithm != "ppo" and self.ppo.arm_log_std_init is not None:
            raise ValueError(f"ppo.arm_log_std_init sets PPO's initial shoulder noise; {self.algorithm} learns its "
                             "entropy (off_policy.ent_coef)")
        if self.algorithm != "ppo" and self.ppo.advantage_normalization != "batch":
            raise ValueError(f"ppo.advantage_normalization standardises PPO's advantages; {self.algorithm} has none")
        if self.algorithm != "ppo" and self.ppo.use_sde:
            raise ValueError(f"ppo.use_sde (gSDE exploration) is built for PPO here, not for {self.algorithm}")
        if self.ppo.imitation_rate > 0 and not self.clones_plans:
            raise ValueError("ppo.imitation_rate pulls the policy toward demonstrations: give plans (--demonstrations "
                             "PLAN.npz) or a recipe that plans them (adroit-plan)")
        if self.reset_action_mean and not self.init_from:
            raise ValueError("reset_action_mean zeroes a prior's action-mean layer: give a prior (init_from, "
                             "myodex finetune --prior), or leave it off (a new policy starts near action 0 anyway)")
        if self.clones_plans and (self.algorithm != "ppo" or self.init_from):
            raise ValueError("demonstrations warm-start a new PPO policy: not with an off-policy algorithm "
                             f"({self.algorithm}) or a prior (init_from)")
        for name in ("stop_at_success", "stop_at_lifted_success"):
            value = getattr(self, name)
            if value is not None and not 0 < value <= 1:
                raise ValueError(f"{name} is a deterministic S in (0, 1], got {value}")
            if value is not None and self.eval_every == 0:
                raise ValueError(f"{name} is checked at the periodic evaluations: set --eval-every > 0")
        if self.ppo.decay_trigger is not None and self.eval_every == 0:
            raise ValueError(f"ppo.log_std_decay_{self.ppo.decay_trigger[0]} is checked at the periodic evaluations: "
                             "set --eval-every > 0")

    @property
    def stop_rule(self) -> str | None:
        """The stopping rule in words, e.g. "det S >= 0.8, lifted S >= 0.5" (None: the whole budget)."""
        parts = [f"{label} >= {value:g}" for label, value in (("det S", self.stop_at_success),
                                                               ("lifted S", self.stop_at_lifted_success))
                 if value is not None]
        return ", ".join(parts) or None

    @property
    def clones_plans(self) -> bool:
        """A new policy starts as a behaviour clone of plans (given or made first)."""
        return bool(self.demonstrations) or self.plan_demonstrations

    @property
    def samples_per_iteration(self) -> int:
        """The unit of budgets, evaluations and checkpoints, for every algorithm."""
        return self.ppo.samples_per_iteration

    @cached_property
    def task_count(self) -> int:
        from myodex.tasks import resolve_tasks

        return len(resolve_tasks(self.tasks))

    @property
    def has_sample_schedule(self) -> bool:
        """A lift curriculum, an exploration decay or a learning-rate decay: what ``schedule_samples`` counts for."""
        curriculum = self.env.object_weight != 1.0 and self.env.object_weight_samples > 0
        return curriculum or self.ppo.final_log_std is not None or self.ppo.final_learning_rate is not None

    def schedule_position(self, samples: int) -> int:
        """Where the recipe's sample schedules stand after ``samples`` samples of this run."""
        return samples if self.schedule_samples == "run" else samples // self.task_count

    @property
    def n_steps(self) -> int:
        return self.ppo.samples_per_iteration // self.num_envs

    def to_dict(self) -> dict[str, Any]:
        from myodex.tasks import resolve_tasks

        data = dataclasses.asdict(self)
        data["task_names"] = [t.name for t in resolve_tasks(self.tasks)]
        data["myodex_version"] = __version__
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainConfig":
        data = {k: v for k, v in data.items() if k not in ("task_names", "myodex_version")}
        data["env"] = stored_env_config(data.pop("env", {}))
        data["ppo"] = from_fields(PPOConfig, data.get("ppo", {}))
        data["off_policy"] = from_fields(OffPolicyConfig, data.get("off_policy", {}))
        config = from_fields(cls, data)
        # Multi-task runs that predate schedule_samples counted their schedules in the run's samples (on one
        # task, or without a schedule, the unit changes nothing).
        if "schedule_samples" not in data and config.has_sample_schedule and config.task_count > 1:
            return dataclasses.replace(config, schedule_samples="run")
        return config


def stored_env_config(stored: dict[str, Any]) -> EnvConfig:
    """An EnvConfig written by any myodex version (a run's config.json, a plan): a setting it does not name
    reads as what runs did before that setting existed, not as today's default."""
    env = dict(stored)
    env["reward"] = from_fields(RewardConfig, env.get("reward", {}))
    # Runs that predate the physics options ran on the scene exactly as myosuite ships it,
    physics = env.get("physics", dataclasses.asdict(PhysicsConfig.myosuite()))
    # and those that predate object_mass weighed the objects' render meshes too.
    env["physics"] = from_fields(PhysicsConfig, {"object_mass": "myosuite", **physics})
    env.setdefault("pregrasp", "shipped")  # and started from the shipped pre-grasps;
    env.setdefault("reference_anchor", "myosuite")  # those before reference_anchor tracked the shipped references
    return from_fields(EnvConfig, env)


def budget_iterations(iterations: int | None, samples: int | None, samples_per_iteration: int) -> int:
    """``iterations``, or ``samples`` in whole iterations, or the paper's budget."""
    if iterations is not None and samples is not None:
        raise ValueError("give a budget in iterations or in samples, not both")
    if samples is not None:
        if samples < 1:
            raise ValueError("--samples must be >= 1")
        return -(-samples // samples_per_iteration)
    return iterations if iterations is not None else TrainConfig.__dataclass_fields__["iterations"].default


@dataclass(frozen=True)
class DistillConfig:
    """The paper's student: behaviour cloning of expert rollouts (appendix)."""

    experts: tuple[str, ...]  # expert run directories or checkpoints
    samples_per_expert: int = 1_000_000  # paper
    epochs: int = 10  # paper
    batch_size: int = 256  # paper
    learning_rate: float = 0.25  # paper (Adadelta)
    seed: int = 0
    num_envs: int = 32  # parallel rollouts while collecting
    eval_episodes: int = 5


# Keys that may change between a run and its resumption: extending the budget (or its stopping rule) is a
# resume, and the physics thread count is a property of the machine, not of the results.
RESUMABLE_KEYS = ("iterations", "stop_at_success", "stop_at_lifted_success", "myodex_version", "env.num_threads")
# Lists a resume may add to but not drop from: more milestone checkpoints (--checkpoint-at) for the budget a long run
# is finally called at change no result, while dropping one would let pruning delete its checkpoint.
GROWABLE_KEYS = ("checkpoint_at",)


def config_differences(stored: dict[str, Any], current: dict[str, Any]) -> list[str]:
    """Dotted keys whose values differ (JSON round trip first, so tuples compare equal to lists)."""
    a, b = _flatten(json.loads(json.dumps(stored))), _flatten(json.loads(json.dumps(current)))

    def resumable(key: str) -> bool:
        growable = key.rsplit(".", 1)[-1] in GROWABLE_KEYS  # also a job's "config.checkpoint_at"
        return key in RESUMABLE_KEYS or (growable and set(a.get(key) or ()) <= set(b.get(key) or ()))

    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k) and not resumable(k))


def describe_differences(stored: dict[str, Any], current: dict[str, Any], keys: list[str]) -> str:
    """``"key: run has X, now Y; ..."`` for the dotted ``keys``."""
    def lookup(data: Any, dotted: str) -> Any:
        for part in dotted.split("."):
            if not isinstance(data, dict) or part not in data:
                return "<absent>"
            data = data[part]
        return data

    return "; ".join(f"{k}: run has {lookup(stored, k)!r}, now {lookup(current, k)!r}" for k in keys)


def _flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out
