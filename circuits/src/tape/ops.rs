//! Quantum ops on the autodiff tape: prepare `|0…0>`, apply any [`Gate`] with its angles taken
//! from tape values, measure `<Z_q>` or a Pauli-sum observable, and record a whole
//! [`Circuit`]. Every gate is its own node, recorded by [`Tape::record`] like a matmul.
//!
//! # Reversible backward (memory independent of depth)
//! A gate node **consumes** its input state ([`Tape::take_value`]) and transforms it in place
//! into its output, so a chain of `N` gates holds one state, not `N`. In backward it takes its
//! output `ψ' = Uψ` and the output gradient `G'`, and
//! 1. uncomputes `ψ = U†ψ'` and restores it as its input (earlier nodes need it);
//! 2. adds the angle gradients `dL/dθ_k = Re <G'| ∂U/∂θ_k |ψ>`
//!    (the kernel [`kernels::gate_angle_derivative`] returns twice that, so it is halved):
//!    a shared angle sums over the batch into one element of its tensor, a per-sample angle
//!    writes its column;
//! 3. hands on `G = U† G'` (computed in `G'`'s buffer).
//!
//! Steps 1-3 are the adjoint method's step ([`adjoint::gate_step`]), shared with the reference
//! sweep and the compiled engine.
//!
//! # Gradient convention
//! A state's gradient holds `(dL/dRe ψ, dL/dIm ψ)` per amplitude (see `qsac_autodiff::value`);
//! read as one complex number `G = dL/dRe + i dL/dIm`, the chain rule through a unitary is
//! `G_in = U† G_out` and `dL/dθ = Re Σ conj(G) ∂ψ'/∂θ`. For `y_b = <ψ_b|O|ψ_b>`,
//! `dL/dRe + i dL/dIm = 2 g_b O ψ_b`: the measurement seeds `G = 2 (Σ_q g_q Z_q) ψ`, which is
//! twice the adjoint method's `λ` (and the halving in step 2 makes the two agree).

use crate::engines::reference::adjoint::{self, AppliedGate, SweepStates};
use crate::ir::circuit::{Angle, Circuit, MAX_QUBITS};
use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use crate::ir::observable::{self, Observable};
use crate::kernels::{self, GateAngles, Parallelism};
use qsac_autodiff::{BackwardCtx, Op, Scalar, StateBatch, Tape, TapeError, Tensor, Value, Var};

/// Where one angle of a gate comes from on the tape.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TapeAngle {
    /// A fixed value (no gradient).
    Const(f64),
    /// Element `index` (row-major) of a tensor, shared by the whole batch: a trainable angle
    /// (`index`-th entry of a `1 x n_params` parameter tensor).
    Shared {
        /// The tensor holding the angle.
        var: Var,
        /// Row-major element index into it.
        index: usize,
    },
    /// Column `col` of a `batch x k` tensor, one angle per sample (encodings such as `w * x`).
    PerSample {
        /// The `batch x k` tensor holding the angles.
        var: Var,
        /// The column read, `< k`.
        col: usize,
    },
}

