//! Tests of the heating curve: the curve against hand interpolation, the limits, the rate
//! limit and the outdoor-temperature filter sample by sample, the field-named errors, and the
//! commissioning on the tiny network (the shift found is the lowest that holds the bound).

use dhs_graph::Network;

use crate::tests::{TINY, short_day};
use crate::*;

const CURVE: &str = "[heating_curve]\npoints = [[-10.0, 90.0], [0.0, 80.0], [15.0, 68.0]]\n";

fn scenario(extra: &str, steps: usize, prerun: usize) -> Scenario {
    let text = short_day(steps, prerun).replacen("[nmpc]", &format!("{CURVE}{extra}\n[nmpc]"), 1);
    Scenario::from_toml_str(&text).expect("scenario")
}

/// A day of the tiny network with the outdoor temperature `t_out(hour)` and demand fractions
/// 0.7 and 0.8.
fn day_with_t_out(t_out: impl Fn(usize) -> f64) -> DayProfile {
    let text = "hour,price_eur_mwh,demand_frac_1,demand_frac_2,T_out\n".to_string()
        + &(0..24).map(|h| format!("{h},100,0.7,0.8,{}\n", t_out(h))).collect::<String>();
    DayProfile::from_csv_str(&text, &[1, 2], &[100.0, 150.0], 12).expect("day")
}

fn input(sample: usize, t_out_c: Option<f64>) -> StepInput<'static> {
    StepInput { sample, price_eur_mwh: &[], demand_kw: &[], ts_min_c: &[], t_out_c }
}

#[test]
fn the_curve_interpolates_and_is_flat_outside_its_points() {
    let c = scenario("", 4, 0).heating_curve.expect("curve");
    // Hand values: between (−10, 90) and (0, 80) the slope is −1 K/K; between (0, 80) and
    // (15, 68) it is −0.8 K/K.
    for (t_out, want) in [(-20.0, 90.0), (-10.0, 90.0), (-4.0, 84.0), (0.0, 80.0), (5.0, 76.0)]
        .into_iter()
        .chain([(15.0, 68.0), (30.0, 68.0)])
    {
        assert!((c.curve_c(t_out) - want).abs() < 1e-12, "T_out {t_out}: {}", c.curve_c(t_out));
    }
}

/// Shift, limits (the NMPC box 65-85 °C by default), the rate limit from the last applied
/// value (5 K from the pre-run's 75 °C) and the first-order filter.
#[test]
fn shift_limits_rate_limit_and_filter_apply_in_that_order() {
    let mut hc = HeatingCurve::from_scenario(&scenario("shift_k = 2.0", 4, 0)).expect("curve");
    // −4 °C: curve 84 + 2 = 86, clipped to 85, then at most 75 + 5 = 80.
    let d = hc.decide(&input(0, Some(-4.0))).expect("decide");
    assert_eq!((d.t0s_c, d.status), (80.0, StepStatus::HeatingCurve));
    let out = dhs_sim::Outputs::default();
    hc.observe(&Observation { sample: Some(0), t0s_c: 80.0, outputs: &out, demand_kw: &[] })
        .expect("observe");
    assert_eq!(hc.decide(&input(1, Some(-4.0))).expect("decide").t0s_c, 85.0);
    // 15 °C: 68 + 2 = 70, reached from 80 in one step of at most 5 K: 75.
    hc.observe(&Observation { sample: Some(1), t0s_c: 80.0, outputs: &out, demand_kw: &[] })
        .expect("observe");
    assert_eq!(hc.decide(&input(2, Some(15.0))).expect("decide").t0s_c, 75.0);
    let e = hc.decide(&input(3, None)).expect_err("no T_out").to_string();
    assert!(e.contains("T_out"), "{e}");
    // A 1 h filter at 300 s samples: α = 1 − exp(−1/12); the first value is taken as is.
    let mut f =
        HeatingCurve::from_scenario(&scenario("t_out_filter_h = 1.0\nrate_limit_k = 50.0", 4, 0))
            .expect("curve");
    assert_eq!(f.decide(&input(0, Some(0.0))).expect("decide").t0s_c, 80.0);
    let alpha = 1.0 - (-1.0f64 / 12.0).exp();
    let filtered = 0.0 + alpha * (10.0 - 0.0);
    let want = 80.0 - 0.8 * filtered;
    assert!((f.decide(&input(1, Some(10.0))).expect("decide").t0s_c - want).abs() < 1e-12);
}

