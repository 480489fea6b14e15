"""Does a scripted grasp-and-carry lift the object on the Adroit? An open-loop baseline for its learners.

Position servos make the obvious script possible: over the frames where the reference object still rests,
the joint targets move from the retargeted pre-grasp to the synthesised grasp (``env/grasp_synthesis``,
``--synthesis``; the hand's targets pushed ``--squeeze`` of the pre-grasp-to-grasp difference past it, so
the fingers press on the object), along a minimum-jerk path; then the hand targets hold and the arm
targets carry the grasp rigidly along the reference object motion (``kinematics.object_following_arm``).
Prints per task: the grasp's digit distances, S, highest lift, steps off the table, episode length, and
while carrying: the largest lag of the arm slides behind their (clipped) targets, how far the wanted
slide targets went past the servos' range, the fastest wanted slide target (m/s), the digits touching
the object (contact sensors) when the carry starts and the mean grip term while carrying (1: thumb and
two fingers on the object).

    python benchmarks/adroit_scripted_grasp.py [--tasks duck-lift,stamp-stamp1,mug-drink3,cup-drink1] \
        [--squeeze 0.3] [--synthesis v2] [--grasp synthesised|retargeted] [--adroit-arm tcdm|stiff] [--adroit-fingers tcdm|stiff] [--contact-model M] [--noslip-iterations N] [--trace TASK] \
        [--out FILE]

``--grasp retargeted`` scripts a different grasp: the MyoHand's synthesised grasp (the same ``--synthesis`` version,
the one its learners lift with) retargeted onto the Adroit by ``env.retarget.retarget``, the pre-grasps' keypoint IK
(about 10-15 s per task); the default ``synthesised`` is the Adroit's own search from its retargeted pre-grasp.
``--adroit-arm stiff`` runs the same script on the stiffer arm servos (``PhysicsConfig.adroit_arm``), ``--adroit-fingers
stiff`` on the stiffer, torque-capped finger servos (``PhysicsConfig.adroit_fingers``), ``--contact-model`` on another
hand-object contact model (``PhysicsConfig.contact_model``: more friction, an elliptic cone), ``--noslip-iterations``
with other no-slip solver passes (``PhysicsConfig.noslip_iterations``; the scene's 20 by default).
``--trace TASK`` also prints that task's script step by step: the object's height above its rest, the palm's
distance from the object, the digits touching it, the hand's total normal force on it and the largest
hand servo torque, to see where a grasp is lost.
"""

from __future__ import annotations

import argparse
import dataclasses

import mujoco
import numpy as np

from myodex import physics as scene
from myodex.bench import write_record
from myodex.env import EnvConfig, TrackingBatch
from myodex.env.grasp_synthesis import DIGITS, SYNTHESIS_VERSIONS, GraspCost, synthesised_grasp
from myodex.env.kinematics import minimum_jerk, object_following_arm
from myodex.env.muscle_hold import last_resting_frame, robot_start
from myodex.env.retarget import retarget
from myodex.physics import AdroitArm, AdroitFingers, PhysicsConfig
from myodex.robots import ARM_ROOT_JOINT, ROBOTS
from myodex.tasks import CONTROL_DT, resolve_tasks

ARM = 6
GRASPS = ("synthesised", "retargeted")


def adroit_grasp(task, physics: PhysicsConfig, pregrasp: str, synthesis: str, source: str) -> tuple[np.ndarray, dict]:
    """The Adroit grasp the script closes on, and its ``GraspCost`` parts (digit distances)."""
    if source == "synthesised":
        return synthesised_grasp(task.name, physics, pregrasp, "adroit", version=synthesis)
    myohand_physics = dataclasses.replace(physics, adroit_arm=PhysicsConfig().adroit_arm,
                                          adroit_fingers=PhysicsConfig().adroit_fingers)  # the MyoHand rejects "stiff"
    myohand = scene.load_model(task.object, myohand_physics)
    adroit = scene.load_model(task.object, physics, "adroit")
    grasp = synthesised_grasp(task.name, myohand_physics, pregrasp, "myohand", version=synthesis)[0]
    qpos = retarget(myohand, grasp, adroit, ROBOTS["adroit"].robot_dofs, adroit.body(task.object).id).qpos
    cost = GraspCost(adroit, qpos, adroit.body(task.object).id, ROBOTS["adroit"], synthesis)
    return qpos, cost(qpos[:ROBOTS["adroit"].robot_dofs])[1]


