//! The gate set, defined once: every property of a gate is one arm of a `match` on [`Gate`]
//! in this file, and everything else (kernels, inverse, adjoint, parameter shift, QASM, JSON)
//! reads these definitions.
//!
//! Conventions (pinned by tests):
//! - A gate on wires `[a, b]` has its 4x4 matrix in the local basis `|q_a q_b>` with index
//!   `2*q_a + q_b` (wire `a` is the more significant bit, PennyLane's convention); for
//!   controlled gates `a` is the control.
//! - Rotations are `R_P(θ) = exp(-i θ P / 2)`; `p(θ) = diag(1, e^{iθ})`;
//!   `u3(θ, φ, λ) = [[cos θ/2, -e^{iλ} sin θ/2], [e^{iφ} sin θ/2, e^{i(φ+λ)} cos θ/2]]`
//!   (Qiskit's and PennyLane's `U3`), which factors exactly as `p(φ) · ry(θ) · p(λ)`.
//! - Generators: for angle `k`, `dU/dθ_k = -i c_k G_k U` with `G_k` Hermitian
//!   ([`Gate::generator`]). For single-angle gates `G` is a constant Pauli-like matrix and
//!   `U = exp(-i c θ G)`. For `u3`, each angle sits in one factor of `p(φ) ry(θ) p(λ)`, so its
//!   generator is that factor's generator conjugated to the left of `U` (angle dependent).
//! - Shift rules: every angle of every gate has an exact rule
//!   `df/dθ = Σ_j a_j [f(θ + s_j) - f(θ - s_j)]` ([`ShiftRule`]): two-term `(1/2, π/2)` for
//!   rx, ry, rz, p, rxx, ryy, rzz and each angle of u3 (per-angle rule from the factorisation,
//!   each factor has generator eigenvalue gap 1); four-term for crx, cry, crz (eigenvalues
//!   `{0, ±1/2}`): `a_1 = (√2+1)/(4√2)` at `π/2` and `a_2 = -(√2-1)/(4√2)` at `3π/2`.

use num_complex::Complex64 as C64;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, FRAC_PI_4, SQRT_2};

/// Every gate of the set. The serde / JSON name is the lowercase name (`"cx"`, `"u3"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Gate {
    Id,
    X,
    Y,
    Z,
    H,
    S,
    Sdg,
    T,
    Tdg,
    Sx,
    Rx,
    Ry,
    Rz,
    P,
    U3,
    Cx,
    Cy,
    Cz,
    Swap,
    Crx,
    Cry,
    Crz,
    Rxx,
    Ryy,
    Rzz,
}

/// The matrix structure, which picks the kernel core (never the gate name).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Structure {
    /// The identity: nothing to do.
    Identity,
    /// Diagonal in the computational basis.
    Diagonal,
    /// One non-zero per row and column (a permutation with phases).
    Monomial,
    /// 4x4 of the form `|0><0| ⊗ I + |1><1| ⊗ V`: only the control = 1 half is touched.
    Controlled,
    /// No structure used.
    Dense,
}

/// An exact parameter-shift rule: `df/dθ = Σ_j a_j [f(θ + s_j) - f(θ - s_j)]`, terms `(a_j, s_j)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShiftRule {
    pub terms: &'static [(f64, f64)],
}

const FOUR_C_PLUS: f64 = (SQRT_2 + 1.0) / (4.0 * SQRT_2);
const FOUR_C_MINUS: f64 = (SQRT_2 - 1.0) / (4.0 * SQRT_2);

impl ShiftRule {
    /// Generator eigenvalues `±1/2` (or any gap-1 pair): `[f(θ+π/2) - f(θ-π/2)] / 2`.
    pub const TWO_TERM: ShiftRule = ShiftRule {
        terms: &[(0.5, FRAC_PI_2)],
    };
    /// Generator eigenvalues `{0, ±1/2}` (controlled rotations).
    pub const FOUR_TERM: ShiftRule = ShiftRule {
        terms: &[(FOUR_C_PLUS, FRAC_PI_2), (-FOUR_C_MINUS, 3.0 * FRAC_PI_2)],
    };
    /// Number of circuit evaluations per use of the rule.
    pub fn evaluations(&self) -> usize {
        2 * self.terms.len()
    }
}

