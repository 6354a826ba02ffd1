//! [`FusedBlock`], the public primitive of the compiled engine: consecutive one-qubit gates
//! on one wire applied as one 2x2 (one per sample when an input angle is involved), and every
//! constituent angle's gradient from one pass over the state (see [`super`] for the maths).
//! The compiled circuit runs the same algebra chunk by chunk; this one runs on a whole batch.

use super::lane_passes::{
    AccPass, PairPass, broadcast, dagger_lanes, entries, entries_at, mul_lanes,
};
use super::pauli::{from_anti, pauli_of, rotation_of, trace, turn};
use crate::ir::circuit::{self, Angle};
use crate::ir::error::CircuitError;
use crate::ir::gate::{Gate, Matrix, Structure};
use crate::kernels::{self, Parallelism};
use qsac_autodiff::{Scalar, StateBatch};

/// Where one angle of a fused block's constituent comes from, and where its gradient goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlockSlot {
    /// Index of the constituent gate in the block (application order).
    pub gate: usize,
    /// Angle index within that gate.
    pub k: usize,
    /// Where the angle's value comes from (a constant, a parameter or an input), and so where its gradient goes.
    pub angle: Angle,
}

/// Consecutive one-qubit gates on one wire, applied as one 2x2 (per sample when an input
/// angle is involved). Constituents are in application order: the block is
/// `M = U_{last} ⋯ U_0`.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedBlock {
    wire: usize,
    gates: Vec<(Gate, Vec<Angle>)>,
}

/// A factor of a block's matrix: a product of consecutive shared constituents, or one
/// per-sample constituent.
enum Factor {
    Shared([f64; 8]),
    Sample(usize),
}

impl FusedBlock {
    /// A block on `wire` of the given one-qubit gates (application order). Errors name the
    /// offending constituent like circuit ops do.
    pub fn new(wire: usize, gates: Vec<(Gate, Vec<Angle>)>) -> Result<Self, CircuitError> {
        for (op, (g, a)) in gates.iter().enumerate() {
            // One wire of its own: only the gate's arity and angle count can be wrong.
            circuit::check_op_shape(op, *g, &[0], 1, a.len())?;
        }
        Ok(FusedBlock { wire, gates })
    }

    /// A block of gates already checked (the fusion of a validated circuit's ops).
    pub(super) fn from_parts(wire: usize, gates: Vec<(Gate, Vec<Angle>)>) -> Self {
        FusedBlock { wire, gates }
    }
    /// The wire the block acts on.
    pub fn wire(&self) -> usize {
        self.wire
    }
    /// The constituent gates with their angles, in application order.
    pub fn gates(&self) -> &[(Gate, Vec<Angle>)] {
        &self.gates
    }
    /// Whether some constituent reads an input feature (then `M` is one matrix per sample).
    pub fn is_per_sample(&self) -> bool {
        self.gates
            .iter()
            .any(|(_, a)| a.iter().any(|x| matches!(x, Angle::Input(_))))
    }
    /// The non-constant angles, in the order [`FusedBlock::angle_gradients`] returns them.
    pub fn slots(&self) -> Vec<BlockSlot> {
        let mut v = Vec::new();
        for (gate, (_, a)) in self.gates.iter().enumerate() {
            for (k, &angle) in a.iter().enumerate() {
                if !matches!(angle, Angle::Const(_)) {
                    v.push(BlockSlot { gate, k, angle });
                }
            }
        }
        v
    }

    fn angles_of<T: Scalar>(
        a: &[Angle],
        params: &[T],
        inputs: &[T],
        ni: usize,
        b: usize,
    ) -> Vec<f64> {
        a.iter()
            .map(|x| match *x {
                Angle::Const(v) => v,
                Angle::Param(p) => params[p].to_f64(),
                Angle::Input(i) => inputs[b * ni + i].to_f64(),
            })
            .collect()
    }

