//! The sizes and ranges the simulator checks before it allocates or runs
//! (`docs/formats.md` §4 and §8): the number of finite volumes, the internal steps per sample,
//! the values of a recorded data set, and the plant inputs.
//!
//! Memory grows with the cells (about 200 bytes per cell: temperatures, coefficients and
//! sweep buffers of the supply and the return pipes, and their walls), time with the cells
//! times the internal steps. The limits keep one simulator under about 1 GB and one sample
//! under a few seconds on one core; an error states what the network or the config would
//! need.

use dhs_graph::limits::is_water_temperature;
use dhs_graph::{Network, NodeId};

use crate::{SimConfig, SimError};

/// Most finite volumes of one simulator (supply and return each; about 1 GB).
pub const MAX_CELLS: usize = 5_000_000;
/// Most internal steps of one sample (`ceil(duration / internal_step_s)`).
pub const MAX_SUBSTEPS: f64 = 100_000.0;
/// Most cell updates of one sample (cells times internal steps; seconds of one core).
pub const MAX_CELL_STEPS: f64 = 1e9;
/// Most values of a recorded data set (rows times columns; 8 bytes each, 2 GiB).
pub const MAX_VALUES: usize = 1 << 28;
/// Most samples of one MPRBS experiment (warm-up plus recorded).
pub const MAX_SAMPLES: usize = 10_000_000;
/// Largest demand of a load accepted by a step, kW ([`dhs_graph::limits::DESIGN_POWER_KW`]
/// times the largest MPRBS level, 10).
pub const MAX_DEMAND_KW: f64 = 1e7;

fn too_large(what: &'static str, needed: f64, limit: f64, hint: &'static str) -> SimError {
    SimError::TooLarge { what, needed, limit, hint }
}

/// The number of cells of `network` with `config`, checked against [`MAX_CELLS`] before any
/// allocation, and the work of one sample against [`MAX_CELL_STEPS`].
pub(crate) fn check_size(network: &Network, config: &SimConfig) -> Result<(), SimError> {
    let cells: f64 =
        network.pipes().iter().map(|p| (p.length_m / config.cell_length_m).round().max(1.0)).sum();
    if cells > MAX_CELLS as f64 {
        return Err(too_large(
            "finite volumes",
            cells,
            MAX_CELLS as f64,
            "the pipes' total length / cell_length_m; raise cell_length_m",
        ));
    }
    check_duration(config, config.tau_s, cells)
}

/// The internal steps and cell updates of one sample of `duration_s`.
pub(crate) fn check_duration(
    config: &SimConfig,
    duration_s: f64,
    cells: f64,
) -> Result<(), SimError> {
    let steps = (duration_s / config.internal_step_s).ceil().max(1.0);
    if steps > MAX_SUBSTEPS {
        return Err(too_large(
            "internal steps in one sample",
            steps,
            MAX_SUBSTEPS,
            "sample duration / internal_step_s; shorten the sample or raise internal_step_s",
        ));
    }
    if steps * cells > MAX_CELL_STEPS {
        return Err(too_large(
            "cell updates in one sample",
            steps * cells,
            MAX_CELL_STEPS,
            "finite volumes times internal steps; raise cell_length_m or internal_step_s",
        ));
    }
    Ok(())
}

/// Every sample of a table (`times_s` increasing; the last row lasts as long as the one
/// before it) within the limits of [`check_duration`].
pub(crate) fn check_table(
    network: &Network,
    config: &SimConfig,
    times_s: &[f64],
) -> Result<(), SimError> {
    let cells: f64 =
        network.pipes().iter().map(|p| (p.length_m / config.cell_length_m).round().max(1.0)).sum();
    for (k, w) in times_s.windows(2).enumerate() {
        check_duration(config, w[1] - w[0], cells)
            .map_err(|e| SimError::Row { row: k, source: Box::new(e) })?;
    }
    Ok(())
}

/// A data set of `rows` rows of `columns` values within [`MAX_VALUES`].
pub(crate) fn check_values(rows: usize, columns: usize) -> Result<(), SimError> {
    let values = rows as f64 * columns as f64;
    if values > MAX_VALUES as f64 {
        return Err(too_large(
            "values in the data set",
            values,
            MAX_VALUES as f64,
            "samples times columns, 8 bytes each; record fewer samples",
        ));
    }
    Ok(())
}

/// An MPRBS experiment of `samples` samples (warm-up included) within [`MAX_SAMPLES`].
pub(crate) fn check_samples(samples: usize) -> Result<(), SimError> {
    if samples > MAX_SAMPLES {
        return Err(too_large(
            "samples of the experiment",
            samples as f64,
            MAX_SAMPLES as f64,
            "warm-up plus recorded samples",
        ));
    }
    Ok(())
}

/// One plant input: the supply temperature a water temperature, every demand within
/// [0, [`MAX_DEMAND_KW`]].
pub(crate) fn check_input(
    t0s_c: f64,
    demand_kw: &[f64],
    load_ids: &[NodeId],
) -> Result<(), SimError> {
    if !is_water_temperature(t0s_c) {
        return Err(SimError::InvalidSupplyTemperature { value: t0s_c });
    }
    for (i, &p) in demand_kw.iter().enumerate() {
        if !(p.is_finite() && (0.0..=MAX_DEMAND_KW).contains(&p)) {
            let load = load_ids.get(i).copied().unwrap_or(NodeId(0));
            return Err(SimError::InvalidDemand { load, value: p });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests;