/// A 2x2 or 4x4 complex matrix, row-major in `m[r * dim + c]` (entries past `dim*dim` are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Matrix {
    pub dim: usize,
    pub m: [C64; 16],
}

const Z0: C64 = C64::new(0.0, 0.0);
const ONE: C64 = C64::new(1.0, 0.0);
const I1: C64 = C64::new(0.0, 1.0);

impl Matrix {
    pub fn zeros(dim: usize) -> Self {
        Matrix { dim, m: [Z0; 16] }
    }
    pub fn identity(dim: usize) -> Self {
        let mut a = Self::zeros(dim);
        for i in 0..dim {
            a.m[i * dim + i] = ONE;
        }
        a
    }
    /// From `dim` rows.
    pub fn from_rows<const D: usize>(rows: [[C64; D]; D]) -> Self {
        let mut a = Self::zeros(D);
        for (r, row) in rows.iter().enumerate() {
            for (c, v) in row.iter().enumerate() {
                a.m[r * D + c] = *v;
            }
        }
        a
    }
    pub fn diag(d: &[C64]) -> Self {
        let mut a = Self::zeros(d.len());
        for (i, v) in d.iter().enumerate() {
            a.m[i * d.len() + i] = *v;
        }
        a
    }
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> C64 {
        self.m[r * self.dim + c]
    }
    pub fn dagger(&self) -> Self {
        let mut a = Self::zeros(self.dim);
        for r in 0..self.dim {
            for c in 0..self.dim {
                a.m[c * self.dim + r] = self.get(r, c).conj();
            }
        }
        a
    }
    pub fn mul(&self, o: &Matrix) -> Self {
        assert_eq!(self.dim, o.dim);
        let d = self.dim;
        let mut a = Self::zeros(d);
        for r in 0..d {
            for c in 0..d {
                a.m[r * d + c] = (0..d).map(|k| self.get(r, k) * o.get(k, c)).sum();
            }
        }
        a
    }
    pub fn scale(&self, s: C64) -> Self {
        let mut a = *self;
        a.m.iter_mut().for_each(|v| *v *= s);
        a
    }
    /// Kronecker product of two 2x2 matrices (first factor = more significant wire).
    pub fn kron(a: &Matrix, b: &Matrix) -> Self {
        assert!(a.dim == 2 && b.dim == 2);
        let mut k = Self::zeros(4);
        for r in 0..4 {
            for c in 0..4 {
                k.m[r * 4 + c] = a.get(r >> 1, c >> 1) * b.get(r & 1, c & 1);
            }
        }
        k
    }
    /// `|0><0| ⊗ I + |1><1| ⊗ v`.
    pub fn controlled(v: &Matrix) -> Self {
        let mut k = Self::identity(4);
        for r in 0..2 {
            for c in 0..2 {
                k.m[(2 + r) * 4 + 2 + c] = v.get(r, c);
            }
        }
        k
    }
    /// The lower-right 2x2 block (the controlled part of a [`Structure::Controlled`] gate).
    pub fn target_block(&self) -> Self {
        assert_eq!(self.dim, 4);
        let mut v = Self::zeros(2);
        for r in 0..2 {
            for c in 0..2 {
                v.m[r * 2 + c] = self.get(2 + r, 2 + c);
            }
        }
        v
    }
    /// Largest entry-wise modulus of `self - o`.
    pub fn max_diff(&self, o: &Matrix) -> f64 {
        assert_eq!(self.dim, o.dim);
        (0..self.dim * self.dim)
            .map(|i| (self.m[i] - o.m[i]).norm())
            .fold(0.0, f64::max)
    }
}

fn c(re: f64, im: f64) -> C64 {
    C64::new(re, im)
}
fn eix(x: f64) -> C64 {
    C64::from_polar(1.0, x)
}

