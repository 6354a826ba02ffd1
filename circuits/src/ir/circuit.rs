//! The circuit IR and its builder: a list of ops, each a [`Gate`] on wires with every angle a
//! constant, a trainable parameter or an input feature ([`Angle`]).
//!
//! Trainable angles are *shared* across a batch (one matrix per gate); input angles are
//! *per-sample* (one matrix per sample), which is how data encoding and data re-uploading
//! are expressed. Any trainable input scaling belongs on the classical side: an input angle
//! is the feature value itself.
//!
//! Layouts: `params[k]` for [`Angle::Param`]`(k)`; inputs are sample-major,
//! `inputs[b * n_inputs + i]` for [`Angle::Input`]`(i)` of sample `b`.

use crate::ir::error::CircuitError;
use crate::ir::gate::Gate;
use qsac_autodiff::Scalar;
use serde::{Deserialize, Serialize};

/// Where an angle comes from.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Angle {
    /// A fixed value.
    Const(f64),
    /// Trainable parameter `params[k]` (shared by the batch; may be used by several ops).
    Param(usize),
    /// Input feature `i` of each sample (per-sample).
    Input(usize),
}

/// One gate application.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Op {
    /// The gate applied.
    pub gate: Gate,
    /// The wires it acts on, in the order of its matrix (first = more significant; for controlled gates the control).
    pub wires: Vec<usize>,
    /// Its angles, one per slot (none for fixed gates, three for `u3`), each a constant, a parameter or an input.
    pub angles: Vec<Angle>,
}

impl Op {
    /// Whether any angle is an input feature (then the gate has one matrix per sample).
    pub fn is_per_sample(&self) -> bool {
        self.angles.iter().any(|a| matches!(a, Angle::Input(_)))
    }

    /// The angles of this op for a batch (params and inputs already validated by the caller).
    pub fn resolve<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        n_inputs: usize,
        batch: usize,
    ) -> GateAngles {
        let value = |a: &Angle, b: usize| match *a {
            Angle::Const(v) => v,
            Angle::Param(k) => Scalar::to_f64(params[k]),
            Angle::Input(i) => Scalar::to_f64(inputs[b * n_inputs + i]),
        };
        if self.is_per_sample() {
            let mut v = Vec::with_capacity(batch * self.angles.len());
            for b in 0..batch {
                v.extend(self.angles.iter().map(|a| value(a, b)));
            }
            GateAngles::PerSample(v)
        } else {
            GateAngles::Shared(self.angles.iter().map(|a| value(a, 0)).collect())
        }
    }
}

/// A batch's arguments, bound once and handed to every engine call: the trainable `params`
/// (length `n_params`), the `inputs` sample-major (`batch x n_inputs`) and the batch size.
#[derive(Debug)]
pub struct Bound<'a, T> {
    /// The trainable parameters, `n_params` long.
    pub params: &'a [T],
    /// The inputs, sample-major: `inputs[b * n_inputs + i]` is feature `i` of sample `b`.
    pub inputs: &'a [T],
    /// Samples in the batch (at least 1 to run).
    pub batch: usize,
}

// By hand: a derive would ask `T: Copy` of the element type, not of the slices.
impl<T> Clone for Bound<'_, T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for Bound<'_, T> {}

impl<'a, T> Bound<'a, T> {
    /// Binds `params`, `inputs` and `batch` (checked by the engine that runs them, not here).
    pub fn new(params: &'a [T], inputs: &'a [T], batch: usize) -> Self {
        Bound {
            params,
            inputs,
            batch,
        }
    }
}

/// The angles of one gate application.
#[derive(Clone, Debug, PartialEq)]
pub enum GateAngles {
    /// The same angles for every sample (`len == gate.n_angles()`).
    Shared(Vec<f64>),
    /// Sample-major `batch x n_angles`: `values[b * n_angles + j]` is angle `j` of sample `b`.
    PerSample(Vec<f64>),
}

impl GateAngles {
    /// No angles (fixed gates).
    pub fn none() -> Self {
        GateAngles::Shared(Vec::new())
    }

    /// These angles with slot `slot` (of `n_angles` per sample) moved by `delta` for every
    /// sample: the one place a parameter-shift or finite-difference slot shift is applied.
    pub fn shift_slot(&mut self, slot: usize, delta: f64, n_angles: usize) {
        match self {
            GateAngles::Shared(v) => v[slot] += delta,
            GateAngles::PerSample(v) => v
                .iter_mut()
                .skip(slot)
                .step_by(n_angles)
                .for_each(|x| *x += delta),
        }
    }
}

