"""The plant from Python: equal to ``cargo xtask simulate`` and ``generate-data`` to the last
written digit, the energy balance at the station, and bad arrays raising."""

from __future__ import annotations

import csv
import subprocess
from pathlib import Path

import numpy as np
import pytest

import dhs_pirnn as dp

from conftest import TINY


def _inputs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Held random steps of T0s in [65, 85] °C and demands in [30, 100] % of design."""
    rng = np.random.default_rng(seed)
    time_s = 300.0 * np.arange(n)
    t0s = np.repeat(rng.uniform(65.0, 85.0, n // 6 + 1), 6)[:n]
    design = np.array([100.0, 150.0])
    demand = np.repeat(rng.uniform(0.3, 1.0, (n // 4 + 1, 2)), 4, axis=0)[:n] * design
    return time_s, t0s, np.ascontiguousarray(demand)


def _written(v: float) -> str:
    """A value as the CLI writes it: 4 decimals, |v| < 5e-5 as 0."""
    return f"{0.0 if abs(v) < 5e-5 else v:.4f}"


def _read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_simulate_equals_cargo_xtask_simulate_to_the_last_digit(
    tiny_network: dp.Network, tmp_path: Path, xtask: Path
) -> None:
    time_s, t0s, demand = _inputs(120, 1)
    src = tmp_path / "inputs.csv"
    with open(src, "w") as f:
        f.write("time_s,T0s,P_1,P_2\n")
        for k in range(len(time_s)):
            row = [time_s[k], t0s[k], demand[k, 0], demand[k, 1]]
            f.write(",".join(repr(float(v)) for v in row) + "\n")
    out = tmp_path / "out.csv"
    subprocess.run(
        [xtask, "simulate", "--network", TINY / "network.toml", "--inputs", src, "--out", out],
        check=True,
        capture_output=True,
    )
    header, rows = _read_csv(out)
    got = dp.simulate(tiny_network, time_s, t0s, demand)
    assert list(got) == header
    assert len(rows) == len(time_s)
    for j, name in enumerate(header):
        col = got[name]
        if name == "time_s":
            assert [float(r[j]) for r in rows] == list(col)
        else:
            assert [r[j] for r in rows] == [_written(v) for v in col], name


def test_generate_mprbs_equals_cargo_xtask_generate_data(
    tiny_network: dp.Network, tmp_path: Path, xtask: Path
) -> None:
    out = tmp_path / "mprbs.csv"
    cmd: list[str | Path] = [xtask, "generate-data", "--network", TINY / "network.toml", "--samples", "200"]
    cmd += ["--seed", "5", "--config", TINY / "mprbs.toml", "--out", out]
    subprocess.run(cmd, check=True, capture_output=True)
    header, rows = _read_csv(out)
    got = dp.generate_mprbs(tiny_network, 200, 5, config=TINY / "mprbs.toml")
    assert list(got) == header
    for j, name in enumerate(header[1:], start=1):
        assert [r[j] for r in rows] == [_written(v) for v in got[name]], name


def test_station_power_is_the_flow_times_the_temperature_drop(
    tiny_network: dp.Network,
) -> None:
    # P0 = c_w q0 (T0s - T0r) with the default fluid's c_w = 4186 J/(kg K), in kW.
    time_s, t0s, demand = _inputs(60, 2)
    out = dp.simulate(tiny_network, time_s, t0s, demand)
    p0 = 4186.0 * out["q0"] * (out["T0s"] - out["T0r"]) / 1000.0
    np.testing.assert_allclose(out["P0"], p0, rtol=1e-9, atol=1e-9)
    # The heat loss to the ground is positive and far below the delivered power.
    assert np.all(out["P_loss"] > 0.0)
    assert np.all(out["P_loss"] < 0.2 * out["P0"])


def test_mprbs_is_deterministic_in_its_seed(tiny_network: dp.Network) -> None:
    a = dp.generate_mprbs(tiny_network, 50, 7)
    b = dp.generate_mprbs(tiny_network, 50, 7)
    c = dp.generate_mprbs(tiny_network, 50, 8)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["T0s"], c["T0s"])


def test_a_strided_demand_array_gives_the_same_result(tiny_network: dp.Network) -> None:
    time_s, t0s, demand = _inputs(30, 3)
    fortran = np.asfortranarray(demand)
    assert not fortran.flags.c_contiguous
    a = dp.simulate(tiny_network, time_s, t0s, demand)
    b = dp.simulate(tiny_network, time_s, t0s, fortran)
    assert all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    "shape_case", ["too_few_loads", "too_many_rows", "one_dimensional", "t0s_too_short"]
)
def test_arrays_of_the_wrong_shape_raise(tiny_network: dp.Network, shape_case: str) -> None:
    time_s, t0s, demand = _inputs(10, 4)
    args: dict[str, np.ndarray] = {"time_s": time_s, "t0s_c": t0s, "demand_kw": demand}
    if shape_case == "too_few_loads":
        args["demand_kw"] = np.ascontiguousarray(demand[:, :1])
    elif shape_case == "too_many_rows":
        args["demand_kw"] = np.vstack([demand, demand])
    elif shape_case == "one_dimensional":
        args["demand_kw"] = demand[:, 0].copy()
    else:
        args["t0s_c"] = t0s[:5].copy()
    with pytest.raises((dp.DhsError, TypeError)) as err:
        dp._native.simulate(tiny_network, args["time_s"], args["t0s_c"], args["demand_kw"])
    if shape_case != "one_dimensional":
        assert "expected shape" in str(err.value)


@pytest.mark.parametrize("dtype", [np.float32, np.int64, object])
def test_arrays_of_the_wrong_dtype_raise_type_error(
    tiny_network: dp.Network, dtype: type
) -> None:
    time_s, t0s, demand = _inputs(10, 5)
    with pytest.raises(TypeError):
        dp.simulate(tiny_network, time_s, t0s.astype(dtype), demand)


def test_nan_and_negative_inputs_raise_with_the_row(tiny_network: dp.Network) -> None:
    time_s, t0s, demand = _inputs(10, 6)
    t0s[4] = np.nan
    with pytest.raises(dp.DhsError, match="row"):
        dp.simulate(tiny_network, time_s, t0s, demand)
    time_s2, t0s2, demand2 = _inputs(10, 6)
    time_s2[3] = time_s2[2]
    with pytest.raises(dp.DhsError, match="row"):
        dp.simulate(tiny_network, time_s2, t0s2, demand2)


def test_to_dataframe_holds_the_columns_in_order(tiny_network: dp.Network) -> None:
    pd = pytest.importorskip("pandas")
    data = dp.generate_mprbs(tiny_network, 20, 3)
    frame = dp.to_dataframe(data)
    assert isinstance(frame, pd.DataFrame)
    assert list(frame.columns) == list(data)
    for name, values in data.items():
        np.testing.assert_array_equal(frame[name].to_numpy(), values)
