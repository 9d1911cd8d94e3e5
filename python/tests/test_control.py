"""Control from Python: one NMPC solve from a state, the closed-loop day with either policy,
progress and Ctrl-C."""

from __future__ import annotations

import signal

import numpy as np
import pytest

import dhs_pirnn as dp

from conftest import TINY


@pytest.fixture(scope="module")
def tiny_scenario(tiny_network: dp.Network) -> tuple[dp.Scenario, dp.DayProfile]:
    return dp.load_scenario(TINY / "control" / "scenario.toml", tiny_network)


def test_one_nmpc_solve_respects_the_bounds_and_applies_its_first_value(
    tiny_model: dp.Model,
    tiny_network: dp.Network,
    tiny_scenario: tuple[dp.Scenario, dp.DayProfile],
) -> None:
    sc, _ = tiny_scenario
    ctl = dp.Nmpc(tiny_model, tiny_network, sc)
    n = ctl.horizon_steps
    assert n == sc.horizon_steps == 12
    assert ctl.demand_inputs == ["P_1", "P_2"]
    price = np.where(np.arange(n) < 6, 120.0, 40.0)
    demand = np.tile([70.0, 110.0], (n, 1))
    rep = ctl.solve(np.zeros(tiny_model.n_x), 75.0, price, demand, np.full(n, 65.0))
    assert rep["status"] in ("Converged", "MaxIterations", "LineSearchFailed")
    assert rep["fallback"] is None
    plan = rep["plan_t0s_c"]
    assert plan.shape == (n,)
    assert rep["applied_t0s_c"] == plan[0]
    # Hard bounds [65, 85] °C and the rate limit of 5 K per step from the last value.
    assert np.all(plan >= 65.0 - 1e-9) and np.all(plan <= 85.0 + 1e-9)
    assert np.all(np.abs(np.diff(np.concatenate([[75.0], plan]))) <= 5.0 + 1e-9)
    obj = rep["objective"]
    assert obj["total_eur"] == pytest.approx(
        obj["economic_eur"] + obj["terminal_eur"] + obj["slack_eur"]
    )
    assert rep["predicted_outputs"].shape == (n, tiny_model.n_y)
    assert rep["solve_time_s"] > 0.0


def test_nmpc_inputs_of_the_wrong_shape_raise(
    tiny_model: dp.Model,
    tiny_network: dp.Network,
    tiny_scenario: tuple[dp.Scenario, dp.DayProfile],
) -> None:
    ctl = dp.Nmpc(tiny_model, tiny_network, tiny_scenario[0])
    n = ctl.horizon_steps
    ok = (np.zeros(tiny_model.n_x), 75.0, np.full(n, 50.0), np.ones((n, 2)), np.full(n, 65.0))
    with pytest.raises(dp.DhsError, match="expected shape"):
        ctl.solve(np.zeros(3), *ok[1:])
    with pytest.raises(dp.DhsError, match="expected shape"):
        ctl.solve(ok[0], ok[1], np.full(n + 1, 50.0), ok[3], ok[4])
    with pytest.raises(dp.DhsError, match="ts_min_c"):
        ctl.solve(*ok[:4], np.full((n, 3), 65.0))
    with pytest.raises(dp.DhsError):
        ctl.solve(ok[0], float("nan"), *ok[2:])


def test_the_rule_day_holds_its_supply_temperature(
    tiny_network: dp.Network, tiny_scenario: tuple[dp.Scenario, dp.DayProfile]
) -> None:
    sc, day = tiny_scenario
    done: list[int] = []
    run = dp.run_day(tiny_network, sc, day, "rule", progress=lambda k, cost: done.append(k))
    assert done == list(range(1, sc.steps + 1))
    assert np.all(run.t0s_c == sc.rule_t0s_c)
    assert run.status == ["rule"] * sc.steps
    s = run.summary
    assert s["controller"] == "rule"
    assert s["cost_eur"] > 0.0 and s["heat_mwh"] > 0.0
    assert run.trajectory_csv.count("\n") == sc.steps + 1


def test_the_nmpc_day_runs_on_the_identified_model(
    tiny_model: dp.Model,
    tiny_network: dp.Network,
    tiny_scenario: tuple[dp.Scenario, dp.DayProfile],
) -> None:
    sc, day = tiny_scenario
    sc.steps = 4
    try:
        run = dp.run_day(tiny_network, sc, day, "nmpc", model=tiny_model)
    finally:
        sc.steps = 12
    assert len(run.status) == 4
    assert run.summary["controller"] == "nmpc"
    assert np.all((run.t0s_c >= 65.0) & (run.t0s_c <= 85.0))
    assert np.all(run.solve_s > 0.0)


def test_ctrl_c_stops_the_day_with_keyboard_interrupt(
    tiny_network: dp.Network, tiny_scenario: tuple[dp.Scenario, dp.DayProfile]
) -> None:
    sc, day = tiny_scenario
    done: list[int] = []

    def progress(k: int, cost: float) -> None:
        done.append(k)
        if k == 2:
            signal.raise_signal(signal.SIGINT)

    # Python's own Ctrl-C handler, whatever the disposition this process inherited (a job
    # started in the background by a non-interactive shell ignores SIGINT).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            dp.run_day(tiny_network, sc, day, "rule", progress=progress)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert done == [1, 2]


def test_nmpc_policy_without_a_model_raises(
    tiny_network: dp.Network, tiny_scenario: tuple[dp.Scenario, dp.DayProfile]
) -> None:
    sc, day = tiny_scenario
    with pytest.raises(dp.DhsError, match="needs a model"):
        dp.run_day(tiny_network, sc, day, "nmpc")
