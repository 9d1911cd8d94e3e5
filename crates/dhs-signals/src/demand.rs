//! Building heat demand from the outdoor temperature by the BDEW standard load profile method
//! for gas and heat (the sigmoid of SigLinDe, as `demandlib`'s `bdew.HeatBuilding` implements
//! it), scaled to a design power, and a seeded per-building variation.
//!
//! For day D with daily mean outdoor temperatures T_D, T_{D−1}, …:
//!
//! ```text
//! T_geo(D) = (T_D + 0.5 T_{D−1} + 0.25 T_{D−2} + 0.125 T_{D−3}) / 1.875
//! h(T)     = A / (1 + (B / (T − 40))^C) + D
//! P(hour)  = P_design · 24 · h(T_geo(D)) · F(weekday) · SF(hour, interval(T_geo(D))) / h(T_design)
//! ```
//!
//! A, B, C, D per profile type, age class and wind class (`shlp_sigmoid_factors.csv`); F the
//! weekday factor per profile type (`shlp_weekday_factors.csv`, 1 for the residential
//! types); SF the share of the day's heat in each hour (`shlp_hour_factors.csv`, per hour of
//! the day and temperature interval of 5 K: interval 1 for ⌈T_geo⌉ ≤ −15 °C, … 10 for
//! ⌈T_geo⌉ ≥ 26 °C; per weekday too for the non-residential types). The three tables are
//! `demandlib`'s data files, shipped in this crate (`data/bdew/`, MIT licence).
//!
//! The temperature-independent term D of h is the domestic hot water (demandlib's `ww_incl`):
//! with it the profile is space heating plus hot water. The scaling makes `P_design` the day's
//! mean heat demand (space heating and hot water) at the design outdoor temperature: a day
//! whose T_geo is T_design with weekday factor 1 has the energy 24 · P_design · Σ SF
//! (Σ SF = 1 to the tables' four decimals). demandlib scales by an annual demand instead,
//! `annual · h F SF / Σ_days h F`; the two differ by one factor, so the hourly shapes are the
//! same.
//!
//! Days before the series' first day (T_{D−1} … T_{D−3} of its first three days) are taken
//! from its end, as demandlib does (`np.roll` over the series it is given): right for a
//! typical year, which is cyclic.
//!
//! The per-building variation multiplies each load's hourly demand by `max(0, 1 + e_k)`, with
//! e an AR(1) series of stationary standard deviation σ and lag-one correlation ρ per hour,
//! drawn from a ChaCha8 stream per load (seed, stream = load id): occupants and controls that
//! differ from building to building around the standard profile.

use std::sync::OnceLock;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::weather::{Weather, weekday};

/// The BDEW profile types of the tables: residential `EFH` (single-family house), `MFH`
/// (multi-family house), and the commercial types (`GHD` the commercial mean, `GMF`
/// mixed, `GKO` local authorities and banks, `GBD` other services, `GHA` retail, `GBH`
/// accommodation, `GGA` restaurants, `GBA` bakeries, `GWA` laundries, `GGB` horticulture,
/// `GMK` metal and automotive, `GPD` paper and printing).
pub const BDEW_PROFILES: [&str; 14] = [
    "EFH", "MFH", "GHD", "GMF", "GKO", "GBD", "GHA", "GBH", "GGA", "GBA", "GWA", "GGB", "GMK",
    "GPD",
];

/// The age class of a residential profile when none is given: class 11, whose sigmoid
/// A, B, C are those of the mixed profile `GMF` (a mean of the building stock).
pub const DEFAULT_AGE_CLASS: u8 = 11;

/// An invalid building class, table, weather period or parameter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DemandError {
    /// A profile type not in [`BDEW_PROFILES`].
    #[error("building class {name:?}: not a BDEW profile type (one of {})", BDEW_PROFILES.join(", "))]
    UnknownProfile {
        /// The name given.
        name: String,
    },
    /// An age class out of 1–11 for a residential type, or given for a commercial one.
    #[error("building class {profile}: age class {age_class}: {reason}")]
    AgeClass {
        /// The profile type.
        profile: &'static str,
        /// The age class given.
        age_class: u8,
        /// What is wrong.
        reason: &'static str,
    },
    /// A table does not parse or lacks an entry.
    #[error("BDEW table {table}, row {row}: {reason}")]
    Table {
        /// The table's file name.
        table: &'static str,
        /// The 1-based data row (0: the table as a whole).
        row: usize,
        /// What is wrong.
        reason: String,
    },
    /// The weather does not start at a local midnight or has a partial last day.
    #[error("weather: {reason}")]
    Weather {
        /// What is wrong.
        reason: String,
    },
    /// A parameter out of range.
    #[error("{name} = {value}: {reason}")]
    Parameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
}

