import numpy as np
import pytest

from myodex import rotations
from myodex.tasks import get_task
from myodex.tasks.reference import ReferenceMotion


def _two_frame_motion():
    quarter_turn_z = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    return ReferenceMotion(
        times=np.array([0.0, 0.02]), object_pos=np.array([[0, 0, 0], [0.02, -0.04, 0.06]]),
        object_quat=np.array([[1.0, 0, 0, 0], quarter_turn_z]), hand_qpos=np.zeros((2, 29)),
        init_hand_qpos=np.zeros(29), init_object_pos=np.zeros(3), init_object_quat=np.array([1.0, 0, 0, 0]),
    )


def test_position_is_linear_and_orientation_is_slerp():
    motion = _two_frame_motion()
    pos, quat = motion.object_pose_at(np.array([0.005, 0.01]))
    np.testing.assert_allclose(pos, [[0.005, -0.01, 0.015], [0.01, -0.02, 0.03]], atol=1e-12)
    # a quarter of a 90 degree turn about z is 22.5 degrees about z
    np.testing.assert_allclose(quat[0], [np.cos(np.pi / 16), 0, 0, np.sin(np.pi / 16)], atol=1e-12)
    np.testing.assert_allclose(rotations.angle_between(quat[1], np.array([1.0, 0, 0, 0])), np.pi / 4, atol=1e-12)


def test_exact_frames_and_hold_after_end():
    ref = get_task("mouse-lift").reference
    pos, quat = ref.object_pose_at(ref.times)
    np.testing.assert_allclose(pos, ref.object_pos, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(quat * ref.object_quat, axis=1)), 1.0, atol=1e-12)
    late_pos, _ = ref.object_pose_at(ref.duration + 1.0)
    np.testing.assert_allclose(late_pos, ref.object_pos[-1])


def test_myosuite_interpolation_is_wrong_here_right():
    """myosuite blends with `t - t0/(t1-t0)` and `(1-b)**x`; between frames its result leaves the segment."""
    ref = get_task("cup-drink1").reference
    t = (ref.times[40] + ref.times[41]) / 2
    ours, _ = ref.object_pose_at(t)
    np.testing.assert_allclose(ours, (ref.object_pos[40] + ref.object_pos[41]) / 2, atol=1e-12)
    blend = t - ref.times[40] / (ref.times[41] - ref.times[40])
    theirs = (1.0 - blend) ** ref.object_pos[40] + blend * ref.object_pos[41]
    assert np.linalg.norm(theirs - ours) > 0.05


@pytest.mark.parametrize("name", ["airplane-fly1", "cylindersmall-lift"])
def test_initial_pose_is_a_unit_quaternion(name):
    ref = get_task(name).reference  # cylindersmall-lift stores a 6-D (position + hinge angles) init
    assert ref.init_object_quat.shape == (4,)
    assert np.linalg.norm(ref.init_object_quat) == pytest.approx(1.0)
