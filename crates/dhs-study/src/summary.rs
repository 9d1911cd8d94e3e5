//! The typed summaries the stages of `reproduce-paper` exchange (one per stage), stored by the
//! artefact store as the `summary` of each unit's `summary.json`.
//!
//! Every field is required when a stored summary is read back: a missing or mistyped value is
//! a parse error naming the file and the field, never a NaN in the report. Metrics that can be
//! non-finite (the FIT of a diverged model) are written as JSON `null` and read back as NaN
//! ([`nan_as_null`]); the field itself must still be present.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Stage 1: the network and its reduced graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct NetworkSummary {
    /// The network file as the study names it.
    pub(crate) network: String,
    pub(crate) nodes: usize,
    pub(crate) loads: usize,
    pub(crate) pipes: usize,
    /// Sum of the pipe lengths of the supply network, m (the return network mirrors it).
    pub(crate) supply_length_m: f64,
    /// Edges (i, j) of the reduced graph, node ids.
    pub(crate) reduced_edges: Vec<[u32; 2]>,
    /// The delayed edges that break cycles.
    pub(crate) delayed_edges: Vec<[u32; 2]>,
    /// Evaluation order of the reduced graph's nodes.
    pub(crate) order: Vec<u32>,
    /// Shortest supply distance from the station per node (`null`: unreachable), m.
    pub(crate) distances_m: BTreeMap<String, Option<f64>>,
}

/// Mean, standard deviation, minimum and maximum of one data column.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct ColumnStats {
    pub(crate) mean: f64,
    pub(crate) std: f64,
    pub(crate) min: f64,
    pub(crate) max: f64,
}

/// One pipe of the data set: its flow direction statistics (`mprbs.meta.json` `pipes`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct PipeStats {
    pub(crate) pipe: usize,
    pub(crate) from: u32,
    pub(crate) to: u32,
    pub(crate) bidirectional: bool,
    pub(crate) reversed_fraction: f64,
    pub(crate) flow_min_kg_s: f64,
    pub(crate) flow_max_kg_s: f64,
    pub(crate) max_abs_dp_pa: f64,
}

/// Stage 2: the identification data set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct DataSummary {
    pub(crate) samples: usize,
    pub(crate) half_samples: usize,
    pub(crate) seed: u64,
    pub(crate) tau_s: f64,
    /// Statistics per column name.
    pub(crate) columns: BTreeMap<String, ColumnStats>,
    /// Column names in file order.
    pub(crate) column_order: Vec<String>,
    pub(crate) pipes: Vec<PipeStats>,
    pub(crate) unmet_kwh: f64,
    pub(crate) demand_kwh: f64,
    pub(crate) simulated_s: f64,
    /// Whether the data set equals the study's committed one byte for byte (`null`: the
    /// study names none, or it is unreadable).
    pub(crate) matches_committed: Option<bool>,
}

/// How far one column of a data set is from the same column of another data set on the same
/// rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct ColumnDifference {
    /// Mean absolute difference over the rows (the column's unit).
    pub(crate) mean_abs: f64,
    /// Largest absolute difference.
    pub(crate) max_abs: f64,
}

/// Stage 3d: the identification data set of the higher-fidelity plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct FidelityDataSummary {
    /// The fidelity network file as the study names it.
    pub(crate) network: String,
    /// The data set, as stage 2 describes its own.
    pub(crate) data: DataSummary,
    /// Per model input and output (the study network's, in model order): this data set against
    /// stage 2's, row by row.
    pub(crate) difference: Vec<(String, ColumnDifference)>,
}

/// FIT and R² of one output, %.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct OutputFit {
    #[serde(with = "nan_as_null")]
    pub(crate) fit: f64,
    #[serde(with = "nan_as_null")]
    pub(crate) r2: f64,
}

