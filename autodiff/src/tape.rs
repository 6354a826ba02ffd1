//! The engine: an arena of nodes, `Var` handles, the [`Op`] trait and reverse-mode `backward`.
//!
//! A tape is an explicit value, built per step and thrown away; there are no globals. Each node
//! holds a value slot, its input handles and (only if some input needs a gradient) a boxed
//! [`Op`] that knows its backward. Ops are recorded by *any* crate through [`Tape::record`]:
//! the caller computes the forward value, then records it with the op that differentiates it.
//!
//! # Reversible ops (memory independent of circuit depth)
//! An op may **consume** an input with [`Tape::take_value`]: the value moves out of its slot
//! (the slot is marked evicted) and the op transforms it in place into its output. In backward
//! (nodes run in reverse order, so every consumer runs before the producer and before earlier
//! readers of the consumed value) the op can take its output value and output gradient, rebuild
//! its input by the inverse transform, put it back with [`BackwardCtx::restore_input`], and hand
//! the input gradient on with [`BackwardCtx::accumulate`]. A node that consumed an input is
//! always run in backward, with a zero output gradient if none reached it, so its input is
//! restored for earlier nodes. Reading an evicted value while recording is an error
//! ([`TapeError::Evicted`]); ops in this crate panic with that message (a programming error).
//!
//! # Not recording
//! [`Tape::no_grad`] makes a tape that never stores backward data: every op's box is dropped at
//! record time, so inference costs the forward computation and the value slots only.

use crate::{Scalar, StateBatch, Tensor, Value};

/// Handle to a node on one tape. Cheap to copy; only meaningful on the tape that made it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Var(pub(crate) u32);

impl Var {
    /// Node index on its tape (for messages and stats).
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

impl std::fmt::Display for Var {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Var({})", self.0)
    }
}

/// Errors of the engine.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TapeError {
    /// An op read a value that a later node consumed in place (reversible gates do).
    #[error("{var} was consumed by node {consumed_by} ({op}); its value is gone until backward")]
    Evicted {
        /// The value that was read.
        var: Var,
        /// Index of the node that consumed it.
        consumed_by: usize,
        /// Name of that node's op.
        op: &'static str,
    },
    /// A `Var` from another tape, or past this tape's end.
    #[error("{var} does not exist on this tape ({len} nodes)")]
    UnknownVar {
        /// The handle.
        var: Var,
        /// Nodes on this tape.
        len: usize,
    },
    /// [`Tape::backward`] was called on a value that is not a `1 x 1` tensor.
    #[error("backward needs a 1x1 tensor loss, {var} is {what}")]
    LossNotScalar {
        /// The would-be loss.
        var: Var,
        /// Its kind and shape, for the message.
        what: String,
    },
    /// Backward consumes the tape's op boxes, so it runs once per tape.
    #[error("backward was already run on this tape")]
    BackwardTwice,
    /// A parameter's tape view was read after backward released it.
    #[error("{var} is a parameter; its tape view is released after backward (read the store)")]
    Released {
        /// The parameter's handle on this tape.
        var: Var,
    },
    /// Backward was asked of a [`Tape::no_grad`] tape.
    #[error("this tape was made with Tape::no_grad and records no backward data")]
    NoGradTape,
}

/// A differentiable operation recorded on the tape: its backward (the forward is computed by
/// the caller of [`Tape::record`], so forward and backward sit side by side in one file).
///
/// Object safe: other crates implement it for their own ops (gates, measurements). `Send`, so
/// a whole tape can move to another thread (one tape per rayon task).
pub trait Op<T: Scalar>: Send + 'static {
    /// Short name for error messages and stats ("matmul", "rx", ...).
    fn name(&self) -> &'static str;

    /// Propagate the output gradient to the inputs through `ctx`. Called once, in reverse
    /// recording order. An op that consumed an input must restore it here.
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>);
}

enum Slot<T: Scalar> {
    Live(Value<T>),
    Evicted {
        by: u32,
    },
    /// A parameter's copy-on-write view, dropped after backward so an optimiser step on the
    /// store does not copy the parameter.
    Released,
}

