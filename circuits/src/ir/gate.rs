//! The gate set, defined once: every gate is one row of the table at the `gate_set!` call
//! below ([`GateRow`]: names, arity, matrix structure, angles with their generator and shift
//! rule, `matrix(θ)`, inverse), and everything else (kernels, inverse, adjoint, parameter
//! shift, QASM, JSON) reads those rows. A row is a struct literal, so a new gate without one
//! of its properties does not compile, and [`Gate::ALL`] is built from the same list.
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
//!   `U = exp(-i c θ G)` ([`Angles::Rotation`]). For `u3`, each angle sits in one factor of
//!   `p(φ) ry(θ) p(λ)`, so its generator is that factor's generator conjugated to the left of
//!   `U` (angle dependent, [`Angles::General`]).
//! - Shift rules: every angle of every gate has an exact rule
//!   `df/dθ = Σ_j a_j [f(θ + s_j) - f(θ - s_j)]` ([`ShiftRule`]): two-term `(1/2, π/2)` for
//!   rx, ry, rz, p, rxx, ryy, rzz and each angle of u3 (per-angle rule from the factorisation,
//!   each factor has generator eigenvalue gap 1); four-term for crx, cry, crz (eigenvalues
//!   `{0, ±1/2}`): `a_1 = (√2+1)/(4√2)` at `π/2` and `a_2 = -(√2-1)/(4√2)` at `3π/2`.

use num_complex::Complex64 as C64;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_2, FRAC_PI_4, SQRT_2};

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
    /// The terms `(a_j, s_j)`: coefficient and shift (radians), one per `f(θ ± s_j)` pair.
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

/// A gate's angles: how many, their generators and their shift rule.
#[derive(Clone, Copy, Debug)]
pub enum Angles {
    /// No angles: a fixed gate.
    Fixed,
    /// One angle with `U(θ) = exp(-i c θ G)`: the generator `(c, G)` does not depend on `θ`.
    Rotation {
        /// The scale `c` (1/2 for the Pauli rotations, 1 for `p`).
        c: f64,
        /// The Hermitian generator `G`.
        generator: fn() -> Matrix,
        /// The angle's exact shift rule.
        shift: ShiftRule,
    },
    /// `n` angles whose generators depend on the angles: `generator(θ, k) = (c_k, G_k(θ))`;
    /// `shift` is every angle's rule.
    General {
        /// How many angles (3 for `u3`).
        n: usize,
        /// `(c_k, G_k(θ))` for angle `k` at the angles `θ`.
        generator: fn(&[f64], usize) -> (f64, Matrix),
        /// The rule for each angle.
        shift: ShiftRule,
    },
}

/// A sequence of gates of the set with their angles, applied left to right.
pub type GateSequence = Vec<(Gate, Vec<f64>)>;

/// A gate's inverse as gates of the set, exact including the global phase.
#[derive(Clone, Copy, Debug)]
pub enum Inverse {
    /// The gate is its own inverse.
    Itself,
    /// Another fixed gate (`s` and `sdg`, `t` and `tdg`).
    Other(Gate),
    /// The same gate at the negated angle (`U(θ)^{-1} = U(-θ)`).
    Negated,
    /// A sequence of gates (applied left to right) from the angles.
    Sequence(fn(&[f64]) -> GateSequence),
}

/// Everything about one gate: one row of the table in `gate_set!`.
#[derive(Clone, Copy, Debug)]
pub struct GateRow {
    /// The lowercase name used by JSON and serde (`"cx"`).
    pub name: &'static str,
    /// The OpenQASM 2.0 name.
    pub qasm_name: &'static str,
    /// A `gate` definition for an exported file's header when the original qelib1.inc (as
    /// shipped by Qiskit's `qasm2` loader) lacks the gate.
    pub qasm_definition: Option<&'static str>,
    /// Number of wires.
    pub arity: usize,
    /// Matrix structure, which picks the kernel core.
    pub structure: Structure,
    /// The angles: how many, their generators and their shift rule.
    pub angles: Angles,
    /// The matrix as a function of the angles (`2^arity` square).
    pub matrix: fn(&[f64]) -> Matrix,
    /// The inverse, as gates of the set.
    pub inverse: Inverse,
}

