"""The batched MyoDM object-tracking simulation: N environments, each bound to its own task.

This is the one place where actions become controls (MyoHand: muscle excitations and shoulder
targets; Adroit: joint position targets), physics advances, and observation, reward, termination
and the paper's metrics are computed, all vectorised over the batch. One robot per batch
(``EnvConfig.robot``, ``myodex.robots``). ``MyoDexVecEnv`` (stable-baselines3) and ``MyoDexEnv``
(gymnasium) are thin adapters.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import mujoco
import numpy as np

from myodex import physics, rotations
from myodex.env.backend import RolloutBackend
from myodex.env.config import EnvConfig
from myodex.env.grasp_synthesis import synthesised_grasp
from myodex.env.kinematics import BodyKinematics, minimum_jerk, object_following_arm
from myodex.env.muscle_hold import (RESTING_TOLERANCE, grasp_start_levels, grasp_starts, last_resting_frame,
                                    repaired_reference_states, task_hold_activations)
from myodex.env.observation import NUM_ARM, ObservationLayout, build_observation
from myodex.env.plans import Plan, load_plans
from myodex.env.reward import reward_terms
from myodex.robots import ARM_ROOT_JOINT, ROBOTS, get_robot
from myodex.tasks import CONTROL_DT, Task

NUM_MUSCLES = ROBOTS["myohand"].muscles
ACTION_SIZE = ROBOTS["myohand"].action_size  # the MyoHand's; ``TrackingBatch.action_size`` is the batch's robot's
WRIST_BODY = ROBOTS["myohand"].wrist_body  # myosuite's wrist reference for the hand-object distance
OFF_TABLE_HEIGHT = 0.01  # m above its start height from which the object counts as off the table
HELD_STATES_PER_TASK = 256  # held_init draws from the last states of this many, per task (random replacement)
GRIP_FINGERS = 2  # fingers opposing the thumb for a full grip (``TrackingBatch.grip``)
EXPECTATION_NODES = 16  # Gauss-Hermite nodes per action dimension for expected_controls
# The reverse curriculum over grasp start levels (grasp_schedule="frontier", ``GraspCurriculum``)
CURRICULUM_RATE = 0.1  # weight of each finished episode in its level's running competence
CURRICULUM_MASTERED = 0.5  # competence from which a level counts as mastered
CURRICULUM_WINDOW = 3  # levels drawn at the frontier: the lowest mastered one and the two below it
CURRICULUM_SPREAD = 0.2  # fraction of the draws made uniformly over every level, so each estimate stays fresh


class Geometry(NamedTuple):
    """Where the object is and where it should be, per env (positions in the reference frame)."""

    object_pos: np.ndarray  # (N, 3)
    object_quat: np.ndarray  # (N, 4)
    hand_to_object: np.ndarray  # (N, 3) object COM minus wrist COM (``Robot.wrist_body``)
    target_pos: np.ndarray  # (N, lookahead, 3)
    target_quat: np.ndarray  # (N, lookahead, 4)


@dataclass
class StepResult:
    observation: np.ndarray  # (N, obs) float32
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool: object lost, hand too far, or physics failure
    truncated: np.ndarray  # (N,) bool: reached the end of the reference
    physics_failure: np.ndarray  # (N,) bool
    terms: dict[str, np.ndarray]  # reward terms, (N,) each
    position_error: np.ndarray  # (N,) m, object to its reference position after the step (S counts it < 1 cm)
    orientation_error: np.ndarray  # (N,) rad
    object_height: np.ndarray  # (N,) m above the object's start
    target_height: np.ndarray  # (N,) m, the reference's, above the same start
    on_table: np.ndarray  # (N,) bool: the object touches the table


class HeldStates:
    """Per task, up to ``HELD_STATES_PER_TASK`` physics states (with their reference step) at which an
    episode held the object up; once full, each new state replaces a random one, so the store follows the
    policy as it improves. Not checkpointed: a resumed run refills it."""

    def __init__(self, num_tasks: int, state_size: int, seed: int | None):
        self._states = np.zeros((num_tasks, HELD_STATES_PER_TASK, state_size))
        self._steps = np.zeros((num_tasks, HELD_STATES_PER_TASK), dtype=int)
        self._counts = np.zeros(num_tasks, dtype=int)
        self._rng = np.random.default_rng(None if seed is None else [seed, 2])

    def count(self, task: int) -> int:
        return int(self._counts[task])

    def add(self, task: int, state: np.ndarray, step: int) -> None:
        slot = self._counts[task] if self._counts[task] < HELD_STATES_PER_TASK else self._rng.integers(HELD_STATES_PER_TASK)
        self._states[task, slot], self._steps[task, slot] = state, step
        self._counts[task] = min(self._counts[task] + 1, HELD_STATES_PER_TASK)

    def draw(self, tasks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One stored (state, step) per entry of ``tasks``, uniformly among that task's."""
        slots = np.array([self._rng.integers(self._counts[t]) for t in tasks], dtype=int)
        return self._states[tasks, slots], self._steps[tasks, slots]


