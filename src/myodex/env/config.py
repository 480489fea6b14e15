"""Typed configuration of the MyoDM environment; every default is documented in docs/environment.md."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from myodex.env.grasp_synthesis import LIFT_TESTED_VERSIONS, SYNTHESIS_VERSIONS
from myodex.physics import PhysicsConfig
from myodex.robots import DEFAULT_ROBOT, ROBOTS


@dataclass(frozen=True)
class RewardConfig:
    """Paper eq. (1): l1*exp(-alpha*|dp| - beta*angle(dq)) + l2*1{lifted} - l3*effort, plus optional
    shaping terms (scale 0 by default; ``myodex.env.reward`` defines each term)."""

    tracking_scale: float = 1.0  # lambda1
    position_sharpness: float = 50.0  # alpha, 1/m (myosuite obj_err_scale)
    orientation_sharpness: float = 5.0 / np.pi  # beta, 1/rad (myosuite: 50 * 0.1 * angle / pi)
    lift_scale: float = 1.0  # lambda2 (myosuite lift_bonus_mag)
    lift_height: float = 0.02  # m above the initial object height, for object and target alike
    # The lift bonus also requires the object off the table (a contact sensor): tipped onto its edge, an
    # object's origin rises above lift_height while it still stands on the table (stamp-stamp1's policy
    # earns its lift bonus so). False: the paper's and myosuite's height test alone.
    lift_off_table: bool = False
    effort_scale: float = 0.1  # lambda3; effort = RMS muscle activation in [0, 1]
    lifted_tracking_scale: float = 0.0  # extra tracking reward on steps whose reference is lifted
    proximity_scale: float = 0.0  # myosuite TrackEnv's "base" term: exp(-k |object COM - wrist|)
    proximity_sharpness: float = 40.0  # k, 1/m (myosuite base_err_scale)
    hand_pose_scale: float = 0.0  # myosuite's "pose" term: exp(-k |q - q_ref(t)|^2) to the demonstrated hand
    hand_pose_sharpness: float = 5.0  # k, 1/rad^2 (myosuite qpos_err_scale)
    # A broad position term beside the paper's: exp(-k |dp|) with k = 10/m is still 0.37 at 10 cm, where
    # exp(-50 |dp|) is 0.007, so following a long, fast reference motion pays before it is within 1 cm.
    coarse_tracking_scale: float = 0.0
    coarse_position_sharpness: float = 10.0  # 1/m
    # A broad hand-pose term: exp(-k |q_hand - q_demonstrated(t)|), the Euclidean distance over the hand's
    # joints (not the arm's) to the demonstration clipped into the joint ranges. From the pre-grasp that is
    # a median 0.5-3.2 rad away (benchmarks/demonstrated_grasp.py), where the squared term above pays 2e-4
    # to 1e-36; with k = 1/rad this one pays 0.04-0.60 (it did not close the hand on stamp-stamp1:
    # docs/learning.md, "Sixth session").
    coarse_hand_pose_scale: float = 0.0
    coarse_hand_pose_sharpness: float = 1.0  # 1/rad
    # A grip term: the thumb and up to two fingers touching the object (TrackingBatch.grip, from MuJoCo
    # contact sensors). It pays for holding the object between opposed digits, which the pose terms
    # cannot express (the demonstrated postures penetrate the object and are out of the joint ranges).
    grip_scale: float = 0.0
    # A pose term toward the grasp the near-grasp starts lead to: exp(-k |q_hand - q_grasp|) over the hand's
    # joints, q_grasp the task's synthesised grasp (grasp_synthesis.synthesised_grasp, EnvConfig.grasp_synthesis).
    # The demonstrated postures the hand-pose terms above aim at do not hold every object (stamp-stamp1's holds
    # the thumb 24 mm off the stamp); the synthesised one does, and a policy that lifts from half of the way to it
    # is paid for closing toward it from the pre-grasp. Works on any robot (no demonstrated joints needed).
    grasp_pose_scale: float = 0.0
    grasp_pose_sharpness: float = 1.0  # 1/rad

    def scales(self) -> dict[str, float]:
        """Each reward term's weight, by term name (applied in one place: ``reward.reward_terms``)."""
        return {"tracking": self.tracking_scale, "lift": self.lift_scale, "effort": self.effort_scale,
                "lifted_tracking": self.lifted_tracking_scale, "proximity": self.proximity_scale,
                "hand_pose": self.hand_pose_scale, "coarse_tracking": self.coarse_tracking_scale,
                "coarse_hand_pose": self.coarse_hand_pose_scale, "grip": self.grip_scale,
                "grasp_pose": self.grasp_pose_scale}


