//! The globalisation of the SQP step: the l1 merit function, the backtracking line search
//! along the QP's step and the second-order correction of a rejected full step (module doc of
//! [`super`]).

use std::time::{Duration, Instant};

use rnn_core::SequenceModel;

use super::{PhaseTimings, PointValue, Workspace};
use crate::problem::{ETA_T0R, ETA_TS, gather_eta, p0_mw};
use crate::qp::QpOutcome;

impl Workspace {
    /// Takes the QP's step Δv (and Δx without rollouts), raises the penalty `mu` so that the
    /// predicted decrease is positive (module doc) and returns the merit data of the line
    /// search from `cur`.
    pub(super) fn step_merit(&mut self, cur: &PointValue, mu: &mut f64) -> Merit {
        let nb = self.qp.layout.n_blocks;
        let zeta = self.qp_solver.x();
        self.dv.copy_from_slice(&zeta[..nb]);
        let dm = self.qp.model_value(zeta) - cur.objective.total();
        if !self.cfg.sqp.rollout_trial {
            self.expand_step();
        }
        if cur.defect_l1 > 0.0 {
            *mu = mu.max(dm / (0.5 * cur.defect_l1));
        }
        let pred = (-dm + *mu * cur.defect_l1).max(0.0);
        let phi0 = cur.objective.total() + *mu * cur.defect_l1;
        Merit { mu: *mu, phi0, pred }
    }

