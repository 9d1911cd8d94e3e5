//! Tests of `forecast.kind = "model"` in the closed loop: the scenario's fields and their
//! errors, a chained run of days on the forecaster whose day boundaries are seamless (a day
//! of a longer run is the run of that day alone, forecasts included), forecasts that are
//! not the truth and are what the policy, and the NMPC, receive.

use dhs_graph::Network;

use crate::forecaster::{
    DayAheadForecaster, ForecasterConfig, History, ModelDemandForecast, WeatherErrorModel,
};
use crate::step::{Decision, Observation, StepInput, StepPolicy};
use crate::tests::{TINY, short_day, tiny_model};
use crate::*;

const DAYS: usize = 26;
const FIT_DAYS: usize = 21;
const MODEL: &str = "kind = \"model\"\nfit_days = 21\nyear = 2010\nweather_seed = 3";

/// Outdoor temperature of hour h: a slow swing of a nine-day period, a daily cycle and a
/// deterministic wobble (no random numbers: the test data are the same on every platform).
fn t_out(h: usize) -> f64 {
    let x = h as f64;
    let tau = 2.0 * std::f64::consts::PI;
    4.0 + 6.0 * (tau * x / (24.0 * 9.0)).sin()
        + 3.0 * (tau * (x - 9.0) / 24.0).sin()
        + 1.5 * (0.37 * x).sin() * (0.11 * x).cos()
}

/// A profile of `DAYS` days of the tiny network whose demand fractions follow the 24 h mean
/// of the outdoor temperature (a heating-degree relation the forecaster can learn) with a
/// morning peak and a per-load wobble, at 12 samples per hour.
fn profile(with_t_out: bool) -> DayProfile {
    let head = if with_t_out { ",T_out" } else { "" };
    let mut text = format!("hour,price_eur_mwh,demand_frac_1,demand_frac_2{head}\n");
    for h in 0..DAYS * 24 {
        let mean = (0..24).map(|j| t_out(h.saturating_sub(j))).sum::<f64>() / 24.0;
        let base = 0.25 + 0.035 * (15.0 - mean).max(0.0);
        let peak = if (6..9).contains(&(h % 24)) { 0.1 } else { 0.0 };
        let f1 = base + peak + 0.02 * (0.71 * h as f64).sin();
        let f2 = 0.9 * base + peak + 0.02 * (0.53 * h as f64).cos();
        let t = if with_t_out { format!(",{:.3}", t_out(h)) } else { String::new() };
        text.push_str(&format!("{h},{},{f1:.5},{f2:.5}{t}\n", 50 + 5 * (h % 24)));
    }
    DayProfile::from_csv_str(&text, &[1, 2], &[100.0, 150.0], 12).expect("profile")
}

/// The tiny network's short scenario with `start`, the test's first day and the forecast.
fn scenario(forecast: &str, first_day: usize, steps: usize) -> Result<Scenario, ControlError> {
    let text = format!("start = \"10-01\"\nfirst_day = {first_day}\n")
        + &short_day(steps, 288).replacen("kind = \"perfect\"\nrelative_std = 0.0", forecast, 1);
    Scenario::from_toml_str(&text)
}

/// A policy that records the demand forecasts it is given and sets T0s from them, so that
/// the plant's trajectory depends on the forecast.
#[derive(Default)]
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
        let total: f64 = input.demand_kw.iter().sum::<f64>() / 12.0;
        Ok(Decision::direct(65.0 + 0.05 * total, StepStatus::Rule))
    }
}

/// Records what any policy (here the NMPC) is given, then lets it decide.
struct Spy<P> {
    inner: P,
    seen: Vec<Vec<f64>>,
}

impl<P: StepPolicy> StepPolicy for Spy<P> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn horizon_steps(&self) -> usize {
        self.inner.horizon_steps()
    }

    fn decide(&mut self, input: &StepInput<'_>) -> Result<Decision, ControlError> {
        self.seen.push(input.demand_kw.to_vec());
        self.inner.decide(input)
    }

    fn observe(&mut self, obs: &Observation<'_>) -> Result<(), ControlError> {
        self.inner.observe(obs)
    }
}

