"""Offscreen frames show the simulated state and the target ghost (not just "a file was written")."""

import numpy as np
import pytest

from myodex.env import EnvConfig, TrackingBatch
from myodex.render import GHOST_RGBA, EpisodeRenderer
from myodex.tasks import get_task

OBJECT_POS = slice(29, 32)  # the object's slide joints in qpos (after the 29 arm and hand joints)


@pytest.fixture(scope="module")
def scene():
    task = get_task("duck-lift")
    batch = TrackingBatch([task], EnvConfig(num_threads=1))
    renderer = EpisodeRenderer(task, batch.config.physics)
    geometry = batch.geometry()
    on_object = (geometry.object_pos[0].copy(), geometry.object_quat[0].copy())  # ghost exactly on the object
    yield renderer, batch.backend.qpos[0].copy(), on_object
    renderer.close()


def _changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pixels whose colour differs noticeably between two frames."""
    return np.abs(a.astype(int) - b.astype(int)).max(axis=-1) > 12


def test_a_frame_is_a_rendered_scene(scene):
    renderer, qpos, (pos, quat) = scene
    frame = renderer.frame(qpos, pos, quat)
    assert frame.shape == (360, 480, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not a blank image
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 500  # shaded geometry, not a few flat colours
    np.testing.assert_array_equal(renderer.frame(qpos, pos, quat), frame)  # the same state, the same picture


def test_frames_follow_the_state(scene):
    renderer, qpos, (pos, quat) = scene
    far = pos + np.array([0.0, 0.0, 50.0])  # the ghost out of view: only the state is drawn
    start = renderer.frame(qpos, far, quat)
    lifted = qpos.copy()
    lifted[OBJECT_POS] += np.array([0.0, 0.0, 0.1])  # the object 10 cm up
    arm = qpos.copy()
    arm[:6] += 0.3  # the shoulder joints moved: hand and arm elsewhere
    for other in (lifted, arm):
        changed = _changed(start, renderer.frame(other, far, quat))
        assert 0.002 < changed.mean() < 0.9, changed.mean()  # part of the picture moved, not all of it
    # the object moving changes a region of the frame that the arm moving does not fully explain
    assert not np.array_equal(_changed(start, renderer.frame(lifted, far, quat)),
                              _changed(start, renderer.frame(arm, far, quat)))


def test_the_target_ghost_is_drawn_green_where_the_target_is(scene):
    renderer, qpos, (pos, quat) = scene
    far = pos + np.array([0.0, 0.0, 50.0])
    without = renderer.frame(qpos, far, quat).astype(int)
    above = renderer.frame(qpos, pos + np.array([0.0, 0.0, 0.1]), quat).astype(int)  # ghost 10 cm above the object
    ghost = _changed(without, above)
    assert ghost.mean() > 0.0005, "no ghost drawn"
    # where the ghost is, the picture is tinted towards its colour: green up, red and blue relatively down
    shift = (above - without)[ghost].mean(axis=0)
    assert GHOST_RGBA[1] > max(GHOST_RGBA[0], GHOST_RGBA[2])
    assert shift[1] > shift[0] and shift[1] > shift[2], shift
    # and it moves with the target
    beside = renderer.frame(qpos, pos + np.array([0.1, 0.0, 0.0]), quat).astype(int)
    assert (ghost != _changed(without, beside)).mean() > 0.0005


def test_the_target_ghost_has_the_objects_shape(scene):
    """The ghost drawn where the object is covers the pixels the object itself covers there."""
    renderer, qpos, (pos, quat) = scene
    far = pos + np.array([0.0, 0.0, 50.0])
    away = qpos.copy()
    away[OBJECT_POS] += np.array([0.0, 0.0, 50.0])  # the object itself out of view
    background = renderer.frame(away, far, quat)
    real = _changed(background, renderer.frame(qpos, far, quat))  # the object, no ghost
    ghost = _changed(background, renderer.frame(away, pos, quat))  # the ghost where the object was, no object
    assert real.mean() > 0.005
    assert (real & ghost).sum() / (real | ghost).sum() > 0.8


def test_the_hand_and_the_object_fill_the_picture_uncut(scene):
    """Framed on the first state: the object is fully inside the picture and large, the hand beside it."""
    renderer, qpos, (pos, quat) = scene
    far = pos + np.array([0.0, 0.0, 50.0])
    away, no_hand = qpos.copy(), qpos.copy()
    away[OBJECT_POS] += np.array([0.0, 0.0, 50.0])
    no_hand[2] += 50.0  # the shoulder's vertical slide: the arm and hand out of view
    full = renderer.frame(qpos, far, quat)
    rows, cols = np.nonzero(_changed(renderer.frame(away, far, quat), full))  # the object's pixels
    assert rows.min() > 0 and cols.min() > 0 and rows.max() < 359 and cols.max() < 479  # not cut by an edge
    assert len(rows) / full[..., 0].size > 0.03  # measured 0.062 (0.013 from the earlier far, fixed view)
    hand = _changed(renderer.frame(no_hand, far, quat), full)
    assert hand.mean() > 0.03