/// Errors of the tape's quantum ops: each names the value or angle at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TapeOpError {
    /// The tape refused a read (a `Var` from another tape, or a value consumed in place).
    #[error(transparent)]
    Tape(#[from] TapeError),
    /// A parameter or input tensor of a fused circuit is not `1 x n_params` or `batch x n_inputs`.
    #[error("fused circuit: {var} is {rows}x{cols}, expected {expected_rows}x{expected_cols}")]
    FusedShape {
        /// The tensor at fault.
        var: Var,
        /// Rows of the tensor as given.
        rows: usize,
        /// Columns of the tensor as given.
        cols: usize,
        /// Rows expected: 1 for parameters, `batch` for inputs.
        expected_rows: usize,
        /// Columns expected: `n_params` or `n_inputs`.
        expected_cols: usize,
    },
    /// The circuit or its arguments are invalid.
    #[error(transparent)]
    Circuit(#[from] CircuitError),
    /// A value is a tensor where a state was expected, or the other way round.
    #[error("{var} is a {found}, expected a {expected}")]
    WrongKind {
        /// The value at fault.
        var: Var,
        /// What it is: `"tensor"` or `"state"`.
        found: &'static str,
        /// What the op needs.
        expected: &'static str,
    },
    /// A [`TapeAngle::Shared`] index lies past the end of its tensor.
    #[error("gate {gate}: angle {slot}: element {index} out of range for {var} ({rows}x{cols})")]
    SharedIndex {
        /// The gate's name.
        gate: &'static str,
        /// The angle slot within the gate.
        slot: usize,
        /// The tensor the angle reads.
        var: Var,
        /// The row-major index asked for.
        index: usize,
        /// Rows of the tensor as given.
        rows: usize,
        /// Columns of the tensor as given.
        cols: usize,
    },
    /// A [`TapeAngle::PerSample`] tensor has not `batch` rows, or not column `col`.
    #[error(
        "gate {gate}: angle {slot}: per-sample column {col} of {var} ({rows}x{cols}) for a batch of {batch}"
    )]
    PerSampleShape {
        /// The gate's name.
        gate: &'static str,
        /// The angle slot within the gate.
        slot: usize,
        /// The tensor the angle reads.
        var: Var,
        /// The column asked for.
        col: usize,
        /// Rows of the tensor as given.
        rows: usize,
        /// Columns of the tensor as given.
        cols: usize,
        /// Samples in the state's batch.
        batch: usize,
    },
    /// A parameter or input tensor of a noisy circuit is not `1 x n_params` or `batch x n_inputs`.
    #[error("noisy circuit: {var} is {rows}x{cols}, expected {expected_rows}x{expected_cols}")]
    NoisyShape {
        /// The tensor at fault.
        var: Var,
        /// Rows of the tensor as given.
        rows: usize,
        /// Columns of the tensor as given.
        cols: usize,
        /// Rows expected: 1 for parameters, `batch` for inputs.
        expected_rows: usize,
        /// Columns expected: `n_params` or `n_inputs`.
        expected_cols: usize,
    },
    /// The circuit and the state it is applied to have different qubit counts.
    #[error("circuit on {circuit} qubits applied to a state of {state} qubits")]
    QubitMismatch {
        /// The circuit's qubit count.
        circuit: usize,
        /// The state's qubit count.
        state: usize,
    },
    /// The parameter tensor does not have one element per circuit parameter.
    #[error("circuit has {expected} parameters, the parameter tensor {var} has {got} elements")]
    ParamCount {
        /// The parameter tensor.
        var: Var,
        /// The circuit's parameter count.
        expected: usize,
        /// Elements in the tensor.
        got: usize,
    },
    /// The input tensor is not `batch x n_inputs`.
    #[error(
        "circuit reads {expected} input columns, the input tensor {var} is {rows}x{cols} for a batch of {batch}"
    )]
    InputShape {
        /// The input tensor.
        var: Var,
        /// Input columns the circuit reads (`n_inputs`).
        expected: usize,
        /// Rows of the tensor as given.
        rows: usize,
        /// Columns of the tensor as given.
        cols: usize,
        /// Samples in the batch.
        batch: usize,
    },
    /// The circuit has trainable parameters and `params` was `None`.
    #[error("circuit has trainable parameters but no parameter tensor was given")]
    MissingParams,
    /// The circuit reads inputs and `inputs` was `None`.
    #[error("circuit reads input features but no input tensor was given")]
    MissingInputs,
}

fn state_of<T: Scalar>(tape: &Tape<T>, x: Var) -> Result<&StateBatch<T>, TapeOpError> {
    match tape.value(x)? {
        Value::State(s) => Ok(s),
        Value::Tensor(_) => Err(TapeOpError::WrongKind {
            var: x,
            found: "tensor",
            expected: "state",
        }),
    }
}

fn tensor_of<T: Scalar>(tape: &Tape<T>, x: Var) -> Result<&Tensor<T>, TapeOpError> {
    match tape.value(x)? {
        Value::Tensor(t) => Ok(t),
        Value::State(_) => Err(TapeOpError::WrongKind {
            var: x,
            found: "state",
            expected: "tensor",
        }),
    }
}

/// The angle row and the input rows of a whole-circuit node, copied out of `[params, inputs]`
/// (each optional) after checking their shapes against `expected` (`(rows, cols)` each;
/// `shape_err` names the node's error), the tape inputs they are, and whether any of them
/// needs a gradient.
#[allow(clippy::type_complexity)]
pub(crate) fn circuit_args<T: Scalar>(
    tape: &Tape<T>,
    vars: [Option<Var>; 2],
    expected: [(usize, usize); 2],
    shape_err: impl Fn(Var, (usize, usize), (usize, usize)) -> TapeOpError,
) -> Result<(Vec<T>, Vec<T>, Vec<Var>, bool), TapeOpError> {
    let row = |v: Option<Var>, want: (usize, usize)| {
        let Some(v) = v else { return Ok(Vec::new()) };
        let t = tensor_of(tape, v)?;
        if t.shape() != want {
            return Err(shape_err(v, t.shape(), want));
        }
        Ok(t.data().to_vec())
    };
    let p = row(vars[0], expected[0])?;
    let x = row(vars[1], expected[1])?;
    let vars: Vec<Var> = vars.into_iter().flatten().collect();
    let tracked = tape.grad_enabled() && vars.iter().any(|&v| tape.requires_grad(v));
    Ok((p, x, vars, tracked))
}

