//! Model and data-split configurations (DTOs read by xtask from `configs/train/*.toml`).

use serde::{Deserialize, Serialize};

use crate::error::{PiRnnError, config_err};
use crate::model_file::ModelKind;
use rnn_core::{ArxGrid, OeOrders, SsOrder};

/// State sizes of the sub-networks (PI models) or of the standard model's layers.
///
/// In a training config's `[model]` table: `hidden = 9` ([`HiddenSizes::Uniform`]),
/// `hidden = [6, 6, 6, 8, 12, 16]` ([`HiddenSizes::List`]) or a `[model.hidden_rule]` table
/// ([`HiddenSizes::DistanceRule`]), exactly one of them.
#[derive(Debug, Clone, PartialEq)]
pub enum HiddenSizes {
    /// One width: every layer of a standard model (PI models: every sub-network).
    Uniform(usize),
    /// PI models: one hidden size per sub-network, loads ascending by id (clustered models:
    /// clusters ascending by their lowest load id), then the return sub-network (AROMA
    /// PI-GRU54: `[6, 6, 6, 8, 12, 16]`).
    List(Vec<usize>),
    /// PI models: sizes growing with the distance from the station ([`HiddenRule`]).
    DistanceRule(HiddenRule),
    /// Linear models (kinds `arx`, `oe`, `ss`): the orders, which fix the state
    /// (`[model.arx]`, `[model.oe]` or `[model.ss]`).
    Linear(LinearOrders),
}

/// The orders of a linear model (crate `rnn-core`, module `linear`, for the equations).
#[derive(Debug, Clone, PartialEq)]
pub enum LinearOrders {
    /// ARX: every combination of the grid is fitted by least squares and the best free-run
    /// FIT on the validation block is kept (one value per list: fixed orders).
    Arx(ArxGrid),
    /// OE: one MISO transfer function per output, trained on the simulation error.
    Oe(OeOrders),
    /// Linear state space of this order, trained on the simulation error.
    Ss(SsOrder),
}

/// True for the linear baselines `arx`, `oe`, `ss`.
pub(crate) fn is_linear(kind: ModelKind) -> bool {
    matches!(kind, ModelKind::Arx | ModelKind::Oe | ModelKind::Ss)
}

/// The rule of `remark:loadorder` for networks without an explicit list: the hidden size of
/// load i grows linearly with its supply-path distance d_i from the station,
///
/// ```text
/// H_i = round(min + (max - min) (d_i - d_min) / (d_max - d_min))   (H_i = max if all d_i are equal)
/// ```
///
/// and the return sub-network gets `return_hidden`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HiddenRule {
    /// Hidden size of the load nearest to the station.
    pub min: usize,
    /// Hidden size of the farthest load.
    pub max: usize,
    /// Hidden size of the return sub-network.
    pub return_hidden: usize,
}

fn default_true() -> bool {
    true
}

/// What model to build (`[model]` of a training config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ModelConfigDto", into = "ModelConfigDto")]
pub struct ModelConfig {
    /// `gru` / `lstm` (standard stacked models), `pi_gru` / `pi_lstm`, or the linear
    /// baselines `arx`, `oe`, `ss`.
    pub kind: ModelKind,
    /// Hidden sizes (a standard model takes [`HiddenSizes::Uniform`] only; a linear model
    /// [`HiddenSizes::Linear`]).
    pub hidden: HiddenSizes,
    /// Standard models: number of stacked layers; default n_loads + 1 (the paper's n_RNN).
    pub layers: Option<usize>,
    /// PI models: feed each load sub-network the sum of the other demands `Ptot_i`
    /// (`remark:pci`); default true.
    pub total_power_input: bool,
    /// PI models: group the loads into this many clusters, one sub-network per cluster
    /// (`remark:loadcluster`, [`crate::cluster_loads`]); `None`: one sub-network per load.
    pub clusters: Option<usize>,
    /// Clustered PI models: give every load's substation its own sub-network of this many
    /// states, fed by the load's supply temperature and demand and predicting its `Tc_<id>`
    /// and `qc_<id>`; the cluster sub-networks then predict the members' `Ts_<id>` only.
    /// `None`: the clusters predict all three signals of their members.
    pub substation_hidden: Option<usize>,
}

/// The TOML form of `hidden`: one width or a list.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
enum HiddenDto {
    Uniform(usize),
    List(Vec<usize>),
}

