"""Physics variants of the MyoHand scene, applied to the composed model before it is compiled.

myosuite ships four defects that matter for grasping and lifting (docs/environment.md, "Physics",
has the measurements behind every default here):

- ``arm_dynamics``: the arm chain hangs below ``full_body``, whose only geom is the visual body mesh;
  MuJoCo infers 77 kg from its volume and the six shoulder position actuators (kp 150-175) cannot
  carry it, so the hand sags and cannot be raised. ``"compensated"`` gives that geom 0.01 kg (the arm
  keeps its 4.7 kg of real segments) and turns on MuJoCo's body gravity compensation on the arm and
  hand, as TCDM does for the Adroit arm. ``"myosuite"`` is the model as shipped.
- ``object_collision``: each object collides through its visual mesh as well as its convex
  decomposition; MuJoCo collides a mesh through its convex hull, so the visual geom fills concavities
  (a mug's handle) with a surface that is not there. ``"contact"`` keeps only the decomposition
  colliding (the visual geom still renders); an object without a decomposition keeps its visual
  geom colliding (``collision_geoms`` reports which geoms collide).
- ``contact_model``: hand-object contacts use friction 1, a pyramidal cone and impratio 1: MuJoCo's soft
  friction constraints then let a pinch creep and slip. ``"impratio10"`` (the default, chosen by the
  grip test in docs/environment.md) keeps friction 1, within published finger-pad values, and makes
  the friction constraints 10x stiffer than the normal ones; ``"elliptic"`` holds better at about twice
  the simulation cost; ``"myosuite"`` is as shipped. ``noslip_iterations`` sets MuJoCo's no-slip solver passes
  (the Adroit scene ships 20, the MyoHand 0): under the elliptic cone the Adroit's pinch holds without them.

- ``object_mass``: each object's mass and inertia sum its visual mesh (MuJoCo's default density, 1000
  kg/m^3, over the volume its default "legacy" mesh inertia computes) and its convex decomposition (density
  1250, myosuite's collision class), so the object weighs its shape twice: the mug 1.261 kg, of which 0.823 kg
  is the render mesh.
  ``"collision"`` makes the visual geom massless where a decomposition exists (the mug 0.438 kg);
  ``"myosuite"`` is as shipped.

``"myosuite"`` for all four (``PhysicsConfig.myosuite()``) reproduces the paper's scene exactly.

The same options apply to the Adroit scene (``load_model(..., robot="adroit")``): ``compensated`` is
TCDM's gravity compensation of the robot (``"myosuite"``: as gymnasium-robotics ships it, none), the
collision and contact variants act on the same geoms (the robot's and the object's).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Literal

import mujoco

from myodex.robots import DEFAULT_ROBOT, get_robot, robot_bodies

BODY_GEOM = "body"  # full_body's visual torso mesh
ARM_DAMPRATIO = 1.0  # shoulder servos critically damped (shipped: damping ratio ~0.35 once the 77 kg is gone)
ARM_STIFFNESS_SCALE = 8.0  # shoulder servo gains x8: 1,400 N/m, within measured human arm endpoint stiffness
SPURIOUS_BODY_MASS = 0.01  # kg given to the torso mesh by arm_dynamics="compensated"


@dataclass(frozen=True)
class ContactParams:
    """Contact settings of the geoms that meet in a grasp (hand skin and object)."""

    friction: float  # sliding coefficient; MuJoCo uses the larger of the two geoms' values
    cone: str = "pyramidal"  # MuJoCo friction cone: pyramidal or elliptic
    impratio: float = 1.0  # frictional-to-normal impedance ratio (>1 makes friction stiffer)


# Every contact model is selectable; docs/environment.md has the grip test behind the default.
CONTACT_MODELS: dict[str, ContactParams | None] = {
    "myosuite": None,  # as shipped: friction 1, pyramidal, impratio 1
    "impratio10": ContactParams(friction=1.0, impratio=10.0),
    "friction1.5": ContactParams(friction=1.5),
    "friction2": ContactParams(friction=2.0),
    "elliptic": ContactParams(friction=1.0, cone="elliptic", impratio=10.0),
    "elliptic-friction1.5": ContactParams(friction=1.5, cone="elliptic", impratio=10.0),
}

ArmDynamics = Literal["compensated", "myosuite"]
ObjectCollision = Literal["contact", "myosuite"]
ObjectMass = Literal["collision", "myosuite"]
AdroitArm = Literal["tcdm", "stiff"]
AdroitFingers = Literal["tcdm", "stiff"]


@dataclass(frozen=True)
class PhysicsConfig:
    """Which scene the simulation runs; part of every run's configuration."""

    arm_dynamics: ArmDynamics = "compensated"
    contact_model: str = "impratio10"  # a key of CONTACT_MODELS
    object_collision: ObjectCollision = "contact"
    object_mass: ObjectMass = "collision"  # the object's mass from its collision geoms only (not its render mesh)
    max_hull_vertices: int = 0  # >0: cap the convex hulls of the object's collision meshes (MuJoCo maxhullvert)
    adroit_arm: AdroitArm = "tcdm"  # the Adroit's arm servos: TCDM's, or stiffer ones that follow a moving target
    adroit_fingers: AdroitFingers = "tcdm"  # the Adroit's finger servos: TCDM's kp 1, or kp 10 capped at 1 N m
    # MuJoCo's no-slip solver passes; None keeps the scene's (the Adroit's 20 from gymnasium-robotics, the MyoHand's 0).
    # 0 on the Adroit with the elliptic cone: the same scripted pinch, fewer solver passes (benchmarks/adroit_contact_cost.py).
    noslip_iterations: int | None = None

    def __post_init__(self):
        if self.max_hull_vertices and self.max_hull_vertices < 4:
            raise ValueError("max_hull_vertices must be 0 (no cap) or at least 4")
        if self.noslip_iterations is not None and self.noslip_iterations < 0:
            raise ValueError(f"noslip_iterations must be None (the scene's) or >= 0, got {self.noslip_iterations}")
        for name, options in (("arm_dynamics", ArmDynamics.__args__), ("contact_model", tuple(CONTACT_MODELS)),
                              ("object_collision", ObjectCollision.__args__), ("object_mass", ObjectMass.__args__),
                              ("adroit_arm", AdroitArm.__args__), ("adroit_fingers", AdroitFingers.__args__)):
            value = getattr(self, name)
            if value not in options:
                raise ValueError(f"{name} must be one of {list(options)}, got {value!r}")

    @classmethod
    def myosuite(cls) -> "PhysicsConfig":
        """The scene exactly as myosuite 2.12.2 ships it (the paper's setup)."""
        return cls(arm_dynamics="myosuite", contact_model="myosuite", object_collision="myosuite", object_mass="myosuite")