/// A BDEW building class: a profile type and, for the residential types, an age class 1–11.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BuildingClass {
    profile: usize,
    age_class: u8,
}

impl BuildingClass {
    /// The class of profile type `name` ([`BDEW_PROFILES`]) and age class (residential
    /// only; `None` gives [`DEFAULT_AGE_CLASS`]).
    pub fn new(name: &str, age_class: Option<u8>) -> Result<BuildingClass, DemandError> {
        let profile = BDEW_PROFILES
            .iter()
            .position(|p| *p == name)
            .ok_or_else(|| DemandError::UnknownProfile { name: name.to_string() })?;
        let residential = profile < 2;
        let age_class = match (residential, age_class) {
            (true, None) => DEFAULT_AGE_CLASS,
            (true, Some(a)) if (1..=11).contains(&a) => a,
            (true, Some(a)) => {
                return Err(DemandError::AgeClass {
                    profile: BDEW_PROFILES[profile],
                    age_class: a,
                    reason: "must be in 1..=11",
                });
            }
            (false, None) => 0,
            (false, Some(a)) => {
                return Err(DemandError::AgeClass {
                    profile: BDEW_PROFILES[profile],
                    age_class: a,
                    reason: "only the residential types EFH and MFH have age classes",
                });
            }
        };
        Ok(BuildingClass { profile, age_class })
    }

    /// The profile type, e.g. `"MFH"`.
    pub fn profile(&self) -> &'static str {
        BDEW_PROFILES[self.profile]
    }

    /// The age class (1–11 for EFH and MFH, 0 for the commercial types).
    pub fn age_class(&self) -> u8 {
        self.age_class
    }

    /// EFH or MFH: hour factors independent of the weekday, weekday factors 1.
    pub fn is_residential(&self) -> bool {
        self.profile < 2
    }
}

/// The sigmoid coefficients A, B, C, D of h(T).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sigmoid {
    /// A.
    pub a: f64,
    /// B (negative).
    pub b: f64,
    /// C.
    pub c: f64,
    /// D: the temperature-independent (hot water) term.
    pub d: f64,
}

impl Sigmoid {
    /// h(T) = A / (1 + (B / (T − 40))^C) + D; T above 39 °C is taken as 39 °C (the sigmoid is
    /// defined below 40 °C).
    pub fn h(&self, t_c: f64) -> f64 {
        let t = t_c.min(39.0);
        self.a / (1.0 + (self.b / (t - 40.0)).powf(self.c)) + self.d
    }
}

/// (profile, age class, weekday 0 for residential or 1–7): a key of the hour factors.
type HourKey = (usize, u8, u32);
/// The hour factors of one key: 24 hours × 10 temperature intervals.
type HourGrid = [[f64; 10]; 24];

/// The BDEW tables: sigmoid, weekday and hour factors.
#[derive(Debug, Clone, PartialEq)]
pub struct BdewTables {
    /// (profile, age class, windy) -> coefficients.
    sigmoid: Vec<((usize, u8, bool), Sigmoid)>,
    /// Weekday factor per profile, Monday … Sunday.
    weekday: Vec<[f64; 7]>,
    /// (profile, age class, weekday 0 for residential or 1–7) -> 24 hours × 10 intervals.
    hour: Vec<(HourKey, HourGrid)>,
}

const SIGMOID_CSV: &str = include_str!("../data/bdew/shlp_sigmoid_factors.csv");
const WEEKDAY_CSV: &str = include_str!("../data/bdew/shlp_weekday_factors.csv");
const HOUR_CSV: &str = include_str!("../data/bdew/shlp_hour_factors.csv");

fn table_err(table: &'static str, row: usize, reason: impl Into<String>) -> DemandError {
    DemandError::Table { table, row, reason: reason.into() }
}

/// Data rows of a table with a header, as (1-based row, named fields).
fn rows<'a>(
    table: &'static str,
    text: &'a str,
    names: &[&str],
) -> Result<Vec<(usize, Vec<&'a str>)>, DemandError> {
    let mut lines = text.lines().filter(|l| !l.trim().is_empty());
    let header: Vec<&str> =
        lines.next().ok_or_else(|| table_err(table, 0, "empty"))?.split(',').collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h.trim() == *n)
                .ok_or_else(|| table_err(table, 0, format!("missing column `{n}`")))
        })
        .collect::<Result<_, _>>()?;
    lines
        .enumerate()
        .map(|(r, l)| {
            let f: Vec<&str> = l.split(',').map(str::trim).collect();
            if f.len() != header.len() {
                return Err(table_err(table, r + 1, "field count differs from the header"));
            }
            Ok((r + 1, idx.iter().map(|&i| f[i]).collect()))
        })
        .collect()
}