/// `hidden` is a positive integer or a list of them; anything else is an error that says so
/// (an untagged enum would only say that no variant matched).
impl<'de> Deserialize<'de> for HiddenDto {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<HiddenDto, D::Error> {
        struct V;
        const WHAT: &str = "a positive integer or a list of positive integers";
        fn size<E: serde::de::Error>(v: i64) -> Result<usize, E> {
            usize::try_from(v)
                .ok()
                .filter(|&h| h > 0)
                .ok_or_else(|| E::custom(format!("hidden size {v}: must be a positive integer")))
        }
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = HiddenDto;
            fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(WHAT)
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<HiddenDto, E> {
                size(v).map(HiddenDto::Uniform)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<HiddenDto, E> {
                size(i64::try_from(v).unwrap_or(i64::MAX)).map(HiddenDto::Uniform)
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<HiddenDto, A::Error> {
                let mut sizes = Vec::new();
                while let Some(v) = seq.next_element::<i64>()? {
                    sizes.push(size(v)?);
                }
                Ok(HiddenDto::List(sizes))
            }
        }
        d.deserialize_any(V)
    }
}

/// One order or a list of candidates (`na = 2` or `na = [1, 2, 3]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
enum OneOrList {
    One(usize),
    List(Vec<usize>),
}

impl OneOrList {
    fn into_vec(self) -> Vec<usize> {
        match self {
            OneOrList::One(v) => vec![v],
            OneOrList::List(l) => l,
        }
    }

    fn from_vec(mut v: Vec<usize>) -> OneOrList {
        if v.len() == 1 { OneOrList::One(v.remove(0)) } else { OneOrList::List(v) }
    }
}

/// `[model.arx]`: `na`, `nb`, `nk`, each one order or a list of candidates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ArxGridDto {
    na: OneOrList,
    nb: OneOrList,
    nk: OneOrList,
}

/// The TOML form of [`ModelConfig`]: `hidden` and `hidden_rule` as two exclusive fields,
/// and the linear kinds' `arx`, `oe`, `ss` tables.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelConfigDto {
    kind: ModelKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    arx: Option<ArxGridDto>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    oe: Option<OeOrders>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ss: Option<SsOrder>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hidden: Option<HiddenDto>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hidden_rule: Option<HiddenRule>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    layers: Option<usize>,
    #[serde(default = "default_true")]
    total_power_input: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    clusters: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    substation_hidden: Option<usize>,
}

impl TryFrom<ModelConfigDto> for ModelConfig {
    type Error = PiRnnError;

    fn try_from(d: ModelConfigDto) -> Result<ModelConfig, PiRnnError> {
        let linear = match (d.kind, d.arx, d.oe, d.ss) {
            (ModelKind::Arx, Some(g), None, None) => Some(LinearOrders::Arx(ArxGrid {
                na: g.na.into_vec(),
                nb: g.nb.into_vec(),
                nk: g.nk.into_vec(),
            })),
            (ModelKind::Oe, None, Some(o), None) => Some(LinearOrders::Oe(o)),
            (ModelKind::Ss, None, None, Some(o)) => Some(LinearOrders::Ss(o)),
            (ModelKind::Arx, ..) => {
                return Err(config_err("arx", "kind arx needs [model.arx] only"));
            }
            (ModelKind::Oe, ..) => return Err(config_err("oe", "kind oe needs [model.oe] only")),
            (ModelKind::Ss, ..) => return Err(config_err("ss", "kind ss needs [model.ss] only")),
            (_, None, None, None) => None,
            _ => return Err(config_err("arx/oe/ss", "are for the linear kinds arx, oe, ss")),
        };
        if let Some(orders) = linear {
            if d.hidden.is_some() || d.hidden_rule.is_some() || d.layers.is_some() {
                return Err(config_err("hidden", "a linear model takes its orders, not sizes"));
            }
            return Ok(ModelConfig {
                kind: d.kind,
                hidden: HiddenSizes::Linear(orders),
                layers: None,
                total_power_input: d.total_power_input,
                clusters: d.clusters,
                substation_hidden: d.substation_hidden,
            });
        }
        let hidden = match (d.hidden, d.hidden_rule) {
            (Some(_), Some(_)) => {
                return Err(config_err("hidden_rule", "give either `hidden` or `hidden_rule`"));
            }
            (None, None) => return Err(config_err("hidden", "is required")),
            (Some(HiddenDto::Uniform(h)), None) => HiddenSizes::Uniform(h),
            (Some(HiddenDto::List(l)), None) => HiddenSizes::List(l),
            (None, Some(rule)) => HiddenSizes::DistanceRule(rule),
        };
        Ok(ModelConfig {
            kind: d.kind,
            hidden,
            layers: d.layers,
            total_power_input: d.total_power_input,
            clusters: d.clusters,
            substation_hidden: d.substation_hidden,
        })
    }
}