def rebuild(batch: TrackingBatch, ctrl: np.ndarray, data: mujoco.MjData) -> int:
    """The first environment's state in ``data`` (the rollout backend keeps no MjData); returns the object's body id."""
    model = batch.backend.models[0]
    mujoco.mj_setState(model, data, batch.backend.state[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    data.ctrl[:] = ctrl
    mujoco.mj_forward(model, data)
    return model.body(batch.env_tasks[0].object).id


def trace_line(batch: TrackingBatch, step: int, ctrl: np.ndarray, data: mujoco.MjData, start_height: float) -> str:
    """One step of ``--trace``."""
    model, obj = batch.backend.models[0], rebuild(batch, ctrl, data)
    hand = model.body_rootid[model.body(ROBOTS["adroit"].wrist_body).id]
    force, normal = np.zeros(6), 0.0
    for i in range(data.ncon):  # the hand's contacts with the object
        contact = data.contact[i]
        bodies = {int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])}
        if obj in bodies and any(model.body_rootid[b] == hand for b in bodies):
            mujoco.mj_contactForce(model, data, i, force)
            normal += force[0]
    touching = batch.backend.sensordata[0, batch._grip_columns] > 0
    palm = np.linalg.norm(data.body(ROBOTS["adroit"].wrist_body).xpos - data.xpos[obj])
    return (f"{step:4d} {1000 * (data.xpos[obj][2] - start_height):8.1f} {1000 * palm:8.1f}  "
            f"{','.join(d for d, on in zip(DIGITS, touching) if on) or '-':30s} {normal:8.2f} "
            f"{np.abs(data.actuator_force[ARM:]).max():8.3f}")