/// The gate set: `Variant => GateRow { .. }` per gate. Makes the [`Gate`] enum (serde name =
/// the lowercase variant name), [`Gate::ALL`] in table order and [`Gate::row`].
macro_rules! gate_set {
    ($($gate:ident => $row:expr,)*) => {
        /// Every gate of the set. The serde / JSON name is the lowercase name (`"cx"`, `"u3"`).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
        #[serde(rename_all = "lowercase")]
        pub enum Gate {
            $(
                #[doc = concat!("The `", stringify!($gate), "` gate; its row in the table gives its wires, matrix, angles and inverse.")]
                $gate,
            )*
        }

        impl Gate {
            /// Every gate, in the order of the table (for table tests).
            pub const ALL: [Gate; 0 $(+ gate_set!(@one $gate))*] = [$(Gate::$gate,)*];

            /// This gate's row of the table.
            pub fn row(self) -> &'static GateRow {
                match self {
                    $(Gate::$gate => {
                        const ROW: GateRow = $row;
                        &ROW
                    })*
                }
            }
        }
    };
    (@one $gate:ident) => {
        1
    };
}

// The rows. Columns: names, wires and structure, angles (generator `(c, G)` and shift rule),
// matrix, inverse. `sx` is exported as `sdg h sdg`, which is `sx` up to the global phase
// `e^{iπ/4}` (invisible to expectations); every other definition is exact. `p` is written
// `u1` (same matrix), the name in the original qelib1.inc. `sx^{-1} = sx^3 = sx · x` (there
// is no `sxdg` in the set), `u3(θ,φ,λ)^{-1} = u3(-θ,-λ,-φ)`.
gate_set! {
    Id => GateRow {
        name: "id", qasm_name: "id", qasm_definition: None,
        arity: 1, structure: Structure::Identity, angles: Angles::Fixed,
        matrix: |_| Matrix::identity(2),
        inverse: Inverse::Itself,
    },
    X => GateRow {
        name: "x", qasm_name: "x", qasm_definition: None,
        arity: 1, structure: Structure::Monomial, angles: Angles::Fixed,
        matrix: |_| pauli_x(),
        inverse: Inverse::Itself,
    },
    Y => GateRow {
        name: "y", qasm_name: "y", qasm_definition: None,
        arity: 1, structure: Structure::Monomial, angles: Angles::Fixed,
        matrix: |_| pauli_y(),
        inverse: Inverse::Itself,
    },
    Z => GateRow {
        name: "z", qasm_name: "z", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| pauli_z(),
        inverse: Inverse::Itself,
    },
    H => GateRow {
        name: "h", qasm_name: "h", qasm_definition: None,
        arity: 1, structure: Structure::Dense, angles: Angles::Fixed,
        matrix: |_| {
            let r = FRAC_1_SQRT_2;
            Matrix::from_rows([[c(r, 0.0), c(r, 0.0)], [c(r, 0.0), c(-r, 0.0)]])
        },
        inverse: Inverse::Itself,
    },
    S => GateRow {
        name: "s", qasm_name: "s", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| Matrix::diag(&[ONE, I1]),
        inverse: Inverse::Other(Gate::Sdg),
    },
    Sdg => GateRow {
        name: "sdg", qasm_name: "sdg", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| Matrix::diag(&[ONE, -I1]),
        inverse: Inverse::Other(Gate::S),
    },
    T => GateRow {
        name: "t", qasm_name: "t", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| Matrix::diag(&[ONE, eix(FRAC_PI_4)]),
        inverse: Inverse::Other(Gate::Tdg),
    },
    Tdg => GateRow {
        name: "tdg", qasm_name: "tdg", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| Matrix::diag(&[ONE, eix(-FRAC_PI_4)]),
        inverse: Inverse::Other(Gate::T),
    },
    Sx => GateRow {
        name: "sx", qasm_name: "sx",
        qasm_definition: Some("gate sx a { sdg a; h a; sdg a; }"),
        arity: 1, structure: Structure::Dense, angles: Angles::Fixed,
        matrix: |_| {
            Matrix::from_rows([[c(0.5, 0.5), c(0.5, -0.5)], [c(0.5, -0.5), c(0.5, 0.5)]])
        },
        inverse: Inverse::Sequence(|_| vec![(Gate::Sx, vec![]), (Gate::X, vec![])]),
    },
    Rx => GateRow {
        name: "rx", qasm_name: "rx", qasm_definition: None,
        arity: 1, structure: Structure::Dense,
        angles: Angles::Rotation { c: 0.5, generator: pauli_x, shift: ShiftRule::TWO_TERM },
        matrix: |a| rx(a[0]),
        inverse: Inverse::Negated,
    },
    Ry => GateRow {
        name: "ry", qasm_name: "ry", qasm_definition: None,
        arity: 1, structure: Structure::Dense,
        angles: Angles::Rotation { c: 0.5, generator: pauli_y, shift: ShiftRule::TWO_TERM },
        matrix: |a| ry(a[0]),
        inverse: Inverse::Negated,
    },
    Rz => GateRow {
        name: "rz", qasm_name: "rz", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal,
        angles: Angles::Rotation { c: 0.5, generator: pauli_z, shift: ShiftRule::TWO_TERM },
        matrix: |a| rz(a[0]),
        inverse: Inverse::Negated,
    },
    P => GateRow {
        name: "p", qasm_name: "u1", qasm_definition: None,
        arity: 1, structure: Structure::Diagonal,
        // p(θ) = exp(-i θ (-|1><1|)).
        angles: Angles::Rotation { c: 1.0, generator: minus_proj1, shift: ShiftRule::TWO_TERM },
        matrix: |a| phase(a[0]),
        inverse: Inverse::Negated,
    },
    U3 => GateRow {
        name: "u3", qasm_name: "u3", qasm_definition: None,
        arity: 1, structure: Structure::Dense,
        angles: Angles::General { n: 3, generator: u3_generator, shift: ShiftRule::TWO_TERM },
        matrix: |a| {
            let (t, p, l) = (a[0], a[1], a[2]);
            let (ct, st) = ((t / 2.0).cos(), (t / 2.0).sin());
            Matrix::from_rows([[c(ct, 0.0), -eix(l) * st], [eix(p) * st, eix(p + l) * ct]])
        },
        inverse: Inverse::Sequence(|a| vec![(Gate::U3, vec![-a[0], -a[2], -a[1]])]),
    },
    Cx => GateRow {
        name: "cx", qasm_name: "cx", qasm_definition: None,
        arity: 2, structure: Structure::Controlled, angles: Angles::Fixed,
        matrix: |_| Matrix::controlled(&pauli_x()),
        inverse: Inverse::Itself,
    },
    Cy => GateRow {
        name: "cy", qasm_name: "cy", qasm_definition: None,
        arity: 2, structure: Structure::Controlled, angles: Angles::Fixed,
        matrix: |_| Matrix::controlled(&pauli_y()),
        inverse: Inverse::Itself,
    },
    Cz => GateRow {
        name: "cz", qasm_name: "cz", qasm_definition: None,
        arity: 2, structure: Structure::Diagonal, angles: Angles::Fixed,
        matrix: |_| Matrix::controlled(&pauli_z()),
        inverse: Inverse::Itself,
    },
    Swap => GateRow {
        name: "swap", qasm_name: "swap",
        qasm_definition: Some("gate swap a,b { cx a,b; cx b,a; cx a,b; }"),
        arity: 2, structure: Structure::Monomial, angles: Angles::Fixed,
        matrix: |_| {
            let mut m = Matrix::zeros(4);
            m.m[0] = ONE;
            m.m[4 + 2] = ONE;
            m.m[2 * 4 + 1] = ONE;
            m.m[15] = ONE;
            m
        },
        inverse: Inverse::Itself,
    },
    Crx => GateRow {
        name: "crx", qasm_name: "crx",
        qasm_definition: Some(
            "gate crx(theta) a,b { u1(pi/2) b; cx a,b; u3(-theta/2,0,0) b; cx a,b; u3(theta/2,-pi/2,0) b; }",
        ),
        arity: 2, structure: Structure::Controlled,
        angles: Angles::Rotation { c: 0.5, generator: || controlled_generator(pauli_x()), shift: ShiftRule::FOUR_TERM },
        matrix: |a| Matrix::controlled(&rx(a[0])),
        inverse: Inverse::Negated,
    },
    Cry => GateRow {
        name: "cry", qasm_name: "cry",
        qasm_definition: Some("gate cry(theta) a,b { ry(theta/2) b; cx a,b; ry(-theta/2) b; cx a,b; }"),
        arity: 2, structure: Structure::Controlled,
        angles: Angles::Rotation { c: 0.5, generator: || controlled_generator(pauli_y()), shift: ShiftRule::FOUR_TERM },
        matrix: |a| Matrix::controlled(&ry(a[0])),
        inverse: Inverse::Negated,
    },
    Crz => GateRow {
        name: "crz", qasm_name: "crz", qasm_definition: None,
        arity: 2, structure: Structure::Diagonal,
        angles: Angles::Rotation { c: 0.5, generator: || controlled_generator(pauli_z()), shift: ShiftRule::FOUR_TERM },
        matrix: |a| Matrix::controlled(&rz(a[0])),
        inverse: Inverse::Negated,
    },
    Rxx => GateRow {
        name: "rxx", qasm_name: "rxx",
        qasm_definition: Some("gate rxx(theta) a,b { h a; h b; cx a,b; rz(theta) b; cx a,b; h a; h b; }"),
        arity: 2, structure: Structure::Dense,
        angles: Angles::Rotation { c: 0.5, generator: || Matrix::kron(&pauli_x(), &pauli_x()), shift: ShiftRule::TWO_TERM },
        matrix: |a| pauli_pair_rotation(pauli_x(), a[0]),
        inverse: Inverse::Negated,
    },
    Ryy => GateRow {
        name: "ryy", qasm_name: "ryy",
        qasm_definition: Some(
            "gate ryy(theta) a,b { rx(pi/2) a; rx(pi/2) b; cx a,b; rz(theta) b; cx a,b; rx(-pi/2) a; rx(-pi/2) b; }",
        ),
        arity: 2, structure: Structure::Dense,
        angles: Angles::Rotation { c: 0.5, generator: || Matrix::kron(&pauli_y(), &pauli_y()), shift: ShiftRule::TWO_TERM },
        matrix: |a| pauli_pair_rotation(pauli_y(), a[0]),
        inverse: Inverse::Negated,
    },
    Rzz => GateRow {
        name: "rzz", qasm_name: "rzz",
        qasm_definition: Some("gate rzz(theta) a,b { cx a,b; rz(theta) b; cx a,b; }"),
        arity: 2, structure: Structure::Diagonal,
        angles: Angles::Rotation { c: 0.5, generator: || Matrix::kron(&pauli_z(), &pauli_z()), shift: ShiftRule::TWO_TERM },
        matrix: |a| pauli_pair_rotation(pauli_z(), a[0]),
        inverse: Inverse::Negated,
    },
}

