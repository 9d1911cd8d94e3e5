//! Undisturbed ground temperature over the year by Kusuda and Achenbach (1965): the annual
//! surface temperature wave `T_m − A cos(ω (t − t_0))`, damped and delayed with depth in a
//! homogeneous soil of thermal diffusivity α,
//!
//! ```text
//! T(z, t) = T_m − A · exp(−z √(π / (P α))) · cos(2π/P · (t − t_0 − z/2 · √(P / (π α))))
//! ```
//!
//! with t the time in days since 1 January 00:00, P = 365 days, z the depth in m and α in
//! m²/day. [`KusudaAchenbach::fit`] takes T_m, A and t_0 from a year of daily mean air
//! temperatures (the first harmonic of the series, a least-squares fit), the usual practice
//! when no soil-surface record exists.

/// The period of the surface wave, days.
pub const PERIOD_DAYS: f64 = 365.0;

/// Default pipe depth, m (the axis of a district heating pipe under about 0.8 m of cover).
pub const DEFAULT_DEPTH_M: f64 = 1.0;

/// Default soil thermal diffusivity, m²/s (moist sandy or loamy soil, 0.043 m²/day).
pub const DEFAULT_DIFFUSIVITY_M2_S: f64 = 5.0e-7;

/// An invalid parameter or a series too short for the fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GroundError {
    /// A parameter outside its range.
    #[error("{name} = {value}: {reason}")]
    Parameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// The fit needs at least one whole year of daily means.
    #[error("{days} daily mean temperatures: the fit needs at least 365")]
    TooShort {
        /// Daily means given.
        days: usize,
    },
}

/// The Kusuda–Achenbach model at one depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KusudaAchenbach {
    /// Annual mean surface temperature T_m, °C.
    pub mean_c: f64,
    /// Amplitude A of the annual surface temperature wave, K (≥ 0).
    pub amplitude_k: f64,
    /// Day t_0 of the surface minimum, days since 1 January 00:00.
    pub phase_day: f64,
    /// Depth z, m (≥ 0).
    pub depth_m: f64,
    /// Soil thermal diffusivity α, m²/s (> 0).
    pub diffusivity_m2_s: f64,
}

impl KusudaAchenbach {
    /// The model from its parameters, checked (finite; A ≥ 0, z in [0, 100] m, α in
    /// (0, 1e-4] m²/s).
    pub fn new(
        mean_c: f64,
        amplitude_k: f64,
        phase_day: f64,
        depth_m: f64,
        diffusivity_m2_s: f64,
    ) -> Result<KusudaAchenbach, GroundError> {
        let bad = |name, value, reason| Err(GroundError::Parameter { name, value, reason });
        if !(mean_c.is_finite() && (-60.0..=60.0).contains(&mean_c)) {
            return bad("mean_c", mean_c, "must be in [-60, 60] °C");
        }
        if !(amplitude_k.is_finite() && (0.0..=60.0).contains(&amplitude_k)) {
            return bad("amplitude_k", amplitude_k, "must be in [0, 60] K");
        }
        if !phase_day.is_finite() {
            return bad("phase_day", phase_day, "must be finite");
        }
        if !(depth_m.is_finite() && (0.0..=100.0).contains(&depth_m)) {
            return bad("depth_m", depth_m, "must be in [0, 100] m");
        }
        if !(diffusivity_m2_s.is_finite() && diffusivity_m2_s > 0.0 && diffusivity_m2_s <= 1e-4) {
            return bad("diffusivity_m2_s", diffusivity_m2_s, "must be in (0, 1e-4] m²/s");
        }
        Ok(KusudaAchenbach { mean_c, amplitude_k, phase_day, depth_m, diffusivity_m2_s })
    }

    /// Fits T_m, A and t_0 to daily mean air temperatures (`daily_c[d]` the mean of day d
    /// since 1 January, taken at the day's middle, d + 0.5) by the first harmonic of the first
    /// 365 days: T_m their mean, A and t_0 from the Fourier coefficient of period 365 days.
    pub fn fit(
        daily_c: &[f64],
        depth_m: f64,
        diffusivity_m2_s: f64,
    ) -> Result<KusudaAchenbach, GroundError> {
        if daily_c.len() < 365 {
            return Err(GroundError::TooShort { days: daily_c.len() });
        }
        let year = &daily_c[..365];
        let n = year.len() as f64;
        let w = 2.0 * std::f64::consts::PI / PERIOD_DAYS;
        let mean = year.iter().sum::<f64>() / n;
        let (mut a, mut b) = (0.0, 0.0);
        for (d, t) in year.iter().enumerate() {
            let x = w * (d as f64 + 0.5);
            a += 2.0 / n * (t - mean) * x.cos();
            b += 2.0 / n * (t - mean) * x.sin();
        }
        // T ≈ mean + R cos(w t − φ) = mean − R cos(w (t − t0)) with w t0 = φ − π.
        let r = a.hypot(b);
        let phi = b.atan2(a);
        let t0 = ((phi - std::f64::consts::PI) / w).rem_euclid(PERIOD_DAYS);
        KusudaAchenbach::new(mean, r, t0, depth_m, diffusivity_m2_s)
    }

    /// Diffusivity in m²/day.
    fn alpha_m2_day(&self) -> f64 {
        self.diffusivity_m2_s * 86400.0
    }

    /// The damping factor exp(−z √(π / (P α))) of the wave at the depth.
    pub fn damping(&self) -> f64 {
        (-self.depth_m * (std::f64::consts::PI / (PERIOD_DAYS * self.alpha_m2_day())).sqrt()).exp()
    }

    /// The delay of the wave at the depth, days: z/2 · √(P / (π α)).
    pub fn lag_days(&self) -> f64 {
        self.depth_m / 2.0 * (PERIOD_DAYS / (std::f64::consts::PI * self.alpha_m2_day())).sqrt()
    }

    /// Ground temperature at the depth at time `t_day` (days since 1 January 00:00), °C.
    pub fn temperature_c(&self, t_day: f64) -> f64 {
        let w = 2.0 * std::f64::consts::PI / PERIOD_DAYS;
        self.mean_c
            - self.amplitude_k
                * self.damping()
                * (w * (t_day - self.phase_day - self.lag_days())).cos()
    }
}

#[cfg(test)]
mod tests;