/// `batch` copies of `|0…0>` on `n_qubits` wires, as a constant.
pub fn zero_state<T: Scalar>(
    tape: &mut Tape<T>,
    n_qubits: usize,
    batch: usize,
) -> Result<Var, TapeOpError> {
    if n_qubits == 0 {
        return Err(CircuitError::NoQubits.into());
    }
    if n_qubits > MAX_QUBITS {
        return Err(CircuitError::TooManyQubits { n_qubits }.into());
    }
    if batch == 0 {
        return Err(CircuitError::EmptyBatch.into());
    }
    Ok(tape.constant(StateBatch::<T>::zero_state(n_qubits, batch)))
}

/// Where a gate angle's gradient goes: input index on the node and position in its tensor.
#[derive(Clone, Copy, Debug)]
enum AngleInput {
    Const,
    Shared {
        input: usize,
        index: usize,
        rows: usize,
        cols: usize,
    },
    PerSample {
        input: usize,
        col: usize,
        cols: usize,
    },
}

/// A gate node: the gate, its wires, its resolved angles (kept for the inverse and the
/// derivative: `n_angles` values, or `batch x n_angles` when any angle is per sample) and
/// where each angle's gradient goes.
struct GateNode {
    gate: Gate,
    wires: [usize; 2],
    angles: GateAngles,
    angle_inputs: [AngleInput; 3],
    par: Parallelism,
}

/// Apply `gate` with `angles` to `wires` of `state`, consuming it; returns the new state.
///
/// Backward (beside it, below): uncompute the input by `U†`, add
/// `Re <G'|∂U/∂θ_k|ψ>` into each angle's source (summed over the batch for a shared angle),
/// hand `U† G'` to the state. Everything is checked before the state is consumed.
pub fn gate<T: Scalar>(
    tape: &mut Tape<T>,
    state: Var,
    gate: Gate,
    wires: &[usize],
    angles: &[TapeAngle],
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let op = tape.len();
    let s = state_of(tape, state)?;
    let (n, batch) = (s.n_qubits, s.batch);
    crate::ir::circuit::check_op_shape(op, gate, wires, n, angles.len())?;
    let na = gate.n_angles();
    let mut inputs = [state; 4];
    let mut n_inputs = 1;
    let mut angle_inputs = [AngleInput::Const; 3];
    let per_sample = angles
        .iter()
        .any(|a| matches!(a, TapeAngle::PerSample { .. }));
    let mut vals = vec![0.0; if per_sample { batch * na } else { na }];
    for (slot, a) in angles.iter().enumerate() {
        match *a {
            TapeAngle::Const(v) => {
                if !v.is_finite() {
                    return Err(CircuitError::NonFiniteAngle { op, slot, value: v }.into());
                }
                if per_sample {
                    vals.iter_mut().skip(slot).step_by(na).for_each(|x| *x = v);
                } else {
                    vals[slot] = v;
                }
            }
            TapeAngle::Shared { var, index } => {
                let t = tensor_of(tape, var)?;
                let (rows, cols) = t.shape();
                if index >= t.len() {
                    return Err(TapeOpError::SharedIndex {
                        gate: gate.name(),
                        slot,
                        var,
                        index,
                        rows,
                        cols,
                    });
                }
                let v = t.data()[index].to_f64();
                if per_sample {
                    vals.iter_mut().skip(slot).step_by(na).for_each(|x| *x = v);
                } else {
                    vals[slot] = v;
                }
                inputs[n_inputs] = var;
                angle_inputs[slot] = AngleInput::Shared {
                    input: n_inputs,
                    index,
                    rows,
                    cols,
                };
                n_inputs += 1;
            }
            TapeAngle::PerSample { var, col } => {
                let t = tensor_of(tape, var)?;
                let (rows, cols) = t.shape();
                if rows != batch || col >= cols {
                    return Err(TapeOpError::PerSampleShape {
                        gate: gate.name(),
                        slot,
                        var,
                        col,
                        rows,
                        cols,
                        batch,
                    });
                }
                let d = t.data();
                for b in 0..batch {
                    vals[b * na + slot] = d[b * cols + col].to_f64();
                }
                inputs[n_inputs] = var;
                angle_inputs[slot] = AngleInput::PerSample {
                    input: n_inputs,
                    col,
                    cols,
                };
                n_inputs += 1;
            }
        }
    }
    let angles = if per_sample {
        GateAngles::PerSample(vals)
    } else {
        GateAngles::Shared(vals)
    };
    let mut w2 = [0usize; 2];
    w2[..wires.len()].copy_from_slice(wires);
    let mut psi = tape.take_value(state)?.into_state();
    kernels::apply_gate(&mut psi, gate, wires, &angles, par);
    Ok(tape.record(
        psi,
        &inputs[..n_inputs],
        GateNode {
            gate,
            wires: w2,
            angles,
            angle_inputs,
            par,
        },
    ))
}

