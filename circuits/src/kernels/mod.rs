//! Batched statevector kernels: the public per-gate primitives (apply `U`, apply `U^{-1}`,
//! angle-derivative contraction) that the simulator, the adjoint method and the tape's gate
//! ops share. They act in place on a [`StateBatch`] (amplitude-major, batch innermost,
//! separate re/im; wire 0 = most significant bit).
//!
//! A kernel is an index driver per arity ([`drivers`]) plus a small core per matrix structure
//! ([`structure_loops`]); the structure comes from [`Gate::structure`], never from the gate's name.
//! Two angle modes: [`GateAngles::Shared`] (one matrix for the whole batch: trainable or
//! constant angles) and [`GateAngles::PerSample`] (one matrix per sample: input encoding).
//! Matrices are evaluated in `f64` and rounded to `T` once per gate (and per sample).
//! No `2^n x 2^n` matrix is ever built here (the dense oracle lives in the tests).

#[cfg(test)]
pub(crate) mod dense;
pub mod drivers;
pub mod structure_loops;

pub use crate::ir::circuit::GateAngles;
use crate::ir::gate::{Gate, Matrix, Structure};
use qsac_autodiff::{Scalar, StateBatch};
use structure_loops::{Coef, Lane, Mat, Shared};

/// How gate kernels use threads. Parallel results are bit-identical to serial ones (each
/// amplitude is computed by the same arithmetic); contractions always run serially so that
/// their sums keep one order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Parallelism {
    /// One thread.
    #[default]
    Serial,
    /// rayon, for gates touching at least `min_elems` amplitudes (`2^n * batch`); smaller
    /// gates run serially because the fork-join costs more than the work.
    Rayon {
        /// Smallest gate, in amplitudes times samples, that runs on the rayon pool.
        min_elems: usize,
    },
}

impl Parallelism {
    /// Rayon above `2^16` amplitudes (a few tens of microseconds of work per gate).
    pub const AUTO: Parallelism = Parallelism::Rayon { min_elems: 1 << 16 };
}

/// A matrix ready for the cores: one `f64` matrix, or `T` entries per sample
/// (entry-major, batch innermost: `re[e * batch + b]`).
#[allow(clippy::large_enum_variant)] // one per gate application, never stored in bulk
enum Prepared<T> {
    Shared(Matrix),
    PerSample { re: Vec<T>, im: Vec<T> },
}

fn prepare<T: Scalar>(
    gate: Gate,
    angles: &GateAngles,
    batch: usize,
    f: impl Fn(&[f64]) -> Matrix,
) -> Prepared<T> {
    let na = gate.n_angles();
    match angles {
        GateAngles::Shared(a) => {
            assert_eq!(a.len(), na, "{}: expected {na} angles", gate.name());
            Prepared::Shared(f(a))
        }
        GateAngles::PerSample(v) => {
            assert_eq!(
                v.len(),
                na * batch,
                "{}: expected batch x {na} angles",
                gate.name()
            );
            let d = 1usize << gate.arity();
            let mut re = vec![T::zero(); d * d * batch];
            let mut im = vec![T::zero(); d * d * batch];
            for b in 0..batch {
                let m = f(&v[b * na..(b + 1) * na]);
                for e in 0..d * d {
                    re[e * batch + b] = T::from_f64(m.m[e].re);
                    im[e * batch + b] = T::from_f64(m.m[e].im);
                }
            }
            Prepared::PerSample { re, im }
        }
    }
}

fn shared_mat<T: Scalar, const N: usize>(m: &Matrix) -> Mat<Shared<T>, N> {
    Mat {
        re: std::array::from_fn(|e| Shared(T::from_f64(m.m[e].re))),
        im: std::array::from_fn(|e| Shared(T::from_f64(m.m[e].im))),
    }
}

