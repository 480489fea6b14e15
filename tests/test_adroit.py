"""The Adroit hand behind the robot seam: scene, action map, pre-grasps, playback, batching, layout, errors."""

import json
import types

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import myodex
from envcheck import assert_batched_equals_single
from myodex import physics
from myodex.bench import servo_response
from myodex.cli import main
from myodex.env import EnvConfig, TrackingBatch
from myodex.env.retarget import max_penetration, retarget
from myodex.env.muscle_hold import repaired_pregrasp
from myodex.robots import ROBOTS, adroit_pregrasps, get_robot
from myodex.tasks import ADROIT14, CONTROL_DT, MYODEX14, TCDM26, TCDM40, all_tasks, get_task, task_sets

ADROIT = EnvConfig(robot="adroit")
TASKS = ["duck-lift", "airplane-fly1", "mug-drink3", "banana-pass1"]


def _batch(names, config=ADROIT, seed=0):
    return TrackingBatch([get_task(n) for n in names], config, seed=seed)


def test_adroit_scene_composes_for_every_object():
    used = sorted({task.object for task in all_tasks().values()})
    assert len(used) == 50
    for name in used:
        model = physics.load_model(name, robot="adroit")
        assert (model.nq, model.nv, model.nu, model.na) == (36, 36, 30, 0)
        body = model.body(name).id
        assert model.body_jntadr[body] == 30 and model.body_jntnum[body] == 6  # the object's joints follow the robot's
        np.testing.assert_allclose(model.body_pos[body], [0.0, 0.0, 0.035])  # mounted as in the MyoHand scene
        assert model.opt.timestep == 0.002
    for name in ("duck", "mug", "airplane"):  # the same object: mass, inertia, collision geoms
        adroit, hand = physics.load_model(name, robot="adroit"), physics.load_model(name)
        a, h = adroit.body(name).id, hand.body(name).id
        np.testing.assert_allclose(adroit.body_mass[a], hand.body_mass[h])
        np.testing.assert_allclose(adroit.body_ipos[a], hand.body_ipos[h])
        # myosuite's compiler bounds every principal inertia below at 1e-4 (the Adroit's does not): the airplane's
        # smallest, 9.5e-5 kg m^2 from its decomposition alone, is raised to it in the MyoHand scene
        bound = get_robot("myohand").compose(name).compiler.boundinertia
        np.testing.assert_allclose(np.maximum(adroit.body_inertia[a], bound), hand.body_inertia[h])
        assert physics.collision_geoms(adroit, name) == physics.collision_geoms(hand, name)


def test_adroit_servos_gravity_compensation_and_what_was_removed():
    model = physics.load_model("duck", robot="adroit")
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names[:6] == ["A_ARTx", "A_ARTy", "A_ARTz", "A_ARRx", "A_ARRy", "A_ARRz"] and names[-1] == "A_THJ0"
    assert (model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE).all()
    np.testing.assert_allclose(model.actuator_biasprm[:, 1], -model.actuator_gainprm[:, 0])  # true position servos
    np.testing.assert_allclose(model.actuator_gainprm[:6, 0], [175, 175, 175, 150, 150, 150])  # TCDM's
    np.testing.assert_allclose(model.jnt_range[3:6], [[-1.75, 1.75], [-1.75, 1.75], [-2.5, 2.5]])
    joints = model.actuator_trnid[:, 0]
    assert list(joints) == list(range(30))  # actuator i drives joint i
    robot = model.body_rootid[model.jnt_bodyid[0]]
    robot_bodies = [b for b in range(model.nbody) if model.body_rootid[b] == robot]
    assert (model.body_gravcomp[robot_bodies] == 1).all() and model.body_gravcomp[model.body("duck").id] == 0
    shipped = physics.load_model("duck", physics.PhysicsConfig(arm_dynamics="myosuite"), "adroit")
    assert not shipped.body_gravcomp.any()
    for removed in ("Object", "vive_tracker"):
        with pytest.raises(KeyError):
            model.body(removed)
    # gymnasium's sensors removed; only myodex's contact sensors (physics.add_contact_sensors) read the contacts
    assert [model.sensor(i).name for i in range(model.nsensor)] == [
        physics.GRIP_SENSOR_PREFIX + d for d in ("thproximal", "ffproximal", "mfproximal", "rfproximal", "lfproximal")
    ] + [physics.TABLE_SENSOR]
    assert model.nmocap == 0


