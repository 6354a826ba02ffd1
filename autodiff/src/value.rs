//! What a tape slot holds: a real tensor or a complex statevector batch.
//!
//! Both kinds are first-class: a gate op reads a state and an angle tensor, a measurement op
//! turns a state into a tensor, and a dense layer reads tensors. A gradient has the same kind
//! and shape as its value; the gradient of a state holds `(dL/dRe, dL/dIm)` per amplitude in a
//! `StateBatch` of the same layout, so fan-out accumulation is `add_assign` on either kind.

use crate::{Scalar, StateBatch, Tensor};

/// A value (or gradient) on the tape.
#[derive(Clone, Debug, PartialEq)]
pub enum Value<T: Scalar> {
    /// A real matrix (activations, losses, parameters, their gradients).
    Tensor(Tensor<T>),
    /// A batch of complex statevectors (a quantum layer's wires).
    State(StateBatch<T>),
}

impl<T: Scalar> Value<T> {
    /// "tensor" or "state", for error messages.
    pub fn kind(&self) -> &'static str {
        match self {
            Value::Tensor(_) => "tensor",
            Value::State(_) => "state",
        }
    }

    /// The tensor inside (panics on a state: a programming error in an op).
    #[track_caller]
    pub fn tensor(&self) -> &Tensor<T> {
        match self {
            Value::Tensor(t) => t,
            Value::State(_) => panic!("expected a tensor value, found a state"),
        }
    }

    /// The tensor inside, mutable (panics on a state).
    #[track_caller]
    pub fn tensor_mut(&mut self) -> &mut Tensor<T> {
        match self {
            Value::Tensor(t) => t,
            Value::State(_) => panic!("expected a tensor value, found a state"),
        }
    }

    /// The tensor inside, by value (panics on a state).
    #[track_caller]
    pub fn into_tensor(self) -> Tensor<T> {
        match self {
            Value::Tensor(t) => t,
            Value::State(_) => panic!("expected a tensor value, found a state"),
        }
    }

    /// The state inside (panics on a tensor: a programming error in an op).
    #[track_caller]
    pub fn state(&self) -> &StateBatch<T> {
        match self {
            Value::State(s) => s,
            Value::Tensor(_) => panic!("expected a state value, found a tensor"),
        }
    }

    /// The state inside, mutable (panics on a tensor).
    #[track_caller]
    pub fn state_mut(&mut self) -> &mut StateBatch<T> {
        match self {
            Value::State(s) => s,
            Value::Tensor(_) => panic!("expected a state value, found a tensor"),
        }
    }

    /// The state inside, by value (panics on a tensor).
    #[track_caller]
    pub fn into_state(self) -> StateBatch<T> {
        match self {
            Value::State(s) => s,
            Value::Tensor(_) => panic!("expected a state value, found a tensor"),
        }
    }

    /// Whether this is a statevector batch.
    pub fn is_state(&self) -> bool {
        matches!(self, Value::State(_))
    }

    /// Zeros of the same kind and shape.
    pub fn zeros_like(&self) -> Self {
        match self {
            Value::Tensor(t) => Value::Tensor(Tensor::zeros(t.rows(), t.cols())),
            Value::State(s) => Value::State(s.zeros_like()),
        }
    }

    /// `self += other` (same kind and shape).
    #[track_caller]
    pub fn add_assign(&mut self, other: &Self) {
        match (self, other) {
            (Value::Tensor(a), Value::Tensor(b)) => a.add_assign(b),
            (Value::State(a), Value::State(b)) => a.add_assign(b),
            (a, b) => panic!("cannot add a {} to a {}", b.kind(), a.kind()),
        }
    }

    /// Number of real scalars held (a state counts re and im).
    pub fn num_scalars(&self) -> usize {
        match self {
            Value::Tensor(t) => t.len(),
            Value::State(s) => s.re.len() + s.im.len(),
        }
    }

    /// Bytes held by the buffers.
    pub fn nbytes(&self) -> usize {
        match self {
            Value::Tensor(t) => t.nbytes(),
            Value::State(s) => s.nbytes(),
        }
    }

    /// Real scalar `i` in a flat order (tensor: row-major; state: all re, then all im).
    /// Gradient checks perturb values through this.
    pub fn flat_get(&self, i: usize) -> T {
        match self {
            Value::Tensor(t) => t.data()[i],
            Value::State(s) if i < s.re.len() => s.re[i],
            Value::State(s) => s.im[i - s.re.len()],
        }
    }

    /// Set real scalar `i` in the order of [`Value::flat_get`].
    pub fn flat_set(&mut self, i: usize, v: T) {
        match self {
            Value::Tensor(t) => t.data_mut()[i] = v,
            Value::State(s) if i < s.re.len() => s.re[i] = v,
            Value::State(s) => {
                let n = s.re.len();
                s.im[i - n] = v
            }
        }
    }
}

impl<T: Scalar> From<Tensor<T>> for Value<T> {
    fn from(t: Tensor<T>) -> Self {
        Value::Tensor(t)
    }
}

impl<T: Scalar> From<StateBatch<T>> for Value<T> {
    fn from(s: StateBatch<T>) -> Self {
        Value::State(s)
    }
}