fn lane_mat<'a, T: Scalar, const N: usize>(
    re: &'a [T],
    im: &'a [T],
    batch: usize,
) -> Mat<Lane<'a, T>, N> {
    Mat {
        re: std::array::from_fn(|e| Lane(&re[e * batch..(e + 1) * batch])),
        im: std::array::from_fn(|e| Lane(&im[e * batch..(e + 1) * batch])),
    }
}

/// A gate's matrix evaluated once for a batch (one `f64` matrix, or one per sample), to
/// apply to several states: the adjoint sweep uncomputes `ψ` and `λ` with one inverse.
pub struct PreparedGate<T> {
    structure: Structure,
    inner: Prepared<T>,
}

impl<T: Scalar> PreparedGate<T> {
    /// `gate(angles)` for `batch` samples.
    pub fn new(gate: Gate, angles: &GateAngles, batch: usize) -> Self {
        PreparedGate {
            structure: gate.structure(),
            inner: prepare(gate, angles, batch, |a| gate.matrix(a)),
        }
    }
    /// `gate(angles)^† = gate(angles)^{-1}` for `batch` samples.
    pub fn inverse(gate: Gate, angles: &GateAngles, batch: usize) -> Self {
        PreparedGate {
            structure: gate.structure(),
            inner: prepare(gate, angles, batch, |a| gate.matrix(a).dagger()),
        }
    }
    /// `conj(gate(angles))` (entry-wise conjugate, same structure) for `batch` samples: the
    /// column side of `U ρ U†` on a row-major vectorised density matrix.
    pub fn conjugate(gate: Gate, angles: &GateAngles, batch: usize) -> Self {
        PreparedGate {
            structure: gate.structure(),
            inner: prepare(gate, angles, batch, |a| gate.matrix(a).conj()),
        }
    }
    /// `conj(gate(angles))^† = gate(angles)^T`: uncomputes [`PreparedGate::conjugate`].
    pub fn conjugate_inverse(gate: Gate, angles: &GateAngles, batch: usize) -> Self {
        PreparedGate {
            structure: gate.structure(),
            inner: prepare(gate, angles, batch, |a| gate.matrix(a).conj().dagger()),
        }
    }
    /// Apply to `wires` of `state` in place (`state.batch` must be the prepared batch for
    /// per-sample matrices).
    pub fn apply(&self, state: &mut StateBatch<T>, wires: &[usize], par: Parallelism) {
        apply_prepared(state, self.structure, wires, &self.inner, par);
    }
}

/// Apply `gate(angles)` to `wires` of every sample, in place.
///
/// Panics if `wires` or `angles` do not fit the gate and the state (the circuit IR validates
/// user input before it gets here).
pub fn apply_gate<T: Scalar>(
    state: &mut StateBatch<T>,
    gate: Gate,
    wires: &[usize],
    angles: &GateAngles,
    par: Parallelism,
) {
    let p = prepare::<T>(gate, angles, state.batch, |a| gate.matrix(a));
    apply_prepared(state, gate.structure(), wires, &p, par);
}

/// Apply `gate(angles)^{-1} = gate(angles)^†` (uncompute), in place. The dagger keeps the
/// structure, so the same cores run.
pub fn apply_gate_inverse<T: Scalar>(
    state: &mut StateBatch<T>,
    gate: Gate,
    wires: &[usize],
    angles: &GateAngles,
    par: Parallelism,
) {
    let p = prepare::<T>(gate, angles, state.batch, |a| gate.matrix(a).dagger());
    apply_prepared(state, gate.structure(), wires, &p, par);
}

/// Apply an arbitrary shared 2x2 / 4x4 matrix of the given structure (used for basis
/// changes and tests).
pub fn apply_matrix<T: Scalar>(
    state: &mut StateBatch<T>,
    m: &Matrix,
    structure: Structure,
    wires: &[usize],
    par: Parallelism,
) {
    assert_eq!(m.dim, 1 << wires.len());
    apply_prepared(state, structure, wires, &Prepared::Shared(*m), par);
}

