"""Experiment only: train with the first session's pre-grasp repair (hand joints only, hand-object contacts only)
to test whether the original shaped-harder duck-lift escape depended on it."""
import importlib.util, functools, sys
spec = importlib.util.spec_from_file_location("old_hold", "/tmp/exp/old_hold.py"); old = importlib.util.module_from_spec(spec); spec.loader.exec_module(old)
import myodex.env.muscle_hold as hold
from myodex import physics as scene
from myodex.env.observation import HAND_DOF, NUM_ARM
from myodex.tasks import get_task

@functools.cache
def old_repaired(task_name, physics, mode="repaired"):  # mode: today's signature, ignored
    task = get_task(task_name); model = scene.load_model(task.object, physics)
    return old.repair_posture(model, old.shipped_pregrasp(task_name, model.nq), slice(NUM_ARM, HAND_DOF), model.body(task.object).id)

hold.repaired_pregrasp = old_repaired
from myodex.cli import main
sys.exit(main(sys.argv[1:]))