@functools.cache
def load_model(object_name: str, physics: PhysicsConfig = PhysicsConfig(), robot: str = DEFAULT_ROBOT) -> mujoco.MjModel:
    """Compiled robot+object scene, once per (object, physics, robot) per process; treat it as read-only."""
    hand = get_robot(robot)
    spec = hand.compose(object_name)
    if physics.arm_dynamics == "compensated":
        hand.compensate_gravity(spec)
    if physics.object_mass == "collision":
        _weigh_decomposition_only(spec, object_name)
    if physics.object_collision == "contact":
        _collide_through_decomposition(spec, object_name)
    if physics.max_hull_vertices:
        _cap_hulls(spec, object_name, physics.max_hull_vertices)
    if physics.adroit_arm == "stiff":
        hand.stiffen_arm(spec)
    if physics.adroit_fingers == "stiff":
        hand.stiffen_fingers(spec)
    if CONTACT_MODELS[physics.contact_model] is not None:
        _grip_contacts(spec, object_name, CONTACT_MODELS[physics.contact_model])
    if physics.noslip_iterations is not None:
        spec.option.noslip_iterations = physics.noslip_iterations
    add_contact_sensors(spec, object_name, hand.grip_digits, hand.table_body)
    return spec.compile()


GRIP_SENSOR_PREFIX = "grip_"
TABLE_SENSOR = "object_on_table"