impl From<ModelConfig> for ModelConfigDto {
    fn from(c: ModelConfig) -> ModelConfigDto {
        let (mut arx, mut oe, mut ss) = (None, None, None);
        let (hidden, hidden_rule) = match c.hidden {
            HiddenSizes::Uniform(h) => (Some(HiddenDto::Uniform(h)), None),
            HiddenSizes::List(l) => (Some(HiddenDto::List(l)), None),
            HiddenSizes::DistanceRule(r) => (None, Some(r)),
            HiddenSizes::Linear(LinearOrders::Arx(g)) => {
                arx = Some(ArxGridDto {
                    na: OneOrList::from_vec(g.na),
                    nb: OneOrList::from_vec(g.nb),
                    nk: OneOrList::from_vec(g.nk),
                });
                (None, None)
            }
            HiddenSizes::Linear(LinearOrders::Oe(o)) => {
                oe = Some(o);
                (None, None)
            }
            HiddenSizes::Linear(LinearOrders::Ss(o)) => {
                ss = Some(o);
                (None, None)
            }
        };
        ModelConfigDto {
            kind: c.kind,
            arx,
            oe,
            ss,
            hidden,
            hidden_rule,
            layers: c.layers,
            total_power_input: c.total_power_input,
            clusters: c.clusters,
            substation_hidden: c.substation_hidden,
        }
    }
}

impl ModelConfig {
    /// Checks the fields that do not depend on the network.
    pub fn validate(&self) -> Result<(), PiRnnError> {
        let pi = matches!(self.kind, ModelKind::PiGru | ModelKind::PiLstm);
        match self.clusters {
            Some(_) if !pi => {
                return Err(config_err("clusters", "is for the PI kinds pi_gru, pi_lstm"));
            }
            Some(0) => return Err(config_err("clusters", "must be positive")),
            _ => {}
        }
        match self.substation_hidden {
            Some(_) if self.clusters.is_none() => {
                return Err(config_err(
                    "substation_hidden",
                    "is for clustered PI models (`clusters`); without clusters every load \
                     has its own sub-network already",
                ));
            }
            Some(0) => return Err(config_err("substation_hidden", "must be positive")),
            _ => {}
        }
        match (self.kind, &self.hidden) {
            (ModelKind::Arx, HiddenSizes::Linear(LinearOrders::Arx(g))) => {
                if g.na.is_empty() || g.nb.is_empty() || g.nk.is_empty() {
                    return Err(config_err("arx", "na, nb and nk need at least one value each"));
                }
                if g.na.contains(&0) || g.nb.contains(&0) {
                    return Err(config_err("arx", "na and nb must be positive"));
                }
                return self.check_sizes();
            }
            (ModelKind::Oe, HiddenSizes::Linear(LinearOrders::Oe(o))) => {
                if o.nb == 0 || o.nf == 0 {
                    return Err(config_err("oe", "nb and nf must be positive"));
                }
                return self.check_sizes();
            }
            (ModelKind::Ss, HiddenSizes::Linear(LinearOrders::Ss(o))) => {
                if o.order == 0 {
                    return Err(config_err("ss", "order must be positive"));
                }
                return self.check_sizes();
            }
            (k, _) if is_linear(k) => {
                return Err(config_err("kind", "the orders do not match the linear kind"));
            }
            (_, HiddenSizes::Linear(_)) => {
                return Err(config_err("hidden", "orders are for the linear kinds arx, oe, ss"));
            }
            _ => {}
        }
        match &self.hidden {
            HiddenSizes::DistanceRule(_) if !pi => {
                return Err(config_err("hidden_rule", "is for PI models; use `hidden`"));
            }
            HiddenSizes::List(_) if !pi => {
                return Err(config_err("hidden", "a standard model takes one width"));
            }
            HiddenSizes::Uniform(0) => return Err(config_err("hidden", "must be positive")),
            HiddenSizes::List(l) if l.contains(&0) => {
                return Err(config_err("hidden", "every size must be positive"));
            }
            HiddenSizes::DistanceRule(r) if r.min == 0 || r.max < r.min || r.return_hidden == 0 => {
                return Err(config_err(
                    "hidden_rule",
                    "needs 0 < min <= max and return_hidden > 0",
                ));
            }
            _ => {}
        }
        if self.layers == Some(0) {
            return Err(config_err("layers", "must be positive"));
        }
        self.check_sizes()?;
        if pi && self.layers.is_some_and(|l| l != 1) {
            return Err(config_err("layers", "PI sub-networks have one layer"));
        }
        Ok(())
    }