/// Stage 3: one trained unit of the identification grid (test metrics in free run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct GridSummary {
    /// Grid entry name.
    pub(crate) model: String,
    /// Its train config.
    pub(crate) config: String,
    pub(crate) seed: u64,
    /// Test FIT of all outputs, %.
    #[serde(with = "nan_as_null")]
    pub(crate) fit: f64,
    #[serde(with = "nan_as_null")]
    pub(crate) r2_min: f64,
    #[serde(with = "nan_as_null")]
    pub(crate) r2_max: f64,
    pub(crate) per_output: BTreeMap<String, OutputFit>,
    /// The kept (best validation) epoch, 1-based.
    pub(crate) best_epoch: usize,
    pub(crate) epochs_run: usize,
    #[serde(with = "nan_as_null")]
    pub(crate) best_val_fit: f64,
    /// Wall time of the epochs up to the best one, s.
    pub(crate) time_to_best_s: f64,
    pub(crate) train_s: f64,
    /// States, and states plus inputs plus outputs.
    pub(crate) n_x: usize,
    pub(crate) n_v: usize,
    pub(crate) split: pi_rnn::Split,
}

/// Test metrics of one model of the physics-informed loss stage (free run on the test split,
/// after the washout).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct PhysicsEval {
    /// Test FIT of all outputs, %.
    #[serde(with = "nan_as_null")]
    pub(crate) fit: f64,
    #[serde(with = "nan_as_null")]
    pub(crate) r2_min: f64,
    #[serde(with = "nan_as_null")]
    pub(crate) r2_max: f64,
    /// Share of the test samples in which the prediction has `Tc_<id> > Ts_<id>` for some
    /// load, %.
    pub(crate) violation_pct: f64,
    /// Largest predicted `Tc_<id> − Ts_<id>` over loads and test samples, K (negative: the
    /// order always holds, by that margin).
    pub(crate) max_violation_k: f64,
    /// The kept (best validation) epoch.
    pub(crate) best_epoch: usize,
}

/// Stage 3b: one seed of the physics-informed loss comparison, the grid's model without the
/// penalty against the same model trained with it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct PhysicsSummary {
    pub(crate) seed: u64,
    /// The grid entry without the penalty.
    pub(crate) baseline: String,
    /// The train config with the penalty.
    pub(crate) config: String,
    /// Its `physics_loss.weight`, 1/K².
    pub(crate) weight: f64,
    pub(crate) without: PhysicsEval,
    pub(crate) with: PhysicsEval,
    /// The same share on the measured test outputs, %.
    pub(crate) data_violation_pct: f64,
    /// The largest measured `Tc_<id> − Ts_<id>` on the test split, K.
    pub(crate) data_max_violation_k: f64,
    /// Wall time of the training with the penalty, s.
    pub(crate) train_s: f64,
}

/// An `f64` that may be non-finite: written as JSON `null` (what `serde_json` writes for a
/// NaN or an infinity) and read back from `null` as NaN; the field must be present.
pub(crate) mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() { s.serialize_f64(*v) } else { s.serialize_none() }
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_json() -> serde_json::Value {
        serde_json::json!({
            "model": "gru", "config": "train/gru.toml", "seed": 1, "fit": 50.0,
            "r2_min": null, "r2_max": 90.0, "per_output": {"T0r": {"fit": 1.0, "r2": 2.0}},
            "best_epoch": 3, "epochs_run": 4, "best_val_fit": 40.0, "time_to_best_s": 1.5,
            "train_s": 2.0, "n_x": 4, "n_v": 9,
            "split": {"train": [0, 10], "val": [10, 12], "test": [12, 14]},
        })
    }

    /// A non-finite metric survives the round trip as NaN; a missing field is an error that
    /// names it.
    #[test]
    fn a_missing_field_is_an_error_and_null_is_nan() {
        let s: GridSummary = serde_json::from_value(grid_json()).unwrap();
        assert!(s.r2_min.is_nan());
        let back = serde_json::to_value(&s).unwrap();
        assert_eq!(back, grid_json());
        let mut missing = grid_json();
        missing.as_object_mut().unwrap().remove("r2_min");
        let err = serde_json::from_value::<GridSummary>(missing).unwrap_err().to_string();
        assert!(err.contains("r2_min"), "{err}");
        let mut missing = grid_json();
        missing.as_object_mut().unwrap().remove("fit");
        let err = serde_json::from_value::<GridSummary>(missing).unwrap_err().to_string();
        assert!(err.contains("missing field `fit`"), "{err}");
    }
}
