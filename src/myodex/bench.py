"""Throughput of the batched environment against the raw physics ceiling, measured in one run.

The ceiling replays, with ``mujoco.rollout`` alone, exactly the physics the environment just did:
each slice of environment steps (random actions, episodes ending and resetting as they do) records
its states and controls, and the next ceiling slice steps the same states with the same controls.
Contact-rich states near the pre-grasp cost more than a hand flailing in free air, so replaying the
same states is what makes the ratio mean "overhead of everything that is not physics". Slices
alternate, so machine noise hits both alike.
"""

from __future__ import annotations

import contextlib
import io
import time
from dataclasses import dataclass

import numpy as np

from myodex.env.backend import RolloutBackend
from myodex.env.kinematics import minimum_jerk
from myodex.env.tracking import ACTION_SIZE


@dataclass
class EnvBenchmark:
    tasks: list[str]
    num_envs: int
    num_threads: int
    seconds: float
    env_steps_per_s: float
    physics_ceiling_steps_per_s: float
    ratio: float


def measure_env_throughput(tasks, num_envs: int = 32, seconds: float = 10.0, seed: int = 0, slices: int = 10,
                           config=None) -> EnvBenchmark:
    """Random actions in ``make_vec_env(tasks, num_envs)`` vs. ``mujoco.rollout`` alone on the same models."""
    from myodex.env import MyoDexVecEnv
    from myodex.env.vec_env import assign_tasks
    from myodex.tasks import resolve_tasks

    vec_env = MyoDexVecEnv(assign_tasks(resolve_tasks(tasks), num_envs), config, seed=seed)
    batch = vec_env.batch
    ceiling = RolloutBackend(batch.backend.models, batch.backend.num_threads)
    substeps = batch.config.substeps
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, (64, num_envs, batch.action_size)).astype(np.float32)
    controls = np.stack([batch.controls(a) for a in actions])
    vec_env.reset()
    counts, elapsed = np.zeros(2), np.zeros(2)
    for _ in range(slices):
        visited = []
        start = time.perf_counter()
        while time.perf_counter() - start < seconds / (2 * slices):
            k = len(visited)
            visited.append(batch.backend.state.copy())
            vec_env.step(actions[k % len(actions)])
        elapsed[0] += time.perf_counter() - start
        start = time.perf_counter()
        for k, state in enumerate(visited):
            ceiling.state[:] = state
            ceiling.step(controls[k % len(controls)], substeps)
        elapsed[1] += time.perf_counter() - start
        counts += len(visited) * num_envs
    env_rate, ceiling_rate = counts / elapsed
    return EnvBenchmark(
        tasks=[t.name for t in batch.unique_tasks], num_envs=num_envs, num_threads=batch.backend.num_threads,
        seconds=float(elapsed.sum()), env_steps_per_s=float(env_rate),
        physics_ceiling_steps_per_s=float(ceiling_rate), ratio=float(env_rate / ceiling_rate),
    )


def write_record(out: str | None, record) -> None:
    """A benchmark's JSON record, written only where ``--out`` says (never into tracked files by default)."""
    if out:
        import json
        from pathlib import Path

        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(record, indent=1))
        print(f"wrote {out}")


def arm_path_config(recipe: str):
    """``recipe``'s evaluation EnvConfig on one physics thread, for the benchmarks of action 0's arm path; an
    error naming the fix if the recipe holds the arm at the pre-grasp (no path)."""
    import dataclasses

    from myodex.rl.recipes import get_recipe

    config = dataclasses.replace(get_recipe(recipe).env_config(), num_threads=1).for_evaluation(0.0)
    if config.arm_action == "pregrasp":
        raise ValueError(f"recipe {recipe!r} holds the arm at the pre-grasp (arm_action='pregrasp'): there is no "
                         "path; name a recipe with arm_action 'object' or 'grasp'")
    return config


