"""The label statistics the synthetic labeller was fitted to (src/data/synthetic/labelstats.py), on labels
whose every figure is worked out by hand, and the generator's placement against the real ratio it copies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from src.data.synthetic.labelstats import label_stats, positions


def test_label_stats_of_two_hand_made_images():
    # image A: two rectangles at one position (centres 2 px apart along the opening, same angle), openings 40
    # and 44; image B: one rectangle, turned by 90 degrees. Grasps are (x, y, theta, w, h).
    a = np.array([[100.0, 100.0, 0.0, 40.0, 20.0], [102.0, 100.0, 0.0, 44.0, 22.0]])
    b = np.array([[200.0, 150.0, math.pi / 2, 40.0, 20.0]])
    s = label_stats([a, b])
    assert s["images"] == 2 and s["positives_per_image"]["mean"] == 1.5
    assert s["positives_per_image"]["histogram"] == {1: 1, 2: 1}
    assert s["positions_per_image"]["mean"] == 1.0 and s["rectangles_per_position"] == 1.5
    # within A's position: offsets -1 and +1 px along the opening, none along the jaw, no angle spread,
    # openings 40 and 44 about their mean 42: -2/42 and +2/42
    assert s["centre_std_along_opening_px"] == pytest.approx(1.0)
    assert s["centre_std_along_jaw_px"] == pytest.approx(0.0, abs=1e-12)
    assert s["angle_std_deg"] == pytest.approx(0.0, abs=1e-9)
    assert s["opening_relative_std"] == pytest.approx(2 / 42)
    assert s["jaw_over_opening_median"] == pytest.approx(0.5)
    # placement: the images' mean centres (101, 100) and (200, 150): std over images 49.5 px in x and 25 in y,
    # pooled sqrt((49.5^2 + 25^2) / 2) = 39.213; over the mean opening (40 + 44 + 40) / 3 = 41.333
    assert s["placement_std_px"] == pytest.approx(math.sqrt((49.5 ** 2 + 25 ** 2) / 2))
    assert s["placement_over_opening"] == pytest.approx(math.sqrt((49.5 ** 2 + 25 ** 2) / 2) / (124 / 3))


def test_positions_join_near_rectangles_of_one_angle_only():
    g = np.array([[0.0, 0.0, 0.0, 40.0, 20.0],        # 0 and 1: 10 px apart (< half of 40), same angle: one position
                  [10.0, 0.0, 0.0, 40.0, 20.0],
                  [10.0, 0.0, math.radians(30), 40.0, 20.0],   # 30 degrees off (> 20): another
                  [25.0, 0.0, 0.0, 40.0, 20.0]])      # 15 px from 1 (< 20), 25 from 0: joined through 1
    lab = positions(g)
    assert lab[0] == lab[1] == lab[3] and lab[2] != lab[0] and lab.max() == 1


@pytest.mark.slow      # over 0.8 s alone (docs/tests.md)
def test_the_generators_placement_spreads_its_objects_as_the_real_scenes_spread():
    """plan.PLACEMENT_HALF_RANGE was set so that the default set's placement_over_opening is the real scenes'
    0.942 (labelstats on 637 real scenes); version 4's +-60 x +-45 px gave 0.54. Checked on the plans of the
    default set's 885 images (no pixels rendered; measured 0.943): within 0.03 of the real ratio."""
    from src.data.synthetic.dataset import image_ids
    from src.data.synthetic.plan import plan_image
    from src.grasp import corners_to_grasps

    plans = [plan_image(i, 0) for i in image_ids(885)]
    s = label_stats([np.asarray(corners_to_grasps(p.pos)) for p in plans])
    assert s["placement_over_opening"] == pytest.approx(0.942, abs=0.03)