def test_actions_map_onto_ctrlrange():
    batch = _batch(TASKS[:2])
    low, high = batch._ctrl_range.T
    n = batch.num_envs
    np.testing.assert_allclose(batch.controls(np.ones((n, 30))), np.broadcast_to(high, (n, 30)))
    np.testing.assert_allclose(batch.controls(-np.ones((n, 30))), np.broadcast_to(low, (n, 30)))
    np.testing.assert_allclose(batch.controls(5 * np.ones((n, 30))), batch.controls(np.ones((n, 30))))  # clipped
    pregrasp = np.clip(batch._init_qpos[:, :30], low, high)
    np.testing.assert_allclose(batch.controls(np.zeros((n, 30))), pregrasp)  # 0: the pre-grasp targets
    half = batch.controls(np.full((n, 30), 0.5))
    np.testing.assert_allclose(half, (pregrasp + high) / 2)  # linear between the pre-grasp and each end
    tcdm = _batch(TASKS[:2], EnvConfig(robot="adroit", position_action="tcdm"))
    np.testing.assert_allclose(tcdm.controls(np.zeros((n, 30))), np.broadcast_to((low + high) / 2, (n, 30)))
    np.testing.assert_allclose(tcdm.controls(np.full((n, 30), 0.5)), np.broadcast_to(low + 0.75 * (high - low), (n, 30)))
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (n, 30))
    b = np.clip(a + 0.1, -1, 1)
    assert (batch.controls(b) >= batch.controls(a) - 1e-12).all()  # monotone in every dimension


def test_zero_action_holds_the_pregrasp():
    batch = _batch(TASKS)
    start = batch.backend.qpos.copy()
    for _ in range(25):  # 0.5 s
        result = batch.step(np.zeros((batch.num_envs, 30)))
        assert not result.physics_failure.any()
    qpos = batch.backend.qpos
    arm = np.abs(qpos[:, :3] - start[:, :3]).max()
    hand = np.abs(qpos[:, 6:30] - start[:, 6:30]).max(axis=1)
    moved = np.linalg.norm(qpos[:, 30:33] - start[:, 30:33], axis=1)
    assert arm < 0.003, arm  # m: the compensated arm holds (measured 1.9 mm worst)
    assert (hand < 0.1).all(), hand  # rad: the kp-1 finger servos settle on remaining contacts (0.05 worst)
    assert (moved < 0.002).all(), moved  # m: the object is not kicked (0.6 mm worst)


def test_kinematic_playback_is_perfect():
    batch = _batch(TASKS)
    done = np.zeros(batch.num_envs, dtype=bool)
    metrics = {}
    while not done.all():
        result = batch.step_kinematic()
        for i in np.flatnonzero((result.terminated | result.truncated) & ~done):
            metrics[i] = batch.episode_metrics(i)
        done |= result.terminated | result.truncated
    for i, task in enumerate(TASKS):
        assert metrics[i]["task"] == task and metrics[i]["success"] == 1.0
        assert metrics[i]["object_error"] < 1e-9 and metrics[i]["orientation_error"] < 1e-6
        assert metrics[i]["episode_length"] == get_task(task).horizon


def test_batched_equals_single_step_for_step():
    vec = myodex.make_vec_env(TASKS[:2], 4, seed=3, robot="adroit")
    assert vec.action_space.shape == (30,)
    actions = 0.2 * np.random.default_rng(1).uniform(-1, 1, (8, 4, 30))
    assert_batched_equals_single(vec, actions, "myodex/adroit-{task}-v0", seed=3)