/// The angle-derivative contraction of one gate application:
///
/// `out[b] += 2 Re <λ_b| dU/dθ_k |ψ_b>`,
///
/// where `ψ` is the gate's **input** state, `λ` the adjoint (cotangent) at the gate's
/// **output**, and `dU/dθ_k = -i c_k G_k U` from [`Gate::derivative`]. In generator form this
/// is `2 c_k Im <λ_b| G_k |U ψ_b>`. For `E = <ψ_out|O|ψ_out>` and `λ = (later gates)^† O ψ_out`
/// it is exactly `dE/dθ_k` for sample `b` (Jones & Gacon 2020). With shared angles the
/// per-sample values are still returned per sample; sum them for a shared parameter.
pub fn gate_angle_derivative<T: Scalar>(
    lambda: &StateBatch<T>,
    psi_in: &StateBatch<T>,
    gate: Gate,
    wires: &[usize],
    angles: &GateAngles,
    k: usize,
    out: &mut [T],
) {
    let batch = psi_in.batch;
    assert!(lambda.batch == batch && lambda.n_qubits == psi_in.n_qubits);
    assert_eq!(out.len(), batch);
    assert_eq!(wires.len(), gate.arity());
    let p = prepare::<T>(gate, angles, batch, |a| gate.derivative(a, k));
    let n = psi_in.n_qubits;
    fn row<T: Scalar>(s: &StateBatch<T>, i: usize) -> (&[T], &[T]) {
        let batch = s.batch;
        (
            &s.re[i * batch..(i + 1) * batch],
            &s.im[i * batch..(i + 1) * batch],
        )
    }
    let mut acc = vec![T::zero(); batch];
    match (&p, gate.arity()) {
        (Prepared::Shared(m), 1) => {
            let mm = shared_mat::<T, 4>(m);
            drivers::pairs_ro(n, wires[0], |i0, i1| {
                structure_loops::contract::<T, _, 4, 2>(
                    mm,
                    [row(lambda, i0), row(lambda, i1)],
                    [row(psi_in, i0), row(psi_in, i1)],
                    &mut acc,
                )
            });
        }
        (Prepared::PerSample { re, im }, 1) => {
            let mm = lane_mat::<T, 4>(re, im, batch);
            drivers::pairs_ro(n, wires[0], |i0, i1| {
                structure_loops::contract::<T, _, 4, 2>(
                    mm,
                    [row(lambda, i0), row(lambda, i1)],
                    [row(psi_in, i0), row(psi_in, i1)],
                    &mut acc,
                )
            });
        }
        (Prepared::Shared(m), _) => {
            let mm = shared_mat::<T, 16>(m);
            drivers::quads_ro(n, wires[0], wires[1], |ix| {
                structure_loops::contract::<T, _, 16, 4>(
                    mm,
                    ix.map(|i| row(lambda, i)),
                    ix.map(|i| row(psi_in, i)),
                    &mut acc,
                )
            });
        }
        (Prepared::PerSample { re, im }, _) => {
            let mm = lane_mat::<T, 16>(re, im, batch);
            drivers::quads_ro(n, wires[0], wires[1], |ix| {
                structure_loops::contract::<T, _, 16, 4>(
                    mm,
                    ix.map(|i| row(lambda, i)),
                    ix.map(|i| row(psi_in, i)),
                    &mut acc,
                )
            });
        }
    }
    let two = T::from_f64(2.0);
    for (o, a) in out.iter_mut().zip(acc) {
        *o += two * a;
    }
}

fn apply_prepared<T: Scalar>(
    s: &mut StateBatch<T>,
    structure: Structure,
    wires: &[usize],
    p: &Prepared<T>,
    par: Parallelism,
) {
    if structure == Structure::Identity {
        return;
    }
    let batch = s.batch;
    match (p, wires.len()) {
        (Prepared::Shared(m), 1) => {
            apply1(s, structure, wires[0], shared_mat::<T, 4>(m), Some(m), par)
        }
        (Prepared::Shared(m), 2) => apply2(
            s,
            structure,
            wires[0],
            wires[1],
            shared_mat::<T, 16>(m),
            Some(m),
            par,
        ),
        (Prepared::PerSample { re, im }, 1) => apply1(
            s,
            structure,
            wires[0],
            lane_mat::<T, 4>(re, im, batch),
            None,
            par,
        ),
        (Prepared::PerSample { re, im }, 2) => apply2(
            s,
            structure,
            wires[0],
            wires[1],
            lane_mat::<T, 16>(re, im, batch),
            None,
            par,
        ),
        (_, k) => panic!("gates act on 1 or 2 wires, got {k}"),
    }
}

