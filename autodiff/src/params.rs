//! Parameters live outside the tape: a [`ParamStore`] of named tensors, bound onto a tape per
//! step with [`Tape::param`], and gradients looked up by [`ParamId`] afterwards.
//!
//! Each store has an identity key so a tape can tell two stores apart (online and target
//! networks on one tape). The key is fresh for every new, cloned or deserialised store; it
//! comes from a process-wide counter that only names stores and never touches numerics, so
//! runs stay deterministic.

use crate::tape::{Gradients, Tape, Var};
use crate::{Scalar, Tensor};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};

static NEXT_STORE_KEY: AtomicU64 = AtomicU64::new(1);

fn fresh_key() -> u64 {
    NEXT_STORE_KEY.fetch_add(1, Ordering::Relaxed)
}

/// Index of a parameter inside its store.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ParamId(pub usize);

/// Errors of parameter stores and their files.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// [`ParamStore::add`] was given a name the store already holds.
    #[error("parameter name {name:?} is already used in this store")]
    DuplicateName {
        /// The repeated name.
        name: String,
    },
    /// Two stores that should match (names, counts) do not.
    #[error("stores differ: {what}")]
    Mismatch {
        /// What differs, for the message.
        what: String,
    },
    /// A parameter's tensor has another shape than expected (loading into a store).
    #[error("parameter {name:?}: shape {got:?} where {expected:?} was expected")]
    ShapeMismatch {
        /// The parameter's name in the store.
        name: String,
        /// `(rows, cols)` found.
        got: (usize, usize),
        /// `(rows, cols)` the store holds.
        expected: (usize, usize),
    },
}

/// Named parameter tensors. `Clone` gives an independent copy with a new identity (a target
/// network).
#[derive(Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct ParamStore<T: Scalar> {
    #[serde(skip, default = "fresh_key")]
    key: u64,
    names: Vec<String>,
    values: Vec<Tensor<T>>,
}

impl<T: Scalar> Clone for ParamStore<T> {
    fn clone(&self) -> Self {
        Self {
            key: fresh_key(),
            names: self.names.clone(),
            values: self.values.clone(),
        }
    }
}

impl<T: Scalar> Default for ParamStore<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Scalar> ParamStore<T> {
    /// An empty store with a new identity ([`ParamStore::key`]).
    pub fn new() -> Self {
        Self {
            key: fresh_key(),
            names: Vec::new(),
            values: Vec::new(),
        }
    }

    /// Identity of this store on tapes and in gradients.
    pub fn key(&self) -> u64 {
        self.key
    }

    /// Register a parameter under a unique name.
    pub fn add(
        &mut self,
        name: impl Into<String>,
        value: Tensor<T>,
    ) -> Result<ParamId, ParamError> {
        let name = name.into();
        if self.names.contains(&name) {
            return Err(ParamError::DuplicateName { name });
        }
        self.names.push(name);
        self.values.push(value);
        Ok(ParamId(self.values.len() - 1))
    }

    /// Number of parameter tensors.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether the store holds no parameters.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// Total number of scalars (what papers call the parameter count).
    pub fn num_scalars(&self) -> usize {
        self.values.iter().map(Tensor::len).sum()
    }

    /// All ids in registration order.
    pub fn ids(&self) -> impl Iterator<Item = ParamId> + use<T> {
        (0..self.values.len()).map(ParamId)
    }

    /// The name `id` was registered under (panics on an id of another store).
    pub fn name(&self, id: ParamId) -> &str {
        &self.names[id.0]
    }

    /// Look a parameter up by name.
    pub fn id(&self, name: &str) -> Option<ParamId> {
        self.names.iter().position(|n| n == name).map(ParamId)
    }

    /// The tensor of parameter `id` (panics on an id of another store).
    pub fn get(&self, id: ParamId) -> &Tensor<T> {
        &self.values[id.0]
    }

    /// The tensor of parameter `id`, mutable (an optimiser step).
    pub fn get_mut(&mut self, id: ParamId) -> &mut Tensor<T> {
        &mut self.values[id.0]
    }

    /// `(id, name, value)` in registration order.
    pub fn iter(&self) -> impl Iterator<Item = (ParamId, &str, &Tensor<T>)> {
        self.names
            .iter()
            .zip(&self.values)
            .enumerate()
            .map(|(i, (n, v))| (ParamId(i), n.as_str(), v))
    }

    /// Check that `other` has the same names and shapes (polyak, loading into a model).
    pub fn check_same_layout(&self, other: &Self) -> Result<(), ParamError> {
        if self.names != other.names {
            return Err(ParamError::Mismatch {
                what: format!("names {:?} vs {:?}", self.names, other.names),
            });
        }
        for (i, (a, b)) in self.values.iter().zip(&other.values).enumerate() {
            if a.shape() != b.shape() {
                return Err(ParamError::ShapeMismatch {
                    name: self.names[i].clone(),
                    got: b.shape(),
                    expected: a.shape(),
                });
            }
        }
        Ok(())
    }

