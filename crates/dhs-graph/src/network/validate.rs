//! The checks of a network's numbers: every value finite and within its documented range
//! (`docs/formats.md` §2, the bounds of [`crate::limits`]), each refusal naming the entry and
//! the field.

use std::collections::BTreeMap;

use super::{Fluid, Ground, LoadSpec, Network, NodeId, Pipe, Substation};
use crate::{GraphError, limits};

pub(super) fn check(
    ok: bool,
    entry: impl FnOnce() -> String,
    field: &'static str,
    value: f64,
    expected: &'static str,
) -> Result<(), GraphError> {
    if ok {
        Ok(())
    } else {
        Err(GraphError::InvalidValue { entry: entry(), field, value, expected })
    }
}

pub(super) fn positive(
    value: f64,
    entry: impl FnOnce() -> String,
    field: &'static str,
) -> Result<(), GraphError> {
    check(value.is_finite() && value > 0.0, entry, field, value, "must be finite and > 0")
}

/// `value` within `[lo, hi]` (finite); `expected` states the range and unit.
fn within(
    value: f64,
    [lo, hi]: [f64; 2],
    entry: impl FnOnce() -> String,
    field: &'static str,
    expected: &'static str,
) -> Result<(), GraphError> {
    check(value.is_finite() && value >= lo && value <= hi, entry, field, value, expected)
}

/// `value` within `(0, hi]`; `expected` states the range and unit.
fn positive_up_to(
    value: f64,
    hi: f64,
    entry: impl FnOnce() -> String,
    field: &'static str,
    expected: &'static str,
) -> Result<(), GraphError> {
    check(value.is_finite() && value > 0.0 && value <= hi, entry, field, value, expected)
}

const WATER: [f64; 2] = [limits::WATER_MIN_C, limits::WATER_MAX_C];
const WATER_RANGE: &str = "must be a water temperature in [0, 200] °C (liquid at 16 bar)";

pub(super) fn validate_fluid(fluid: &Fluid, ground: &Ground) -> Result<(), GraphError> {
    let entry = || "[fluid]".to_string();
    let (rho, cp, mu) = (fluid.density_kg_m3, fluid.specific_heat_j_kgk, fluid.viscosity_pa_s);
    within(rho, limits::DENSITY_KG_M3, entry, "density_kg_m3", "must be in [800, 1100] kg/m³")?;
    let cp_range = "must be in [3000, 5000] J/(kg K)";
    within(cp, limits::SPECIFIC_HEAT_J_KGK, entry, "specific_heat_j_kgk", cp_range)?;
    within(mu, limits::VISCOSITY_PA_S, entry, "viscosity_pa_s", "must be in [1e-4, 5e-3] Pa s")?;
    let t = ground.temperature_c;
    within(
        t,
        limits::GROUND_C,
        || "[ground]".to_string(),
        "temperature_c",
        "must be in [-50, 60] °C",
    )
}

pub(super) fn validate_load(id: NodeId, spec: &LoadSpec) -> Result<(), GraphError> {
    let entry = || format!("node {id}");
    let p = spec.design_power_kw;
    positive_up_to(p, limits::DESIGN_POWER_KW, entry, "design_power_kw", "must be in (0, 1e6] kW")?;
    let flow_range = "must be in (0, 1e4] kg/s";
    if let Some(q) = spec.max_flow_kg_s {
        positive_up_to(q, limits::FLOW_KG_S, entry, "max_flow_kg_s", flow_range)?;
    }
    if let Some(q) = spec.min_flow_kg_s {
        within(q, [0.0, limits::FLOW_KG_S], entry, "min_flow_kg_s", "must be in [0, 1e4] kg/s")?;
        if let Some(max) = spec.max_flow_kg_s {
            check(q <= max, entry, "min_flow_kg_s", q, "must be <= max_flow_kg_s")?;
        }
    }
    match spec.substation {
        Substation::ReturnControl { setpoint_c: t } => {
            within(t, WATER, entry, "return_setpoint_c", WATER_RANGE)?;
        }
        Substation::FixedDeltaT { delta_t_k } => positive_up_to(
            delta_t_k,
            limits::DELTA_T_K,
            entry,
            "delta_t_k",
            "must be in (0, 200] K",
        )?,
        Substation::HeatExchanger { secondary_supply_c, secondary_return_c, ua_kw_k } => {
            let (ts, tr) = (secondary_supply_c, secondary_return_c);
            within(ts, WATER, entry, "secondary_supply_c", WATER_RANGE)?;
            within(tr, WATER, entry, "secondary_return_c", WATER_RANGE)?;
            check(tr < ts, entry, "secondary_return_c", tr, "must be below secondary_supply_c")?;
            if let Some(ua) = ua_kw_k {
                positive_up_to(ua, limits::UA_KW_K, entry, "ua_kw_k", "must be in (0, 1e5] kW/K")?;
            }
        }
    }
    Ok(())
}

pub(super) fn validate_pipe(
    pipe_idx: usize,
    pipe: &Pipe,
    index_of: &BTreeMap<NodeId, usize>,
) -> Result<(), GraphError> {
    for (field, id) in [("from", pipe.from), ("to", pipe.to)] {
        if !index_of.contains_key(&id) {
            return Err(GraphError::UnknownNode { pipe: pipe_idx, field, id });
        }
    }
    if pipe.from == pipe.to {
        return Err(GraphError::SelfLoop { pipe: pipe_idx, node: pipe.from });
    }
    let entry = || format!("pipe {pipe_idx} ({} -> {})", pipe.from, pipe.to);
    let (l, d) = (pipe.length_m, pipe.diameter_m);
    positive_up_to(l, limits::PIPE_LENGTH_M, entry, "length_m", "must be in (0, 100000] m")?;
    within(d, limits::PIPE_DIAMETER_M, entry, "diameter_m", "must be in [0.005, 2] m")?;
    let e = pipe.roughness_m;
    within(e, [0.0, limits::ROUGHNESS_M], entry, "roughness_m", "must be in [0, 0.01] m")?;
    check(e < d, entry, "roughness_m", e, "must be below diameter_m")?;
    within(pipe.u_w_m2k, [0.0, limits::U_W_M2K], entry, "u_w_m2k", "must be in [0, 100] W/(m² K)")?;
    if let Some(s) = pipe.wall_thickness_m {
        let range = "must be in (0, 0.1] m";
        positive_up_to(s, limits::WALL_THICKNESS_M, entry, "wall_thickness_m", range)?;
    }
    Ok(())
}

/// Every load's design power at most what its widest pipe carries
/// ([`limits::pipe_capacity_kw`]).
pub(super) fn check_design_capacity(net: &Network) -> Result<(), GraphError> {
    let capacity = net.demand_limits_kw();
    for ((id, spec), cap) in net.loads().zip(capacity) {
        check(
            spec.design_power_kw <= cap,
            || format!("node {id}"),
            "design_power_kw",
            spec.design_power_kw,
            "must be at most what the load's widest pipe carries (10 m/s, 200 K cooling)",
        )?;
    }
    Ok(())
}
