"""The robot seam: what differs between the musculoskeletal MyoHand and the robotic Adroit hand.

Tasks, observation, reward, metrics, training and analysis are shared; a ``Robot`` says how its scene
is composed, how many joints lead qpos (the object's six follow), how actions become controls
(muscle excitations or joint position targets), which body is the wrist, where its pre-grasps come
from and what its effort term is. ``EnvConfig.robot`` names one (``myodex.make_env(task, robot="adroit")``,
CLI ``--robot adroit`` or ``--env robot=adroit``). docs/adroit.md has the Adroit choices and numbers.
"""

from __future__ import annotations

import abc

import functools
import json
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from myodex import assets

ARM_ROOT_JOINT = "ARTx"  # both robots: the first arm translation; its body carries the whole arm chain


@dataclass(frozen=True)
class Robot(abc.ABC):
    """A hand on a 6-DoF arm, both ahead of the object in qpos and in the actuators. Each robot
    says how its scene is composed and where its pre-grasps come from."""

    name: str
    summary: str
    robot_dofs: int  # arm + hand joints, first in qpos (the object's 3 slides + 3 hinges follow)
    num_actuators: int  # = the action size; the first ``arm_dofs`` drive the arm
    muscles: int  # muscle actuators, last among the actuators (0: position-controlled)
    wrist_body: str  # the hand-object distance (termination, observation) is measured from its COM
    pregrasp_source: str  # where the pre-grasps come from (docs)
    # The grip sensors' bodies: the thumb's, then each finger's first phalanx; each sensor counts the
    # contacts between that digit (the body and all below it) and the object (``physics.add_contact_sensors``).
    grip_digits: tuple[str, ...] = ()
    table_body: str = ""  # the table's body: a contact sensor tells an object resting or tipped on it from a lifted one
    # Actuators a positive action closes the hand with: the CEM planner's closing bias and the scripted squeezes.
    closing_actuators: tuple[str, ...] = ()
    arm_dofs: int = 6

    @property
    def action_size(self) -> int:
        return self.num_actuators

    @abc.abstractmethod
    def compose(self, object_name: str) -> mujoco.MjSpec:
        """The robot + table + ``object_name`` scene, before any ``PhysicsConfig`` variant."""

    def compensate_gravity(self, spec: mujoco.MjSpec) -> None:
        """``arm_dynamics="compensated"``: MuJoCo body gravity compensation on the robot (and fixes)."""
        for body in robot_bodies(spec):
            body.gravcomp = 1.0

    @abc.abstractmethod
    def pregrasp(self, task_name: str, config) -> np.ndarray:
        """The task's start qpos (robot and object) under ``config`` (an ``EnvConfig``)."""

    def stiffen_arm(self, spec: mujoco.MjSpec) -> None:
        """``adroit_arm="stiff"``: only the Adroit has it (the MyoHand's shoulder is fixed under ``arm_dynamics``)."""
        raise self._adroit_only("adroit_arm", "arm")

    def stiffen_fingers(self, spec: mujoco.MjSpec) -> None:
        """``adroit_fingers="stiff"``: only the Adroit has it (the MyoHand's fingers are driven by muscles)."""
        raise self._adroit_only("adroit_fingers", "finger")

    def _adroit_only(self, setting: str, servos: str) -> ValueError:
        return ValueError(f"{setting}='stiff' changes the Adroit's {servos} servos; robot {self.name!r} has none of "
                          f"them (leave {setting}='tcdm', or use robot='adroit')")

    def closing_actuator_ids(self, model: mujoco.MjModel) -> np.ndarray:
        """Indices of ``closing_actuators`` in ``model`` (a scene of this robot)."""
        return np.array([model.actuator(name).id for name in self.closing_actuators], dtype=int)

    def require_myohand(self, what: str) -> None:
        """Muscle-only features (synergies, muscle warm start, demonstrated MyoHand joints) say so."""
        if self.muscles == 0:
            raise ValueError(f"{what} needs the MyoHand (robot='myohand'); robot {self.name!r} has no muscles")


def robot_bodies(spec: mujoco.MjSpec) -> list:
    """The body that carries the arm joints and every body below it (arm, hand, fingers)."""
    root = spec.joint(ARM_ROOT_JOINT).parent
    bodies, stack = [], [root]
    while stack:
        body = stack.pop()
        bodies.append(body)
        stack.extend(body.bodies)
    return bodies


# ---------------------------------------------------------------------------------------- MyoHand
# Muscles that close the hand: long and thumb flexors, opponens, interossei and lumbricals.
HAND_CLOSING_MUSCLES = ("FDS5", "FDS4", "FDS3", "FDS2", "FDP5", "FDP4", "FDP3", "FDP2", "FPL", "OP",
                        "RI2", "LU_RB2", "UI_UB2", "RI3", "LU_RB3", "UI_UB3", "RI4", "LU_RB4", "UI_UB4",
                        "RI5", "LU_RB5", "UI_UB5")

