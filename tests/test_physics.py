"""The physics variants: myosuite's scene kept exactly, and the fixes that let the arm hold and lift the hand."""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from myodex import assets, physics
from myodex.bench import forearm_position, scripted_grasp
from myodex.env import ACTION_SIZE, EnvConfig, TrackingBatch
from myodex.physics import PhysicsConfig
from myodex.robots import get_robot
from myodex.overrides import apply_overrides, override
from myodex.rl.config import TrainConfig
from myodex.tasks import resolve_tasks

SHIPPED = PhysicsConfig.myosuite()


def _hold(physics_config: PhysicsConfig, tasks, steps: int = 25, pregrasp: str = "repaired") -> np.ndarray:
    """Largest displacement (m) of the forearm and of the wrist (lunate COM) over ``steps`` with
    action 0 on the shoulder and relaxed muscles, object in place: (2, N)."""
    batch = TrackingBatch(tasks, EnvConfig(physics=physics_config, pregrasp=pregrasp, num_threads=1))
    start = forearm_position(batch), batch._wrist.com(batch.backend.qpos).copy()
    action = np.zeros((batch.num_envs, ACTION_SIZE))
    action[:, 6:] = -1.0  # excitation 6e-4
    drift = np.zeros((2, batch.num_envs))
    for _ in range(steps):
        batch.step(action)
        now = forearm_position(batch), batch._wrist.com(batch.backend.qpos)
        drift = np.maximum(drift, [np.linalg.norm(now[k] - start[k], axis=1) for k in range(2)])
    return drift


def test_myosuite_physics_is_the_shipped_scene():
    shipped = mujoco.MjModel.from_xml_string(assets.compose_model_xml("mug"))
    ours = physics.load_model("mug", SHIPPED)
    np.testing.assert_array_equal(ours.body_mass, shipped.body_mass)
    np.testing.assert_array_equal(ours.geom_friction, shipped.geom_friction)
    np.testing.assert_array_equal(ours.geom_contype, shipped.geom_contype)
    np.testing.assert_array_equal(ours.actuator_gainprm, shipped.actuator_gainprm)
    np.testing.assert_array_equal(ours.actuator_biasprm, shipped.actuator_biasprm)
    np.testing.assert_array_equal(ours.jnt_range, shipped.jnt_range)
    assert ours.body_gravcomp.max() == 0 and ours.opt.cone == shipped.opt.cone
    assert shipped.body_mass[shipped.body("full_body").id] > 70  # the defect the fix removes


def test_compensated_arm_has_the_real_segment_masses_and_gravity_compensation():
    model = physics.load_model("duck")
    arm_root = model.body(model.joint("ARTx").bodyid[0]).id
    assert 4.0 < model.body_subtreemass[arm_root] < 5.0  # 4.66 kg of arm and hand segments
    below = [b for b in range(model.nbody) if b == arm_root or _is_below(model, b, arm_root)]
    assert np.all(model.body_gravcomp[below] == 1.0)
    assert model.body_gravcomp[model.body("duck").id] == 0.0  # the object still falls
    shipped = physics.load_model("duck", SHIPPED)
    arm = slice(0, 6)
    assert np.all(model.actuator_gainprm[arm, 0] == physics.ARM_STIFFNESS_SCALE * shipped.actuator_gainprm[arm, 0])
    assert np.all(model.actuator_biasprm[arm, 2] < 0)  # velocity feedback (critical damping)
    np.testing.assert_array_equal(model.jnt_range, shipped.jnt_range)  # the action map is unchanged


def _is_below(model, body, ancestor) -> bool:
    while body != 0:
        body = model.body_parentid[body]
        if body == ancestor:
            return True
    return False