def test_observation_layout_names_every_slice():
    env = myodex.make_env("duck-lift", robot="adroit")
    obs, _ = env.reset(seed=0)
    batch = env.batch
    slices = batch.layout.slices
    assert obs.shape == (batch.layout.size,) == env.observation_space.shape == (112,)
    sizes = {name: s.stop - s.start for name, s in slices.items()}
    assert sizes["hand_qpos"] == sizes["hand_qvel"] == 30 and "muscle_activation" not in sizes
    assert [s.start for s in slices.values()] == [0, *[s.stop for s in list(slices.values())[:-1]]]  # contiguous
    assert slices["time_encoding"].stop == obs.size
    stored = np.array(adroit_pregrasps()["duck-lift"]["qpos"])
    np.testing.assert_allclose(obs[slices["hand_qpos"]], stored[:30], atol=1e-6)
    np.testing.assert_allclose(obs[slices["object_pos"]], stored[30:33], atol=1e-6)
    wrist = batch.backend.models[0].body("palm").id
    data = mujoco.MjData(batch.backend.models[0])
    data.qpos[:] = stored
    mujoco.mj_forward(batch.backend.models[0], data)
    np.testing.assert_allclose(obs[slices["hand_to_object"]], data.xipos[batch.backend.models[0].body("duck").id]
                               - data.xipos[wrist], atol=1e-5)


def test_effort_term_is_tcdms_none():
    batch = _batch(["duck-lift"])
    result = batch.step(np.ones((1, 30)))
    assert result.terms["effort"][0] == 0.0 and batch._muscle_activation().shape == (1, 0)


def test_bad_inputs_raise_clear_errors():
    env = myodex.make_env("duck-lift", robot="adroit")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(30))
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(30,\)"):
        env.step(np.zeros(45))  # a MyoHand action
    action = np.zeros(30)
    action[7] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        env.step(action)
    vec = myodex.make_vec_env("duck-lift", 2, robot="adroit")
    vec.reset()
    with pytest.raises(ValueError, match="non-finite"):
        vec.step(np.full((2, 30), np.inf))
    with pytest.raises(ValueError, match=r"robot must be one of \['adroit', 'myohand'\]"):
        EnvConfig(robot="shadow")
    for option, value in (("muscle_action", "hold"), ("observe_activations", True), ("reference_init", 0.5),
                          ("hand_pose_scale", 1.0), ("coarse_hand_pose_scale", 1.0), ("grasp_init", 0.25),
                          ("reset", "approach"),
                          ("arm_action_scale", 0.5)):
        with pytest.raises(ValueError, match="needs the MyoHand"):
            myodex.make_env("duck-lift", robot="adroit", **{option: value})
    with pytest.raises(ValueError, match="no Adroit pre-grasp ships"):
        myodex.make_env("duck-lift", robot="adroit", pregrasp="shipped")
    with pytest.raises(ValueError, match="position_action"):
        EnvConfig(robot="adroit", position_action="absolute")
    with pytest.raises(ValueError, match="use position_action='pregrasp'"):
        EnvConfig(robot="adroit", arm_action="grasp", position_action="tcdm")


def test_starts_near_a_synthesised_grasp_work_on_the_adroit():
    from myodex.env.grasp_synthesis import GraspCost
    from myodex.env.muscle_hold import grasp_start_levels, grasp_starts, robot_start

    task, config = get_task("stamp-stamp1"), EnvConfig(robot="adroit", grasp_init=1.0, grasp_target="synthesised")
    model = physics.load_model(task.object, config.physics, "adroit")
    pregrasp = robot_start(task.name, config.physics, config.pregrasp, "adroit")
    levels = grasp_starts(task.name, config.physics, config.pregrasp, "synthesised", "adroit")
    assert levels.shape == (len(grasp_start_levels(4)), model.nq)
    cost = GraspCost(model, pregrasp, model.body(task.object).id, ROBOTS["adroit"])
    _, at_pregrasp = cost(pregrasp[:30])
    _, grasp = cost(levels[-1][:30])
    assert max(at_pregrasp["fingers_mm"].values()) > 5  # the retargeted pre-grasp: the fingers short of the stamp
    assert grasp["thumb_mm"] < 2.0 and max(grasp["fingers_mm"].values()) < 2.0 and grasp["penetration_mm"] == 0
    batch = TrackingBatch([task] * 4, config, seed=0)
    assert max(np.linalg.norm(levels - q, axis=1).min() for q in batch.backend.qpos) < 1e-9