    fn factors<T: Scalar>(&self, params: &[T]) -> Vec<Factor> {
        let mut f: Vec<Factor> = Vec::new();
        let mut run: Option<Matrix> = None;
        for (j, (g, a)) in self.gates.iter().enumerate() {
            if a.iter().any(|x| matches!(x, Angle::Input(_))) {
                if let Some(m) = run.take() {
                    f.push(Factor::Shared(entries(&m)));
                }
                f.push(Factor::Sample(j));
            } else {
                let m = g.matrix(&Self::angles_of(a, params, &[] as &[T], 0, 0));
                run = Some(match run {
                    Some(r) => m.mul(&r),
                    None => m,
                });
            }
        }
        if let Some(m) = run {
            f.push(Factor::Shared(entries(&m)));
        }
        f
    }

    /// Lane matrices (`8 n` each) of every constituent's `U` and of each slot's `c G`, for
    /// samples `b0 .. b0 + n` (samples past `batch` are padding: angle 0).
    fn lanes<T: Scalar>(
        &self,
        params: &[T],
        inputs: &[T],
        ni: usize,
        b0: usize,
        n: usize,
        batch: usize,
    ) -> (Vec<Vec<T>>, Vec<Vec<T>>) {
        let mut us = Vec::with_capacity(self.gates.len());
        let mut gs = Vec::new();
        for (g, a) in &self.gates {
            let mut u = vec![T::zero(); 8 * n];
            let per = a.iter().any(|x| matches!(x, Angle::Input(_)));
            let mut gens: Vec<Vec<T>> = a
                .iter()
                .filter(|x| !matches!(x, Angle::Const(_)))
                .map(|_| vec![T::zero(); 8 * n])
                .collect();
            let fill = |b: usize, j: usize, u: &mut [T], gens: &mut [Vec<T>]| {
                let ang = if b < batch || !per {
                    Self::angles_of(a, params, inputs, ni, if per { b } else { 0 })
                } else {
                    vec![0.0; a.len()]
                };
                let m = entries::<T>(&g.matrix(&ang));
                for e in 0..8 {
                    u[e * n + j] = m[e];
                }
                let mut s = 0;
                for (k, x) in a.iter().enumerate() {
                    if matches!(x, Angle::Const(_)) {
                        continue;
                    }
                    let (c, gm) = g.generator(&ang, k);
                    let ge = entries::<T>(&gm.scale(num_complex::Complex64::new(c, 0.0)));
                    for e in 0..8 {
                        gens[s][e * n + j] = ge[e];
                    }
                    s += 1;
                }
            };
            if per {
                for j in 0..n {
                    fill(b0 + j, j, &mut u, &mut gens);
                }
            } else {
                fill(0, 0, &mut u, &mut gens);
                for e in 0..8 {
                    let v = u[e * n];
                    u[e * n..(e + 1) * n].fill(v);
                    for gg in gens.iter_mut() {
                        let v = gg[e * n];
                        gg[e * n..(e + 1) * n].fill(v);
                    }
                }
            }
            us.push(u);
            gs.extend(gens);
        }
        (us, gs)
    }

    /// The block's matrix as lanes for samples `b0..b0+n` (shared blocks: broadcast).
    fn matrix_lanes<T: Scalar>(
        &self,
        factors: &[Factor],
        sample_lanes: &dyn Fn(usize) -> Vec<T>,
        n: usize,
    ) -> Vec<T> {
        let mut m = vec![T::zero(); 8 * n];
        let mut tmp = vec![T::zero(); 8 * n];
        let mut first = true;
        for f in factors {
            let fl = match f {
                Factor::Shared(e) => {
                    let e: [T; 8] = e.map(T::from_f64);
                    let mut v = vec![T::zero(); 8 * n];
                    broadcast(&e, n, &mut v);
                    v
                }
                Factor::Sample(j) => sample_lanes(*j),
            };
            if first {
                m = fl;
                first = false;
            } else {
                mul_lanes(&fl, &m, &mut tmp, n);
                std::mem::swap(&mut m, &mut tmp);
            }
        }
        if first {
            broadcast(&entries::<T>(&Matrix::identity(2)), n, &mut m);
        }
        m
    }

