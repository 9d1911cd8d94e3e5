//! Unit tests of Kusuda–Achenbach against its closed form and of its fit.

use super::*;

fn close(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want} (tol {tol})");
}

/// At the surface the model is the fitted wave itself: minimum T_m − A at t_0, maximum half
/// a period later. At depth z the wave is damped by exp(−z √(π/(Pα))) and delayed by
/// z/2 √(P/(πα)): for α = 5e-7 m²/s (0.0432 m²/day) and z = 1 m, by hand,
/// √(π/(365 · 0.0432)) = 0.44636, a damping of 0.63999, and a delay of 25.930 days.
#[test]
fn kusuda_achenbach_matches_its_closed_form() {
    let surface = KusudaAchenbach::new(9.0, 10.0, 20.0, 0.0, 5e-7).expect("valid");
    close("surface minimum", surface.temperature_c(20.0), -1.0, 1e-12);
    close("surface maximum", surface.temperature_c(20.0 + 182.5), 19.0, 1e-12);
    close("surface mean crossing", surface.temperature_c(20.0 + 91.25), 9.0, 1e-12);
    let deep = KusudaAchenbach::new(9.0, 10.0, 20.0, 1.0, 5e-7).expect("valid");
    close("damping", deep.damping(), 0.63999, 1e-4);
    close("lag", deep.lag_days(), 25.930, 1e-3);
    close("minimum at depth", deep.temperature_c(20.0 + 25.930), 9.0 - 6.3999, 1e-3);
    close("maximum at depth", deep.temperature_c(20.0 + 25.930 + 182.5), 9.0 + 6.3999, 1e-3);
    // a deep point sees the mean
    let far = KusudaAchenbach::new(9.0, 10.0, 20.0, 20.0, 5e-7).expect("valid");
    assert!((far.temperature_c(100.0) - 9.0).abs() < 1e-3);
    // the fit recovers a synthetic wave (sampled at mid-day)
    let daily: Vec<f64> = (0..365)
        .map(|d| 9.0 - 10.0 * (2.0 * std::f64::consts::PI / 365.0 * (d as f64 + 0.5 - 20.0)).cos())
        .collect();
    let fit = KusudaAchenbach::fit(&daily, 1.0, 5e-7).expect("fits");
    close("fit mean", fit.mean_c, 9.0, 1e-9);
    close("fit amplitude", fit.amplitude_k, 10.0, 1e-9);
    close("fit phase", fit.phase_day, 20.0, 1e-9);
    assert!(matches!(
        KusudaAchenbach::fit(&daily[..100], 1.0, 5e-7),
        Err(GroundError::TooShort { .. })
    ));
    assert!(KusudaAchenbach::new(9.0, -1.0, 0.0, 1.0, 5e-7).is_err());
    assert!(KusudaAchenbach::new(9.0, 1.0, 0.0, 1.0, 0.0).is_err());
    assert!(KusudaAchenbach::new(9.0, 1.0, 0.0, -1.0, 5e-7).is_err());
}
