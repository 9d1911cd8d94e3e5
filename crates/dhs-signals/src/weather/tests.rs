//! Unit tests of the weather CSV: times, offsets and the calendar; every error names its row
//! and column.

use super::*;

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