/// Memory and size counters (for tests and depth-vs-memory measurements).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct TapeStats {
    /// Nodes recorded.
    pub nodes: usize,
    /// Nodes whose value is still held.
    pub live_values: usize,
    /// Held values that are statevector batches (the large ones).
    pub live_state_values: usize,
    /// Values consumed in place by a later node (restored in backward).
    pub evicted_values: usize,
    /// Bytes in value and gradient slots now.
    pub live_bytes: usize,
    /// Largest `live_bytes` seen so far (forward and backward).
    pub peak_bytes: usize,
}

/// The reverse-mode tape.
pub struct Tape<T: Scalar> {
    values: Vec<Slot<T>>,
    ops: Vec<Option<Box<dyn Op<T>>>>,
    names: Vec<&'static str>,
    requires_grad: Vec<bool>,
    keep_grad: Vec<bool>,
    consumed: Vec<bool>,
    input_start: Vec<u32>,
    inputs: Vec<Var>,
    /// Inputs taken by `take_value` since the last record: the next node consumed them.
    pending_consumed: Vec<Var>,
    grad_enabled: bool,
    backward_done: bool,
    live_bytes: usize,
    peak_bytes: usize,
    pub(crate) param_cache: std::collections::HashMap<(u64, usize), Var>,
    pub(crate) frozen_stores: std::collections::HashSet<u64>,
    matmul_par: crate::MatmulPar,
}

impl<T: Scalar> Default for Tape<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Scalar> Tape<T> {
    /// An empty recording tape.
    pub fn new() -> Self {
        Self {
            values: Vec::new(),
            ops: Vec::new(),
            names: Vec::new(),
            requires_grad: Vec::new(),
            keep_grad: Vec::new(),
            consumed: Vec::new(),
            input_start: vec![0],
            inputs: Vec::new(),
            pending_consumed: Vec::new(),
            grad_enabled: true,
            backward_done: false,
            live_bytes: 0,
            peak_bytes: 0,
            param_cache: Default::default(),
            frozen_stores: Default::default(),
            matmul_par: Default::default(),
        }
    }

    /// Choose how matrix products on this tape use threads (default `MatmulPar::Seq`).
    pub fn with_matmul_par(mut self, par: crate::MatmulPar) -> Self {
        self.matmul_par = par;
        self
    }

    /// The matrix-product parallelism of this tape.
    pub fn matmul_par(&self) -> crate::MatmulPar {
        self.matmul_par
    }

    /// A tape that records no backward data (inference, target networks): leaves never
    /// require gradients and op boxes are dropped at once.
    pub fn no_grad() -> Self {
        Self {
            grad_enabled: false,
            ..Self::new()
        }
    }

