//! Substations: the equations of each load (return control, fixed cooling, counter-flow heat
//! exchanger), their flow targets and controllers, and the outlet temperatures and delivered
//! heat of one internal step (crate doc, "Substations").

use dhs_graph::{LoadSpec, NodeId, Substation};

use super::Simulator;
use crate::SimError;

#[derive(Debug, Clone, Copy)]
pub(super) struct LoadData {
    pub(super) node: usize,
    pub(super) model: SubModel,
    pub(super) q_min: f64,
    pub(super) q_max: f64,
}

/// The substation equations of one load (crate doc, "Substations").
#[derive(Debug, Clone, Copy)]
pub(super) enum SubModel {
    /// Flow controller on the return temperature, set-point C.
    ReturnControl { setpoint_c: f64 },
    /// Fixed cooling, K; the flow follows the demand without lag.
    FixedDeltaT { delta_t_k: f64 },
    /// Counter-flow heat exchanger, UA in W/K, secondary supply and return C.
    HeatExchanger { ua_w_k: f64, sec_supply_c: f64, sec_return_c: f64 },
}

/// Design approach of a sized heat exchanger: the primary leaves it this much above the
/// secondary return at the design point, K.
pub(super) const HX_DESIGN_APPROACH_K: f64 = 5.0;

/// Effectiveness of a counter-flow heat exchanger with capacity flows `c_min <= c_max` (W/K)
/// and conductance `ua` (W/K): `eps = (1 - e) / (1 - Cr e)`, `e = exp(-NTU (1 - Cr))`,
/// `NTU = ua / c_min`, `Cr = c_min / c_max`; `NTU / (1 + NTU)` for balanced flows.
pub(super) fn counterflow_effectiveness(ua: f64, c_min: f64, c_max: f64) -> f64 {
    if c_min <= 0.0 {
        return 1.0;
    }
    let ntu = ua / c_min;
    let cr = c_min / c_max;
    if (1.0 - cr).abs() < 1e-9 {
        return ntu / (1.0 + ntu);
    }
    let e = (-ntu * (1.0 - cr)).exp();
    (1.0 - e) / (1.0 - cr * e)
}

impl SubModel {
    /// The equations of `spec`; `design_flow` (kg/s) and `c_w` size an exchanger without UA.
    pub(super) fn new(
        id: NodeId,
        spec: &LoadSpec,
        design_flow: f64,
        c_w: f64,
    ) -> Result<SubModel, SimError> {
        Ok(match spec.substation {
            Substation::ReturnControl { setpoint_c } => SubModel::ReturnControl { setpoint_c },
            Substation::FixedDeltaT { delta_t_k } => SubModel::FixedDeltaT { delta_t_k },
            Substation::HeatExchanger { secondary_supply_c, secondary_return_c, ua_kw_k } => {
                let ua_w_k = match ua_kw_k {
                    Some(ua) => ua * 1e3,
                    None => {
                        // Design point: P_design with the secondary at its set-points, the
                        // primary at the design flow entering at T_r' + dT_design and leaving
                        // at T_r' = secondary return + approach; UA = P / LMTD.
                        let p = spec.design_power_kw * 1e3;
                        let out = secondary_return_c + HX_DESIGN_APPROACH_K;
                        let inlet = out + p / (c_w * design_flow);
                        let hot_end = inlet - secondary_supply_c;
                        let cold_end = HX_DESIGN_APPROACH_K;
                        if hot_end <= 0.0 {
                            return Err(SimError::InvalidLoad {
                                load: id,
                                reason: format!(
                                    "the heat exchanger cannot be sized: at the design flow the \
                                     primary enters at {inlet:.1} C, not above the secondary \
                                     supply {secondary_supply_c:.1} C; give ua_kw_k"
                                ),
                            });
                        }
                        let lmtd = if (hot_end - cold_end).abs() < 1e-9 {
                            hot_end
                        } else {
                            (hot_end - cold_end) / (hot_end / cold_end).ln()
                        };
                        p / lmtd
                    }
                };
                SubModel::HeatExchanger {
                    ua_w_k,
                    sec_supply_c: secondary_supply_c,
                    sec_return_c: secondary_return_c,
                }
            }
        })
    }
}

impl Simulator {
    /// The flow (kg/s) the substation of load `i` steers to at the present supply temperature
    /// and demand, within the valve limits: the flow that makes `T_c = T_c*` (return control),
    /// `P / (c_w dT)` (fixed cooling) or the primary flow at which the exchanger transfers `P`.
    pub(super) fn flow_target(&self, i: usize) -> f64 {
        let load = &self.loads[i];
        let p = self.demand_w[i];
        let ts = self.node_ts[load.node];
        let target = if p <= 0.0 {
            0.0
        } else {
            match load.model {
                SubModel::ReturnControl { setpoint_c } => {
                    let dt = ts - setpoint_c;
                    if dt <= self.config.controller_min_delta_k {
                        load.q_max
                    } else {
                        p / (self.c_w * dt)
                    }
                }
                SubModel::FixedDeltaT { delta_t_k } => p / (self.c_w * delta_t_k),
                SubModel::HeatExchanger { ua_w_k, sec_supply_c, sec_return_c } => {
                    hx_flow_for(p, ts, ua_w_k, sec_supply_c, sec_return_c, self.c_w, load.q_max)
                }
            }
        };
        target.clamp(load.q_min, load.q_max)
    }

