//! [`ModelWiring`]: where a model's inputs come from and what its outputs are measured as on
//! the plant (signal names of `docs/formats.md` §4-§5: `T0s`, `P_<id>`, `T0r`, `q0`, `P0`,
//! `P_loss`, `Ts_<id>`, `Tc_<id>`, `qc_<id>`), for any order of the model's signals.

use dhs_signals::Signal;
use dhs_sim::Outputs;
use nmpc::SignalMap;

use crate::error::ControlError;

/// One plant signal a model output is measured as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum PlantSignal {
    T0r,
    Q0,
    P0,
    PLoss,
    /// Supply temperature of plant load index i (ascending id).
    Ts(usize),
    Tc(usize),
    Qc(usize),
}

impl PlantSignal {
    /// The plant signal a model output name stands for (names parsed by `dhs-signals`);
    /// `None` for inputs, unknown names and loads not in `load_ids`.
    pub(crate) fn parse(name: &str, load_ids: &[u32]) -> Option<PlantSignal> {
        let load = |id: u32| load_ids.iter().position(|&l| l == id);
        Some(match Signal::parse(name)? {
            Signal::T0r => PlantSignal::T0r,
            Signal::Q0 => PlantSignal::Q0,
            Signal::P0 => PlantSignal::P0,
            Signal::PLoss => PlantSignal::PLoss,
            Signal::Ts(id) => PlantSignal::Ts(load(id)?),
            Signal::Tc(id) => PlantSignal::Tc(load(id)?),
            Signal::Qc(id) => PlantSignal::Qc(load(id)?),
            Signal::Time | Signal::T0s | Signal::P(_) | Signal::Ptot(_) => return None,
        })
    }

    pub(crate) fn value(self, out: &Outputs) -> f64 {
        match self {
            PlantSignal::T0r => out.t0r_c,
            PlantSignal::Q0 => out.q0_kg_s,
            PlantSignal::P0 => out.p0_kw,
            PlantSignal::PLoss => out.p_loss_kw,
            PlantSignal::Ts(i) => out.ts_c[i],
            PlantSignal::Tc(i) => out.tc_c[i],
            PlantSignal::Qc(i) => out.qc_kg_s[i],
        }
    }
}

/// The model's view of the plant: the controller's [`SignalMap`], the plant load behind each
/// demand input and the plant signal behind each output.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelWiring {
    map: SignalMap,
    /// Plant load index (ascending id) of each demand, in `map.u_demand` order.
    demand_load: Vec<usize>,
    /// Plant signal of each model output.
    outputs: Vec<PlantSignal>,
}

impl ModelWiring {
    /// Wires a model with input names `inputs` and output names `outputs` to a plant whose
    /// loads have the ids `load_ids` (ascending). Every load needs exactly one demand input,
    /// and every output must be a plant signal.
    pub fn new(
        inputs: &[String],
        outputs: &[String],
        load_ids: &[u32],
    ) -> Result<ModelWiring, ControlError> {
        let map = SignalMap::from_names(inputs, outputs)
            .map_err(|e| ControlError::Model { reason: e.to_string() })?;
        let mut demand_load = Vec::with_capacity(map.u_demand.len());
        for &ui in &map.u_demand {
            let name = &inputs[ui];
            let i = Signal::demand_id(name)
                .and_then(|id| load_ids.iter().position(|&l| l == id))
                .ok_or_else(|| ControlError::Model {
                reason: format!("input `{name}` is not a load of the network"),
            })?;
            if demand_load.contains(&i) {
                return Err(ControlError::Model {
                    reason: format!("input `{name}` appears twice"),
                });
            }
            demand_load.push(i);
        }
        if demand_load.len() != load_ids.len() {
            return Err(ControlError::Model {
                reason: format!(
                    "{} demand inputs, the network has {} loads",
                    demand_load.len(),
                    load_ids.len()
                ),
            });
        }
        let outputs = outputs
            .iter()
            .map(|n| {
                PlantSignal::parse(n, load_ids).ok_or_else(|| ControlError::Model {
                    reason: format!("output `{n}` is not a plant signal"),
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(ModelWiring { map, demand_load, outputs })
    }

    /// The controller's signal map.
    pub fn signal_map(&self) -> &SignalMap {
        &self.map
    }

    /// Plant load index of each demand input, in the controller's demand order.
    pub fn demand_loads(&self) -> &[usize] {
        &self.demand_load
    }

    /// The model input vector for the station temperature `t0s` and the plant's demands
    /// (ascending load id).
    pub fn input(&self, t0s: f64, demand_plant: &[f64], u: &mut [f64]) {
        u[self.map.u_t0s] = t0s;
        for (&ui, &i) in self.map.u_demand.iter().zip(&self.demand_load) {
            u[ui] = demand_plant[i];
        }
    }

    /// The entries of a model-order output vector that are load supply temperatures, by
    /// plant load (ascending id; a load without a `Ts` output gets NaN).
    pub fn ts_by_load(&self, y: &[f64]) -> Vec<f64> {
        let n = self.demand_load.len();
        let mut ts = vec![f64::NAN; n];
        for (v, s) in y.iter().zip(&self.outputs) {
            if let PlantSignal::Ts(i) = s {
                ts[*i] = *v;
            }
        }
        ts
    }

    /// The plant signal behind each model output.
    pub(crate) fn output_signals(&self) -> &[PlantSignal] {
        &self.outputs
    }

    /// The model output vector as measured on the plant.
    pub fn measured(&self, out: &Outputs, y: &mut [f64]) {
        for (v, s) in y.iter_mut().zip(&self.outputs) {
            *v = s.value(out);
        }
    }
}
