//! Tests of the forecaster: a known weather-load relation recovered, the AR correction of a
//! known AR(1) residual, the weather-error model's spread by lead, the holidays against known
//! dates, the history parser's errors, and the closed-loop hook against a direct forecast.

use super::*;
use crate::error::ControlError;
use crate::profile::DayProfile;
use crate::step::{Decision, StepInput, StepPolicy};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A year-like outdoor temperature: a slow seasonal swing across the 15 °C base, a daily
/// cycle and an AR(1) weather anomaly (°C), from a fixed seed.
fn temperatures(n: usize, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut anomaly = 0.0;
    (0..n)
        .map(|k| {
            let z: f64 = StandardNormal.sample(&mut rng);
            anomaly = 0.98 * anomaly + 0.4 * z;
            let k = k as f64;
            6.0 + 9.0 * (2.0 * std::f64::consts::PI * k / (24.0 * 60.0)).sin()
                + 3.0 * (2.0 * std::f64::consts::PI * (k - 9.0) / 24.0).sin()
                + anomaly
        })
        .collect()
}

const START: LocalHour = LocalHour { year: 2010, month: 10, day: 1, hour: 0 };

/// The noise-free relation: a base load with a morning peak on working days, plus 12 kW per
/// kelvin of the day mean below 15 °C and 4 kW per kelvin of the 72 h smoothing below
/// 15 °C; every term is a feature of the model, so the fit can reproduce it exactly.
fn relation(t: &[f64]) -> Vec<f64> {
    let d = Derived::new(START, t);
    (0..t.len())
        .map(|k| {
            let h = hour_after(START, k);
            let wd = weekday(days_from_civil(h.year, h.month, h.day));
            let peak = if wd <= 5 && (6..9).contains(&h.hour) { 30.0 } else { 0.0 };
            200.0 + peak + 12.0 * (15.0 - d.day[k]).max(0.0) + 4.0 * (15.0 - d.e2[k]).max(0.0)
        })
        .collect()
}

/// A one-load history from temperatures and loads.
fn history(t: &[f64], load: &[f64]) -> History {
    let w = Weather::from_parts(START, Some(60), t.to_vec());
    History::from_loads(w, vec!["P_1".into()], load).unwrap()
}

#[track_caller]
fn check(got: f64, want: f64, tol: f64, what: &str) {
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want} (tolerance {tol})");
}

/// Data from the known relation plus white noise of σ = 2 kW. With the true weather as the
/// forecast, the forecast error is the noise plus the estimation error of p
/// coefficients from n ≈ 2700 hours, whose RMS is about σ √(p/n) ≈ 0.55 kW (p = 206): the RMSE of
/// the total lies within [σ, 1.15 σ] (√(1 + p/n) ≈ 1.04 and the AR terms fit no more than
/// noise), and the static model reproduces the noise-free relation on the test period to
/// RMS 3 σ √(p/n). The residual is white, so the AR coefficients are zero within four
/// standard errors: 1/√n for a, √(24/n) for b (r̄₂₄ has a 24th of the variance of r).
#[test]
fn recovers_a_known_weather_load_relation() {
    let n = 24 * 150;
    let t = temperatures(n, 7);
    let truth = relation(&t);
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let sigma = 2.0;
    let noisy: Vec<f64> = truth
        .iter()
        .map(|y| {
            y + sigma * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut rng)
        })
        .collect();
    let hist = history(&t, &noisy);
    let split = 24 * 120;
    let cfg = ForecasterConfig { horizon_h: 24, weather_input: true, holidays: false };
    let f = DayAheadForecaster::fit(&hist, split, cfg).unwrap();
    let n_fit = (split - BURN_IN_H) as f64;
    for lead in [1, 12, 24] {
        let [a, b] = f.ar_coefficients(lead, 1);
        assert!(
            a.abs() < 4.0 / n_fit.sqrt() && b.abs() < 4.0 * (24.0 / n_fit).sqrt(),
            "lead {lead}: {a} {b}"
        );
    }
    // the static part against the noise-free relation over the test period
    let d = Derived::new(START, &t);
    let mut x = vec![0.0; cfg.n_features()];
    let mut sq = 0.0;
    for (k, want) in truth.iter().enumerate().skip(split) {
        d.features(&cfg, k, hour_after(START, k), &mut x);
        let y: f64 = x.iter().enumerate().map(|(j, v)| v * f.coefficient(j, 0)).sum();
        sq += (y - want).powi(2);
    }
    let rms = (sq / (n - split) as f64).sqrt();
    check(rms, 0.0, 3.0 * sigma * (cfg.n_features() as f64 / n_fit).sqrt(), "static RMS");
    let bt = backtest(&hist, split, 24, false, &WeatherErrorModel::PERFECT, 1).unwrap();
    let rmse = bt.with_weather.rmse_total_kw;
    assert!((sigma..=1.15 * sigma).contains(&rmse), "RMSE {rmse} vs σ {sigma}");
    // without weather the heating-degree terms are missing: much worse
    assert!(bt.without_weather.rmse_total_kw > 3.0 * rmse, "{bt:?}");
    assert_eq!(bt.origins, n - 24 - split + 1);
    assert_eq!(bt.with_weather.mape_pct_by_lead.len(), 24);
    assert_eq!(bt.with_weather.mape_pct_by_load[0].0, "P_1");
}