    /// Whether this tape records backward data.
    pub fn grad_enabled(&self) -> bool {
        self.grad_enabled
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether nothing has been recorded yet.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    #[allow(clippy::too_many_arguments)]
    fn push_node(
        &mut self,
        value: Value<T>,
        inputs: &[Var],
        op: Option<Box<dyn Op<T>>>,
        name: &'static str,
        requires_grad: bool,
        keep_grad: bool,
        consumed: bool,
    ) -> Var {
        let id = self.values.len();
        assert!(id < u32::MAX as usize, "tape overflow");
        self.add_bytes(value.nbytes());
        // Keep a consuming op even without gradients: backward must restore its input.
        let op = if self.grad_enabled && (requires_grad || consumed) {
            op
        } else {
            None
        };
        self.values.push(Slot::Live(value));
        self.ops.push(op);
        self.names.push(name);
        self.requires_grad.push(requires_grad);
        self.keep_grad.push(keep_grad);
        self.consumed.push(consumed);
        self.inputs.extend_from_slice(inputs);
        self.input_start.push(self.inputs.len() as u32);
        Var(id as u32)
    }

    fn add_bytes(&mut self, n: usize) {
        self.live_bytes += n;
        self.peak_bytes = self.peak_bytes.max(self.live_bytes);
    }

    /// A constant: no gradient flows into it.
    pub fn constant(&mut self, value: impl Into<Value<T>>) -> Var {
        self.push_node(value.into(), &[], None, "constant", false, false, false)
    }

    /// A leaf whose gradient `backward` returns (inputs such as actions for dQ/da, or
    /// anything to differentiate with respect to). On a `no_grad` tape it is a constant.
    pub fn leaf_with_grad(&mut self, value: impl Into<Value<T>>) -> Var {
        let g = self.grad_enabled;
        self.push_node(value.into(), &[], None, "leaf", g, g, false)
    }

    /// Record an op's output. `value` is the forward result the caller computed from the
    /// values of `inputs`; `op` differentiates it. The output requires a gradient iff some
    /// input does; otherwise `op` is dropped (untracked inputs skip the graph).
    #[track_caller]
    pub fn record(&mut self, value: impl Into<Value<T>>, inputs: &[Var], op: impl Op<T>) -> Var {
        self.record_boxed(value.into(), inputs, Box::new(op))
    }

    /// [`Tape::record`] with an already boxed op.
    #[track_caller]
    pub fn record_boxed(&mut self, value: Value<T>, inputs: &[Var], op: Box<dyn Op<T>>) -> Var {
        let len = self.values.len();
        for &v in inputs {
            assert!(
                v.index() < len,
                "{v} does not exist on this tape ({len} nodes)"
            );
        }
        let rg = inputs.iter().any(|v| self.requires_grad[v.index()]);
        let name = op.name();
        let pending = std::mem::take(&mut self.pending_consumed);
        for v in &pending {
            assert!(
                inputs.contains(v),
                "{v} was taken with take_value but is not an input of the next recorded op ({name})"
            );
        }
        let out = self.push_node(
            value,
            inputs,
            Some(op),
            name,
            rg,
            false,
            !pending.is_empty(),
        );
        for v in pending {
            self.values[v.index()] = Slot::Evicted { by: out.0 };
        }
        out
    }

    /// `x`'s value as a constant: gradients stop here.
    #[track_caller]
    pub fn detach(&mut self, x: Var) -> Var {
        let v = self.value_or_panic(x).clone();
        self.constant(v)
    }

    /// Whether a gradient will flow into `x`.
    pub fn requires_grad(&self, x: Var) -> bool {
        self.requires_grad[x.index()]
    }

    /// The value of `x`, or why it is unavailable.
    pub fn value(&self, x: Var) -> Result<&Value<T>, TapeError> {
        match self.values.get(x.index()) {
            None => Err(TapeError::UnknownVar {
                var: x,
                len: self.values.len(),
            }),
            Some(Slot::Live(v)) => Ok(v),
            Some(Slot::Evicted { by }) => Err(TapeError::Evicted {
                var: x,
                consumed_by: *by as usize,
                op: self
                    .names
                    .get(*by as usize)
                    .copied()
                    .unwrap_or("pending op"),
            }),
            Some(Slot::Released) => Err(TapeError::Released { var: x }),
        }
    }

    /// The value of `x`; panics with the [`TapeError`] message if it is unavailable.
    #[track_caller]
    pub fn value_or_panic(&self, x: Var) -> &Value<T> {
        match self.value(x) {
            Ok(v) => v,
            Err(e) => panic!("{e}"),
        }
    }

    /// The tensor value of `x` (panics if `x` is a state or evicted: a programming error).
    #[track_caller]
    pub fn tensor(&self, x: Var) -> &Tensor<T> {
        self.value_or_panic(x).tensor()
    }

    /// The state value of `x` (panics if `x` is a tensor or evicted: a programming error).
    #[track_caller]
    pub fn state(&self, x: Var) -> &StateBatch<T> {
        self.value_or_panic(x).state()
    }

    /// Shape of tensor `x`.
    #[track_caller]
    pub fn shape(&self, x: Var) -> (usize, usize) {
        self.tensor(x).shape()
    }

    /// Move `x`'s value out for an op that transforms it in place into its output. The slot
    /// is evicted; the **next** op recorded with [`Tape::record`] is its consumer: it must list
    /// `x` as an input (checked, panics otherwise) and restore it in backward. Constants and
    /// leaves made in between are fine.
    pub fn take_value(&mut self, x: Var) -> Result<Value<T>, TapeError> {
        self.value(x)?;
        let by = self.values.len() as u32;
        let slot = std::mem::replace(&mut self.values[x.index()], Slot::Evicted { by });
        let Slot::Live(v) = slot else { unreachable!() };
        self.live_bytes -= v.nbytes();
        self.pending_consumed.push(x);
        Ok(v)
    }

    /// Size and memory counters.
    pub fn stats(&self) -> TapeStats {
        let mut s = TapeStats {
            nodes: self.values.len(),
            live_bytes: self.live_bytes,
            peak_bytes: self.peak_bytes,
            ..Default::default()
        };
        for slot in &self.values {
            match slot {
                Slot::Live(v) => {
                    s.live_values += 1;
                    s.live_state_values += v.is_state() as usize;
                }
                Slot::Evicted { .. } => s.evicted_values += 1,
                Slot::Released => {}
            }
        }
        s
    }

    /// Number of state values held now (1 after a 50-gate reversible chain, not 50).
    pub fn live_state_values(&self) -> usize {
        self.stats().live_state_values
    }

    pub(crate) fn push_param_leaf(&mut self, value: Tensor<T>, with_grad: bool) -> Var {
        let g = with_grad && self.grad_enabled;
        self.push_node(Value::Tensor(value), &[], None, "param", g, g, false)
    }

    /// Reverse-mode sweep from the scalar `loss`: returns the gradients of every leaf that
    /// asked for one (`leaf_with_grad`, parameters). Fan-out gradients are summed. Afterwards
    /// the tape's views of bound parameters are released (so stepping the store copies
    /// nothing); other values stay readable.
    pub fn backward(&mut self, loss: Var) -> Result<Gradients<T>, TapeError> {
        if !self.grad_enabled {
            return Err(TapeError::NoGradTape);
        }
        if self.backward_done {
            return Err(TapeError::BackwardTwice);
        }
        let lv = self.value(loss)?;
        match lv {
            Value::Tensor(t) if t.shape() == (1, 1) => {}
            other => {
                let what = match other {
                    Value::Tensor(t) => format!("a {}x{} tensor", t.rows(), t.cols()),
                    Value::State(_) => "a state".to_string(),
                };
                return Err(TapeError::LossNotScalar { var: loss, what });
            }
        }
        self.backward_done = true;
        let n = self.values.len();
        let mut grads: Vec<Option<Value<T>>> = (0..n).map(|_| None).collect();
        if self.requires_grad[loss.index()] {
            grads[loss.index()] = Some(Value::Tensor(Tensor::scalar(T::one())));
        }
        let mut kept: Vec<(Var, Value<T>)> = Vec::new();
        for i in (0..n).rev() {
            let grad = grads[i].take();
            if let Some(g) = &grad {
                self.live_bytes -= g.nbytes().min(self.live_bytes);
            }
            if self.keep_grad[i] {
                if let Some(g) = grad {
                    kept.push((Var(i as u32), g));
                }
                continue;
            }
            let Some(mut op) = self.ops[i].take() else {
                continue;
            };
            let grad = match grad {
                Some(g) => g,
                None if self.consumed[i] => self.slot_value(i).zeros_like(),
                None => continue,
            };
            let lo = self.input_start[i] as usize;
            let hi = self.input_start[i + 1] as usize;
            let mut ctx = BackwardCtx {
                tape_values: &mut self.values,
                requires_grad: &self.requires_grad,
                names: &self.names,
                grads: &mut grads,
                inputs: &self.inputs[lo..hi],
                node: i,
                out_grad: Some(grad),
                live_bytes: &mut self.live_bytes,
                peak_bytes: &mut self.peak_bytes,
            };
            op.backward(&mut ctx);
        }
        kept.reverse();
        for (slot, name) in self.values.iter_mut().zip(&self.names) {
            if *name == "param"
                && let Slot::Live(v) = std::mem::replace(slot, Slot::Released)
            {
                self.live_bytes -= v.nbytes().min(self.live_bytes);
            }
        }
        Ok(Gradients {
            by_var: kept,
            params: std::mem::take(&mut self.param_cache),
        })
    }

    #[track_caller]
    fn slot_value(&self, i: usize) -> &Value<T> {
        self.value_or_panic(Var(i as u32))
    }
}

/// What an op's backward sees: its output (value and gradient) and its inputs.
pub struct BackwardCtx<'a, T: Scalar> {
    tape_values: &'a mut Vec<Slot<T>>,
    requires_grad: &'a [bool],
    names: &'a [&'static str],
    grads: &'a mut Vec<Option<Value<T>>>,
    inputs: &'a [Var],
    node: usize,
    out_grad: Option<Value<T>>,
    live_bytes: &'a mut usize,
    peak_bytes: &'a mut usize,
}

