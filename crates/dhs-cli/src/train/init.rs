//! `train --init-from MODEL_DIR [--freeze-matched]`: the old PI model read, the matching of
//! `pi_rnn::InitFrom` against the new network and layout applied to the prepared
//! identification, and its report printed (it is also recorded in `model.json` as
//! `adaptation`). The rule is in `docs/adaptation.md`.

use std::path::Path;

use anyhow::Context;
use pi_rnn::InitFrom;

use super::Prepared;
use crate::evaluate::read_model;

/// The old model of `dir` as the start of an adaptation.
pub(super) fn read(dir: &Path, freeze: bool) -> anyhow::Result<InitFrom> {
    let old = read_model(dir)?;
    InitFrom::new(&old, freeze).with_context(|| format!("{}", dir.join("model.json").display()))
}

/// `prep` started from `init`: statistics kept, blocks normalised again with them
/// (`table`, read from `data`), and the matching printed.
pub(super) fn adapt(
    prep: Prepared,
    table: &pi_rnn::Table,
    data: &Path,
    dir: &Path,
    init: &InitFrom,
) -> anyhow::Result<Prepared> {
    let ident = prep
        .ident
        .init_from(table, init)
        .with_context(|| format!("{} on {}", dir.display(), data.display()))?;
    let plan = ident.adaptation().context("the adaptation report")?;
    let [matched, reused, fresh] = plan.counts();
    println!(
        "init-from {}: {matched} sub-network(s) matched, {reused} reused, {fresh} fresh; \
         statistics kept for {} signal(s), new for {}",
        dir.display(),
        plan.kept_statistics.len(),
        plan.new_statistics.len()
    );
    for line in plan.lines() {
        println!("  {line}");
    }
    Ok(Prepared { file: ident.file().clone(), split: ident.split().clone(), ident, ..prep })
}

#[cfg(test)]
mod tests;