def test_compensated_arm_holds_the_pregrasp_where_the_shipped_arm_sags():
    tasks = resolve_tasks("paper57")
    fixed, shipped = _hold(PhysicsConfig(), tasks), _hold(SHIPPED, tasks, pregrasp="shipped")
    assert np.all(fixed <= 0.005), dict(zip([t.name for t in tasks], np.round(fixed.max(axis=0) * 1e3, 1)))
    assert np.median(shipped[1]) > 0.02  # the shipped arm sags centimetres


def test_shoulder_raises_the_hand():
    """An ARTz action of +5 cm raises the wrist by most of it within 0.5 s (the shipped arm cannot)."""
    tasks = resolve_tasks("duck-lift,mug-drink3,airplane-fly1,stamp-stamp1")
    rises = {}
    for name, config in (("fixed", PhysicsConfig()), ("shipped", SHIPPED)):
        batch = TrackingBatch(tasks, EnvConfig(physics=config, num_threads=1))
        batch.backend.qpos[:, 23] += 1.0  # object out of the way
        wrist0 = batch._wrist.com(batch.backend.qpos)[:, 2].copy()
        action = np.zeros((batch.num_envs, ACTION_SIZE))
        action[:, 2] = 0.05 / batch._arm_half_range[2]
        action[:, 6:] = -1.0
        for _ in range(25):
            batch.step(action)
        rises[name] = batch._wrist.com(batch.backend.qpos)[:, 2] - wrist0
    assert np.all(rises["fixed"] > 0.04) and np.all(rises["fixed"] < 0.065), rises["fixed"]
    assert np.median(np.abs(rises["shipped"] - 0.05)) > 0.01, rises["shipped"]  # sags or swings instead


def test_object_collides_only_through_its_decomposition():
    objects = sorted({task.object for task in resolve_tasks("all")})
    for name in objects:
        colliding = physics.collision_geoms(physics.load_model(name), name)
        assert colliding and f"{name}_visual" not in colliding, name
        assert f"{name}_visual" in physics.collision_geoms(physics.load_model(name, SHIPPED), name)


def test_contact_models_change_hand_and_object_contacts_only():
    default = physics.load_model("duck")
    assert default.opt.impratio == 10.0 and default.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    grip, shipped = physics.load_model("duck", PhysicsConfig(contact_model="friction2")), physics.load_model("duck", SHIPPED)
    friction = physics.CONTACT_MODELS["friction2"].friction
    thumb = grip.body("distal_thumb").id
    hand = next(g for g in range(grip.ngeom) if grip.geom_bodyid[g] == thumb and grip.geom_contype[g])
    assert grip.geom_friction[hand, 0] == friction and shipped.geom_friction[hand, 0] == 1.0
    assert grip.geom_friction[grip.geom("duck_contact0").id, 0] == friction
    table = [g for g in range(grip.ngeom) if grip.geom_bodyid[g] == grip.body("simpleGraniteTable").id]
    np.testing.assert_array_equal(grip.geom_friction[table], shipped.geom_friction[table])


def test_physics_options_are_settable_and_checked():
    config = apply_overrides(EnvConfig(), ["arm_dynamics=myosuite", "physics.contact_model=elliptic"])
    assert config.physics == PhysicsConfig(arm_dynamics="myosuite", contact_model="elliptic")
    with pytest.raises(ValueError, match="contact_model must be one of"):
        apply_overrides(EnvConfig(), ["contact_model=sticky"])
    assert override(EnvConfig(), {"object_collision": "myosuite"}).physics.object_collision == "myosuite"
    assert apply_overrides(EnvConfig(), ["noslip_iterations=0"]).physics.noslip_iterations == 0
    with pytest.raises(ValueError, match="noslip_iterations must be None"):
        apply_overrides(EnvConfig(), ["noslip_iterations=-1"])


def test_noslip_iterations_default_to_the_scene_and_are_overridable():
    assert physics.load_model("duck", robot="adroit").opt.noslip_iterations == 20  # gymnasium-robotics' scene
    assert physics.load_model("duck").opt.noslip_iterations == 0  # myosuite's
    assert physics.load_model("duck", PhysicsConfig(noslip_iterations=0), robot="adroit").opt.noslip_iterations == 0
    assert physics.load_model("duck", PhysicsConfig(noslip_iterations=5)).opt.noslip_iterations == 5


