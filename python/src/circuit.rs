//! Circuits for Python ([`PyCircuit`], `qsac.Circuit`): built from the JSON circuit format,
//! from OpenQASM 2, from the templates or from a list of ops (`from_ops`, what
//! `qsac.CircuitBuilder` writes); expectations and gradients on batched numpy arrays
//! in float32 or float64, with the GIL released while the simulator runs.
//!
//! # What is computed
//! - `expectations(params, inputs)`: `z[b, q] = <Z_q>_b`, shape `(batch, n_qubits)`.
//! - `gradient(params, inputs, cotangent)`: the vector-Jacobian product of that readout, the
//!   gradient of `L = Σ_b Σ_q cotangent[b, q] z[b, q]`: `dL/dparams` `(n_params,)` (summed over
//!   the batch, since the parameters are shared) and `dL/dinputs` `(batch, n_inputs)`.
//!   `adjoint` is one forward and one backward sweep ([`FusedCircuit::vjp_z`]);
//!   `parameter-shift` and `finite-diff` differentiate each `<Z_q>` on its own and contract
//!   with the cotangent (`n_qubits` times their cost: they are the checks, not the fast path).
//! - `observable_gradient(params, inputs)`: per-sample values and gradients of the circuit's
//!   observable (the file's `observable`, or `Σ_q Z_q` when there is none): what
//!   `qsac circuit eval` prints for batch 1.
//!
//! Finite differences always run in float64 (in float32 the rounding error of the step
//! dominates the result); the other methods compute in the arguments' dtype.

use numpy::PyArrayDyn;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use qsac_autodiff::Scalar;
use qsac_circuits::engines::fused::FusedCircuit;
use qsac_circuits::grad::finite_diff;
use qsac_circuits::io::json::{self, CircuitFile};
use qsac_circuits::ir::templates::Entangler;
use qsac_circuits::{
    Angle, Circuit, CircuitError, Engine, ExpectationGradient, ForwardMemory, Observable,
    Parallelism, Wanted, io::qasm, ir::templates,
};

use crate::arrays::{self, Dim, Dtype, common_dtype, to_numpy};

/// Runs `$body` with the type alias `$t` bound to `f32` or `f64` as `$dt` says.
macro_rules! dispatch {
    ($dt:expr, $t:ident => $body:expr) => {
        match $dt {
            Dtype::F32 => {
                type $t = f32;
                $body
            }
            Dtype::F64 => {
                type $t = f64;
                $body
            }
        }
    };
}

/// One op of `Circuit.from_ops`: `(gate name, wires, [(angle kind, value)])`.
type OpSpec = (String, Vec<usize>, Vec<(String, f64)>);