    /// Backtracking line search along Δv on the l1 merit function, with one second-order
    /// correction of a rejected full step that violates soft bounds. Returns the accepted trial
    /// point (in the trial buffers) and its step length, or `None` when the step became
    /// shorter than `min_step` or the budget ran out. Counts its QP solves in `soc_solves`.
    pub(super) fn line_search<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        merit: Merit,
        deadline: &Deadline,
        timings: &mut PhaseTimings,
        soc_solves: &mut usize,
    ) -> Option<(PointValue, f64)> {
        let s = self.cfg.sqp.clone();
        let nb = self.qp.layout.n_blocks;
        let nx = self.dims.n_x;
        let mut alpha = 1.0;
        loop {
            for j in 0..nb {
                self.v_trial[j] = self.v[j] + alpha * self.dv[j];
            }
            Self::project_hard(&self.cfg, self.last_t0s, &mut self.v_trial);
            let pv = if s.rollout_trial {
                self.xs_trial[..nx].copy_from_slice(&self.xs[..nx]);
                self.evaluate_trial(model, Some(1.0 - alpha))
            } else {
                for (xt, (x, d)) in self.xs_trial.iter_mut().zip(self.xs.iter().zip(&self.dx)) {
                    *xt = x + alpha * d;
                }
                self.evaluate_trial(model, None)
            };
            if merit.accepts(&pv, alpha, s.armijo) {
                return Some((pv, alpha));
            }
            if alpha == 1.0 && s.second_order_correction && pv.objective.slack_eur > 0.0 {
                *soc_solves += 1;
                if let Some(pc) = self.second_order_correction(model, merit, deadline, timings) {
                    return Some((pc, alpha));
                }
            }
            alpha *= s.backtrack;
            if alpha < s.min_step || deadline.passed() {
                return None;
            }
        }
    }

    /// The second-order correction of a rejected full step (Nocedal & Wright, 18.3): the QP
    /// corrected for the signals' curvature along the step ([`Workspace::correct_soft_rows`];
    /// same P, q, A) is solved again and its full step tried. Returns the corrected trial
    /// point when the merit function accepts it.
    pub(super) fn second_order_correction<M: SequenceModel + ?Sized>(
        &mut self,
        model: &M,
        merit: Merit,
        deadline: &Deadline,
        timings: &mut PhaseTimings,
    ) -> Option<PointValue> {
        self.correct_soft_rows();
        let t_qp = Instant::now();
        let outcome = self.solve_qp(deadline.remaining_s());
        timings.qp_s += t_qp.elapsed().as_secs_f64();
        if outcome != QpOutcome::Solved {
            return None;
        }
        if self.cfg.sqp.quasi_newton {
            self.keep_lagrangian_gradient();
        }
        let nb = self.qp.layout.n_blocks;
        let nx = self.dims.n_x;
        let zeta = self.qp_solver.x();
        for j in 0..nb {
            self.v_trial[j] = self.v[j] + zeta[j];
        }
        Self::project_hard(&self.cfg, self.last_t0s, &mut self.v_trial);
        self.xs_trial[..nx].copy_from_slice(&self.xs[..nx]);
        let pc = self.evaluate_trial(model, Some(0.0));
        merit.accepts(&pc, 1.0, self.cfg.sqp.armijo).then_some(pc)
    }

    /// Second-order correction of the soft rows (Nocedal & Wright, 18.3): after the full step
    /// `dv` was rejected with the trial's outputs in `ys_trial`, shifts each soft row's bound
    /// by the nonlinearity e = σ(trial) − σ_lin(dv) of its signal, so that the corrected QP
    /// sees the curvature of the signal along the step; returns the largest |e|.
    pub(super) fn correct_soft_rows(&mut self) -> f64 {
        let layout = self.qp.layout;
        let (nb, n) = (layout.n_blocks, layout.n_loads);
        let (ny, n_sel, ncol, nsr) = (self.dims.n_y, 2 + n, 1 + nb, layout.soft_rows_per_step());
        let mut emax = 0.0f64;
        for k in 0..layout.n_steps {
            let t0s = self.v_trial[self.blocking.block_of(k)];
            let (y, dsum) = (&self.ys_trial[k * ny..(k + 1) * ny], self.steps.demand_sum_kw[k]);
            gather_eta(&self.cfg, &self.map, dsum, t0s, y, &mut self.eta);
            let sig = &self.cond.sig[k * n_sel * ncol..(k + 1) * n_sel * ncol];
            let sig0 = &self.cond.sig0[k * n_sel..(k + 1) * n_sel];
            for r in 0..nsr {
                let (sg, lower) = layout.signal_of_soft_row(r);
                let trial = match sg {
                    0 => self.eta[ETA_T0R],
                    1 => p0_mw(&self.eta),
                    _ => self.eta[ETA_TS + sg - 2],
                };
                let row = &sig[sg * ncol..(sg + 1) * ncol];
                let mut lin = sig0[sg] + row[0];
                for j in 0..nb {
                    lin += row[1 + j] * self.dv[j];
                }
                let e = trial - lin;
                emax = emax.max(e.abs());
                let b = &mut self.qp.b[layout.soft_row0() + k * nsr + r];
                *b += if lower { e } else { -e };
            }
        }
        emax
    }
}

/// The merit function φ = J + μ ‖d‖₁ of one line search: the penalty μ, φ at the iterate and
/// the predicted decrease.
#[derive(Debug, Clone, Copy)]
pub(super) struct Merit {
    mu: f64,
    phi0: f64,
    pred: f64,
}

impl Merit {
    /// The Armijo condition φ(w + αΔw) <= φ(w) − σ α pred at the trial point `pv`.
    pub(super) fn accepts(&self, pv: &PointValue, alpha: f64, armijo: f64) -> bool {
        let phi = pv.objective.total() + self.mu * pv.defect_l1;
        phi.is_finite() && phi <= self.phi0 - armijo * alpha * self.pred
    }
}

/// The wall-clock budget of one SQP run.
#[derive(Debug, Clone, Copy)]
pub(super) struct Deadline {
    start: Instant,
    budget: Duration,
}

impl Deadline {
    /// The budget `budget` from `start`.
    pub(super) fn new(start: Instant, budget: Duration) -> Deadline {
        Deadline { start, budget }
    }

    /// Whether the budget is spent.
    pub(super) fn passed(&self) -> bool {
        self.start.elapsed() > self.budget
    }

    /// Seconds left (0 when spent).
    pub(super) fn remaining_s(&self) -> f64 {
        self.budget.saturating_sub(self.start.elapsed()).as_secs_f64()
    }
}