def test_v2_grasp_synthesis_keeps_the_adroit_fingers_apart_and_inside_their_tendon_limits():
    import mujoco

    from myodex.env.grasp_synthesis import synthesised_grasp
    from myodex.env.retarget import tendon_violation

    task, config = get_task("duck-lift"), EnvConfig(robot="adroit")
    model = physics.load_model(task.object, config.physics, "adroit")
    data = mujoco.MjData(model)
    hand = {g for g in range(model.ngeom) if model.geom_bodyid[g] not in (0, model.body(task.object).id,
                                                                         model.body("table").id)}

    def finger_overlap_mm(qpos):
        data.qpos[:] = qpos
        mujoco.mj_fwdPosition(model, data)
        return 1000 * max([-c.dist for c in data.contact[:data.ncon] if c.geom1 in hand and c.geom2 in hand], default=0.0)

    v1 = synthesised_grasp(task.name, config.physics, config.pregrasp, "adroit")[0]
    v2, parts = synthesised_grasp(task.name, config.physics, config.pregrasp, "adroit", version="v2")
    assert finger_overlap_mm(v1) > 3 and tendon_violation(model, v1) > 1e-3  # what v2 fixes
    assert finger_overlap_mm(v2) < 0.5 and tendon_violation(model, v2) < 1e-6
    assert parts["thumb_mm"] < 2.5 and max(parts["fingers_mm"].values()) < 2.5 and max(parts["thumb_finger_cosine"]) < -0.5
    with pytest.raises(ValueError, match="grasp_synthesis"):
        EnvConfig(grasp_synthesis="v9")


def test_lift_tested_grasp_lifts_what_the_kinematic_grasp_pushes_away(monkeypatch):
    """mouse-lift: v2's grasp, closed from the pre-grasp and raised, leaves the mouse on the table; the lift test's
    search (four iterations here, ten in v6) finds targets that raise it, and moves only the robot's joints."""
    from myodex.env import lift_test
    from myodex.env.grasp_synthesis import synthesised_grasp

    monkeypatch.setitem(lift_test.SEARCH, "iterations", 4)
    physics_config = physics.PhysicsConfig(adroit_arm="stiff", adroit_fingers="stiff", contact_model="elliptic-friction1.5")
    v2 = synthesised_grasp("mouse-lift", physics_config, ADROIT.pregrasp, "adroit", version="v2")[0]
    tested, parts = lift_test.lift_tested_grasp("mouse-lift", physics_config, ADROIT.pregrasp, "adroit", v2)
    assert parts["kinematic_lift_cm"] < 0.5 and parts["lift_cm"] > 3.0 and parts["push_cm"] < 2.0
    dofs = ROBOTS["adroit"].robot_dofs
    assert np.abs(tested[:dofs] - v2[:dofs]).max() > 0.01 and np.array_equal(tested[dofs:], v2[dofs:])
    with pytest.raises(ValueError, match="driven by muscles"):
        lift_test.lift_tested_grasp("mouse-lift", physics.PhysicsConfig(), "retargeted", "myohand", v2)
    with pytest.raises(ValueError, match="use robot='adroit', or v1-v5"):
        EnvConfig(grasp_synthesis="v6")