/// Pauli matrices as 2x2 [`Matrix`] values.
pub fn pauli_x() -> Matrix {
    Matrix::from_rows([[Z0, ONE], [ONE, Z0]])
}
pub fn pauli_y() -> Matrix {
    Matrix::from_rows([[Z0, -I1], [I1, Z0]])
}
pub fn pauli_z() -> Matrix {
    Matrix::diag(&[ONE, -ONE])
}
/// `|1><1|`.
fn proj1() -> Matrix {
    Matrix::diag(&[Z0, ONE])
}

impl Gate {
    /// Every gate, in the order of the enum (for table tests).
    pub const ALL: [Gate; 25] = [
        Gate::Id,
        Gate::X,
        Gate::Y,
        Gate::Z,
        Gate::H,
        Gate::S,
        Gate::Sdg,
        Gate::T,
        Gate::Tdg,
        Gate::Sx,
        Gate::Rx,
        Gate::Ry,
        Gate::Rz,
        Gate::P,
        Gate::U3,
        Gate::Cx,
        Gate::Cy,
        Gate::Cz,
        Gate::Swap,
        Gate::Crx,
        Gate::Cry,
        Gate::Crz,
        Gate::Rxx,
        Gate::Ryy,
        Gate::Rzz,
    ];

    /// The lowercase name used by JSON and serde (`"cx"`).
    pub fn name(self) -> &'static str {
        use Gate::*;
        match self {
            Id => "id",
            X => "x",
            Y => "y",
            Z => "z",
            H => "h",
            S => "s",
            Sdg => "sdg",
            T => "t",
            Tdg => "tdg",
            Sx => "sx",
            Rx => "rx",
            Ry => "ry",
            Rz => "rz",
            P => "p",
            U3 => "u3",
            Cx => "cx",
            Cy => "cy",
            Cz => "cz",
            Swap => "swap",
            Crx => "crx",
            Cry => "cry",
            Crz => "crz",
            Rxx => "rxx",
            Ryy => "ryy",
            Rzz => "rzz",
        }
    }

    /// Parse a lowercase name (the inverse of [`Gate::name`]).
    pub fn from_name(name: &str) -> Option<Gate> {
        Gate::ALL.into_iter().find(|g| g.name() == name)
    }

    /// The OpenQASM 2.0 name. `p` is written `u1` (same matrix), the name in the original
    /// qelib1.inc that Qiskit's `qasm2` loader ships.
    pub fn qasm_name(self) -> &'static str {
        match self {
            Gate::P => "u1",
            g => g.name(),
        }
    }

    /// A `gate` definition for the exported file's header when qelib1.inc (the original,
    /// as shipped by Qiskit's `qasm2` loader) lacks the gate. Exact, except `sx` which is
    /// `sdg h sdg` up to the global phase `e^{iπ/4}` (invisible to expectations).
    pub fn qasm_definition(self) -> Option<&'static str> {
        use Gate::*;
        match self {
            Sx => Some("gate sx a { sdg a; h a; sdg a; }"),
            Swap => Some("gate swap a,b { cx a,b; cx b,a; cx a,b; }"),
            Crx => Some(
                "gate crx(theta) a,b { u1(pi/2) b; cx a,b; u3(-theta/2,0,0) b; cx a,b; u3(theta/2,-pi/2,0) b; }",
            ),
            Cry => Some("gate cry(theta) a,b { ry(theta/2) b; cx a,b; ry(-theta/2) b; cx a,b; }"),
            Rxx => Some("gate rxx(theta) a,b { h a; h b; cx a,b; rz(theta) b; cx a,b; h a; h b; }"),
            Ryy => Some(
                "gate ryy(theta) a,b { rx(pi/2) a; rx(pi/2) b; cx a,b; rz(theta) b; cx a,b; rx(-pi/2) a; rx(-pi/2) b; }",
            ),
            Rzz => Some("gate rzz(theta) a,b { cx a,b; rz(theta) b; cx a,b; }"),
            _ => None,
        }
    }

    /// Number of wires.
    pub fn arity(self) -> usize {
        use Gate::*;
        match self {
            Cx | Cy | Cz | Swap | Crx | Cry | Crz | Rxx | Ryy | Rzz => 2,
            _ => 1,
        }
    }

    /// Number of angles.
    pub fn n_angles(self) -> usize {
        use Gate::*;
        match self {
            Rx | Ry | Rz | P | Crx | Cry | Crz | Rxx | Ryy | Rzz => 1,
            U3 => 3,
            _ => 0,
        }
    }

    /// Matrix structure, used to pick a kernel core.
    pub fn structure(self) -> Structure {
        use Gate::*;
        match self {
            Id => Structure::Identity,
            Z | S | Sdg | T | Tdg | Rz | P | Cz | Crz | Rzz => Structure::Diagonal,
            X | Y | Swap => Structure::Monomial,
            Cx | Cy | Crx | Cry => Structure::Controlled,
            H | Sx | Rx | Ry | U3 | Rxx | Ryy => Structure::Dense,
        }
    }

    /// The matrix as a function of the angles (`angles.len() == self.n_angles()`).
    pub fn matrix(self, angles: &[f64]) -> Matrix {
        use Gate::*;
        assert_eq!(
            angles.len(),
            self.n_angles(),
            "{}: wrong number of angles",
            self.name()
        );
        let a = |i: usize| angles[i];
        let (ch, sh) = if angles.is_empty() {
            (1.0, 0.0)
        } else {
            ((a(0) / 2.0).cos(), (a(0) / 2.0).sin())
        };
        let rx = || Matrix::from_rows([[c(ch, 0.0), c(0.0, -sh)], [c(0.0, -sh), c(ch, 0.0)]]);
        let ry = || Matrix::from_rows([[c(ch, 0.0), c(-sh, 0.0)], [c(sh, 0.0), c(ch, 0.0)]]);
        let rz = || Matrix::diag(&[c(ch, -sh), c(ch, sh)]);
        let r = FRAC_1_SQRT_2;
        match self {
            Id => Matrix::identity(2),
            X => pauli_x(),
            Y => pauli_y(),
            Z => pauli_z(),
            H => Matrix::from_rows([[c(r, 0.0), c(r, 0.0)], [c(r, 0.0), c(-r, 0.0)]]),
            S => Matrix::diag(&[ONE, I1]),
            Sdg => Matrix::diag(&[ONE, -I1]),
            T => Matrix::diag(&[ONE, eix(FRAC_PI_4)]),
            Tdg => Matrix::diag(&[ONE, eix(-FRAC_PI_4)]),
            Sx => Matrix::from_rows([[c(0.5, 0.5), c(0.5, -0.5)], [c(0.5, -0.5), c(0.5, 0.5)]]),
            Rx => rx(),
            Ry => ry(),
            Rz => rz(),
            P => Matrix::diag(&[ONE, eix(a(0))]),
            U3 => {
                let (t, p, l) = (a(0), a(1), a(2));
                let (ct, st) = ((t / 2.0).cos(), (t / 2.0).sin());
                Matrix::from_rows([[c(ct, 0.0), -eix(l) * st], [eix(p) * st, eix(p + l) * ct]])
            }
            Cx => Matrix::controlled(&pauli_x()),
            Cy => Matrix::controlled(&pauli_y()),
            Cz => Matrix::controlled(&pauli_z()),
            Swap => {
                let mut m = Matrix::zeros(4);
                m.m[0] = ONE;
                m.m[4 + 2] = ONE;
                m.m[2 * 4 + 1] = ONE;
                m.m[15] = ONE;
                m
            }
            Crx => Matrix::controlled(&rx()),
            Cry => Matrix::controlled(&ry()),
            Crz => Matrix::controlled(&rz()),
            Rxx | Ryy | Rzz => {
                // exp(-iθ/2 PP) = cos(θ/2) I - i sin(θ/2) PP, since (PP)^2 = I.
                let p = match self {
                    Rxx => pauli_x(),
                    Ryy => pauli_y(),
                    _ => pauli_z(),
                };
                let pp = Matrix::kron(&p, &p);
                let mut m = Matrix::identity(4).scale(c(ch, 0.0));
                for i in 0..16 {
                    m.m[i] += pp.m[i] * c(0.0, -sh);
                }
                m
            }
        }
    }

    /// Generator of angle `k`: `(c_k, G_k)` with `dU/dθ_k = -i c_k G_k U(θ)` and `G_k`
    /// Hermitian. Constant for single-angle gates (`U = exp(-i c θ G)`); for `u3` it is the
    /// factor's generator moved to the left of `U` (see the module docs).
    pub fn generator(self, angles: &[f64], k: usize) -> (f64, Matrix) {
        use Gate::*;
        assert!(k < self.n_angles(), "{} has no angle {k}", self.name());
        // p(θ) = exp(-i θ (-|1><1|)).
        let minus_proj1 = proj1().scale(c(-1.0, 0.0));
        match self {
            Rx => (0.5, pauli_x()),
            Ry => (0.5, pauli_y()),
            Rz => (0.5, pauli_z()),
            P => (1.0, minus_proj1),
            Crx => (0.5, Matrix::controlled(&pauli_x()).sub_identity_block()),
            Cry => (0.5, Matrix::controlled(&pauli_y()).sub_identity_block()),
            Crz => (0.5, Matrix::controlled(&pauli_z()).sub_identity_block()),
            Rxx => (0.5, Matrix::kron(&pauli_x(), &pauli_x())),
            Ryy => (0.5, Matrix::kron(&pauli_y(), &pauli_y())),
            Rzz => (0.5, Matrix::kron(&pauli_z(), &pauli_z())),
            U3 => {
                // U3(θ, φ, λ) = p(φ) ry(θ) p(λ): conjugate each factor's generator to the left.
                let (t, p, _) = (angles[0], angles[1], angles[2]);
                let pf = P.matrix(&[p]);
                match k {
                    1 => (1.0, minus_proj1),
                    0 => (0.5, pf.mul(&pauli_y()).mul(&pf.dagger())),
                    _ => {
                        let a = pf.mul(&Ry.matrix(&[t]));
                        (1.0, a.mul(&minus_proj1).mul(&a.dagger()))
                    }
                }
            }
            _ => unreachable!("gate without angles"),
        }
    }

    /// `dU/dθ_k`, derived from the generator: `-i c_k G_k U(θ)`.
    pub fn derivative(self, angles: &[f64], k: usize) -> Matrix {
        let (ck, g) = self.generator(angles, k);
        g.mul(&self.matrix(angles)).scale(c(0.0, -ck))
    }

    /// The exact shift rule of angle `k` (see the module docs).
    pub fn shift_rule(self, k: usize) -> ShiftRule {
        use Gate::*;
        assert!(k < self.n_angles(), "{} has no angle {k}", self.name());
        match self {
            Crx | Cry | Crz => ShiftRule::FOUR_TERM,
            _ => ShiftRule::TWO_TERM,
        }
    }

    /// The inverse as a sequence of gates of the set (applied left to right), exact including
    /// the global phase: rotations negate their angles, `s`/`t` swap with their daggers,
    /// self-inverse gates return themselves, `u3(θ,φ,λ)^{-1} = u3(-θ,-λ,-φ)`, and
    /// `sx^{-1} = sx^3 = sx · x` (there is no `sxdg` in the set). Kernels never need this:
    /// they apply `U^†` directly ([`crate::kernels::apply_gate_inverse`]).
    pub fn inverse(self, angles: &[f64]) -> Vec<(Gate, Vec<f64>)> {
        use Gate::*;
        match self {
            Id | X | Y | Z | H | Cx | Cy | Cz | Swap => vec![(self, vec![])],
            S => vec![(Sdg, vec![])],
            Sdg => vec![(S, vec![])],
            T => vec![(Tdg, vec![])],
            Tdg => vec![(T, vec![])],
            Sx => vec![(Sx, vec![]), (X, vec![])],
            U3 => vec![(U3, vec![-angles[0], -angles[2], -angles[1]])],
            Rx | Ry | Rz | P | Crx | Cry | Crz | Rxx | Ryy | Rzz => vec![(self, vec![-angles[0]])],
        }
    }
}