/// The relation plus an AR(1) residual r(k) = 0.8 r(k − 1) + w(k), σ_w = 3 kW, without other
/// noise: the direct AR coefficient of lead ℓ is 0.8^ℓ (r(t+ℓ) = 0.8^ℓ r(t) + noise
/// independent of r(t) and of the past residuals in r̄₂₄), so a_ℓ → 0.8^ℓ and b_ℓ → 0. Their
/// standard errors from n ≈ 2700 hours are about √(1 − 0.8^{2ℓ}) / √n · (1 + the
/// collinearity of r and r̄₂₄), below 0.03; the tolerance is 0.08.
#[test]
fn recovers_a_known_autoregressive_residual() {
    let n = 24 * 120;
    let t = temperatures(n, 3);
    let truth = relation(&t);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut r = 0.0;
    let y: Vec<f64> = truth
        .iter()
        .map(|v| {
            let z: f64 = StandardNormal.sample(&mut rng);
            r = 0.8 * r + 3.0 * z;
            v + r
        })
        .collect();
    let hist = history(&t, &y);
    let cfg = ForecasterConfig { horizon_h: 6, weather_input: true, holidays: false };
    let f = DayAheadForecaster::fit(&hist, n, cfg).unwrap();
    for lead in 1..=6 {
        let [a, b] = f.ar_coefficients(lead, 0);
        check(a + b, 0.8f64.powi(lead as i32), 0.08, "a + b");
        check(a, 0.8f64.powi(lead as i32), 0.12, "a");
    }
}

