"""Models from Python: a model identified here predicts what ``cargo xtask predict`` predicts
from its directory; loading, stepping and the step Jacobians against finite differences."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import dhs_pirnn as dp

from conftest import TINY


def test_identified_model_predicts_what_cargo_xtask_predict_predicts(
    tiny_identified: dp.Identified,
    tiny_data: dict[str, np.ndarray],
    tmp_path: Path,
    xtask: Path,
) -> None:
    model_dir = tmp_path / "model"
    dp.save_model(tiny_identified, model_dir)
    inputs = tmp_path / "inputs.csv"
    names = ["time_s", "T0s", "P_1", "P_2"]
    with open(inputs, "w") as f:
        f.write(",".join(names) + "\n")
        for k in range(len(tiny_data["time_s"])):
            f.write(",".join(repr(float(tiny_data[n][k])) for n in names) + "\n")
    out = tmp_path / "pred.csv"
    cmd: list[str | Path] = [xtask, "predict", "--model", model_dir, "--inputs", inputs, "--out", out]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(out, newline="") as f:
        rows = list(csv.reader(f))
    model = dp.load_model(model_dir)
    got = dp.predict(model, tiny_data)
    assert rows[0] == ["time_s", *model.outputs]
    for j, name in enumerate(model.outputs, start=1):
        assert [r[j] for r in rows[1:]] == [f"{v:.4f}" for v in got[name]], name


def test_identification_records_its_history_and_metrics(tiny_identified: dp.Identified) -> None:
    assert len(tiny_identified.history) == 15
    assert [h[0] for h in tiny_identified.history] == list(range(1, 16))
    assert 1 <= tiny_identified.best_epoch <= 15
    best = max(h[3] for h in tiny_identified.history)
    assert tiny_identified.best_val_fit == best
    test = json.loads(tiny_identified.test_json)
    assert set(test) >= {"fit_mean", "r2_min", "r2_max", "per_output"}
    meta = json.loads(tiny_identified.model_json)
    assert meta["kind"] == "pi_gru" and meta["seed"] == 2


def test_a_saved_model_loads_back_to_the_same_predictions(
    tiny_identified: dp.Identified, tiny_data: dict[str, np.ndarray], tmp_path: Path
) -> None:
    dp.save_model(tiny_identified, tmp_path / "m")
    a = dp.predict(tiny_identified.model(), tiny_data)
    b = dp.predict(dp.load_model(tmp_path / "m"), tiny_data)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    m = dp.load_model(tmp_path / "m")
    assert (m.kind, m.tau_s, m.n_x, m.n_u, m.n_y) == ("pi_gru", 300.0, 10, 3, 8)


def test_steps_compose_to_the_free_run(tiny_model: dp.Model) -> None:
    rng = np.random.default_rng(0)
    u = np.column_stack(
        [rng.uniform(65, 85, 20), rng.uniform(30, 100, 20), rng.uniform(45, 150, 20)]
    )
    x0 = rng.normal(0.0, 0.3, tiny_model.n_x)
    y_run, x_final = tiny_model.simulate(u, x0)
    x = x0
    for k in range(len(u)):
        x, y = tiny_model.step(x, u[k])
        np.testing.assert_array_equal(y, y_run[k])
    np.testing.assert_array_equal(x, x_final)


def test_step_jacobians_match_central_differences(tiny_model: dp.Model) -> None:
    rng = np.random.default_rng(1)
    x = rng.normal(0.0, 0.3, tiny_model.n_x)
    u = np.array([75.0, 70.0, 110.0])
    a, b, c, d = tiny_model.step_jacobians(x, u)
    assert a.shape == (10, 10) and b.shape == (10, 3) and c.shape == (8, 10) and d.shape == (8, 3)

    def fd(f_x: bool, i: int, h: float) -> tuple[np.ndarray, np.ndarray]:
        xp, xm, up, um = x.copy(), x.copy(), u.copy(), u.copy()
        if f_x:
            xp[i] += h
            xm[i] -= h
        else:
            up[i] += h
            um[i] -= h
        (xn_p, y_p), (xn_m, y_m) = tiny_model.step(xp, up), tiny_model.step(xm, um)
        return (xn_p - xn_m) / (2 * h), (y_p - y_m) / (2 * h)

    for i in range(tiny_model.n_x):
        dx, dy = fd(True, i, 1e-6)
        np.testing.assert_allclose(a[:, i], dx, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(c[:, i], dy, rtol=1e-5, atol=1e-6)
    for i in range(tiny_model.n_u):
        dx, dy = fd(False, i, 1e-4)
        np.testing.assert_allclose(b[:, i], dx, rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(d[:, i], dy, rtol=1e-5, atol=1e-6)


def test_model_arrays_of_the_wrong_shape_raise(tiny_model: dp.Model) -> None:
    with pytest.raises(dp.DhsError, match="expected shape"):
        tiny_model.simulate(np.zeros((5, 2)))
    with pytest.raises(dp.DhsError, match="expected shape"):
        tiny_model.step(np.zeros(3), np.zeros(3))
    with pytest.raises(TypeError):
        tiny_model.simulate(np.zeros((5, 3), dtype=np.float32))


def test_identify_reports_progress_and_a_raising_callback_stops_it(
    tiny_network: dp.Network, tiny_data: dict[str, np.ndarray]
) -> None:
    seen: list[int] = []

    class Stop(Exception):
        pass

    def progress(epoch: int, loss: float, fit: float) -> None:
        seen.append(epoch)
        if epoch == 3:
            raise Stop

    with pytest.raises(Stop):
        dp.identify(
            tiny_network,
            tiny_data,
            TINY / "train" / "pi_gru.toml",
            epochs=50,
            progress=progress,
        )
    assert seen == [1, 2, 3]


def test_a_bad_training_config_raises(
    tiny_network: dp.Network, tiny_data: dict[str, np.ndarray], tmp_path: Path
) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text((TINY / "train" / "pi_gru.toml").read_text() + "\n[extra]\nx = 1\n")
    with pytest.raises(dp.DhsError, match="extra"):
        dp.identify(tiny_network, tiny_data, cfg, epochs=1)