def test_object_following_arm_carries_the_adroit_hand_on_its_rotated_mount():
    """The Adroit's forearm is mounted turned 90 degrees about z: the arm joints that carry its palm rigidly
    with the reference object keep the palm fixed in the object's frame (``object_following_arm``)."""
    import mujoco

    from myodex import rotations
    from myodex.env.kinematics import object_following_arm
    from myodex.env.muscle_hold import robot_start
    from myodex.tasks import CONTROL_DT

    task, config = get_task("mug-drink3"), EnvConfig(robot="adroit")
    model, data = physics.load_model(task.object, config.physics, "adroit"), None
    data = mujoco.MjData(model)
    assert not np.allclose(model.body_quat[model.body("forearm").id], [1, 0, 0, 0])
    start = robot_start(task.name, config.physics, config.pregrasp, "adroit")
    pos, quat = task.reference.object_pose_at(np.arange(task.horizon) * CONTROL_DT)
    rest = model.body_pos[model.body(task.object).id]
    arm = object_following_arm(model, model.joint("ARTx").id, start[:6], pos + rest, quat)

    def palm_in_object_frame(step):
        data.qpos[:] = start
        data.qpos[:6] = arm[step]
        mujoco.mj_kinematics(model, data)
        return rotations.to_matrix(quat[step]).T @ (data.xpos[model.body("palm").id] - (pos[step] + rest))

    np.testing.assert_allclose(arm[0], start[:6], atol=1e-9)
    moved = int(np.argmax(np.linalg.norm(pos - pos[0], axis=1)))
    assert np.linalg.norm(pos[moved] - pos[0]) > 0.1 and rotations.angle_between(quat[moved], quat[0]) > 0.1
    np.testing.assert_allclose(palm_in_object_frame(moved), palm_in_object_frame(0), atol=1e-6)


def test_task_sets_and_gym_ids():
    assert ADROIT14 == MYODEX14 and task_sets()["adroit14"] == MYODEX14
    assert len(TCDM40) == len(set(TCDM40)) == 40 and set(TCDM40) <= set(all_tasks())
    assert set(ADROIT14) <= set(TCDM40)  # every pre-training task is a TCDM task
    assert len(TCDM26) == 26 and set(TCDM26).isdisjoint(ADROIT14) and task_sets()["tcdm26"] == TCDM26
    assert set(TCDM40) <= set(adroit_pregrasps())  # every TCDM task has an Adroit pre-grasp
    assert "myodex/adroit-duck-lift-v0" in gym.registry and "myodex/duck-lift-v0" in gym.registry
    assert gym.make("myodex/adroit-duck-lift-v0").unwrapped.batch.config.robot == "adroit"
    assert myodex.make_env("duck-lift").action_space.shape == (45,)  # the default stays the MyoHand


def test_stored_pregrasps_are_valid_and_small_residual():
    stored = adroit_pregrasps()
    assert len(stored) == len(all_tasks())
    for name, entry in stored.items():
        model = physics.load_model(get_task(name).object, robot="adroit")
        qpos = np.array(entry["qpos"])
        assert qpos.shape == (36,)
        assert (qpos[:30] >= model.jnt_range[:30, 0] - 1e-6).all() and (qpos[:30] <= model.jnt_range[:30, 1] + 1e-6).all()
        assert entry["penetration_mm"] <= 10.0 and entry["tendon_violation_mm"] <= 0.01
    penetration = np.array([e["penetration_mm"] for e in stored.values()])
    assert np.median(penetration) <= 1.0 and (penetration <= 3.0).mean() >= 0.95  # docs/adroit.md lists the rest
    tips = np.array([np.mean(list(e["residual_mm"].values())[:5]) for e in stored.values()])
    assert np.median(tips) < 6.0 and (tips < 20.0).mean() >= 0.95  # mm, fingertips at the MyoHand's