/// The forecaster as the scenario builds it, by hand: fitted on the hourly means of the
/// profile's first 21 days, from 2010-10-01 00:00, the weather error of seed 3.
fn hand_built(p: &DayProfile) -> ModelDemandForecast {
    let start = dhs_signals::weather::LocalHour { year: 2010, month: 10, day: 1, hour: 0 };
    let hours = FIT_DAYS * 24;
    let t: Vec<f64> = (0..hours).map(|h| p.t_out_c(h * 12).expect("T_out")).collect();
    let loads: Vec<f64> = (0..hours)
        .flat_map(|h| {
            (0..2).map(move |i| (0..12).map(|q| p.demand(h * 12 + q)[i]).sum::<f64>() / 12.0)
        })
        .collect();
    let w = dhs_signals::weather::Weather::from_parts(start, None, t);
    let hist = History::from_loads(w, vec!["P_1".into(), "P_2".into()], &loads).expect("history");
    let cfg = ForecasterConfig { horizon_h: 24, weather_input: true, holidays: true };
    let f = DayAheadForecaster::fit(&hist, hours, cfg).expect("fit");
    ModelDemandForecast::new(f, start, &[1, 2], 300.0, WeatherErrorModel::default(), 3)
        .expect("hook")
}

/// Two chained days on the forecaster (days 22 and 23 of the profile): the plant, the
/// policy and the forecaster carry across midnight. Day 0 of the run is the run of that day
/// alone to the bit (forecasts, set-points, costs), and the second day's forecasts are those
/// of a run that starts on it: the forecaster is fitted once on its fixed history and
/// forecasts every sample from the profile's past, with no state of the run. The forecasts
/// are the hand-built forecaster's, they are not the truth, and their error is that of a
/// forecast (a mean absolute error of a few per cent of the demand, not zero).
#[test]
fn chained_days_on_the_forecaster_are_seamless() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let p = profile(true);
    let two_days = scenario(MODEL, 22, 576).expect("scenario");
    let mut rec2 = Recorder::default();
    let run2 = run_day_with(&net, &two_days, &p, &mut rec2, &mut |_, _| {}).expect("two days");
    assert_eq!(run2.days.len(), 2);
    let mut rec1 = Recorder::default();
    let one = scenario(MODEL, 22, 288).expect("scenario");
    let run1 = run_day_with(&net, &one, &p, &mut rec1, &mut |_, _| {}).expect("one day");
    assert_eq!(rec1.seen, rec2.seen[..288]);
    for (a, b) in run1.records.iter().zip(&run2.records) {
        assert_eq!(a.t0s_c.to_bits(), b.t0s_c.to_bits());
        assert_eq!(a.out.mean_p0_kw.to_bits(), b.out.mean_p0_kw.to_bits());
    }
    assert_eq!(run1.metrics.cost_eur.to_bits(), run2.days[0].cost_eur.to_bits());
    let mut rec_b = Recorder::default();
    let day_b = scenario(MODEL, 23, 288).expect("scenario");
    run_day_with(&net, &day_b, &p, &mut rec_b, &mut |_, _| {}).expect("second day alone");
    assert_eq!(rec_b.seen, rec2.seen[288..]);
    // The hand-built forecaster on the profile's samples 22 · 288 + k.
    let mut hook = hand_built(&p);
    let k0 = 22 * 288;
    let mut want = vec![0.0; 24];
    let (mut abs_err, mut truth_sum, mut differ) = (0.0, 0.0, 0);
    for (k, got) in rec2.seen.iter().enumerate() {
        hook.fill(&p, k0 + k, 12, &[0, 1], &mut want).expect("fill");
        assert_eq!(got, &want, "sample {k}");
        for j in 0..12 {
            for i in 0..2 {
                let truth = p.demand(k0 + k + j)[i];
                abs_err += (got[j * 2 + i] - truth).abs();
                truth_sum += truth;
                differ += usize::from(got[j * 2 + i] != truth);
            }
        }
    }
    let mape = 100.0 * abs_err / truth_sum;
    assert!(differ > rec2.seen.len() * 24 * 9 / 10, "{differ} forecasts differ from the truth");
    assert!((0.3..15.0).contains(&mape), "forecast error {mape} % of the demand");
    // The perfect forecast of the same days is the truth, and gives other set-points.
    let mut perfect = Recorder::default();
    let sc = scenario("kind = \"perfect\"", 22, 288).expect("scenario");
    let run_p = run_day_with(&net, &sc, &p, &mut perfect, &mut |_, _| {}).expect("perfect");
    assert_eq!(perfect.seen[5][0], p.demand(k0 + 5)[0]);
    assert!(run_p.records.iter().zip(&run1.records).any(|(a, b)| a.t0s_c != b.t0s_c));
}

