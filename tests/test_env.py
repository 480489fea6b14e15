import numpy as np
import pytest

import myodex
from envcheck import assert_batched_equals_single
from myodex.env import ACTION_SIZE, EnvConfig, RewardConfig, TrackingBatch
from myodex.env.observation import time_encoding
from myodex.env.reward import reward_terms
from myodex.tasks import CONTROL_DT, get_task


def _random_actions(seed, steps, n):
    return np.random.default_rng(seed).uniform(-1, 1, (steps, n, ACTION_SIZE))


def test_observation_layout_names_every_slice():
    env = myodex.make_env("mouse-lift", pregrasp="shipped")  # the reference values, unrepaired
    obs, _ = env.reset(seed=0)
    batch = env.batch
    slices = batch.layout.slices
    assert obs.shape == (batch.layout.size,) == env.observation_space.shape
    assert list(slices)[:6] == ["hand_qpos", "hand_qvel", "object_pos", "object_quat", "object_vel", "hand_to_object"]
    np.testing.assert_allclose(obs[slices["hand_qpos"]], get_task("mouse-lift").reference.init_hand_qpos, atol=1e-6)
    np.testing.assert_allclose(obs[slices["object_pos"]], get_task("mouse-lift").reference.init_object_pos, atol=1e-6)
    ref = get_task("mouse-lift").reference
    for k in batch.config.target_lookahead:
        target, _ = ref.object_pose_at(k * 0.02)
        np.testing.assert_allclose(obs[slices[f"target_pos_error_{k}"]], target - ref.init_object_pos, atol=1e-6)
    np.testing.assert_allclose(obs[slices["time_encoding"]], time_encoding(np.array([0]), 8)[0], atol=1e-6)
    assert slices["time_encoding"].stop == obs.size


def test_time_encoding_distinguishes_steps():
    enc = time_encoding(np.arange(100), 8)
    assert enc.shape == (100, 8)
    assert len({tuple(np.round(row, 6)) for row in enc}) == 100