impl Matrix {
    /// For a controlled generator `|0><0| ⊗ I + |1><1| ⊗ P`, return `|1><1| ⊗ P`.
    fn sub_identity_block(mut self) -> Self {
        self.m[0] = Z0;
        self.m[5] = Z0;
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_angles(g: Gate, rng: &mut ChaCha8Rng) -> Vec<f64> {
        (0..g.n_angles())
            .map(|_| rng.random_range(-3.5..3.5))
            .collect()
    }

    /// The exponential of `-i a H` for Hermitian `H` by a Taylor series (independent of the
    /// closed forms above).
    fn expm_minus_i(h: &Matrix, a: f64) -> Matrix {
        let x = h.scale(c(0.0, -a));
        let mut term = Matrix::identity(h.dim);
        let mut sum = term;
        for n in 1..60 {
            term = term.mul(&x).scale(c(1.0 / n as f64, 0.0));
            for i in 0..16 {
                sum.m[i] += term.m[i];
            }
        }
        sum
    }

    #[test]
    fn every_gate_is_unitary_and_has_consistent_row() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for g in Gate::ALL {
            assert_eq!(Gate::from_name(g.name()), Some(g));
            for _ in 0..5 {
                let a = random_angles(g, &mut rng);
                let u = g.matrix(&a);
                assert_eq!(u.dim, 1 << g.arity(), "{g:?}");
                // U†U = I
                let e = u.dagger().mul(&u).max_diff(&Matrix::identity(u.dim));
                assert!(e < 1e-14, "{g:?} not unitary: {e}");
                // The declared structure holds.
                let nz = |r: usize, cc: usize| u.get(r, cc).norm() > 1e-15;
                match g.structure() {
                    Structure::Identity => assert!(u.max_diff(&Matrix::identity(2)) == 0.0),
                    Structure::Diagonal => {
                        for r in 0..u.dim {
                            for cc in 0..u.dim {
                                assert!(r == cc || !nz(r, cc), "{g:?} not diagonal");
                            }
                        }
                    }
                    Structure::Monomial => {
                        for r in 0..u.dim {
                            assert_eq!((0..u.dim).filter(|&cc| nz(r, cc)).count(), 1, "{g:?}");
                        }
                    }
                    Structure::Controlled => {
                        let back = Matrix::controlled(&u.target_block());
                        assert!(back.max_diff(&u) == 0.0, "{g:?} not controlled");
                    }
                    Structure::Dense => {}
                }
            }
        }
    }