fn num<T: std::str::FromStr>(table: &'static str, row: usize, s: &str) -> Result<T, DemandError> {
    s.parse().map_err(|_| table_err(table, row, format!("{s:?} is not a number")))
}

fn profile_index(table: &'static str, row: usize, s: &str) -> Result<usize, DemandError> {
    BDEW_PROFILES
        .iter()
        .position(|p| *p == s)
        .ok_or_else(|| table_err(table, row, format!("unknown profile type {s:?}")))
}

impl BdewTables {
    /// Parses the three tables in demandlib's CSV layout (`shlp_sigmoid_factors.csv`,
    /// `shlp_weekday_factors.csv`, `shlp_hour_factors.csv`) and checks that every profile
    /// type and age class has its sigmoid for both wind classes, seven weekday factors and its
    /// hour factors.
    pub fn from_csv_strs(
        sigmoid_csv: &str,
        weekday_csv: &str,
        hour_csv: &str,
    ) -> Result<BdewTables, DemandError> {
        const S: &str = "shlp_sigmoid_factors.csv";
        const W: &str = "shlp_weekday_factors.csv";
        const H: &str = "shlp_hour_factors.csv";
        let mut sigmoid = Vec::new();
        let cols = ["parameter_a", "parameter_b", "parameter_c", "parameter_d"];
        let names = [&cols[..], &["building_class", "shlp_type", "wind_impact"]].concat();
        for (r, f) in rows(S, sigmoid_csv, &names)? {
            let [a, b, c, d] = [0, 1, 2, 3].map(|i| num::<f64>(S, r, f[i]));
            let key =
                (profile_index(S, r, f[5])?, num::<u8>(S, r, f[4])?, num::<u8>(S, r, f[6])? == 1);
            sigmoid.push((key, Sigmoid { a: a?, b: b?, c: c?, d: d? }));
        }
        let mut weekday = vec![[f64::NAN; 7]; BDEW_PROFILES.len()];
        let mut count = vec![0usize; BDEW_PROFILES.len()];
        for (r, f) in rows(W, weekday_csv, &["shlp_type", "wochentagsfaktor"])? {
            let p = profile_index(W, r, f[0])?;
            if count[p] >= 7 {
                return Err(table_err(W, r, format!("more than seven rows of {}", f[0])));
            }
            weekday[p][count[p]] = num(W, r, f[1])?;
            count[p] += 1;
        }
        let mut hour: Vec<(HourKey, HourGrid)> = Vec::new();
        let mut names = vec!["hour_of_day", "weekday", "building_class", "shlp_type"];
        let ivals: Vec<String> = (1..=10).map(|i| format!("temp_intervall_{i:02}")).collect();
        names.extend(ivals.iter().map(String::as_str));
        for (r, f) in rows(H, hour_csv, &names)? {
            let h: usize = num(H, r, f[0])?;
            if !(1..=24).contains(&h) {
                return Err(table_err(H, r, format!("hour_of_day {h} out of 1..=24")));
            }
            let key = (profile_index(H, r, f[3])?, num::<u8>(H, r, f[2])?, num::<u32>(H, r, f[1])?);
            let pos = match hour.iter().position(|(k, _)| *k == key) {
                Some(p) => p,
                None => {
                    hour.push((key, [[f64::NAN; 10]; 24]));
                    hour.len() - 1
                }
            };
            for i in 0..10 {
                hour[pos].1[h - 1][i] = num(H, r, f[4 + i])?;
            }
        }
        let tables = BdewTables { sigmoid, weekday, hour };
        for (p, name) in BDEW_PROFILES.iter().enumerate() {
            let ages: Vec<u8> = if p < 2 { (1..=11).collect() } else { vec![0] };
            for a in ages {
                let class = BuildingClass { profile: p, age_class: a };
                for windy in [false, true] {
                    tables.sigmoid_of(class, windy).map_err(|_| {
                        table_err(S, 0, format!("no row for {} class {a} wind {windy}", name))
                    })?;
                }
                let days: Vec<u32> = if p < 2 { vec![0] } else { (1..=7).collect() };
                for wd in days {
                    let grid = tables.hour_grid(class, wd.max(1)).ok_or_else(|| {
                        table_err(H, 0, format!("no rows for {} class {a} weekday {wd}", name))
                    })?;
                    if grid.iter().flatten().any(|v| !v.is_finite() || *v < 0.0) {
                        return Err(table_err(
                            H,
                            0,
                            format!("{} class {a} weekday {wd}: missing or negative factors", name),
                        ));
                    }
                }
            }
            if tables.weekday[p].iter().any(|v| !v.is_finite() || *v <= 0.0) {
                return Err(table_err(W, 0, format!("{}: seven positive factors needed", name)));
            }
        }
        Ok(tables)
    }