def test_bad_actions_raise_value_error():
    env = myodex.make_env("mouse-lift")
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(44))
    action = np.zeros(ACTION_SIZE)
    action[3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        env.step(action)
    vec = myodex.make_vec_env("mouse-lift", 2)
    vec.reset()
    with pytest.raises(ValueError, match="non-finite"):
        vec.step(np.full((2, ACTION_SIZE), np.inf))


def test_unknown_option_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown option 'effort_scael' for EnvConfig"):
        myodex.make_env("mouse-lift", effort_scael=0.1)
    env = myodex.make_env("mouse-lift", **{"reward.effort_scale": 0.0, "arm_dynamics": "myosuite", "target_lookahead": [1, 2]})
    config = env.batch.config
    assert (config.reward.effort_scale, config.physics.arm_dynamics, config.target_lookahead) == (0.0, "myosuite", (1, 2))
    with pytest.raises(ValueError, match="muscle_action"):
        myodex.make_env("mouse-lift", muscle_action="tanh")


def test_action_mapping():
    batch = TrackingBatch([get_task("mouse-lift")])
    ctrl = batch.controls(np.zeros((1, ACTION_SIZE)))
    np.testing.assert_allclose(ctrl[0, :6], np.clip(batch._init_qpos[0, :6], *batch._arm_ctrl_range.T))  # the pre-grasp arm
    np.testing.assert_allclose(ctrl[0, 6:], 1 / (1 + np.exp(2.5)))  # myosuite's sigmoid at 0
    affine = TrackingBatch([get_task("mouse-lift")], EnvConfig(muscle_action="affine"))
    np.testing.assert_allclose(affine.controls(np.ones((1, ACTION_SIZE)))[0, 6:], 1.0)
    np.testing.assert_allclose(affine.controls(-np.ones((1, ACTION_SIZE)))[0, 6:], 0.0)


def test_same_seed_same_trajectory():
    runs = []
    for _ in range(2):
        env = myodex.make_env("mouse-lift", init_qpos_noise=0.02)
        obs, _ = env.reset(seed=7)
        trace = [obs]
        for a in _random_actions(0, 15, 1)[:, 0]:
            obs, _, terminated, truncated, _ = env.step(a)
            trace.append(obs)
            if terminated or truncated:
                break
        runs.append(np.array(trace))
    assert len(runs[0]) > 3
    np.testing.assert_array_equal(runs[0], runs[1])
    other = myodex.make_env("mouse-lift", init_qpos_noise=0.02)
    assert not np.array_equal(other.reset(seed=8)[0], runs[0][0])


def test_batched_env_equals_single_envs_step_for_step():
    tasks = ["mouse-lift", "airplane-fly1"]
    vec = myodex.make_vec_env(tasks, 4, seed=3)
    assert [t.name for t in vec.env_tasks] == ["mouse-lift", "mouse-lift", "airplane-fly1", "airplane-fly1"]
    dones = assert_batched_equals_single(vec, 0.2 * _random_actions(1, 10, 4), "myodex/{task}-v0", seed=3)
    assert not dones.any()


def test_reward_terms_on_constructed_cases():
    config = RewardConfig(tracking_scale=2.0, position_sharpness=50.0, orientation_sharpness=1.0, lift_scale=3.0,
                          effort_scale=0.5)
    terms = reward_terms(
        config,
        position_error=np.array([0.0, 0.01, 0.0]),
        orientation_error=np.array([0.0, 0.0, 0.5]),
        object_height=np.array([0.05, 0.05, 0.0]),
        target_height=np.array([0.05, 0.0, 0.05]),
        lift_threshold=np.array([0.02, 0.02, 0.02]),
        muscle_activation=np.array([np.zeros(39), np.ones(39), np.full(39, 0.5)]),
    )
    np.testing.assert_allclose(terms["tracking"], [2.0, 2.0 * np.exp(-0.5), 2.0 * np.exp(-0.5)])
    np.testing.assert_allclose(terms["lift"], [3.0, 0.0, 0.0])  # lifted only when object and target are up
    np.testing.assert_allclose(terms["effort"], [0.0, -0.5, -0.25])


def test_kinematic_playback_is_perfect_and_runs_full_reference():
    env = myodex.make_env("airplane-fly1")
    env.reset()
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step_kinematic()
        steps += 1
        if terminated or truncated:
            break
    metrics = info["episode_metrics"]
    assert truncated and not terminated and steps == env.horizon == 99
    assert metrics["success"] == 1.0 and metrics["solved"]
    assert metrics["object_error"] < 1e-9 and metrics["orientation_error"] < 1e-6


def test_early_termination_counts_remaining_steps_as_failures():
    env = myodex.make_env("mouse-lift")
    env.reset()
    for _ in range(3):
        env.step_kinematic()  # three perfect steps
    env.batch.backend.qpos[0, 29:32] += np.array([0.0, 0.0, 0.5])  # object 50 cm off its target
    _, reward, terminated, truncated, info = env.step_kinematic()
    # the kinematic step re-places the object, so push it again and take a physics step instead
    assert not terminated
    env.batch.backend.qpos[0, 29:32] += np.array([0.0, 0.0, 0.5])
    _, reward, terminated, truncated, info = env.step(np.zeros(ACTION_SIZE))
    metrics = info["episode_metrics"]
    assert terminated and not truncated
    assert metrics["success"] == pytest.approx(4 / env.horizon)
    assert metrics["object_error"] > 0.05 and not metrics["solved"]


def test_hand_far_from_object_terminates():
    env = myodex.make_env("mouse-lift")
    env.reset()
    env.batch.backend.qpos[0, 1] = -0.3  # shoulder pulled back: wrist leaves the object
    env.batch.backend.qpos[0, 29:32] = get_task("mouse-lift").reference.object_pos[1]
    _, _, terminated, _, info = env.step(np.zeros(ACTION_SIZE))
    assert terminated and not info["physics_failure"]


def test_physics_blowup_is_contained_and_env_resets():
    vec = myodex.make_vec_env("mouse-lift", 3)
    vec.reset()
    vec.step(np.zeros((3, ACTION_SIZE)))
    vec.batch.backend.qvel[1, :] = 1e12  # explodes inside MuJoCo (warning, state frozen)
    vec.batch.backend.qpos[2, 5] = np.nan
    obs, reward, done, infos = vec.step(np.zeros((3, ACTION_SIZE)))
    assert done.tolist() == [False, True, True]
    for i in (1, 2):
        assert infos[i]["physics_failure"] and np.isfinite(infos[i]["terminal_observation"]).all()
        assert reward[i] == 0.0 and infos[i]["episode_metrics"]["success"] <= 2 / get_task("mouse-lift").horizon
    assert np.isfinite(obs).all() and vec.batch.step_count.tolist() == [2, 0, 0]
    obs, *_ = vec.step(np.zeros((3, ACTION_SIZE)))
    assert np.isfinite(obs).all()


def test_vec_env_autoreset_reports_metrics_at_horizon():
    vec = myodex.make_vec_env("cylindersmall-lift", 2, effort_scale=0.0)
    vec.reset()
    horizon = get_task("cylindersmall-lift").horizon
    for step in range(horizon):
        result = vec.batch.step_kinematic()
    metrics = vec.batch.episode_metrics(0)
    assert result.truncated.all() and metrics["episode_length"] == horizon and metrics["success"] == 1.0
    assert metrics["reward/effort"] == 0.0 and metrics["reward/tracking"] == pytest.approx(horizon)


def test_approach_reset_ends_at_pregrasp_with_settled_object():
    plain = TrackingBatch([get_task("mouse-lift")] * 2)
    approach = TrackingBatch([get_task("mouse-lift")] * 2, EnvConfig(reset="approach", approach_steps=10))
    qpos = approach.backend.qpos
    np.testing.assert_allclose(qpos[:, :29], plain._init_qpos[:, :29])  # hand exactly at the pre-grasp
    assert (approach.backend.time == 0).all() and (approach.backend.qvel[:, :29] == 0).all()
    moved = np.linalg.norm(qpos[:, 29:32] - plain._init_qpos[:, 29:32], axis=1)
    assert (moved > 1e-5).all() and (moved < 0.01).all()  # the object settled physically, it did not fly off
    assert not np.array_equal(qpos, plain.backend.qpos)
    np.testing.assert_array_equal(qpos[0], qpos[1])  # deterministic
    approach.reset(np.array([1]))
    np.testing.assert_array_equal(approach.backend.qpos[1], qpos[0])


def test_lift_metrics_tell_lifting_from_holding_still():
    """Kinematic playback follows the reference lift exactly; holding still never lifts."""
    task = get_task("duck-lift")
    ref_height = task.reference.object_pose_at(np.arange(1, task.horizon + 1) * 0.02)[0][:, 2] - task.reference.init_object_pos[2]
    played = TrackingBatch([task])
    while True:
        result = played.step_kinematic()
        if result.truncated[0] or result.terminated[0]:
            break
    metrics = played.episode_metrics(0)
    assert metrics["max_lift"] == pytest.approx(ref_height.max(), abs=1e-9)
    assert metrics["steps_off_table"] == int((ref_height >= 0.01).sum()) > 0
    assert metrics["lifted_success"] == 1.0
    still = TrackingBatch([task])
    for _ in range(task.horizon):
        result = still.step(np.zeros((1, ACTION_SIZE)))
        if result.terminated[0]:
            break
    metrics = still.episode_metrics(0)
    assert metrics["max_lift"] < 0.01 and metrics["steps_off_table"] == 0 and metrics["lifted_success"] == 0.0
    flat = TrackingBatch([get_task("train-play1")], EnvConfig(reward=RewardConfig(lift_height=10.0)))
    assert np.isnan(flat.episode_metrics(0)["lifted_success"])  # the reference never lifts 10 m


def test_table_contact_sensor_tells_resting_from_lifted_and_gates_the_lift_bonus_on_request():
    task = get_task("stamp-stamp1")  # its trained policy tips the stamp 28-63 degrees: origin up to 2.6 cm up, on the table
    batch = TrackingBatch([task] * 2, EnvConfig())
    assert not batch.on_table().any()  # after a reset nothing is simulated yet
    batch.backend.qpos[1, batch._object_qpos.start + 2] += 0.3  # the second stamp 30 cm up, falling freely
    batch.step(np.zeros((2, batch.action_size)))
    assert batch.on_table().tolist() == [True, False]
    assert batch._stats["off_table_steps"].tolist() == [0, 1]
    batch.step_kinematic()  # nothing simulated: no contact, the height decides
    assert not batch.on_table().any()
    lifted, on_table = np.array([0.05, 0.05]), np.array([True, False])  # both 5 cm up, the first standing on an edge
    args = dict(position_error=np.zeros(2), orientation_error=np.zeros(2), object_height=lifted,
                target_height=np.full(2, 0.1), lift_threshold=np.full(2, 0.02), muscle_activation=np.zeros((2, 39)),
                object_on_table=on_table)
    assert reward_terms(RewardConfig(), **args)["lift"].tolist() == [1.0, 1.0]  # the paper's: height alone
    assert reward_terms(RewardConfig(lift_off_table=True), **args)["lift"].tolist() == [0.0, 1.0]


def test_shaping_terms_weighted_in_one_place():
    config = RewardConfig(lifted_tracking_scale=2.0, proximity_scale=0.5, proximity_sharpness=40.0,
                          hand_pose_scale=3.0, hand_pose_sharpness=5.0, coarse_tracking_scale=1.5,
                          coarse_hand_pose_scale=0.5, coarse_hand_pose_sharpness=1.0, grasp_pose_scale=0.25,
                          grasp_pose_sharpness=2.0)
    assert config.scales()["hand_pose"] == 3.0 and set(config.scales()) == {
        "tracking", "lift", "effort", "lifted_tracking", "proximity", "hand_pose", "coarse_tracking", "coarse_hand_pose",
        "grip", "grasp_pose"}
    terms = reward_terms(
        config, position_error=np.array([0.0, 0.1]), orientation_error=np.zeros(2),
        object_height=np.zeros(2), target_height=np.array([0.05, 0.0]), lift_threshold=np.full(2, 0.02),
        muscle_activation=np.zeros((2, 39)), hand_object_distance=np.array([0.0, 0.05]),
        hand_pose_error=np.array([0.0, 0.2]), hand_distance=np.array([0.0, 3.0]), grasp_distance=np.array([0.0, 0.5]),
    )
    np.testing.assert_allclose(terms["lifted_tracking"], [2.0, 0.0])  # only where the reference is up
    np.testing.assert_allclose(terms["coarse_tracking"], [1.5, 1.5 * np.exp(-1.0)])  # 10 cm off: still 0.37
    assert terms["tracking"][1] < 0.01  # where the paper's term is ~0
    np.testing.assert_allclose(terms["proximity"], [0.5, 0.5 * np.exp(-2.0)])
    np.testing.assert_allclose(terms["hand_pose"], [3.0, 3.0 * np.exp(-1.0)])
    np.testing.assert_allclose(terms["coarse_hand_pose"], [0.5, 0.5 * np.exp(-3.0)])  # 3 rad off: still 0.05
    np.testing.assert_allclose(terms["grasp_pose"], [0.25, 0.25 * np.exp(-1.0)])
    off = reward_terms(RewardConfig(), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.full(2, 0.02),
                       np.zeros((2, 39)))  # shaping off: no inputs needed
    assert not off["hand_pose"].any() and not off["proximity"].any() and not off["grasp_pose"].any()


def test_hand_pose_term_rewards_following_the_demonstrated_hand():
    task = get_task("duck-lift")
    batch = TrackingBatch([task], EnvConfig(reward=RewardConfig(hand_pose_scale=1.0)))
    batch.backend.qpos[0, :29] = task.reference.hand_qpos_at(0.02)  # where the demonstration is at step 1
    result = batch.step_kinematic()
    assert result.terms["hand_pose"][0] == pytest.approx(1.0, abs=1e-6)


def test_coarse_hand_pose_term_aims_at_the_reachable_demonstrated_hand():
    task = get_task("stamp-stamp1")
    batch = TrackingBatch([task] * 3, EnvConfig(reward=RewardConfig(hand_pose_scale=1.0, coarse_hand_pose_scale=1.0)))
    step = 40  # a scored frame where the demonstrated hand leaves its joint ranges
    demonstrated = task.reference.hand_qpos_at(step * 0.02)
    reachable = np.clip(demonstrated, *batch._hand_range.T)
    assert np.linalg.norm((demonstrated - reachable)[6:]) > 0.1
    batch.step_count[:] = step - 1
    batch.backend.qpos[:, :29] = [demonstrated, reachable, reachable]
    batch.backend.qpos[2, :6] += 0.05  # the arm elsewhere: the term measures the hand's joints only
    terms = batch.step_kinematic().terms
    np.testing.assert_allclose(terms["coarse_hand_pose"][1:], 1.0, atol=1e-6)
    assert terms["coarse_hand_pose"][0] < 0.95 and terms["hand_pose"][0] == pytest.approx(1.0, abs=1e-6)
    pregrasp = TrackingBatch([task], EnvConfig(reward=RewardConfig(coarse_hand_pose_scale=1.0)))
    pregrasp.step_count[:] = step - 1
    assert 0.01 < pregrasp.step_kinematic().terms["coarse_hand_pose"][0] < 0.2  # the grasp ~3 rad away, still paid


@pytest.mark.parametrize("robot", ["myohand", "adroit"])
def test_grasp_pose_term_aims_at_the_synthesised_grasp_of_the_hand(robot):
    from myodex.env.grasp_synthesis import synthesised_grasp

    task = get_task("stamp-stamp1")  # its synthesised grasps are searched by the grasp-synthesis tests too (cached)
    config = EnvConfig(robot=robot, reward=RewardConfig(grasp_pose_scale=2.0, grasp_pose_sharpness=1.5))
    batch = TrackingBatch([task] * 3, config)
    grasp = synthesised_grasp(task.name, config.physics, config.pregrasp, robot)[0]
    arm, dofs = batch.robot.arm_dofs, batch.robot.robot_dofs
    pregrasp = batch.backend.qpos[1, :dofs].copy()
    batch.backend.qpos[[0, 2], :dofs] = grasp[:dofs]
    batch.backend.qpos[2, :arm] = pregrasp[:arm]  # the arm elsewhere: the term measures the hand's joints only
    terms = batch.step_kinematic().terms
    np.testing.assert_allclose(terms["grasp_pose"][[0, 2]], 2.0, atol=1e-9)
    distance = np.linalg.norm((pregrasp - grasp[:dofs])[arm:])
    assert distance > 0.3 and terms["grasp_pose"][1] == pytest.approx(2.0 * np.exp(-1.5 * distance))
    assert not TrackingBatch([task], EnvConfig(robot=robot)).step_kinematic().terms["grasp_pose"].any()  # off by default


@pytest.mark.parametrize("robot", ["myohand", "adroit"])
def test_grip_term_counts_thumb_finger_opposition_from_contact_sensors(robot):
    task = get_task("mug-drink3")  # the MyoHand's pre-grasp has the thumb on the mug
    # the MyoHand from the demonstrated states (reference-state init); the Adroit from its pre-grasp
    config = EnvConfig(robot=robot, reward=RewardConfig(grip_scale=2.0), reference_init=1.0 if robot == "myohand" else 0.0)
    batch = TrackingBatch([task] * 4, config, seed=0)
    assert batch.grip().tolist() == [0.0] * 4  # after a reset nothing has touched yet
    thumb, *fingers = batch._grip_columns
    batch.backend.sensordata[:] = 0.0
    batch.backend.sensordata[0, fingers] = 3  # fingers without the thumb: no opposition
    batch.backend.sensordata[1, [thumb, fingers[0]]] = 1  # thumb and one finger: half
    batch.backend.sensordata[2, [thumb, *fingers[:3]]] = 2  # thumb and three fingers: full
    assert batch.grip().tolist() == [0.0, 0.5, 1.0, 0.0]
    touched = []
    for _ in range(10):  # on the demonstrated grasp, the digits touch the mug
        result = batch.step(np.zeros((4, batch.action_size)))
        np.testing.assert_allclose(result.terms["grip"], 2.0 * batch.grip())
        touched.append(batch.backend.sensordata[:, batch._grip_columns] > 0)
    if robot == "myohand":
        assert np.mean(touched) > 0.3 and np.mean([t[:, 0] for t in touched]) > 0.5
    batch.backend.qpos[:, batch._object_qpos.start] += 1.0  # the mug 1 m away: no contact at all
    batch.step(np.zeros((4, batch.action_size)))
    assert not batch.backend.sensordata[:, batch._grip_columns].any() and not batch.grip().any()
    assert not batch.step_kinematic().terms["grip"].any()  # nothing simulated, nothing touches


def test_grasp_init_starts_at_t0_part_of_the_way_to_the_demonstrated_grasp():
    from myodex.env.muscle_hold import grasp_start_levels, grasp_starts

    task = get_task("stamp-stamp1")
    starts = grasp_starts(task.name, EnvConfig().physics, "repaired")
    pregrasp = TrackingBatch([task], EnvConfig())._init_qpos[0]
    assert starts.shape == (len(grasp_start_levels(4)), pregrasp.size)
    to_grasp = [np.linalg.norm((posture - starts[-1])[:29]) for posture in (pregrasp, *starts)]
    assert all(a > b for a, b in zip(to_grasp, to_grasp[1:])) and to_grasp[0] > 1.0  # each level nearer the grasp
    np.testing.assert_allclose(starts[:, 29:], np.broadcast_to(pregrasp[29:], starts[:, 29:].shape))  # object at rest
    batch = TrackingBatch([task] * 8, EnvConfig(grasp_init=1.0), seed=0)
    assert not batch.step_count.any()
    nearest = np.array([np.linalg.norm(starts - qpos, axis=1).min() for qpos in batch.backend.qpos])
    assert nearest.max() < 1e-9 and len({tuple(q) for q in batch.backend.qpos.round(9)}) > 1
    mixed = TrackingBatch([task] * 64, EnvConfig(reference_init=0.5, grasp_init=0.25), seed=1)
    at_zero = mixed.step_count == 0
    near = np.array([np.linalg.norm(starts - q, axis=1).min() < 1e-9 for q in mixed.backend.qpos])
    assert 0.3 < 1 - at_zero.mean() < 0.7 and 0.1 < near.mean() < 0.4 and not (near & ~at_zero).any()
    kinds = [mixed.episode_metrics(i)["start"] for i in range(64)]  # what the training monitor splits by
    expected = np.where(near, "grasp", np.where(at_zero, "pregrasp", "reference"))
    assert [kind.split("-")[0] for kind in kinds] == expected.tolist()
    for kind, qpos in zip(kinds, mixed.backend.qpos):  # a grasp start names its level
        if kind.startswith("grasp-"):
            level = grasp_start_levels(4).index(float(kind.split("-")[1]))
            assert np.linalg.norm(starts[level] - qpos) < 1e-9
    assert EnvConfig(reference_init=0.5, grasp_init=0.25).for_evaluation().grasp_init == 0.0
    halves = grasp_starts(task.name, EnvConfig().physics, "repaired", levels=2)  # --env grasp_levels=2
    np.testing.assert_allclose(halves, starts[[1, 3]])  # 1/2 and all of the way: the same postures as with 4
    assert TrackingBatch([task], EnvConfig(grasp_init=1.0, grasp_levels=2)).start_kinds[2:4] == ("grasp-0.50", "grasp-1.00")
    with pytest.raises(ValueError, match="grasp_levels"):
        EnvConfig(grasp_levels=0)
    with pytest.raises(ValueError, match="grasp_init"):
        EnvConfig(reference_init=0.8, grasp_init=0.3)


def test_synthesised_grasp_holds_the_stamp_where_the_demonstrated_one_touches_nothing():
    from myodex import physics
    from myodex.env.grasp_synthesis import GraspCost
    from myodex.env.muscle_hold import grasp_starts
    from myodex.robots import get_robot

    task, config = get_task("stamp-stamp1"), EnvConfig(grasp_init=1.0, grasp_target="synthesised")
    model = physics.load_model(task.object, config.physics)
    demonstrated = grasp_starts(task.name, config.physics, config.pregrasp)
    synthesised = grasp_starts(task.name, config.physics, config.pregrasp, "synthesised")
    cost = GraspCost(model, demonstrated[-1], model.body(task.object).id, get_robot("myohand"))
    _, as_demonstrated = cost(demonstrated[-1][:29])
    assert as_demonstrated["thumb_mm"] > 10  # clipped into the joint ranges, the thumb is off the stamp
    _, grasp = cost(synthesised[-1][:29])  # repaired out of the object, as training starts there
    assert grasp["thumb_mm"] < 2.0 and max(grasp["fingers_mm"].values()) < 2.5 and grasp["penetration_mm"] == 0
    assert max(grasp["thumb_finger_cosine"]) < -0.5  # thumb and fingers on opposite sides of the knob
    low, high = model.jnt_range[:29].T
    assert ((synthesised[:, :29] >= low - 1e-9) & (synthesised[:, :29] <= high + 1e-9)).all()
    np.testing.assert_allclose(synthesised[:, 29:], np.broadcast_to(demonstrated[-1, 29:], synthesised[:, 29:].shape))
    batch = TrackingBatch([task] * 4, config, seed=0)
    assert max(np.linalg.norm(synthesised - q, axis=1).min() for q in batch.backend.qpos) < 1e-9
    with pytest.raises(ValueError, match="grasp_target"):
        EnvConfig(grasp_target="planned")


def test_v2_grasp_synthesis_grasps_the_cup_from_opposite_sides():
    from myodex import physics
    from myodex.env.grasp_synthesis import GraspCost, synthesised_grasp
    from myodex.env.muscle_hold import robot_start
    from myodex.robots import get_robot

    task, config = get_task("cup-drink1"), EnvConfig()
    model = physics.load_model(task.object, config.physics)
    cost = GraspCost(model, robot_start(task.name, config.physics, config.pregrasp), model.body(task.object).id,
                     get_robot("myohand"), "v2")
    v1 = synthesised_grasp(task.name, config.physics, config.pregrasp)[0]
    assert max(cost(v1[:29])[1]["thumb_finger_cosine"]) > -0.5  # by the surface normals v1's digits barely oppose
    v2, parts = synthesised_grasp(task.name, config.physics, config.pregrasp, version="v2")
    assert parts["thumb_mm"] < 2.0 and max(parts["fingers_mm"].values()) < 2.5 and parts["penetration_mm"] == 0
    assert max(parts["thumb_finger_cosine"]) < -0.5  # squeezed between surfaces that face away from each other
    assert EnvConfig().grasp_synthesis == "v1"  # runs from before the option resume with their starts


def test_v3_grasp_synthesis_keeps_the_arm_at_the_pregrasp_at_every_start_level(monkeypatch):
    """v1/v2 move the arm too, so their near-grasp starts displace it from where action 0 holds it; v3 searches the
    hand alone. A short search (the property holds for any search length) keeps this test fast; the caches are
    cleared so that no other test sees its grasps."""
    from myodex.env import grasp_synthesis
    from myodex.env.muscle_hold import grasp_starts, robot_start

    monkeypatch.setitem(grasp_synthesis.SEARCH, "iterations", 3)
    monkeypatch.setitem(grasp_synthesis.SEARCH, "population", 16)
    task, config = get_task("duck-lift"), EnvConfig()
    pregrasp = robot_start(task.name, config.physics, config.pregrasp)
    try:
        for cache in (grasp_synthesis.synthesised_grasp, grasp_starts):
            cache.cache_clear()
        v2 = grasp_synthesis.synthesised_grasp(task.name, config.physics, config.pregrasp, version="v2")[0]
        v3, parts = grasp_synthesis.synthesised_grasp(task.name, config.physics, config.pregrasp, version="v3")
        assert np.abs(v2[:6] - pregrasp[:6]).max() > 0.005  # v2 starts from the demonstrated arm and moves it
        np.testing.assert_array_equal(v3[:6], pregrasp[:6])
        assert np.linalg.norm((v3 - pregrasp)[6:29]) > 0.3 and "thumb_finger_cosine" in parts  # the hand does move
        levels = grasp_starts(task.name, config.physics, config.pregrasp, "synthesised", levels=4, synthesis="v3")
        np.testing.assert_array_equal(levels[:, :6], np.broadcast_to(pregrasp[:6], (4, 6)))
    finally:
        for cache in (grasp_synthesis.synthesised_grasp, grasp_starts):
            cache.cache_clear()
    with pytest.raises(ValueError, match="'v6'"):
        EnvConfig(grasp_synthesis="v7")


def test_v4_grasp_synthesis_counts_an_undefined_surface_normal_as_no_opposition():
    """v2's mouse-lift grasp puts the thumb 0.008 mm from the mouse, where MuJoCo's nearest points coincide and
    give no normal: v2 scores that as perpendicular (cosine 0), v4 as a same-side pair, so its search leaves it."""
    from myodex import physics
    from myodex.env.grasp_synthesis import GraspCost, synthesised_grasp
    from myodex.env.muscle_hold import robot_start
    from myodex.robots import get_robot

    task, config = get_task("mouse-lift"), EnvConfig()
    model = physics.load_model(task.object, config.physics)
    start = robot_start(task.name, config.physics, config.pregrasp)
    v2_grasp, v2_parts = synthesised_grasp(task.name, config.physics, config.pregrasp, version="v2")
    assert v2_parts["thumb_mm"] < 0.01 and v2_parts["thumb_finger_cosine"] == [0.0, 0.0]
    costs = {v: GraspCost(model, start, model.body(task.object).id, get_robot("myohand"), v)(v2_grasp[:29])
             for v in ("v2", "v4")}
    assert costs["v4"][1]["thumb_finger_cosine"] == [1.0, 1.0]
    assert costs["v4"][0] == pytest.approx(costs["v2"][0] + 1.0)  # (1 + 1) / 2 per finger instead of (1 + 0) / 2
    v4_grasp, v4_parts = synthesised_grasp(task.name, config.physics, config.pregrasp, version="v4")
    assert min(abs(v4_parts["thumb_mm"]), *map(abs, v4_parts["fingers_mm"].values())) > 0.01  # out of the hole
    # ... where no grasp it finds from seed 0 opposes: v5 searches on from seed 1 and keeps the opposed, cheaper grasp
    assert sum(v4_parts["thumb_finger_cosine"]) > 0
    v5_grasp, v5_parts = synthesised_grasp(task.name, config.physics, config.pregrasp, version="v5")
    assert sum(v5_parts["thumb_finger_cosine"]) < -0.5 and v5_parts["cost"] < v4_parts["cost"] - 0.5
    seed_1 = synthesised_grasp(task.name, config.physics, config.pregrasp, seed=1, version="v4")[0]
    np.testing.assert_array_equal(v5_grasp, seed_1)


def test_v5_grasp_synthesis_is_v4_wherever_the_first_grasp_opposes():
    """The default recipe's runs before v5 (the panel, on v2 = v4 postures) stand: an opposed grasp is not searched again."""
    from myodex.env.grasp_synthesis import synthesised_grasp

    config = EnvConfig()
    v4_grasp, v4_parts = synthesised_grasp("duck-lift", config.physics, config.pregrasp, version="v4")
    assert sum(v4_parts["thumb_finger_cosine"]) < 0
    np.testing.assert_array_equal(synthesised_grasp("duck-lift", config.physics, config.pregrasp, version="v5")[0], v4_grasp)


def test_frontier_curriculum_moves_the_grasp_starts_toward_the_pregrasp_as_levels_are_mastered():
    from myodex.env.tracking import CURRICULUM_RATE, CURRICULUM_SPREAD, GraspCurriculum

    curriculum = GraspCurriculum(num_tasks=1, levels=10)
    rng = np.random.default_rng(0)
    assert curriculum.frontier(0) == 9  # nothing mastered: the full grasp
    draws = np.array([curriculum.draw(0, rng) for _ in range(2000)])
    assert 0.75 < np.mean(draws >= 7) < 0.9  # the window below the frontier, plus the uniform spread
    for _ in range(20):
        curriculum.record(0, 5, 1.0)  # lifts from half of the way
        curriculum.record(0, 3, 0.1)
    assert curriculum.frontier(0) == 5
    draws = np.array([curriculum.draw(0, rng) for _ in range(2000)])
    assert np.mean((draws >= 3) & (draws <= 5)) > 1 - CURRICULUM_SPREAD
    curriculum.record(0, 2, 1.0)
    assert curriculum.competence[0, 2] == pytest.approx(CURRICULUM_RATE) and curriculum.frontier(0) == 5

    # In the batch: finished episodes from a grasp level add to that level (kinematic playback carries the
    # object along its reference, off the table on every lifted frame: competence 1)
    task = get_task("stamp-stamp1")
    config = EnvConfig(grasp_init=1.0, grasp_target="synthesised", grasp_levels=10, grasp_schedule="frontier")
    batch = TrackingBatch([task] * 8, config, seed=0)
    first = np.array([batch.start_kinds.index(batch.episode_metrics(i)["start"]) - 2 for i in range(8)])
    assert np.mean(first >= 7) >= 0.5
    for _ in range(task.horizon):
        result = batch.step_kinematic()
    assert result.truncated.all()
    counts = np.bincount(first, minlength=10)
    np.testing.assert_allclose(batch.curriculum.competence[0], 1 - (1 - CURRICULUM_RATE) ** counts)
    assert batch.grasp_frontier() == {task.name: 1.0}  # one episode per level masters none yet
    uniform = TrackingBatch([task] * 8, EnvConfig(grasp_init=1.0, grasp_target="synthesised", grasp_levels=10), seed=0)
    for _ in range(task.horizon):
        uniform.step_kinematic()
    assert not uniform.curriculum.competence.any()  # only the frontier schedule keeps score
    with pytest.raises(ValueError, match="grasp_schedule"):
        EnvConfig(grasp_schedule="adaptive")


def test_held_init_restarts_from_states_where_an_episode_held_the_object_up():
    from myodex.env.tracking import HELD_STATES_PER_TASK

    task = get_task("duck-lift")
    batch = TrackingBatch([task] * 3, EnvConfig(held_init=1.0), seed=0)
    assert not batch.step_count.any()  # nothing held yet: pre-grasp starts
    lifted_steps = []
    for _ in range(task.horizon - 1):  # the duck carried exactly along its reference
        result = batch.step_kinematic()
        if result.terms["lift"].any():
            lifted_steps.append(batch.step_count[0])
    assert batch._held.count(0) == min(3 * len(lifted_steps), HELD_STATES_PER_TASK) > 0
    saved = batch.backend.state.copy()
    batch.reset(np.arange(3))
    assert set(batch.step_count) <= set(lifted_steps)  # each at a step where the duck was held up
    assert {batch.episode_metrics(i)["start"] for i in range(3)} == {"held"}
    for i, step in enumerate(batch.step_count):  # at exactly the state that step had
        target, _ = batch.target_pose(np.array([step]))
        np.testing.assert_allclose(batch.geometry().object_pos[i], target[0], atol=1e-9)
    np.testing.assert_allclose(batch.backend.time, batch.step_count * 0.02)  # its clock too, not the last state's
    assert not batch.backend.sensordata.any() and not np.allclose(saved[:, 0], batch.backend.time)
    plain = TrackingBatch([task], EnvConfig(), seed=0)
    for _ in range(40):
        plain.step_kinematic()
    assert plain._held.count(0) == 0  # off by default: nothing stored
    tipped = TrackingBatch([task], EnvConfig(held_init=1.0), seed=0)
    tipped.on_table = lambda: np.ones(1, dtype=bool)  # as a duck tipped onto its side, up but on the table
    for _ in range(task.horizon - 1):
        tipped.step_kinematic()
    assert tipped._held.count(0) == 0  # an object on the table is not held, however high its origin
    assert EnvConfig(held_init=0.5).for_evaluation().held_init == 0.0
    with pytest.raises(ValueError, match="held_init"):
        EnvConfig(reference_init=0.5, held_init=0.6)


def test_training_fail_distance_keeps_an_unlifted_episode_going_and_evaluation_drops_it():
    task = get_task("cup-drink1")  # the reference cup is 25 cm up by step ~22 of 99

    def ends(config: EnvConfig) -> tuple[int, bool]:
        batch = TrackingBatch([task], config, seed=0)
        for step in range(1, task.horizon + 1):
            result = batch.step(np.zeros((1, batch.action_size)))  # holds the cup on the table
            if result.terminated[0] or result.truncated[0]:
                return step, bool(result.terminated[0])
        raise AssertionError("the episode did not end at its horizon")

    step, lost = ends(EnvConfig())
    assert lost and 15 < step < 35  # the paper's rule: the object is 25 cm from its target
    assert ends(EnvConfig(training_fail_distance=2.0)) == (task.horizon, False)
    assert ends(EnvConfig(training_fail_distance=0.1))[0] < step
    assert EnvConfig(training_fail_distance=2.0).for_evaluation().training_fail_distance is None
    with pytest.raises(ValueError, match="training_fail_distance"):
        EnvConfig(training_fail_distance=0.0)


def test_reference_state_initialisation_starts_on_the_reference():
    task = get_task("duck-lift")
    batch = TrackingBatch([task] * 6, EnvConfig(reference_init=1.0), seed=3)
    steps = batch.step_count.copy()
    assert np.all((steps >= 1) & (steps < task.horizon)) and len(set(steps)) > 1
    object_pos, *_ = batch.geometry()
    target, _ = batch.target_pose(steps)
    np.testing.assert_allclose(object_pos, target, atol=1e-9)
    hand = np.clip(task.reference.hand_qpos_at(steps * 0.02), *batch._hand_range.T)
    np.testing.assert_allclose(batch.backend.qpos[:, :29], hand, atol=1e-9)
    plain = TrackingBatch([task] * 2, EnvConfig(reference_init=0.0))
    assert not plain.step_count.any()
    with pytest.raises(ValueError, match="reference_init"):
        EnvConfig(reference_init=1.5)


def test_repaired_reference_states_start_out_of_the_object():
    """The demonstrated hand sits up to ~2 cm inside the duck on lifted frames; repaired, every start is out of
    the object and the table, on the same steps, with the object still on its reference pose."""
    from myodex import physics as scene
    from myodex.env.muscle_hold import PENETRATION_TOLERANCE
    from myodex.env.retarget import max_penetration

    task = get_task("duck-lift")
    model = scene.load_model(task.object, EnvConfig().physics)
    batches = {posture: TrackingBatch([task] * 12, EnvConfig(reference_init=1.0, reference_posture=posture), seed=4)
               for posture in ("clipped", "repaired")}
    clipped, repaired = batches["clipped"], batches["repaired"]
    np.testing.assert_array_equal(clipped.step_count, repaired.step_count)
    depth = {p: np.array([max_penetration(model, q) for q in b.backend.qpos]) for p, b in batches.items()}
    assert depth["clipped"].max() > 0.005
    assert depth["repaired"].max() <= PENETRATION_TOLERANCE + 1e-4
    target, _ = repaired.target_pose(repaired.step_count)
    np.testing.assert_allclose(repaired.geometry()[0], target, atol=2e-3)  # at most raised out of the table
    moved = np.abs(repaired.backend.qpos[:, :29] - clipped.backend.qpos[:, :29]).max(axis=1)
    assert moved.max() < 0.3 and moved.max() > 0.01  # nearby postures, not the clipped ones
    with pytest.raises(ValueError, match="reference_posture must be 'clipped' or 'repaired'"):
        EnvConfig(reference_posture="fixed")

def test_finer_shoulder_scale_and_observed_activations():
    task = get_task("mouse-lift")
    action = np.zeros((1, ACTION_SIZE))
    action[0, 3] = 1.0
    full = TrackingBatch([task]).controls(action)[0, 3]
    quarter = TrackingBatch([task], EnvConfig(arm_action_scale=0.25)).controls(action)[0, 3]
    pregrasp = TrackingBatch([task])._init_qpos[0, 3]
    assert quarter - pregrasp == pytest.approx(0.25 * (full - pregrasp))
    seen = TrackingBatch([task], EnvConfig(observe_activations=True))
    result = seen.step(np.ones((1, ACTION_SIZE)))
    sl = seen.layout.slices["muscle_activation"]
    assert seen.layout.size == TrackingBatch([task]).layout.size + 39
    np.testing.assert_allclose(result.observation[0, sl], seen.backend.act[0, -39:], atol=1e-6)
    assert result.observation[0, sl].min() > 0.1  # excited muscles activate


def test_repaired_pregrasp_and_muscle_hold_keep_the_start_still():
    """Shipped pre-grasps violate joint limits and penetrate the object, and action 0 folds the hand;
    the repaired pre-grasp with the static-optimisation hold keeps hand and object nearly still."""
    tasks = [get_task(n) for n in ("duck-lift", "mug-drink3", "mouse-lift")]
    moved = {}
    for muscle_action, pregrasp in (("sigmoid", "shipped"), ("hold", "repaired")):
        batch = TrackingBatch(tasks, EnvConfig(muscle_action=muscle_action, pregrasp=pregrasp, num_threads=1))
        hand_q, hand_range = batch.backend.qpos[:, 6:29], batch._hand_range[6:]
        inside = (hand_q >= hand_range[:, 0] - 1e-9) & (hand_q <= hand_range[:, 1] + 1e-9)
        q0, o0 = batch.backend.qpos[:, 6:29].copy(), batch.geometry()[0].copy()
        for _ in range(10):
            batch.step(np.zeros((3, ACTION_SIZE)))
        moved[pregrasp] = (np.abs(batch.backend.qpos[:, 6:29] - q0).max(axis=1), np.linalg.norm(batch.geometry()[0] - o0, axis=1), inside.all())
    hand, obj, inside = moved["repaired"]
    assert inside and np.all(hand < 0.25) and np.all(obj < 0.004), (hand, obj)
    assert not moved["shipped"][2] and np.all(moved["shipped"][1] > 0.005)  # the defects being repaired
    assert moved["shipped"][0].max() > 0.5


def test_hand_only_repair_keeps_arm_and_object_and_differs_from_the_default():
    """pregrasp="repaired-hand" (the first repair): only wrist and fingers move, only out of the object."""
    from myodex.env.muscle_hold import repaired_pregrasp, shipped_pregrasp
    from myodex.physics import PhysicsConfig

    physics = PhysicsConfig()
    shipped = shipped_pregrasp("duck-lift", 35)
    hand_only = repaired_pregrasp("duck-lift", physics, "repaired-hand")
    default = repaired_pregrasp("duck-lift", physics)
    np.testing.assert_array_equal(hand_only[:6], shipped[:6])  # the arm as shipped
    np.testing.assert_array_equal(hand_only[29:], shipped[29:])  # the object as shipped
    assert 0.04 < np.abs(hand_only[6:29] - default[6:29]).max() < 0.06  # the wrist: 0.054 rad from the default
    batch = TrackingBatch([get_task("duck-lift")], EnvConfig(pregrasp="repaired-hand", muscle_action="hold", num_threads=1))
    np.testing.assert_array_equal(batch.backend.qpos[0, :35], hand_only)
    with pytest.raises(ValueError, match="'repaired', 'repaired-hand' or 'shipped'"):
        EnvConfig(pregrasp="hand")


def test_hold_action_map():
    batch = TrackingBatch([get_task("duck-lift")], EnvConfig(muscle_action="hold"))
    hold = batch._hold_excitation[0]
    np.testing.assert_allclose(batch.controls(np.zeros((1, ACTION_SIZE)))[0, 6:], hold)
    np.testing.assert_allclose(batch.controls(np.ones((1, ACTION_SIZE)))[0, 6:], 1.0)
    np.testing.assert_allclose(batch.controls(-np.ones((1, ACTION_SIZE)))[0, 6:], 0.0)
    assert hold.max() > 0.1 and hold.min() >= 0.0


def test_references_that_rest_away_from_the_start_are_moved_onto_it():
    from myodex.env.muscle_hold import last_resting_frame
    from myodex.rl.config import stored_env_config

    tasks = [get_task(name) for name in ("wineglass-toast1", "knife-lift", "duck-lift")]
    anchored, shipped = (TrackingBatch(tasks, EnvConfig(reference_anchor=a), seed=0) for a in ("start", "myosuite"))
    start = anchored._init_qpos[:, anchored._object_qpos]
    # shipped: the glass rests 37 mm inside the table (its start is raised out of it), the knife 50 mm from its
    # object_init; anchored, both references start (step 1) where the objects do, and move as they did
    gap = np.linalg.norm(start[:, :3] - shipped._target_pos[:, 1], axis=1)
    assert gap[0] > 0.03 and gap[1] > 0.03 and gap[2] < 0.005
    assert np.allclose(anchored._target_pos[:2, 1], start[:2, :3])
    assert np.allclose(np.diff(anchored._target_pos, axis=1), np.diff(shipped._target_pos, axis=1))
    assert np.array_equal(anchored._target_pos[2], shipped._target_pos[2])  # duck-lift within 5 mm: untouched
    # a moved reference is lifted 2 cm above the start it now rests at: the knife's resting frames are not "lifted"
    lift = anchored.config.reward.lift_height
    assert np.allclose(anchored._lift_threshold[:2], anchored._start_height[:2] + lift)
    assert shipped._lifted_frames[1] == tasks[1].horizon  # floating 35 mm up, every shipped frame read as lifted
    assert anchored._lifted_frames[1] <= tasks[1].horizon - 20  # the 20 resting frames are not
    assert anchored._lift_threshold[2] == shipped._lift_threshold[2]
    assert last_resting_frame(tasks[1]) == 20  # the knife's motion rests until step 20, 50 mm from object_init
    # held still at action 0, the knife tracks its resting frames only on the moved reference
    for anchor, resting in (("start", True), ("myosuite", False)):
        knife = TrackingBatch([tasks[1]], EnvConfig(reference_anchor=anchor, muscle_action="hold"), seed=0)
        for _ in range(10):
            result = knife.step(np.zeros((1, knife.action_size)))
        assert (result.position_error[0] < knife.config.success_distance) == resting, anchor
    assert stored_env_config({}).reference_anchor == "myosuite"  # runs that predate it resume as they ran
    with pytest.raises(ValueError, match="reference_anchor must be"):
        EnvConfig(reference_anchor="table")


def test_kinematic_playback_of_every_task_is_perfect():
    tasks = myodex.tasks.resolve_tasks("all")
    batch = TrackingBatch(tasks, EnvConfig(num_threads=1))
    done = np.zeros(len(tasks), dtype=bool)
    metrics = [None] * len(tasks)
    while not done.all():
        result = batch.step_kinematic()
        for i in np.flatnonzero((result.truncated | result.terminated) & ~done):
            metrics[i], done[i] = batch.episode_metrics(i), True
    assert len(tasks) == 95
    for task, m in zip(tasks, metrics):
        assert m["success"] == 1.0 and m["object_error"] < 1e-12 and m["episode_length"] == task.horizon, (task.name, m)


def test_expected_controls_under_the_policy_noise():
    """Quadrature of the action map: exact for a linear region, and the bias that zero-mean noise
    puts on small excitations under the hold map (what the noise-free mean action does not get)."""
    batch = TrackingBatch([get_task("duck-lift")], EnvConfig(muscle_action="hold"))
    mean = np.zeros((1, ACTION_SIZE))
    np.testing.assert_allclose(batch.expected_controls(mean, np.full((1, ACTION_SIZE), 1e-9)), batch.controls(mean), atol=1e-9)
    std = np.full((1, ACTION_SIZE), 0.2)
    expected = batch.expected_controls(mean, std)
    hold = batch._hold_excitation[0]
    # E[e] = h + (1 - 2h) * sigma / sqrt(2 pi) for the piecewise-affine map (no clipping at |a| <= 1 here, nearly)
    np.testing.assert_allclose(expected[0, 6:], hold + (1 - 2 * hold) * 0.2 / np.sqrt(2 * np.pi), atol=3e-3)  # quadrature over the kink
    # the shoulder map is linear up to its actuator range (two pre-grasp targets sit near a bound)
    np.testing.assert_allclose(expected[0, :6], batch.controls(mean)[0, :6], atol=0.02)
    result = batch.step_controls(expected)
    assert np.isfinite(result.observation).all()
    with pytest.raises(ValueError, match="controls must be finite"):
        batch.step_controls(np.full((1, 45), np.nan))


def test_observation_noise_of_an_env_does_not_depend_on_its_neighbours():
    config = EnvConfig(object_position_noise=0.005)
    tasks = [get_task("mouse-lift"), get_task("duck-lift")]
    alone, beside = TrackingBatch(tasks, config, seed=3), TrackingBatch(tasks, config, seed=3)
    zero = np.zeros((2, ACTION_SIZE))
    for k in range(4):
        a, b = alone.step(zero).observation.copy(), beside.step(zero).observation.copy()
        if k == 1:  # env 1 of one batch restarts: env 0's noise stream must not notice
            beside.reset(np.array([1]))
            b = beside.observe(np.array([1])).copy()
            assert not np.allclose(a[1], b[1])
        np.testing.assert_array_equal(a[0], b[0])
    fresh = TrackingBatch(tasks, config, seed=3)
    assert not np.allclose(fresh.observe()[0], fresh.observe()[0])  # a new draw on every observation


def test_rollout_runs_every_env_through_its_first_episode_in_lock_step():
    from myodex.env.rollout import rollout

    tasks = [get_task("mouse-lift"), get_task("airplane-fly1")]
    batch = TrackingBatch(tasks, EnvConfig(), seed=0)
    horizons = batch.horizon.copy()
    assert horizons[0] != horizons[1]
    steps = list(rollout(batch, lambda _: batch.step_kinematic()))
    assert len(steps) == horizons.max()
    short = int(np.argmin(horizons))
    assert [k + 1 for k, s in enumerate(steps) if short in s.ended] == [horizons[short]]
    assert steps[horizons[short] - 1].first_episode[short] and not steps[horizons[short]].first_episode[short]
    assert steps[horizons[short]].observation[short].tolist() != steps[horizons[short] - 1].observation[short].tolist()
    assert batch.episode_metrics(1 - short)["success"] == 1.0  # the last env's finished episode, not yet reset
    batch.reset(np.arange(2))  # a finished batch is not reset by the rollout that finished it
    assert len(list(rollout(batch, lambda _: batch.step_kinematic(), steps=7))) == 7


def test_lift_curriculum_lightens_only_its_own_batch():
    """object_weight < 1 lightens the object by gravity compensation on the batch's own model copies:
    a duck released 5 cm up floats at weight 0, falls at weight 1, and the shared scene is untouched."""
    config = EnvConfig(object_weight=0.5, object_weight_samples=1000)
    assert config.object_weight_at(0) == 0.5 and config.object_weight_at(500) == 0.75
    assert config.object_weight_at(10_000) == 1.0 and EnvConfig(object_weight=0.3).object_weight_at(10**9) == 0.3
    with pytest.raises(ValueError, match="object_weight is a fraction"):
        EnvConfig(object_weight=1.5)

    def height_after_release(batch):
        qpos = batch.backend.qpos.copy()
        qpos[:, batch._object_qpos.start + 2] += 0.05
        qpos[:, :29] = 0.0  # hand out of the way (open, arm at its origin)
        batch.backend.set_state(np.arange(batch.num_envs), qpos)
        for _ in range(10):
            batch.step_controls(np.zeros((batch.num_envs, batch.backend.nu)))
        return batch.backend.qpos[0, batch._object_qpos.start + 2] - qpos[0, batch._object_qpos.start + 2]

    light = TrackingBatch([get_task("duck-lift")], EnvConfig(object_weight=0.0), seed=0)
    assert abs(height_after_release(light)) < 1e-3
    assert height_after_release(TrackingBatch([get_task("duck-lift")], EnvConfig(), seed=0)) < -0.02
    light.set_object_weight(1.0)
    assert height_after_release(light) < -0.02
    shared = TrackingBatch([get_task("duck-lift")], EnvConfig(), seed=0)
    shared.set_object_weight(1.0)  # the real weight already: nothing to change, no error
    assert height_after_release(shared) < -0.02
    with pytest.raises(ValueError, match="shares its models"):
        shared.set_object_weight(0.5)
    with pytest.raises(ValueError, match="gravity compensation"):
        TrackingBatch([get_task("duck-lift")], EnvConfig(object_weight=0.5, physics=myodex.physics.PhysicsConfig.myosuite()))


def test_object_following_arm_carries_the_pregrasp_hand_with_the_reference_object():
    """arm_action="object": the shoulder target at action 0 keeps the wrist where the pre-grasp put it
    relative to the object at every reference step, and equals the pre-grasp while the object rests."""
    import mujoco

    from myodex import rotations

    batch = TrackingBatch([get_task("duck-lift")], EnvConfig(arm_action="object"), seed=0)
    model, data = batch.backend.models[0], None
    data = mujoco.MjData(model)
    lunate, duck = model.body("lunate").id, model.body("duck").id

    def wrist_in_object_frame(step):
        qpos = batch._init_qpos[0].copy()
        qpos[:6] = batch._arm_base[0, step]
        qpos[batch._object_qpos] = np.concatenate([batch._target_pos[0, step],
                                                    rotations.to_intrinsic_xyz(batch._target_quat[0, step])])
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        return data.xmat[duck].reshape(3, 3).T @ (data.xpos[lunate] - data.xpos[duck])

    top = int(np.argmax(batch._target_pos[0, :, 2]))
    assert batch._target_pos[0, top, 2] - batch._target_pos[0, 0, 2] > 0.05  # the duck goes 5+ cm up there
    np.testing.assert_allclose(wrist_in_object_frame(top), wrist_in_object_frame(0), atol=1e-6)
    np.testing.assert_allclose(batch._arm_base[0, 0], batch._init_qpos[0, :6], atol=1e-9)
    assert np.abs(batch._arm_base[0, top] - batch._init_qpos[0, :6]).max() > 0.05
    ctrl = batch.controls(np.zeros((1, batch.action_size)))[0, :6]
    np.testing.assert_allclose(ctrl, batch._arm_base[0, 1])  # the target of the step being taken
    with pytest.raises(ValueError, match="use one of them"):
        EnvConfig(arm_action="object", reference_init=0.5)
    with pytest.raises(ValueError, match="arm_action must be"):
        EnvConfig(arm_action="demo")


def test_grasp_arm_action_reaches_the_synthesised_grasp_arm_while_the_object_rests_then_carries_it():
    """arm_action="grasp": action 0's shoulder target goes from the pre-grasp arm to the synthesised grasp's arm over
    the resting frames (minimum jerk), then carries the hand with the reference object from there."""
    from myodex.env.grasp_synthesis import synthesised_grasp
    from myodex.env.kinematics import object_following_arm
    from myodex.env.muscle_hold import last_resting_frame
    from myodex.robots import ARM_ROOT_JOINT

    task = get_task("duck-lift")
    batch = TrackingBatch([task], EnvConfig(arm_action="grasp"), seed=0)
    config, rest, base = batch.config, last_resting_frame(task), batch._arm_base[0]
    grasp = synthesised_grasp(task.name, config.physics, config.pregrasp)[0][:6]
    pregrasp = batch._init_qpos[0, :6]
    assert np.abs(grasp - pregrasp).max() > 0.01  # the grasp moves the arm
    np.testing.assert_allclose(base[0], pregrasp, atol=1e-12)
    np.testing.assert_allclose(base[rest], grasp, atol=1e-12)
    np.testing.assert_allclose(base[rest // 2], pregrasp + 0.5 * (grasp - pregrasp), atol=0.1 * np.abs(grasp - pregrasp).max())
    model = batch.backend.models[0]
    carried = object_following_arm(model, model.joint(ARM_ROOT_JOINT).id, grasp, batch._target_pos[0, rest:] + batch._object_rest,
                                   batch._target_quat[0, rest:])
    np.testing.assert_allclose(base[rest:], np.clip(carried, *batch._arm_ctrl_range.T), atol=1e-12)
    with pytest.raises(ValueError, match="use one of them"):
        EnvConfig(arm_action="grasp", reference_init=0.5)


def test_the_in_range_arm_path_keeps_the_arm_in_its_joint_ranges_and_the_held_object_on_its_path():
    """arm_path="in-range": where the rigid carry of the synthesised grasp leaves the arm's joint ranges (mug-drink3:
    a slide 13 cm past its limit), those poses are solved within the ranges, so the object held rigidly by the arm at
    its targets stays within 1 cm of the reference on every carried frame; the poses the rigid carry keeps in range
    are unchanged."""
    from myodex.env.kinematics import RANGE_MARGIN, ArmFrame
    from myodex.env.muscle_hold import last_resting_frame

    task = get_task("mug-drink3")
    rigid, in_range = (TrackingBatch([task], EnvConfig(arm_action="grasp", arm_path=p, num_threads=1), seed=0)
                       for p in ("rigid", "in-range"))
    model = rigid.backend.models[0]
    low, high = model.jnt_range[model.actuator_trnid[:6, 0]].T
    outside = (rigid._arm_base[0] < low) | (rigid._arm_base[0] > high)
    assert outside.any(axis=1).sum() > 20
    assert (in_range._arm_base[0] >= low).all() and (in_range._arm_base[0] <= high).all()
    kept = ~((rigid._arm_base[0] < low + RANGE_MARGIN) | (rigid._arm_base[0] > high - RANGE_MARGIN)).any(axis=1)
    np.testing.assert_allclose(in_range._arm_base[0, kept], rigid._arm_base[0, kept], atol=1e-12)

    rest = last_resting_frame(task)
    steps = np.arange(rest, task.horizon + 1)
    pos, quat = rigid._target_pos[0] + rigid._object_rest, rigid._target_quat[0]

    def held_error(batch):
        path = np.clip(batch._arm_base[0], low, high)  # where the servos can put the arm
        carried = ArmFrame.of(model, model.actuator_trnid[0, 0]).holding(path[rest], pos[rest], quat[rest])
        return np.linalg.norm(carried(path[steps])[0] - pos[steps], axis=1)

    assert np.mean(held_error(rigid) < 0.01) < 0.7  # measured 0.52, 16.8 cm at worst (benchmarks/arm_path_range.py)
    assert held_error(in_range).max() < 0.01
    # solved once per process: a batch is built for every evaluation
    from myodex.env import kinematics

    solved = len(kinematics._CARRIES)
    again = TrackingBatch([task], in_range.config, seed=1)
    assert len(kinematics._CARRIES) == solved
    np.testing.assert_array_equal(again._arm_base, in_range._arm_base)
    with pytest.raises(ValueError, match="arm_path shapes the arm_action carry"):
        EnvConfig(arm_path="in-range")
    with pytest.raises(ValueError, match="arm_path must be"):
        EnvConfig(arm_action="grasp", arm_path="clipped")


def test_the_object_in_hand_turns_with_the_object_not_with_the_arm():
    """object_in_hand: the object's orientation in the wrist body's frame. Turning the arm and the object by the
    same angle about the same axis leaves it; turning either one alone, or the wrist, turns it by that angle."""
    from myodex.rotations import angle_between

    batch = TrackingBatch([get_task("duck-lift")], EnvConfig(num_threads=1), seed=0)
    arm_z, object_z = 5, batch.robot.robot_dofs + 5  # the last arm hinge and the last object hinge: both about z
    start = batch.backend.qpos[0].copy()
    start[3:6] = 0.0
    start[batch.robot.robot_dofs + 3:batch.robot.robot_dofs + 6] = 0.0  # both frames unrotated: z is the world's

    flexion = batch.backend.models[0].joint("flexion").qposadr[0]

    def in_hand(arm_turn: float, object_turn: float, wrist_turn: float = 0.0) -> np.ndarray:
        qpos = start.copy()
        qpos[arm_z] += arm_turn
        qpos[object_z] += object_turn
        qpos[flexion] += wrist_turn
        batch.backend.set_state(np.array([0]), qpos[None])
        return batch.object_in_hand()

    untouched = in_hand(0.0, 0.0)
    np.testing.assert_allclose(angle_between(in_hand(0.7, 0.7), untouched), 0.0, atol=1e-9)
    np.testing.assert_allclose(angle_between(in_hand(0.0, 0.7), untouched), 0.7, atol=1e-9)
    np.testing.assert_allclose(angle_between(in_hand(0.7, 0.0), untouched), 0.7, atol=1e-9)
    np.testing.assert_allclose(angle_between(in_hand(0.0, 0.0, wrist_turn=0.3), untouched), 0.3, atol=1e-9)


def test_the_velocity_feedforward_leads_the_arm_path_by_the_servo_lag_and_the_servoed_arm_keeps_up():
    """arm_feedforward="velocity": action 0's shoulder targets are the path plus tau times its velocity, tau the
    servo's (kv + joint damping) / kp; driven at action 0 the arm then stays several times closer to the path."""
    task = get_task("duck-lift")
    plain = TrackingBatch([task], EnvConfig(arm_action="grasp", num_threads=1), seed=0)
    led = TrackingBatch([task], EnvConfig(arm_action="grasp", arm_feedforward="velocity", num_threads=1), seed=0)
    model = plain.backend.models[0]
    dof = model.jnt_dofadr[model.actuator_trnid[0, 0]]
    tau = (model.dof_damping[dof] - model.actuator_biasprm[0, 2]) / model.actuator_gainprm[0, 0]
    assert 0.1 < tau < 0.2  # the critically damped shoulder servo: 6 policy steps behind a ramp
    path = plain._arm_base[0]
    velocity = np.gradient(path, CONTROL_DT, axis=0)
    moving = np.flatnonzero(np.abs(velocity[:, 0]) > 0.05)
    assert moving.size  # the duck's path moves the first slide
    unclipped = (led._arm_base[0, moving, 0] > led._arm_ctrl_range[0, 0]) & (led._arm_base[0, moving, 0] < led._arm_ctrl_range[0, 1])
    np.testing.assert_allclose(led._arm_base[0, moving, 0][unclipped], (path[moving, 0] + tau * velocity[moving, 0])[unclipped], atol=1e-9)

    def mean_distance_from_path(batch):
        batch.observe()
        distances = []
        for _ in range(task.horizon):
            batch.step(np.zeros((1, batch.action_size)))
            distances.append(np.abs(batch.backend.qpos[0, :6] - path[min(int(batch.step_count[0]), len(path) - 1)]))
        return float(np.mean(distances))

    assert mean_distance_from_path(plain) > 3 * mean_distance_from_path(led)  # measured 6.4x (benchmarks/arm_servo_lag.py)
    with pytest.raises(ValueError, match="arm_feedforward leads the arm_action path"):
        EnvConfig(arm_feedforward="velocity")
    with pytest.raises(ValueError, match="arm_feedforward must be"):
        EnvConfig(arm_action="grasp", arm_feedforward="acceleration")


def test_substeps_set_the_mujoco_timestep():
    """substeps=5 steps MuJoCo at 4 ms, still 20 ms per policy step, on its own model copies: the default shares
    the loaded 2 ms scene, which stays untouched."""
    from myodex import physics

    shared = physics.load_model("duck", EnvConfig().physics, "myohand")
    default = TrackingBatch([get_task("duck-lift")], EnvConfig(num_threads=1))
    coarse = TrackingBatch([get_task("duck-lift")], EnvConfig(num_threads=1, substeps=5))
    assert default.backend.models[0] is shared and default.backend.timestep == shared.opt.timestep == 0.002
    assert coarse.backend.models[0] is not shared and coarse.backend.timestep == pytest.approx(0.004)
    for batch in (default, coarse):
        batch.reset(np.arange(1))
        batch.step(np.zeros((1, batch.action_size)))
        assert batch.backend.time[0] == pytest.approx(CONTROL_DT)
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="substeps"):
            EnvConfig(substeps=bad)


def test_shipped_expert_lifts_the_duck_at_a_4ms_timestep():
    """The duck-lift expert, trained at 2 ms, still lifts and tracks the duck at 4 ms (measured: S 1.000, 9.0 cm;
    benchmarks/timestep.py)."""
    import dataclasses

    from myodex.rl.evaluation import evaluate

    policy = myodex.load_prior("duck-lift-expert")
    config = dataclasses.replace(policy.train_config.env, substeps=5, num_threads=1)
    row = evaluate(policy, [get_task("duck-lift")], episodes=1, modes=("deterministic",), env_config=config)[0]
    assert row["success"] >= 0.9 and row["max_lift"] > 0.08