/// 20 000 draws: the sample standard deviation at lead ℓ has a relative standard error of
/// 1/√(2N) = 0.5 %, the lag-one correlation a standard error of (1 − ρ²)/√N ≈ 0.0013; the
/// tolerances are 3 % and 0.01.
#[test]
fn weather_error_std_grows_with_lead_as_specified() {
    let model = WeatherErrorModel::default();
    model.validate().unwrap();
    let n = 20_000;
    let leads = 36;
    let mut sum2 = vec![0.0; leads];
    let mut cross = vec![0.0; leads];
    let mut e = vec![0.0; leads];
    for i in 0..n {
        model.draw(11, i as u64, &mut e);
        for l in 0..leads {
            sum2[l] += e[l] * e[l];
            if l > 0 {
                cross[l] += e[l] * e[l - 1];
            }
        }
    }
    check(model.sigma_k(1), 0.5, 1e-12, "σ1");
    check(model.sigma_k(24), 1.8, 1e-12, "σ24");
    for l in 0..leads {
        let s = (sum2[l] / n as f64).sqrt();
        let want = model.sigma_k(l + 1);
        check(s / want, 1.0, 0.03, &format!("std at lead {}", l + 1));
        if l > 0 {
            let rho = cross[l] / n as f64 / (s * (sum2[l - 1] / n as f64).sqrt());
            check(rho, 0.9, 0.01, &format!("correlation at lead {}", l + 1));
        }
    }
    // the same seed and stream give the same draw; another stream another
    let (mut a, mut b, mut c) = (vec![0.0; 5], vec![0.0; 5], vec![0.0; 5]);
    model.draw(1, 2, &mut a);
    model.draw(1, 2, &mut b);
    model.draw(1, 3, &mut c);
    assert_eq!(a, b);
    assert_ne!(a, c);
    let mut z = vec![1.0; 5];
    WeatherErrorModel::PERFECT.draw(1, 2, &mut z);
    assert!(z.iter().all(|v| *v == 0.0));
    assert!(WeatherErrorModel { correlation: 1.0, ..model }.validate().is_err());
    assert!(WeatherErrorModel { sigma_24h_k: 0.1, ..model }.validate().is_err());
}

/// Easter Sundays from published tables (the earliest and latest possible dates among them)
/// and the German holidays of the TRY year 2010 and of 2024.
#[test]
fn holidays_match_known_dates() {
    for (y, md) in [
        (1818, (3, 22)),
        (1943, (4, 25)),
        (2000, (4, 23)),
        (2008, (3, 23)),
        (2010, (4, 4)),
        (2019, (4, 21)),
        (2024, (3, 31)),
        (2038, (4, 25)),
        (2285, (3, 22)),
    ] {
        assert_eq!(easter_sunday(y), md, "Easter {y}");
    }
    assert_eq!(
        german_public_holidays(2010),
        [(1, 1), (4, 2), (4, 5), (5, 1), (5, 13), (5, 24), (10, 3), (12, 25), (12, 26)]
    );
    assert_eq!(
        german_public_holidays(2024),
        [(1, 1), (3, 29), (4, 1), (5, 1), (5, 9), (5, 20), (10, 3), (12, 25), (12, 26)]
    );
    assert!(is_german_public_holiday(2010, 5, 13));
    assert!(!is_german_public_holiday(2010, 5, 14));
    // a holiday takes the Sunday's hours of the week; the Thursday of Ascension 2010 does
    let asc = LocalHour { year: 2010, month: 5, day: 13, hour: 7 };
    assert_eq!(hour_of_week(asc, true), 6 * 24 + 7);
    assert_eq!(hour_of_week(asc, false), 3 * 24 + 7);
}