    #[test]
    fn closed_forms() {
        // Closed forms written independently of `matrix`: exponentials of the generators for
        // the rotations, textbook matrices for the fixed gates.
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for g in Gate::ALL.into_iter().filter(|g| g.n_angles() == 1) {
            let th: f64 = rng.random_range(-3.0..3.0);
            let (ck, gn) = g.generator(&[th], 0);
            let e = g.matrix(&[th]).max_diff(&expm_minus_i(&gn, ck * th));
            assert!(e < 1e-13, "{g:?}: matrix != exp(-i c θ G): {e}");
        }
        // Fixed gates: products that must hold.
        let m = |g: Gate| g.matrix(&[]);
        let close = |a: &Matrix, b: &Matrix| a.max_diff(b) < 1e-15;
        assert!(close(&m(Gate::S).mul(&m(Gate::S)), &m(Gate::Z)));
        assert!(close(&m(Gate::T).mul(&m(Gate::T)), &m(Gate::S)));
        assert!(close(&m(Gate::Sx).mul(&m(Gate::Sx)), &m(Gate::X)));
        assert!(close(
            &m(Gate::H).mul(&m(Gate::Z)).mul(&m(Gate::H)),
            &m(Gate::X)
        ));
        // Y = i X Z
        assert!(close(&m(Gate::X).mul(&m(Gate::Z)).scale(I1), &m(Gate::Y)));
        // CX|10> = |11> in the |control target> basis.
        assert_eq!(m(Gate::Cx).get(3, 2), ONE);
        assert_eq!(m(Gate::Swap).get(1, 2), ONE);
        // u3 = p(φ) ry(θ) p(λ); u3(θ, -π/2, π/2) = rx(θ).
        for _ in 0..5 {
            let a = random_angles(Gate::U3, &mut rng);
            let f = Gate::P
                .matrix(&[a[1]])
                .mul(&Gate::Ry.matrix(&[a[0]]))
                .mul(&Gate::P.matrix(&[a[2]]));
            assert!(close(&Gate::U3.matrix(&a), &f));
            let rx = Gate::U3.matrix(&[a[0], -FRAC_PI_2, FRAC_PI_2]);
            assert!(rx.max_diff(&Gate::Rx.matrix(&[a[0]])) < 1e-15);
        }
    }

