"""`pavlov sim`'s picture: written, sized, and the run summary consistent with the run."""

from __future__ import annotations

import json

import matplotlib.image as mpimg
import numpy as np

from core.experiments.sim_snapshot import run_sim, wander
from core.world import load_world


def test_run_sim_writes_snapshot_and_summary(tmp_path):
    world = load_world()
    path = run_sim(world, seed=4, steps=120, out_dir=tmp_path / "out")
    image = mpimg.imread(path)
    assert image.shape[0] > 800 and image.shape[1] > 1200
    summary = json.loads((tmp_path / "out" / "run.json").read_text())
    assert summary["steps"] == 120 and summary["seed"] == 4
    run = wander(world, seed=4, steps=120)
    assert np.allclose(summary["final_true_pose"], run.true_path[-1])
    assert summary["odometry_error_m"] > 0.0
    assert len(summary["oracle_last"]) == 4
