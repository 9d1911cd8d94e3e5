//! The physics-informed loss of the remark after the paper's "Sensitivity analysis"
//! (Karpatne et al.): in a district heating network the supply temperature of a load is
//! always above its return (outlet) temperature, `Ts_<id> > Tc_<id>`.
//!
//! [`SupplyReturnPairs`] finds the pairs among a model's output names (through
//! `dhs-signals`), turns them into the trainer's [`rnn_core::OrderPenalty`] with the output
//! statistics (`Ts_<id>` upper, `Tc_<id>` lower: the penalty is the mean of
//! `relu(Tc_i − Ts_i)²` in K² over every load, step and window after the washout, weighted by
//! `[train] physics_loss.weight`), and counts the samples of a prediction that break the
//! order.

use dhs_signals::Signal;
use rnn_core::{Normalization, OrderPenalty};

use crate::error::PiRnnError;

/// The `(Ts_<id>, Tc_<id>)` output pairs of a model, one per load that has both outputs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SupplyReturnPairs {
    n_y: usize,
    /// `(load id, index of Ts_<id>, index of Tc_<id>)`, ascending id.
    pairs: Vec<(u32, usize, usize)>,
}

impl SupplyReturnPairs {
    /// The pairs among `outputs` (a model's output names). Errors if there is none, or if a
    /// load has one of the two temperatures without the other.
    pub fn from_outputs(outputs: &[String]) -> Result<SupplyReturnPairs, PiRnnError> {
        let find = |want: Signal| outputs.iter().position(|n| Signal::parse(n) == Some(want));
        let mut ids: Vec<u32> = outputs
            .iter()
            .filter_map(|n| match Signal::parse(n) {
                Some(Signal::Ts(id) | Signal::Tc(id)) => Some(id),
                _ => None,
            })
            .collect();
        ids.sort_unstable();
        ids.dedup();
        let mut pairs = Vec::with_capacity(ids.len());
        for id in ids {
            match (find(Signal::Ts(id)), find(Signal::Tc(id))) {
                (Some(ts), Some(tc)) => pairs.push((id, ts, tc)),
                (ts, _) => {
                    let missing = if ts.is_none() { Signal::Ts(id) } else { Signal::Tc(id) };
                    return Err(PiRnnError::Data {
                        reason: format!("the outputs have no `{missing}` to pair with load {id}"),
                    });
                }
            }
        }
        if pairs.is_empty() {
            return Err(PiRnnError::Data {
                reason: "the outputs hold no (Ts_<id>, Tc_<id>) pair".into(),
            });
        }
        Ok(SupplyReturnPairs { n_y: outputs.len(), pairs })
    }

    /// `(load id, index of Ts_<id>, index of Tc_<id>)` per pair, ascending id.
    pub fn pairs(&self) -> &[(u32, usize, usize)] {
        &self.pairs
    }

    /// The trainer's penalty with `Ts_<id>` above `Tc_<id>`, de-normalised with `outputs`
    /// (the statistics of every output, in output order).
    pub fn order_penalty(&self, outputs: &Normalization) -> Result<OrderPenalty, PiRnnError> {
        let pairs: Vec<(usize, usize)> = self.pairs.iter().map(|&(_, ts, tc)| (ts, tc)).collect();
        Ok(OrderPenalty::new(&pairs, outputs.mean(), outputs.std())?)
    }

    /// The largest `Tc_<id> − Ts_<id>` over the loads and the rows of `y` (physical outputs,
    /// row-major `T × n_y`): positive when the order breaks somewhere, −∞ for no rows.
    pub fn max_violation(&self, y: &[f64]) -> Result<f64, PiRnnError> {
        self.check_rows(y)?;
        Ok(y.chunks_exact(self.n_y)
            .flat_map(|row| self.pairs.iter().map(move |&(_, ts, tc)| row[tc] - row[ts]))
            .fold(f64::NEG_INFINITY, f64::max))
    }

    fn check_rows(&self, y: &[f64]) -> Result<(), PiRnnError> {
        if !y.len().is_multiple_of(self.n_y) {
            return Err(PiRnnError::Data {
                reason: format!("{} values are not rows of {} outputs", y.len(), self.n_y),
            });
        }
        Ok(())
    }

    /// The share (0 to 1) of the rows of `y` (physical outputs, row-major `T × n_y`) in which
    /// some load has `Tc_<id> > Ts_<id>`, and 0 for no rows.
    pub fn violation_share(&self, y: &[f64]) -> Result<f64, PiRnnError> {
        self.check_rows(y)?;
        let rows = y.len() / self.n_y;
        if rows == 0 {
            return Ok(0.0);
        }
        let bad = y
            .chunks_exact(self.n_y)
            .filter(|row| self.pairs.iter().any(|&(_, ts, tc)| row[tc] > row[ts]))
            .count();
        Ok(bad as f64 / rows as f64)
    }
}