/// A validated circuit on `n_qubits` wires.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawCircuit", into = "RawCircuit")]
pub struct Circuit {
    n_qubits: usize,
    n_params: usize,
    n_inputs: usize,
    ops: Vec<Op>,
}

#[derive(Serialize, Deserialize)]
struct RawCircuit {
    n_qubits: usize,
    n_params: usize,
    n_inputs: usize,
    ops: Vec<Op>,
}

impl TryFrom<RawCircuit> for Circuit {
    type Error = CircuitError;
    fn try_from(r: RawCircuit) -> Result<Self, CircuitError> {
        let mut c = Circuit::new(r.n_qubits)?;
        c.reserve_params(r.n_params);
        c.reserve_inputs(r.n_inputs);
        for op in r.ops {
            c.push(op.gate, &op.wires, &op.angles)?;
        }
        Ok(c)
    }
}

impl From<Circuit> for RawCircuit {
    fn from(c: Circuit) -> Self {
        RawCircuit {
            n_qubits: c.n_qubits,
            n_params: c.n_params,
            n_inputs: c.n_inputs,
            ops: c.ops,
        }
    }
}

/// Largest supported register (a 2^30 statevector is 16 GiB in f64 already).
pub const MAX_QUBITS: usize = 30;

impl Circuit {
    /// An empty circuit on `n_qubits` wires (1 ..= 30).
    pub fn new(n_qubits: usize) -> Result<Self, CircuitError> {
        if n_qubits == 0 {
            return Err(CircuitError::NoQubits);
        }
        if n_qubits > MAX_QUBITS {
            return Err(CircuitError::TooManyQubits { n_qubits });
        }
        Ok(Circuit {
            n_qubits,
            n_params: 0,
            n_inputs: 0,
            ops: Vec::new(),
        })
    }

    /// Qubits of the register.
    pub fn n_qubits(&self) -> usize {
        self.n_qubits
    }
    /// Number of trainable parameters (largest index used + 1, or more if reserved).
    pub fn n_params(&self) -> usize {
        self.n_params
    }
    /// Number of input features per sample.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }
    /// The gate ops, in application order.
    pub fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// Make `params` at least `n` long (for parameters no op uses yet).
    pub fn reserve_params(&mut self, n: usize) {
        self.n_params = self.n_params.max(n);
    }
    /// Make the input feature count at least `n`.
    pub fn reserve_inputs(&mut self, n: usize) {
        self.n_inputs = self.n_inputs.max(n);
    }
    /// A fresh parameter index (`n_params` grows by one).
    pub fn new_param(&mut self) -> Angle {
        self.n_params += 1;
        Angle::Param(self.n_params - 1)
    }

    /// Append an op after checking wires and angles.
    pub fn push(
        &mut self,
        gate: Gate,
        wires: &[usize],
        angles: &[Angle],
    ) -> Result<&mut Self, CircuitError> {
        let op = self.ops.len();
        check_op_shape(op, gate, wires, self.n_qubits, angles.len())?;
        for (slot, a) in angles.iter().enumerate() {
            match *a {
                Angle::Const(v) if !v.is_finite() => {
                    return Err(CircuitError::NonFiniteAngle { op, slot, value: v });
                }
                Angle::Param(k) => self.n_params = self.n_params.max(k + 1),
                Angle::Input(i) => self.n_inputs = self.n_inputs.max(i + 1),
                Angle::Const(_) => {}
            }
        }
        self.ops.push(Op {
            gate,
            wires: wires.to_vec(),
            angles: angles.to_vec(),
        });
        Ok(self)
    }

    /// Append a gate without angles.
    pub fn fixed(&mut self, gate: Gate, wires: &[usize]) -> Result<&mut Self, CircuitError> {
        self.push(gate, wires, &[])
    }
    /// Append a one-angle gate.
    pub fn rot(
        &mut self,
        gate: Gate,
        wires: &[usize],
        angle: Angle,
    ) -> Result<&mut Self, CircuitError> {
        self.push(gate, wires, &[angle])
    }

    /// Append every op of `other` (same register size).
    pub fn extend(&mut self, other: &Circuit) -> Result<&mut Self, CircuitError> {
        for op in &other.ops {
            self.push(op.gate, &op.wires, &op.angles)?;
        }
        self.reserve_params(other.n_params);
        self.reserve_inputs(other.n_inputs);
        Ok(self)
    }

