//! Unit tests of the exogenous signals: the weather CSV (every error names its row and column),
//! Kusuda–Achenbach against its closed form, and the BDEW demand against values computed by
//! hand from the published coefficients.

use crate::demand::*;
use crate::ground::*;
use crate::weather::*;

fn close(what: &str, got: f64, want: f64, tol: f64) {
    assert!((got - want).abs() <= tol, "{what}: {got} vs {want} (tol {tol})");
}

fn hours(start: &str, temps: &[f64]) -> String {
    // start "2010-01-01": consecutive hours at +01:00
    let w = Weather::from_parts(
        LocalHour {
            year: start[0..4].parse().unwrap(),
            month: start[5..7].parse().unwrap(),
            day: start[8..10].parse().unwrap(),
            hour: 0,
        },
        Some(60),
        temps.to_vec(),
    );
    let mut s = String::from("time,T_out\n");
    for (k, t) in temps.iter().enumerate() {
        s.push_str(&format!("{},{t}\n", w.time_string(k)));
    }
    s
}

#[test]
fn weather_parses_times_offsets_and_the_calendar() {
    let text = "time , T_out\n2010-01-01T00:00+01:00,-4.3\n2010-01-01T01:00+01:00, -5.6\n\
                2010-01-01T02:00+01:00,0\n";
    let w = Weather::from_csv_str(text).expect("parses");
    assert_eq!(w.len(), 3);
    assert_eq!(w.t_out_c(), &[-4.3, -5.6, 0.0]);
    assert_eq!(w.offset_min(), Some(60));
    assert_eq!(w.time_string(1), "2010-01-01T01:00+01:00");
    let h = w.local_hour(23);
    assert_eq!((h.year, h.month, h.day, h.hour), (2010, 1, 1, 23));
    assert_eq!(w.local_hour(24).day, 2);
    assert_eq!(h.weekday(), 5, "1 January 2010 was a Friday");
    assert_eq!(w.local_hour(24 * 365).year, 2011);
    // columns in another order, Z and no offset, a space for the T, seconds
    let w = Weather::from_csv_str("T_out,time\n1.5,2024-02-28T23:00Z\n2,2024-02-29 00:00:00Z\n")
        .expect("parses");
    assert_eq!(w.local_hour(1).day, 29, "leap day");
    assert_eq!(w.local_hour(1).day_of_year(), 59);
    let w =
        Weather::from_csv_str("time,T_out\n2021-12-31T23:00,1\n2022-01-01T00:00,2\n").expect("");
    assert_eq!(w.offset_min(), None);
    assert_eq!(w.time_string(1), "2022-01-01T00:00");
    for (y, m, d) in [(1970, 1, 1), (2000, 2, 29), (2010, 12, 31), (1900, 3, 1), (2400, 2, 29)] {
        assert_eq!(civil_from_days(days_from_civil(y, m, d)), (y, m, d));
    }
    assert_eq!(days_from_civil(1970, 1, 1), 0);
    assert_eq!(weekday(days_from_civil(2026, 12, 22)), 2, "a Tuesday");
}

