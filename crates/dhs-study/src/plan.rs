//! The plan of `reproduce-paper`: every unit of every stage with its key, built from the
//! study before any unit runs.
//!
//! Each stage has the same shape: a `plan` function that lists its units (names and keys
//! from typed job specs, upstream units by their planned keys) and a run function that
//! computes (or finds done) the planned units this run runs. The plan is written to
//! `OUT/plan.json`; `--shard i/n` takes the trainings (grid, selection, fidelity) at positions
//! `i mod n` among the plan's trainings, every shard computes the shared data units, and the
//! stages that need the trainings of several shards run after the merge.

use serde::Serialize;
use study_runner::{Placement, Plan};

use super::code::Stage;
use super::control_stage::{self, ControlJob};
use super::fidelity;
use super::grid::{self, Planned};
use super::linear;
use super::physics;
use super::robustness::{self, RobustnessJob};
use super::selection::{self, ModelShape, SelectionJob, Source};
use super::stages::{data_key, network_key};
use super::study::Study;

/// Every unit of the study, per stage and as one [`Plan`].
pub(crate) struct StudyPlan {
    pub(crate) all: Plan,
    pub(crate) network: u64,
    pub(crate) data: u64,
    pub(crate) grid: Vec<Planned>,
    pub(crate) selection: Vec<SelectionJob>,
    pub(crate) physics: Vec<Planned>,
    pub(crate) linear: Option<u64>,
    pub(crate) fidelity: Option<(u64, Vec<Planned>)>,
    pub(crate) control: Vec<ControlJob>,
    pub(crate) robustness: Vec<RobustnessJob>,
}

/// One unit of `plan.json`.
#[derive(Serialize)]
pub(crate) struct PlanEntry<'a> {
    stage: &'a str,
    unit: String,
    placement: &'static str,
}

/// The study's plan; `shapes`: the selection's models ([`selection::check`]), `texts`: the
/// scenario's and day's texts.
pub(crate) fn plan(
    study: &Study,
    shapes: &[ModelShape],
    texts: &[String; 2],
) -> anyhow::Result<StudyPlan> {
    let network = network_key(&study.profile, &study.network_text);
    let data = data_key(&study.profile, &study.network_text, &study.mprbs_text);
    let grid = grid::plan(study, data);
    let selection = selection::plan(study, data, shapes);
    let physics = physics::plan(study, data, &grid);
    let linear =
        (!study.linear.is_empty()).then(|| linear::key(study, data, study.profile.grid.seeds[0]));
    let fidelity = fidelity::plan(study, data);
    let control = control_stage::plan(study, texts, &grid);
    let robustness = robustness::plan(study, texts, &grid);

    let mut all = Plan::new();
    all.add(Stage::Network.name(), "network".into(), network, Placement::Every)?;
    all.add(Stage::Data.name(), "data".into(), data, Placement::Every)?;
    for p in &grid {
        all.add(Stage::Grid.name(), p.unit.clone(), p.key, Placement::Sharded)?;
    }
    for job in &selection {
        if let Source::Unit(unit, key) = &job.source {
            all.add(Stage::Selection.name(), unit.clone(), *key, Placement::Sharded)?;
        }
    }
    for p in &physics {
        all.add(Stage::Physics.name(), p.unit.clone(), p.key, Placement::Final)?;
    }
    if let Some(key) = linear {
        all.add(Stage::Linear.name(), "linear".into(), key, Placement::Final)?;
    }
    if let Some((dkey, units)) = &fidelity {
        all.add(Stage::FidelityData.name(), "fidelity-data".into(), *dkey, Placement::Every)?;
        for p in units {
            all.add(Stage::Fidelity.name(), p.unit.clone(), p.key, Placement::Sharded)?;
        }
    }
    for job in &control {
        all.add(Stage::Control.name(), job.unit.clone(), job.key, Placement::Final)?;
    }
    for job in &robustness {
        all.add(Stage::Robustness.name(), job.unit.clone(), job.key, Placement::Final)?;
    }
    Ok(StudyPlan {
        all,
        network,
        data,
        grid,
        selection,
        physics,
        linear,
        fidelity,
        control,
        robustness,
    })
}

/// `plan.json`: every unit in plan order with its stage and placement.
pub(crate) fn plan_json(plan: &Plan) -> serde_json::Result<String> {
    let entries: Vec<PlanEntry<'_>> = plan
        .units()
        .iter()
        .map(|u| PlanEntry {
            stage: &u.stage,
            unit: u.dir_name(),
            placement: match u.placement {
                Placement::Every => "every shard",
                Placement::Sharded => "sharded",
                Placement::Final => "after the merge",
            },
        })
        .collect();
    serde_json::to_string_pretty(&entries)
}
