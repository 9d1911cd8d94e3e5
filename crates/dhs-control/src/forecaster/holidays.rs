//! German public holidays (the nine that are holidays in every state) from the date of Easter
//! Sunday, computed by the anonymous Gregorian algorithm (Meeus, *Astronomical Algorithms*,
//! ch. 8, after the 1876 *Nature* letter; valid for every Gregorian year).
//!
//! | holiday | date |
//! |---|---|
//! | Neujahr | 1 January |
//! | Karfreitag (Good Friday) | Easter − 2 days |
//! | Ostermontag (Easter Monday) | Easter + 1 |
//! | Tag der Arbeit | 1 May |
//! | Christi Himmelfahrt (Ascension) | Easter + 39 |
//! | Pfingstmontag (Whit Monday) | Easter + 50 |
//! | Tag der Deutschen Einheit | 3 October |
//! | 1. and 2. Weihnachtstag | 25 and 26 December |
//!
//! Holidays of single states (Epiphany, Corpus Christi, Reformation Day, All Saints' …) are
//! left out: the weather years carry no state.

use dhs_signals::weather::{civil_from_days, days_from_civil};

/// Easter Sunday of a Gregorian year as (month, day).
pub fn easter_sunday(year: i32) -> (u32, u32) {
    let y = year;
    let a = y.rem_euclid(19);
    let b = y.div_euclid(100);
    let c = y.rem_euclid(100);
    let d = b / 4;
    let e = b % 4;
    let f = (b + 8) / 25;
    let g = (b - f + 1) / 3;
    let h = (19 * a + b - d - g + 15).rem_euclid(30);
    let i = c / 4;
    let k = c % 4;
    let l = (32 + 2 * e + 2 * i - h - k).rem_euclid(7);
    let m = (a + 11 * h + 22 * l) / 451;
    let month = (h + l - 7 * m + 114) / 31;
    let day = (h + l - 7 * m + 114) % 31 + 1;
    (month as u32, day as u32)
}

/// The nine nationwide German public holidays of a year, as (month, day), in date order.
pub fn german_public_holidays(year: i32) -> [(u32, u32); 9] {
    let (em, ed) = easter_sunday(year);
    let easter = days_from_civil(year, em, ed);
    let md = |offset: i64| {
        let (_, m, d) = civil_from_days(easter + offset);
        (m, d)
    };
    [(1, 1), md(-2), md(1), (5, 1), md(39), md(50), (10, 3), (12, 25), (12, 26)]
}

/// Whether a date is a nationwide German public holiday.
pub fn is_german_public_holiday(year: i32, month: u32, day: u32) -> bool {
    german_public_holidays(year).contains(&(month, day))
}