#[test]
fn curve_errors_name_the_field() {
    for (edit, needle) in [
        ("points = [[0.0, 80.0]]", "heating_curve.points"),
        ("points = [[0.0, 80.0], [0.0, 70.0]]", "increase strictly"),
        ("points = [[0.0, 70.0], [10.0, 80.0]]", "must not rise"),
        ("points = [[0.0, 80.0], [10.0, 250.0]]", "[0, 200]"),
        ("points = [[-90.0, 80.0], [10.0, 70.0]]", "[-60, 60]"),
    ] {
        let text =
            short_day(4, 0).replacen("[nmpc]", &format!("[heating_curve]\n{edit}\n[nmpc]"), 1);
        let e = Scenario::from_toml_str(&text).expect_err(needle).to_string();
        assert!(e.contains(needle), "{needle}: {e}");
    }
    for (extra, field) in [
        ("shift_k = 60.0", "heating_curve.shift_k"),
        ("rate_limit_k = 0.0", "heating_curve.rate_limit_k"),
        ("t_out_filter_h = -1.0", "heating_curve.t_out_filter_h"),
        ("t0s_min_c = 300.0", "heating_curve.t0s_min_c"),
        ("bogus = 1", "bogus"),
    ] {
        let text = short_day(4, 0).replacen("[nmpc]", &format!("{CURVE}{extra}\n[nmpc]"), 1);
        let e = Scenario::from_toml_str(&text).expect_err(field).to_string();
        assert!(e.contains(field), "{field}: {e}");
    }
    let sc = scenario("t0s_min_c = 80.0\nt0s_max_c = 70.0", 4, 0);
    let e = HeatingCurve::from_scenario(&sc).expect_err("limits").to_string();
    assert!(e.contains("heating_curve.t0s_min_c"), "{e}");
    let none = Scenario::from_toml_str(&short_day(4, 0)).expect("scenario");
    let e = HeatingCurve::from_scenario(&none).expect_err("no table").to_string();
    assert!(e.contains("[heating_curve]"), "{e}");
}

/// Commissioning on the tiny network over a cold day: the shift found holds the loads' bound
/// (65 °C at night, 70 °C by day), a shift one resolution lower does not, and the day run
/// with the found shift through `run_day` gives the trial's numbers.
#[test]
fn tuning_finds_the_lowest_shift_that_holds_the_bound() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    // 8-15 °C: the curve asks 68-73.6 °C, below the day bound once the pipes lose heat.
    let profile = day_with_t_out(|h| 8.0 + 7.0 * ((h as f64) / 23.0));
    let sc = scenario("", 288, 288);
    let target = TuningTarget { max_violation_kh: 0.0, range_k: [-10.0, 15.0], resolution_k: 0.1 };
    let t = tune_shift(&net, &sc, &profile, target).expect("tuning");
    let at = |shift: f64| {
        let mut s = sc.clone();
        s.heating_curve.as_mut().expect("curve").shift_k = shift;
        run_day(&net, &s, &profile, Policy::HeatingCurve, &mut |_, _| {}).expect("day")
    };
    let found = at(t.shift_k);
    assert_eq!(found.metrics.violation_ts_low_kh, 0.0, "shift {}", t.shift_k);
    let lower = at(t.shift_k - 2.0 * target.resolution_k);
    assert!(lower.metrics.violation_ts_low_kh > 0.0, "shift {} is not the lowest", t.shift_k);
    assert!(t.shift_k > -10.0 && t.shift_k < 15.0, "{}", t.shift_k);
    let trial = t.trials.iter().find(|x| x.shift_k == t.shift_k).expect("trial of the shift");
    assert_eq!(trial.cost_corrected_eur, found.metrics.cost_corrected_eur);
    // The bisection's trials: both ends, then about log2(25 / 0.1) ≈ 8 halvings.
    assert!(t.trials.len() <= 12, "{} trials", t.trials.len());
    // A curve that cannot reach the bound: capped at 66 °C.
    let capped = scenario("t0s_max_c = 66.0", 288, 288);
    let e = tune_shift(&net, &capped, &profile, target).expect_err("capped").to_string();
    assert!(e.contains("misses the bound"), "{e}");
}