    /// Overwrite values from `other` (same layout), keeping this store's identity.
    pub fn copy_from(&mut self, other: &Self) -> Result<(), ParamError> {
        self.check_same_layout(other)?;
        self.values.clone_from(&other.values);
        Ok(())
    }

    /// Serialise to JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("serialising f32/f64 tensors cannot fail")
    }

    /// Parse from JSON text (a fresh identity). Files of parameters are written by the `qsac`
    /// crate's `Model::save`, which seals them with a checksum; this crate does no file I/O.
    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }
}

impl<T: Scalar> Tape<T> {
    /// Bind parameter `id` of `store` onto this tape as a leaf with a gradient (a constant if
    /// the store is frozen on this tape or the tape is `no_grad`). Binding the same parameter
    /// twice returns the same `Var`, so reuse sums its gradients.
    pub fn param(&mut self, store: &ParamStore<T>, id: ParamId) -> Var {
        let k = (store.key, id.0);
        if let Some(&v) = self.param_cache.get(&k) {
            return v;
        }
        let with_grad = !self.frozen_stores.contains(&store.key);
        let v = self.push_param_leaf(store.get(id).clone(), with_grad);
        self.param_cache.insert(k, v);
        v
    }

    /// Treat every parameter of `store` as a constant on this tape (target networks, the
    /// critic inside the actor loss). Call before binding its parameters.
    pub fn freeze(&mut self, store: &ParamStore<T>) {
        self.frozen_stores.insert(store.key);
    }
}

impl<T: Scalar> Gradients<T> {
    /// Gradient of parameter `id` of `store` (`None` if it was not bound, frozen, or did not
    /// influence the loss).
    pub fn param(&self, store: &ParamStore<T>, id: ParamId) -> Option<&Tensor<T>> {
        let v = *self.params.get(&(store.key(), id.0))?;
        self.tensor(v)
    }

    /// All of `store`'s gradients in id order, copied out (`None` where a parameter got
    /// none): for custom optimisers, gradient clipping and norms.
    pub fn for_store(&self, store: &ParamStore<T>) -> Vec<Option<Tensor<T>>> {
        store
            .ids()
            .map(|id| self.param(store, id).cloned())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clone_has_new_identity_and_same_values() {
        let mut s = ParamStore::<f64>::new();
        s.add("w", Tensor::full(2, 2, 0.5)).unwrap();
        let c = s.clone();
        assert_ne!(s.key(), c.key());
        assert_eq!(s.get(ParamId(0)), c.get(ParamId(0)));
        assert!(matches!(
            s.add("w", Tensor::zeros(1, 1)),
            Err(ParamError::DuplicateName { .. })
        ));
    }

    #[test]
    fn json_round_trip_is_exact() {
        let mut s = ParamStore::<f64>::new();
        s.add(
            "a",
            Tensor::from_fn(3, 2, |r, c| (r as f64 + 0.1) / (c as f64 + 3.0)),
        )
        .unwrap();
        s.add("b", Tensor::full(1, 2, -1.0e-300)).unwrap();
        let back = ParamStore::<f64>::from_json(&s.to_json()).unwrap();
        assert_eq!(back.names, s.names);
        assert_eq!(back.values, s.values);
    }

    #[test]
    fn binding_copies_nothing_and_stepping_after_backward_copies_nothing() {
        let mut s = ParamStore::<f64>::new();
        let w = s.add("w", Tensor::full(3, 3, 0.5)).unwrap();
        let ptr = s.get(w).data().as_ptr();
        let mut tape = Tape::new();
        let v = tape.param(&s, w);
        assert!(tape.tensor(v).shares_buffer(s.get(w)));
        let l = tape.sum(v);
        let g = tape.backward(l).unwrap();
        assert!(matches!(
            tape.value(v),
            Err(crate::TapeError::Released { .. })
        ));
        let mut opt = crate::optim::Sgd::new(&s, crate::optim::SgdConfig::new(0.1));
        opt.step(&mut s, &g);
        // Updated in place: the tape no longer holds the buffer. 0.5 - 0.1 * 1.
        assert_eq!(s.get(w).data().as_ptr(), ptr);
        assert!(s.get(w).data().iter().all(|&x| (x - 0.4).abs() < 1e-15));
    }

    #[test]
    fn param_bound_twice_sums_gradients_and_frozen_gets_none() {
        let mut s = ParamStore::<f64>::new();
        let w = s.add("w", Tensor::scalar(3.0)).unwrap();
        let mut f = ParamStore::<f64>::new();
        let u = f.add("u", Tensor::scalar(2.0)).unwrap();
        let mut tape = Tape::new();
        tape.freeze(&f);
        let a = tape.param(&s, w);
        let b = tape.param(&s, w);
        assert_eq!(a, b);
        let c = tape.param(&f, u);
        // L = w*w*u => dL/dw = 2 w u = 12.
        let ww = tape.mul(a, b);
        let l = tape.mul(ww, c);
        let g = tape.backward(l).unwrap();
        assert_eq!(g.param(&s, w).unwrap().item(), 12.0);
        assert!(g.param(&f, u).is_none());
    }
}