/// The NMPC of `run_day` gets the forecaster's demands: a spy around the controller records
/// the hand-built forecaster's numbers, and the NMPC's set-points differ from its run on
/// the perfect forecast.
#[test]
fn the_nmpc_receives_the_forecasters_demands() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let p = profile(true);
    let model = tiny_model();
    let run = |forecast: &str| {
        let sc = scenario(forecast, 22, 6).expect("scenario");
        let c = NmpcController::new(&model, &sc, &[1, 2]).expect("controller");
        let mut spy = Spy { inner: c, seen: Vec::new() };
        let run = run_day_with(&net, &sc, &p, &mut spy, &mut |_, _| {}).expect("nmpc");
        (run, spy.seen)
    };
    let (with_model, seen) = run(MODEL);
    let (with_truth, _) = run("kind = \"perfect\"");
    let mut hook = hand_built(&p);
    let mut want = vec![0.0; 24];
    for (k, got) in seen.iter().enumerate() {
        hook.fill(&p, 22 * 288 + k, 12, &[0, 1], &mut want).expect("fill");
        assert_eq!(got, &want, "sample {k}");
    }
    assert!(with_model.records.iter().all(|r| matches!(r.status, StepStatus::Solver(_))));
    assert!(
        with_model.records.iter().zip(&with_truth.records).any(|(a, b)| a.t0s_c != b.t0s_c),
        "the NMPC's set-points do not depend on its forecast"
    );
    let s = DaySummary::new(&with_model, &scenario(MODEL, 22, 6).expect("sc"), Policy::Rule, "h");
    assert_eq!(s.forecast, "model(fit_days=21, weather_seed=3, sigma_k=0.5..1.8, correlation=0.9)");
}

/// The model forecast's fields and their errors, each naming the field.
#[test]
fn model_forecast_fields_are_checked() {
    let sc = scenario(&format!("{MODEL}\nweather_error = {{ sigma_1h_k = 0.2, sigma_24h_k = 1.0, correlation = 0.5 }}\nhorizon_h = 30\nholidays = false"), 22, 288)
        .expect("scenario");
    let f = sc.forecast;
    assert_eq!(
        (f.kind, f.fit_days, f.year, f.weather_seed),
        (ForecastKind::Model, Some(21), Some(2010), Some(3))
    );
    assert_eq!(f.model_horizon_h(), 30);
    assert_eq!(f.model_weather_error().sigma_24h_k, 1.0);
    assert_eq!(f.holidays, Some(false));
    for (forecast, field) in [
        ("kind = \"model\"\nyear = 2010", "forecast.fit_days"),
        ("kind = \"model\"\nfit_days = 20\nyear = 2010", "forecast.fit_days"),
        ("kind = \"model\"\nfit_days = 21", "forecast.year"),
        ("kind = \"perfect\"\nfit_days = 21", "forecast.fit_days"),
        (
            "kind = \"multiplicative\"\nrelative_std = 0.1\nweather_seed = 2",
            "forecast.weather_seed",
        ),
        (&format!("{MODEL}\nrelative_std = 0.1"), "forecast.relative_std"),
        (&format!("{MODEL}\nhorizon_h = 0"), "forecast.horizon_h"),
        (
            &format!(
                "{MODEL}\nweather_error = {{ sigma_1h_k = 2.0, sigma_24h_k = 1.0, correlation = 0.5 }}"
            ),
            "forecast.weather_error",
        ),
    ] {
        let e = scenario(forecast, 22, 288).expect_err(forecast).to_string();
        assert!(e.contains(&format!("`{field}`")), "{forecast}: {e}");
    }
    let no_start = short_day(288, 288).replacen("kind = \"perfect\"\nrelative_std = 0.0", MODEL, 1);
    let e = Scenario::from_toml_str(&no_start).expect_err("no start").to_string();
    assert!(e.contains("`start`"), "{e}");
    // The profile must hold the fitting period and the outdoor temperature.
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let long = scenario(&MODEL.replace("fit_days = 21", "fit_days = 27"), 22, 288).expect("sc");
    let e = run_day(&net, &long, &profile(true), Policy::Rule, &mut |_, _| {})
        .expect_err("fit beyond the profile")
        .to_string();
    assert!(e.contains("`forecast.fit_days`") && e.contains("has 26"), "{e}");
    let sc = scenario(MODEL, 22, 288).expect("sc");
    let e = run_day(&net, &sc, &profile(false), Policy::Rule, &mut |_, _| {})
        .expect_err("no T_out")
        .to_string();
    assert!(e.contains("T_out"), "{e}");
}
