//! The crate's one dense Cholesky route: faer's in-place factorisation `A = L Lᵀ` (lower
//! triangle, no regularisation, sequential) and its solve, on scratch allocated once.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};

/// faer's scratch for the Cholesky factorisation of an n × n matrix and solves with up to k
/// right-hand sides (a `MemBuffer`, which is neither `Clone` nor `Debug`; a clone gets a fresh
/// buffer of the same size).
pub(crate) struct Cholesky {
    req: StackReq,
    mem: MemBuffer,
}

impl Cholesky {
    /// Scratch for n × n matrices and `rhs` right-hand sides.
    pub(crate) fn new(n: usize, rhs: usize) -> Cholesky {
        let req = StackReq::any_of(&[
            llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()),
            llt::solve::solve_in_place_scratch::<f64>(n, rhs, Par::Seq),
        ]);
        Cholesky { req, mem: MemBuffer::new(req) }
    }

    /// Overwrites the lower triangle of `a` with its Cholesky factor L (the strict upper
    /// triangle is neither read nor written); false when `a` is not positive definite.
    pub(crate) fn factor(&mut self, a: MatMut<'_, f64>) -> bool {
        let stack = MemStack::new(&mut self.mem);
        llt::factor::cholesky_in_place(a, Default::default(), Par::Seq, stack, Default::default())
            .is_ok()
    }

    /// Solves `L Lᵀ X = B` in place for the factor `l` of [`Cholesky::factor`].
    pub(crate) fn solve(&mut self, l: MatRef<'_, f64>, b: MatMut<'_, f64>) {
        llt::solve::solve_in_place(l, b, Par::Seq, MemStack::new(&mut self.mem));
    }
}

impl Default for Cholesky {
    fn default() -> Cholesky {
        Cholesky::new(0, 0)
    }
}

impl Clone for Cholesky {
    fn clone(&self) -> Cholesky {
        Cholesky { req: self.req, mem: MemBuffer::new(self.req) }
    }
}

impl std::fmt::Debug for Cholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cholesky").field("req", &self.req).finish()
    }
}
