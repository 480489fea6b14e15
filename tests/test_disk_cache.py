"""The disk cache of slow searches (grasp synthesis, lift tests): a later process reads what an earlier one found,
bit for bit, and anything that changes the result is a miss."""

import numpy as np
import pytest

from myodex import disk_cache


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("MYODEX_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _counting(result):
    calls = []

    def compute():
        calls.append(1)
        return result

    return compute, calls


def test_a_result_is_computed_once_per_key_and_code(cache, monkeypatch):
    array = np.random.default_rng(0).standard_normal(7)
    compute, calls = _counting((array, {"cost": np.float64(1.5), "cosines": [np.float32(-0.5), 0.25], "mm": {"a": 1}}))
    first = disk_cache.cached_array("grasp", ("duck-lift", 0), compute)
    again = disk_cache.cached_array("grasp", ("duck-lift", 0), compute)
    assert len(calls) == 1 and len(list((cache / "grasp").glob("*.npz"))) == 1
    np.testing.assert_array_equal(again[0], array)  # bit for bit
    assert again[1] == first[1] == {"cost": 1.5, "cosines": [-0.5, 0.25], "mm": {"a": 1}}  # a miss returns a hit's types
    disk_cache.cached_array("grasp", ("duck-lift", 1), compute)  # another key
    assert len(calls) == 2
    monkeypatch.setattr(disk_cache, "code_fingerprint", lambda: "other code")
    disk_cache.cached_array("grasp", ("duck-lift", 0), compute)  # other code: a miss, never a stale hit
    assert len(calls) == 3


def test_an_unreadable_file_is_computed_again_and_a_cache_that_cannot_be_written_is_skipped(cache, monkeypatch):
    compute, calls = _counting((np.ones(3), {}))
    disk_cache.cached_array("grasp", ("mug",), compute)
    (stored,) = (cache / "grasp").glob("*.npz")
    stored.write_bytes(b"truncated")
    np.testing.assert_array_equal(disk_cache.cached_array("grasp", ("mug",), compute)[0], np.ones(3))
    assert len(calls) == 2 and stored.stat().st_size > len(b"truncated")  # replaced
    blocker = cache.parent / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("MYODEX_CACHE", str(blocker))  # a file where the directory should be: cannot be written
    np.testing.assert_array_equal(disk_cache.cached_array("grasp", ("mug",), compute)[0], np.ones(3))
    monkeypatch.setenv("MYODEX_CACHE", "off")
    disk_cache.cached_array("grasp", ("mug",), compute)
    disk_cache.cached_array("grasp", ("mug",), compute)
    assert len(calls) == 5 and disk_cache.cache_dir() is None


def test_a_synthesised_grasp_is_read_back_by_a_later_process(cache, monkeypatch):
    from myodex.env import EnvConfig, grasp_synthesis

    monkeypatch.setitem(grasp_synthesis.SEARCH, "iterations", 3)  # part of the key, like every search setting
    physics = EnvConfig().physics
    grasp_synthesis.synthesised_grasp.cache_clear()
    try:
        found, parts = grasp_synthesis.synthesised_grasp("mouse-lift", physics, "repaired", version="v2")
        grasp_synthesis.synthesised_grasp.cache_clear()  # as a new process starts

        def no_search(*args):
            raise AssertionError("searched again")

        monkeypatch.setattr(grasp_synthesis, "_synthesise", no_search)
        read, read_parts = grasp_synthesis.synthesised_grasp("mouse-lift", physics, "repaired", version="v2")
        np.testing.assert_array_equal(read, found)
        assert read_parts == parts and "thumb_finger_cosine" in parts
        monkeypatch.setitem(grasp_synthesis.SEARCH, "iterations", 4)
        grasp_synthesis.synthesised_grasp.cache_clear()
        with pytest.raises(AssertionError, match="searched again"):
            grasp_synthesis.synthesised_grasp("mouse-lift", physics, "repaired", version="v2")
    finally:
        grasp_synthesis.synthesised_grasp.cache_clear()
