//! Tests of the margins: the lead bins; the adaptive margin reaching its coverage on seeded
//! Gaussian and Laplace error streams and shrinking when the errors shrink; the lead
//! predictors' residuals against the offset-free observer's innovation (lead 1) and against
//! explicit roll-outs (every lead, EKF and offset-free observers); a state round trip through
//! JSON giving the same margins to the bit afterwards; the tightened bounds and the errors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rnn_core::{ModelDims, SequenceModel};

use super::{AdaptiveConfig, MarginState, TsMargins, lead_bins};
use crate::error::NmpcError;
use crate::observer::{DisturbanceConfig, EkfConfig, Observer};
use crate::test_support::ScalarModel;

const SCALAR_DIMS: ModelDims = ModelDims { n_x: 1, n_u: 1, n_y: 2 };

#[test]
fn lead_bins_double_and_end_at_the_horizon() {
    let bins = lead_bins(72);
    assert_eq!(bins, [(1, 1), (2, 3), (4, 6), (7, 12), (13, 24), (25, 48), (49, 72)]);
    assert_eq!(lead_bins(1), [(1, 1)]);
    assert_eq!(lead_bins(5), [(1, 1), (2, 3), (4, 5)]);
    assert_eq!(lead_bins(0), []);
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let (u1, u2): (f64, f64) = (1.0 - rng.random::<f64>(), rng.random::<f64>());
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A Laplace draw of scale 1 (inverse CDF).
fn laplace(rng: &mut ChaCha8Rng) -> f64 {
    let u = rng.random::<f64>() - 0.5;
    -u.signum() * (1.0 - 2.0 * u.abs()).ln()
}

/// Margins of horizon 1 on [`ScalarModel`] held at zero state and input, whose two outputs
/// (the "loads") then predict 0: measuring `−e` gives the residual `e`.
fn stream_margins(config: AdaptiveConfig, initial: [f64; 2]) -> TsMargins {
    TsMargins::adaptive(config, SCALAR_DIMS, &[0, 1], 1, vec![0.0; 2], &initial).expect("valid")
}

fn feed(m: &mut TsMargins, e: [f64; 2]) {
    m.observe(&ScalarModel, &[0.0], None, &[0.0], &[-e[0], -e[1]]).expect("sizes");
}

/// Level 0.9 on 20 000 seeded draws per load: Gaussian (σ = 0.5 K, quantile 1.2816 σ) and
/// Laplace (scale 0.3 K, quantile b ln 5 at α = 0.1). After a burn-in of 2 000 samples the
/// share of misses must be within 0.01 of α. The tolerance: summing the log update over the
/// T = 18 000 counted samples gives `miss rate − α = ln(m_end / m_start) / (γ T)` exactly
/// while the clamp is inactive, at most ln(10 / 0.02) / (0.05 · 18 000) = 0.0069 here (and
/// iid sampling alone would scatter a 10 % frequency by sqrt(0.09 / 18 000) = 0.0022). The
/// margin's mean over the counted samples must be within 3 % of the true quantile (the
/// log-scale step of γ α = 0.5 % per hit keeps it close; measured: within 1 %).
#[test]
fn adaptive_margin_reaches_its_coverage_on_known_distributions() {
    let cfg = AdaptiveConfig { level: 0.9, gain: 0.05, min_k: 0.02, max_k: 10.0, initial_k: 1.0 };
    let mut m = stream_margins(cfg, [3.0, 0.1]);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (sigma, b) = (0.5, 0.3);
    let draw = |rng: &mut ChaCha8Rng| [sigma * normal(rng), b * laplace(rng)];
    for _ in 0..2000 {
        feed(&mut m, draw(&mut rng));
    }
    m.reset_counts();
    let start = m.margins_k().to_vec();
    let t = 18_000;
    for _ in 0..t {
        feed(&mut m, draw(&mut rng));
    }
    let mean = m.mean_margins_k();
    let a = m.state().adaptive.as_ref().expect("adaptive");
    let quantile = [sigma * 1.2815515655446004, b * 5f64.ln()];
    for i in 0..2 {
        let rate = a.missed[i] as f64 / a.observed[i] as f64;
        assert_eq!(a.observed[i], t as u64);
        let identity = (a.margin_k[i] / start[i]).ln() / (cfg.gain * t as f64);
        assert!((rate - 0.1 - identity).abs() < 1e-9, "load {i}: rate {rate}, identity {identity}");
        assert!((rate - 0.1).abs() <= 0.01, "load {i}: miss rate {rate}");
        assert!((mean[i] / quantile[i] - 1.0).abs() < 0.03, "load {i}: mean margin {}", mean[i]);
    }
    assert_eq!(m.miss_counts(), [(2 * t as u64, a.missed[0] + a.missed[1])]);
}

/// The errors shrink fivefold after 3 000 samples: with the default gain (0.5) at level 0.9
/// the margin follows within 300 samples (ln 5 / (γ α) = 32 samples of hits would do), and
/// rises again when the errors grow back. The margin's geometric mean over the last 250
/// samples of each phase scales with the errors (ratio 0.2 within 15 %) and the phase's share
/// of misses is α within 0.05 (250 samples: the sampling std of a 10 % frequency is 0.019).
/// With this large gain the margin's mean sits above the quantile (a miss raises it by 57 %,
/// a hit lowers it by 5 %), while the share of misses is still α.
#[test]
fn adaptive_margin_shrinks_when_the_errors_shrink() {
    let cfg = AdaptiveConfig { level: 0.9, ..AdaptiveConfig::default() };
    let mut m = stream_margins(cfg, [1.0, 1.0]);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut phase = |m: &mut TsMargins, sigma: f64, n: usize| {
        let mut log_sum = 0.0;
        for k in 0..n {
            if k == n - 250 {
                m.reset_counts();
            }
            let e = sigma * normal(&mut rng);
            feed(m, [e, e]);
            if k >= n - 250 {
                log_sum += m.margins_k()[0].ln() / 250.0;
            }
        }
        let (seen, missed) = m.miss_counts()[0];
        (log_sum.exp(), missed as f64 / seen as f64)
    };
    let (big, rate) = phase(&mut m, 1.0, 3000);
    assert!((rate - 0.1).abs() < 0.05, "σ = 1: miss rate {rate}");
    let (small, rate) = phase(&mut m, 0.2, 300);
    assert!((small / big / 0.2 - 1.0).abs() < 0.15, "σ = 0.2: {small} against {big}");
    assert!((rate - 0.1).abs() < 0.05, "σ = 0.2: miss rate {rate}");
    assert!(m.margins_k()[0] < 0.35 * big);
    let (again, rate) = phase(&mut m, 1.0, 300);
    assert!((again / big - 1.0).abs() < 0.15, "σ = 1 again: {again} against {big}");
    assert!((rate - 0.1).abs() < 0.05, "σ = 1 again: miss rate {rate}");
}

/// The margins stay within [min_k, max_k]: errors far above max_k pin them there, errors far
/// below min_k at min_k.
#[test]
fn margins_are_bounded() {
    let cfg = AdaptiveConfig { level: 0.95, gain: 1.0, min_k: 0.1, max_k: 2.0, initial_k: 1.0 };
    let mut m = stream_margins(cfg, [1.0, 1.0]);
    for _ in 0..100 {
        feed(&mut m, [50.0, -50.0]);
    }
    assert_eq!(m.margins_k(), [2.0, 0.1]);
    // A fixed back-off of 0.5 K is added to every lead.
    let m = TsMargins::adaptive(cfg, SCALAR_DIMS, &[0, 1], 1, vec![0.5, 0.0], &[7.0, 0.0])
        .expect("valid");
    assert_eq!(m.margins_k(), [2.0, 0.1], "initial margins are clamped");
    let mut out = vec![0.0; 6];
    m.tighten(&[65.0, 70.0, 70.0], &mut out).expect("sizes");
    assert_eq!(out, [67.5, 65.1, 72.5, 70.1, 72.5, 70.1]);
}

/// One simulated closed loop of [`ScalarModel`] against a "plant" that is the same model with
/// a different gain and an output bias: per sample the observer's x̂(k|k−1) and d̂(k), the
/// input, the measurement, and the margins' residuals after observing it.
struct Loop {
    x_hat: Vec<f64>,
    d_hat: Vec<Option<[f64; 2]>>,
    u: Vec<f64>,
    y: Vec<[f64; 2]>,
    residuals: Vec<Vec<f64>>,
}

fn run_loop(obs: &mut Observer, m: &mut TsMargins, steps: usize) -> Loop {
    let model = ScalarModel;
    let mut x_plant = 1.0;
    let mut lp = Loop { x_hat: vec![], d_hat: vec![], u: vec![], y: vec![], residuals: vec![] };
    for k in 0..steps {
        let u = [(k as f64 * 0.37).sin() + 0.2 * (k as f64 * 1.3).cos()];
        let y = [2.0 * x_plant + 0.3, x_plant + u[0] - 0.1 * (k as f64 * 0.2).sin()];
        x_plant = 0.85 * x_plant + 0.6 * u[0];
        let d = obs.disturbance().map(|d| [d[0], d[1]]);
        lp.x_hat.push(obs.state()[0]);
        lp.d_hat.push(d);
        lp.u.push(u[0]);
        lp.y.push(y);
        m.observe(&model, obs.state(), obs.disturbance(), &u, &y).expect("sizes");
        lp.residuals.push(m.last_residuals_k().to_vec());
        obs.update(&model, &u, &y).expect("sizes");
    }
    lp
}

/// The residual of lead ℓ at sample k, by an explicit roll-out of the model from the logged
/// x̂(k − ℓ + 1) with the logged inputs, plus the logged d̂(k − ℓ + 1).
fn rollout_residual(lp: &Loop, k: usize, lead: usize, load: usize) -> f64 {
    let s = k + 1 - lead;
    let mut x = lp.x_hat[s];
    for &u in &lp.u[s..k] {
        x = 0.9 * x + 0.5 * u;
    }
    let y = [2.0 * x, x + lp.u[k]];
    y[load] + lp.d_hat[s].map_or(0.0, |d| d[load]) - lp.y[k][load]
}

/// With the offset-free observer, the lead-1 residual is minus its innovation
/// `ν = y_meas − g(x̂, u) − d̂`, which the scalar filter turns into `d̂+ = d̂ + L ν`: with the
/// gains `L_k = p_k / (p_k + r)`, `p_{k+1} = (1 − L_k) p_k + q` computed here from the
/// configuration, `e(1) = −(d̂(k+1) − d̂(k)) / L_k`. Every other lead matches an explicit
/// roll-out, and there are N live leads from sample N − 1 on.
#[test]
fn lead_one_residual_is_the_offset_free_innovation() {
    let model = ScalarModel;
    let (r_rel, dist) = (0.05, DisturbanceConfig { disturbance_std: 0.02, initial_std: 1.0 });
    let scale = [1.5, 0.7];
    let mut obs = Observer::offset_free(&model, &scale, r_rel, &dist).expect("valid");
    let cfg = AdaptiveConfig::default();
    let horizon = 7;
    let mut m = TsMargins::adaptive(cfg, model.dims(), &[0, 1], horizon, vec![0.0; 2], &[0.5; 2])
        .expect("valid");
    let steps = 40;
    let lp = run_loop(&mut obs, &mut m, steps);
    for i in 0..2 {
        let (r, q) = ((r_rel * scale[i]).powi(2), (dist.disturbance_std * scale[i]).powi(2));
        let mut p = (dist.initial_std * scale[i]).powi(2);
        for k in 0..steps - 1 {
            let gain = p / (p + r);
            p = (1.0 - gain) * p + q;
            let (d0, d1) = (lp.d_hat[k].unwrap()[i], lp.d_hat[k + 1].unwrap()[i]);
            let e1 = lp.residuals[k][i];
            let want = -(d1 - d0) / gain;
            assert!((e1 - want).abs() <= 1e-9 * (1.0 + want.abs()), "k {k}: {e1} vs {want}");
        }
    }
    for k in 0..steps {
        let live = lp.residuals[k].len() / 2;
        assert_eq!(live, (k + 1).min(horizon), "sample {k}");
        for lead in 1..=live {
            for i in 0..2 {
                let (got, want) =
                    (lp.residuals[k][(lead - 1) * 2 + i], rollout_residual(&lp, k, lead, i));
                assert!((got - want).abs() <= 1e-12, "k {k} lead {lead} load {i}: {got} vs {want}");
            }
        }
    }
}

/// With the EKF the state is corrected from the measurements, so every branch holds its own
/// state (no shared steps): every lead's residual still matches the explicit roll-out.
#[test]
fn every_lead_matches_a_rollout_with_the_ekf() {
    let model = ScalarModel;
    let cfg = EkfConfig { measurement_std: 0.1, process_std: 0.05, initial_std: 1.0 };
    let mut obs = Observer::ekf(&model, &[1.0, 1.0], &cfg).expect("valid");
    let mut m = TsMargins::adaptive(
        AdaptiveConfig::default(),
        model.dims(),
        &[1, 0],
        5,
        vec![0.0; 2],
        &[0.5; 2],
    )
    .expect("valid");
    let lp = run_loop(&mut obs, &mut m, 30);
    let mut distinct = false;
    for k in 0..30 {
        let live = lp.residuals[k].len() / 2;
        for lead in 1..=live {
            for (i, load) in [1, 0].into_iter().enumerate() {
                let (got, want) =
                    (lp.residuals[k][(lead - 1) * 2 + i], rollout_residual(&lp, k, lead, load));
                assert!((got - want).abs() <= 1e-12, "k {k} lead {lead}: {got} vs {want}");
            }
        }
        distinct |= live > 1 && lp.residuals[k][0] != lp.residuals[k][2];
    }
    assert!(distinct, "the branches' predictions differ");
}

/// Saving the state after 25 samples (JSON), rebuilding, and running both on the same next 25
/// samples gives the same margins, branches and counts to the bit.
#[test]
fn state_round_trip_gives_the_same_margins() {
    let model = ScalarModel;
    let mut obs = Observer::ekf(&model, &[1.0, 1.0], &EkfConfig::default()).expect("valid");
    let cfg = AdaptiveConfig { level: 0.8, ..AdaptiveConfig::default() };
    let mut m = TsMargins::adaptive(cfg, model.dims(), &[0, 1], 9, vec![0.1, 0.2], &[0.3, 2.0])
        .expect("valid");
    run_loop(&mut obs, &mut m, 25);
    let json = serde_json::to_string(m.state()).expect("serialise");
    let state: MarginState = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(&state, m.state());
    let mut back = TsMargins::from_state(state).expect("consistent");
    let mut obs2 = obs.clone();
    let a = run_loop(&mut obs, &mut m, 25);
    let b = run_loop(&mut obs2, &mut back, 25);
    assert_eq!(a.residuals, b.residuals);
    assert_eq!(m, back);
    assert!(m.margins_k().iter().zip(back.margins_k()).all(|(x, y)| x.to_bits() == y.to_bits()));
    assert_ne!(m.margins_k(), [0.3, 2.0].repeat(4), "the margins moved");
}

/// Wrong sizes and out-of-range settings are errors naming what is wrong.
#[test]
fn invalid_settings_and_sizes_are_errors() {
    let field = |c: AdaptiveConfig| match c.validate() {
        Err(NmpcError::InvalidConfig { field, .. }) => field,
        other => panic!("expected an invalid field, got {other:?}"),
    };
    let d = AdaptiveConfig::default();
    assert_eq!(field(AdaptiveConfig { level: 1.0, ..d }), "level");
    assert_eq!(field(AdaptiveConfig { level: 0.2, ..d }), "level");
    assert_eq!(field(AdaptiveConfig { gain: 0.0, ..d }), "gain");
    assert_eq!(field(AdaptiveConfig { min_k: 0.0, ..d }), "min_k");
    assert_eq!(field(AdaptiveConfig { min_k: 11.0, ..d }), "min_k");
    assert_eq!(field(AdaptiveConfig { max_k: 60.0, ..d }), "max_k");
    assert_eq!(field(AdaptiveConfig { initial_k: 0.0, ..d }), "initial_k");
    assert!(TsMargins::fixed(vec![0.5, -1.0]).is_err());
    let mut m = stream_margins(d, [1.0, 1.0]);
    let e = m.observe(&ScalarModel, &[0.0, 1.0], None, &[0.0], &[0.0; 2]).unwrap_err();
    assert!(matches!(e, NmpcError::DimensionMismatch { what: "margin x_hat", .. }), "{e}");
    let e = m.observe(&ScalarModel, &[0.0], None, &[0.0], &[f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(e, NmpcError::NonFinite { .. }), "{e}");
    assert!(m.tighten(&[65.0], &mut [0.0; 3]).is_err());
    let mut state = m.state().clone();
    state.adaptive.as_mut().unwrap().margin_k.pop();
    assert!(TsMargins::from_state(state).is_err());
    // A fixed back-off is a no-op for observe.
    let mut f = TsMargins::fixed(vec![0.5, 1.0]).expect("valid");
    f.observe(&ScalarModel, &[0.0, 9.0], None, &[], &[]).expect("no-op");
    let mut out = [0.0; 4];
    f.tighten(&[65.0, 70.0], &mut out).expect("sizes");
    assert_eq!(out, [65.5, 66.0, 70.5, 71.0]);
    assert!(f.margins_k().is_empty() && f.last_residuals_k().is_empty());
}