    #[test]
    fn inverses_are_exact() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for g in Gate::ALL {
            let a = random_angles(g, &mut rng);
            let mut prod = Matrix::identity(1 << g.arity());
            for (h, b) in g.inverse(&a) {
                prod = h.matrix(&b).mul(&prod);
            }
            let e = prod.max_diff(&g.matrix(&a).dagger());
            assert!(e < 1e-15, "{g:?} inverse: {e}");
        }
    }

    #[test]
    fn generator_matches_finite_difference_of_matrix() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let h = 1e-6;
        for g in Gate::ALL {
            for k in 0..g.n_angles() {
                let a = random_angles(g, &mut rng);
                let (mut ap, mut am) = (a.clone(), a.clone());
                ap[k] += h;
                am[k] -= h;
                let up = g.matrix(&ap);
                let um = g.matrix(&am);
                let mut fd = Matrix::zeros(up.dim);
                for i in 0..16 {
                    fd.m[i] = (up.m[i] - um.m[i]) / (2.0 * h);
                }
                let e = fd.max_diff(&g.derivative(&a, k));
                assert!(e < 1e-9, "{g:?} angle {k}: generator vs dU/dθ: {e}");
                let (_, gn) = g.generator(&a, k);
                assert!(
                    gn.max_diff(&gn.dagger()) < 1e-15,
                    "{g:?} generator not Hermitian"
                );
            }
        }
    }

    #[test]
    fn shift_rules_reproduce_the_analytic_derivative() {
        // f(θ) = <ψ|U(θ)† O U(θ)|ψ> for a random state ψ and random Hermitian O;
        // f'(θ) = 2 Re <ψ|U† O dU/dθ|ψ>.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for g in Gate::ALL {
            for k in 0..g.n_angles() {
                let d = 1 << g.arity();
                let psi: Vec<C64> = (0..d)
                    .map(|_| c(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)))
                    .collect();
                let mut o = Matrix::zeros(d);
                for r in 0..d {
                    for cc in 0..d {
                        o.m[r * d + cc] =
                            c(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                    }
                }
                let o = {
                    let od = o.dagger();
                    let mut s = o;
                    (0..16).for_each(|i| s.m[i] += od.m[i]);
                    s
                };
                let apply = |m: &Matrix, v: &[C64]| -> Vec<C64> {
                    (0..d)
                        .map(|r| (0..d).map(|cc| m.get(r, cc) * v[cc]).sum())
                        .collect()
                };
                let dot = |a: &[C64], b: &[C64]| -> C64 {
                    a.iter().zip(b).map(|(x, y)| x.conj() * y).sum()
                };
                let a = random_angles(g, &mut rng);
                let f = |th: f64| {
                    let mut b = a.clone();
                    b[k] = th;
                    let v = apply(&g.matrix(&b), &psi);
                    dot(&v, &apply(&o, &v)).re
                };
                let v = apply(&g.matrix(&a), &psi);
                let dv = apply(&g.derivative(&a, k), &psi);
                let exact = 2.0 * dot(&apply(&o, &v), &dv).re;
                let rule = g.shift_rule(k);
                let shifted: f64 = rule
                    .terms
                    .iter()
                    .map(|&(coef, s)| coef * (f(a[k] + s) - f(a[k] - s)))
                    .sum();
                assert!(
                    (shifted - exact).abs() < 1e-12,
                    "{g:?} angle {k}: shift {shifted} vs exact {exact}"
                );
            }
        }
    }
}
