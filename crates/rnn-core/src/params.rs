//! Named parameter storage with PyTorch names and safetensors (de)serialisation.
//!
//! All parameters of a model live in one flat `Vec<f64>`; each entry is a row-major matrix
//! `rows × cols` (a bias is `1 × n`, stored in safetensors as the 1-D tensor `[n]` as PyTorch
//! does). The flat layout is also the layout of the gradient the [`crate::Tape`] returns and of
//! the optimizer state, so optimizers work on plain slices.

use std::borrow::Cow;
use std::collections::HashMap;

use rand::Rng;
use safetensors::tensor::{Dtype, TensorView, View};

use crate::error::RnnError;

/// Index of a parameter in a [`ParamStore`] (also its leaf [`crate::NodeId`] on a tape after
/// [`crate::Tape::begin`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ParamId(pub(crate) u32);

impl ParamId {
    /// Position of the parameter in its store.
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

#[derive(Debug, Clone, PartialEq)]
struct ParamEntry {
    name: String,
    rows: usize,
    cols: usize,
    /// Shape written to safetensors (`[cols]` for a bias, `[rows, cols]` otherwise).
    vector: bool,
    offset: usize,
}

/// Named, shaped parameters in one flat f64 buffer.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParamStore {
    entries: Vec<ParamEntry>,
    values: Vec<f64>,
}

impl ParamStore {
    /// An empty store.
    pub fn new() -> ParamStore {
        ParamStore::default()
    }

    /// Adds a `rows × cols` matrix parameter (zeros). Names must be unique.
    pub fn add_matrix(
        &mut self,
        name: &str,
        rows: usize,
        cols: usize,
    ) -> Result<ParamId, RnnError> {
        self.add(name, rows, cols, false)
    }

    /// Adds a bias vector of length `n`, stored as a `1 × n` row (zeros).
    pub fn add_vector(&mut self, name: &str, n: usize) -> Result<ParamId, RnnError> {
        self.add(name, 1, n, true)
    }

    fn add(
        &mut self,
        name: &str,
        rows: usize,
        cols: usize,
        vector: bool,
    ) -> Result<ParamId, RnnError> {
        if self.id(name).is_some() {
            return Err(RnnError::Param { name: name.to_string(), reason: "defined twice".into() });
        }
        if rows == 0 || cols == 0 {
            return Err(RnnError::Param {
                name: name.to_string(),
                reason: format!("empty shape {rows}x{cols}"),
            });
        }
        let offset = self.values.len();
        self.values.resize(offset + rows * cols, 0.0);
        self.entries.push(ParamEntry { name: name.to_string(), rows, cols, vector, offset });
        Ok(ParamId(self.entries.len() as u32 - 1))
    }

    /// Number of parameter tensors.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if there are no parameters.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Total number of scalar parameters.
    pub fn n_values(&self) -> usize {
        self.values.len()
    }

