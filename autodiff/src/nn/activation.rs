//! Activation functions as a value (so configs and checkpoints can name them).

use crate::{Scalar, Tape, Var};
use serde::{Deserialize, Serialize};

/// An elementwise activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `x` (no activation: a linear layer's output as is).
    #[default]
    Identity,
    /// `max(0, x)`.
    Relu,
    /// `tanh(x)`, in `(-1, 1)`.
    Tanh,
    /// `1 / (1 + exp(-x))`, in `(0, 1)`.
    Sigmoid,
    /// `log(1 + exp(x))`, a smooth positive ReLU.
    Softplus,
}

impl Activation {
    /// Record the activation of `x` (identity records nothing).
    pub fn apply<T: Scalar>(self, tape: &mut Tape<T>, x: Var) -> Var {
        match self {
            Activation::Identity => x,
            Activation::Relu => tape.relu(x),
            Activation::Tanh => tape.tanh(x),
            Activation::Sigmoid => tape.sigmoid(x),
            Activation::Softplus => tape.softplus(x),
        }
    }
}