@dataclass(frozen=True)
class MyoHand(Robot):
    def compose(self, object_name: str) -> mujoco.MjSpec:
        return mujoco.MjSpec.from_string(assets.compose_model_xml(object_name))

    def compensate_gravity(self, spec: mujoco.MjSpec) -> None:
        """Also drop the 77 kg torso mesh off the shoulder and stiffen and damp its six servos
        (``myodex.physics``, docs/environment.md "Physics")."""
        from myodex import physics

        super().compensate_gravity(spec)
        physics.fix_myohand_shoulder(spec)

    def pregrasp(self, task_name: str, config) -> np.ndarray:
        from myodex.env.muscle_hold import start_pregrasp

        return start_pregrasp(task_name, config.physics, config.pregrasp)


# ----------------------------------------------------------------------------------------- Adroit
# TCDM's Adroit (tcdm/envs/assets/robots/adroit): the gymnasium-robotics arm and hand with wider arm
# ranges and plain position servos. gymnasium's own arm actuators (gain 500, bias -200) do not reach
# their target, so they are replaced. kp in N/m (slides) and N m/rad (hinges).
ADROIT_ARM_RANGES = {"ARTx": (-0.25, 0.25), "ARTy": (-0.2, 0.1), "ARTz": (-0.3, 0.5),
                     "ARRx": (-1.75, 1.75), "ARRy": (-1.75, 1.75), "ARRz": (-2.5, 2.5)}
ADROIT_ARM_KP = {"ARTx": 175.0, "ARTy": 175.0, "ARTz": 175.0, "ARRx": 150.0, "ARRy": 150.0, "ARRz": 150.0}
# adroit_arm="stiff": TCDM's slides (175 N/m on the 4.9 kg arm with joint damping 20: damping ratio 0.34) trail a
# moving target by damping / kp = 0.11 s, which on the MyoDM references (slide targets up to 0.8-3.4 m/s) is
# 4-20 cm; 16x the stiffness with damping ratio 0.5 cuts a 10 cm/s ramp's lag from 15.6 to 3.1 mm, 4x on the
# hinges cuts ARRx's on 0.1 rad/s from 12.8 to 2.3 mrad, and action 0 holds the arm tighter (docs/adroit.md
# "Arm servos"; benchmarks/adroit_arm_servo.py, adroit_scripted_grasp.py).
ADROIT_STIFF_ARM_KP = {"ARTx": 2800.0, "ARTy": 2800.0, "ARTz": 2800.0, "ARRx": 600.0, "ARRy": 600.0, "ARRz": 600.0}
ADROIT_STIFF_SLIDE_DAMPING = 117.0  # N s/m: 2 * 0.5 * sqrt(2800 N/m * 4.91 kg)
ADROIT_WRIST_KP = 5.0  # WRJ1, WRJ0 (gymnasium: 10)
ADROIT_FINGER_KP = 1.0  # every finger and thumb joint (as gymnasium)
# adroit_fingers="stiff": at kp 1 N m/rad a finger 0.1 rad past contact presses with 0.1 N m; at kp 10 the scripted
# fingertip grasp (squeeze 0.3) takes the duck 10.9 cm up for 28 steps instead of 0.5 cm for none, though by throwing
# it, not holding it, and a learner on it still holds the duck still. The torque is capped at 1 N m, below what TCDM's
# kp-1 servos reach with a target at the far end of a 1.6 rad range: stiffer near the target, no stronger
# (docs/adroit.md "Stiffer finger servos under a learner").
ADROIT_STIFF_FINGER_KP = 10.0
ADROIT_STIFF_FINGER_TORQUE = 1.0  # N m
ADROIT_THJ4_RANGE = (-1.0, 1.0)  # TCDM's ctrlrange for the thumb base (gymnasium leaves the default -1 1)
ADROIT_REMOVED_BODIES = ("Object", "vive_tracker")  # the relocate task's ball and its mocap tracker
ADROIT_REMOVED_SITES = ("target",)
# The four fingers' flexion servos (J2 at the knuckle, J1 and its tendon-coupled J0 distal; ranges 0 to 1.6 rad,
# positive flexes): +a moves each target a of the way from the pre-grasp to full flexion. The thumb's joints
# oppose and flex along mixed signs and are left out.
ADROIT_CLOSING_SERVOS = tuple(f"A_{finger}J{j}" for finger in ("FF", "MF", "RF", "LF") for j in (2, 1, 0))
ADROIT_PREGRASPS = "adroit_pregrasps.json"  # package data (myodex/data), written by scripts/adroit_pregrasps.py


def _drives_a_digit(joint: str) -> bool:
    """Whether an Adroit servo on ``joint`` moves a finger or the thumb (not the arm, not the wrist WRJ0/WRJ1)."""
    return joint not in ADROIT_ARM_RANGES and not joint.startswith("WR")


