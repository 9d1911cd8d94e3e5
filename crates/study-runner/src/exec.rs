//! The executor: a batch of units in parallel (rayon), behind one progress bar (indicatif).

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

/// A progress bar over `len` steps of some unit of work (epochs, days).
pub struct Progress {
    bar: ProgressBar,
}

impl Progress {
    /// A bar named `label` over `len` steps called `what`.
    pub fn new(label: &str, len: u64, what: &str) -> Progress {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "[{label}] {{bar:30}} {{pos}}/{{len}} {what}, {{elapsed}} elapsed, eta {{eta}} \
                 {{msg}}"
            ))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Progress { bar }
    }

    /// Advances by `n` steps.
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
    }

    /// The message after the bar.
    pub fn message(&self, msg: String) {
        self.bar.set_message(msg);
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// Runs `run` on every job in parallel (rayon's pool), returning the results in job order;
/// the first error (in job order) is returned after every job has ended.
pub fn execute<J: Sync, S: Send>(
    jobs: &[J],
    run: impl Fn(&J) -> anyhow::Result<S> + Sync,
) -> anyhow::Result<Vec<S>> {
    let results: Vec<anyhow::Result<S>> = jobs.par_iter().map(&run).collect();
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_job_order_and_errors_are_kept() {
        let jobs: Vec<u64> = (0..50).collect();
        let bar = Progress::new("t", 50, "jobs");
        let out = execute(&jobs, |&j| {
            bar.inc(1);
            Ok(j * j)
        })
        .unwrap();
        assert_eq!(out, jobs.iter().map(|j| j * j).collect::<Vec<_>>());
        let err = execute(&jobs, |&j| if j == 7 { anyhow::bail!("job {j}") } else { Ok(j) });
        assert_eq!(err.unwrap_err().to_string(), "job 7");
    }
}