def test_retargeting_reproduces_the_stored_pregrasp():
    name = "airplane-fly1"
    task = get_task(name)
    myohand, model = physics.load_model(task.object), physics.load_model(task.object, robot="adroit")
    result = retarget(myohand, repaired_pregrasp(name, physics.PhysicsConfig()), model, 30, model.body(task.object).id)
    np.testing.assert_allclose(result.qpos, adroit_pregrasps()[name]["qpos"], atol=1e-5)
    assert max_penetration(model, result.qpos) <= 0.003


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_robot_option(capsys):
    code, out, _ = _run(capsys, "tasks", "--robot", "adroit", "--set", "adroit14", "--json")
    rows = json.loads(out)
    assert code == 0 and [r["name"] for r in rows] == list(ADROIT14) and "retarget_residual_mm" in rows[0]
    code, out, _ = _run(capsys, "play", "duck-lift", "--robot", "adroit", "--kinematic", "--json")
    assert code == 0 and json.loads(out)["success"] == 1.0
    code, out, _ = _run(capsys, "play", "duck-lift", "--env", "robot=adroit", "--json")  # the same as --robot
    assert code == 0 and json.loads(out)["episode_length"] >= 1
    code, out, _ = _run(capsys, "bench", "env", "--robot", "adroit", "--tasks", "duck-lift", "--num-envs", "2",
                        "--seconds", "0.5", "--json")
    result = json.loads(out)
    assert code == 0 and result["env_steps_per_s"] > 0 and result["tasks"] == ["duck-lift"]
    code, _, err = _run(capsys, "play", "duck-lift", "--env", "robot=shadow")
    assert code == 2 and "robot must be one of" in err
    assert ROBOTS["adroit"].action_size == 30
    # the muscle-only tools refuse the Adroit by name
    code, _, err = _run(capsys, "bench", "env", "--robot", "adroit", "--compare-physics", "--tasks", "duck-lift")
    assert code == 2 and "--compare-physics (myosuite's scene" in err and "needs the MyoHand" in err
    from myodex.analysis.synergy import record_activations

    adroit_policy = types.SimpleNamespace(train_config=types.SimpleNamespace(env=EnvConfig(robot="adroit")))
    with pytest.raises(ValueError, match="the muscle synergy analysis needs the MyoHand .* robot 'adroit' has no muscles"):
        record_activations(adroit_policy, get_task("duck-lift"))


def _slide_ramp_lag(physics_config: physics.PhysicsConfig) -> float:
    """ARTz's target ramped 10 cm/s for 0.5 s in free space (contacts off): how far the slide trails it (m)."""
    model = physics.load_model("duck", physics_config, "adroit")
    _, errors = servo_response(model, "ARTz", 0.1, ramp=True, duration=0.5, control_dt=CONTROL_DT)
    return errors[-1]


def test_stiff_adroit_arm_follows_a_moving_target_and_is_adroit_only():
    stiff = physics.PhysicsConfig(adroit_arm="stiff")
    model, tcdm = physics.load_model("duck", stiff, "adroit"), physics.load_model("duck", robot="adroit")
    np.testing.assert_allclose(model.actuator_gainprm[:6, 0], [2800, 2800, 2800, 600, 600, 600])
    np.testing.assert_allclose(model.actuator_biasprm[:6, 1], -model.actuator_gainprm[:6, 0])
    np.testing.assert_allclose(model.dof_damping[:3], 117.0)
    np.testing.assert_allclose(model.actuator_ctrlrange, tcdm.actuator_ctrlrange)  # same action map
    np.testing.assert_allclose(model.actuator_gainprm[6:], tcdm.actuator_gainprm[6:])  # wrist and fingers as TCDM
    assert _slide_ramp_lag(physics.PhysicsConfig()) > 0.010  # TCDM's servo trails by ~damping / kp * speed
    assert _slide_ramp_lag(stiff) < 0.005
    with pytest.raises(ValueError, match="adroit_arm='stiff' changes the Adroit's arm servos; robot 'myohand'"):
        physics.load_model("duck", stiff)
    with pytest.raises(ValueError, match="adroit_arm must be one of"):
        physics.PhysicsConfig(adroit_arm="soft")


def _finger_torques(physics_config: physics.PhysicsConfig, past: float) -> np.ndarray:
    """The finger and thumb servos' torque magnitudes with every target ``past`` rad from its joint, upward unless
    that leaves the control range (one mj_forward)."""
    model = physics.load_model("duck", physics_config, "adroit")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    hand = slice(8, model.nu)  # after the 6 arm and 2 wrist servos
    upward = data.actuator_length[hand] + past <= model.actuator_ctrlrange[hand, 1]
    data.ctrl[hand] = data.actuator_length[hand] + np.where(upward, past, -past)
    mujoco.mj_forward(model, data)
    return np.abs(data.actuator_force[hand])