#[test]
fn history_errors_name_row_and_column() {
    let ok = "time,T_out,P_2,P_1\n2010-01-01T00:00+01:00,1.0,5,6\n2010-01-01T01:00+01:00,2.0,7,8\n";
    let h = History::from_csv_str(ok).unwrap();
    assert_eq!(h.names(), ["P_1", "P_2", "P_total"]);
    assert_eq!(h.values_kw(1), [8.0, 7.0, 15.0]);
    assert_eq!(h.hour_index("2010-01-01T01:00").unwrap(), 1);
    assert_eq!(h.hour_index("2010-01-02T00:00+01:00").unwrap(), 24);
    assert!(h.hour_index("2010-01-01T01:00Z").is_err());
    let err = |text: &str| History::from_csv_str(text).unwrap_err().to_string();
    let gap = "time,T_out,P_1\n2010-01-01T00:00+01:00,1,5\n2010-01-01T03:00+01:00,1,5\n";
    assert_eq!(
        err(gap),
        "row 2, column `time`: 2010-01-01T03:00+01:00 follows 2010-01-01T00:00+01:00: 2 missing \
         hour(s)"
    );
    let back = "time,T_out,P_1\n2010-01-01T01:00Z,1,5\n2010-01-01T00:00Z,1,5\n";
    assert!(err(back).starts_with("row 2, column `time`"), "{}", err(back));
    assert!(err("time,T_out,Q_1\n").contains("column `Q_1`: unknown column"));
    assert!(err("time,T_out,P_1,P_1\n").contains("appears twice"));
    assert!(err("time,T_out\n2010-01-01T00:00Z,1\n").contains("no load column"));
    let nan = "time,T_out,P_total\n2010-01-01T00:00Z,1,NaN\n";
    assert_eq!(err(nan), "row 1, column `P_total`: \"NaN\" is not a finite number");
    let neg = "time,T_out,P_1\n2010-01-01T00:00Z,1,-3\n";
    assert!(err(neg).starts_with("row 1, column `P_1`: -3 kW outside"));
    let short = "time,T_out,P_1\n2010-01-01T00:00Z,1\n";
    assert_eq!(err(short), "row 1: 2 fields, the header has 3");
    // too little to fit, a split outside
    assert!(matches!(
        DayAheadForecaster::fit(
            &h,
            2,
            ForecasterConfig { horizon_h: 24, weather_input: true, holidays: true }
        ),
        Err(ForecastError::TooLittle { .. })
    ));
    assert!(backtest(&h, 5, 24, true, &WeatherErrorModel::default(), 1).is_err());
}

/// The hook issues, at every hour h of a profile, the forecast of origin h − 1 from the
/// profile's past: the same numbers as the forecaster called directly on those hours.
#[test]
fn closed_loop_hook_equals_a_direct_forecast() {
    let n = 24 * 40;
    let t = temperatures(n, 5);
    let y = relation(&t);
    let two: Vec<f64> = y.iter().flat_map(|v| [0.6 * v, 0.4 * v]).collect();
    let w = Weather::from_parts(START, Some(60), t.clone());
    let hist = History::from_loads(w, vec!["P_3".into(), "P_7".into()], &two).unwrap();
    let cfg = ForecasterConfig { horizon_h: 6, weather_input: true, holidays: true };
    let f = DayAheadForecaster::fit(&hist, n, cfg).unwrap();
    let sph = 12;
    let demand: Vec<f64> =
        two.chunks(2).flat_map(|r| (0..sph).flat_map(move |_| r.to_vec())).collect();
    let t_samples: Vec<f64> = t.iter().flat_map(|v| [*v; 12]).collect();
    let profile =
        DayProfile::new(vec![50.0; n * sph], demand, 2).unwrap().with_t_out(t_samples).unwrap();
    let errors = WeatherErrorModel::default();
    let mut hook = ModelDemandForecast::new(f.clone(), START, &[3, 7], 300.0, errors, 9).unwrap();
    let hour = 400;
    let k = hour * sph + 5;
    let horizon = 40;
    let mut out = vec![0.0; horizon * 2];
    hook.fill(&profile, k, horizon, &[1, 0], &mut out).unwrap();
    // direct: origin hour − 1, the lookback, the same weather-forecast draw
    let origin = hour - 1;
    let p0 = origin + 1 - LOOKBACK_H;
    let mut err = vec![0.0; 6 + 23];
    errors.draw(9, hour as u64, &mut err);
    let fc: Vec<f64> = (0..29).map(|j| t[origin + 1 + j] + err[j]).collect();
    let past: Vec<f64> = (p0..=origin).flat_map(|k| hist.values_kw(k).to_vec()).collect();
    let mut direct = vec![0.0; 6 * 3];
    f.forecast(START, &[], &[], &fc, &mut direct).unwrap_err();
    f.forecast(hour_after(START, p0), &t[p0..=origin], &past, &fc, &mut direct).unwrap();
    for j in 0..horizon {
        let lead = ((k + j) / sph + 1 - hour).min(6);
        // the hook's hourly loads are means of 12 equal samples: equal to rounding
        check(out[j * 2], direct[(lead - 1) * 3 + 1], 1e-9, "slot 0 (load 7)");
        check(out[j * 2 + 1], direct[(lead - 1) * 3], 1e-9, "slot 1 (load 3)");
    }
    assert!(ModelDemandForecast::new(f, START, &[3, 8], 300.0, errors, 9).is_err());
}