    /// The id of the parameter called `name`.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.entries.iter().position(|e| e.name == name).map(|i| ParamId(i as u32))
    }

    /// All ids in storage order.
    pub fn ids(&self) -> impl Iterator<Item = ParamId> + '_ {
        (0..self.entries.len()).map(|i| ParamId(i as u32))
    }

    /// Name of a parameter.
    pub fn name(&self, id: ParamId) -> &str {
        &self.entries[id.index()].name
    }

    /// Shape `(rows, cols)` of a parameter (a bias is `(1, n)`).
    pub fn shape(&self, id: ParamId) -> (usize, usize) {
        let e = &self.entries[id.index()];
        (e.rows, e.cols)
    }

    /// Offset of a parameter in the flat buffer.
    pub fn offset(&self, id: ParamId) -> usize {
        self.entries[id.index()].offset
    }

    /// Row-major values of one parameter.
    pub fn get(&self, id: ParamId) -> &[f64] {
        let e = &self.entries[id.index()];
        &self.values[e.offset..e.offset + e.rows * e.cols]
    }

    /// Mutable row-major values of one parameter.
    pub fn get_mut(&mut self, id: ParamId) -> &mut [f64] {
        let e = &self.entries[id.index()];
        let range = e.offset..e.offset + e.rows * e.cols;
        &mut self.values[range]
    }

    /// All values, flat, in storage order (the gradient layout of the tape).
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// All values, mutable.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Fills parameter `id` with independent draws from U(-bound, bound).
    pub fn init_uniform(&mut self, id: ParamId, bound: f64, rng: &mut impl Rng) {
        for v in self.get_mut(id) {
            *v = rng.random_range(-bound..=bound);
        }
    }

    /// Serialises all parameters as f64 safetensors under their names (exact round trip).
    pub fn to_safetensors_bytes(&self) -> Result<Vec<u8>, RnnError> {
        struct Owned {
            shape: Vec<usize>,
            bytes: Vec<u8>,
        }
        impl View for &Owned {
            fn dtype(&self) -> Dtype {
                Dtype::F64
            }
            fn shape(&self) -> &[usize] {
                &self.shape
            }
            fn data(&self) -> Cow<'_, [u8]> {
                Cow::Borrowed(&self.bytes)
            }
            fn data_len(&self) -> usize {
                self.bytes.len()
            }
        }
        let owned: Vec<(String, Owned)> = self
            .ids()
            .map(|id| {
                let e = &self.entries[id.index()];
                let shape = if e.vector { vec![e.cols] } else { vec![e.rows, e.cols] };
                let bytes = self.get(id).iter().flat_map(|v| v.to_le_bytes()).collect();
                (e.name.clone(), Owned { shape, bytes })
            })
            .collect();
        let views: Vec<(&str, &Owned)> = owned.iter().map(|(n, o)| (n.as_str(), o)).collect();
        Ok(safetensors::serialize(views, None::<HashMap<String, String>>)?)
    }

    /// Loads the values of every parameter of this store from safetensors bytes, matching by
    /// name and shape (f32 or f64 tensors). Missing or extra tensors, wrong shapes and
    /// non-finite values are errors; on error the store is unchanged.
    pub fn load_safetensors_bytes(&mut self, bytes: &[u8]) -> Result<(), RnnError> {
        let st = safetensors::SafeTensors::deserialize(bytes)?;
        let mut new_values = self.values.clone();
        for name in st.names() {
            if self.id(name).is_none() {
                return Err(RnnError::Param {
                    name: name.to_string(),
                    reason: "unexpected tensor in the file".into(),
                });
            }
        }
        for id in self.ids() {
            let e = &self.entries[id.index()];
            let view: TensorView<'_> = st.tensor(&e.name).map_err(|_| RnnError::Param {
                name: e.name.clone(),
                reason: "missing from the file".into(),
            })?;
            let want: Vec<usize> = if e.vector { vec![e.cols] } else { vec![e.rows, e.cols] };
            if view.shape() != want.as_slice() {
                return Err(RnnError::Param {
                    name: e.name.clone(),
                    reason: format!("shape {:?}, expected {:?}", view.shape(), want),
                });
            }
            let dst = &mut new_values[e.offset..e.offset + e.rows * e.cols];
            match view.dtype() {
                Dtype::F64 => {
                    for (d, c) in dst.iter_mut().zip(view.data().chunks_exact(8)) {
                        *d = f64::from_le_bytes(c.try_into().expect("chunk of 8"));
                    }
                }
                Dtype::F32 => {
                    for (d, c) in dst.iter_mut().zip(view.data().chunks_exact(4)) {
                        *d = f64::from(f32::from_le_bytes(c.try_into().expect("chunk of 4")));
                    }
                }
                other => {
                    return Err(RnnError::Param {
                        name: e.name.clone(),
                        reason: format!("dtype {other:?}, expected F32 or F64"),
                    });
                }
            }
            if let Some(bad) = dst.iter().position(|v| !v.is_finite()) {
                return Err(RnnError::Param {
                    name: e.name.clone(),
                    reason: format!("non-finite value at flat index {bad}"),
                });
            }
        }
        self.values = new_values;
        Ok(())
    }

    /// A store with the same names and shapes as `bytes`, in the file's (sorted) order.
    pub fn from_safetensors_bytes(bytes: &[u8]) -> Result<ParamStore, RnnError> {
        let st = safetensors::SafeTensors::deserialize(bytes)?;
        let mut names: Vec<&str> = st.names();
        names.sort_unstable();
        let mut store = ParamStore::new();
        for name in names {
            let view = st.tensor(name)?;
            match *view.shape() {
                [n] => store.add_vector(name, n)?,
                [r, c] => store.add_matrix(name, r, c)?,
                ref s => {
                    return Err(RnnError::Param {
                        name: name.to_string(),
                        reason: format!("rank-{} tensor, expected 1 or 2", s.len()),
                    });
                }
            };
        }
        store.load_safetensors_bytes(bytes)?;
        Ok(store)
    }
}
