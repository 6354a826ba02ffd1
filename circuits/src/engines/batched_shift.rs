//! Parameter shift and finite differences with every shifted circuit a row of one batch on the
//! compiled engine, instead of one circuit run after another.
//!
//! The circuits of both methods differ from the unshifted one only in angles. So the circuit
//! is *lifted* once: every non-constant angle slot (in op order) reads its own input feature.
//! A row of the lifted circuit's batch is then one sample's angles with one slot shifted (or,
//! for finite differences, every slot of one parameter or input), and one compiled circuit
//! evaluates them all, with the SIMD lanes full even at batch 1. The rows run in calls of at
//! most [`ROW_BYTES`] of state each, so memory stays bounded for large circuits.
//!
//! Angles are formed in `f64` and the lifted circuit runs in `f64` whatever `T` is, as the
//! per-gate parameter shift of [`crate::engines::reference::shift`] (the tests' oracle) shifts resolved
//! `f64` angles; the sums run in `f64` too, and results are rounded to `T` at the end. The sums run in the oracle's order
//! (slot by slot, term by term), so the two differ only by the engines' rounding.

use crate::engines::fused::FusedCircuit;
use crate::grad::ExpectationGradient;
use crate::ir::circuit::{Angle, Circuit};
use crate::ir::error::CircuitError;
use crate::ir::observable::Observable;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;

/// The most state bytes one call of the lifted circuit holds (`rows * 2^n * 16`).
pub const ROW_BYTES: usize = 64 << 20;

/// `circ` with every non-constant angle slot reading its own input, and where each came from.
struct Lifted {
    engine: FusedCircuit,
    /// Per lifted input: the original slot's source (`Param` or `Input`, never `Const`).
    sources: Vec<Angle>,
    /// Per lifted input: `(op, slot)` of the original circuit.
    slots: Vec<(usize, usize)>,
    n_qubits: usize,
}

impl Lifted {
    fn new(circ: &Circuit) -> Result<Self, CircuitError> {
        let mut lifted = Circuit::new(circ.n_qubits())?;
        let (mut sources, mut slots) = (Vec::new(), Vec::new());
        for (j, op) in circ.ops().iter().enumerate() {
            let angles: Vec<Angle> = op
                .angles
                .iter()
                .enumerate()
                .map(|(slot, &a)| match a {
                    Angle::Const(_) => a,
                    Angle::Param(_) | Angle::Input(_) => {
                        sources.push(a);
                        slots.push((j, slot));
                        Angle::Input(sources.len() - 1)
                    }
                })
                .collect();
            lifted.push(op.gate, &op.wires, &angles)?;
        }
        lifted.reserve_inputs(sources.len());
        Ok(Self {
            engine: FusedCircuit::new(&lifted),
            sources,
            slots,
            n_qubits: circ.n_qubits(),
        })
    }

    /// Sample `b`'s angles, one per lifted input.
    fn base_row<T: Scalar>(&self, params: &[T], inputs: &[T], ni: usize, b: usize) -> Vec<f64> {
        self.sources
            .iter()
            .map(|a| match *a {
                Angle::Param(k) => params[k].to_f64(),
                Angle::Input(i) => inputs[b * ni + i].to_f64(),
                Angle::Const(v) => v,
            })
            .collect()
    }

    /// `<O>` of `n_rows` rows, `fill(r, row)` writing row `r`'s angles: in calls of at most
    /// [`ROW_BYTES`] of state, in row order.
    fn expectations(
        &self,
        obs: &Observable,
        n_rows: usize,
        call_bytes: usize,
        mut fill: impl FnMut(usize, &mut [f64]),
    ) -> Result<Vec<f64>, CircuitError> {
        let s = self.sources.len();
        let row_bytes = 16usize << self.n_qubits;
        let per_call = (call_bytes / row_bytes).clamp(1, n_rows.max(1));
        let mut out = Vec::with_capacity(n_rows);
        let mut rows = vec![0.0; per_call * s];
        for start in (0..n_rows).step_by(per_call) {
            let n = per_call.min(n_rows - start);
            for (r, row) in rows[..n * s].chunks_mut(s.max(1)).enumerate().take(n) {
                fill(start + r, row);
            }
            let psi = self
                .engine
                .forward(&[], &rows[..n * s], n, Parallelism::AUTO)?;
            out.extend(obs.expectation(&psi));
        }
        Ok(out)
    }
}

/// `<O>` per sample and its gradient by exact parameter shift, every shifted circuit a row of
/// one batch: per sample, the unshifted row, then for every slot and shift-rule term its
/// `+s` and `-s` rows.
pub fn shift_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
) -> Result<ExpectationGradient<T>, CircuitError> {
    shift_gradient_in_calls(circ, obs, params, inputs, batch, ROW_BYTES)
}