#[test]
fn weather_errors_name_row_and_column() {
    let err = |text: &str| Weather::from_csv_str(text).expect_err("must fail");
    let ok = "time,T_out\n2010-01-01T00:00+01:00,1\n";
    assert!(Weather::from_csv_str(ok).is_ok());
    // a gap: hour 02:00 missing after 01:00
    let gap = "time,T_out\n2010-01-01T00:00+01:00,1\n2010-01-01T01:00+01:00,1\n\
               2010-01-01T03:00+01:00,1\n";
    let e = err(gap);
    assert!(matches!(e, WeatherError::Gap { row: 3, missing: 1, .. }), "{e:?}");
    assert!(e.to_string().contains("row 3, column `time`"), "{e}");
    let back = "time,T_out\n2010-01-01T00:00+01:00,1\n2010-01-01T01:00+01:00,1\n\
                2010-01-01T01:00+01:00,1\n";
    let e = err(back);
    assert!(matches!(e, WeatherError::NonMonotone { row: 3, .. }), "{e:?}");
    assert!(e.to_string().contains("row 3, column `time`"), "{e}");
    let e = err("time,T_out,wind\n2010-01-01T00:00+01:00,1,3\n");
    assert_eq!(e, WeatherError::UnknownColumn { column: "wind".into() });
    assert!(e.to_string().contains("`wind`"));
    let e = err("time,T_out\n2010-01-01T00:00+01:00,1\n2010-01-01T01:00+01:00,NaN\n");
    assert!(matches!(e, WeatherError::NotFinite { row: 2, .. }), "{e:?}");
    assert!(e.to_string().contains("row 2, column `T_out`"), "{e}");
    let e = err("time,T_out\n2010-01-01T00:00+01:00,x\n");
    assert!(e.to_string().contains("row 1, column `T_out`"), "{e}");
    let e = err("time,T_out\n2010-01-01T00:00+01:00,61\n");
    assert!(matches!(e, WeatherError::OutOfRange { row: 1, .. }), "{e:?}");
    assert!(e.to_string().contains("row 1, column `T_out`"), "{e}");
    let e = err("time,T_out\n2010-01-01T00:00+01:00,1\n2010-01-01T01:00+02:00,1\n");
    assert!(e.to_string().contains("row 2, column `time`") && e.to_string().contains("offset"));
    for bad in [
        "2010-13-01T00:00",
        "2010-02-29T00:00",
        "2010-01-01T24:00",
        "2010-01-01T00:30",
        "1/1/2010 0:00",
        "2010-01-01T00:00+1",
    ] {
        let e = err(&format!("time,T_out\n{bad},1\n"));
        assert!(matches!(e, WeatherError::Time { row: 1, .. }), "{bad}: {e:?}");
    }
    let e = err("time,T_out\n2010-01-01T00:00+01:00,1,2\n");
    assert!(matches!(e, WeatherError::FieldCount { row: 1, .. }), "{e:?}");
    assert!(matches!(err("time\n2010-01-01T00:00,1\n"), WeatherError::Header { .. }));
    assert!(matches!(err("time,T_out,time\n"), WeatherError::Header { .. }));
    assert_eq!(err("time,T_out\n"), WeatherError::Empty);
    assert_eq!(err(""), WeatherError::Empty);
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

/// The shipped tables parse, and the model reads the right entries: h(T) from the published
/// coefficients of MFH age class 11 without wind (A 2.3877618, B −34.7213605, C 5.8164304,
/// D 0.1460936): by hand h(0) = A / (1 + 0.86803^5.81643) + D = 1.80537; GHD without wind
/// (3.0084346, −36.6078453, 7.3211870, 0.1549660): h(0) = 2.13071.
#[test]
fn bdew_coefficients_factors_and_intervals_are_the_published_ones() {
    let t = BdewTables::builtin();
    let mfh = BuildingClass::new("MFH", None).expect("MFH");
    assert_eq!(mfh.age_class(), 11);
    let s = t.sigmoid_of(mfh, false).expect("sigmoid");
    assert_eq!((s.a, s.b, s.c, s.d), (2.3877618, -34.7213605, 5.8164304, 0.1460936));
    close("h_MFH(0)", s.h(0.0), 1.805369, 1e-5);
    close("h_MFH(-12)", s.h(-12.0), 2.325809, 1e-5);
    close("h_MFH(15)", s.h(15.0), 0.453914, 1e-5);
    let by_hand = |a: f64, b: f64, c: f64, d: f64, t: f64| a / (1.0 + (b / (t - 40.0)).powf(c)) + d;
    close(
        "h_MFH(-7.3)",
        s.h(-7.3),
        by_hand(2.3877618, -34.7213605, 5.8164304, 0.1460936, -7.3),
        1e-12,
    );
    let ghd = BuildingClass::new("GHD", None).expect("GHD");
    let g = t.sigmoid_of(ghd, false).expect("sigmoid");
    close("h_GHD(0)", g.h(0.0), 2.130712, 1e-5);
    let efh1w = t.sigmoid_of(BuildingClass::new("EFH", Some(1)).expect(""), true).expect("");
    assert_eq!((efh1w.a, efh1w.d), (3.2279446, 0.0828441));
    // weekday factors: GHD Monday 1.03, Saturday 0.93, Sunday 0.94; residential 1
    assert_eq!(t.weekday_factor(ghd, 1), 1.03);
    assert_eq!(t.weekday_factor(ghd, 6), 0.93);
    assert_eq!(t.weekday_factor(ghd, 7), 0.94);
    assert_eq!(t.weekday_factor(BuildingClass::new("GBA", None).expect(""), 6), 0.485);
    assert_eq!(t.weekday_factor(mfh, 6), 1.0);
    // hour factors: EFH class 1, 00-01 h: 0.0292 in interval 1, 0.0257 in interval 4;
    // GHD Sunday 23-24 h interval 1: 0.0360; residential ones ignore the weekday
    let efh1 = BuildingClass::new("EFH", Some(1)).expect("");
    assert_eq!(t.hour_factor(efh1, 3, 0, 1), 0.0292);
    assert_eq!(t.hour_factor(efh1, 7, 0, 4), 0.0257);
    assert_eq!(t.hour_factor(efh1, 1, 3, 10), 0.0076);
    assert_eq!(t.hour_factor(ghd, 7, 23, 1), 0.0360);
    // every class's hour factors share the day out: sum 1 to the tables' rounding
    for p in BDEW_PROFILES {
        let class = BuildingClass::new(p, None).expect("class");
        for wd in 1..=7 {
            for iv in 1..=10 {
                let sum: f64 = (0..24).map(|h| t.hour_factor(class, wd, h, iv)).sum();
                close(&format!("{p} weekday {wd} interval {iv}"), sum, 1.0, 2e-3);
            }
        }
    }
    // intervals of 5 K on ⌈T_geo⌉
    for (tg, iv) in [
        (-30.0, 1),
        (-15.0, 1),
        (-14.5, 2),
        (-10.0, 2),
        (0.0, 4),
        (0.1, 5),
        (5.0, 5),
        (25.0, 9),
        (25.5, 10),
        (45.0, 10),
    ] {
        assert_eq!(temperature_interval(tg), iv, "T_geo {tg}");
    }
    assert!(matches!(BuildingClass::new("XYZ", None), Err(DemandError::UnknownProfile { .. })));
    assert!(matches!(BuildingClass::new("MFH", Some(12)), Err(DemandError::AgeClass { .. })));
    assert!(matches!(BuildingClass::new("GHD", Some(1)), Err(DemandError::AgeClass { .. })));
    assert!(BdewTables::from_csv_strs("a\n", "b\n", "c\n").is_err());
}

#[test]
fn weighted_temperature_is_the_geometric_series() {
    let mut daily = vec![0.0; 10];
    daily[4] = 15.0;
    let w = weighted_temperature(&daily);
    close("day 4", w[4], 15.0 / 1.875, 1e-12);
    close("day 5", w[5], 7.5 / 1.875, 1e-12);
    close("day 7", w[7], 1.875 / 1.875, 1e-12);
    assert_eq!(w[8], 0.0);
    // the first days look back to the end of the series
    daily[9] = 15.0;
    close("day 0", weighted_temperature(&daily)[0], 7.5 / 1.875, 1e-12);
}

/// A week at a constant outdoor temperature: every day's T_geo is that temperature, so at the
/// design temperature an MFH day's mean is the design power (Σ SF = 1 to 1e-3) and each hour
/// is 24 · P · SF; at a warmer temperature the ratio is h(T) / h(T_design); a GHD Sunday is
/// its weekday factor 0.94 times the mean day.
#[test]
fn demand_scales_to_the_design_power() {
    let t = BdewTables::builtin();
    let t_design = -12.0;
    let week = |temp: f64| {
        Weather::from_csv_str(&hours("2010-01-04", &vec![temp; 24 * 7])).expect("weather")
    };
    let mfh = BuildingClass::new("MFH", None).expect("");
    let model = BuildingDemand {
        class: mfh,
        windy: false,
        include_dhw: true,
        design_kw: 200.0,
        t_design_c: t_design,
    };
    let kw = model.hourly_kw(t, &week(t_design)).expect("demand");
    assert_eq!(kw.len(), 168);
    let day_mean = kw[..24].iter().sum::<f64>() / 24.0;
    close("day mean at design", day_mean, 200.0, 0.2);
    let iv = temperature_interval(t_design);
    for h in [0, 7, 18] {
        close("hour", kw[h as usize], 200.0 * 24.0 * t.hour_factor(mfh, 1, h, iv), 1e-9);
    }
    let warm = model.hourly_kw(t, &week(5.0)).expect("demand");
    let s = t.sigmoid_of(mfh, false).expect("");
    let sum_warm: f64 = warm[..24].iter().sum();
    let sum_sf: f64 = (0..24).map(|h| t.hour_factor(mfh, 1, h, temperature_interval(5.0))).sum();
    close("warm day", sum_warm / 24.0, 200.0 * s.h(5.0) / s.h(t_design) * sum_sf, 1e-9);
    // without hot water a warm day needs less
    let no_dhw =
        BuildingDemand { include_dhw: false, ..model }.hourly_kw(t, &week(18.0)).expect("");
    let with = model.hourly_kw(t, &week(18.0)).expect("");
    assert!(no_dhw[..24].iter().sum::<f64>() < 0.6 * with[..24].iter().sum::<f64>());
    // commercial: 2010-01-04 is a Monday, day 6 a Sunday
    let ghd = BuildingDemand { class: BuildingClass::new("GHD", None).expect(""), ..model };
    let g = ghd.hourly_kw(t, &week(0.0)).expect("");
    let day = |d: usize| g[d * 24..(d + 1) * 24].iter().sum::<f64>();
    let sf = |wd: u32| (0..24).map(|h| t.hour_factor(ghd.class, wd, h, 4)).sum::<f64>();
    close("Sunday / Monday", day(6) / day(0), 0.94 * sf(7) / (1.03 * sf(1)), 1e-9);
    // errors
    let bad = BuildingDemand { design_kw: 0.0, ..model };
    assert!(matches!(bad.hourly_kw(t, &week(0.0)), Err(DemandError::Parameter { .. })));
    let partial = Weather::from_csv_str(&hours("2010-01-04", &[1.0; 30])).expect("");
    assert!(matches!(model.hourly_kw(t, &partial), Err(DemandError::Weather { .. })));
    let noon = Weather::from_csv_str("time,T_out\n2010-01-01T12:00,1\n").expect("");
    assert!(matches!(daily_means(&noon), Err(DemandError::Weather { .. })));
    let cold = coldest_weighted_temperature(&week(-3.0)).expect("");
    close("coldest", cold, -3.0, 1e-12);
}

#[test]
fn variation_is_seeded_with_its_std_and_correlation() {
    let base = vec![100.0; 40_000];
    let v = Variation { relative_std: 0.05, correlation: 0.8 };
    let mut a = base.clone();
    v.apply(&mut a, 7, 3).expect("valid");
    let mut b = base.clone();
    v.apply(&mut b, 7, 3).expect("valid");
    assert_eq!(a, b, "same seed and stream, same series");
    let mut c = base.clone();
    v.apply(&mut c, 7, 4).expect("valid");
    assert_ne!(a, c, "another load, another series");
    let e: Vec<f64> = a.iter().map(|p| p / 100.0 - 1.0).collect();
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    let var = e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    let lag1 = e.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / (n - 1.0) / var;
    assert!(mean.abs() < 0.003, "mean {mean}");
    close("std", var.sqrt(), 0.05, 0.004);
    close("lag-one correlation", lag1, 0.8, 0.02);
    let mut z = base.clone();
    Variation { relative_std: 0.0, correlation: 0.5 }.apply(&mut z, 1, 1).expect("valid");
    assert_eq!(z, base);
    assert!(Variation { relative_std: 0.6, correlation: 0.5 }.validate().is_err());
    assert!(Variation { relative_std: 0.1, correlation: 1.0 }.validate().is_err());
}