class GraspCurriculum:
    """A reverse curriculum over the ``grasp_init`` start levels (Florensa et al. 2017, on a fixed ladder of
    starts): per task and level, the running competence of the episodes that started there (the fraction of
    the reference's lifted frames the object spent off the table; S over the solved threshold where the
    reference never lifts). The frontier is the lowest mastered level (none yet: the full grasp); most
    draws fall on it and the ``CURRICULUM_WINDOW`` - 1 levels below it, so the starts move toward the
    pre-grasp as the policy learns to lift from farther away. Its competence travels with each checkpoint
    (``restore``), so a resume continues the frontier instead of walking it back down from the full grasp, which
    cost the prior 0.26M to more than 2M samples per resume (docs/environment.md)."""

    def __init__(self, num_tasks: int, levels: int):
        self.competence = np.zeros((num_tasks, levels))

    def restore(self, competence) -> None:
        """Continue from a saved ``competence`` (tasks x levels, as a checkpoint stores it)."""
        values = np.asarray(competence, dtype=float)
        if values.shape != self.competence.shape:
            raise ValueError(f"a saved grasp curriculum of shape {values.shape} (tasks x levels) does not fit this "
                             f"run's {self.competence.shape}")
        self.competence[:] = values

    def frontier(self, task: int) -> int:
        mastered = np.flatnonzero(self.competence[task] >= CURRICULUM_MASTERED)
        return int(mastered[0]) if mastered.size else self.competence.shape[1] - 1

    def record(self, task: int, level: int, competence: float) -> None:
        self.competence[task, level] += CURRICULUM_RATE * (competence - self.competence[task, level])

    def draw(self, task: int, rng: np.random.Generator) -> int:
        if rng.random() < CURRICULUM_SPREAD:
            return int(rng.integers(self.competence.shape[1]))
        frontier = self.frontier(task)
        return int(rng.integers(max(frontier - CURRICULUM_WINDOW + 1, 0), frontier + 1))