    /// Check a batch's parameter and input slices against this circuit.
    pub fn check_args<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        batch: usize,
    ) -> Result<(), CircuitError> {
        if batch == 0 {
            return Err(CircuitError::EmptyBatch);
        }
        if params.len() != self.n_params {
            return Err(CircuitError::ParamCount {
                expected: self.n_params,
                got: params.len(),
            });
        }
        if let Some((index, v)) = params.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CircuitError::NonFiniteParam {
                index,
                value: Scalar::to_f64(*v),
            });
        }
        let expected = batch * self.n_inputs;
        if inputs.len() != expected {
            return Err(CircuitError::InputShape {
                n_inputs: self.n_inputs,
                expected,
                got: inputs.len(),
            });
        }
        Ok(())
    }

    /// The same circuit with every angle replaced by its value for one sample
    /// (`inputs` of length `n_inputs`): what the QASM exporter writes.
    pub fn bind(&self, params: &[f64], inputs: &[f64]) -> Result<Circuit, CircuitError> {
        self.check_args(params, inputs, 1)?;
        let mut c = Circuit::new(self.n_qubits)?;
        for op in &self.ops {
            let a: Vec<Angle> = match op.resolve(params, inputs, self.n_inputs, 1) {
                GateAngles::Shared(v) | GateAngles::PerSample(v) => {
                    v.into_iter().map(Angle::Const).collect()
                }
            };
            c.push(op.gate, &op.wires, &a)?;
        }
        Ok(c)
    }

    /// Where each trainable parameter is used: `(op index, angle slot)` pairs per parameter.
    pub fn param_uses(&self) -> Vec<Vec<(usize, usize)>> {
        let mut uses = vec![Vec::new(); self.n_params];
        for (i, op) in self.ops.iter().enumerate() {
            for (s, a) in op.angles.iter().enumerate() {
                if let Angle::Param(k) = a {
                    uses[*k].push((i, s));
                }
            }
        }
        uses
    }
}

/// The shape checks of op `op` (`gate` on `wires` of an `n_qubits` register, with `n_angles`
/// angles), shared by circuits, fused blocks and the tape's gate ops so that they report the
/// same errors: the wire count, each wire in range and distinct, the angle count.
pub(crate) fn check_op_shape(
    op: usize,
    gate: Gate,
    wires: &[usize],
    n_qubits: usize,
    n_angles: usize,
) -> Result<(), CircuitError> {
    if wires.len() != gate.arity() {
        return Err(CircuitError::WrongWireCount {
            op,
            gate: gate.name(),
            expected: gate.arity(),
            got: wires.len(),
        });
    }
    for (i, &w) in wires.iter().enumerate() {
        if w >= n_qubits {
            return Err(CircuitError::WireOutOfRange {
                op,
                wire: w,
                n_qubits,
            });
        }
        if wires[..i].contains(&w) {
            return Err(CircuitError::DuplicateWire { op, wire: w });
        }
    }
    if n_angles != gate.n_angles() {
        return Err(CircuitError::WrongAngleCount {
            op,
            gate: gate.name(),
            expected: gate.n_angles(),
            got: n_angles,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn push_validates() {
        let mut c = Circuit::new(2).unwrap();
        assert_eq!(
            c.fixed(Gate::Cx, &[0]).unwrap_err(),
            CircuitError::WrongWireCount {
                op: 0,
                gate: "cx",
                expected: 2,
                got: 1
            }
        );
        assert_eq!(
            c.fixed(Gate::H, &[2]).unwrap_err(),
            CircuitError::WireOutOfRange {
                op: 0,
                wire: 2,
                n_qubits: 2
            }
        );
        assert!(matches!(
            c.fixed(Gate::Cz, &[1, 1]),
            Err(CircuitError::DuplicateWire { .. })
        ));
        assert!(matches!(
            c.rot(Gate::Rx, &[0], Angle::Const(f64::NAN)),
            Err(CircuitError::NonFiniteAngle { op: 0, slot: 0, .. })
        ));
        c.rot(Gate::Rx, &[0], Angle::Param(3)).unwrap();
        c.rot(Gate::Ry, &[1], Angle::Input(1)).unwrap();
        assert_eq!((c.n_params(), c.n_inputs()), (4, 2));
        let json = serde_json::to_string(&c).unwrap();
        let back: Circuit = serde_json::from_str(&json).unwrap();
        assert_eq!(back, c);
        assert!(c.check_args(&[0.0f64; 3], &[0.0; 2], 1).is_err());
        assert!(c.check_args(&[0.0f64; 4], &[0.0; 4], 2).is_ok());
    }
}