/// A 2x2 or 4x4 complex matrix, row-major in `m[r * dim + c]` (entries past `dim*dim` are zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Matrix {
    /// Rows (= columns): 2 or 4.
    pub dim: usize,
    /// The entries, row-major `m[r * dim + c]`; those past `dim * dim` are zero.
    pub m: [C64; 16],
}
const Z0: C64 = C64::new(0.0, 0.0);
const ONE: C64 = C64::new(1.0, 0.0);
const I1: C64 = C64::new(0.0, 1.0);

impl Matrix {
    /// The `dim` x `dim` zero matrix.
    pub fn zeros(dim: usize) -> Self {
        Matrix { dim, m: [Z0; 16] }
    }
    /// The `dim` x `dim` identity.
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
    /// The diagonal matrix with `d` on its diagonal (`dim = d.len()`).
    pub fn diag(d: &[C64]) -> Self {
        let mut a = Self::zeros(d.len());
        for (i, v) in d.iter().enumerate() {
            a.m[i * d.len() + i] = *v;
        }
        a
    }
    /// The entry at row `r`, column `c`.
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> C64 {
        self.m[r * self.dim + c]
    }
    /// The conjugate transpose.
    pub fn dagger(&self) -> Self {
        let mut a = Self::zeros(self.dim);
        for r in 0..self.dim {
            for c in 0..self.dim {
                a.m[c * self.dim + r] = self.get(r, c).conj();
            }
        }
        a
    }
    /// The entry-wise complex conjugate.
    pub fn conj(&self) -> Self {
        let mut a = *self;
        a.m.iter_mut().for_each(|v| *v = v.conj());
        a
    }
    /// The product `self · o` (both of the same `dim`; panics otherwise).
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
    /// Every entry times `s`.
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
/// Pauli Y, `[[0, -i], [i, 0]]`.
pub fn pauli_y() -> Matrix {
    Matrix::from_rows([[Z0, -I1], [I1, Z0]])
}
/// Pauli Z, `diag(1, -1)`.
pub fn pauli_z() -> Matrix {
    Matrix::diag(&[ONE, -ONE])
}
/// `|1><1|`.
fn proj1() -> Matrix {
    Matrix::diag(&[Z0, ONE])
}

/// `-|1><1|`, the generator of `p(θ) = exp(-i θ (-|1><1|))`.
fn minus_proj1() -> Matrix {
    proj1().scale(c(-1.0, 0.0))
}

/// `(cos θ/2, sin θ/2)`.
fn half_angle(theta: f64) -> (f64, f64) {
    ((theta / 2.0).cos(), (theta / 2.0).sin())
}

fn rx(theta: f64) -> Matrix {
    let (ch, sh) = half_angle(theta);
    Matrix::from_rows([[c(ch, 0.0), c(0.0, -sh)], [c(0.0, -sh), c(ch, 0.0)]])
}

fn ry(theta: f64) -> Matrix {
    let (ch, sh) = half_angle(theta);
    Matrix::from_rows([[c(ch, 0.0), c(-sh, 0.0)], [c(sh, 0.0), c(ch, 0.0)]])
}

fn rz(theta: f64) -> Matrix {
    let (ch, sh) = half_angle(theta);
    Matrix::diag(&[c(ch, -sh), c(ch, sh)])
}

fn phase(theta: f64) -> Matrix {
    Matrix::diag(&[ONE, eix(theta)])
}

/// `exp(-iθ/2 PP) = cos(θ/2) I - i sin(θ/2) PP`, since `(PP)^2 = I`.
fn pauli_pair_rotation(p: Matrix, theta: f64) -> Matrix {
    let (ch, sh) = half_angle(theta);
    let pp = Matrix::kron(&p, &p);
    let mut m = Matrix::identity(4).scale(c(ch, 0.0));
    for i in 0..16 {
        m.m[i] += pp.m[i] * c(0.0, -sh);
    }
    m
}

/// The generator `|1><1| ⊗ P` of a controlled rotation about `P`: the controlled
/// `|0><0| ⊗ I + |1><1| ⊗ P` without its identity block.
fn controlled_generator(p: Matrix) -> Matrix {
    let mut g = Matrix::controlled(&p);
    g.m[0] = Z0;
    g.m[5] = Z0;
    g
}

/// `u3`'s generators: `U3(θ, φ, λ) = p(φ) ry(θ) p(λ)`, each factor's generator conjugated to
/// the left of `U`.
fn u3_generator(angles: &[f64], k: usize) -> (f64, Matrix) {
    let (t, p) = (angles[0], angles[1]);
    let pf = Gate::P.matrix(&[p]);
    match k {
        1 => (1.0, minus_proj1()),
        0 => (0.5, pf.mul(&pauli_y()).mul(&pf.dagger())),
        _ => {
            let a = pf.mul(&Gate::Ry.matrix(&[t]));
            (1.0, a.mul(&minus_proj1()).mul(&a.dagger()))
        }
    }
}

/// Every property of a gate, read from its [`GateRow`].
impl Gate {
    /// The lowercase name used by JSON and serde (`"cx"`).
    pub fn name(self) -> &'static str {
        self.row().name
    }