def test_stiff_adroit_fingers_press_harder_near_the_target_but_no_harder_at_the_cap_and_are_adroit_only():
    stiff = physics.PhysicsConfig(adroit_fingers="stiff")
    model, tcdm = physics.load_model("duck", stiff, "adroit"), physics.load_model("duck", robot="adroit")
    np.testing.assert_allclose(model.actuator_gainprm[:8], tcdm.actuator_gainprm[:8])  # arm and wrist as TCDM
    np.testing.assert_allclose(model.actuator_ctrlrange, tcdm.actuator_ctrlrange)  # same action map
    np.testing.assert_allclose(_finger_torques(physics.PhysicsConfig(), 0.05), 0.05, atol=1e-6)  # kp 1
    np.testing.assert_allclose(_finger_torques(stiff, 0.05), 0.5, atol=1e-6)  # kp 10
    np.testing.assert_allclose(_finger_torques(stiff, 0.2), 1.0, atol=1e-6)  # capped at 1 N m, not 2
    np.testing.assert_allclose(_finger_torques(physics.PhysicsConfig(), 0.2), 0.2, atol=1e-6)
    with pytest.raises(ValueError, match="adroit_fingers='stiff' changes the Adroit's finger servos; robot 'myohand'"):
        physics.load_model("duck", stiff)
    with pytest.raises(ValueError, match="adroit_fingers must be one of"):
        physics.PhysicsConfig(adroit_fingers="soft")


def test_grasp_arm_action_on_the_adroit_centres_the_arm_servos_on_the_path():
    """arm_action="grasp" on position servos: action 0's arm targets follow the path (pre-grasp arm to the
    synthesised grasp's arm, then carried with the object), the hand's stay at the pre-grasp, and +-1 still
    reach the servos' range."""
    from myodex.env.grasp_synthesis import synthesised_grasp
    from myodex.env.muscle_hold import last_resting_frame

    task = get_task("duck-lift")
    batch = _batch([task.name], EnvConfig(robot="adroit", arm_action="grasp", grasp_synthesis="v2"))
    rest, base = last_resting_frame(task), batch._arm_base[0]
    grasp = synthesised_grasp(task.name, batch.config.physics, batch.config.pregrasp, "adroit", version="v2")[0][:6]
    pregrasp = batch._init_qpos[0, :6]
    assert np.abs(grasp - pregrasp).max() > 0.01
    np.testing.assert_allclose(base[rest], np.clip(grasp, *batch._arm_ctrl_range.T), atol=1e-12)
    assert np.abs(base[-1] - base[rest]).max() > 0.02  # carried with the lifted duck
    zero, hand = np.zeros((1, 30)), np.clip(batch._init_qpos[0, 6:30], *batch._ctrl_range[6:].T)
    for step in (0, rest - 1, task.horizon - 1):
        batch.step_count[:] = step
        ctrl = batch.controls(zero)[0]
        np.testing.assert_allclose(ctrl[:6], base[step + 1], atol=1e-12)
        np.testing.assert_allclose(ctrl[6:], hand)
        np.testing.assert_allclose(batch.controls(np.ones((1, 30)))[0], batch._ctrl_range[:, 1])
        np.testing.assert_allclose(batch.controls(-np.ones((1, 30)))[0], batch._ctrl_range[:, 0])


