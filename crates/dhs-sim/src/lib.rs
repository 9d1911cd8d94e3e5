//! `dhs-sim`: the thermo-hydraulic plant simulator of a district heating network and the
//! multilevel pseudo-random (MPRBS) identification data set.
//!
//! It replaces the paper's Modelica plant (`sec:dhs`, equations `eq:Tci` to `eq:ssdisc`):
//! the data of the identification experiments and the closed-loop days come from here. The
//! entry type is [`Simulator`], built from a validated [`dhs_graph::Network`] and a
//! [`SimConfig`]; [`generate_mprbs`] and [`simulate_table`] produce the time series of
//! `docs/formats.md` §4 ([`Dataset`]). The crate does no file I/O and never depends on the learning or
//! control crates. Units: C, kW (kg/s, m, s, Pa internally also W and J).
//!
//! ```
//! use dhs_graph::Network;
//! use dhs_sim::{SimConfig, Simulator};
//! let net = Network::from_toml_str(r#"
//!     name = "tiny"
//!     [[node]]
//!     id = 0
//!     kind = "station"
//!     [[node]]
//!     id = 1
//!     kind = "load"
//!     design_power_kw = 100.0
//!     return_setpoint_c = 45.0
//!     max_flow_kg_s = 0.8
//!     [[pipe]]
//!     from = 0
//!     to = 1
//!     length_m = 300.0
//!     diameter_m = 0.08
//! "#).unwrap();
//! let mut sim = Simulator::new(&net, SimConfig::default()).unwrap();
//! let steady = sim.init_steady(75.0, &[80.0]).unwrap();
//! assert!((steady.tc_c[0] - 45.0).abs() < 1e-9); // the controller meets its set-point
//! let out = sim.step(70.0, &[100.0]).unwrap(); // 300 s with T0s = 70 C, P = 100 kW
//! assert!(out.ts_c[0] < 75.0 && out.qc_kg_s[0] <= 0.8);
//! ```
//!
//! # Model
//!
//! ## Hydraulics (incompressible, quasi-static)
//! Load flows `q_i^c` are the states of the substation controllers. The supply network carries
//! them from the station (`q0 = sum_i q_i^c`, `eq:q0`) and the return network carries the
//! same pipe flows reversed (paper assumption 2). Pipe flows `q_p` (kg/s, positive in the
//! declared `from -> to` direction) are found as
//! - tree flows: on a BFS spanning tree rooted at the station, the flow into each subtree
//!   equals the sum of the withdrawals inside it (mass conservation, `eq:qs`);
//! - loop flows: each pipe outside the tree closes one fundamental loop `l`; the loop flows
//!   `x_l` are added along it, `q = q_tree + B^T x`, and solve `r(x) = B dp(q) = 0` (head
//!   losses around every independent loop sum to zero) by Newton,
//!   `J = B diag(dp'(q)) B^T` (symmetric positive definite because dp' > 0), faer's Cholesky,
//!   backtracking on the scaled residual, warm start from the previous step. Converged when
//!   `|r_l| <= tol * sum_{p in l} |dp_p| + 1e-9 Pa` (`newton_tolerance`, 1e-12).
//!   Non-convergence is a status ([`HydraulicStatus`]), not an error.
//!
//! Friction (Darcy-Weisbach): `dp = f(Re) (L/D) rho v^2 / 2`, `v = q / (rho A)`,
//! `Re = 4 |q| / (pi D mu)`. With `phi(Re) = f Re^2`: `dp = sign(q) L phi(Re) /
//! (2 rho A^2 D (4 / (pi D mu))^2)`. Laminar `f = 64/Re` (`phi = 64 Re`, so `dp` is linear
//! in `q` and zero flow has a finite positive slope: no NaN, Newton well posed) for
//! `Re <= 2000`; Swamee-Jain `f = 0.25 / log10(eps/(3.7 D) + 5.74 Re^-0.9)^2` for
//! `Re >= 4000` (within 2-3 % of Colebrook-White); in between a cubic Hermite interpolant of
//! `phi` matching values and slopes, so `dp(q)` is odd, C1 and strictly increasing and Newton
//! converges quadratically everywhere. Because flow runs from high to low pressure, the
//! flow directions always form a directed acyclic graph; any pipe may reverse, the declared
//! direction is never assumed.
//!
//! Node pressures follow from the tree drops; the station pump head is
//! `2 max_i (p_0 - p_i) + dp_min` (supply plus identical return drop to the critical load
//! plus `min_substation_dp_pa`), Pa.
//!
//! ## Thermal: finite volumes with implicit upwind
//! Each pipe (supply and return twin) of length L is cut into `N = max(1, round(L/dx))` equal
//! cells (`cell_length_m`) for `rho c_w A dT/dt + c_w q dT/dx = -U pi D (T - T_g)`. With the
//! flows held over an internal step `dt`, cell k counted from the upwind end obeys the
//! implicit (backward Euler) upwind balance
//!
//! `C (T_k - T_k_old)/dt = c_w |q| (T_{k-1} - T_k) - G (T_k - T_g)`,
//! `C = rho c_w A dx` (J/K), `G = U pi D dx` (W/K),
//!
//! so `T_k = (a T_k_old + b T_{k-1} + G T_g) / (a + b + G)`, `a = C/dt`, `b = c_w |q|`:
//! a lower-bidiagonal system solved exactly by one sweep from the upwind end. Every new value
//! is a convex combination of old values, the upwind value and `T_g`, which gives
//! unconditional stability for any flow and any `dt` and the discrete maximum principle (no
//! new extrema). Summing over the cells telescopes the fluxes, so the scheme conserves energy
//! exactly: stored heat changes by inflow minus outflow minus ground loss, at round-off.
//! The price is numerical diffusion `D_num ~ v dx/2 + v^2 dt/2` (m^2/s); the defaults
//! `dx = 10 m`, `dt <= 15 s` keep the front width on AROMA's longest paths around a minute,
//! well below the 300 s sample. The steady state of the scheme (`a = 0`) is
//! `T_k - T_g = (T_{k-1} - T_g)/(1 + G/b)`, which tends to the exact exponential profile as
//! `dx -> 0` (tests).
//!
//! Nodes hold no water and mix ideally: a node's temperature is the mass-weighted mean of its
//! inflows (pipe outlets, the station's injection `q0` at `T0s` in the supply network, a
//! load's outflow at `T_c` in the return network). Nodes are processed in a topological order
//! of the current flow directions (Kahn's algorithm, recomputed whenever a direction changes;
//! the return network uses the reversed order), each node right before the pipes leaving it,
//! so one pass solves the whole implicit step. Pipes with `|q| <= 1e-9 kg/s` are stagnant:
//! their cells only relax towards the ground, `T <- (a T + G T_g)/(a + G)`; a node without
//! inflow takes the mean of the cells touching it. Should round-off ever produce a directed
//! cycle, the lowest unprocessed node is taken with its inflows at their previous values
//! (still a convex combination: bounded, never NaN).
//!
//! ## Pipe walls (optional: `[pipe_wall]` in the network)
//! With a pipe-wall model every cell also has a steel wall temperature `W_k` between its
//! water and the ground, as the plug-flow pipes of the Modelica district heating libraries
//! (Buildings, AixLib) carry the heat capacity of the pipe wall:
//!
//! `C (T_k - T_k_old)/dt = b (T_{k-1} - T_k) - H (T_k - W_k)`,
//! `C_w (W_k - W_k_old)/dt = H (T_k - W_k) - G_w (W_k - T_g)`,
//!
//! `C_w = rho_s c_s pi s (d + s) dx` (steel of thickness s around the bore d; `s` is the
//! pipe's `wall_thickness_m`, default the EN 253 wall of the nearest size), `H = h pi d dx`
//! (water-side film coefficient h), and `1/G_w = 1/G - 1/H`: film and wall-to-ground
//! conductances in series give back the pipe's overall `G = U pi D dx`, so the steady state
//! (`a = 0`) is exactly the wall-less one and only the dynamics change. Eliminating
//! `W_k = (a_w W_k_old + H T_k + G_w T_g)/(a_w + H + G_w)`, `a_w = C_w/dt`, leaves one
//! equation per cell of the same lower-bidiagonal form, again solved by one upwind sweep with
//! every new water and wall value a convex combination of old values, the upwind value and
//! `T_g` (stability, maximum principle). The ground loss is `G_w (W - T_g)` summed over the
//! walls, the stored heat includes `C_w W`, and the energy balance holds at round-off as
//! before (tests: the two-node step response of a one-cell pipe against its matrix
//! exponential, first order in `dt`; the steady state; energy and extrema over an MPRBS run).
//!
//! ## Substations (loads)
//! Each load has one of three substation types (`substation` in the network TOML), and a
//! valve range `[q_min, q_max]` (below).
//!
//! **Return control** (`return_control`, the default; the paper's `eq:Tci`-`eq:qci`):
//! `T_c = T_s - P/(q c_w)` (`eq:Tci`), limited below by what a heat exchanger can do:
//! `T_c >= min(T_min, T_s)` with `T_min = min_outlet_c` (25 C, the building's secondary
//! return). If the limit binds the load receives `q c_w (T_s - T_c)` and the rest of `P` is
//! reported as unmet; `P = 0` gives `T_c = T_s`. The local flow controller (`eq:qci`) is a
//! first-order closed loop with time constant `tau_c = controller_time_constant_s` (600 s):
//!
//! `dq/dt = (q* - q)/tau_c`, `q* = clamp(P / (c_w (T_s - T_c*)), q_min, q_max)`,
//!
//! integrated exactly over each internal step, `q <- q* + (q - q*) exp(-dt/tau_c)`. `q*` is
//! the flow that meets `T_c = T_c*` at the present `T_s` and `P`: linearised around the
//! set-point, a PI controller on `T_c - T_c*` with gain scheduling `K ~ q/(T_s - T_c)`
//! produces exactly this closed loop. If `T_s - T_c* <= controller_min_delta_k` the
//! controller opens fully. The valve limits are `q_max = max_flow_kg_s` of the network
//! (AROMA: the design flow for 75 -> 45 C) or `unlimited_flow_factor` times the design flow
//! `P_design/(c_w design_delta_t_k)`, and `q_min = min_flow_fraction q_max` (2 %: a bypass
//! that keeps the service pipe warm; 0 is allowed, then flows decay to zero and the water
//! cools towards the ground). The lag and the valve limit make `T_c` move by several kelvin
//! after demand and supply steps, deterministically (with an ideal fast controller the
//! outputs would be unidentifiable). A load's `min_flow_kg_s`, when given, replaces
//! `min_flow_fraction q_max` as its `q_min` (a minimum above `q_max` is an error).
//!
//! **Fixed cooling** (`fixed_delta_t`, the consumer of the usual multi-tool benchmarks): the
//! flow follows the demand without lag, `q = clamp(P/(c_w dT), q_min, q_max)`, and the
//! consumer takes `min(P, c_w q dT)` at `T_s - dT`; flow above `P/(c_w dT)` bypasses it, so
//! `T_c = T_s - min(P, c_w q dT)/(c_w q)`: `T_s - dT` within the valve range, warmer on the
//! bypass flow, and at `q_max` the rest of `P` is unmet. No `min_outlet_c` floor.
//!
//! **Heat exchanger** (`heat_exchanger`): a counter-flow exchanger of conductance UA to a
//! secondary circuit held at its supply and return set-points `T_ss`, `T_sr`, whose capacity
//! flow is therefore `C_s = P/(T_ss - T_sr)`. With the primary capacity flow `C_p = c_w q`,
//! effectiveness-NTU gives the heat it can pass,
//!
//! `Q(q) = eps C_min (T_s - T_sr)`, `eps = (1 - e)/(1 - C_r e)`, `e = exp(-NTU (1 - C_r))`,
//! `NTU = UA/C_min`, `C_r = C_min/C_max` (`NTU/(1 + NTU)` when balanced),
//!
//! and the load takes `min(P, Q(q))`, `T_c = T_s - min(P, Q(q))/(c_w q)` (never below
//! `T_sr`). The primary valve's flow controller steers, with the same first-order lag, to the
//! `q*` at which `Q(q*) = P` (strictly increasing in q: regula falsi on `[0, q_max]`), or to
//! `q_max` if even that cannot pass P. Without `ua_kw_k` the exchanger is sized at the
//! design point: `P_design` with the secondary at its set-points and the primary at the
//! design flow `P_design/(c_w design_delta_t_k)` leaving at `T_sr + 5 K`, so
//! `UA = P_design / LMTD` (tested against an RK4 integration of the exchanger's ODEs).
//!
//! ## Station and time stepping
//! `T0s` is an input; `q0 = sum q_i^c`; `T0r` is the mixed return temperature arriving at the
//! station; `P0 = c_w q0 (T0s - T0r)` (`eq:P0`). Inputs are held over a sample of
//! `tau_s` (300 s), split into `ceil(tau_s / internal_step_s)` internal steps. Per internal
//! step: hydraulics for the present controller flows, supply sweep, substations, return sweep,
//! energy bookkeeping, controller update. [`Simulator::step_linear_for`] instead ramps the
//! inputs linearly over the sample, internal step j of n taking the values at its midpoint
//! `(j + 1/2)/n` (exactly n held samples of `tau/n`; the midpoint rule integrates a linear
//! demand ramp exactly); [`simulate_table`] uses it between rows with
//! `input_interpolation = "linear"` ([`InputInterpolation`]). [`Outputs`] holds the values at
//! the end of the sample, sample means of the powers, per-pipe flows, drops, heat losses and
//! reversal fractions, per-load pressures and delivered and unmet heat, every node's supply and
//! return temperature, the pump head and the largest node mass imbalance. Pressures are
//! relative to the station (supply outlet 0 in the supply network, return inlet 0 in the
//! return network); a load's differential pressure is `pump head - 2 x supply drop`.
//!
//! Time stamps of the tables ([`Dataset`], and the closed loop's trajectory of `dhs-control`):
//! the row at `time_s = t` holds the inputs applied from t to the next row's time and the
//! outputs at the end of that interval; [`Outputs::time_s`] is that end time on the
//! simulator's clock. [`OutputSelection`] chooses the standard or the full columns. [`Simulator::init_steady`] finds the steady state
//! of constant inputs (fixed point of controller flows and the `a = 0` sweep);
//! [`Simulator::snapshot`]/[`Simulator::restore`] copy the full state. Stepping allocates
//! nothing.
//!
//! ## MPRBS data set
//! [`MprbsGenerator`]: multilevel sequences on `T0s` and on each load's demand as a fraction
//! of its design power (levels, ranges and hold times in [`MprbsConfig`], defaults in
//! `configs/data/aroma_mprbs.toml`), one seeded `ChaCha8Rng`. [`generate_mprbs`] initialises at
//! the steady state of the first input, discards `warmup_samples`, records the rest and the
//! fraction of time every pipe's flow was reversed.

mod config;
mod dataset;
mod error;
mod hydraulics;
pub mod limits;
mod mprbs;
mod sim;

pub use config::{InputInterpolation, SimConfig};
pub use dataset::{
    Dataset, OutputSelection, full_output_columns, generate_mprbs, generate_mprbs_with,
    generate_mprbs_with_demand, input_columns, output_columns, output_columns_for, simulate_table,
    simulate_table_with,
};
pub use error::SimError;
pub use hydraulics::HydraulicStatus;
pub use mprbs::{MprbsConfig, MprbsGenerator, Multilevel};
pub use sim::{Outputs, Simulator, Snapshot};

#[cfg(any(test, feature = "bench"))]
pub mod workload;

#[cfg(test)]
mod tests;