/// [`shift_gradient`] with at most `call_bytes` of state per call (the tests cross call
/// boundaries with small values).
pub(crate) fn shift_gradient_in_calls<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    call_bytes: usize,
) -> Result<ExpectationGradient<T>, CircuitError> {
    circ.check_args(params, inputs, batch)?;
    obs.validate(circ.n_qubits())?;
    let lifted = Lifted::new(circ)?;
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    // Per row of a sample: `None` for the unshifted one, else (lifted input, shift).
    let mut shifts: Vec<Option<(usize, f64)>> = vec![None];
    for (k, &(j, slot)) in lifted.slots.iter().enumerate() {
        for &(_, s) in circ.ops()[j].gate.shift_rule(slot).terms {
            shifts.push(Some((k, s)));
            shifts.push(Some((k, -s)));
        }
    }
    let per_sample = shifts.len();
    let bases: Vec<Vec<f64>> = (0..batch)
        .map(|b| lifted.base_row(params, inputs, ni, b))
        .collect();
    let e = lifted.expectations(obs, batch * per_sample, call_bytes, |r, row| {
        row.copy_from_slice(&bases[r / per_sample]);
        if let Some((k, s)) = shifts[r % per_sample] {
            row[k] += s;
        }
    })?;
    let mut values = Vec::with_capacity(batch);
    let mut d_params = vec![0.0; batch * np];
    let mut d_inputs = vec![0.0; batch * ni];
    for b in 0..batch {
        let e = &e[b * per_sample..(b + 1) * per_sample];
        values.push(e[0]);
        let mut row = 1;
        for (k, &(j, slot)) in lifted.slots.iter().enumerate() {
            let (target, stride, offset) = match lifted.sources[k] {
                Angle::Param(p) => (&mut d_params, np, p),
                Angle::Input(i) => (&mut d_inputs, ni, i),
                Angle::Const(_) => unreachable!("constant slots are not lifted"),
            };
            for &(coef, _) in circ.ops()[j].gate.shift_rule(slot).terms {
                target[b * stride + offset] += coef * (e[row] - e[row + 1]);
                row += 2;
            }
        }
    }
    Ok(rounded(values, d_params, d_inputs))
}

/// `<O>` per sample and its gradient by central differences with step `h`, every perturbed
/// circuit a row of one batch: per sample, the unperturbed row, then `+h` and `-h` of every
/// parameter (all its slots), then of every input feature.
pub fn finite_diff_gradient<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    h: f64,
) -> Result<ExpectationGradient<T>, CircuitError> {
    finite_diff_gradient_in_calls(circ, obs, params, inputs, batch, h, ROW_BYTES)
}

/// [`finite_diff_gradient`] with at most `call_bytes` of state per call.
pub(crate) fn finite_diff_gradient_in_calls<T: Scalar>(
    circ: &Circuit,
    obs: &Observable,
    params: &[T],
    inputs: &[T],
    batch: usize,
    h: f64,
    call_bytes: usize,
) -> Result<ExpectationGradient<T>, CircuitError> {
    circ.check_args(params, inputs, batch)?;
    obs.validate(circ.n_qubits())?;
    let lifted = Lifted::new(circ)?;
    let (np, ni) = (circ.n_params(), circ.n_inputs());
    let hh = T::from_f64(h);
    let per_sample = 1 + 2 * (np + ni);
    let bases: Vec<Vec<f64>> = (0..batch)
        .map(|b| lifted.base_row(params, inputs, ni, b))
        .collect();
    let e = lifted.expectations(obs, batch * per_sample, call_bytes, |r, row| {
        let b = r / per_sample;
        row.copy_from_slice(&bases[b]);
        let Some(j) = (r % per_sample).checked_sub(1) else {
            return;
        };
        let (which, sign) = (j / 2, if j % 2 == 0 { hh } else { -hh });
        // The perturbed value is formed in `T`, as the oracle perturbs its `T` arguments.
        let (source, value) = if which < np {
            (Angle::Param(which), (params[which] + sign).to_f64())
        } else {
            let i = which - np;
            (Angle::Input(i), (inputs[b * ni + i] + sign).to_f64())
        };
        for (v, a) in row.iter_mut().zip(&lifted.sources) {
            if *a == source {
                *v = value;
            }
        }
    })?;
    let mut values = Vec::with_capacity(batch);
    let mut d_params = vec![0.0; batch * np];
    let mut d_inputs = vec![0.0; batch * ni];
    for b in 0..batch {
        let e = &e[b * per_sample..(b + 1) * per_sample];
        values.push(e[0]);
        for which in 0..np + ni {
            let d = (e[1 + 2 * which] - e[2 + 2 * which]) / (2.0 * h);
            if which < np {
                d_params[b * np + which] = d;
            } else {
                d_inputs[b * ni + which - np] = d;
            }
        }
    }
    Ok(rounded(values, d_params, d_inputs))
}

