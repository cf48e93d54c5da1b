"""End to end: ``hocil learn stable-ds --from-world`` then ``hocil run --source ds --model``.

The demonstrations are synthesised from the planned end-effector path of
``worlds/empty_room.yaml`` (``hocil.pipeline.demos_from_world``, seeded),
the stable dynamical system of Eq. (4.43) is fitted and saved, and the saved
model is tracked and executed by the reference solver on the kinematic
executor. Measured (seed 0, 3 demonstrations): the fit converges in 650
BFGS iterations (1.2 s); the 30.5 s roll-out ends 1.7 mm from the goal (it
does not settle to 1 mm: the field is slow near its attractor) and is
tracked to 0.46 mm; 12 s in all.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from hocil.cli import EXIT_OK, main
from hocil_learn.ds import GMMDynamicalSystem
from hocil_learn.io import load_model

ROOT = Path(__file__).resolve().parents[1]
EMPTY_ROOM = ROOT / "worlds" / "empty_room.yaml"
GOAL = np.array([3.0, 2.5, 1.0])  # the world's goal end-effector position, m
#: End-effector distance from the goal at the end of the run, m (measured 1.7 mm).
GOAL_TOLERANCE = 5e-3


def _last_ee_position(tracking_csv: Path) -> np.ndarray:
    with tracking_csv.open() as fh:
        rows = list(csv.DictReader(fh))
    last = rows[-1]
    return np.array([float(last["ee_x"]), float(last["ee_y"]), float(last["ee_z"])])


def test_learn_stable_ds_from_world_then_run_it(tmp_path: Path, capsys) -> None:
    model_file = tmp_path / "ds.npz"
    argv = ["learn", "stable-ds", "--from-world", str(EMPTY_ROOM), "--demos-count", "3"]
    assert main([*argv, "--seed", "0", "--out", str(model_file)]) == EXIT_OK
    assert "Eq. (4.40) holds" in capsys.readouterr().out

    # Eq. (4.40) for the model as loaded from the file (not the in-memory fit).
    model = load_model(model_file)
    assert isinstance(model, GMMDynamicalSystem) and model.stable
    report = model.check_stability(raise_on_failure=True)
    assert report.ok
    sym = 0.5 * (model.A_ + np.swapaxes(model.A_, 1, 2))
    assert np.all(np.linalg.eigvalsh(sym) <= -model.stability_margin * (1.0 - 1e-9))
    scale = 1.0 + float(np.abs(model.b_).max())
    np.testing.assert_allclose(
        np.einsum("kij,j->ki", model.A_, model.attractor_) + model.b_, 0.0, atol=1e-9 * scale
    )
    # Theorem 3: V = |x - x*|^2 / 2 decreases everywhere (Eq. 4.41), seeded samples.
    x = model.attractor_ + np.random.default_rng(0).uniform(-8.0, 8.0, size=(2000, 3))
    assert np.all(np.sum((x - model.attractor_) * model.velocity(x), axis=1) < 0.0)
    assert model.fit_info_.success, model.fit_info_.message

    out = tmp_path / "run"
    run = ["run", str(EMPTY_ROOM), "--source", "ds", "--model", str(model_file)]
    code = main([*run, "--solver", "reference", "--rate", "250", "--no-plot", "--out", str(out)])
    assert code == EXIT_OK
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["tracked"] and metrics["source"] == "ds"
    assert metrics["executed_collision_free"] is True
    assert metrics["learned"]["kind"] == "stable-ds"
    np.testing.assert_allclose(metrics["learned"]["goal_position"], GOAL)
    assert metrics["ee_error_max_m"] < 2e-3  # tracking (measured 0.46 mm at 250 Hz)
    assert metrics["reference"]["goal_error_m"] < GOAL_TOLERANCE
    ee_final = _last_ee_position(out / "tracking.csv")
    assert np.linalg.norm(ee_final - GOAL) < GOAL_TOLERANCE