    /// The sizes that set memory and time within [`crate::limits`], checked before anything
    /// is allocated; the error states what the size would need.
    fn check_sizes(&self) -> Result<(), PiRnnError> {
        use crate::limits::{MAX_CLUSTERS, MAX_HIDDEN, MAX_LAYERS, MAX_LINEAR_ORDER, MAX_SS_ORDER};
        let hidden = |field: &'static str, h: usize| {
            crate::limits::at_most(
                field,
                h,
                MAX_HIDDEN,
                "a GRU layer of width h holds 6 h² + 3 h weights",
            )
        };
        match &self.hidden {
            HiddenSizes::Uniform(h) => hidden("hidden", *h)?,
            HiddenSizes::List(l) => l.iter().try_for_each(|&h| hidden("hidden", h))?,
            HiddenSizes::DistanceRule(r) => {
                hidden("hidden_rule.max", r.max)?;
                hidden("hidden_rule.return_hidden", r.return_hidden)?;
            }
            HiddenSizes::Linear(LinearOrders::Arx(g)) => {
                for (field, v) in [("arx.na", &g.na), ("arx.nb", &g.nb), ("arx.nk", &g.nk)] {
                    let lags = "lags per signal in the regressor";
                    v.iter().try_for_each(|&o| {
                        crate::limits::at_most(field, o, MAX_LINEAR_ORDER, lags)
                    })?;
                }
            }
            HiddenSizes::Linear(LinearOrders::Oe(o)) => {
                let lags = "lags per signal";
                for (field, v) in [("oe.nb", o.nb), ("oe.nf", o.nf), ("oe.nk", o.nk)] {
                    crate::limits::at_most(field, v, MAX_LINEAR_ORDER, lags)?;
                }
            }
            HiddenSizes::Linear(LinearOrders::Ss(o)) => {
                let why = "the subspace fit holds matrices of order² entries per block row";
                crate::limits::at_most("ss.order", o.order, MAX_SS_ORDER, why)?;
            }
        }
        if let Some(l) = self.layers {
            crate::limits::at_most("layers", l, MAX_LAYERS, "one GRU per layer")?;
        }
        if let Some(c) = self.clusters {
            crate::limits::at_most("clusters", c, MAX_CLUSTERS, "one sub-network per cluster")?;
        }
        if let Some(h) = self.substation_hidden {
            hidden("substation_hidden", h)?;
        }
        Ok(())
    }
}

/// A contiguous train/validation/test split of the first `samples` rows of a data set.
///
/// The default is the paper's: 70 % training, 15 % validation, 15 % test, of all rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitConfig {
    /// Use only the first `samples` rows (the paper's half data set: 7845); default all.
    #[serde(default)]
    pub samples: Option<usize>,
    /// Fraction of the used rows for training (first block).
    pub train: f64,
    /// Fraction for validation (second block); the rest is the test set.
    pub val: f64,
}

impl Default for SplitConfig {
    fn default() -> SplitConfig {
        SplitConfig { samples: None, train: 0.7, val: 0.15 }
    }
}

/// Row ranges of the three blocks.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Split {
    /// Training rows.
    pub train: [usize; 2],
    /// Validation rows.
    pub val: [usize; 2],
    /// Test rows.
    pub test: [usize; 2],
}

impl Split {
    /// The named block (`"train"`, `"val"` or `"test"`).
    pub fn block(&self, name: &str) -> Option<std::ops::Range<usize>> {
        let [a, b] = match name {
            "train" => self.train,
            "val" => self.val,
            "test" => self.test,
            _ => return None,
        };
        Some(a..b)
    }
}

impl SplitConfig {
    /// The row ranges for a data set of `n_rows` rows; every block must hold more than
    /// `min_block` rows.
    pub fn split(&self, n_rows: usize, min_block: usize) -> Result<Split, PiRnnError> {
        let n = self.samples.unwrap_or(n_rows);
        if n > n_rows {
            return Err(config_err("split.samples", format!("{n} > {n_rows} rows of data")));
        }
        let ok = |f: f64| f > 0.0 && f < 1.0;
        if !ok(self.train) || !ok(self.val) || self.train + self.val >= 1.0 {
            return Err(config_err(
                "split.train/val",
                "fractions in (0, 1) with train + val < 1 (the rest is the test set)",
            ));
        }
        let a = (self.train * n as f64).round() as usize;
        let b = a + (self.val * n as f64).round() as usize;
        let split = Split { train: [0, a], val: [a, b], test: [b, n] };
        for (name, [s, e]) in [("train", split.train), ("val", split.val), ("test", split.test)] {
            if e - s <= min_block {
                return Err(PiRnnError::Data {
                    reason: format!(
                        "the {name} block has {} rows, need more than {min_block}",
                        e - s
                    ),
                });
            }
        }
        Ok(split)
    }
}