impl<T: Scalar> Op<T> for GateNode {
    fn name(&self) -> &'static str {
        self.gate.name()
    }

    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let wires = &self.wires[..self.gate.arity()];
        let mut psi = ctx.take_output_value().into_state();
        let mut lam = ctx.take_output_grad().into_state();
        let batch = psi.batch;
        let sources = &self.angle_inputs[..self.gate.n_angles()];
        let wanted: Vec<bool> = sources
            .iter()
            .map(|src| match *src {
                AngleInput::Const => false,
                AngleInput::Shared { input, .. } | AngleInput::PerSample { input, .. } => {
                    ctx.needs_grad(input)
                }
            })
            .collect();
        let pull_back_lam = ctx.needs_grad(0);
        let half = T::from_f64(0.5);
        let mut scratch = vec![T::zero(); batch];
        let mut grads: Vec<(usize, Tensor<T>)> = Vec::new();
        let applied = AppliedGate {
            gate: self.gate,
            wires,
            angles: &self.angles,
        };
        let states = SweepStates {
            psi: &mut psi,
            lam: &mut lam,
            scratch: &mut scratch,
        };
        adjoint::gate_step(
            applied,
            states,
            self.par,
            pull_back_lam,
            |k| wanted[k],
            |k, g| match sources[k] {
                AngleInput::Shared {
                    input,
                    index,
                    rows,
                    cols,
                } => {
                    let mut t = Tensor::zeros(rows, cols);
                    t.data_mut()[index] = half * g.iter().copied().sum::<T>();
                    grads.push((input, t));
                }
                AngleInput::PerSample { input, col, cols } => {
                    let mut t = Tensor::zeros(batch, cols);
                    let d = t.data_mut();
                    for (b, &v) in g.iter().enumerate() {
                        d[b * cols + col] = half * v;
                    }
                    grads.push((input, t));
                }
                AngleInput::Const => {}
            },
        );
        for (input, t) in grads {
            ctx.accumulate(input, t);
        }
        ctx.restore_input(0, Value::State(psi));
        if pull_back_lam {
            ctx.accumulate(0, Value::State(lam));
        }
    }
}

/// `<Z_q>` of every sample and qubit: a `batch x n_qubits` tensor. Reads (keeps) its input.
///
/// Backward: `dL/dRe ψ + i dL/dIm ψ = 2 (Σ_q g_{b,q} Z_q) ψ_b`.
pub fn expect_z<T: Scalar>(tape: &mut Tape<T>, state: Var) -> Result<Var, TapeOpError> {
    let s = state_of(tape, state)?;
    let (n, batch) = (s.n_qubits, s.batch);
    let z = observable::expect_z(s);
    let y = Tensor::from_vec(batch, n, z).expect("batch x n values");
    Ok(tape.record(y, &[state], ExpectZ))
}

struct ExpectZ;

impl<T: Scalar> Op<T> for ExpectZ {
    fn name(&self) -> &'static str {
        "expect_z"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor();
        let mut lam = observable::apply_weighted_z(ctx.input_value(0).state(), g.data());
        lam.scale(T::from_f64(2.0));
        ctx.accumulate(0, Value::State(lam));
    }
}

/// `<ψ_b|O|ψ_b>` of every sample: a `batch x 1` tensor. Reads (keeps) its input.
///
/// Backward: `dL/dRe ψ + i dL/dIm ψ = 2 g_b O ψ_b`.
pub fn expect<T: Scalar>(
    tape: &mut Tape<T>,
    state: Var,
    obs: &Observable,
) -> Result<Var, TapeOpError> {
    let s = state_of(tape, state)?;
    obs.validate(s.n_qubits)?;
    let batch = s.batch;
    let v = obs.expectation(s);
    let y = Tensor::from_vec(batch, 1, v).expect("batch values");
    Ok(tape.record(y, &[state], Expect { obs: obs.clone() }))
}

struct Expect {
    obs: Observable,
}

