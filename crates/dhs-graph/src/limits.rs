//! The physical ranges a network description is checked against (`docs/formats.md` §2), and
//! the bounds shared by the layers above: the water temperatures every reader accepts, the
//! largest heat a pipe can carry, the size of a generated network.
//!
//! Water is liquid between its freezing point (0 °C) and its boiling point at the network's
//! pressure. The ranges assume the pressure rating of the EN 253 pipes, PN 16 (16 bar
//! absolute at most), where water boils at 201 °C: every water temperature (supply, return
//! set-points, secondary circuits, initial states) lies in [[`WATER_MIN_C`], [`WATER_MAX_C`]].
//! Every bound is inclusive unless its constant says otherwise.

/// Lowest water temperature, °C: the freezing point.
pub const WATER_MIN_C: f64 = 0.0;
/// Highest water temperature, °C: below the boiling point at 16 bar (201 °C).
pub const WATER_MAX_C: f64 = 200.0;
/// Range of the undisturbed ground temperature, °C.
pub const GROUND_C: [f64; 2] = [-50.0, 60.0];
/// Range of the fluid density, kg/m³ (water from 0 to 200 °C: 865 to 1000).
pub const DENSITY_KG_M3: [f64; 2] = [800.0, 1100.0];
/// Range of the specific heat, J/(kg K) (water: 4180 to 4500; brines lower).
pub const SPECIFIC_HEAT_J_KGK: [f64; 2] = [3000.0, 5000.0];
/// Range of the dynamic viscosity, Pa s (water from 0 to 200 °C: 1.8e-3 to 1.3e-4).
pub const VISCOSITY_PA_S: [f64; 2] = [1e-4, 5e-3];
/// Largest pipe length, m (lower bound: > 0).
pub const PIPE_LENGTH_M: f64 = 100_000.0;
/// Range of the inner diameter, m (the service pipes and the largest transmission lines).
pub const PIPE_DIAMETER_M: [f64; 2] = [0.005, 2.0];
/// Largest roughness, m (lower bound 0; also below the diameter).
pub const ROUGHNESS_M: f64 = 0.01;
/// Largest heat transfer coefficient to the ground, W/(m² K) (a bare steel pipe in wet soil
/// is about 10).
pub const U_W_M2K: f64 = 100.0;
/// Largest steel wall thickness, m (lower bound: > 0; also below the radius).
pub const WALL_THICKNESS_M: f64 = 0.1;
/// Largest design power of a load, kW (lower bound: > 0; also below what its pipes carry,
/// [`pipe_capacity_kw`]).
pub const DESIGN_POWER_KW: f64 = 1e6;
/// Largest valve limit of a load, kg/s.
pub const FLOW_KG_S: f64 = 1e4;
/// Range of a fixed cooling or design temperature difference, K (lower bound: > 0).
pub const DELTA_T_K: f64 = WATER_MAX_C - WATER_MIN_C;
/// Largest heat exchanger UA, kW/K (lower bound: > 0).
pub const UA_KW_K: f64 = 1e5;
/// Velocity at which [`pipe_capacity_kw`] counts, m/s: four times the usual design limit.
pub const CAPACITY_VELOCITY_M_S: f64 = 10.0;
/// Most loads of a generated network (`generate-network`).
pub const MAX_GENERATED_LOADS: usize = 100_000;

/// The largest heat a pipe of inner diameter `diameter_m` can carry, kW: the water at
/// [`CAPACITY_VELOCITY_M_S`] cooled over the whole liquid range ([`DELTA_T_K`]),
/// `ρ (π d² / 4) v c_w ΔT`. Demands above it cannot be delivered by any flow.
pub fn pipe_capacity_kw(diameter_m: f64, density_kg_m3: f64, specific_heat_j_kgk: f64) -> f64 {
    let area = std::f64::consts::PI * diameter_m * diameter_m / 4.0;
    density_kg_m3 * area * CAPACITY_VELOCITY_M_S * specific_heat_j_kgk * DELTA_T_K * 1e-3
}

/// Whether `t` is a water temperature of the accepted range.
pub fn is_water_temperature(t: f64) -> bool {
    (WATER_MIN_C..=WATER_MAX_C).contains(&t)
}
