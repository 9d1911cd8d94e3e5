//! [`SimConfig`]: the numerical and substation parameters of the simulator.

use serde::{Deserialize, Serialize};

use crate::SimError;

/// Parameters of the simulator. Every field has a documented default ([`SimConfig::default`]);
/// in TOML (e.g. the `[sim]` table of `configs/data/aroma_mprbs.toml`) any field may be omitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Sample time tau_s, s: one call of [`crate::Simulator::step`] advances this much. Default 300.
    pub tau_s: f64,
    /// Upper bound of the internal time step, s. A sample of length tau is split into
    /// `ceil(tau / internal_step_s)` equal internal steps. The implicit scheme is stable for
    /// any value; the value sets the numerical diffusion (crate doc). Default 15.
    pub internal_step_s: f64,
    /// Target length of a finite volume, m. A pipe of length L gets `max(1, round(L / dx))`
    /// equal cells. Default 10.
    pub cell_length_m: f64,
    /// Time constant of the substation flow controllers, s (first-order closed loop). Default 600.
    pub controller_time_constant_s: f64,
    /// Minimum load flow as a fraction of the load's maximum flow, in [0, 1]: the bypass flow
    /// that keeps the service pipe warm when the demand is zero. 1 pins the flow at the
    /// maximum (constant-flow experiments). Default 0.02.
    pub min_flow_fraction: f64,
    /// Maximum flow of a load without a `max_flow_kg_s` valve limit, as a multiple of its
    /// design flow `P_design / (c_w design_delta_t_k)` (the hydraulic limit of the
    /// connection). Default 10.
    pub unlimited_flow_factor: f64,
    /// Design cooling of a load, K, defining its design flow. Default 30 (75 C -> 45 C).
    pub design_delta_t_k: f64,
    /// Lowest outlet temperature a substation heat exchanger can reach, C: the building's
    /// secondary return temperature. When `T_s - P/(q c_w)` would fall below it, the load gets
    /// only `q c_w (T_s - T_min)` and the rest is reported as unmet. Default 25.
    pub min_outlet_c: f64,
    /// Smallest supply-minus-set-point difference the controller divides by, K: below it the
    /// controller asks for the maximum flow. Default 1.
    pub controller_min_delta_k: f64,
    /// Differential pressure the pump must leave at the critical substation, Pa. Default 50 000.
    pub min_substation_dp_pa: f64,
    /// Relative tolerance of the loop Newton solver on the head-loss sum of every loop (relative
    /// to the sum of the absolute head losses around it). Default 1e-12.
    pub newton_tolerance: f64,
    /// Iteration limit of the loop Newton solver. Default 50.
    pub newton_max_iterations: u32,
    /// How [`crate::simulate_table`] applies an input row over its interval: held (the
    /// default) or ramped linearly towards the next row ([`InputInterpolation`]). Only input
    /// tables can be interpolated: the MPRBS generator and the closed loop hold their inputs
    /// and reject `linear`. Left out of the serialised form when it is `hold`.
    #[serde(skip_serializing_if = "InputInterpolation::is_hold")]
    pub input_interpolation: InputInterpolation,
}

/// How the inputs of a table row (`T0s` and the demands) vary over the row's interval, from
/// its `time_s` to the next row's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputInterpolation {
    /// Zero-order hold: the row's values over the whole interval.
    #[default]
    Hold,
    /// Linear from the row's values to the next row's: internal step j of n takes the inputs
    /// interpolated at its midpoint, fraction `(j + 1/2) / n` of the interval, so a linear
    /// demand ramp delivers its trapezoid integral. The last row, without a next one, is held.
    Linear,
}

impl InputInterpolation {
    /// Whether this is [`InputInterpolation::Hold`].
    pub fn is_hold(&self) -> bool {
        *self == InputInterpolation::Hold
    }

    /// `"hold"` or `"linear"`, as in the TOML schema.
    pub fn as_str(self) -> &'static str {
        match self {
            InputInterpolation::Hold => "hold",
            InputInterpolation::Linear => "linear",
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            tau_s: 300.0,
            internal_step_s: 15.0,
            cell_length_m: 10.0,
            controller_time_constant_s: 600.0,
            min_flow_fraction: 0.02,
            unlimited_flow_factor: 10.0,
            design_delta_t_k: 30.0,
            min_outlet_c: 25.0,
            controller_min_delta_k: 1.0,
            min_substation_dp_pa: 50_000.0,
            newton_tolerance: 1e-12,
            newton_max_iterations: 50,
            input_interpolation: InputInterpolation::Hold,
        }
    }
}

fn check(
    ok: bool,
    field: &'static str,
    value: f64,
    expected: &'static str,
) -> Result<(), SimError> {
    if ok { Ok(()) } else { Err(SimError::InvalidConfig { field, value, expected }) }
}

/// `value` in `(lo, hi]` when `lo` is 0, else in `[lo, hi]`.
fn within(
    value: f64,
    lo: f64,
    hi: f64,
    field: &'static str,
    expected: &'static str,
) -> Result<(), SimError> {
    let above = if lo == 0.0 { value > lo } else { value >= lo };
    check(value.is_finite() && above && value <= hi, field, value, expected)
}

impl SimConfig {
    /// Checks every field's range (`docs/formats.md` §8); the error names the first bad field.
    pub fn validate(&self) -> Result<(), SimError> {
        let water = "must be a water temperature in [0, 200] C";
        within(self.tau_s, 0.0, 86_400.0, "tau_s", "must be in (0, 86400] s")?;
        let dt = self.internal_step_s;
        within(dt, 1e-3, 86_400.0, "internal_step_s", "must be in [1e-3, 86400] s")?;
        let dx = self.cell_length_m;
        within(dx, 0.01, 10_000.0, "cell_length_m", "must be in [0.01, 10000] m")?;
        let tc = self.controller_time_constant_s;
        within(tc, 0.0, 1e6, "controller_time_constant_s", "must be in (0, 1e6] s")?;
        let f = self.min_flow_fraction;
        check(
            f.is_finite() && (0.0..=1.0).contains(&f),
            "min_flow_fraction",
            f,
            "must be in [0, 1]",
        )?;
        let u = self.unlimited_flow_factor;
        within(u, 0.0, 1000.0, "unlimited_flow_factor", "must be in (0, 1000]")?;
        within(self.design_delta_t_k, 0.0, 200.0, "design_delta_t_k", "must be in (0, 200] K")?;
        let t = self.min_outlet_c;
        check(dhs_graph::limits::is_water_temperature(t), "min_outlet_c", t, water)?;
        let d = self.controller_min_delta_k;
        within(d, 0.0, 200.0, "controller_min_delta_k", "must be in (0, 200] K")?;
        let p = self.min_substation_dp_pa;
        check(
            p.is_finite() && (0.0..=1.6e6).contains(&p),
            "min_substation_dp_pa",
            p,
            "must be in [0, 1.6e6] Pa (16 bar)",
        )?;
        let tol = self.newton_tolerance;
        check(
            tol.is_finite() && tol > 0.0 && tol < 1e-2,
            "newton_tolerance",
            tol,
            "must be in (0, 1e-2)",
        )?;
        let it = f64::from(self.newton_max_iterations);
        check(
            (1..=10_000).contains(&self.newton_max_iterations),
            "newton_max_iterations",
            it,
            "must be in [1, 10000]",
        )
    }

    /// Number of internal steps for a sample of `duration_s` seconds.
    pub(crate) fn substeps(&self, duration_s: f64) -> usize {
        let n = (duration_s / self.internal_step_s - 1e-9).ceil();
        (n.max(1.0)) as usize
    }
}