impl<T: Scalar> Op<T> for Expect {
    fn name(&self) -> &'static str {
        "expect"
    }
    fn backward(&mut self, ctx: &mut BackwardCtx<'_, T>) {
        let g = ctx.output_grad_tensor().data().to_vec();
        let mut lam = self.obs.apply(ctx.input_value(0).state());
        let batch = lam.batch;
        let two = T::from_f64(2.0);
        for part in [&mut lam.re, &mut lam.im] {
            for row in part.chunks_mut(batch) {
                for (x, &gb) in row.iter_mut().zip(&g) {
                    *x *= two * gb;
                }
            }
        }
        ctx.accumulate(0, Value::State(lam));
    }
}

/// Record every op of `circ` on `state` (one node per op): [`Angle::Param`]`(k)` reads element
/// `k` of `params` (a tensor of `n_params` elements, e.g. `1 x n_params`), [`Angle::Input`]`(i)`
/// reads column `i` of `inputs` (`batch x n_inputs`). Shapes are checked first.
pub fn circuit<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Circuit,
    state: Var,
    params: Option<Var>,
    inputs: Option<Var>,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let s = state_of(tape, state)?;
    let batch = s.batch;
    if s.n_qubits != circ.n_qubits() {
        return Err(TapeOpError::QubitMismatch {
            circuit: circ.n_qubits(),
            state: s.n_qubits,
        });
    }
    let p = match params {
        Some(var) => {
            let got = tensor_of(tape, var)?.len();
            if got != circ.n_params() {
                return Err(TapeOpError::ParamCount {
                    var,
                    expected: circ.n_params(),
                    got,
                });
            }
            Some(var)
        }
        None if circ.n_params() > 0 => return Err(TapeOpError::MissingParams),
        None => None,
    };
    let x = match inputs {
        Some(var) => {
            let (rows, cols) = tensor_of(tape, var)?.shape();
            if rows != batch || cols != circ.n_inputs() {
                return Err(TapeOpError::InputShape {
                    var,
                    expected: circ.n_inputs(),
                    rows,
                    cols,
                    batch,
                });
            }
            Some(var)
        }
        None if circ.n_inputs() > 0 => return Err(TapeOpError::MissingInputs),
        None => None,
    };
    circuit_with(
        tape,
        circ,
        state,
        |_, k| TapeAngle::Shared {
            var: p.expect("checked above"),
            index: k,
        },
        |_, i| TapeAngle::PerSample {
            var: x.expect("checked above"),
            col: i,
        },
        par,
    )
}