    /// Parse a lowercase name (the inverse of [`Gate::name`]).
    pub fn from_name(name: &str) -> Option<Gate> {
        Gate::ALL.into_iter().find(|g| g.name() == name)
    }

    /// The OpenQASM 2.0 name ([`GateRow::qasm_name`]).
    pub fn qasm_name(self) -> &'static str {
        self.row().qasm_name
    }

    /// A `gate` definition for the exported file's header ([`GateRow::qasm_definition`]).
    pub fn qasm_definition(self) -> Option<&'static str> {
        self.row().qasm_definition
    }

    /// Number of wires.
    pub fn arity(self) -> usize {
        self.row().arity
    }

    /// Number of angles.
    pub fn n_angles(self) -> usize {
        match self.row().angles {
            Angles::Fixed => 0,
            Angles::Rotation { .. } => 1,
            Angles::General { n, .. } => n,
        }
    }

    /// Whether every angle's generator is the same for all angles ([`Angles::Rotation`] and
    /// fixed gates), so that it can be evaluated once per circuit.
    pub fn has_constant_generator(self) -> bool {
        !matches!(self.row().angles, Angles::General { .. })
    }

    /// Matrix structure, used to pick a kernel core.
    pub fn structure(self) -> Structure {
        self.row().structure
    }

    /// The matrix as a function of the angles (`angles.len() == self.n_angles()`).
    pub fn matrix(self, angles: &[f64]) -> Matrix {
        assert_eq!(
            angles.len(),
            self.n_angles(),
            "{}: wrong number of angles",
            self.name()
        );
        (self.row().matrix)(angles)
    }

    /// Generator of angle `k`: `(c_k, G_k)` with `dU/dθ_k = -i c_k G_k U(θ)` and `G_k`
    /// Hermitian. Constant for single-angle gates (`U = exp(-i c θ G)`); for `u3` it is the
    /// factor's generator moved to the left of `U` (see the module docs).
    pub fn generator(self, angles: &[f64], k: usize) -> (f64, Matrix) {
        assert!(k < self.n_angles(), "{} has no angle {k}", self.name());
        match self.row().angles {
            Angles::Rotation { c, generator, .. } => (c, generator()),
            Angles::General { generator, .. } => generator(angles, k),
            Angles::Fixed => unreachable!("a fixed gate has no angle {k}"),
        }
    }

    /// `dU/dθ_k`, derived from the generator: `-i c_k G_k U(θ)`.
    pub fn derivative(self, angles: &[f64], k: usize) -> Matrix {
        let (ck, g) = self.generator(angles, k);
        g.mul(&self.matrix(angles)).scale(c(0.0, -ck))
    }

    /// The exact shift rule of angle `k` (see the module docs).
    pub fn shift_rule(self, k: usize) -> ShiftRule {
        assert!(k < self.n_angles(), "{} has no angle {k}", self.name());
        match self.row().angles {
            Angles::Rotation { shift, .. } | Angles::General { shift, .. } => shift,
            Angles::Fixed => unreachable!("a fixed gate has no angle {k}"),
        }
    }

    /// The inverse as a sequence of gates of the set (applied left to right), exact including
    /// the global phase ([`GateRow::inverse`]). Kernels never need this: they apply `U^†`
    /// directly ([`crate::kernels::apply_gate_inverse`]).
    pub fn inverse(self, angles: &[f64]) -> GateSequence {
        match self.row().inverse {
            Inverse::Itself => vec![(self, vec![])],
            Inverse::Other(g) => vec![(g, vec![])],
            Inverse::Negated => vec![(self, angles.iter().map(|a| -a).collect())],
            Inverse::Sequence(f) => f(angles),
        }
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
    fn every_row_names_its_gate() {
        // The serde name (made from the variant by `gate_set!`) is the row's name, and the
        // names are distinct; the QASM name is the name except for p (qelib1.inc's u1).
        let mut names = std::collections::HashSet::new();
        for g in Gate::ALL {
            assert_eq!(
                serde_json::to_string(&g).unwrap(),
                format!("\"{}\"", g.name())
            );
            assert!(names.insert(g.name()), "{g:?}: duplicate name");
            let qasm = if g == Gate::P { "u1" } else { g.name() };
            assert_eq!(g.qasm_name(), qasm, "{g:?}");
            assert_eq!(g.has_constant_generator(), g != Gate::U3, "{g:?}");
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