@dataclass(frozen=True)
class EnvConfig:
    robot: str = DEFAULT_ROBOT  # a key of myodex.robots.ROBOTS: "myohand" or "adroit"
    reward: RewardConfig = field(default_factory=RewardConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)  # PhysicsConfig.myosuite(): as shipped
    object_fail_distance: float = 0.25  # m, object to target (myosuite, TCDM)
    # Training only (every evaluation keeps object_fail_distance, the paper's rule): training episodes end
    # when the object is this far from its target instead; None: object_fail_distance. A reference that
    # leaves fast ends every unlifted episode early (cup-drink1: 22 cm up by step 20, so the episode ends
    # at step ~22), before a late lift could earn anything; the hand rule still ends an abandoned object.
    training_fail_distance: float | None = None
    hand_fail_distance: float = 0.25  # m, wrist (lunate COM) to object COM (myosuite, TCDM)
    success_distance: float = 0.01  # m, the paper's epsilon for the success metric S
    solved_success: float = 0.8  # S at which a task counts as solved
    target_lookahead: tuple[int, ...] = (0, 1, 5, 10)  # reference steps ahead in the observation
    time_encoding_dims: int = 8  # sinusoidal positional encoding of the step index
    muscle_action: Literal["sigmoid", "affine", "hold"] = "sigmoid"  # [-1, 1] -> [0, 1]; hold: 0 holds the pre-grasp
    arm_action_scale: float = 1.0  # shoulder target = base + a * arm_action_scale * half the joint range
    # The base of the shoulder target: "pregrasp" (the paper's: the pre-grasp arm posture, constant), or
    # "object": the arm posture that carries the pre-grasp hand rigidly along the reference object motion
    # to the next step (clipped to the servos' range), so action 0 moves the arm where a held object must go.
    # "grasp": from the pre-grasp arm to the synthesised grasp's arm (grasp_synthesis, minimum jerk) over the frames
    # where the reference object rests, then carrying that grasp along the reference motion as "object" does: the
    # stamp policy lifts from near-grasp starts only where their arm sits (benchmarks/start_arm_swap.py). Any robot:
    # on the Adroit the path is the centre of its arm servos' piecewise-linear action map (position_action="pregrasp").
    arm_action: Literal["pregrasp", "object", "grasp"] = "pregrasp"
    # "velocity": action 0 leads that path by its servos' lag, target = path + tau * d(path)/dt with tau =
    # (kv + joint damping) / kp per shoulder servo (a position servo following a ramp trails it by tau in steady
    # state). At action 0 the MyoHand's critically damped servos (tau 0.12-0.13 s, 6 policy steps) trail the mug's
    # path by up to 0.77 rad without it, 0.09 rad with it (benchmarks/arm_servo_lag.py).
    arm_feedforward: Literal["none", "velocity"] = "none"
    # "rigid": the "object"/"grasp" carry as solved for the hand's pose, clipped to the servos' control ranges only
    # (the MyoHand's exceed its joint ranges), so where the reference takes the grasped object out of the arm's reach
    # the arm stops at a limit; "in-range": those poses are solved within the arm's reach (each servo's control range
    # within its joint's range), the object's position first (kinematics.carry_within_range).
    arm_path: Literal["rigid", "in-range"] = "rigid"
    # Position-controlled robots (Adroit): the hand's action-0 targets. "pregrasp": held at the pre-grasp (the
    # fingers close only where the policy drives them); "grasp": from the pre-grasp to the synthesised grasp
    # (grasp_synthesis) pushed hand_squeeze of the way past it, minimum jerk over the frames where the reference
    # object rests, then held, so that with arm_action="grasp" action 0 is a scripted grasp and carry (the one
    # benchmarks/adroit_scripted_grasp.py plays, with its --squeeze) and the policy's action a correction of it. Like
    # arm_action, it is a path in time from the pre-grasp: a grasp_init start (the hand part-closed at t = 0) is
    # opened again by the first steps' targets. The MyoHand's muscles have no such centre: excitations that hold a
    # posture do not pull the hand into it (docs/learning.md).
    hand_action: Literal["pregrasp", "grasp"] = "pregrasp"
    hand_squeeze: float = 1.0  # hand_action="grasp": targets this fraction of the pre-grasp-to-grasp step past it
    # A plan file (myodex plan) or a directory of them, one per task: action 0 plays the plan's action at each
    # step (its last past its end) and the policy's action is a residual on it, clipped to [-1, 1], so a policy at
    # mean 0 scores what the plan scores from t = 0 (a behaviour-cloned plan does not: its small errors compound
    # through the contacts). Plans are open loop: they must be made under this configuration (training checks it).
    # Relative paths are read from the working directory. "": none.
    action_plan: str = ""
    observe_activations: bool = False  # append the 39 muscle activations to the observation (myosuite does)
    reset: Literal["pregrasp", "approach"] = "pregrasp"  # approach: planned free-space reach first
    # repaired: inside joint ranges, out of object and table; repaired-hand: the first repair (wrist and
    # fingers only, out of the object only); shipped: as the reference file gives it
    pregrasp: Literal["repaired", "repaired-hand", "shipped"] = "repaired"
    # start: a reference whose resting pose (its first scored frame) lies more than the resting tolerance
    # (5 mm) from where the object starts is moved, as a whole, onto that start (the four wineglass
    # references rest 37 mm inside the table; knife-lift, fryingpan-cook2, cylindersmall-lift and hand-pass1
    # rest 28-50 mm away from their object_init); myosuite: the references as shipped
    reference_anchor: Literal["start", "myosuite"] = "start"
    approach_steps: int = 25  # 20 ms steps of the planned approach (reset="approach")
    approach_lift: float = 0.05  # m the rest posture's shoulder is raised above the pre-grasp
    init_qpos_noise: float = 0.0  # uniform noise (rad or m) on the hand joints at reset, seeded
    reference_init: float = 0.0  # fraction of resets at a random reference step (RSI); evaluation uses 0
    # The hand of those starts: "clipped" (the demonstrated posture clipped into the joint ranges, 1-2 cm inside the
    # object on lifted frames) or "repaired" (then moved out of the object and the table, muscle_hold.repaired_reference_states)
    reference_posture: Literal["clipped", "repaired"] = "clipped"
    # Fraction of resets (training only) at t = 0 with arm and hand part of the way from the pre-grasp to the
    # demonstrated posture of the last resting frame, out of the object (env/muscle_hold.grasp_starts): the
    # solved tasks start at their grasp, stamp and cup 2.3-2.9 rad from it (benchmarks/demonstrated_grasp.py).
    grasp_init: float = 0.0
    # The grasp those starts lead to: "demonstrated" (clipped and repaired; on stamp-stamp1 it touches nothing)
    # or "synthesised" (env/grasp_synthesis: thumb and two fingers on the object, opposite, inside the ranges)
    grasp_target: Literal["demonstrated", "synthesised"] = "demonstrated"
    # The version of the grasp search (grasp_synthesis.SYNTHESIS_VERSIONS): "v1" (the default, so that runs from before
    # the option resume with the same starts), "v2" (opposition from surface normals, hand self-contacts, tendon limits)
    # "v3" (v2 with the arm held at the pre-grasp: starts on the way there leave the arm where action 0 holds it), "v4"
    # (v2 with an undefined surface normal, a digit within 0.01 mm of the object, counted as no opposition) or "v5"
    # (v4 searched again from other seeds while its grasp has no net thumb-finger opposition); "v6" (position servos:
    # v2's grasp moved until a simulated close-and-lift from the pre-grasp holds the object, env/lift_test.py)
    grasp_synthesis: Literal["v1", "v2", "v3", "v4", "v5", "v6"] = "v1"
    grasp_levels: int = 4  # grasp_init starts 1/n, 2/n, ..., all of the way to the grasp
    # How grasp_init picks a level: "uniform"; or "frontier", a reverse curriculum (Florensa et al. 2017):
    # most of those starts at the levels just below the lowest one the policy already lifts from, so the
    # starts walk back toward the pre-grasp as it learns (``tracking.GraspCurriculum``). Uniformly over 10
    # levels the stamp policy carried from 0.5 of the way on and never from 0.4 (docs/learning.md).
    grasp_schedule: Literal["uniform", "frontier"] = "uniform"
    # Fraction of resets (training only) at a state this batch's own episodes reached with the object held
    # up along a lifted reference (object and target at least lift_height above the start, the object off
    # the table: a tipped one is not held), drawn per task
    # from the last such states (TrackingBatch, HELD_STATES_PER_TASK); a pre-grasp start until there are
    # any. Unlike reference-state init these grips are physical (the demonstrated ones penetrate and drop
    # the object in 5-10 steps), so a policy that lifts but loses the object practises carrying it.
    held_init: float = 0.0
    # Lift curriculum (training only; every evaluation uses the real weight): gravity acts on this fraction
    # of the object's weight (MuJoCo gravcomp on the object body), rising linearly to 1 over
    # object_weight_samples training samples (0: stays at object_weight). A light object follows a weak grip.
    object_weight: float = 1.0
    object_weight_samples: int = 0
    object_position_noise: float = 0.0  # m, std of Gaussian noise on the *observed* object position
    num_threads: int | None = None  # physics threads; default: the cores this process may use
    # MuJoCo steps per 20 ms policy step; the MuJoCo timestep is 20 ms / substeps (10: the scene's own 2 ms).
    # 5 (4 ms) runs the simulation ~1.9x faster with the trained policies' scores unchanged within a few
    # hundredths (benchmarks/timestep.py; docs/environment.md, "Timestep").
    substeps: int = 10
    # Position-controlled robots (Adroit): "pregrasp": piecewise linear, -1 -> ctrlrange low, 0 -> the
    # pre-grasp joint target, 1 -> ctrlrange high; "tcdm": TCDM's map, mid-range + a * half the ctrlrange.
    position_action: Literal["pregrasp", "tcdm"] = "pregrasp"

    def __post_init__(self):
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps is the number of MuJoCo steps per 20 ms policy step (an integer >= 1), "
                             f"got {self.substeps!r}")
        if self.robot not in ROBOTS:
            raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {self.robot!r}")
        if self.position_action not in ("pregrasp", "tcdm"):
            raise ValueError(f"position_action must be 'pregrasp' or 'tcdm', got {self.position_action!r}")
        if not ROBOTS[self.robot].muscles:
            self._check_position_controlled()
        if self.muscle_action not in ("sigmoid", "affine", "hold"):
            raise ValueError(f"muscle_action must be 'sigmoid', 'affine' or 'hold', got {self.muscle_action!r}")
        if self.pregrasp not in ("shipped", "repaired", "repaired-hand"):
            raise ValueError(f"pregrasp must be 'repaired', 'repaired-hand' or 'shipped', got {self.pregrasp!r}")
        if self.reference_anchor not in ("start", "myosuite"):
            raise ValueError(f"reference_anchor must be 'start' or 'myosuite', got {self.reference_anchor!r}")
        if self.reset not in ("pregrasp", "approach"):
            raise ValueError(f"reset must be 'pregrasp' or 'approach', got {self.reset!r}")
        if self.arm_action not in ("pregrasp", "object", "grasp"):
            raise ValueError(f"arm_action must be 'pregrasp', 'object' or 'grasp', got {self.arm_action!r}")
        if self.arm_feedforward not in ("none", "velocity"):
            raise ValueError(f"arm_feedforward must be 'none' or 'velocity', got {self.arm_feedforward!r}")
        if self.arm_path not in ("rigid", "in-range"):
            raise ValueError(f"arm_path must be 'rigid' or 'in-range', got {self.arm_path!r}")
        if self.arm_path != "rigid" and self.arm_action == "pregrasp":
            raise ValueError("arm_path shapes the arm_action carry, and arm_action='pregrasp' holds the arm still: "
                             "set arm_action to 'object' or 'grasp', or arm_path to 'rigid'")
        if self.arm_feedforward != "none" and self.arm_action == "pregrasp":
            raise ValueError("arm_feedforward leads the arm_action path, and arm_action='pregrasp' holds the arm "
                             "still: set arm_action to 'object' or 'grasp', or arm_feedforward to 'none'")
        if self.hand_action not in ("pregrasp", "grasp"):
            raise ValueError(f"hand_action must be 'pregrasp' or 'grasp', got {self.hand_action!r}")
        if self.hand_action == "grasp" and ROBOTS[self.robot].muscles:
            raise ValueError("hand_action='grasp' moves position servos' targets; the MyoHand's hand is driven by "
                             "muscles: use robot='adroit', or hand_action='pregrasp'")
        if not self.hand_squeeze >= 0:
            raise ValueError(f"hand_squeeze is a fraction of the pre-grasp-to-grasp step (>= 0), got {self.hand_squeeze!r}")
        if self.hand_squeeze != 1.0 and self.hand_action == "pregrasp":
            raise ValueError("hand_squeeze shapes the hand_action='grasp' closing, and hand_action='pregrasp' holds the "
                             "hand still: set hand_action='grasp', or leave hand_squeeze at 1")
        if self.arm_action != "pregrasp" and self.reference_init > 0:
            raise ValueError(f"reference_init starts at the demonstrated arm posture, which arm_action={self.arm_action!r} "
                             "does not follow (the arm would jump at the first step); use one of them")
        if not 0 < self.arm_action_scale <= 1:
            raise ValueError("arm_action_scale is a fraction of the shoulder joints' half range, in (0, 1]")
        if self.approach_steps < 1:
            raise ValueError("approach_steps must be >= 1")
        if not self.target_lookahead or min(self.target_lookahead) < 0:
            raise ValueError("target_lookahead must be a non-empty tuple of non-negative step offsets")
        if not 0.0 <= self.reference_init <= 1.0:
            raise ValueError("reference_init is a fraction of resets and must be in [0, 1]")
        if self.reference_posture not in ("clipped", "repaired"):
            raise ValueError(f"reference_posture must be 'clipped' or 'repaired', got {self.reference_posture!r}")
        if self.grasp_levels < 1:
            raise ValueError(f"grasp_levels is the number of start levels toward the grasp (>= 1), got {self.grasp_levels}")
        if self.grasp_synthesis not in SYNTHESIS_VERSIONS:
            raise ValueError(f"grasp_synthesis must be one of {', '.join(map(repr, SYNTHESIS_VERSIONS))}, "
                             f"got {self.grasp_synthesis!r}")
        if self.grasp_synthesis in LIFT_TESTED_VERSIONS and ROBOTS[self.robot].muscles:
            raise ValueError(f"grasp_synthesis={self.grasp_synthesis!r} lift-tests offsets of position servos' targets; "
                             "the MyoHand's hand is driven by muscles: use robot='adroit', or v1-v5")
        if self.grasp_schedule not in ("uniform", "frontier"):
            raise ValueError(f"grasp_schedule must be 'uniform' or 'frontier', got {self.grasp_schedule!r}")
        if self.grasp_target not in ("demonstrated", "synthesised"):
            raise ValueError(f"grasp_target must be 'demonstrated' or 'synthesised', got {self.grasp_target!r}")
        if self.grasp_init < 0 or self.held_init < 0 or self.reference_init + self.grasp_init + self.held_init > 1:
            raise ValueError("grasp_init and held_init are fractions of resets: >= 0, and reference_init + "
                             "grasp_init + held_init at most 1")
        if not 0.0 <= self.object_weight <= 1.0 or self.object_weight_samples < 0:
            raise ValueError("object_weight is a fraction of the object's weight in [0, 1] and "
                             "object_weight_samples a number of training samples >= 0")
        if self.training_fail_distance is not None and self.training_fail_distance <= 0:
            raise ValueError("training_fail_distance is a distance in metres (> 0), or None for object_fail_distance")
        if self.object_position_noise < 0:
            raise ValueError("object_position_noise is a standard deviation in metres and must be >= 0")
        if self.time_encoding_dims % 2:
            raise ValueError("time_encoding_dims must be even (sin/cos pairs)")

    @property
    def termination_distance(self) -> float:
        """The object-to-target distance (m) that ends an episode: ``training_fail_distance`` where set, else
        ``object_fail_distance`` (``for_evaluation`` unsets the first, so evaluation uses the paper's)."""
        return self.object_fail_distance if self.training_fail_distance is None else self.training_fail_distance

    def object_weight_at(self, samples: int) -> float:
        """The lift curriculum's object weight fraction after ``samples`` training samples (of each task on a
        multi-task run: ``TrainConfig.schedule_position``)."""
        if self.object_weight_samples == 0:
            return self.object_weight
        return min(1.0, self.object_weight + (1.0 - self.object_weight) * samples / self.object_weight_samples)

    def for_evaluation(self, object_position_noise: float = 0.0) -> "EnvConfig":
        """The paper's protocol on this configuration: every episode from t = 0 exactly at the pre-grasp
        (no reference-state init, no start-posture noise), the object at its full weight, the paper's
        termination distance, observation noise ``object_position_noise`` (m). Whatever a policy trained
        with, evaluation, rendering, distillation data and synergies all act here."""
        return replace(self, object_position_noise=object_position_noise, reference_init=0.0, grasp_init=0.0,
                       held_init=0.0, init_qpos_noise=0.0, training_fail_distance=None,
                       object_weight=1.0, object_weight_samples=0)

    def _check_position_controlled(self) -> None:
        """Options that exist only for the MyoHand's muscles, shoulder or demonstrated joints say so."""
        robot = ROBOTS[self.robot]
        myohand_only = {
            "muscle_action": self.muscle_action != "sigmoid", "observe_activations": self.observe_activations,
            "arm_action_scale": self.arm_action_scale != 1.0,
            "reset='approach'": self.reset == "approach",
            "reference_init (demonstrated MyoHand joints)": self.reference_init > 0,
            "grasp_init toward the demonstrated grasp (MyoHand joints; grasp_target='synthesised' works on any robot)":
                self.grasp_init > 0 and self.grasp_target == "demonstrated",
            "hand_pose_scale (demonstrated MyoHand joints)": self.reward.hand_pose_scale != 0,
            "coarse_hand_pose_scale (demonstrated MyoHand joints)": self.reward.coarse_hand_pose_scale != 0,
        }
        for what, used in myohand_only.items():
            if used:
                robot.require_myohand(what)
        if self.hand_action != "pregrasp" and self.position_action == "tcdm":
            raise ValueError(f"hand_action={self.hand_action!r} moves the hand's action-0 targets, which "
                             "position_action='tcdm' (absolute targets, 0 = the range's centre) does not have; "
                             "use position_action='pregrasp'")
        if self.arm_action != "pregrasp" and self.position_action == "tcdm":
            raise ValueError(f"arm_action={self.arm_action!r} moves the arm's action-0 targets, which "
                             "position_action='tcdm' (absolute targets, 0 = the range's centre) does not have; "
                             "use position_action='pregrasp'")