class TrackingBatch:
    def __init__(self, env_tasks: Sequence[Task], config: EnvConfig | None = None, seed: int | None = None):
        self.config = config or EnvConfig()
        self.env_tasks = list(env_tasks)
        self.num_envs = len(self.env_tasks)
        self.robot = get_robot(self.config.robot)
        self.action_size = self.robot.action_size
        models = [physics.load_model(task.object, self.config.physics, self.robot.name) for task in self.env_tasks]
        self._object_bodies: tuple[tuple[mujoco.MjModel, int], ...] = ()  # what set_object_weight changes
        lightened, timestep = self.config.object_weight != 1.0, CONTROL_DT / self.config.substeps
        if lightened and min(m.ngravcomp for m in models) == 0:
            raise ValueError("object_weight < 1 lightens the object by gravity compensation, which MuJoCo "
                             "applies only in a scene compiled with some (arm_dynamics='compensated', the "
                             "default); use that or object_weight=1")
        if lightened or any(m.opt.timestep != timestep for m in models):
            copies = {id(m): copy.deepcopy(m) for m in models}  # own copies: the loaded models are shared and read-only
            models = [copies[id(m)] for m in models]
            for model in copies.values():
                model.opt.timestep = timestep
        if lightened:  # each copy once, with its object's body
            self._object_bodies = tuple({id(m): (m, m.body(t.object).id) for m, t in zip(models, self.env_tasks)}.values())
        self.backend = RolloutBackend(models, self.config.num_threads)
        self.layout = ObservationLayout(tuple(self.config.target_lookahead), self.config.time_encoding_dims,
                                        self.robot.muscles if self.config.observe_activations else 0,
                                        self.robot.robot_dofs)
        self._setup_model_constants(models)
        self._setup_references()
        if self.config.object_weight != 1.0:
            self.set_object_weight(self.config.object_weight)
        if self.config.muscle_action == "hold":
            hold = {t.name: task_hold_activations(t.name, self.config.physics, self.config.pregrasp) for t in self.unique_tasks}
            self._hold_excitation = np.array([hold[t.name] for t in self.env_tasks])
        self.reseed(seed)
        self.step_count = np.zeros(self.num_envs, dtype=int)
        self._stats = {k: np.zeros(self.num_envs) for k in (
            "success_steps", "position_error", "orientation_error", "return", "simulated_steps",
            "max_lift", "off_table_steps", "lifted_success_steps")}
        self._term_sums: dict[str, np.ndarray] = {}
        self._held = HeldStates(len(self.unique_tasks), self.backend.state.shape[1], seed)
        # Where each env's episode started (``reset``; ``start`` in its episode metrics): the pre-grasp at t = 0
        # (evaluation's only start), a reference state (reference_init), a level of the way to a grasp
        # (grasp_init), a held state (held_init)
        self.start_kinds = ("pregrasp", "reference", *(f"grasp-{level:.2f}" for level in grasp_start_levels(
            self.config.grasp_levels)), "held")
        self._start_kind = np.zeros(self.num_envs, dtype=int)  # index into start_kinds, per env
        self.curriculum = GraspCurriculum(len(self.unique_tasks), self.config.grasp_levels)
        self.reset(np.arange(self.num_envs))
        self.observe()

    # ------------------------------------------------------------------ setup
    def _setup_model_constants(self, models: list[mujoco.MjModel]) -> None:
        model, robot = models[0], self.robot
        dofs = robot.robot_dofs
        names = [model.actuator(i).name for i in range(model.nu)]
        if model.nu != robot.num_actuators or not all(n.startswith("A_AR") for n in names[:NUM_ARM]):
            raise ValueError(f"unexpected actuator layout {names[:8]}... for robot {robot.name!r}")
        muscle = model.actuator_dyntype == mujoco.mjtDyn.mjDYN_MUSCLE
        if muscle.sum() != robot.muscles or not muscle[model.nu - robot.muscles:].all():
            raise ValueError(f"robot {robot.name!r}: the last {robot.muscles} actuators must be its muscles")
        arm_joints = model.actuator_trnid[:NUM_ARM, 0]
        self._arm_half_range = (model.jnt_range[arm_joints, 1] - model.jnt_range[arm_joints, 0]) / 2
        self._arm_ctrl_range = model.actuator_ctrlrange[:NUM_ARM].copy()
        # What a shoulder target can reach: the servo's control range within the joint's range (the MyoHand's control
        # ranges are the wider, e.g. ARTx [-0.75, 0.5] m on a [-0.25, 0.25] m slide).
        self._arm_reach = np.stack([np.maximum(self._arm_ctrl_range[:, 0], model.jnt_range[arm_joints, 0]),
                                    np.minimum(self._arm_ctrl_range[:, 1], model.jnt_range[arm_joints, 1])], axis=1)
        # Seconds a shoulder servo trails a ramp by: its force kp (u - q) - kv dq balances the joint damping's d dq.
        arm_dofs = model.jnt_dofadr[arm_joints]
        self._arm_servo_lag = (model.dof_damping[arm_dofs] - model.actuator_biasprm[:NUM_ARM, 2]) / model.actuator_gainprm[:NUM_ARM, 0]
        self._ctrl_range = model.actuator_ctrlrange.copy()
        if not robot.muscles:  # every actuator a joint servo: the qpos index of its joint
            self._actuated_qpos = model.jnt_qposadr[model.actuator_trnid[:, 0]]
        self._hand_range = model.jnt_range[:dofs].copy()
        self._wrist = BodyKinematics(model, robot.wrist_body)
        # The object body hangs from the world by 3 slides + 3 hinges in every scene; only its
        # name and inertial offset differ between objects.
        self._object = BodyKinematics(model, self.env_tasks[0].object)
        self._object_rest = model.body_pos[model.body(self.env_tasks[0].object).id].copy()
        self._object_com_offset = np.array([m.body_ipos[m.body(t.object).id] for m, t in zip(models, self.env_tasks)])
        self._object_qpos = slice(dofs, dofs + 6)
        # sensordata columns of the grip sensors, thumb first (physics.add_contact_sensors: same in every scene)
        self._grip_columns = np.array([model.sensor(physics.GRIP_SENSOR_PREFIX + d).adr[0] for d in robot.grip_digits], dtype=int)
        self._table_column = int(model.sensor(physics.TABLE_SENSOR).adr[0])
        for m, t in zip(models, self.env_tasks):
            body = m.body(t.object).id
            if m.body_jntnum[body] != 6 or m.body_jntadr[body] != dofs or not np.allclose(m.body_pos[body], self._object_rest):
                raise ValueError(f"object '{t.object}' is not mounted like the other objects")

    def _setup_references(self) -> None:
        unique = list(dict.fromkeys(task.name for task in self.env_tasks))
        by_name = {task.name: task for task in self.env_tasks}
        self.unique_tasks = [by_name[name] for name in unique]
        self.task_index = np.array([unique.index(task.name) for task in self.env_tasks])
        horizons = np.array([task.horizon for task in self.unique_tasks])
        steps = np.arange(horizons.max() + max(self.config.target_lookahead) + 1)
        pos, quat, init_qpos, lift, hand = [], [], [], [], []
        for task in self.unique_tasks:
            ref = task.reference
            p, q = ref.object_pose_at(steps * CONTROL_DT)  # holds the last frame past the end
            start = self.robot.pregrasp(task.name, self.config)
            offset = self._reference_offset(start, p)
            pos.append(p + offset)
            quat.append(q)
            hand.append(ref.hand_qpos_at(steps * CONTROL_DT))
            init_qpos.append(start)
            rest_height = p[1, 2] + offset[2] if offset.any() else ref.init_object_pos[2]  # moved: it rests at the start
            lift.append(rest_height + self.config.reward.lift_height)
        self._target_pos, self._target_quat = np.array(pos), np.array(quat)
        # (tasks, steps, 29) demonstrated MyoHand joints (reference `robot`; only MyoHand features use them), as
        # given (myosuite's pose term) and clipped into the joint ranges: on the scored frames the references
        # exceed them by a median 0.3-1.3 rad (norm over the hand), which no hand here can reach, so the
        # reference states and the coarse hand-pose term use the reachable posture.
        self._demonstrated_hand = np.array(hand)
        self._reachable_hand = (np.clip(self._demonstrated_hand, *self._hand_range.T) if self.robot.muscles
                                else self._demonstrated_hand)
        if self.config.reference_init > 0:  # (tasks, steps, 29 + 6) its starts: reachable hand, object on its reference
            self._reference_states = np.concatenate(
                [self._reachable_hand, self._target_pos, rotations.to_intrinsic_xyz(self._target_quat)], axis=2)
            if self.config.reference_posture == "repaired":
                self._reference_states = np.array([
                    repaired_reference_states(task.name, self.config.physics, states)
                    for task, states in zip(self.unique_tasks, self._reference_states)])
        self.horizon = horizons[self.task_index]
        self._init_qpos = np.array(init_qpos)[self.task_index]
        self._lift_threshold = np.array(lift)[self.task_index]
        # Lift metrics measure from where the object starts (a repaired start may sit it on the table
        # surface above a reference height that was inside the table).
        self._start_height = self._init_qpos[:, self._object_qpos.start + 2].copy()
        # Scored steps 1..horizon on which the reference object is lifted (for lifted_success).
        lifted = self._target_pos[:, 1:, 2] >= np.array(lift)[:, None]
        lifted &= np.arange(1, self._target_pos.shape[1])[None] <= horizons[:, None]
        self._lifted_frames = lifted.sum(axis=1)[self.task_index]
        self._lookahead = np.array(self.config.target_lookahead)
        if self.config.grasp_init > 0:  # (tasks, levels, nq)
            self._grasp_starts = np.array([
                grasp_starts(t.name, self.config.physics, self.config.pregrasp, self.config.grasp_target, self.robot.name,
                             self.config.grasp_levels, self.config.grasp_synthesis)
                for t in self.unique_tasks])
        if self.config.reward.grasp_pose_scale:  # (tasks, hand joints) the grasp_pose term's target
            self._grasp_hand = np.array([
                synthesised_grasp(t.name, self.config.physics, self.config.pregrasp, self.robot.name,
                                  version=self.config.grasp_synthesis)[0][self.robot.arm_dofs:self.robot.robot_dofs]
                for t in self.unique_tasks])
        if self.config.arm_action != "pregrasp":  # (tasks, steps, 6) shoulder targets at action 0
            arm = np.array([self._arm_path(task, start[:NUM_ARM], p, q)
                            for task, start, p, q in zip(self.unique_tasks, init_qpos, self._target_pos, self._target_quat)])
            if self.config.arm_feedforward == "velocity":
                arm = arm + self._arm_servo_lag * np.gradient(arm, CONTROL_DT, axis=1)
            limits = self._arm_reach if self.config.arm_path == "in-range" else self._arm_ctrl_range
            self._arm_base = np.clip(arm, limits[:, 0], limits[:, 1])
        if self.config.hand_action == "grasp":  # (tasks, steps, actuators) the servos' targets at action 0
            self._hand_base = np.array([self._hand_path(task, start, self._target_pos.shape[1])
                                        for task, start in zip(self.unique_tasks, init_qpos)])
        if self.config.action_plan:  # (tasks, steps, actions) what action 0 plays at each step
            plans = load_plans(self.config.action_plan)
            self._plan_actions = np.array([self._plan_for(plans, task, steps.size) for task in self.unique_tasks])

    def _plan_for(self, plans: dict[str, Plan], task: Task, steps: int) -> np.ndarray:
        """(steps, actions) ``action_plan``'s actions for ``task``, its last one held past its end."""
        if task.name not in plans:
            raise ValueError(f"action_plan {self.config.action_plan!r} has no plan for {task.name} (it plans "
                             f"{', '.join(sorted(plans))}); make one with myodex plan {task.name}")
        actions = np.asarray(plans[task.name].actions, dtype=float)
        if actions.ndim != 2 or actions.shape[1] != self.action_size or not np.isfinite(actions).all():
            raise ValueError(f"action_plan's plan for {task.name} has actions of shape {actions.shape}; the "
                             f"{self.robot.name} takes {self.action_size} finite actions per step")
        return actions[np.minimum(np.arange(steps), len(actions) - 1)]

    def _reference_offset(self, start_qpos: np.ndarray, target_pos: np.ndarray) -> np.ndarray:
        """(3,) what ``reference_anchor="start"`` adds to a reference's positions: the object's start minus the
        reference's first scored frame (step 1: frame 0 of the shipped files is a stray pose, often near the
        table's centre), where the two are more than ``RESTING_TOLERANCE`` apart; else zero."""
        if self.config.reference_anchor == "myosuite":
            return np.zeros(3)
        offset = start_qpos[self._object_qpos.start:self._object_qpos.start + 3] - target_pos[1]
        return offset if np.linalg.norm(offset) > RESTING_TOLERANCE else np.zeros(3)

    def _arm_path(self, task: Task, pregrasp_arm: np.ndarray, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """The shoulder's action-0 targets over the reference steps (``EnvConfig.arm_action``): the pre-grasp arm
        carried with the object ("object"), or first moved to the synthesised grasp's arm over the resting frames
        and carried from there ("grasp"); within the arm's reach with ``arm_path="in-range"``."""
        model = self.backend.models[0]
        root = model.joint(ARM_ROOT_JOINT).id
        bounds = self._arm_reach if self.config.arm_path == "in-range" else None
        if self.config.arm_action == "object":
            return object_following_arm(model, root, pregrasp_arm, pos + self._object_rest, quat, bounds)
        grasp_arm = synthesised_grasp(task.name, self.config.physics, self.config.pregrasp, self.robot.name,
                                      version=self.config.grasp_synthesis)[0][:NUM_ARM]
        rest = last_resting_frame(task)
        reach = _toward(pregrasp_arm, grasp_arm, rest, rest)
        carry = object_following_arm(model, root, grasp_arm, pos[rest:] + self._object_rest, quat[rest:], bounds)
        return np.concatenate([reach, carry])

    def _hand_path(self, task: Task, pregrasp: np.ndarray, steps: int) -> np.ndarray:
        """(steps, actuators) ``hand_action="grasp"``'s joint targets: the pre-grasp closed onto the synthesised grasp
        and ``hand_squeeze`` of that step past it over the resting frames, then held; within the control ranges."""
        grasp = synthesised_grasp(task.name, self.config.physics, self.config.pregrasp, self.robot.name,
                                  version=self.config.grasp_synthesis)[0]
        start = pregrasp[self._actuated_qpos]
        closed = start + (1.0 + self.config.hand_squeeze) * (grasp[self._actuated_qpos] - start)
        closed[:NUM_ARM] = start[:NUM_ARM]  # the arm's targets are arm_action's
        return np.clip(_toward(start, closed, last_resting_frame(task), steps), *self._ctrl_range.T)

    # ------------------------------------------------------------------ state
    def reset(self, env_ids: np.ndarray) -> None:
        """Put environments back at their task's pre-grasp (time 0) and clear their episode statistics.

        With ``reference_init`` > 0, that fraction of resets starts instead at a random reference step
        t (reference-state initialisation): object on its reference pose at t, hand at the demonstrated
        posture of t (clipped to the joint ranges), at rest. With ``grasp_init`` > 0, that fraction starts
        at t = 0 with arm and hand part of the way to the demonstrated grasp (``muscle_hold.grasp_starts``);
        with ``held_init`` > 0, that fraction at a state with the object held up that an episode of this
        batch reached before (``HeldStates``), at its step."""
        env_ids = np.asarray(env_ids, dtype=int)
        qpos = self._init_qpos[env_ids].copy()
        start = np.zeros(len(env_ids), dtype=int)
        if self.config.reference_init > 0:
            for k, i in enumerate(env_ids):
                if self._rngs[i].random() < self.config.reference_init:
                    start[k] = self._rngs[i].integers(1, self.horizon[i])
            chosen = np.flatnonzero(start)
            tasks, steps = self.task_index[env_ids[chosen]], start[chosen]
            qpos[chosen, :self._object_qpos.stop] = self._reference_states[tasks, steps]
        near_grasp = np.zeros(len(env_ids), dtype=bool)
        grasp_level = np.zeros(len(env_ids), dtype=int)  # index into grasp_start_levels where near_grasp
        if self.config.grasp_init > 0:  # drawn among the resets RSI left at t = 0, so the overall fraction holds
            given_pregrasp = self.config.grasp_init / (1.0 - self.config.reference_init)
            for k, i in enumerate(env_ids):
                if start[k] == 0 and self._rngs[i].random() < given_pregrasp:
                    near_grasp[k] = True
                    grasp_level[k] = (self.curriculum.draw(self.task_index[i], self._rngs[i])
                                      if self.config.grasp_schedule == "frontier"
                                      else self._rngs[i].integers(self.config.grasp_levels))
                    qpos[k] = self._grasp_starts[self.task_index[i], grasp_level[k]]
        held = np.zeros(len(env_ids), dtype=bool)
        if self.config.held_init > 0:  # drawn among the resets left at the pre-grasp, as grasp_init is
            given_pregrasp = self.config.held_init / (1.0 - self.config.reference_init - self.config.grasp_init)
            for k, i in enumerate(env_ids):
                if start[k] == 0 and not near_grasp[k] and self._rngs[i].random() < given_pregrasp:
                    held[k] = self._held.count(self.task_index[i]) > 0
        kind = np.where(start > 0, self.start_kinds.index("reference"), self.start_kinds.index("pregrasp"))
        kind[near_grasp] = self.start_kinds.index("reference") + 1 + grasp_level[near_grasp]  # the grasp levels follow
        kind[held] = self.start_kinds.index("held")
        self._start_kind[env_ids] = kind
        if self.config.init_qpos_noise > 0:
            dofs = self.robot.robot_dofs
            noise = np.array([self._rngs[i].uniform(-1, 1, dofs) for i in env_ids]).reshape(len(env_ids), dofs)
            qpos[:, :dofs] = np.clip(qpos[:, :dofs] + self.config.init_qpos_noise * noise, *self._hand_range.T)
        self.backend.set_state(env_ids, qpos)
        if held.any():
            states, start[held] = self._held.draw(self.task_index[env_ids[held]])
            self.backend.restore(env_ids[held], states)
        if self.config.reset == "approach":
            at_start = (start == 0) & ~near_grasp
            order = np.argsort(env_ids[at_start])
            self._approach(env_ids[at_start][order], qpos[at_start][order])
        self.step_count[env_ids] = start
        for values in list(self._stats.values()) + list(self._term_sums.values()):
            values[env_ids] = 0.0

    def _approach(self, env_ids: np.ndarray, pregrasp: np.ndarray) -> None:
        """The paper's (PGDM's) planned free-space approach from a rest posture to the pre-grasp.

        Rest: hand joints at 0 (open, clipped to range), shoulder at the pre-grasp raised by
        ``approach_lift``. A minimum-jerk joint path to the pre-grasp is imposed on the hand every
        20 ms while the object is simulated (gravity, table, any contact), shoulder actuators tracking
        the plan and muscles relaxed. The hand then sits exactly at the pre-grasp at rest, the clock
        restarts at 0 and the policy takes over with the object where the approach left it.
        """
        hand = slice(0, self.robot.robot_dofs)
        rest = np.clip(np.zeros_like(pregrasp[:, hand]), *self._hand_range.T)
        rest[:, :NUM_ARM] = pregrasp[:, :NUM_ARM]
        rest[:, 2] = np.clip(rest[:, 2] + self.config.approach_lift, *self._hand_range[2])
        steps = self.config.approach_steps
        phase = np.arange(steps + 1) / steps
        blend = minimum_jerk(phase)
        path = rest[None] + blend[:, None, None] * (pregrasp[None, :, hand] - rest[None])
        ctrl = np.zeros((len(env_ids), self.backend.nu))
        fell_back = np.zeros(len(env_ids), dtype=bool)
        for k in range(1, steps + 1):
            self.backend.qpos[env_ids, hand] = path[k - 1]
            self.backend.qvel[env_ids, hand] = (path[k] - path[k - 1]) / CONTROL_DT
            ctrl[:, :NUM_ARM] = np.clip(path[k, :, :NUM_ARM], self._arm_ctrl_range[:, 0], self._arm_ctrl_range[:, 1])
            fell_back |= self.backend.step(ctrl, self.config.substeps, env_ids)
        self.backend.qpos[env_ids, hand] = pregrasp[:, hand]
        self.backend.qvel[env_ids, hand] = 0.0
        self.backend.act[env_ids] = 0.0
        self.backend.time[env_ids] = 0.0
        if fell_back.any():  # a failed approach starts from the plain pre-grasp instead
            self.backend.set_state(env_ids[fell_back], pregrasp[fell_back])

    def set_object_weight(self, fraction: float) -> None:
        """Let gravity act on ``fraction`` of each object's weight (the lift curriculum; 1: the task, a no-op
        on a batch that shares its models, whose objects have their full weight)."""
        if fraction != 1.0 and self.config.object_weight == 1.0:
            raise ValueError("this batch shares its models (object_weight=1): make it with object_weight < 1 "
                             "to lighten its objects")
        for model, body in self._object_bodies:
            model.body_gravcomp[body] = 1.0 - fraction

    def reseed(self, seed: int | None) -> None:
        self._rngs = [np.random.default_rng(None if seed is None else seed + i) for i in range(self.num_envs)]
        self._noise_rngs = [np.random.default_rng(None if seed is None else [seed + i, 1]) for i in range(self.num_envs)]

    def controls(self, actions: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] to MuJoCo controls: shoulder position targets and muscle excitations
        (MyoHand) or joint position targets (Adroit); with ``action_plan``, the plan's action at each env's step
        plus ``actions``."""
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.num_envs, self.action_size):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.action_size}), got {actions.shape}")
        if not np.isfinite(actions).all():
            bad = np.unique(np.argwhere(~np.isfinite(actions))[:, 0])
            raise ValueError(f"non-finite action for environment(s) {bad.tolist()}")
        if self.config.action_plan:
            actions = actions + self._plan_actions[self.task_index, np.minimum(self.step_count, self._plan_actions.shape[1] - 1)]
        actions = np.clip(actions, -1.0, 1.0)
        return self._muscle_controls(actions) if self.robot.muscles else self._position_controls(actions)

    def _position_controls(self, actions: np.ndarray) -> np.ndarray:
        """Joint position targets, linear in the action on each side of its centre (TCDM maps onto
        ctrlrange; ``position_action="pregrasp"`` centres it on the pre-grasp so that 0 holds it)."""
        low, high = self._ctrl_range[:, 0], self._ctrl_range[:, 1]
        if self.config.position_action == "tcdm":
            return (low + high) / 2 + actions * (high - low) / 2
        if self.config.hand_action == "grasp":
            centre = self._hand_base[self.task_index, np.minimum(self.step_count + 1, self._hand_base.shape[1] - 1)]
        else:
            centre = np.clip(self._init_qpos[:, self._actuated_qpos], low, high)
        if self.config.arm_action != "pregrasp":
            centre[:, :NUM_ARM] = self._arm_action_base()
        return np.where(actions >= 0, centre + actions * (high - centre), centre + actions * (centre - low))

    def _arm_action_base(self) -> np.ndarray:
        """The arm targets at action 0 for the coming step: the pre-grasp arm, or ``arm_action``'s path."""
        if self.config.arm_action == "pregrasp":
            return self._init_qpos[:, :NUM_ARM]
        return self._arm_base[self.task_index, np.minimum(self.step_count + 1, self._arm_base.shape[1] - 1)]

    def _muscle_controls(self, actions: np.ndarray) -> np.ndarray:
        ctrl = np.empty_like(actions)
        arm_target = self._arm_action_base() + actions[:, :NUM_ARM] * self.config.arm_action_scale * self._arm_half_range
        ctrl[:, :NUM_ARM] = np.clip(arm_target, self._arm_ctrl_range[:, 0], self._arm_ctrl_range[:, 1])
        muscle = actions[:, NUM_ARM:]
        if self.config.muscle_action == "sigmoid":  # myosuite's map: 1 / (1 + exp(-5 (a - 0.5)))
            ctrl[:, NUM_ARM:] = 1.0 / (1.0 + np.exp(-5.0 * (muscle - 0.5)))
        elif self.config.muscle_action == "hold":  # piecewise affine: -1 -> 0, 0 -> the pre-grasp hold, 1 -> 1
            hold = self._hold_excitation
            ctrl[:, NUM_ARM:] = np.where(muscle >= 0, hold + muscle * (1.0 - hold), hold * (1.0 + muscle))
        else:
            ctrl[:, NUM_ARM:] = (muscle + 1.0) / 2.0
        return ctrl

    def expected_controls(self, mean: np.ndarray, std: np.ndarray, squash=None) -> np.ndarray:
        """E[controls(squash(a))] for a ~ N(mean, diag(std^2)), per env, by Gauss-Hermite quadrature;
        ``squash`` maps into the action box (default: clip at +-1, PPO's; tanh for SAC-like policies).

        The action map is elementwise, so the expectation factorises over action dimensions. Under a
        nonlinear map (the sigmoid, the piecewise-affine hold, the clip at +-1) this is not the control
        of the mean action: zero-mean noise around small excitations raises the mean excitation.
        """
        nodes, weights = np.polynomial.hermite.hermgauss(EXPECTATION_NODES)
        weights = weights / np.sqrt(np.pi)
        expected = np.zeros((self.num_envs, self.backend.nu))
        for node, weight in zip(nodes, weights):
            actions = mean + np.sqrt(2.0) * std * node
            expected += weight * self.controls(np.clip(actions, -1.0, 1.0) if squash is None else squash(actions))
        return expected

    def step_controls(self, ctrl: np.ndarray) -> StepResult:
        """Step with MuJoCo controls directly (already mapped), e.g. ``expected_controls``."""
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.num_envs, self.backend.nu) or not np.isfinite(ctrl).all():
            raise ValueError(f"controls must be finite with shape ({self.num_envs}, {self.backend.nu})")
        return self._advance(self.backend.step(ctrl, self.config.substeps))

    # ------------------------------------------------------------------ geometry
    def target_pose(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired object position (reference frame) and orientation of every env at its step ``steps``.

        Steps past the end of a reference hold its last frame.
        """
        steps = np.minimum(steps, self._target_pos.shape[1] - 1)
        return self._target_pos[self.task_index, steps], self._target_quat[self.task_index, steps]

    def geometry(self) -> Geometry:
        """Object pose (reference frame), hand-to-object vector and the looked-ahead targets."""
        qpos = self.backend.qpos
        pos, rot = self._object.pose(qpos)
        object_com = pos + np.einsum("nij,nj->ni", rot, self._object_com_offset)
        hand_to_object = object_com - self._wrist.com(qpos)
        steps = self.step_count[:, None] + self._lookahead[None, :]
        target_pos = self._target_pos[self.task_index[:, None], steps]
        target_quat = self._target_quat[self.task_index[:, None], steps]
        return Geometry(pos - self._object_rest, rotations.from_matrix(rot), hand_to_object, target_pos, target_quat)

    def observe(self, env_ids: np.ndarray | None = None) -> np.ndarray:
        """The observation of every env. With ``env_ids`` (after a partial reset) only those rows are
        recomputed: the others keep theirs, and with it their observation-noise draws."""
        if env_ids is None:
            self._last_observation = self._observation(self.geometry(), np.arange(self.num_envs))
        else:
            env_ids = np.asarray(env_ids, dtype=int)
            self._last_observation[env_ids] = self._observation(self.geometry(), env_ids)[env_ids]
        return self._last_observation

    def _observation(self, geometry: Geometry, noisy_envs: np.ndarray) -> np.ndarray:
        """The policy's view. Observation noise shifts the sensed object position, so every feature
        derived from it (object position, hand-to-object, target errors) moves consistently; reward
        and metrics always use the true state. Each env in ``noisy_envs`` draws its noise from its own
        stream, so its noise does not depend on its neighbours'."""
        object_pos, hand_to_object = geometry.object_pos, geometry.hand_to_object
        if self.config.object_position_noise > 0:
            noise = np.zeros_like(object_pos)
            for i in noisy_envs:
                noise[i] = self._noise_rngs[i].normal(0.0, self.config.object_position_noise, 3)
            object_pos, hand_to_object = object_pos + noise, hand_to_object + noise
        return build_observation(
            self.layout, self.backend.qpos, self.backend.qvel, object_pos, geometry.object_quat, hand_to_object,
            geometry.target_pos, geometry.target_quat, self.step_count, self._muscle_activation(),
        )

    def object_in_hand(self) -> np.ndarray:
        """(N, 4) the object's orientation in the frame of the robot's wrist body (``Robot.wrist_body``, beyond
        the wrist joints): it stays put while the grasp holds the object still in the hand, whatever the arm
        and the wrist do, so its change separates a slip from a hand that turns away."""
        _, hand = self._wrist.pose(self.backend.qpos)
        _, held = self._object.pose(self.backend.qpos)
        return rotations.from_matrix(np.swapaxes(hand, 1, 2) @ held)

    def on_table(self) -> np.ndarray:
        """(N,) bool: the object touches the table (at the last 2 ms step; False after a reset and in
        kinematic playback, which simulate nothing)."""
        return self.backend.sensordata[:, self._table_column] > 0

    def digits_touching(self) -> np.ndarray:
        """(N, 5) bool: which digits (``grasp_synthesis.DIGITS``) touch the object (at the last MuJoCo step, as
        ``on_table``)."""
        return self.backend.sensordata[:, self._grip_columns] > 0

    def grip(self) -> np.ndarray:
        """(N,) in [0, 1]: 0 unless the thumb touches the object, then half for each finger that also
        touches it, up to two (thumb-finger opposition: a pinch, a tripod or a power grip all have it)."""
        touching = self.digits_touching()
        return touching[:, 0] * np.minimum(touching[:, 1:].sum(axis=1), GRIP_FINGERS) / GRIP_FINGERS

    def _muscle_activation(self) -> np.ndarray:
        """(N, muscles) activation state; (N, 0) for a robot without muscles."""
        return self.backend.act[:, self.backend.na - self.robot.muscles:]

    # ------------------------------------------------------------------ stepping
    def step(self, actions: np.ndarray) -> StepResult:
        failed = self.backend.step(self.controls(actions), self.config.substeps)
        return self._advance(failed)

    def step_kinematic(self) -> StepResult:
        """Move the object exactly along its reference, hand held at the pre-grasp, and score it.

        Exercises the same observation, reward, termination and metric code as ``step``, except the
        hand-object distance rule: nothing moves the hand here, so the object leaving it is expected.
        (The shipped demonstrated hand trajectories do not start at the pre-grasp and cannot be used.)
        """
        pos, quat = self.target_pose(self.step_count + 1)
        state = self.backend.state
        state[:, 0] += self.config.substeps * self.backend.timestep
        self.backend.qpos[:, self._object_qpos] = np.concatenate([pos, rotations.to_intrinsic_xyz(quat)], axis=1)
        self.backend.qvel[:] = 0.0
        self.backend.sensordata[:] = 0.0  # nothing was simulated, so nothing touches
        return self._advance(np.zeros(self.num_envs, dtype=bool), hand_rule=False)

    def _advance(self, failed: np.ndarray, hand_rule: bool = True) -> StepResult:
        self.step_count += 1
        geometry = self.geometry()
        object_pos, object_quat, hand_to_object = geometry.object_pos, geometry.object_quat, geometry.hand_to_object
        tgt_pos, tgt_quat = self.target_pose(self.step_count)
        position_error = np.linalg.norm(object_pos - tgt_pos, axis=1)
        orientation_error = rotations.angle_between(object_quat, tgt_quat)
        hand_pose_error = hand_distance = grasp_distance = None  # each computed only where its term is weighted
        shaping = self.config.reward
        grip = self.grip() if shaping.grip_scale else None
        on_table = self.on_table()
        if shaping.hand_pose_scale or shaping.coarse_hand_pose_scale:
            step = np.minimum(self.step_count, self._demonstrated_hand.shape[1] - 1)
            qpos = self.backend.qpos[:, :self.robot.robot_dofs]
            if shaping.hand_pose_scale:
                hand_pose_error = np.sum(np.square(qpos - self._demonstrated_hand[self.task_index, step]), axis=1)
            if shaping.coarse_hand_pose_scale:
                hand = slice(self.robot.arm_dofs, None)
                hand_distance = np.linalg.norm(qpos[:, hand] - self._reachable_hand[self.task_index, step, hand], axis=1)
        if shaping.grasp_pose_scale:
            hand = self.backend.qpos[:, self.robot.arm_dofs:self.robot.robot_dofs]
            grasp_distance = np.linalg.norm(hand - self._grasp_hand[self.task_index], axis=1)
        terms = reward_terms(
            self.config.reward, position_error, orientation_error, object_pos[:, 2], tgt_pos[:, 2],
            self._lift_threshold, self._muscle_activation(),
            hand_object_distance=np.linalg.norm(hand_to_object, axis=1), hand_pose_error=hand_pose_error,
            hand_distance=hand_distance, grasp_distance=grasp_distance, grip=grip, object_on_table=on_table,
        )
        reward = sum(terms.values())
        reward[failed] = 0.0
        for name in terms:
            terms[name][failed] = 0.0
        lost = position_error > self.config.termination_distance
        if hand_rule:
            lost |= np.linalg.norm(hand_to_object, axis=1) > self.config.hand_fail_distance
        terminated = lost | failed
        truncated = (self.step_count >= self.horizon) & ~terminated

        valid = ~failed
        if self.config.held_init > 0:
            held = valid & ~terminated & ~on_table & (self.step_count < self.horizon) & (
                object_pos[:, 2] >= self._lift_threshold) & (tgt_pos[:, 2] >= self._lift_threshold)
            for i in np.flatnonzero(held):
                self._held.add(self.task_index[i], self.backend.state[i], self.step_count[i])
        stats = self._stats
        stats["success_steps"] += valid & (position_error < self.config.success_distance)
        stats["position_error"] += np.where(valid, position_error, 0.0)
        stats["orientation_error"] += np.where(valid, orientation_error, 0.0)
        stats["simulated_steps"] += valid
        stats["return"] += reward
        object_height = object_pos[:, 2] - self._start_height
        height = np.where(valid, object_height, 0.0)
        stats["max_lift"] = np.maximum(stats["max_lift"], height)
        stats["off_table_steps"] += (height >= OFF_TABLE_HEIGHT) & ~on_table
        stats["lifted_success_steps"] += valid & (position_error < self.config.success_distance) & (
            tgt_pos[:, 2] >= self._lift_threshold)
        for name, value in terms.items():
            self._term_sums.setdefault(name, np.zeros(self.num_envs))
            self._term_sums[name] += value
        if self.config.grasp_schedule == "frontier":
            self._record_curriculum(np.flatnonzero(terminated | truncated))

        observation = self._observation(geometry, np.arange(self.num_envs))
        # A failed simulation's state is garbage: its episode ends on the last finite observation.
        observation[failed] = self._last_observation[failed]
        self._last_observation = observation
        return StepResult(observation, reward, terminated, truncated, failed, terms, position_error, orientation_error,
                          object_height, tgt_pos[:, 2] - self._start_height, on_table)

    def _record_curriculum(self, ended: np.ndarray) -> None:
        """Each ended episode that started at a grasp level adds its competence (``GraspCurriculum``)."""
        first_level = self.start_kinds.index("reference") + 1
        for i in ended:
            level = self._start_kind[i] - first_level
            if 0 <= level < self.config.grasp_levels:
                if self._lifted_frames[i]:
                    competence = self._stats["off_table_steps"][i] / self._lifted_frames[i]
                else:
                    competence = self._stats["success_steps"][i] / self.horizon[i] / self.config.solved_success
                self.curriculum.record(self.task_index[i], level, min(float(competence), 1.0))

    def lifted_frames(self) -> dict[str, int]:
        """Per task, the scored reference frames on which the object is lifted (``lifted_success``'s count)."""
        return {task.name: int(frames) for task, frames in zip(self.env_tasks, self._lifted_frames)}

    def grasp_frontier(self) -> dict[str, float]:
        """Per task, the fraction of the way to the grasp of the curriculum's frontier level."""
        levels = grasp_start_levels(self.config.grasp_levels)
        return {t.name: levels[self.curriculum.frontier(k)] for k, t in enumerate(self.unique_tasks)}

    def episode_metrics(self, env_id: int) -> dict[str, float | bool | str | int]:
        """The paper's metrics for the episode environment ``env_id`` just finished.

        S counts the steps within ``success_distance`` over the task's full horizon, so steps lost to
        an early termination count as failures; E and O average over the steps actually simulated.
        Lift metrics tell manipulating from sliding: ``max_lift`` (m above the start height),
        ``steps_off_table`` (steps at least ``OFF_TABLE_HEIGHT`` up and not touching the table: an object
        tipped onto its edge rises too, but stays on the table) and ``lifted_success`` (S over the reference frames at
        least ``lift_height`` up; NaN when the reference never lifts). ``start``: which of ``start_kinds`` the
        episode began at (training mixes them; evaluation is always the pre-grasp).
        """
        stats = self._stats
        simulated = max(stats["simulated_steps"][env_id], 1.0)
        success = float(stats["success_steps"][env_id] / self.horizon[env_id])
        metrics: dict[str, float | bool | str | int] = {
            "task": self.env_tasks[env_id].name,
            "success": success,
            "object_error": float(stats["position_error"][env_id] / simulated),
            "orientation_error": float(stats["orientation_error"][env_id] / simulated),
            "solved": bool(success >= self.config.solved_success),
            "max_lift": float(stats["max_lift"][env_id]),
            "steps_off_table": int(stats["off_table_steps"][env_id]),
            "lifted_success": float(stats["lifted_success_steps"][env_id] / self._lifted_frames[env_id])
            if self._lifted_frames[env_id] else float("nan"),
            "return": float(stats["return"][env_id]),
            "episode_length": int(self.step_count[env_id]),
            "start": self.start_kinds[self._start_kind[env_id]],
        }
        for name, values in self._term_sums.items():
            metrics[f"reward/{name}"] = float(values[env_id])
        return metrics


def _toward(start: np.ndarray, end: np.ndarray, arrive: int, steps: int) -> np.ndarray:
    """(steps, dims) a minimum-jerk path from ``start`` at step 0 to ``end`` at step ``arrive``, held there (the
    action-0 paths that reach a grasp over the resting frames)."""
    blend = minimum_jerk(np.minimum(np.arange(steps) / arrive, 1.0))
    return start + blend[:, None] * (end - start)