def test_grasp_hand_action_closes_the_adroit_fingers_past_the_grasp_over_the_resting_frames():
    """hand_action="grasp": action 0's hand targets go from the pre-grasp to hand_squeeze past the synthesised grasp
    by the last resting frame and hold there; the arm's are untouched; the MyoHand and TCDM's map refuse it."""
    from myodex.env.grasp_synthesis import synthesised_grasp
    from myodex.env.muscle_hold import last_resting_frame

    task = get_task("duck-lift")
    batch = _batch([task.name], EnvConfig(robot="adroit", hand_action="grasp", hand_squeeze=0.5, grasp_synthesis="v2"))
    rest, low, high = last_resting_frame(task), *batch._ctrl_range.T
    grasp = synthesised_grasp(task.name, batch.config.physics, batch.config.pregrasp, "adroit", version="v2")[0][6:30]
    pregrasp = batch._init_qpos[0, 6:30]
    assert np.abs(grasp - pregrasp).max() > 0.1
    closed = np.clip(pregrasp + 1.5 * (grasp - pregrasp), low[6:], high[6:])
    zero, half = np.zeros((1, 30)), np.full((1, 30), 0.5)
    batch.step_count[:] = 0
    first = batch.controls(zero)[0]
    assert np.abs(first[6:] - pregrasp).max() < 0.01 * np.abs(grasp - pregrasp).max() + 1e-9  # barely moved yet
    for step in (0, rest - 1, task.horizon - 1):
        batch.step_count[:] = step
        np.testing.assert_allclose(batch.controls(zero)[0, :6], batch._init_qpos[0, :6])  # the arm holds its pre-grasp
        if step:
            np.testing.assert_allclose(batch.controls(zero)[0, 6:], closed, atol=1e-12)
            np.testing.assert_allclose(batch.controls(half)[0, 6:], closed + 0.5 * (high[6:] - closed), atol=1e-12)
    # with arm_action="grasp" too (action 0 the whole scripted grasp and carry): the arm on its path, the hand closed
    both = _batch([task.name], EnvConfig(robot="adroit", hand_action="grasp", hand_squeeze=0.5, arm_action="grasp",
                                         grasp_synthesis="v2"))
    both.step_count[:] = rest - 1
    np.testing.assert_allclose(both.controls(zero)[0], np.concatenate([both._arm_base[0, rest], closed]), atol=1e-12)
    with pytest.raises(ValueError, match="driven by muscles"):
        EnvConfig(hand_action="grasp")
    with pytest.raises(ValueError, match="position_action='pregrasp'"):
        EnvConfig(robot="adroit", hand_action="grasp", position_action="tcdm")
    for squeeze, action in ((-1, "grasp"), (float("nan"), "grasp"), (0.5, "pregrasp")):
        with pytest.raises(ValueError, match="hand_squeeze"):
            EnvConfig(robot="adroit", hand_action=action, hand_squeeze=squeeze)


def test_the_planner_closes_the_adroit_fingers_and_plans_around_the_grasp_arm_path(tmp_path, capsys):
    """The CEM planner on the Adroit: its closing bias acts on the four fingers' flexion servos (a positive
    action flexes), the arm's knots start at 0 (action 0 carries the arm under arm_action="grasp"), the plan
    replays deterministically; without a carried arm (no demonstrated Adroit arm) it says what to use."""
    from myodex.rl.planning import Plan, arm_guess

    model = physics.load_model("duck", physics.PhysicsConfig(), "adroit")
    closing = ROBOTS["adroit"].closing_actuator_ids(model)
    flexed = [model.joint(model.actuator_trnid[a, 0]).name for a in closing]
    assert sorted(flexed) == sorted(f"{f}J{j}" for f in ("FF", "MF", "RF", "LF") for j in (0, 1, 2))
    assert (model.actuator_ctrlrange[closing, 0] == 0).all()  # fully open at -1 .. flexed at +1
    task = get_task("duck-lift")
    env = EnvConfig(robot="adroit", arm_action="grasp", grasp_synthesis="v2")
    np.testing.assert_array_equal(arm_guess(_batch([task.name], env), task), np.zeros((task.horizon, 6)))
    out = tmp_path / "plan.npz"
    assert main(["plan", "duck-lift", "--robot", "adroit", "--recipe", "adroit-grasp-arm", "--out", str(out), "--quiet",
                 "--plan", "population=2", "--plan", "elites=1", "--plan", "iterations=1"]) == 0
    plan = Plan.load(out)
    assert plan.actions.shape == (task.horizon, 30) and plan.env["object_weight"] == 1.0  # the recipe trains at 0.2
    from dataclasses import asdict

    from myodex.rl.recipes import get_recipe

    evaluated = get_recipe("adroit-grasp-arm").env_config().for_evaluation()
    assert plan.env == json.loads(json.dumps(asdict(evaluated)))  # planned from t = 0 at the pre-grasp, as evaluations run
    replay = TrackingBatch([task], evaluated)
    for action in plan.actions:
        if replay.step(action[None].astype(float)).terminated[0]:
            break
    assert replay.episode_metrics(0)["success"] == pytest.approx(plan.success)
    capsys.readouterr()
    assert main(["plan", "duck-lift", "--robot", "adroit", "--recipe", "paper", "--out", str(out), "--quiet"]) == 2  # arm held
    assert "arm_action='grasp'" in capsys.readouterr().err
