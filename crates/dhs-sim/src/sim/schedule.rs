//! The order of the thermal sweeps: the nodes in the topological order of the supply flows
//! (Kahn's algorithm) and, per node, the pipe ends where water enters and leaves it.

use super::Simulator;
use super::thermal::PipeThermal;

/// One pipe end at a node in a [`Schedule`]: the pipe, its cells and its cell at that end.
#[derive(Debug, Clone, Copy)]
pub(super) struct Port {
    /// The pipe (declaration index).
    pub(super) pipe: u32,
    /// The pipe's cell at this end.
    pub(super) cell: u32,
    /// The pipe's cells are `offset..offset + n_cells`.
    pub(super) offset: u32,
    pub(super) n_cells: u32,
    /// Whether this end is the pipe's `from` end (its first cell).
    pub(super) at_from: bool,
}

impl Port {
    /// The end of pipe `k` (`p`) at its `to` end (`at_to`) or its `from` end.
    pub(super) fn new(k: usize, p: &PipeThermal, at_to: bool) -> Port {
        let index = |i: usize| u32::try_from(i).expect("cell and pipe counts fit in u32");
        let cell = if at_to { p.offset + p.n_cells - 1 } else { p.offset };
        Port {
            pipe: index(k),
            cell: index(cell),
            offset: index(p.offset),
            n_cells: index(p.n_cells),
            at_from: !at_to,
        }
    }

    /// The pipe's cells.
    #[inline]
    pub(super) fn range(&self) -> std::ops::Range<usize> {
        self.offset as usize..(self.offset + self.n_cells) as usize
    }
}

/// The node-by-node work of the two thermal sweeps for one set of flow directions: the nodes
/// in the topological order of the supply flows and, for the node at each position, the pipes
/// whose supply water enters it (`inflow`) and leaves it (`outflow`), in the node's incidence
/// order. The return network's flows are reversed: a node's supply outflows are its return
/// inflows and the other way round. Pipes without a direction are listed apart.
#[derive(Debug, Clone)]
pub(super) struct Schedule {
    /// `in_start[i]..in_start[i + 1]` into `inflow`: the inflows of the node at position i.
    pub(super) in_start: Vec<usize>,
    pub(super) inflow: Vec<Port>,
    /// `out_start[i]..out_start[i + 1]` into `outflow`.
    pub(super) out_start: Vec<usize>,
    pub(super) outflow: Vec<Port>,
    /// Pipes whose flow has no direction, ascending, each by its `from` end.
    pub(super) stagnant: Vec<Port>,
}

impl Schedule {
    pub(super) fn with_capacity(n_nodes: usize, n_pipes: usize) -> Schedule {
        Schedule {
            in_start: Vec::with_capacity(n_nodes + 1),
            inflow: Vec::with_capacity(n_pipes),
            out_start: Vec::with_capacity(n_nodes + 1),
            outflow: Vec::with_capacity(n_pipes),
            stagnant: Vec::with_capacity(n_pipes),
        }
    }
}

impl Simulator {
    /// Kahn's algorithm on the supply flow directions. A directed cycle cannot occur (flow
    /// runs from high to low pressure); if round-off ever produced one, the lowest unprocessed
    /// node is taken next and its inflows are used at their previous values.
    pub(super) fn topological_order(&mut self) {
        self.order.clear();
        self.indeg.fill(0);
        self.done.fill(false);
        for (k, p) in self.pipes.iter().enumerate() {
            match self.dir[k] {
                1 => self.indeg[p.to] += 1,
                -1 => self.indeg[p.from] += 1,
                _ => {}
            }
        }
        for v in 0..self.n_nodes {
            if self.indeg[v] == 0 {
                self.order.push(v);
                self.done[v] = true;
            }
        }
        let mut head = 0;
        while self.order.len() < self.n_nodes {
            if head == self.order.len() {
                let v = (0..self.n_nodes).find(|&v| !self.done[v]).expect("unprocessed node");
                self.order.push(v);
                self.done[v] = true;
            }
            let v = self.order[head];
            head += 1;
            for &k in &self.node_pipe[self.node_start[v]..self.node_start[v + 1]] {
                let p = &self.pipes[k];
                let w = match self.dir[k] {
                    1 if p.from == v => p.to,
                    -1 if p.to == v => p.from,
                    _ => continue,
                };
                self.indeg[w] = self.indeg[w].saturating_sub(1);
                if self.indeg[w] == 0 && !self.done[w] {
                    self.order.push(w);
                    self.done[w] = true;
                }
            }
        }
        self.order_valid = true;
        self.build_schedule();
    }

    /// Fills `schedule` for `order` and the flow directions `dir`.
    pub(super) fn build_schedule(&mut self) {
        let s = &mut self.schedule;
        s.in_start.clear();
        s.inflow.clear();
        s.out_start.clear();
        s.outflow.clear();
        s.stagnant.clear();
        s.in_start.push(0);
        s.out_start.push(0);
        for &v in &self.order {
            for &k in &self.node_pipe[self.node_start[v]..self.node_start[v + 1]] {
                let p = &self.pipes[k];
                // The cell at v's end, and the direction in which supply water enters v there.
                let entering = if p.to == v { 1 } else { -1 };
                let port = Port::new(k, p, p.to == v);
                match self.dir[k] {
                    0 => {}
                    d if d == entering => s.inflow.push(port),
                    _ => s.outflow.push(port),
                }
            }
            s.in_start.push(s.inflow.len());
            s.out_start.push(s.outflow.len());
        }
        let stagnant = (0..self.pipes.len()).filter(|&k| self.dir[k] == 0);
        s.stagnant.extend(stagnant.map(|k| Port::new(k, &self.pipes[k], false)));
    }
}