impl<T: Scalar> BackwardCtx<'_, T> {
    /// Number of inputs this node was recorded with.
    pub fn num_inputs(&self) -> usize {
        self.inputs.len()
    }

    /// Handle of input `i`.
    pub fn input_var(&self, i: usize) -> Var {
        self.inputs[i]
    }

    /// Whether input `i` wants a gradient (skip computing it otherwise).
    pub fn needs_grad(&self, i: usize) -> bool {
        self.requires_grad[self.inputs[i].index()]
    }

    #[track_caller]
    fn live(&self, idx: usize) -> &Value<T> {
        match &self.tape_values[idx] {
            Slot::Live(v) => v,
            Slot::Evicted { by } => panic!(
                "backward of node {} ({}) needs Var({idx}), consumed by node {by} ({}) and not restored",
                self.node, self.names[self.node], self.names[*by as usize]
            ),
            Slot::Released => unreachable!("parameters are released only after backward"),
        }
    }

    /// This node's output value.
    #[track_caller]
    pub fn output_value(&self) -> &Value<T> {
        self.live(self.node)
    }

    /// Move this node's output value out (a reversible op uncomputes its input from it).
    #[track_caller]
    pub fn take_output_value(&mut self) -> Value<T> {
        let node = self.node;
        self.live(node);
        let slot = std::mem::replace(
            &mut self.tape_values[node],
            Slot::Evicted { by: node as u32 },
        );
        let Slot::Live(v) = slot else { unreachable!() };
        *self.live_bytes -= v.nbytes().min(*self.live_bytes);
        v
    }

    /// The gradient of the loss with respect to this node's output.
    #[track_caller]
    pub fn output_grad(&self) -> &Value<T> {
        self.out_grad
            .as_ref()
            .expect("output gradient already taken")
    }

    /// Move the output gradient out (to transform it in place into an input gradient).
    #[track_caller]
    pub fn take_output_grad(&mut self) -> Value<T> {
        self.out_grad.take().expect("output gradient already taken")
    }

    /// Value of input `i` (panics if it was consumed by a later op that did not restore it).
    #[track_caller]
    pub fn input_value(&self, i: usize) -> &Value<T> {
        self.live(self.inputs[i].index())
    }

    /// Put back input `i`'s value, rebuilt by the op's inverse.
    #[track_caller]
    pub fn restore_input(&mut self, i: usize, value: Value<T>) {
        let idx = self.inputs[i].index();
        assert!(
            matches!(self.tape_values[idx], Slot::Evicted { .. }),
            "restore_input({i}) of node {} ({}): input is not evicted",
            self.node,
            self.names[self.node]
        );
        *self.live_bytes += value.nbytes();
        *self.peak_bytes = (*self.peak_bytes).max(*self.live_bytes);
        self.tape_values[idx] = Slot::Live(value);
    }

    /// Add `grad` into input `i`'s gradient (moved in if it is the first contribution).
    /// Ignored when the input needs no gradient.
    #[track_caller]
    pub fn accumulate(&mut self, i: usize, grad: impl Into<Value<T>>) {
        if !self.needs_grad(i) {
            return;
        }
        let idx = self.inputs[i].index();
        let grad = grad.into();
        match &mut self.grads[idx] {
            Some(g) => g.add_assign(&grad),
            slot @ None => {
                *self.live_bytes += grad.nbytes();
                *self.peak_bytes = (*self.peak_bytes).max(*self.live_bytes);
                *slot = Some(grad);
            }
        }
    }

    /// Convenience: the tensor value of input `i`.
    #[track_caller]
    pub fn input_tensor(&self, i: usize) -> &Tensor<T> {
        self.input_value(i).tensor()
    }

    /// Convenience: this node's tensor output gradient.
    #[track_caller]
    pub fn output_grad_tensor(&self) -> &Tensor<T> {
        self.output_grad().tensor()
    }
}