@pytest.mark.parametrize("collision", ["contact", "myosuite"])
def test_scripted_squeeze_on_concave_objects(collision):
    """The same squeeze and lift from the pre-grasp, run on both collision settings: the objects stay
    within reach (no ejection, no blow-up); docs/environment.md reports the differences."""
    tasks = "mug-drink3,cup-drink1,airplane-fly1,scissors-use1,hammer-use1"
    rows = scripted_grasp(tasks, EnvConfig(physics=PhysicsConfig(object_collision=collision), num_threads=1))
    assert len(rows) == 5
    for row in rows:
        assert np.isfinite(row["object_lift"]) and abs(row["object_lift"]) < 0.1, row
        assert row["wrist_lift"] > 0.05, row  # the shoulder carried the hand up


@pytest.mark.parametrize("robot", ["myohand", "adroit"])
def test_object_mass_comes_from_the_collision_geoms_alone(robot):
    """object_mass="collision": the object weighs what its convex decomposition weighs, as if the render mesh
    were not there (here: deleted before compiling); as shipped the render mesh adds its own solid, and the
    hand, arm and table are the same under both settings."""
    shipped = physics.load_model("mug", PhysicsConfig(object_mass="myosuite"), robot=robot)
    ours = physics.load_model("mug", robot=robot)
    spec = get_robot(robot).compose("mug")
    spec.delete(spec.geom("mug_visual"))
    without_render_mesh = spec.compile()
    mug = ours.body("mug").id
    assert ours.body_mass[mug] == pytest.approx(without_render_mesh.body_mass[without_render_mesh.body("mug").id])
    np.testing.assert_allclose(ours.body_inertia[mug], without_render_mesh.body_inertia[without_render_mesh.body("mug").id])
    np.testing.assert_allclose(ours.body_ipos[mug], without_render_mesh.body_ipos[without_render_mesh.body("mug").id])
    assert ours.body_mass[mug] == pytest.approx(0.438, abs=1e-3) and shipped.body_mass[mug] == pytest.approx(1.261, abs=1e-3)
    others = np.arange(ours.nbody) != mug
    np.testing.assert_array_equal(ours.body_mass[others], shipped.body_mass[others])
    assert ours.geom_rgba[ours.geom("mug_visual").id, 3] > 0  # the render mesh is still there and drawn


def test_runs_from_before_object_mass_keep_their_heavy_objects():
    """A committed run whose physics predates object_mass reads back as what it ran: the render mesh's mass."""
    stored = json.loads((Path(__file__).parents[1] / "docs/results/learning/shaped-grasp-arm-mug-drink3-s0/config.json").read_text())
    assert "object_mass" not in stored["env"]["physics"]
    assert TrainConfig.from_dict(stored).env.physics == PhysicsConfig(object_mass="myosuite")
    assert override(EnvConfig(), {"object_mass": "myosuite"}).physics.object_mass == "myosuite"
    with pytest.raises(ValueError, match="object_mass must be one of"):
        PhysicsConfig(object_mass="hollow")


def test_hull_cap_only_touches_the_objects_collision_meshes():
    capped = physics.load_model("mouse", PhysicsConfig(max_hull_vertices=32))
    full = physics.load_model("mouse")
    mesh = capped.geom_dataid[capped.geom("mouse_contact0").id]
    assert full.mesh_graph[full.mesh_graphadr[mesh]] == 1349  # hull vertex count, as shipped
    assert capped.mesh_graph[capped.mesh_graphadr[mesh]] == 32
    with pytest.raises(ValueError, match="max_hull_vertices"):
        PhysicsConfig(max_hull_vertices=2)