def add_contact_sensors(spec: mujoco.MjSpec, object_name: str, digits: tuple[str, ...], table: str) -> None:
    """MuJoCo contact sensors that count contacts with the object body: one per digit (``digits[i]`` and
    every body below it) and one with the table. Sensors only read the contacts, so the dynamics are
    unchanged; ``mujoco.rollout`` returns them with the state (``RolloutBackend.sensordata``)."""
    found = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
    for digit in digits:
        spec.add_sensor(name=GRIP_SENSOR_PREFIX + digit, type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_XBODY, objname=digit,  # XBODY: the digit's subtree
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname=object_name, intprm=[found, 0, 1])
    spec.add_sensor(name=TABLE_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname=object_name, reftype=mujoco.mjtObj.mjOBJ_BODY, refname=table, intprm=[found, 0, 1])


def fix_myohand_shoulder(spec: mujoco.MjSpec) -> None:
    """The MyoHand part of ``arm_dynamics="compensated"`` besides gravity compensation: the torso mesh's
    spurious mass off the shoulder, its six servos stiffer and critically damped."""
    spec.geom(BODY_GEOM).mass = SPURIOUS_BODY_MASS
    for actuator in spec.actuators:  # the six shoulder position servos
        if actuator.name.startswith("A_AR"):
            actuator.gainprm[0] *= ARM_STIFFNESS_SCALE
            actuator.biasprm[1] *= ARM_STIFFNESS_SCALE
            if ARM_DAMPRATIO:
                actuator.biasprm[2] = ARM_DAMPRATIO  # positive: a damping ratio, converted to kv when compiled


def _object_geoms(spec: mujoco.MjSpec, object_name: str) -> list:
    return list(spec.body(object_name).geoms)


def _collides(geom) -> bool:
    return bool(geom.contype or geom.conaffinity)


def _visual_and_decomposition(spec: mujoco.MjSpec, object_name: str) -> tuple[mujoco.MjsGeom, list[mujoco.MjsGeom]]:
    """The object's render geom and its convex decomposition (the other geoms that collide)."""
    visual = spec.geom(f"{object_name}_visual")
    return visual, [g for g in _object_geoms(spec, object_name) if g is not visual and _collides(g)]


def _collide_through_decomposition(spec: mujoco.MjSpec, object_name: str) -> None:
    visual, decomposition = _visual_and_decomposition(spec, object_name)
    if decomposition:  # otherwise the visual mesh is the object's only collision shape and stays
        visual.contype = 0
        visual.conaffinity = 0


def _weigh_decomposition_only(spec: mujoco.MjSpec, object_name: str) -> None:
    """Density 0 on the render mesh: MuJoCo then gives it neither mass nor inertia, and the body's come from
    the decomposition alone (it still renders)."""
    visual, decomposition = _visual_and_decomposition(spec, object_name)
    if decomposition:  # otherwise the visual mesh is the object's only solid and keeps its mass
        visual.density = 0.0


def _cap_hulls(spec: mujoco.MjSpec, object_name: str, vertices: int) -> None:
    meshes = {g.meshname for g in _object_geoms(spec, object_name) if _collides(g) and g.meshname}
    for mesh in spec.meshes:
        if mesh.name in meshes:
            mesh.maxhullvert = vertices


def _grip_contacts(spec: mujoco.MjSpec, object_name: str, params: ContactParams) -> None:
    """Friction on the geoms that meet in a grasp: the hand's and the object's (MuJoCo takes the larger
    of the two geoms' coefficients, so the table-object contact is raised with the object's)."""
    spec.option.cone = getattr(mujoco.mjtCone, f"mjCONE_{params.cone.upper()}")
    spec.option.impratio = params.impratio
    for geom in [*(g for b in robot_bodies(spec) for g in b.geoms), *_object_geoms(spec, object_name)]:
        if _collides(geom):
            geom.friction[0] = params.friction


def collision_geoms(model: mujoco.MjModel, object_name: str) -> list[str]:
    """Names of the object's geoms that take part in collisions."""
    body = model.body(object_name).id
    return [model.geom(g).name for g in range(model.ngeom)
            if model.geom_bodyid[g] == body and (model.geom_contype[g] or model.geom_conaffinity[g])]
