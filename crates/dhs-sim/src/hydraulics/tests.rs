//! Tests of the friction law and the loop solver.

use super::*;

/// The friction law is odd, strictly increasing, C1 across the laminar (Re = 2000) and
/// turbulent (Re = 4000) joins, finite at zero flow, and its derivative matches a central
/// finite difference d dp/dq ~ (dp(q+h) - dp(q-h)) / 2h (error O(h^2)).
#[test]
fn friction_is_smooth_monotone_and_differentiated_correctly() {
    let fr = Friction::new(500.0, 0.083, 1e-4, 983.0, 4.7e-4);
    let (dp0, ddp0) = fr.dp(0.0);
    assert_eq!(dp0, 0.0);
    assert!(ddp0.is_finite() && ddp0 > 0.0);
    let q_of_re = |re: f64| re / fr.re_per_q;
    let mut prev = f64::NEG_INFINITY;
    for k in -400..=400 {
        let q = f64::from(k) * 0.01;
        let (dp, ddp) = fr.dp(q);
        assert!(dp > prev, "strictly increasing at q = {q}");
        prev = dp;
        let (dm, _) = fr.dp(-q);
        assert_eq!(dm, -dp, "odd at q = {q}");
        let h = 1e-6 * (1.0 + q.abs());
        let fd = (fr.dp(q + h).0 - fr.dp(q - h).0) / (2.0 * h);
        assert!((fd - ddp).abs() <= 1e-5 * ddp, "q = {q}: fd {fd} vs {ddp}");
    }
    for re in [RE_LAMINAR, RE_TURBULENT] {
        let q = q_of_re(re);
        let (a, da) = fr.dp(q * (1.0 - 1e-12));
        let (b, db) = fr.dp(q * (1.0 + 1e-12));
        assert!((a - b).abs() <= 1e-9 * a.abs(), "value jump at Re = {re}");
        assert!((da - db).abs() <= 1e-6 * da.abs(), "slope jump at Re = {re}");
    }
    // Laminar: Hagen-Poiseuille dp = 128 mu L q / (pi rho D^4).
    let q = q_of_re(1000.0);
    let hp = 128.0 * 4.7e-4 * 500.0 * q / (std::f64::consts::PI * 983.0 * 0.083_f64.powi(4));
    assert!((fr.dp(q).0 - hp).abs() <= 1e-12 * hp);
}

/// Swamee-Jain against a Colebrook-White fixed point 1/sqrt f = -2 log10(eps/3.7D + 2.51/(Re sqrt f)):
/// the explicit formula is known to agree within about 1-2 % over 5e3 < Re < 1e8.
#[test]
fn swamee_jain_agrees_with_colebrook() {
    for &re in &[5e3, 1e4, 1e5, 1e6] {
        for &rr in &[1e-5, 1e-4, 1e-3] {
            let mut inv = 7.0_f64;
            for _ in 0..100 {
                inv = -2.0 * (rr / 3.7 + 2.51 * inv / re).log10();
            }
            let cw = 1.0 / (inv * inv);
            let (sj, _) = swamee_jain(re, rr);
            assert!((sj - cw).abs() <= 0.03 * cw, "Re {re} rr {rr}: {sj} vs {cw}");
        }
    }
}