    /// demandlib's tables as shipped in this crate (parsed once).
    pub fn builtin() -> &'static BdewTables {
        static TABLES: OnceLock<BdewTables> = OnceLock::new();
        TABLES.get_or_init(|| {
            BdewTables::from_csv_strs(SIGMOID_CSV, WEEKDAY_CSV, HOUR_CSV)
                .expect("the shipped BDEW tables parse (checked by a unit test)")
        })
    }

    /// The sigmoid of a class at a wind class (`windy`: BDEW's windy location).
    pub fn sigmoid_of(&self, class: BuildingClass, windy: bool) -> Result<Sigmoid, DemandError> {
        self.sigmoid
            .iter()
            .find(|(k, _)| *k == (class.profile, class.age_class, windy))
            .map(|(_, s)| *s)
            .ok_or_else(|| {
                table_err("shlp_sigmoid_factors.csv", 0, format!("no row for {}", class.profile()))
            })
    }

    /// The weekday factor F of a class on ISO weekday `weekday` (1 Monday … 7 Sunday).
    pub fn weekday_factor(&self, class: BuildingClass, weekday: u32) -> f64 {
        self.weekday[class.profile][(weekday.clamp(1, 7) - 1) as usize]
    }

    fn hour_grid(&self, class: BuildingClass, weekday: u32) -> Option<&[[f64; 10]; 24]> {
        let wd = if class.is_residential() { 0 } else { weekday };
        self.hour.iter().find(|(k, _)| *k == (class.profile, class.age_class, wd)).map(|(_, g)| g)
    }

    /// The hour factor SF of a class on ISO weekday `weekday`, hour of the day `hour` (0–23,
    /// the hour starting then) and temperature interval `interval` (1–10).
    pub fn hour_factor(
        &self,
        class: BuildingClass,
        weekday: u32,
        hour: u32,
        interval: usize,
    ) -> f64 {
        match self.hour_grid(class, weekday.clamp(1, 7)) {
            Some(g) => g[hour.min(23) as usize][interval.clamp(1, 10) - 1],
            None => f64::NAN,
        }
    }
}

/// The temperature interval (1–10) of a weighted temperature: ⌈T⌉ ≤ −15 → 1, −14…−10 → 2, …,
/// 21…25 → 9, ≥ 26 → 10 (demandlib's table, extended beyond its −20 … 40 °C).
pub fn temperature_interval(t_geo_c: f64) -> usize {
    let c = t_geo_c.ceil();
    (((c + 20.0) / 5.0).ceil()).clamp(1.0, 10.0) as usize
}

/// Daily mean temperatures of a weather series that starts at a local midnight and holds
/// whole days.
pub fn daily_means(weather: &Weather) -> Result<Vec<f64>, DemandError> {
    let first = weather.local_hour(0);
    if first.hour != 0 {
        return Err(DemandError::Weather {
            reason: format!("starts at {first}, not at a local midnight"),
        });
    }
    if !weather.len().is_multiple_of(24) {
        return Err(DemandError::Weather {
            reason: format!("{} hours: not whole days", weather.len()),
        });
    }
    Ok(weather.t_out_c().chunks(24).map(|d| d.iter().sum::<f64>() / 24.0).collect())
}

/// The 4-day geometric weighted temperature of every day, the days before the first taken
/// cyclically from the end.
pub fn weighted_temperature(daily_c: &[f64]) -> Vec<f64> {
    let n = daily_c.len();
    (0..n)
        .map(|d| {
            let back = |i: usize| daily_c[(d + n * 4 - i) % n];
            (back(0) + 0.5 * back(1) + 0.25 * back(2) + 0.125 * back(3)) / 1.875
        })
        .collect()
}