/// A policy that records the demand forecasts it is given.
struct Recorder {
    seen: Vec<Vec<f64>>,
}

impl StepPolicy for Recorder {
    fn name(&self) -> &str {
        "recorder"
    }

    fn horizon_steps(&self) -> usize {
        12
    }

    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        self.seen.push(input.demand_kw.to_vec());
        Ok(Decision::direct(75.0, crate::StepStatus::Rule))
    }
}

/// `run_day_with` on the wrapper hands the policy the forecaster's demands (those of a
/// fresh hook on the same profile), not the scenario's perfect forecast.
#[test]
fn wrapped_policy_runs_the_day_on_the_forecasters_demands() {
    let n = 24 * 40;
    let t = temperatures(n, 2);
    let y = relation(&t);
    let f = DayAheadForecaster::fit(
        &history(&t, &y),
        n,
        ForecasterConfig { horizon_h: 24, weather_input: true, holidays: true },
    )
    .unwrap();
    let net = dhs_graph::Network::from_toml_str(
        "name = \"one\"\n[[node]]\nid = 0\nkind = \"station\"\n[[node]]\nid = 1\nkind = \"load\"\n\
         design_power_kw = 400.0\nreturn_setpoint_c = 45.0\n[[pipe]]\nfrom = 0\nto = 1\n\
         length_m = 300.0\ndiameter_m = 0.1\n",
    )
    .unwrap();
    let sc = crate::Scenario::from_toml_str(
        "day = \"day.csv\"\nsteps = 24\ntau_s = 300.0\nseed = 1\n[prerun]\nsteps = 12\n\
         t0s_c = 75.0\n[forecast]\nkind = \"perfect\"\n[observer]\nkind = \"open_loop\"\n\
         [rule]\nt0s_c = 75.0\n[nmpc]\nhorizon_steps = 12\nblock_steps = 3\n\
         day_first_step = 4\nday_last_step = 8\nsteps_per_day = 24\n",
    )
    .unwrap();
    // two hours of the history, from its hour 500, at 12 samples per hour
    let h0 = 500;
    let demand: Vec<f64> = (h0..h0 + 2).flat_map(|h| [y[h]; 12]).collect();
    let t_out: Vec<f64> = (h0..h0 + 2).flat_map(|h| [t[h]; 12]).collect();
    let profile = DayProfile::new(vec![50.0; 24], demand, 1).unwrap().with_t_out(t_out).unwrap();
    let start = hour_after(START, h0);
    let errors = WeatherErrorModel::default();
    let hook = ModelDemandForecast::new(f.clone(), start, &[1], 300.0, errors, 4).unwrap();
    let mut policy = WithDemandForecast::new(Recorder { seen: Vec::new() }, hook, &profile);
    crate::run_day_with(&net, &sc, &profile, &mut policy, &mut |_, _| {}).unwrap();
    let seen = &policy.inner().seen;
    assert_eq!(seen.len(), 24);
    let mut fresh = ModelDemandForecast::new(f, start, &[1], 300.0, errors, 4).unwrap();
    let mut want = vec![0.0; 12];
    for (k, got) in seen.iter().enumerate() {
        fresh.fill(&profile, k, 12, &[0], &mut want).unwrap();
        assert_eq!(got, &want, "sample {k}");
    }
    let truth: Vec<f64> = (0..12).map(|j| profile.demand(13 + j)[0]).collect();
    assert_ne!(seen[13], truth, "the forecast is not the truth");
}