const ONE: num_complex::Complex64 = num_complex::Complex64::new(1.0, 0.0);

/// `shared` is the `f64` matrix in shared mode: it lets cores skip unit diagonal entries.
fn apply1<T: Scalar, C: Coef<T>>(
    s: &mut StateBatch<T>,
    structure: Structure,
    w: usize,
    m: Mat<C, 4>,
    shared: Option<&Matrix>,
    par: Parallelism,
) {
    match structure {
        Structure::Identity => {}
        Structure::Diagonal => {
            let skip0 = shared.is_some_and(|x| x.m[0] == ONE);
            drivers::pairs(s, w, par, |r0, r1| {
                if !skip0 {
                    structure_loops::scale_row(m.re[0], m.im[0], r0);
                }
                structure_loops::scale_row(m.re[3], m.im[3], r1);
            })
        }
        Structure::Monomial => drivers::pairs(s, w, par, |r0, r1| {
            structure_loops::anti2((m.re[1], m.im[1]), (m.re[2], m.im[2]), r0, r1)
        }),
        Structure::Dense | Structure::Controlled => {
            drivers::pairs(s, w, par, |r0, r1| structure_loops::dense2(m, r0, r1))
        }
    }
}

fn apply2<T: Scalar, C: Coef<T>>(
    s: &mut StateBatch<T>,
    structure: Structure,
    w0: usize,
    w1: usize,
    m: Mat<C, 16>,
    shared: Option<&Matrix>,
    par: Parallelism,
) {
    match structure {
        Structure::Identity => {}
        Structure::Diagonal => {
            let skip: [bool; 4] =
                std::array::from_fn(|r| shared.is_some_and(|x| x.m[5 * r] == ONE));
            drivers::quads(s, w0, w1, par, |rows| {
                for (r, row) in rows.into_iter().enumerate() {
                    if !skip[r] {
                        structure_loops::scale_row(m.re[5 * r], m.im[5 * r], row);
                    }
                }
            })
        }
        Structure::Controlled => {
            // Only the control = 1 rows (local 2 and 3) move.
            let block = Mat {
                re: [m.re[10], m.re[11], m.re[14], m.re[15]],
                im: [m.im[10], m.im[11], m.im[14], m.im[15]],
            };
            let anti = shared.is_some_and(|x| x.m[10].norm() == 0.0 && x.m[15].norm() == 0.0);
            drivers::quads(s, w0, w1, par, |[_, _, r2, r3]| {
                if anti {
                    structure_loops::anti2(
                        (block.re[1], block.im[1]),
                        (block.re[2], block.im[2]),
                        r2,
                        r3,
                    )
                } else {
                    structure_loops::dense2(block, r2, r3)
                }
            })
        }
        Structure::Monomial => {
            // A pure permutation (swap) moves rows; anything with phases goes dense.
            let perm = shared.and_then(|x| {
                let mut perm = [0usize; 4];
                for (r, p) in perm.iter_mut().enumerate() {
                    *p = (0..4).find(|&c| x.m[4 * r + c] == ONE)?;
                }
                Some(perm)
            });
            match perm {
                Some(perm) => {
                    drivers::quads(s, w0, w1, par, |rows| structure_loops::permute4(perm, rows))
                }
                None => drivers::quads(s, w0, w1, par, |rows| structure_loops::dense4(m, rows)),
            }
        }
        Structure::Dense => drivers::quads(s, w0, w1, par, |rows| structure_loops::dense4(m, rows)),
    }
}