def servo_response(model, joint: str, amplitude: float, ramp: bool, duration: float,
                   control_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One position servo's step (``ramp=False``) or ramp (``amplitude`` per second) in free space, contacts off,
    every other servo holding its start; the target updated once per ``control_dt``. Returns the control-step
    times and the target-minus-position errors (``benchmarks/adroit_arm_servo.py``, the Adroit arm tests)."""
    import mujoco

    model = model.__copy__()
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    joint_id = model.joint(joint).id
    actuator = int(np.flatnonzero(model.actuator_trnid[:, 0] == joint_id)[0])
    address = model.jnt_qposadr[joint_id]
    data.ctrl[:] = np.clip(data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]], *model.actuator_ctrlrange.T)
    start, substeps = data.qpos[address], round(control_dt / model.opt.timestep)
    times, errors = [], []
    for k in range(round(duration / control_dt)):
        t = (k + 1) * control_dt
        data.ctrl[actuator] = start + amplitude * (t if ramp else 1.0)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        times.append(data.time)
        errors.append(data.ctrl[actuator] - data.qpos[address])
    return np.array(times), np.array(errors)


def forearm_position(batch) -> np.ndarray:
    """(N, 3) where the shoulder puts the forearm: the pronation-axis anchor, fixed in the ulna."""
    import mujoco

    out = []
    for model, qpos in zip(batch.backend.models, batch.backend.qpos):
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        out.append(data.xanchor[model.joint("pro_sup").id].copy())
    return np.array(out)


# myosuite ids of some myodex14 tasks (as registered in myosuite.envs.myo.myodm), for the paper's stack
TRACK_ENV_IDS = {
    "airplane-fly1": "MyoHandAirplaneFly-v0", "stamp-stamp1": "MyoHandStampStamp-v0",
    "mouse-lift": "MyoHandMouseLift-v0", "cup-drink1": "MyoHandCupDrink-v0",
}


def make_track_env(task: str):
    """One myosuite 2.12.2 TrackEnv (its registration prints a banner, silenced here)."""
    with contextlib.redirect_stdout(io.StringIO()):
        import myosuite  # noqa: F401
        from myosuite.utils import gym

        return gym.make(TRACK_ENV_IDS[task])


@dataclass
class TrainBenchmark:
    tasks: list[str]
    num_envs: int
    iterations: int
    train_samples_per_s: float
    env_only_steps_per_s: float
    ratio: float
    update_overhead_s_per_iteration: float


def _log_nowhere(model) -> None:
    """A logger without outputs: without one, every SB3 ``learn()`` makes an empty SB3-<time> folder in /tmp."""
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))


def measure_train_throughput(tasks, num_envs: int = 32, iterations: int = 4, seed: int = 0) -> TrainBenchmark:
    """PPO iterations (rollout + update, the paper's settings) alternating with the same number of
    env-steps of random actions on an identical vector env, after one warm-up iteration each."""
    from myodex.env.vec_env import MyoDexVecEnv
    from myodex.rl.config import TrainConfig
    from myodex.rl.algorithms import build_model
    from myodex.rl.training import make_training_env

    config = TrainConfig(tasks=",".join(tasks) if not isinstance(tasks, str) else tasks, num_envs=num_envs, seed=seed)
    spi = config.ppo.samples_per_iteration
    env = make_training_env(config)
    model = build_model(env, config)
    _log_nowhere(model)
    plain = MyoDexVecEnv(env.venv.env_tasks, config.env, seed=seed)
    plain.reset()
    actions = np.random.default_rng(seed).uniform(-1, 1, (config.n_steps, num_envs, ACTION_SIZE)).astype(np.float32)
    elapsed = np.zeros(2)
    for k in range(iterations + 1):
        start = time.perf_counter()
        model.learn(total_timesteps=spi, reset_num_timesteps=False)
        train_time = time.perf_counter() - start
        start = time.perf_counter()
        for step_actions in actions:
            plain.step(step_actions)
        env_time = time.perf_counter() - start
        if k > 0:
            elapsed += (train_time, env_time)
    train_rate, env_rate = iterations * spi / elapsed
    return TrainBenchmark(
        tasks=[t.name for t in env.venv.batch.unique_tasks], num_envs=num_envs, iterations=iterations,
        train_samples_per_s=float(train_rate), env_only_steps_per_s=float(env_rate),
        ratio=float(train_rate / env_rate), update_overhead_s_per_iteration=float((elapsed[0] - elapsed[1]) / iterations),
    )


def measure_paper_stack(task: str, num_envs: int = 4, iterations: int = 2, subprocess: bool = True, seed: int = 0) -> float:
    """Training samples/s of the paper's stack: SB3 PPO (same settings) on myosuite TrackEnvs in a
    SubprocVecEnv (or DummyVecEnv), after one warm-up iteration."""
    import functools

    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from myodex.rl.config import TrainConfig
    from myodex.rl.algorithms import build_model

    factories = [functools.partial(make_track_env, task) for _ in range(num_envs)]
    venv = SubprocVecEnv(factories) if subprocess else DummyVecEnv(factories)
    config = TrainConfig(tasks=task, num_envs=num_envs, seed=seed)
    model = build_model(venv, config)
    _log_nowhere(model)
    spi = config.ppo.samples_per_iteration
    model.learn(total_timesteps=spi)
    start = time.perf_counter()
    model.learn(total_timesteps=iterations * spi, reset_num_timesteps=False)
    rate = iterations * spi / (time.perf_counter() - start)
    venv.close()
    return float(rate)


@dataclass
class GraspTest:
    """A policy-free squeeze and lift: from the pre-grasp, close the hand with a fixed muscle pattern,
    then raise the shoulder (``ARTz``) by ``lift`` along a minimum-jerk path and hold."""

    squeeze: float = 0.5  # excitation of the hand-closing muscles (all other muscles 0.05)
    close_steps: int = 15  # 0.3 s closing before the lift
    lift_steps: int = 20  # 0.4 s minimum-jerk rise
    hold_steps: int = 15  # 0.3 s held up
    lift: float = 0.08  # m of ARTz rise


def scripted_grasp(tasks, config=None, test: GraspTest = GraspTest(), seed: int = 0) -> list[dict]:
    """Run ``test`` on each task (one env per task, batched) and report whether the object came along.

    Per task: ``object_lift`` (m, object height gain at the end), ``wrist_lift`` (m), ``held``
    (object_lift >= half the wrist lift at the end), ``max_lift`` and ``steps_per_s`` of the batch.
    """
    from myodex.env import EnvConfig, TrackingBatch
    from myodex.tasks import resolve_tasks

    tasks = resolve_tasks(tasks) if isinstance(tasks, str) else list(tasks)
    batch = TrackingBatch(tasks, config or EnvConfig(), seed=seed)
    controls = squeeze_controls(batch, test)
    z0, wrist0 = batch.geometry()[0][:, 2].copy(), batch._wrist.com(batch.backend.qpos)[:, 2].copy()
    max_lift = np.zeros(batch.num_envs)
    start = time.perf_counter()
    for ctrl in controls:
        batch.backend.step(ctrl, batch.config.substeps)
        max_lift = np.maximum(max_lift, batch.geometry()[0][:, 2] - z0)
    elapsed = time.perf_counter() - start
    object_lift = batch.geometry()[0][:, 2] - z0
    wrist_lift = batch._wrist.com(batch.backend.qpos)[:, 2] - wrist0
    return [{"task": t.name, "object_lift": float(o), "wrist_lift": float(w), "max_lift": float(m),
             "held": bool(o >= 0.5 * w), "steps_per_s": len(controls) * batch.num_envs / elapsed}
            for t, o, w, m in zip(tasks, object_lift, wrist_lift, max_lift)]


@dataclass
class GripTrial:
    """Per env of one grip trial: object displacement relative to the wrist (m) after the gravity
    phase and after the lift, and the peak vertical wrist acceleration of the lift (m/s^2)."""

    slip_gravity: np.ndarray
    slip_lift: np.ndarray
    peak_wrist_acceleration: np.ndarray

    @property
    def held(self) -> np.ndarray:
        return np.maximum(self.slip_gravity, self.slip_lift) < GRIP_HELD


GRIP_HELD = 0.01  # m of slip relative to the wrist under which a grasp counts as holding


def grip_trial(env_tasks, excitation: np.ndarray, config=None, close_steps: int = 10, hold_steps: int = 15,
               lift: float = 0.05, lift_steps: int = 5) -> GripTrial:
    """Does a grasp hold? Each env starts with its hand at the demonstrated (reference ``robot``)
    posture of the frame where the reference object is highest, the object at its reference pose
    there (in the air), and holds the muscle ``excitation`` (N, 39) throughout:

    1. close: ``close_steps`` while the object is held in place kinematically, so the fingers settle
       on its surface instead of starting inside it (retargeted grasps penetrate by 1-2 cm);
    2. gravity: the object is released and the arm holds still for ``hold_steps``;
    3. lift: the shoulder (``ARTz``) rises ``lift`` along a minimum-jerk path of ``lift_steps``, then
       holds ``hold_steps`` (the references' vertical accelerations peak at 12-44 m/s^2).
    """
    from myodex import rotations
    from myodex.env import EnvConfig, TrackingBatch
    from myodex.env.observation import HAND_DOF
    from myodex.env.tracking import NUM_ARM
    from myodex.tasks import CONTROL_DT

    batch = TrackingBatch(env_tasks, config or EnvConfig())
    backend, n = batch.backend, batch.num_envs
    qpos = backend.qpos.copy()
    for i, task in enumerate(env_tasks):
        ref = task.reference
        pos, quat = ref.object_pose_at(np.arange(task.horizon + 1) * CONTROL_DT)
        frame = int(np.argmax(pos[:, 2]))
        hand_frame = int(np.argmin(np.abs(ref.times - frame * CONTROL_DT)))
        qpos[i, :HAND_DOF] = np.clip(ref.hand_qpos[hand_frame], *batch._hand_range.T)
        qpos[i, HAND_DOF:HAND_DOF + 6] = np.concatenate([pos[frame], rotations.to_intrinsic_xyz(quat[frame])])
    backend.set_state(np.arange(n), qpos)
    ctrl = np.zeros((n, backend.nu))
    ctrl[:, :NUM_ARM] = np.clip(qpos[:, :NUM_ARM], batch._arm_ctrl_range[:, 0], batch._arm_ctrl_range[:, 1])
    ctrl[:, NUM_ARM:] = excitation
    arm_z = ctrl[:, 2].copy()
    held_object = slice(HAND_DOF, HAND_DOF + 6)
    for _ in range(close_steps):
        backend.step(ctrl, batch.config.substeps)
        backend.qpos[:, held_object] = qpos[:, held_object]
        backend.qvel[:, held_object] = 0.0

    def relative():
        return batch.geometry()[0] - batch._wrist.com(backend.qpos)

    start = relative().copy()
    for _ in range(hold_steps):
        backend.step(ctrl, batch.config.substeps)
    slip_gravity = np.linalg.norm(relative() - start, axis=1)
    phase = np.clip(np.arange(1, lift_steps + hold_steps + 1) / lift_steps, 0.0, 1.0)
    rise = lift * minimum_jerk(phase)
    wrist_z = [batch._wrist.com(backend.qpos)[:, 2]]
    for height in rise:
        ctrl[:, 2] = np.minimum(arm_z + height, batch._arm_ctrl_range[2, 1])
        backend.step(ctrl, batch.config.substeps)
        wrist_z.append(batch._wrist.com(backend.qpos)[:, 2])
    slip_lift = np.linalg.norm(relative() - start, axis=1)
    acceleration = np.abs(np.diff(np.array(wrist_z), 2, axis=0)).max(axis=0) / CONTROL_DT**2
    return GripTrial(slip_gravity, slip_lift, acceleration)


def optimise_grip(task, config=None, iterations: int = 6, population: int = 32, elites: int = 6,
                  seed: int = 0) -> dict:
    """The best constant muscle pattern for ``grip_trial`` on ``task``, by the cross-entropy method
    (start: flexors 0.3, other muscles 0.05, std 0.25). Returns the best trial's numbers and pattern."""
    from myodex import physics
    from myodex.env.tracking import NUM_ARM, NUM_MUSCLES
    from myodex.robots import ROBOTS

    rng = np.random.default_rng(seed)
    mean = np.full(NUM_MUSCLES, 0.05)
    mean[ROBOTS["myohand"].closing_actuator_ids(physics.load_model(task.object)) - NUM_ARM] = 0.3
    std = np.full(NUM_MUSCLES, 0.25)
    best: dict = {"cost": np.inf}
    start = time.perf_counter()
    for _ in range(iterations):
        candidates = np.clip(mean + std * rng.standard_normal((population, NUM_MUSCLES)), 0.0, 1.0)
        trial = grip_trial([task] * population, candidates, config)
        cost = trial.slip_gravity + trial.slip_lift + 0.01 * candidates.mean(axis=1)
        order = np.argsort(cost)
        if cost[order[0]] < best["cost"]:
            k = order[0]
            best = {"cost": float(cost[k]), "slip_gravity": float(trial.slip_gravity[k]),
                    "slip_lift": float(trial.slip_lift[k]), "held": bool(trial.held[k]),
                    "peak_wrist_acceleration": float(trial.peak_wrist_acceleration[k]),
                    "excitation": candidates[k].round(3).tolist()}
        top = candidates[order[:elites]]
        mean, std = top.mean(axis=0), np.maximum(top.std(axis=0), 0.02)
    best["rollouts"] = iterations * population
    best["seconds"] = time.perf_counter() - start
    return best


def squeeze_controls(batch, test: GraspTest = GraspTest()) -> np.ndarray:
    """(steps, N, nu) controls of the scripted squeeze-and-lift from each env's pre-grasp."""
    from myodex.env.tracking import NUM_ARM
    from myodex.robots import ROBOTS

    steps = test.close_steps + test.lift_steps + test.hold_steps
    phase = np.clip((np.arange(1, steps + 1) - test.close_steps) / test.lift_steps, 0.0, 1.0)
    rise = test.lift * minimum_jerk(phase)
    ctrl = np.repeat(batch.controls(np.zeros((batch.num_envs, ACTION_SIZE)))[None], steps, axis=0)
    ctrl[:, :, NUM_ARM:] = 0.05
    ctrl[:, :, ROBOTS["myohand"].closing_actuator_ids(batch.backend.models[0])] = test.squeeze
    ctrl[:, :, 2] = np.minimum(batch._init_qpos[None, :, 2] + rise[:, None], batch._arm_ctrl_range[2, 1])
    return ctrl


def compare_physics(tasks, configs: dict, num_envs: int = 28, seconds: float = 10.0, slices: int = 6,
                    seed: int = 0) -> list[dict]:
    """Physics steps/s of each named ``EnvConfig`` on the same tasks, measured in alternating slices of
    one run, on two workloads: ``random`` controls (uniform actions) and ``squeeze`` (the scripted
    grasp of ``scripted_grasp`` from the pre-grasp, restarted every episode): contact-rich states.
    """
    from myodex.env import TrackingBatch
    from myodex.env.vec_env import assign_tasks
    from myodex.tasks import resolve_tasks

    env_tasks = assign_tasks(resolve_tasks(tasks) if isinstance(tasks, str) else list(tasks), num_envs)
    batches = {name: TrackingBatch(env_tasks, config, seed=seed) for name, config in configs.items()}
    first = next(iter(batches.values()))
    rng = np.random.default_rng(seed)
    workloads = {
        "random": np.stack([first.controls(a) for a in rng.uniform(-1, 1, (50, num_envs, ACTION_SIZE))]),
        "squeeze": squeeze_controls(first),
    }
    counts = {(w, n): 0 for w in workloads for n in batches}
    elapsed = {(w, n): 0.0 for w in workloads for n in batches}
    for _ in range(slices):
        for workload, controls in workloads.items():
            for name, batch in batches.items():
                batch.reset(np.arange(num_envs))
                start = time.perf_counter()
                k = 0
                while time.perf_counter() - start < seconds / (slices * len(workloads) * len(batches)):
                    if k == len(controls):
                        batch.reset(np.arange(num_envs))
                        k = 0
                    batch.backend.step(controls[k], batch.config.substeps)
                    k += 1
                    counts[workload, name] += num_envs
                elapsed[workload, name] += time.perf_counter() - start
    return [{"workload": w, "physics": n, "steps_per_s": counts[w, n] / elapsed[w, n]} for (w, n) in counts]