/// One load's demand model: class, location, design power and design temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildingDemand {
    /// The BDEW class.
    pub class: BuildingClass,
    /// BDEW's windy location (the sigmoid of wind class 1).
    pub windy: bool,
    /// Include the hot-water term D of h.
    pub include_dhw: bool,
    /// Design power, kW: the mean demand of a day at the design temperature.
    pub design_kw: f64,
    /// Design outdoor temperature (as a 4-day weighted temperature), °C.
    pub t_design_c: f64,
}

impl BuildingDemand {
    fn sigmoid(&self, tables: &BdewTables) -> Result<Sigmoid, DemandError> {
        let mut s = tables.sigmoid_of(self.class, self.windy)?;
        if !self.include_dhw {
            s.d = 0.0;
        }
        Ok(s)
    }

    /// Hourly demand, kW, of every hour of `weather` (whole days from a local midnight).
    pub fn hourly_kw(
        &self,
        tables: &BdewTables,
        weather: &Weather,
    ) -> Result<Vec<f64>, DemandError> {
        if !(self.design_kw.is_finite() && self.design_kw > 0.0) {
            return Err(DemandError::Parameter {
                name: "design_kw",
                value: self.design_kw,
                reason: "must be positive",
            });
        }
        if !(self.t_design_c.is_finite() && (-60.0..=30.0).contains(&self.t_design_c)) {
            return Err(DemandError::Parameter {
                name: "t_design_c",
                value: self.t_design_c,
                reason: "must be in [-60, 30] °C",
            });
        }
        let s = self.sigmoid(tables)?;
        let h_design = s.h(self.t_design_c);
        let daily = daily_means(weather)?;
        let t_geo = weighted_temperature(&daily);
        let mut out = Vec::with_capacity(weather.len());
        for (d, &tg) in t_geo.iter().enumerate() {
            let lh = weather.local_hour(d * 24);
            let wd = weekday(crate::weather::days_from_civil(lh.year, lh.month, lh.day));
            let f = tables.weekday_factor(self.class, wd);
            let h = s.h(tg);
            let iv = temperature_interval(tg);
            for hour in 0..24 {
                let sf = tables.hour_factor(self.class, wd, hour, iv);
                out.push(self.design_kw * 24.0 * h * f * sf / h_design);
            }
        }
        Ok(out)
    }
}

/// The lowest 4-day weighted temperature of a weather series (whole days from a local
/// midnight), °C: the default design temperature.
pub fn coldest_weighted_temperature(weather: &Weather) -> Result<f64, DemandError> {
    let t = weighted_temperature(&daily_means(weather)?);
    Ok(t.into_iter().fold(f64::INFINITY, f64::min))
}

/// The per-building variation: σ and ρ of the multiplicative AR(1) factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Variation {
    /// Stationary standard deviation σ of e (relative), in [0, 0.5].
    pub relative_std: f64,
    /// Lag-one correlation ρ of e per hour, in [0, 1).
    pub correlation: f64,
}

impl Variation {
    /// Checks the ranges.
    pub fn validate(&self) -> Result<(), DemandError> {
        if !(self.relative_std.is_finite() && (0.0..=0.5).contains(&self.relative_std)) {
            return Err(DemandError::Parameter {
                name: "relative_std",
                value: self.relative_std,
                reason: "must be in [0, 0.5]",
            });
        }
        if !(self.correlation.is_finite() && (0.0..1.0).contains(&self.correlation)) {
            return Err(DemandError::Parameter {
                name: "correlation",
                value: self.correlation,
                reason: "must be in [0, 1)",
            });
        }
        Ok(())
    }

    /// Multiplies `kw` (one load's consecutive hours) by max(0, 1 + e_k): e_0 ~ N(0, σ²),
    /// e_k = ρ e_{k−1} + σ √(1 − ρ²) ξ_k, from ChaCha8 seeded by `seed` on stream `stream`
    /// (the load id). σ = 0 leaves `kw` unchanged and draws nothing.
    pub fn apply(&self, kw: &mut [f64], seed: u64, stream: u64) -> Result<(), DemandError> {
        self.validate()?;
        if self.relative_std == 0.0 {
            return Ok(());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(stream);
        let (s, r) = (self.relative_std, self.correlation);
        let innov = s * (1.0 - r * r).sqrt();
        let mut e = 0.0;
        for (k, p) in kw.iter_mut().enumerate() {
            let xi: f64 = StandardNormal.sample(&mut rng);
            e = if k == 0 { s * xi } else { r * e + innov * xi };
            *p *= (1.0 + e).max(0.0);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