    /// Apply the block (or its inverse) to `state` in place; `inputs` sample-major
    /// `state.batch x n_inputs`.
    pub fn apply<T: Scalar>(
        &self,
        state: &mut StateBatch<T>,
        params: &[T],
        inputs: &[T],
        n_inputs: usize,
        inverse: bool,
        par: Parallelism,
    ) {
        let batch = state.batch;
        let factors = self.factors(params);
        if !self.is_per_sample() {
            let mut m = Matrix::identity(2);
            for f in &factors {
                if let Factor::Shared(e) = f {
                    m = m_from(e).mul(&m);
                }
            }
            if inverse {
                m = m.dagger();
            }
            kernels::apply_matrix(state, &m, Structure::Dense, &[self.wire], par);
            return;
        }
        let (us, _) = self.lanes(params, inputs, n_inputs, 0, batch, batch);
        let mut m = self.matrix_lanes(&factors, &|j| us[j].clone(), batch);
        if inverse {
            let mut d = vec![T::zero(); 8 * batch];
            dagger_lanes(&m, &mut d, batch);
            m = d;
        }
        let coefs: [&[T]; 8] = std::array::from_fn(|e| &m[e * batch..(e + 1) * batch]);
        kernels::drivers::pairs(state, self.wire, par, |(ar, ai), (cr, ci)| {
            qsac_autodiff::simd::dispatch(PairPass {
                m: coefs,
                rows: [ar, ai, cr, ci],
            })
        });
    }

    /// Every slot's gradient contribution, `out[s * batch + b] = 2 Re <λ_b| ∂M/∂θ_s |ψ_in,b>`
    /// for [`FusedBlock::slots`]`()[s]`, from the state `psi_out` **after** the block and the
    /// adjoint `lambda_out` at the block's output. Serial (the sums keep one order).
    pub fn angle_gradients<T: Scalar>(
        &self,
        psi_out: &StateBatch<T>,
        lambda_out: &StateBatch<T>,
        params: &[T],
        inputs: &[T],
        n_inputs: usize,
    ) -> Vec<T> {
        let (n, batch) = (psi_out.n_qubits, psi_out.batch);
        assert!(lambda_out.batch == batch && lambda_out.n_qubits == n);
        let mut a4 = vec![T::zero(); 4 * batch];
        kernels::drivers::pairs_ro(n, self.wire, |i0, i1| {
            fn row<T: Scalar>(s: &StateBatch<T>, i: usize) -> (&[T], &[T]) {
                let b = s.batch;
                (&s.re[i * b..(i + 1) * b], &s.im[i * b..(i + 1) * b])
            }
            let ((a, b), (c, d)) = (row(psi_out, i0), row(psi_out, i1));
            let ((e, f), (g, h)) = (row(lambda_out, i0), row(lambda_out, i1));
            qsac_autodiff::simd::dispatch(AccPass {
                psi: [a, b, c, d],
                lam: [e, f, g, h],
                a4: &mut a4,
            });
        });
        let (us, gs) = self.lanes(params, inputs, n_inputs, 0, batch, batch);
        walk_gradients(self, &us, &gs, &a4, batch)
    }
}

fn m_from(e: &[f64; 8]) -> Matrix {
    use num_complex::Complex64 as C;
    Matrix::from_rows([
        [C::new(e[0], e[1]), C::new(e[2], e[3])],
        [C::new(e[4], e[5]), C::new(e[6], e[7])],
    ])
}

