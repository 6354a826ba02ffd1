//! The maps around a VQC layer's circuit that the paper leaves open and TensorFlow Quantum's
//! re-uploading PQC fixes: the squashing of the encoding angles before the circuit
//! ([`Squash`], `squash = "tanh"` / `"atan"`) and the trainable readout rescaling after it
//! ([`Rescale`], `rescale = true`). Both are compositions of tape ops, with no backward code of
//! their own:
//!
//! - squash, elementwise on the angles `a = w ⊙ enc(x)` (TFQ's `activation(λ ⊙ x)`):
//!   `tanh(a)`, `d/da = 1 - tanh(a)²`; `atan(a)`, `d/da = 1 / (1 + a²)`;
//! - rescale, per observable `q` on the readout `z = <Z_q>` (`batch x q`):
//!   `y = z ⊙ s + b` with `s`, `b` trainable `1 x q` rows initialised to 1 and 0, so a freshly
//!   built layer computes exactly what it computes without them. The broadcasting `mul` and
//!   `add` sum the batch back: `dL/ds_q = Σ_b g_bq z_bq`, `dL/db_q = Σ_b g_bq`, `dL/dz = g ⊙ s`.

use qsac_autodiff::{ParamError, ParamId, ParamStore, Scalar, Tape, Tensor, Var};

pub use crate::models::spec::Squash;

/// `atan(x)` on the tape; `d/dx = 1 / (1 + x²)` (also `Encoding::Atan`'s map).
pub fn atan<T: Scalar>(tape: &mut Tape<T>, x: Var) -> Var {
    tape.unary(x, "atan", T::atan, |x, _| (T::one() + x * x).recip())
}

impl Squash {
    /// Record the squashing of the angles `a` (any shape).
    pub fn apply<T: Scalar>(self, tape: &mut Tape<T>, a: Var) -> Var {
        match self {
            Squash::Tanh => tape.tanh(a),
            Squash::Atan => atan(tape, a),
        }
    }

    /// The config name (`"tanh"`, `"atan"`), as written in `squash = ...`.
    pub fn name(self) -> &'static str {
        match self {
            Squash::Tanh => "tanh",
            Squash::Atan => "atan",
        }
    }
}

/// The readout rescaling of one layer: its `scale` and `bias` rows in the model's store.
#[derive(Clone, Copy, Debug)]
pub struct Rescale {
    scale: ParamId,
    bias: ParamId,
    width: usize,
}

impl Rescale {
    /// Add `{layer}.readout_scale` (ones) and `{layer}.readout_bias` (zeros), `1 x width` each.
    pub fn new<T: Scalar>(
        store: &mut ParamStore<T>,
        layer: &str,
        width: usize,
    ) -> Result<Self, ParamError> {
        let scale = store.add(
            format!("{layer}.readout_scale"),
            Tensor::full(1, width, T::one()),
        )?;
        let bias = store.add(format!("{layer}.readout_bias"), Tensor::zeros(1, width))?;
        Ok(Rescale { scale, bias, width })
    }

    /// Trainable scalars: one scale and one bias per observable.
    pub fn num_params(&self) -> usize {
        2 * self.width
    }

    /// Record `z ⊙ scale + bias` on a `batch x width` readout.
    pub fn apply<T: Scalar>(&self, tape: &mut Tape<T>, store: &ParamStore<T>, z: Var) -> Var {
        let scale = tape.param(store, self.scale);
        let bias = tape.param(store, self.bias);
        let scaled = tape.mul(z, scale);
        tape.add(scaled, bias)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qsac_autodiff::Value;
    use qsac_autodiff::gradcheck::{GradcheckOptions, gradcheck, uniform_tensor};

    #[test]
    fn squash_values_are_tanh_and_atan() {
        let x = Tensor::from_vec(1, 3, vec![-2.0f64, 0.0, 0.5]).unwrap();
        for (squash, f) in [
            (Squash::Tanh, f64::tanh as fn(f64) -> f64),
            (Squash::Atan, f64::atan),
        ] {
            let mut tape = Tape::no_grad();
            let v = tape.constant(x.clone());
            let y = squash.apply(&mut tape, v);
            for (got, &xi) in tape.tensor(y).data().iter().zip(x.data()) {
                assert_eq!(*got, f(xi), "{}({xi})", squash.name());
            }
        }
    }

    #[test]
    fn squash_gradients_match_finite_differences() {
        // Angles well outside [-1, 1] as well as inside: the tails are where the squashing
        // bends.
        let a = uniform_tensor(4, 5, -3.0, 3.0, 17);
        for squash in [Squash::Tanh, Squash::Atan] {
            let r = gradcheck(
                |t, v| squash.apply(t, v[0]),
                &[Value::Tensor(a.clone())],
                GradcheckOptions::default(),
            )
            .unwrap_or_else(|e| panic!("{}: {e}", squash.name()));
            assert_eq!(r.checked, 20);
        }
    }

    #[test]
    fn rescale_starts_as_the_identity_and_its_gradients_are_the_closed_forms() {
        let mut store = ParamStore::<f64>::new();
        let rescale = Rescale::new(&mut store, "layer1", 3).unwrap();
        assert_eq!(rescale.num_params(), 6);
        let z = uniform_tensor(4, 3, -1.0, 1.0, 5);
        let mut tape = Tape::no_grad();
        let v = tape.constant(z.clone());
        let y = rescale.apply(&mut tape, &store, v);
        assert_eq!(
            tape.tensor(y),
            &z,
            "scale 1, bias 0: the identity, bit for bit"
        );

        // Away from the identity: y = z ⊙ s + b against the closed forms of the module docs
        // for L = Σ w ⊙ y (dL/ds_q = Σ_b w_bq z_bq, dL/db_q = Σ_b w_bq, dL/dz = w ⊙ s).
        let s = uniform_tensor(1, 3, -2.0, 2.0, 6);
        let b = uniform_tensor(1, 3, -1.0, 1.0, 7);
        let w = uniform_tensor(4, 3, -1.0, 1.0, 8);
        *store.get_mut(rescale.scale) = s.clone();
        *store.get_mut(rescale.bias) = b.clone();
        let mut tape = Tape::new();
        let zv = tape.leaf_with_grad(z.clone());
        let y = rescale.apply(&mut tape, &store, zv);
        for r in 0..4 {
            for q in 0..3 {
                let expected = z.get(r, q) * s.get(0, q) + b.get(0, q);
                assert_eq!(tape.tensor(y).get(r, q), expected);
            }
        }
        let wv = tape.constant(w.clone());
        let yw = tape.mul(y, wv);
        let l = tape.sum(yw);
        let g = tape.backward(l).unwrap();
        let (gs, gb) = (
            g.param(&store, rescale.scale).unwrap(),
            g.param(&store, rescale.bias).unwrap(),
        );
        let gz = g.tensor(zv).unwrap();
        for q in 0..3 {
            let ds: f64 = (0..4).map(|r| w.get(r, q) * z.get(r, q)).sum();
            let db: f64 = (0..4).map(|r| w.get(r, q)).sum();
            assert!((gs.get(0, q) - ds).abs() < 1e-12, "scale {q}");
            assert!((gb.get(0, q) - db).abs() < 1e-12, "bias {q}");
            for r in 0..4 {
                assert!((gz.get(r, q) - w.get(r, q) * s.get(0, q)).abs() < 1e-12);
            }
        }
    }
}
