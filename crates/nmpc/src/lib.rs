//! `nmpc`: the economic nonlinear model predictive controller of the paper (`sec:MPC`,
//! `eq:mpc`), for any model of the [`rnn_core::SequenceModel`] trait, solved by a
//! multiple-shooting SQP with input blocking whose QPs are condensed and solved by clarabel.
//! Entry type: [`Controller`]. It never depends on the simulator: closed loops are assembled in
//! `xtask` and the top-level `tests/`.
//!
//! # The optimal-control problem
//!
//! At each sampling instant, with the model `x(k+1) = f(x(k), u(k))`, `y(k) = g(x(k), u(k))`
//! (physical units), inputs `u(k) = [T0s(k), P_1(k)..P_n(k)]` and the observer's state
//! `x(0) = x̂0`, the controller solves ([`NmpcConfig`] holds every number; defaults in brackets)
//!
//! ```text
//! min   Σ_{k=0}^{N-1} c_el(k) P0(k) τs / η  +  c_t Σ_i (Ts_i(N) − T*)²  +  Σ_k Σ_t (w1 s_t(k) + w2 s_t(k)²)
//! over  v_0..v_{nb-1} (T0s per block), x(1..N), s(k) >= 0
//! s.t.  x(k+1) = f(x(k), u(k)),  y(k) = g(x(k), u(k)),  x(0) = x̂0
//!       T0s(k) = v_{⌊k/N_b⌋}                                   input blocking [N = 72, N_b = 6: 12 blocks]
//!       T0s_min <= v_j <= T0s_max                               hard [65, 85] °C
//!       |v_j − v_{j−1}| <= ΔT,  |v_0 − T0s_applied| <= ΔT       hard [5 K]
//!       P0(k) = c_w q0(k) (T0s(k) − T0r(k))                     [c_w = 4186 J/(kg K)]
//!       T0r_min − s_1 <= T0r(k) <= T0r_max + s_1               soft [40, 70] °C
//!       P0_min − s_2 <= P0(k) <= P0_max + s_2                   soft [0.1, 10] MW
//!       Ts_min(k) − s_2+i <= Ts_i(k) <= Ts_max + s_2+i          soft [70 °C on day steps 84..=228, else 65; 85]
//! ```
//!
//! with c_el in €/MWh and P0 in MW, so the economic term is in € ([τs = 300 s, η = 2.5]);
//! [c_t = 10 €/K², T* = 75 °C]; slack weights w1 = 1000 € per K (or MW) and w2 = 100 € per K²
//! (or MW²) per step; a signal's two bounds share one slack (at most one side can be violated). `Ts_i(N)` is the supply temperature predicted at the last step, `y(N−1)`
//! (for a PyTorch-style RNN `y(N−1)` is the read-out of the state `x(N)`). The
//! lower Ts bound of step k uses the step of the day `(day_step + k) mod 288`.
//!
//! # The SQP
//!
//! The decision variables are those of multiple shooting, (v, x_1..x_N); slacks enter the QPs
//! only. Each iteration linearises the model at every shooting node (step Jacobians A, B, C, D
//! from the trait), builds a QP whose Hessian is the Gauss-Newton matrix of the quadratic terms
//! (exact for the terminal cost and the slack penalties) plus a Levenberg regulariser ρ‖Δv‖²/2,
//! with the bilinear economic term linearised (its exact Hessian is indefinite; dropping it keeps
//! the QP convex), solves it, and steps along (Δv, Δx) with a backtracking line search on the
//! l1 merit function J + μ Σ‖defects‖₁ (J with the slacks eliminated). It stops on the KKT
//! residual of the NLP at the iterate, evaluated with the QP's multipliers (stationarity,
//! complementarity, defects). Outcomes are [`SolveStatus`]es, never panics or errors; invalid data
//! is an [`NmpcError`].
//!
//! # Condensing and the QP
//!
//! The linearised shooting constraints `Δx_{k+1} = A_k Δx_k + b_k Δv_{j(k)} + d_k` (d_k the defects)
//! are eliminated by the forward sensitivity recursion `Δx_k = g_k + G_k Δv`, so the QP handed to
//! clarabel has only the blocked inputs and the slacks, ζ = (Δv, s):
//!
//! ```text
//! min ½ ζᵀ P ζ + qᵀ ζ   s.t.   A ζ <= b
//! ```
//!
//! with P dense on Δv (n_b × n_b) and diagonal on s, and A holding the hard box and rate rows,
//! one row per soft bound and step (Δv_j enters only the steps k >= j N_b) and the slack signs.
//! The pattern is fixed per (N, N_b, n): the clarabel solver is built once (presolve off, so that
//! `is_data_update_allowed()` holds) and each later QP only updates P, q, A and b in place.
//! Each solve starts from the previous plan and shooting states shifted by one step. If a solve
//! fails or exceeds its time budget, the controller applies the previous plan shifted by one step,
//! or the rule-based value (default 75 °C) when there is none, and reports the [`Fallback`].
//!
//! # Example
//!
//! ```
//! use nmpc::{Controller, NmpcConfig, SignalMap, SolveInput, SolveStatus};
//! use rnn_core::{ModelDims, SequenceModel, StepJacobians};
//!
//! /// One load: Ts+ = 0.8 Ts + 0.2 T0s − 0.004 P; outputs [T0r, q0, Ts, Tc, qc] with
//! /// T0r = Ts − 25 °C and q0 = 30 kg/s.
//! struct Toy;
//! impl SequenceModel for Toy {
//!     fn dims(&self) -> ModelDims { ModelDims { n_x: 1, n_u: 2, n_y: 5 } }
//!     fn scratch_len(&self) -> usize { 0 }
//!     fn step(&self, x: &[f64], u: &[f64], xn: &mut [f64], y: &mut [f64], _: &mut [f64]) {
//!         xn[0] = 0.8 * x[0] + 0.2 * u[0] - 0.004 * u[1];
//!         y.copy_from_slice(&[x[0] - 25.0, 30.0, x[0], 45.0, 5.0]);
//!     }
//!     fn step_jacobians(&self, x: &[f64], u: &[f64], xn: &mut [f64], y: &mut [f64],
//!                       j: &mut StepJacobians, s: &mut [f64]) {
//!         self.step(x, u, xn, y, s);
//!         j.a[(0, 0)] = 0.8; j.b[(0, 0)] = 0.2; j.b[(0, 1)] = -0.004;
//!         j.c[(0, 0)] = 1.0; j.c[(2, 0)] = 1.0;
//!     }
//! }
//!
//! let cfg = NmpcConfig { horizon_steps: 24, ..NmpcConfig::default() };
//! let mut ctl = Controller::new(&Toy, cfg, SignalMap::contract(1))?;
//! let price: Vec<f64> = (0..24).map(|k| if k < 12 { 40.0 } else { 120.0 }).collect();
//! let demand = vec![800.0; 24];
//! let input = SolveInput { x0: &[72.0], last_t0s_c: 75.0, price_eur_mwh: &price,
//!                          demand_kw: &demand, day_step: 0 };
//! let report = ctl.solve(&Toy, &input)?;
//! assert_eq!(report.status, SolveStatus::Converged);
//! assert!((65.0..=80.0).contains(&report.applied_t0s_c));
//! # Ok::<(), nmpc::NmpcError>(())
//! ```

// Index loops in the numerical modules mirror the matrix formulas they implement.
#![allow(clippy::needless_range_loop)]

mod blocking;
mod condense;
mod config;
mod controller;
mod error;
mod problem;
mod qp;
mod sqp;

#[cfg(test)]
mod tests;

#[cfg(any(test, feature = "test-support"))]
pub mod test_support;

pub use config::{NmpcConfig, SignalMap, SqpSettings};
pub use controller::{Controller, Fallback, SolveReport};
pub use error::NmpcError;
pub use problem::{ObjectiveParts, SolveInput};
pub use sqp::{KktResidual, PhaseTimings, SolveStatus};
