"""Learning-curve figures plot the run's numbers: checked on a run directory with known metrics."""

import csv
import json

import numpy as np
import pytest

from myodex.plotting import plot_learning_curves
from myodex.rl.run_dir import METRIC_COLUMNS
from pngcheck import LINE_COLOURS, blended_pixels, colour_pixels, ink, read_png


@pytest.fixture
def run(tmp_path):
    """Two tasks over three evaluations: 'rising' goes from S 0 to 1, 'flat' stays at 0."""
    (tmp_path / "config.json").write_text(json.dumps({"tasks": "rising,flat"}))
    with open(tmp_path / "metrics.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=METRIC_COLUMNS)
        writer.writeheader()
        for it, samples in enumerate((0, 4096, 8192)):
            for task, success in (("rising", it / 2), ("flat", 0.0)):
                writer.writerow({"iteration": it, "samples": samples, "task": task, "mode": "deterministic",
                                 "success": success, "object_error": 0.1 - 0.04 * success, "orientation_error": 0.5,
                                 "solved": success >= 0.8, "return": 10.0, "episode_length": 50.0, "episodes": 2,
                                 "wall_time_s": 1.0, "max_lift": 0.01, "steps_off_table": 0, "lifted_success": 0.0})
    return tmp_path


def test_learning_curves_show_each_tasks_values(run, tmp_path):
    out = plot_learning_curves(run, tmp_path / "figures" / "curves.png")
    assert out == tmp_path / "figures" / "curves.png"
    image = read_png(out, (1920, 540))  # 16 x 4.5 in at 120 dpi
    assert 0.01 < ink(image) < 0.5
    assert colour_pixels(image, "#000000", tolerance=40) > 1000  # the task mean (and the text)
    # tasks in name order: 'flat' is the first line colour, 'rising' the second (drawn with alpha 0.7)
    panel = image[:, : image.shape[1] // 4]  # the success panel, left of the legend
    flat_rows, _ = np.nonzero(blended_pixels(panel, LINE_COLOURS[0]))
    rising_rows, _ = np.nonzero(blended_pixels(panel, LINE_COLOURS[1]))
    assert flat_rows.size > 100 and rising_rows.size > 100
    assert np.ptp(flat_rows) < 10  # S 0 throughout: a horizontal line
    assert np.ptp(rising_rows) > 200  # S 0 -> 1: most of the axes' height
    assert abs(np.median(flat_rows) - rising_rows.max()) < 15  # both start at S 0 (0.03 of S is 11 px)


def test_learning_curves_need_rows_of_the_mode(run):
    with pytest.raises(ValueError, match="no stochastic evaluation rows"):
        plot_learning_curves(run, mode="stochastic")