def scripted(task, squeeze: float, synthesis: str, physics: PhysicsConfig, trace: bool = False,
             grasp_source: str = "synthesised") -> dict:
    config = EnvConfig(robot="adroit", num_threads=1, physics=physics)
    batch = TrackingBatch([task], config, seed=0)
    model, dofs = batch.backend.models[0], ROBOTS["adroit"].robot_dofs
    pregrasp = robot_start(task.name, config.physics, config.pregrasp, "adroit")[:dofs]
    grasp, parts = adroit_grasp(task, config.physics, config.pregrasp, synthesis, grasp_source)
    target = grasp[:dofs].copy()
    target[ARM:] += squeeze * (grasp[ARM:dofs] - pregrasp[ARM:])
    leave = last_resting_frame(task)
    pos, quat = task.reference.object_pose_at(np.arange(task.horizon + 1) * CONTROL_DT)
    arm = object_following_arm(model, model.joint(ARM_ROOT_JOINT).id, grasp[:ARM], pos[leave:] + batch._object_rest,
                               quat[leave:])
    speed = float(np.abs(np.diff(arm[:, :3], axis=0)).max() / CONTROL_DT)  # the fastest wanted slide target
    low, high = batch._ctrl_range.T
    lag = beyond = 0.0
    grip, at_carry = [], None  # the grip term while carrying; which digits touch when the carry starts
    if trace:
        data = mujoco.MjData(model)
        start_height = data.xpos[rebuild(batch, np.zeros(model.nu), data)][2]
        print(f"{task.name}: the script step by step (the carry starts after step {leave})")
        print(f"{'step':>4s} {'lift mm':>8s} {'palm mm':>8s}  {'digits touching':30s} {'normal N':>8s} {'servo Nm':>8s}")
    for step in range(task.horizon):
        phase = min(1.0, (step + 1) / leave)
        wanted = pregrasp + minimum_jerk(phase) * (target - pregrasp)
        if step + 1 > leave:
            wanted[:ARM] = arm[step + 1 - leave]
        ctrl = np.clip(wanted[batch._actuated_qpos], low, high)
        result = batch.step_controls(ctrl[None])
        if trace:
            print(trace_line(batch, step + 1, ctrl, data, start_height))
        if step + 1 > leave:  # the slides behind their targets, and the targets past the servos' range
            lag = max(lag, float(np.abs(batch.backend.qpos[0, :3] - ctrl[:3]).max()))
            beyond = max(beyond, float(np.abs(wanted[:3] - ctrl[:3]).max()))
            grip.append(float(batch.grip()[0]))
        if step + 1 == leave:
            touching = batch.backend.sensordata[0, batch._grip_columns] > 0
            at_carry = [digit for digit, on in zip(DIGITS, touching) if on]
        if result.terminated[0] or result.truncated[0]:
            break
    metrics = batch.episode_metrics(0)
    return {"task": task.name, "thumb_mm": parts["thumb_mm"], "fingers_mm": parts["fingers_mm"],
            "thumb_finger_cosine": parts["thumb_finger_cosine"], "arm_lag_m": lag, "slide_target_speed_m_s": speed, "beyond_range_m": beyond,
            "touching_at_carry": at_carry, "carry_grip": float(np.mean(grip)) if grip else 0.0,
            **{k: metrics[k] for k in ("success", "max_lift", "steps_off_table", "episode_length")}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default="duck-lift,stamp-stamp1,mug-drink3,cup-drink1")
    parser.add_argument("--squeeze", type=float, default=0.3)
    parser.add_argument("--synthesis", default="v2", choices=SYNTHESIS_VERSIONS)
    parser.add_argument("--grasp", default="synthesised", choices=GRASPS,
                        help="the Adroit's own synthesised grasp, or the MyoHand's retargeted onto it")
    parser.add_argument("--adroit-arm", default=PhysicsConfig().adroit_arm, choices=AdroitArm.__args__)
    parser.add_argument("--adroit-fingers", default=PhysicsConfig().adroit_fingers, choices=AdroitFingers.__args__)
    parser.add_argument("--contact-model", default=PhysicsConfig().contact_model, choices=tuple(scene.CONTACT_MODELS))
    parser.add_argument("--noslip-iterations", type=int, default=PhysicsConfig().noslip_iterations,
                        help="MuJoCo no-slip solver passes (default: the scene's)")
    parser.add_argument("--trace", default=None, metavar="TASK", help="also print this task's script step by step")
    parser.add_argument("--out", default=None, help="write the JSON record here (default: nowhere)")
    args = parser.parse_args()
    physics = PhysicsConfig(adroit_arm=args.adroit_arm, adroit_fingers=args.adroit_fingers,
                            contact_model=args.contact_model, noslip_iterations=args.noslip_iterations)
    rows = [scripted(task, args.squeeze, args.synthesis, physics, trace=task.name == args.trace, grasp_source=args.grasp)
            for task in resolve_tasks(args.tasks)]
    print(f"Adroit ({args.adroit_arm} arm, {args.adroit_fingers} fingers), scripted grasp ({args.grasp} {args.synthesis}, "
          f"squeeze {args.squeeze}) and rigid carry along the reference")
    print(f"{'task':16s} {'thumb':>6s} {'fingers (mm)':>26s} {'S':>6s} {'max lift':>9s} {'off table':>9s} {'length':>7s} {'arm lag':>8s} {'past range':>10s} {'target speed':>12s}  touching when the carry starts, mean grip while carrying")
    for row in rows:
        fingers = ", ".join(f"{k} {v:.1f}" for k, v in row["fingers_mm"].items())
        print(f"{row['task']:16s} {row['thumb_mm']:6.1f} {fingers:>26s} {row['success']:6.3f} {100 * row['max_lift']:7.1f}cm "
              f"{row['steps_off_table']:9d} {row['episode_length']:7d} {100 * row['arm_lag_m']:6.1f}cm {100 * row['beyond_range_m']:8.1f}cm {row['slide_target_speed_m_s']:8.2f}m/s  "
              f"{','.join(row['touching_at_carry'] or ['none'])}, {row['carry_grip']:.2f}")
    write_record(args.out, {"settings": vars(args), "rows": rows})


if __name__ == "__main__":
    main()