    /// Controlled loads follow the first-order closed loop q <- q* + (q - q*) exp(-dt / tau_c),
    /// exact for q* held; fixed-cooling loads take their flow at the start of each internal
    /// step ([`Simulator::set_uncontrolled_flows`]).
    pub(super) fn update_controllers(&mut self, decay: f64) {
        for j in 0..self.controlled_loads.len() {
            let i = self.controlled_loads[j];
            let target = self.flow_target(i);
            self.qc[i] = target + (self.qc[i] - target) * decay;
        }
    }

    /// Fixed-cooling loads draw `P / (c_w dT)` of the present demand at once (no controller,
    /// no dependence on the supply temperature).
    pub(super) fn set_uncontrolled_flows(&mut self) {
        for j in 0..self.fixed_loads.len() {
            let i = self.fixed_loads[j];
            self.qc[i] = self.flow_target(i);
        }
    }

    /// The substations of one internal step at the present supply temperatures and flows:
    /// each load's outlet temperature (eq:Tci, with the heat exchanger limit) and delivered
    /// heat, its injection into the return network and its unmet demand summed over the
    /// sample. Returns the heat delivered to all loads, W.
    pub(super) fn substation_outlets(&mut self) -> f64 {
        self.inj_q_r.fill(0.0);
        self.inj_t_r.fill(0.0);
        let mut load_w = 0.0;
        for (i, load) in self.loads.iter().enumerate() {
            let ts = self.node_ts[load.node];
            let q = self.qc[i];
            let p = self.demand_w[i];
            let c = q * self.c_w;
            let tc = match load.model {
                _ if p <= 0.0 => ts,
                // Without flow the exchanger's outlet sits at its lowest temperature.
                SubModel::ReturnControl { .. } => {
                    let raw = if q > 0.0 { ts - p / c } else { f64::NEG_INFINITY };
                    raw.max(self.config.min_outlet_c.min(ts))
                }
                _ if q <= 0.0 => ts,
                // The consumer takes P / (c_w dT) at T_s - dT; flow above that bypasses it.
                SubModel::FixedDeltaT { delta_t_k } => ts - p.min(c * delta_t_k) / c,
                SubModel::HeatExchanger { ua_w_k, sec_supply_c, sec_return_c } => {
                    let q_hx = hx_heat(c, p, ts, ua_w_k, sec_supply_c, sec_return_c);
                    ts - p.min(q_hx) / c
                }
            };
            self.tc[i] = tc;
            self.delivered_w[i] = q * self.c_w * (ts - tc);
            load_w += self.delivered_w[i];
            // Each load is its own node: it injects its flow at T_c into the return network.
            self.inj_q_r[load.node] = q;
            self.inj_t_r[load.node] = tc;
        }
        for (u, (&p, &d)) in
            self.unmet_sum_w.iter_mut().zip(self.demand_w.iter().zip(&self.delivered_w))
        {
            *u += (p - d).max(0.0);
        }
        load_w
    }
}

/// Heat (W) a counter-flow exchanger passes from a primary capacity flow `c_p` (W/K) entering
/// at `ts` (C) to a secondary circuit that needs `p` (W) between `sec_return` and `sec_supply`
/// (C): `eps C_min (T_s - T_sr)` with the secondary capacity flow `p / (T_ss - T_sr)`.
pub(super) fn hx_heat(c_p: f64, p: f64, ts: f64, ua: f64, sec_supply: f64, sec_return: f64) -> f64 {
    let lift = ts - sec_return;
    if lift <= 0.0 || c_p <= 0.0 || p <= 0.0 {
        return 0.0;
    }
    let c_s = p / (sec_supply - sec_return);
    let (c_min, c_max) = if c_p < c_s { (c_p, c_s) } else { (c_s, c_p) };
    counterflow_effectiveness(ua, c_min, c_max) * c_min * lift
}

/// The primary flow (kg/s, at most `q_max`) at which the exchanger of [`hx_heat`] passes `p`
/// W: the heat is strictly increasing in the flow, so the root is bracketed in `[0, q_max]`
/// and found by the Illinois variant of regula falsi (`q_max` if even it cannot pass `p`).
pub(super) fn hx_flow_for(
    p: f64,
    ts: f64,
    ua: f64,
    sec_supply: f64,
    sec_return: f64,
    c_w: f64,
    q_max: f64,
) -> f64 {
    let f = |q: f64| hx_heat(c_w * q, p, ts, ua, sec_supply, sec_return) - p;
    let (mut a, mut fa) = (0.0, -p);
    let (mut b, mut fb) = (q_max, f(q_max));
    if fb <= 0.0 {
        return q_max;
    }
    let mut side = 0;
    for _ in 0..100 {
        let q = (a * fb - b * fa) / (fb - fa);
        let fq = f(q);
        if fq.abs() <= 1e-12 * p || (b - a) <= 1e-14 * q_max {
            return q;
        }
        if fq > 0.0 {
            (b, fb) = (q, fq);
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        } else {
            (a, fa) = (q, fq);
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        }
    }
    0.5 * (a + b)
}