/// [`circuit`] with the caller mapping parameter `k` and input `i` to tape angles, op by op
/// in circuit order: the maps get the tape, so that they can record what an angle reads just
/// before its first gate (several angle tensors, e.g. one per re-uploading layer, each built
/// when its layer starts). Each gate is checked as it is recorded.
pub fn circuit_with<T: Scalar>(
    tape: &mut Tape<T>,
    circ: &Circuit,
    mut state: Var,
    mut param: impl FnMut(&mut Tape<T>, usize) -> TapeAngle,
    mut input: impl FnMut(&mut Tape<T>, usize) -> TapeAngle,
    par: Parallelism,
) -> Result<Var, TapeOpError> {
    let mut angles: Vec<TapeAngle> = Vec::with_capacity(3);
    for op in circ.ops() {
        angles.clear();
        for a in &op.angles {
            angles.push(match *a {
                Angle::Const(v) => TapeAngle::Const(v),
                Angle::Param(k) => param(tape, k),
                Angle::Input(i) => input(tape, i),
            });
        }
        state = gate(tape, state, op.gate, &op.wires, &angles, par)?;
    }
    Ok(state)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engines::fused::FusedCircuit;
    use crate::engines::reference::shift;
    use crate::evaluate;
    use crate::tape::circuit_node::fused_expect_z;
    use crate::tests::{random_circuit, random_observable};
    use qsac_autodiff::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const PAR: Parallelism = Parallelism::Serial;

    /// Tape gradient of `Σ g ⊙ <Z>` for a circuit, as (z, d_params, d_inputs).
    fn tape_vjp_z(
        circ: &Circuit,
        params: &[f64],
        inputs: &[f64],
        batch: usize,
        g: &[f64],
    ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut tape = Tape::<f64>::new();
        let p = tape.leaf_with_grad(Tensor::from_vec(1, params.len(), params.to_vec()).unwrap());
        let x =
            tape.leaf_with_grad(Tensor::from_vec(batch, circ.n_inputs(), inputs.to_vec()).unwrap());
        let s0 = zero_state(&mut tape, circ.n_qubits(), batch).unwrap();
        let s = circuit(&mut tape, circ, s0, Some(p), Some(x), PAR).unwrap();
        let z = expect_z(&mut tape, s).unwrap();
        let gv = tape.constant(Tensor::from_vec(batch, circ.n_qubits(), g.to_vec()).unwrap());
        let zg = tape.mul(z, gv);
        let l = tape.sum(zg);
        let zval = tape.tensor(z).data().to_vec();
        let grads = tape.backward(l).unwrap();
        let dp = grads
            .tensor(p)
            .map_or(vec![0.0; params.len()], |t| t.data().to_vec());
        let dx = grads
            .tensor(x)
            .map_or(vec![0.0; inputs.len()], |t| t.data().to_vec());
        (zval, dp, dx)
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn tape_matches_adjoint_vjp_on_random_circuits_over_all_gates() {
        let mut rng = ChaCha8Rng::seed_from_u64(41);
        let mut seen = std::collections::HashSet::new();
        for trial in 0..12 {
            let n = 2 + trial % 3;
            let batch = 3;
            let circ = random_circuit(&mut rng, n, 40, 5, 3);
            for op in circ.ops() {
                seen.insert(op.gate);
            }
            let params: Vec<f64> = (0..5).map(|_| rng.random_range(-3.0..3.0)).collect();
            let inputs: Vec<f64> = (0..batch * 3)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let g: Vec<f64> = (0..batch * n)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let (z, dp, dx) = tape_vjp_z(&circ, &params, &inputs, batch, &g);
            let r = evaluate::vjp_z(&circ, &params, &inputs, batch, &g, PAR).unwrap();
            assert!(max_diff(&z, &r.z) < 1e-12, "trial {trial}");
            // Same sweep, same arithmetic up to summation order: far below 1e-10.
            assert!(max_diff(&dp, &r.d_params) < 1e-10, "trial {trial} params");
            assert!(max_diff(&dx, &r.d_inputs) < 1e-10, "trial {trial} inputs");
        }
        assert_eq!(seen.len(), Gate::ALL.len(), "every gate appeared");
    }

    #[test]
    fn fused_node_matches_the_per_gate_tape_path() {
        // Same loss sum g ⊙ <Z> through one fused node and through one node per gate.
        let mut rng = ChaCha8Rng::seed_from_u64(47);
        for trial in 0..8 {
            let n = 2 + trial % 4;
            let batch = 1 + 2 * trial;
            let circ = random_circuit(&mut rng, n, 40, 5, 3);
            let params: Vec<f64> = (0..5).map(|_| rng.random_range(-3.0..3.0)).collect();
            let inputs: Vec<f64> = (0..batch * 3)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let g: Vec<f64> = (0..batch * n)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let (z_ref, dp_ref, dx_ref) = tape_vjp_z(&circ, &params, &inputs, batch, &g);

            let mut tape = Tape::<f64>::new();
            let p = tape.leaf_with_grad(Tensor::from_vec(1, 5, params.clone()).unwrap());
            let x = tape.leaf_with_grad(Tensor::from_vec(batch, 3, inputs.clone()).unwrap());
            let fused = std::sync::Arc::new(FusedCircuit::new(&circ));
            let z = fused_expect_z(&mut tape, &fused, Some(p), Some(x), batch, PAR).unwrap();
            let w = tape.constant(Tensor::from_vec(batch, n, g.clone()).unwrap());
            let zw = tape.mul(z, w);
            let loss = tape.sum(zw);
            let zv = tape.tensor(z).data().to_vec();
            let grads = tape.backward(loss).unwrap();
            assert!(max_diff(&zv, &z_ref) < 1e-12, "trial {trial} values");
            assert!(
                max_diff(grads.tensor(p).unwrap().data(), &dp_ref) < 1e-10,
                "trial {trial} params"
            );
            assert!(
                max_diff(grads.tensor(x).unwrap().data(), &dx_ref) < 1e-10,
                "trial {trial} inputs"
            );
        }
    }

    #[test]
    fn fused_node_rejects_misshapen_angles() {
        let circ = crate::ir::templates::reuploading(3, 2);
        let fused = std::sync::Arc::new(FusedCircuit::new(&circ));
        let mut tape = Tape::<f64>::new();
        let p = tape.constant(Tensor::zeros(circ.n_params(), 1));
        let x = tape.constant(Tensor::zeros(4, circ.n_inputs()));
        let err = fused_expect_z(&mut tape, &fused, Some(p), Some(x), 4, PAR).unwrap_err();
        assert!(
            matches!(
                err,
                TapeOpError::FusedShape {
                    expected_rows: 1,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn tape_matches_parameter_shift_for_pauli_sum_observables() {
        let mut rng = ChaCha8Rng::seed_from_u64(43);
        for trial in 0..6 {
            let n = 2 + trial % 3;
            let batch = 2;
            let circ = random_circuit(&mut rng, n, 25, 4, 2);
            let obs = random_observable(n, &mut rng);
            let params: Vec<f64> = (0..4).map(|_| rng.random_range(-3.0..3.0)).collect();
            let inputs: Vec<f64> = (0..batch * 2)
                .map(|_| rng.random_range(-2.0..2.0))
                .collect();
            let mut tape = Tape::<f64>::new();
            let p = tape.leaf_with_grad(Tensor::from_vec(1, 4, params.clone()).unwrap());
            let x = tape.leaf_with_grad(Tensor::from_vec(batch, 2, inputs.clone()).unwrap());
            let s0 = zero_state(&mut tape, n, batch).unwrap();
            let s = circuit(&mut tape, &circ, s0, Some(p), Some(x), PAR).unwrap();
            let y = expect(&mut tape, s, &obs).unwrap();
            let l = tape.sum(y);
            let vals = tape.tensor(y).data().to_vec();
            let grads = tape.backward(l).unwrap();
            let r =
                shift::expectation_gradient(&circ, &obs, &params, &inputs, batch, None).unwrap();
            assert!(max_diff(&vals, &r.values) < 1e-12);
            let dp = grads.tensor(p).map_or(vec![0.0; 4], |t| t.data().to_vec());
            let dx = grads
                .tensor(x)
                .map_or(vec![0.0; batch * 2], |t| t.data().to_vec());
            // d/dθ of Σ_b <O>_b = Σ_b of the per-sample shift gradients.
            assert!(
                max_diff(&dp, &r.d_params_summed(4)) < 1e-10,
                "trial {trial}"
            );
            assert!(max_diff(&dx, &r.d_inputs) < 1e-10, "trial {trial}");
        }
    }

    #[test]
    fn gradcheck_gate_chain_including_the_initial_state() {
        // A state leaf through every one-and-two-qubit gate with mixed angle sources, then
        // both measurements: checks the state gradient convention (dL/dRe, dL/dIm) too.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n = 3;
        let batch = 2;
        let circ = random_circuit(&mut rng, n, 30, 3, 2);
        let obs = random_observable(n, &mut rng);
        let mut st = StateBatch::<f64>::zeros(n, batch);
        for v in st.re.iter_mut().chain(st.im.iter_mut()) {
            *v = rng.random_range(-1.0..1.0);
        }
        let inputs = vec![
            Value::State(st),
            uniform_tensor(1, 3, -3.0, 3.0, 1).into(),
            uniform_tensor(batch, 2, -2.0, 2.0, 2).into(),
        ];
        let f = |t: &mut Tape<f64>, v: &[Var]| {
            let s = circuit(t, &circ, v[0], Some(v[1]), Some(v[2]), PAR).unwrap();
            let z = expect_z(t, s).unwrap();
            let o = expect(t, s, &obs).unwrap();
            t.concat_cols(&[z, o])
        };
        let r = gradcheck(f, &inputs, GradcheckOptions::default()).unwrap();
        assert_eq!(r.checked, 2 * 8 * batch + 3 + batch * 2);
    }

    #[test]
    fn memory_does_not_grow_with_depth_and_inputs_are_restored() {
        // 6 qubits, batch 64: one state is 2 * 64 * 64 * 8 = 64 KiB, the tensors are small.
        let (n, batch) = (6, 64);
        let one_state = 2 * (1 << n) * batch * 8;
        let mut state_parts = Vec::new();
        for layers in [2, 20] {
            let circ = crate::ir::templates::reuploading(n, layers);
            let mut tape = Tape::<f64>::new();
            let p = tape.leaf_with_grad(uniform_tensor(1, circ.n_params(), 0.0, 6.0, 3));
            let x = tape.leaf_with_grad(uniform_tensor(batch, n, -1.0, 1.0, 4));
            let s0 = zero_state(&mut tape, n, batch).unwrap();
            let s = circuit(&mut tape, &circ, s0, Some(p), Some(x), PAR).unwrap();
            assert_eq!(tape.live_state_values(), 1);
            let z = expect_z(&mut tape, s).unwrap();
            let l = tape.sum(z);
            tape.backward(l).unwrap();
            // Backward uncomputed the chain back to |0…0>.
            let back = tape.state(s0);
            assert!(back.max_abs_diff(&StateBatch::zero_state(n, batch)) < 1e-12);
            let st = tape.stats();
            // Tensor slots: params, inputs, <Z>, their gradients and one transient angle
            // gradient each: at most 3 copies of (params + inputs + outputs) and a few scalars.
            let tensors = 3 * (circ.n_params() + 2 * batch * n) * 8 + 64;
            assert!(st.peak_bytes >= 2 * one_state, "{st:?}");
            let states = st.peak_bytes.saturating_sub(tensors);
            // The state zero |0…0>, the current state and its gradient: 3 states, any depth.
            assert!(states <= 3 * one_state, "{layers} layers: {st:?}");
            state_parts.push(st.peak_bytes - 3 * circ.n_params() * 8);
        }
        // The peak less the parameter-sized slots is flat in depth (10x more gates).
        let ratio = state_parts[1] as f64 / state_parts[0] as f64;
        assert!(ratio < 1.1, "{state_parts:?}");
    }

    #[test]
    fn shape_errors_name_the_culprit_and_consume_nothing() {
        let mut tape = Tape::<f64>::new();
        let s = zero_state(&mut tape, 2, 3).unwrap();
        let p = tape.leaf_with_grad(Tensor::zeros(1, 2));
        let x = tape.leaf_with_grad(Tensor::zeros(2, 1));
        let e = gate(
            &mut tape,
            s,
            Gate::Rx,
            &[0],
            &[TapeAngle::Shared { var: p, index: 2 }],
            PAR,
        )
        .unwrap_err();
        assert!(
            matches!(e, TapeOpError::SharedIndex { index: 2, .. }),
            "{e}"
        );
        let e = gate(
            &mut tape,
            s,
            Gate::Rx,
            &[0],
            &[TapeAngle::PerSample { var: x, col: 0 }],
            PAR,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("for a batch of 3"),
            "rows 2 != batch 3: {e}"
        );
        let e = gate(&mut tape, s, Gate::Cx, &[0, 2], &[], PAR).unwrap_err();
        assert!(matches!(
            e,
            TapeOpError::Circuit(CircuitError::WireOutOfRange { wire: 2, .. })
        ));
        let e = gate(&mut tape, p, Gate::H, &[0], &[], PAR).unwrap_err();
        assert!(matches!(
            e,
            TapeOpError::WrongKind {
                found: "tensor",
                ..
            }
        ));
        // Nothing was consumed: the state is still usable.
        let s1 = gate(&mut tape, s, Gate::H, &[0], &[], PAR).unwrap();
        let e = gate(&mut tape, s, Gate::H, &[0], &[], PAR).unwrap_err();
        assert!(matches!(e, TapeOpError::Tape(TapeError::Evicted { .. })));
        let circ = crate::ir::templates::reuploading(2, 1);
        let e = circuit(&mut tape, &circ, s1, Some(p), Some(x), PAR).unwrap_err();
        assert!(
            matches!(
                e,
                TapeOpError::ParamCount {
                    expected: 4,
                    got: 2,
                    ..
                }
            ),
            "{e}"
        );
        assert!(matches!(
            zero_state(&mut tape, 31, 1),
            Err(TapeOpError::Circuit(CircuitError::TooManyQubits { .. }))
        ));
    }

    #[test]
    fn f32_tape_agrees_with_f32_adjoint() {
        let circ = crate::ir::templates::reuploading(4, 3);
        let batch = 5;
        let params: Vec<f32> = (0..circ.n_params()).map(|k| 0.37 * k as f32).collect();
        let inputs: Vec<f32> = (0..batch * 4).map(|i| (i as f32 * 0.61).sin()).collect();
        let g: Vec<f32> = (0..batch * 4).map(|i| (i as f32 * 0.23).cos()).collect();
        let mut tape = Tape::<f32>::new();
        let p = tape.leaf_with_grad(Tensor::from_vec(1, params.len(), params.clone()).unwrap());
        let x = tape.leaf_with_grad(Tensor::from_vec(batch, 4, inputs.clone()).unwrap());
        let s0 = zero_state(&mut tape, 4, batch).unwrap();
        let s = circuit(&mut tape, &circ, s0, Some(p), Some(x), PAR).unwrap();
        let z = expect_z(&mut tape, s).unwrap();
        let gv = tape.constant(Tensor::from_vec(batch, 4, g.clone()).unwrap());
        let zg = tape.mul(z, gv);
        let l = tape.sum(zg);
        let grads = tape.backward(l).unwrap();
        let r = evaluate::vjp_z(&circ, &params, &inputs, batch, &g, PAR).unwrap();
        let dp = grads.tensor(p).unwrap().data();
        for (a, b) in dp.iter().zip(&r.d_params) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }
}
