//! The study engine of the runner: a store of keyed units of work, with the provenance of
//! every unit, a plan of all units, shards of it, one parallel executor and the merge of
//! sharded results.
//!
//! A study (the paper's experiments, in `xtask`) is a list of units. Each unit has
//! - a **key** ([`unit_key`]): the SHA-256 of the canonical JSON of its typed job spec (the
//!   inputs: config texts, budgets, upstream keys), never of `Debug` text;
//! - a **code fingerprint** ([`Fingerprint`]): the stage's version and a hash of the sources
//!   of the crates (and runner files) that compute it, taken at build time
//!   ([`Fingerprint::new`] over a table a build script generates);
//! - a **provenance** ([`Provenance`]): the fingerprint and the git revision (and whether the
//!   work tree was dirty) of the build that computed it, recorded in its `summary.json`.
//!
//! The [`Store`] finds a done unit by its key; a unit whose recorded fingerprint differs from
//! the current one (or that records none) is *stale*, and the store's [`StalePolicy`] says
//! whether it is recomputed, used and flagged, or refused. Units are built in a temporary
//! directory and renamed into place, so an interrupted run loses at most the running units.
//! A [`Plan`] lists every unit of every stage before any runs; [`Shard`] selects by position
//! in it; [`execute`] runs a batch in parallel (rayon) behind one progress bar; [`merge`]
//! combines the result directories of shards, checking every summary first.
//!
//! This crate is runner-level: it reads and writes files, and only `xtask` depends on it.

mod exec;
mod key;
mod merge;
mod plan;
mod provenance;
mod store;

pub use exec::{Progress, execute};
pub use key::{KeyHasher, canonical_json, hash_hex, unit_key};
pub use merge::{MergeReport, merge};
pub use plan::{Placement, Plan, PlannedUnit, Shard};
pub use provenance::{Fingerprint, GitState, Provenance};
pub use store::{Record, StalePolicy, Store, Unit, UnitRecord, UnitState, read_record};