fn circuit_err(e: CircuitError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A gradient method by its CLI name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Method {
    Adjoint,
    ParameterShift,
    FiniteDiff,
}

impl Method {
    fn parse(s: &str) -> PyResult<Self> {
        match s {
            "adjoint" => Ok(Method::Adjoint),
            "parameter-shift" => Ok(Method::ParameterShift),
            "finite-diff" => Ok(Method::FiniteDiff),
            other => Err(PyValueError::new_err(format!(
                "method: `{other}` is not one of \"adjoint\", \"parameter-shift\", \"finite-diff\""
            ))),
        }
    }
}

fn par(parallel: bool) -> Parallelism {
    if parallel {
        Parallelism::AUTO
    } else {
        Parallelism::Serial
    }
}

/// The forward memory kept by `Circuit.forward` (the compiled engine's final states) for one
/// later `Circuit.gradient(..., states=...)` (adjoint only): the backward sweep then starts
/// without simulating again. Single use: the sweep consumes them.
#[pyclass(module = "qsac._native")]
pub struct CircuitStates {
    memory: Option<ForwardMemory>,
    /// The float dtype of the forward that kept them.
    dtype: Dtype,
    /// Address of the circuit that made them (states of another circuit are refused).
    owner: usize,
    batch: usize,
}

#[pymethods]
impl CircuitStates {
    /// Whether the states are still there (not yet consumed by a gradient).
    #[getter]
    fn available(&self) -> bool {
        self.memory.is_some()
    }

    /// The batch size the states were computed for.
    #[getter]
    fn batch(&self) -> usize {
        self.batch
    }
}

/// The parameters, inputs (sample-major) and batch size of one call.
struct Args<T> {
    params: Vec<T>,
    inputs: Vec<T>,
    batch: usize,
}

/// A circuit with its default parameter values and optional observable, compiled once into
/// the fused simulator.
#[pyclass(name = "Circuit", module = "qsac", frozen)]
pub struct PyCircuit {
    circuit: Circuit,
    fused: FusedCircuit,
    /// The values `params=None` stands for: the file's `params`, the QASM angles made
    /// trainable, or zeros for a template.
    params: Vec<f64>,
    observable: Option<Observable>,
}

impl PyCircuit {
    fn build(circuit: Circuit, params: Vec<f64>, observable: Option<Observable>) -> Self {
        let fused = FusedCircuit::new(&circuit);
        Self {
            circuit,
            fused,
            params,
            observable,
        }
    }

    fn id(&self) -> usize {
        self as *const Self as usize
    }

    /// Reads `params` and `inputs` as `T`, checking their shapes against the circuit.
    fn args<T: Scalar + numpy::Element>(
        &self,
        params: Option<&Bound<'_, PyAny>>,
        inputs: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Args<T>> {
        let (np, ni) = (self.circuit.n_params(), self.circuit.n_inputs());
        let params = match params {
            None => self.params.iter().map(|&v| T::from_f64(v)).collect(),
            Some(p) => {
                let p = arrays::read::<T>("params", p)?;
                arrays::check_shape("params", &p.shape, &[Dim::Is(np)])?;
                p.data
            }
        };
        let (inputs, batch) = match inputs {
            None if ni == 0 => (Vec::new(), 1),
            None => {
                return Err(PyValueError::new_err(format!(
                    "inputs: this circuit reads {ni} input feature(s): pass an array of shape (batch, {ni})"
                )));
            }
            Some(x) => {
                let x = arrays::read::<T>("inputs", x)?;
                arrays::check_shape("inputs", &x.shape, &[Dim::Any("batch"), Dim::Is(ni)])?;
                if x.shape[0] == 0 {
                    return Err(PyValueError::new_err(format!(
                        "inputs: expected shape (batch, {ni}) with batch >= 1, got (0, {ni})"
                    )));
                }
                (x.data, x.shape[0])
            }
        };
        self.circuit
            .check_args(&params, &inputs, batch)
            .map_err(circuit_err)?;
        Ok(Args {
            params,
            inputs,
            batch,
        })
    }

    /// Reads the cotangent `(batch, n_qubits)`, ones when `None`.
    fn cotangent<T: Scalar + numpy::Element>(
        &self,
        cot: Option<&Bound<'_, PyAny>>,
        batch: usize,
    ) -> PyResult<Vec<T>> {
        let n = self.circuit.n_qubits();
        match cot {
            None => Ok(vec![T::one(); batch * n]),
            Some(c) => {
                let c = arrays::read::<T>("cotangent", c)?;
                arrays::check_shape("cotangent", &c.shape, &[Dim::Is(batch), Dim::Is(n)])?;
                Ok(c.data)
            }
        }
    }

    fn target(&self) -> Observable {
        self.observable
            .clone()
            .unwrap_or_else(|| Observable::sum_z(self.circuit.n_qubits()))
    }

    /// Per-sample values and gradients of `obs` by `method` (finite differences in f64).
    fn per_sample<T: Scalar>(
        &self,
        obs: &Observable,
        a: &Args<T>,
        method: Method,
        step: f64,
        parallel: Parallelism,
    ) -> Result<ExpectationGradient<T>, CircuitError> {
        let engine = &self.fused;
        let args = qsac_circuits::Bound::new(&a.params[..], &a.inputs[..], a.batch);
        match method {
            Method::Adjoint => Engine::<T>::adjoint_gradient(engine, obs, args, parallel),
            Method::ParameterShift => Engine::<T>::shift_gradient(engine, obs, args, parallel),
            Method::FiniteDiff => {
                let p: Vec<f64> = a.params.iter().map(|&v| Scalar::to_f64(v)).collect();
                let x: Vec<f64> = a.inputs.iter().map(|&v| Scalar::to_f64(v)).collect();
                let args = qsac_circuits::Bound::new(&p[..], &x[..], a.batch);
                let g = Engine::<f64>::finite_diff_gradient(engine, obs, args, step, parallel)?;
                let back = |v: Vec<f64>| v.into_iter().map(T::from_f64).collect();
                Ok(ExpectationGradient {
                    values: back(g.values),
                    d_params: back(g.d_params),
                    d_inputs: back(g.d_inputs),
                })
            }
        }
    }

    /// The VJP `(d_params, d_inputs)` of the `<Z_q>` readout by a checking method: each
    /// `<Z_q>` differentiated per sample, contracted with its cotangent column.
    fn vjp_by_columns<T: Scalar>(
        &self,
        a: &Args<T>,
        g: &[T],
        method: Method,
        step: f64,
    ) -> Result<(Vec<T>, Vec<T>), CircuitError> {
        let (n, np, ni) = (
            self.circuit.n_qubits(),
            self.circuit.n_params(),
            self.circuit.n_inputs(),
        );
        let mut dp = vec![T::zero(); np];
        let mut dx = vec![T::zero(); a.batch * ni];
        for q in 0..n {
            let col: Vec<T> = (0..a.batch).map(|b| g[b * n + q]).collect();
            if col.iter().all(|v| *v == T::zero()) {
                continue;
            }
            let eg = self.per_sample(&Observable::z(q), a, method, step, Parallelism::Serial)?;
            for (b, &w) in col.iter().enumerate() {
                for (acc, &d) in dp.iter_mut().zip(&eg.d_params[b * np..(b + 1) * np]) {
                    *acc += w * d;
                }
                let row = b * ni..(b + 1) * ni;
                for (acc, &d) in dx[row.clone()].iter_mut().zip(&eg.d_inputs[row]) {
                    *acc += w * d;
                }
            }
        }
        Ok((dp, dx))
    }
}

/// The step of finite differences (`None`: the library default, 1e-5 in float64).
fn fd_step(step: Option<f64>) -> PyResult<f64> {
    let h = step.unwrap_or(finite_diff::DEFAULT_STEP);
    if h.is_finite() && h > 0.0 {
        Ok(h)
    } else {
        Err(PyValueError::new_err(format!(
            "step must be a finite positive number, got {h}"
        )))
    }
}

#[pymethods]
impl PyCircuit {
    /// A circuit from the JSON circuit format (`qsac circuit eval`'s files); its `params`
    /// become the defaults, its `observable` the target of `observable_gradient`.
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let f = json::parse(text).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self::build(f.circuit, f.params, f.observable))
    }

    /// A circuit from OpenQASM 2.0 (the subset `qsac circuit qasm` writes). With `trainable`,
    /// every angle becomes a parameter of its own, its value the default; otherwise the angles
    /// are constants and the circuit has no parameters.
    #[staticmethod]
    #[pyo3(signature = (text, trainable = false))]
    fn from_qasm(text: &str, trainable: bool) -> PyResult<Self> {
        let c = qasm::import(text).map_err(|e| PyValueError::new_err(e.to_string()))?;
        if !trainable {
            return Ok(Self::build(c, Vec::new(), None));
        }
        let mut t = Circuit::new(c.n_qubits()).map_err(circuit_err)?;
        let mut values = Vec::new();
        for op in c.ops() {
            let angles: Vec<Angle> = op
                .angles
                .iter()
                .map(|a| match *a {
                    Angle::Const(v) => {
                        values.push(v);
                        t.new_param()
                    }
                    other => other,
                })
                .collect();
            t.push(op.gate, &op.wires, &angles).map_err(circuit_err)?;
        }
        Ok(Self::build(t, values, None))
    }

    /// A circuit from a list of ops, the way to a custom ansatz with input encodings (the JSON
    /// format has no input angles); `qsac.CircuitBuilder` writes this list. Each op is
    /// `(gate, wires, angles)`: `gate` a name of the JSON format ("rx", "cx", "u3", ...),
    /// `wires` its qubits, `angles` one `(kind, value)` per angle of the gate, `kind`
    /// "param" (value: the index into `params`), "input" (the index of the input feature)
    /// or "const" (the angle in radians). `params` are the defaults (length `n_params`;
    /// default zeros).
    #[staticmethod]
    #[pyo3(signature = (qubits, ops, params = None))]
    fn from_ops(qubits: usize, ops: Vec<OpSpec>, params: Option<Vec<f64>>) -> PyResult<Self> {
        let mut c = Circuit::new(qubits).map_err(circuit_err)?;
        for (k, (name, wires, angles)) in ops.iter().enumerate() {
            let gate = qsac_circuits::Gate::from_name(name)
                .ok_or_else(|| PyValueError::new_err(format!("op {k}: unknown gate {name:?}")))?;
            let index = |what: &str, v: f64| {
                if v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
                    Ok(v as usize)
                } else {
                    Err(PyValueError::new_err(format!(
                        "op {k} ({name}): {what} index must be a non-negative integer, got {v}"
                    )))
                }
            };
            let angles = angles
                .iter()
                .map(|(kind, v)| match kind.as_str() {
                    "param" => index("param", *v).map(Angle::Param),
                    "input" => index("input", *v).map(Angle::Input),
                    "const" => Ok(Angle::Const(*v)),
                    other => Err(PyValueError::new_err(format!(
                        "op {k} ({name}): angle kind must be \"param\", \"input\" or \
                         \"const\", not {other:?}"
                    ))),
                })
                .collect::<PyResult<Vec<_>>>()?;
            c.push(gate, wires, &angles)
                .map_err(|e| PyValueError::new_err(format!("op {k} ({name}): {e}")))?;
        }
        // Parameters made but not (yet) used by an op still count, as in the Rust builder.
        if let Some(p) = &params {
            c.reserve_params(p.len());
        }
        let params = params.unwrap_or_else(|| vec![0.0; c.n_params()]);
        if params.len() != c.n_params() {
            return Err(PyValueError::new_err(format!(
                "params: the ops use {} parameters, got {} values",
                c.n_params(),
                params.len()
            )));
        }
        if let Some((i, v)) = params.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "params[{i}] = {v} is not finite"
            )));
        }
        Ok(Self::build(c, params, None))
    }

    /// The paper's data re-uploading ansatz (`qsac_circuits::ir::templates::reuploading`):
    /// `qubits` inputs, `3 qubits (layers - 1) + 2 qubits` parameters (defaults zero).
    /// `entangler` is the CNOT pattern of every layer: "ring" (the paper's), "linear" or
    /// "all-to-all".
    #[staticmethod]
    #[pyo3(signature = (qubits, layers, encode_last = true, entangler = "ring"))]
    fn reuploading(
        qubits: usize,
        layers: usize,
        encode_last: bool,
        entangler: &str,
    ) -> PyResult<Self> {
        check_template(qubits, layers)?;
        let entangler = match entangler {
            "ring" => Entangler::Ring,
            "linear" => Entangler::Linear,
            "all-to-all" => Entangler::AllToAll,
            other => {
                return Err(PyValueError::new_err(format!(
                    "entangler must be \"ring\", \"linear\" or \"all-to-all\", not {other:?}"
                )));
            }
        };
        let c = templates::reuploading_with(qubits, layers, entangler, encode_last);
        let p = vec![0.0; c.n_params()];
        Ok(Self::build(c, p, None))
    }

    /// PennyLane's strongly entangling layers (`templates::strongly_entangling_layers`).
    #[staticmethod]
    fn strongly_entangling(qubits: usize, layers: usize) -> PyResult<Self> {
        check_template(qubits, layers)?;
        let c = templates::strongly_entangling_layers(qubits, layers);
        let p = vec![0.0; c.n_params()];
        Ok(Self::build(c, p, None))
    }

    /// Number of qubits (wires).
    #[getter]
    fn n_qubits(&self) -> usize {
        self.circuit.n_qubits()
    }

    /// Number of trainable parameters (the length of `params`).
    #[getter]
    fn n_params(&self) -> usize {
        self.circuit.n_params()
    }

    /// Number of input features per sample (the width of `inputs`).
    #[getter]
    fn n_inputs(&self) -> usize {
        self.circuit.n_inputs()
    }

    /// Number of ops (gates and channels).
    #[getter]
    fn n_ops(&self) -> usize {
        self.circuit.ops().len()
    }

    /// The default parameter values (a float64 copy).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
        to_numpy(py, self.params.clone(), &[self.params.len()])
    }

    /// Whether the circuit carries an observable (from its JSON file).
    #[getter]
    fn has_observable(&self) -> bool {
        self.observable.is_some()
    }

    /// `Circuit(n_qubits=..., n_params=..., n_inputs=..., n_ops=...)`.
    fn __repr__(&self) -> String {
        format!(
            "Circuit(n_qubits={}, n_params={}, n_inputs={}, n_ops={})",
            self.circuit.n_qubits(),
            self.circuit.n_params(),
            self.circuit.n_inputs(),
            self.circuit.ops().len()
        )
    }

    /// The circuit in the JSON format (circuits without inputs only: the format has none).
    fn to_json(&self) -> PyResult<String> {
        let f = CircuitFile {
            circuit: self.circuit.clone(),
            params: self.params.clone(),
            observable: self.observable.clone(),
        };
        json::to_json(&f).map_err(|e| PyValueError::new_err(e.to_string()))
    }

    /// OpenQASM 2.0 with the angles bound to `params` (default: the defaults) and one
    /// sample's `inputs` (`(n_inputs,)`).
    #[pyo3(signature = (params = None, inputs = None))]
    fn to_qasm(&self, params: Option<Vec<f64>>, inputs: Option<Vec<f64>>) -> PyResult<String> {
        let p = params.unwrap_or_else(|| self.params.clone());
        let x = inputs.unwrap_or_default();
        qasm::export(&self.circuit, &p, &x).map_err(circuit_err)
    }

    /// `<Z_q>` of every sample and qubit, `(batch, n_qubits)`, in the arguments' dtype.
    /// `params` `(n_params,)` (None: the defaults), `inputs` `(batch, n_inputs)` (None for a
    /// circuit without inputs: batch 1). `parallel`: rayon over batch chunks.
    #[pyo3(signature = (params = None, inputs = None, *, parallel = false))]
    fn expectations<'py>(
        &self,
        py: Python<'py>,
        params: Option<&Bound<'py, PyAny>>,
        inputs: Option<&Bound<'py, PyAny>>,
        parallel: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dt = common_dtype(&[("params", params), ("inputs", inputs)])?;
        dispatch!(dt, T => {
            let a = self.args::<T>(params, inputs)?;
            let z = py
                .detach(|| self.fused.z_expectations(&a.params, &a.inputs, a.batch, par(parallel)))
                .map_err(circuit_err)?;
            Ok(to_numpy(py, z, &[a.batch, self.circuit.n_qubits()])?.into_any())
        })
    }

    /// [`expectations`](Self::expectations) that also returns the final states for one
    /// `gradient(..., states=...)` with the same arguments: `(z, states)`.
    #[pyo3(signature = (params = None, inputs = None, *, parallel = false))]
    fn forward<'py>(
        &self,
        py: Python<'py>,
        params: Option<&Bound<'py, PyAny>>,
        inputs: Option<&Bound<'py, PyAny>>,
        parallel: bool,
    ) -> PyResult<(Bound<'py, PyAny>, CircuitStates)> {
        let dt = common_dtype(&[("params", params), ("inputs", inputs)])?;
        dispatch!(dt, T => {
            let a = self.args::<T>(params, inputs)?;
            let args = qsac_circuits::Bound::new(&a.params[..], &a.inputs[..], a.batch);
            let (z, memory) = py
                .detach(|| Engine::<T>::z_expectations_keep(&self.fused, args, par(parallel)))
                .map_err(circuit_err)?;
            let states = CircuitStates {
                memory: Some(memory),
                dtype: dt,
                owner: self.id(),
                batch: a.batch,
            };
            let z = to_numpy(py, z, &[a.batch, self.circuit.n_qubits()])?.into_any();
            Ok((z, states))
        })
    }

    /// The circuit's observable per sample, `(batch,)` (`Σ_q Z_q` without one).
    #[pyo3(signature = (params = None, inputs = None, *, parallel = false))]
    fn expectation<'py>(
        &self,
        py: Python<'py>,
        params: Option<&Bound<'py, PyAny>>,
        inputs: Option<&Bound<'py, PyAny>>,
        parallel: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let dt = common_dtype(&[("params", params), ("inputs", inputs)])?;
        let obs = self.target();
        dispatch!(dt, T => {
            let a = self.args::<T>(params, inputs)?;
            let v = py
                .detach(|| -> Result<Vec<T>, CircuitError> {
                    let s = self.fused.forward(&a.params, &a.inputs, a.batch, par(parallel))?;
                    obs.validate(self.circuit.n_qubits())?;
                    Ok(obs.expectation(&s))
                })
                .map_err(circuit_err)?;
            Ok(to_numpy(py, v, &[a.batch])?.into_any())
        })
    }

    /// The VJP of the `<Z_q>` readout: `(d_params (n_params,), d_inputs (batch, n_inputs))`,
    /// the gradient of `Σ_b Σ_q cotangent[b, q] <Z_q>_b` (`cotangent` None: ones).
    /// `method`: "adjoint" (default), "parameter-shift" or "finite-diff" (`step`, float64).
    /// `states` (adjoint only): from `forward` with the same arguments, to skip the forward.
    #[pyo3(signature = (params = None, inputs = None, cotangent = None, *, method = "adjoint", states = None, step = None, parallel = false))]
    #[allow(clippy::too_many_arguments)]
    fn gradient<'py>(
        &self,
        py: Python<'py>,
        params: Option<&Bound<'py, PyAny>>,
        inputs: Option<&Bound<'py, PyAny>>,
        cotangent: Option<&Bound<'py, PyAny>>,
        method: &str,
        states: Option<PyRefMut<'py, CircuitStates>>,
        step: Option<f64>,
        parallel: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let method = Method::parse(method)?;
        let h = fd_step(step)?;
        let dt = common_dtype(&[
            ("params", params),
            ("inputs", inputs),
            ("cotangent", cotangent),
        ])?;
        let (np, ni) = (self.circuit.n_params(), self.circuit.n_inputs());
        dispatch!(dt, T => {
            let a = self.args::<T>(params, inputs)?;
            let g = self.cotangent::<T>(cotangent, a.batch)?;
            let kept = match states {
                None => None,
                Some(mut s) => {
                    if method != Method::Adjoint {
                        return Err(PyValueError::new_err(
                            "states: only the adjoint method starts from kept states",
                        ));
                    }
                    if s.owner != self.id() {
                        return Err(PyValueError::new_err(
                            "states: they were made by another circuit's forward",
                        ));
                    }
                    if s.batch != a.batch {
                        return Err(PyValueError::new_err(format!(
                            "states: made for batch {}, this call has batch {}",
                            s.batch, a.batch
                        )));
                    }
                    if s.dtype != dt {
                        return Err(PyTypeError::new_err(format!(
                            "states: made in the other float dtype ({}), this call is {}",
                            s.dtype.name(),
                            dt.name()
                        )));
                    }
                    Some(s.memory.take().ok_or_else(|| {
                        PyRuntimeError::new_err(
                            "states: already consumed by an earlier gradient (they are single use)",
                        )
                    })?)
                }
            };
            let (dp, dx) = py
                .detach(|| -> Result<(Vec<T>, Vec<T>), CircuitError> {
                    match (method, kept) {
                        (Method::Adjoint, memory) => {
                            let args =
                                qsac_circuits::Bound::new(&a.params[..], &a.inputs[..], a.batch);
                            let memory = memory.unwrap_or_default();
                            let v = Engine::<T>::vjp_z_kept(
                                &self.fused, args, &g, memory, Wanted::All, par(parallel),
                            )?;
                            Ok((v.d_params, v.d_inputs))
                        }
                        (m, _) => self.vjp_by_columns(&a, &g, m, h),
                    }
                })
                .map_err(circuit_err)?;
            Ok((
                to_numpy(py, dp, &[np])?.into_any(),
                to_numpy(py, dx, &[a.batch, ni])?.into_any(),
            ))
        })
    }

    /// Per-sample values and gradients of the circuit's observable (`Σ_q Z_q` without one):
    /// `(values (batch,), d_params (batch, n_params), d_inputs (batch, n_inputs))`. For a
    /// circuit without inputs and `params=None` this is `qsac circuit eval FILE --method M`.
    #[pyo3(signature = (params = None, inputs = None, *, method = "adjoint", step = None, parallel = false))]
    fn observable_gradient<'py>(
        &self,
        py: Python<'py>,
        params: Option<&Bound<'py, PyAny>>,
        inputs: Option<&Bound<'py, PyAny>>,
        method: &str,
        step: Option<f64>,
        parallel: bool,
    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>)> {
        let method = Method::parse(method)?;
        let h = fd_step(step)?;
        let dt = common_dtype(&[("params", params), ("inputs", inputs)])?;
        let (np, ni) = (self.circuit.n_params(), self.circuit.n_inputs());
        let obs = self.target();
        dispatch!(dt, T => {
            let a = self.args::<T>(params, inputs)?;
            let eg = py
                .detach(|| self.per_sample(&obs, &a, method, h, par(parallel)))
                .map_err(circuit_err)?;
            Ok((
                to_numpy(py, eg.values, &[a.batch])?.into_any(),
                to_numpy(py, eg.d_params, &[a.batch, np])?.into_any(),
                to_numpy(py, eg.d_inputs, &[a.batch, ni])?.into_any(),
            ))
        })
    }
}

fn check_template(qubits: usize, layers: usize) -> PyResult<()> {
    if !(1..=qsac_circuits::ir::circuit::MAX_QUBITS).contains(&qubits) {
        return Err(PyValueError::new_err(format!(
            "qubits must be in 1..={}, got {qubits}",
            qsac_circuits::ir::circuit::MAX_QUBITS
        )));
    }
    if layers == 0 {
        return Err(PyValueError::new_err("layers must be at least 1"));
    }
    Ok(())
}