/// A run of two days on a two-day profile is one loop: the plant, the curve's filter and rate
/// limit carry across midnight, so day 0 of the two-day run is the one-day run to the bit,
/// and the days' costs, heat, stored heat and violations add up to the run's. The profile's
/// ground temperature reaches the plant (a colder ground, a larger loss).
#[test]
fn a_run_of_two_days_is_one_chained_loop() {
    let net = Network::from_toml_str(TINY).expect("tiny network");
    let text = |ground: bool| {
        let head = if ground { ",T_ground" } else { "" };
        format!("hour,price_eur_mwh,demand_frac_1,demand_frac_2,T_out{head}\n")
            + &(0..48)
                .map(|h| {
                    let g =
                        if ground { format!(",{}", 8.0 - h as f64 / 12.0) } else { String::new() };
                    format!(
                        "{h},{},0.6,0.7,{}{g}\n",
                        50 + 5 * (h % 24),
                        10.0 - (h % 24) as f64 / 3.0
                    )
                })
                .collect::<String>()
    };
    let profile = |ground: bool| {
        DayProfile::from_csv_str(&text(ground), &[1, 2], &[100.0, 150.0], 12).expect("profile")
    };
    let two = scenario("t_out_filter_h = 3.0", 576, 288);
    let run = run_day(&net, &two, &profile(true), Policy::HeatingCurve, &mut |_, _| {})
        .expect("two days");
    assert_eq!(run.days.len(), 2);
    let sum = |f: fn(&DayMetrics) -> f64| run.days.iter().map(f).sum::<f64>();
    let m = &run.metrics;
    for (what, total, parts) in [
        ("cost", m.cost_eur, sum(|d| d.cost_eur)),
        ("heat", m.heat_mwh, sum(|d| d.heat_mwh)),
        ("stored", m.stored_heat_change_mwh, sum(|d| d.stored_heat_change_mwh)),
        ("violation", m.violation_kh, sum(|d| d.violation_kh)),
        ("ground loss", m.ground_loss_mwh, sum(|d| d.ground_loss_mwh)),
    ] {
        assert!(
            (total - parts).abs() <= 1e-9 * total.abs().max(1e-9),
            "{what}: {total} vs {parts}"
        );
    }
    for d in &run.days {
        assert!(d.energy_residual_mwh.abs() <= 1e-9 * d.heat_mwh, "{d:?}");
    }
    let one = run_day(
        &net,
        &scenario("t_out_filter_h = 3.0", 288, 288),
        &profile(true),
        Policy::HeatingCurve,
        &mut |_, _| {},
    )
    .expect("one day");
    assert_eq!(one.days.len(), 0);
    assert_eq!(one.metrics.cost_eur.to_bits(), run.days[0].cost_eur.to_bits());
    assert_eq!(one.metrics.heat_mwh.to_bits(), run.days[0].heat_mwh.to_bits());
    for (a, b) in one.records.iter().zip(&run.records) {
        assert_eq!(a.t0s_c.to_bits(), b.t0s_c.to_bits());
    }
    // The summary's rows and days.csv.
    let s = DaySummary::new(&run, &two, Policy::HeatingCurve, "h");
    assert_eq!(s.days.len(), 2);
    assert_eq!((s.days[1].day, s.days[1].steps), (1, 288));
    assert_eq!(s.days[1].cost_eur, run.days[1].cost_eur);
    let csv = DayRow::csv(&s.days);
    assert_eq!(csv.lines().count(), 3);
    assert!(csv.starts_with("day,steps,cost_eur,"));
    let one_summary = DaySummary::new(&one, &two, Policy::HeatingCurve, "h");
    assert!(!serde_json::to_string(&one_summary).expect("json").contains("\"days\""));
    // Without the ground column the plant keeps the network's 10 °C ground: less loss than
    // on the ground of the profile, which falls from 8 °C to 4 °C.
    let warm = run_day(&net, &two, &profile(false), Policy::HeatingCurve, &mut |_, _| {})
        .expect("constant ground");
    assert!(warm.metrics.ground_loss_mwh < run.metrics.ground_loss_mwh);
}
