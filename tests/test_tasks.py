import numpy as np
import pytest

from myodex.tasks import MYODEX14, OOD43, PAPER57, UnknownTaskError, all_tasks, get_task, resolve_tasks, task_sets
from myodex.tasks.reference import ReferenceMotion
from myodex import assets


def test_every_shipped_reference_is_a_task():
    files = sorted(assets.reference_dir().glob("MyoHand_*.npz"))
    assert len(files) == 95
    assert len(all_tasks()) == 95


def test_paper_table_sets():
    sets = task_sets()
    assert len(PAPER57) == len(set(PAPER57)) == 57
    assert set(PAPER57) <= set(all_tasks())
    assert sets["myodex14"] == PAPER57[:14] == MYODEX14
    assert MYODEX14[0] == "stamp-stamp1" and MYODEX14[-1] == "airplane-pass1"
    assert set(OOD43).isdisjoint(MYODEX14) and len(OOD43) == 43
    assert set(OOD43) | set(MYODEX14) == set(PAPER57)


def test_derived_ablation_sets_follow_their_rules():
    sets = task_sets()
    assert len(sets["myodex6"]) == 6 and set(sets["myodex6"]) <= set(MYODEX14)
    assert sets["myodex18"][:14] == MYODEX14 and len(set(sets["myodex18"])) == 18
    assert set(sets["myodex18"][14:]) <= set(OOD43)
    assert len(sets["heldout39"]) == 39 and set(sets["heldout39"]).isdisjoint(sets["myodex18"])
    for name in ("alt-diverse14", "alt-homogeneous14"):
        assert len(set(sets[name])) == 14 and set(sets[name]) <= set(OOD43)
    # homogeneous = least motion: every member moves less than every non-member of ood43
    spread = {n: np.array(get_task(n).spread) / np.array([get_task(m).spread for m in PAPER57]).max(0) for n in OOD43}
    inside = max(spread[n].sum() for n in sets["alt-homogeneous14"])
    outside = min(spread[n].sum() for n in OOD43 if n not in sets["alt-homogeneous14"])
    assert inside <= outside
    # the diverse alternative is spread like myodex14, the homogeneous one is not
    total = lambda names: np.mean([spread[n] for n in names], axis=0).sum()
    assert total(sets["alt-homogeneous14"]) < total(sets["alt-diverse14"])
    task_sets.cache_clear()
    assert task_sets() == sets  # deterministic


def test_task_fields_and_myosuite_defects_fixed():
    task = get_task("piggybank-pass1")
    assert task.object == "piggybank"  # myosuite registers it with the wineglass
    fly = get_task("airplane-fly1")
    assert fly.horizon == len(fly.reference.times) - 1 == 99  # full reference, not myosuite's 75 steps
    assert fly.duration == pytest.approx(1.98)


def test_unknown_task_names_closest():
    with pytest.raises(UnknownTaskError, match="airplane-fly1"):
        get_task("airplane-fly")
    with pytest.raises(UnknownTaskError, match="myodex14"):
        resolve_tasks("myodex15")


def test_resolve_mixed_spec_dedups_in_order():
    names = [t.name for t in resolve_tasks("mouse-lift, myodex6,mouse-lift")]
    assert names[0] == "mouse-lift" and len(names) == 7 and len(set(names)) == 7


def test_reference_rejects_corrupt_file(tmp_path):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz"):
        ReferenceMotion.load(bad)
    np.savez(tmp_path / "short.npz", time=np.zeros(3))
    with pytest.raises(ValueError, match="lacks keys"):
        ReferenceMotion.load(tmp_path / "short.npz")
