import atexit
import os
import shutil
import tempfile

os.environ.setdefault("MUJOCO_GL", "osmesa")
# The tests' searches are cached in a directory of their own (their subprocesses inherit it), not in the user's.
if "MYODEX_CACHE" not in os.environ:
    os.environ["MYODEX_CACHE"] = tempfile.mkdtemp(prefix="myodex_test_cache_")
    atexit.register(shutil.rmtree, os.environ["MYODEX_CACHE"], ignore_errors=True)
# Tests that call SB3's learn() directly would otherwise leave an empty SB3-<time> folder in /tmp for each call.
if "SB3_LOGDIR" not in os.environ:
    os.environ["SB3_LOGDIR"] = tempfile.mkdtemp(prefix="myodex_test_sb3_")
    atexit.register(shutil.rmtree, os.environ["SB3_LOGDIR"], ignore_errors=True)
