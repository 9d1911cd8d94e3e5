//! Unit tests of the BDEW demand against values computed by hand from the published
//! coefficients, of the design scaling and of the seeded variation.

use super::*;
use crate::weather::{LocalHour, Weather};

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
