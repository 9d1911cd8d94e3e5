//! The paper's reference numbers of a study (`[paper]`): what the document shows beside the
//! numbers of the run, from the paper's tables (identification per model, control per
//! controller).

use serde::Deserialize;

/// The paper's reference numbers the document shows beside ours (`[paper]` of the study).
/// Every number is optional; a missing one shows as "–".
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PaperRef {
    /// Total pipe length of the supply and return networks, m.
    #[serde(default)]
    pub(crate) total_pipe_length_m: Option<f64>,
    /// Number of thermal loads.
    #[serde(default)]
    pub(crate) loads: Option<usize>,
    /// Edges (i, j) of the reduced graph, node ids of the network file.
    #[serde(default)]
    pub(crate) reduced_edges: Option<Vec<[u32; 2]>>,
    /// Delayed edges of the reduced graph.
    #[serde(default)]
    pub(crate) delayed_edges: Option<Vec<[u32; 2]>>,
    /// Samples of the identification data set, and of its first half.
    #[serde(default)]
    pub(crate) data_samples: Option<usize>,
    #[serde(default)]
    pub(crate) half_samples: Option<usize>,
    /// Sampling time, minutes.
    #[serde(default)]
    pub(crate) sample_time_min: Option<f64>,
    /// Training epochs.
    #[serde(default)]
    pub(crate) epochs: Option<usize>,
    /// Identification results per grid entry name.
    #[serde(default)]
    pub(crate) grid: std::collections::BTreeMap<String, PaperModel>,
    /// Control results per grid entry name of the NMPC's model.
    #[serde(default)]
    pub(crate) control: std::collections::BTreeMap<String, PaperControl>,
    /// Control results of the rule-based policy.
    #[serde(default)]
    pub(crate) rule: Option<PaperControl>,
}

/// The paper's identification results for one model: (mean, std) over its seeds, %.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PaperModel {
    pub(crate) fit: [f64; 2],
    pub(crate) r2_min: [f64; 2],
    pub(crate) r2_max: [f64; 2],
    /// State sizes per sub-network (PI) or per load (standard, as the paper lists them).
    pub(crate) sizes: Vec<u32>,
    /// Training time to the best epoch, minutes, and that epoch.
    #[serde(default)]
    pub(crate) time_to_best_min: Option<f64>,
    #[serde(default)]
    pub(crate) best_epoch: Option<usize>,
}

/// The paper's control results for one controller.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PaperControl {
    /// Daily production cost C_p, €.
    #[serde(default)]
    pub(crate) cost_eur: Option<f64>,
    /// Average computational time t_avg, s.
    #[serde(default)]
    pub(crate) mean_solve_s: Option<f64>,
    /// Thermal losses P_loss, kW.
    #[serde(default)]
    pub(crate) loss_kw: Option<f64>,
    /// Solver time per iteration of an NMPC the paper did not run, s, and the paper's words.
    #[serde(default)]
    pub(crate) iteration_s: Option<f64>,
    #[serde(default)]
    pub(crate) iteration_quote: Option<String>,
}

impl PaperModel {
    /// The state sizes as the paper writes them, e.g. `[6,6,6,8,12,16]`.
    pub(crate) fn sizes_text(&self) -> String {
        let v: Vec<String> = self.sizes.iter().map(u32::to_string).collect();
        format!("[{}]", v.join(","))
    }
}