@dataclass(frozen=True)
class Adroit(Robot):
    def compose(self, object_name: str) -> mujoco.MjSpec:
        """gymnasium-robotics' Adroit relocate scene with its ball, target and mocap removed, TCDM's arm
        ranges and position servos, its sensors removed (nothing reads them; ``physics`` adds the grip
        sensors to every scene), and the MyoDM object attached
        exactly where the MyoHand scene has it (both tables' tops are at z = 0)."""
        spec = mujoco.MjSpec.from_string(assets.adroit_model_xml())
        for name in ADROIT_REMOVED_BODIES:
            spec.delete(spec.body(name))
        for name in ADROIT_REMOVED_SITES:
            spec.delete(spec.site(name))
        for sensor in list(spec.sensors):
            spec.delete(sensor)
        for joint, (low, high) in ADROIT_ARM_RANGES.items():
            spec.joint(joint).range = [low, high]
        for actuator in spec.actuators:
            joint = actuator.target
            kp = ADROIT_FINGER_KP if _drives_a_digit(joint) else ADROIT_ARM_KP.get(joint, ADROIT_WRIST_KP)
            if joint in ADROIT_ARM_RANGES:
                actuator.ctrlrange = list(ADROIT_ARM_RANGES[joint])
            elif joint == "THJ4":
                actuator.ctrlrange = list(ADROIT_THJ4_RANGE)
            actuator.set_to_position(kp=kp)
        objects = mujoco.MjSpec.from_string(assets.object_model_xml(object_name))
        spec.worldbody.add_frame().attach_body(objects.body(object_name), "", "")
        return spec

    def stiffen_arm(self, spec: mujoco.MjSpec) -> None:
        for actuator in spec.actuators:
            if actuator.target in ADROIT_STIFF_ARM_KP:
                actuator.set_to_position(kp=ADROIT_STIFF_ARM_KP[actuator.target])
        for joint in ("ARTx", "ARTy", "ARTz"):
            spec.joint(joint).damping = ADROIT_STIFF_SLIDE_DAMPING

    def stiffen_fingers(self, spec: mujoco.MjSpec) -> None:
        for actuator in spec.actuators:
            if _drives_a_digit(actuator.target):
                actuator.set_to_position(kp=ADROIT_STIFF_FINGER_KP)
                actuator.forcelimited = 1  # mjLIMITED_TRUE
                actuator.forcerange = [-ADROIT_STIFF_FINGER_TORQUE, ADROIT_STIFF_FINGER_TORQUE]

    def pregrasp(self, task_name: str, config) -> np.ndarray:
        if config.pregrasp != "repaired":
            raise ValueError(f"pregrasp={config.pregrasp!r}: no Adroit pre-grasp ships; the Adroit uses the "
                             f"retargeted ones ({ADROIT_PREGRASPS}, the default pregrasp='repaired')")
        stored = adroit_pregrasps()
        if task_name not in stored:
            raise ValueError(f"task {task_name!r} has no Adroit pre-grasp; `myodex tasks --robot adroit` lists "
                             f"the {len(stored)} that do (scripts/adroit_pregrasps.py makes them)")
        return np.array(stored[task_name]["qpos"], dtype=float)


@functools.cache
def adroit_pregrasps() -> dict[str, dict]:
    """Task name -> {"qpos": 36 values, "residual_mm": ..., ...} from the package data (empty if absent)."""
    path = resources.files("myodex") / "data" / ADROIT_PREGRASPS
    if not path.is_file():
        return {}
    return json.loads(path.read_text())["tasks"]


ROBOTS: dict[str, Robot] = {r.name: r for r in (
    MyoHand("myohand", "MyoHand: 6 shoulder + 23 hand joints, 6 shoulder servos + 39 muscles (myosuite)",
            robot_dofs=29, num_actuators=45, muscles=39, wrist_body="lunate",
            pregrasp_source="the reference file's robot_init, repaired (or shipped)",
            grip_digits=("proximal_thumb", "proxph2", "proxph3", "proxph4", "proxph5"), table_body="simpleGraniteTable",
            closing_actuators=HAND_CLOSING_MUSCLES),
    Adroit("adroit", "Adroit: 6-DoF arm + 24-DoF hand, 30 position servos (gymnasium-robotics, TCDM's control)",
           robot_dofs=30, num_actuators=30, muscles=0, wrist_body="palm",
           pregrasp_source=f"retargeted from the MyoHand's repaired pre-grasp (myodex/data/{ADROIT_PREGRASPS})",
           grip_digits=("thproximal", "ffproximal", "mfproximal", "rfproximal", "lfproximal"), table_body="table",
           closing_actuators=ADROIT_CLOSING_SERVOS),
)}
DEFAULT_ROBOT = "myohand"


def get_robot(name: str) -> Robot:
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; choose one of {sorted(ROBOTS)}")
    return ROBOTS[name]
