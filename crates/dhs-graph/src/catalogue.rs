//! The pipe catalogue: the EN 253 pre-insulated steel series ([`DN_SERIES`]) and the heat
//! loss of a buried single pipe, shared by the network description (default wall
//! thicknesses, insulated heat transfer coefficients) and by the import and the generator
//! (pipe sizing). It depends on nothing else in the crate.
//!
//! Heat loss per m of a series-1 single pipe buried with its casing 0.6 m below the surface:
//! polyurethane insulation (λ = 0.027 W/(m K)) in series with the ground (λ = 1.5 W/(m K)),
//!
//! ```text
//! U' = 1 / ( ln(D_c / D_s) / (2π λ_PUR) + ln(4 H / D_c) / (2π λ_soil) )    W/(m K),
//! ```
//!
//! with D_s the steel outer diameter, D_c the casing diameter and H the depth of the pipe axis.

/// One size of the EN 253 steel series: nominal size, steel outer diameter and wall (mm),
/// series-1 casing outer diameter (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipeSize {
    /// Nominal size DN.
    pub dn: u32,
    /// Steel outer diameter, mm.
    pub outer_mm: f64,
    /// Steel wall thickness, mm.
    pub wall_mm: f64,
    /// Casing outer diameter of insulation series 1, mm.
    pub casing_mm: f64,
}

/// The EN 253 pre-insulated steel series used to size pipes, DN 20 to DN 600: steel service
/// pipe outer diameters and wall thicknesses of the bonded single pipes of EN 253 (steel pipe,
/// polyurethane insulation, polyethylene casing) with the casing diameters of insulation
/// series 1. The network's pipe-wall model takes its default steel wall thickness from this
/// table too ([`crate::Pipe::wall_thickness_or_default_m`]), and the import and the generator
/// size pipes on it.
pub const DN_SERIES: [PipeSize; 18] = [
    PipeSize { dn: 20, outer_mm: 26.9, wall_mm: 2.6, casing_mm: 90.0 },
    PipeSize { dn: 25, outer_mm: 33.7, wall_mm: 3.2, casing_mm: 90.0 },
    PipeSize { dn: 32, outer_mm: 42.4, wall_mm: 3.2, casing_mm: 110.0 },
    PipeSize { dn: 40, outer_mm: 48.3, wall_mm: 3.2, casing_mm: 110.0 },
    PipeSize { dn: 50, outer_mm: 60.3, wall_mm: 3.2, casing_mm: 125.0 },
    PipeSize { dn: 65, outer_mm: 76.1, wall_mm: 3.2, casing_mm: 140.0 },
    PipeSize { dn: 80, outer_mm: 88.9, wall_mm: 3.2, casing_mm: 160.0 },
    PipeSize { dn: 100, outer_mm: 114.3, wall_mm: 3.6, casing_mm: 200.0 },
    PipeSize { dn: 125, outer_mm: 139.7, wall_mm: 3.6, casing_mm: 225.0 },
    PipeSize { dn: 150, outer_mm: 168.3, wall_mm: 4.0, casing_mm: 250.0 },
    PipeSize { dn: 200, outer_mm: 219.1, wall_mm: 4.5, casing_mm: 315.0 },
    PipeSize { dn: 250, outer_mm: 273.0, wall_mm: 5.0, casing_mm: 400.0 },
    PipeSize { dn: 300, outer_mm: 323.9, wall_mm: 5.6, casing_mm: 450.0 },
    PipeSize { dn: 350, outer_mm: 355.6, wall_mm: 5.6, casing_mm: 500.0 },
    PipeSize { dn: 400, outer_mm: 406.4, wall_mm: 6.3, casing_mm: 560.0 },
    PipeSize { dn: 450, outer_mm: 457.0, wall_mm: 6.3, casing_mm: 630.0 },
    PipeSize { dn: 500, outer_mm: 508.0, wall_mm: 6.3, casing_mm: 710.0 },
    PipeSize { dn: 600, outer_mm: 610.0, wall_mm: 7.1, casing_mm: 800.0 },
];

/// Conductivity of the polyurethane insulation, W/(m K).
pub(crate) const LAMBDA_PUR: f64 = 0.027;
/// Conductivity of the ground, W/(m K).
const LAMBDA_SOIL: f64 = 1.5;
/// Soil cover above the casing, m.
const COVER_M: f64 = 0.6;

/// Heat loss coefficient per m of a buried single pipe, W/(m K) (module doc): steel outer
/// diameter `ds` and casing outer diameter `dc` (m), insulation conductivity `lambda_ins`
/// (W/(m K)), the casing [`COVER_M`] below the surface in soil of [`LAMBDA_SOIL`].
pub(crate) fn buried_loss_w_mk(ds: f64, dc: f64, lambda_ins: f64) -> f64 {
    let depth = COVER_M + dc / 2.0;
    let r_ins = (dc / ds).ln() / (2.0 * std::f64::consts::PI * lambda_ins);
    let r_soil = (4.0 * depth / dc).ln() / (2.0 * std::f64::consts::PI * LAMBDA_SOIL);
    1.0 / (r_ins + r_soil)
}

impl PipeSize {
    /// Inner diameter, m.
    pub fn inner_m(&self) -> f64 {
        (self.outer_mm - 2.0 * self.wall_mm) * 1e-3
    }

    /// Heat loss coefficient per m of pipe, W/(m K), buried single pipe (module doc).
    pub fn loss_w_mk(&self) -> f64 {
        buried_loss_w_mk(self.outer_mm * 1e-3, self.casing_mm * 1e-3, LAMBDA_PUR)
    }

    /// Heat transfer coefficient per m² of inner wall, W/(m² K).
    pub fn u_w_m2k(&self) -> f64 {
        self.loss_w_mk() / (std::f64::consts::PI * self.inner_m())
    }
}

/// The size of the series whose inner diameter is nearest to `d` (m).
pub(crate) fn nearest_size(d: f64) -> PipeSize {
    DN_SERIES
        .iter()
        .copied()
        .min_by(|a, b| (a.inner_m() - d).abs().total_cmp(&(b.inner_m() - d).abs()))
        .expect("a non-empty series")
}
