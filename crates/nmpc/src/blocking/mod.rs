//! Input blocking (`eq:blocking`): the horizon of N steps is cut into blocks of N_b steps,
//! counted from the first step, and T0s is constant on each block. The last block is shorter
//! when N_b does not divide N.

#[cfg(test)]
mod tests;

/// The blocking scheme of a horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Blocking {
    /// Horizon N in steps.
    pub(crate) n_steps: usize,
    /// Block length N_b in steps.
    pub(crate) block_steps: usize,
}

impl Blocking {
    /// Number of blocks ⌈N / N_b⌉.
    pub(crate) fn n_blocks(&self) -> usize {
        self.n_steps.div_ceil(self.block_steps)
    }

    /// Block of step k (0-based).
    pub(crate) fn block_of(&self, k: usize) -> usize {
        k / self.block_steps
    }

    /// First step of block j.
    pub(crate) fn first_step(&self, j: usize) -> usize {
        j * self.block_steps
    }

    /// Per-step values from per-block values: `steps[k] = blocks[k / N_b]`.
    pub(crate) fn expand(&self, blocks: &[f64], steps: &mut [f64]) {
        assert_eq!(blocks.len(), self.n_blocks(), "expand: blocks length");
        assert_eq!(steps.len(), self.n_steps, "expand: steps length");
        for (k, s) in steps.iter_mut().enumerate() {
            *s = blocks[self.block_of(k)];
        }
    }

    /// Per-block values from per-step values, taking each block's first step (the inverse of
    /// [`Blocking::expand`] on block-constant sequences).
    pub(crate) fn compress(&self, steps: &[f64], blocks: &mut [f64]) {
        assert_eq!(blocks.len(), self.n_blocks(), "compress: blocks length");
        assert_eq!(steps.len(), self.n_steps, "compress: steps length");
        for (j, b) in blocks.iter_mut().enumerate() {
            *b = steps[self.first_step(j)];
        }
    }
}