/// The `f64` results rounded to `T`.
fn rounded<T: Scalar>(
    values: Vec<f64>,
    d_params: Vec<f64>,
    d_inputs: Vec<f64>,
) -> ExpectationGradient<T> {
    let r = |v: Vec<f64>| v.into_iter().map(T::from_f64).collect();
    ExpectationGradient {
        values: r(values),
        d_params: r(d_params),
        d_inputs: r(d_inputs),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engines::Engine;
    use crate::engines::reference::{Reference, shift};
    use crate::ir::circuit::Bound;
    use crate::tests::{random_circuit, random_observable};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
        assert_eq!(a.len(), b.len(), "{what}");
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            assert!((x - y).abs() <= tol, "{what}[{i}]: {x} vs {y}");
        }
    }

    /// Random circuits over every gate (constants, reused parameters, inputs), several sizes
    /// and batches, calls of one row, of a few rows and of everything: the batched methods
    /// equal the per-gate oracle.
    #[test]
    fn batched_shift_and_finite_differences_equal_the_per_gate_oracle() {
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        for &(n, ops, np, ni, batch) in &[
            (1, 6, 2, 1, 1),
            (2, 12, 3, 2, 3),
            (3, 25, 5, 3, 1),
            (4, 30, 6, 2, 4),
            (5, 20, 4, 0, 2),
            (3, 10, 0, 3, 2),
        ] {
            let circ = random_circuit(&mut rng, n, ops, np, ni);
            let obs = random_observable(n, &mut rng);
            let params: Vec<f64> = (0..circ.n_params())
                .map(|_| rng.random_range(-3.0..3.0))
                .collect();
            let inputs: Vec<f64> = (0..batch * circ.n_inputs())
                .map(|_| rng.random_range(-3.0..3.0))
                .collect();
            let oracle =
                shift::expectation_gradient(&circ, &obs, &params, &inputs, batch, None).unwrap();
            let h = crate::grad::finite_diff::DEFAULT_STEP;
            let fd_oracle = Reference(&circ)
                .finite_diff_gradient(
                    &obs,
                    Bound::new(&params, &inputs, batch),
                    h,
                    Parallelism::Serial,
                )
                .unwrap();
            let row = 16usize << n;
            for call_bytes in [row, 3 * row, ROW_BYTES] {
                let what = format!("{n} qubits, {ops} ops, batch {batch}, {call_bytes} B calls");
                let g = shift_gradient_in_calls(&circ, &obs, &params, &inputs, batch, call_bytes)
                    .unwrap();
                close(&g.values, &oracle.values, 1e-12, &format!("values, {what}"));
                close(
                    &g.d_params,
                    &oracle.d_params,
                    1e-12,
                    &format!("d_params, {what}"),
                );
                close(
                    &g.d_inputs,
                    &oracle.d_inputs,
                    1e-12,
                    &format!("d_inputs, {what}"),
                );
                let f = finite_diff_gradient_in_calls(
                    &circ, &obs, &params, &inputs, batch, h, call_bytes,
                )
                .unwrap();
                // Central differences divide rounding by 2h: the engines' 1e-16 becomes 1e-11.
                close(
                    &f.d_params,
                    &fd_oracle.d_params,
                    1e-9,
                    &format!("fd d_params, {what}"),
                );
                close(
                    &f.d_inputs,
                    &fd_oracle.d_inputs,
                    1e-9,
                    &format!("fd d_inputs, {what}"),
                );
                close(
                    &f.d_params,
                    &oracle.d_params,
                    1e-8,
                    &format!("fd vs shift, {what}"),
                );
            }
        }
    }

    #[test]
    fn f32_arguments_get_f64_angles_and_bad_arguments_are_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let circ = random_circuit(&mut rng, 3, 15, 4, 2);
        let obs = Observable::z(1);
        let p64: Vec<f64> = (0..circ.n_params()).map(|k| 0.3 * k as f64 - 0.5).collect();
        let x64: Vec<f64> = (0..2 * circ.n_inputs())
            .map(|i| 0.7 - 0.2 * i as f64)
            .collect();
        let p32: Vec<f32> = p64.iter().map(|&v| v as f32).collect();
        let x32: Vec<f32> = x64.iter().map(|&v| v as f32).collect();
        let p_back: Vec<f64> = p32.iter().map(|&v| v as f64).collect();
        let x_back: Vec<f64> = x32.iter().map(|&v| v as f64).collect();
        let g32 = shift_gradient(&circ, &obs, &p32, &x32, 2).unwrap();
        let g64 = shift_gradient(&circ, &obs, &p_back, &x_back, 2).unwrap();
        let round = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<f32>>();
        assert_eq!(g32.d_params, round(&g64.d_params));
        assert_eq!(g32.d_inputs, round(&g64.d_inputs));
        assert!(matches!(
            shift_gradient(&circ, &obs, &p64[1..], &x64, 2),
            Err(CircuitError::ParamCount { .. })
        ));
        assert!(shift_gradient(&circ, &Observable::z(5), &p64, &x64, 2).is_err());
    }
}