/// From the sweep's anti-Hermitian lanes `a4` at the block's output, every slot's per-sample
/// gradient (`out[s * n + b]`), walking the constituents back in Pauli form
/// ([`super::pauli`]).
fn walk_gradients<T: Scalar>(
    block: &FusedBlock,
    us: &[Vec<T>],
    gs: &[Vec<T>],
    a4: &[T],
    n: usize,
) -> Vec<T> {
    let n_slots_of: Vec<usize> = block
        .gates
        .iter()
        .map(|(_, a)| a.iter().filter(|x| !matches!(x, Angle::Const(_))).count())
        .collect();
    let n_slots: usize = n_slots_of.iter().sum();
    let mut out = vec![T::zero(); n_slots * n];
    for b in 0..n {
        let [s0, mut sx, mut sy, mut sz] = from_anti(std::array::from_fn(|k| a4[k * n + b]));
        let mut slot_end = n_slots;
        for j in (0..block.gates.len()).rev() {
            let first = slot_end - n_slots_of[j];
            for sl in first..slot_end {
                let g = pauli_of(&entries_at(&gs[sl], n, b));
                out[sl * n + b] = trace(&g, [s0, sx, sy, sz]);
            }
            slot_end = first;
            if first > 0 {
                [sx, sy, sz] = turn(&rotation_of(&entries_at(&us[j], n, b)), [sx, sy, sz]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::circuit::Circuit;
    use crate::tests::{max_diff, vals};
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn fused_block_primitive_matches_its_constituents() {
        let mut rng = ChaCha8Rng::seed_from_u64(73);
        let (n, batch, ni) = (3, 5, 2);
        let one_q: Vec<Gate> = Gate::ALL.into_iter().filter(|g| g.arity() == 1).collect();
        for trial in 0..6 {
            let wire = trial % n;
            let gates: Vec<(Gate, Vec<Angle>)> = (0..2 + trial)
                .map(|_| {
                    let g = one_q[rng.random_range(0..one_q.len())];
                    let a = (0..g.n_angles())
                        .map(|_| match rng.random_range(0..3) {
                            0 => Angle::Const(rng.random_range(-3.0..3.0)),
                            1 => Angle::Param(rng.random_range(0..3)),
                            _ => Angle::Input(rng.random_range(0..ni)),
                        })
                        .collect();
                    (g, a)
                })
                .collect();
            let blk = FusedBlock::new(wire, gates.clone()).unwrap();
            let params = vals(&mut rng, 3);
            let inputs = vals(&mut rng, batch * ni);
            let psi_in = crate::tests::random_state(n, batch, &mut rng);
            // Reference: the constituents one by one.
            let mut circ = Circuit::new(n).unwrap();
            circ.reserve_params(3);
            circ.reserve_inputs(ni);
            for (g, a) in &gates {
                circ.push(*g, &[wire], a).unwrap();
            }
            let mut want = psi_in.clone();
            crate::engines::reference::simulate::forward_from(
                &circ,
                &mut want,
                &params,
                &inputs,
                Parallelism::Serial,
            )
            .unwrap();
            let mut got = psi_in.clone();
            blk.apply(&mut got, &params, &inputs, ni, false, Parallelism::Serial);
            assert!(got.max_abs_diff(&want) < 1e-13);
            let mut back = got.clone();
            blk.apply(&mut back, &params, &inputs, ni, true, Parallelism::Serial);
            assert!(back.max_abs_diff(&psi_in) < 1e-13);
            // Gradients: λ at the output is any state; the per-gate sweep gives each slot.
            let lam = crate::tests::random_state(n, batch, &mut rng);
            let grads = blk.angle_gradients(&got, &lam, &params, &inputs, ni);
            let mut psi = got.clone();
            let mut l = lam.clone();
            let slots = blk.slots();
            for (j, op) in circ.ops().iter().enumerate().rev() {
                let a = op.resolve(&params, &inputs, ni, batch);
                kernels::apply_gate_inverse(&mut psi, op.gate, &op.wires, &a, Parallelism::Serial);
                for (s, slot) in slots.iter().enumerate().filter(|(_, s)| s.gate == j) {
                    let mut tmp = vec![0.0; batch];
                    kernels::gate_angle_derivative(
                        &l, &psi, op.gate, &op.wires, &a, slot.k, &mut tmp,
                    );
                    assert!(max_diff(&grads[s * batch..(s + 1) * batch], &tmp) < 1e-12);
                }
                kernels::apply_gate_inverse(&mut l, op.gate, &op.wires, &a, Parallelism::Serial);
            }
        }
    }
}