/// Gradients returned by [`Tape::backward`], queryable by `Var` and by parameter.
#[derive(Debug)]
pub struct Gradients<T: Scalar> {
    by_var: Vec<(Var, Value<T>)>,
    pub(crate) params: std::collections::HashMap<(u64, usize), Var>,
}

impl<T: Scalar> Gradients<T> {
    /// Gradient of a leaf (`None` if it did not influence the loss or asked for none).
    pub fn get(&self, x: Var) -> Option<&Value<T>> {
        self.by_var
            .binary_search_by_key(&x, |(v, _)| *v)
            .ok()
            .map(|i| &self.by_var[i].1)
    }

    /// Gradient of a tensor leaf.
    pub fn tensor(&self, x: Var) -> Option<&Tensor<T>> {
        self.get(x).map(Value::tensor)
    }

    /// Gradient of a state leaf: `(dL/dRe, dL/dIm)` per amplitude.
    pub fn state(&self, x: Var) -> Option<&StateBatch<T>> {
        self.get(x).map(Value::state)
    }

    /// Move a leaf's gradient out.
    pub fn take(&mut self, x: Var) -> Option<Value<T>> {
        let i = self.by_var.binary_search_by_key(&x, |(v, _)| *v).ok()?;
        Some(self.by_var.remove(i).1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backward_errors_name_the_problem() {
        let mut t = Tape::<f64>::new();
        let x = t.leaf_with_grad(Tensor::full(2, 3, 1.0));
        let e = t.backward(x).unwrap_err();
        assert_eq!(
            e.to_string(),
            "backward needs a 1x1 tensor loss, Var(0) is a 2x3 tensor"
        );
        let l = t.sum(x);
        t.backward(l).unwrap();
        assert_eq!(t.backward(l).unwrap_err(), TapeError::BackwardTwice);
        let mut n = Tape::<f64>::no_grad();
        let c = n.leaf_with_grad(Tensor::scalar(1.0));
        assert!(!n.requires_grad(c));
        assert_eq!(n.backward(c).unwrap_err(), TapeError::NoGradTape);
        assert!(matches!(
            t.value(Var(99)),
            Err(TapeError::UnknownVar { len: 2, .. })
        ));
    }

    #[test]
    fn untracked_ops_store_no_backward() {
        // Constants only: no op boxes are kept, and the loss has no gradient path.
        let mut t = Tape::<f64>::new();
        let a = t.constant(Tensor::full(2, 2, 2.0));
        let b = t.exp(a);
        let l = t.sum(b);
        assert!(t.ops.iter().all(Option::is_none));
        assert!(!t.requires_grad(l));
        let g = t.backward(l).unwrap();
        assert!(g.get(a).is_none());
    }
}

#[cfg(test)]
mod send_check {
    fn is_send<S: Send>() {}
    #[test]
    fn tapes_and_gradients_are_send() {
        is_send::<super::Tape<f32>>();
        is_send::<super::Gradients<f64>>();
    }
}
