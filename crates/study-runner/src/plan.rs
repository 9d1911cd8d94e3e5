//! The plan of a study: every unit of every stage, listed before any runs, and the shards of
//! it.
//!
//! Each unit has a [`Placement`]: units every shard needs (the cheap shared inputs) run in
//! every shard, the independent units are dealt out to the shards by their position among
//! the sharded units of the whole plan (position `p` goes to shard `p mod n`), and the units
//! that need results of several shards run only in the run after the merge. So the shards of
//! `--shard 0/n` ... `--shard n-1/n` cover every sharded unit exactly once, whatever the
//! stages, and no shard count is written by hand.

use anyhow::bail;

/// A deterministic share of the plan (`--shard index/count`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This share, `0 <= index < count`.
    pub index: usize,
    /// Number of shares.
    pub count: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Shard, String> {
        let (i, n) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected i/n, e.g. 0/4"))?;
        let index: usize = i.trim().parse().map_err(|_| format!("`{s}`: i is not a number"))?;
        let count: usize = n.trim().parse().map_err(|_| format!("`{s}`: n is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("`{s}`: need 0 <= i < n"));
        }
        Ok(Shard { index, count })
    }
}

/// Where a unit runs when the plan is sharded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// In every shard (an input the sharded units need).
    Every,
    /// In one shard, by position.
    Sharded,
    /// Only without `--shard` (it needs the units of several shards).
    Final,
}

/// One unit of the plan.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannedUnit {
    /// The stage it belongs to.
    pub stage: String,
    /// Its name (the directory name without the key).
    pub name: String,
    /// Its key.
    pub key: u64,
    /// Where it runs in a sharded plan.
    pub placement: Placement,
}

impl PlannedUnit {
    /// The directory name, `<name>-<key>`.
    pub fn dir_name(&self) -> String {
        format!("{}-{:016x}", self.name, self.key)
    }
}

/// Every unit of a study, in stage order.
#[derive(Clone, Debug, Default)]
pub struct Plan {
    units: Vec<PlannedUnit>,
}

impl Plan {
    /// An empty plan.
    pub fn new() -> Plan {
        Plan::default()
    }

    /// Adds a unit. A unit already planned (the same name and key, e.g. one two stages share)
    /// is listed once; another unit of the same name with another key is an error.
    pub fn add(
        &mut self,
        stage: &str,
        name: String,
        key: u64,
        placement: Placement,
    ) -> anyhow::Result<()> {
        if let Some(u) = self.units.iter().find(|u| u.name == name) {
            if u.key == key {
                return Ok(());
            }
            bail!("plan: two units named `{name}` ({:016x} and {key:016x})", u.key);
        }
        self.units.push(PlannedUnit { stage: stage.to_string(), name, key, placement });
        Ok(())
    }

    /// The units, in plan order.
    pub fn units(&self) -> &[PlannedUnit] {
        &self.units
    }

    /// Whether a run with `shard` runs unit `name` (every unit without a shard).
    pub fn runs(&self, name: &str, shard: Option<Shard>) -> bool {
        let Some(shard) = shard else { return true };
        let mut position = 0;
        for u in &self.units {
            match u.placement {
                Placement::Sharded => {
                    if u.name == name {
                        return position % shard.count == shard.index;
                    }
                    position += 1;
                }
                Placement::Every if u.name == name => return true,
                Placement::Final if u.name == name => return false,
                _ => {}
            }
        }
        false
    }

    /// The units a run with `shard` runs, in plan order.
    pub fn selected(&self, shard: Option<Shard>) -> Vec<&PlannedUnit> {
        self.units.iter().filter(|u| self.runs(&u.name, shard)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shards_cover_every_sharded_unit_exactly_once() {
        let mut plan = Plan::new();
        plan.add("data", "data".into(), 1, Placement::Every).unwrap();
        for i in 0..7 {
            plan.add("grid", format!("grid-{i}"), 10 + i, Placement::Sharded).unwrap();
        }
        plan.add("grid", "grid-3".into(), 13, Placement::Sharded).unwrap(); // listed once
        plan.add("control", "control".into(), 2, Placement::Final).unwrap();
        assert!(plan.add("grid", "grid-3".into(), 99, Placement::Sharded).is_err());
        assert_eq!(plan.units().len(), 9);
        for n in 1..5 {
            let mut count = std::collections::BTreeMap::new();
            for i in 0..n {
                let shard = Shard { index: i, count: n };
                let picked = plan.selected(Some(shard));
                assert!(picked.iter().any(|u| u.name == "data"), "every shard runs `data`");
                assert!(!picked.iter().any(|u| u.name == "control"));
                for u in picked.iter().filter(|u| u.placement == Placement::Sharded) {
                    *count.entry(u.name.clone()).or_insert(0) += 1;
                }
            }
            assert_eq!(count.len(), 7, "{n} shards");
            assert!(count.values().all(|&c| c == 1), "{n} shards: {count:?}");
        }
        assert_eq!(plan.selected(None).len(), 9);
        assert_eq!("1/3".parse::<Shard>().unwrap(), Shard { index: 1, count: 3 });
        assert!("3/3".parse::<Shard>().is_err() && "x".parse::<Shard>().is_err());
    }
}
