//! What SAC's losses need, composed from primitives (no gradient code here): MSE, the
//! reparameterised Gaussian sample, its log-density and the tanh-squash correction.

use crate::tape::{Tape, Var};
use crate::{Scalar, Tensor};

impl<T: Scalar> Tape<T> {
    /// Mean squared error `mean((a - b)^2)` over all elements (broadcasting like `sub`).
    #[track_caller]
    pub fn mse(&mut self, a: Var, b: Var) -> Var {
        let d = self.sub(a, b);
        let s = self.square(d);
        self.mean(s)
    }

    /// Reparameterised sample `u = mu + exp(log_std) * noise`, with `noise ~ N(0, 1)` given
    /// as a constant (so the sample is differentiable in `mu` and `log_std`).
    #[track_caller]
    pub fn gaussian_rsample(&mut self, mu: Var, log_std: Var, noise: &Tensor<T>) -> Var {
        let e = self.constant(noise.clone());
        let std = self.exp(log_std);
        let s = self.mul(std, e);
        self.add(mu, s)
    }

    /// Log-density of the sample of [`Tape::gaussian_rsample`] under its own diagonal
    /// Gaussian, summed over features (`rows x 1`):
    /// `sum_j (-noise_j^2 / 2 - log_std_j - ln(2 pi) / 2)`, since `(u - mu) / std = noise`.
    #[track_caller]
    pub fn gaussian_log_prob(&mut self, log_std: Var, noise: &Tensor<T>) -> Var {
        let half_ln_2pi = T::from_f64(0.5 * (2.0 * std::f64::consts::PI).ln());
        let half = T::from_f64(0.5);
        let c = self.constant(noise.map(|e| -half * e * e - half_ln_2pi));
        let lp = self.sub(c, log_std);
        self.sum_axis(lp, 1)
    }

    /// `sum_j ln(1 - tanh(u_j)^2)` per row (`rows x 1`), the log-Jacobian of `a = tanh(u)`, in
    /// the stable form `2 (ln 2 - u - softplus(-2u))`. The squashed log-prob is
    /// `gaussian_log_prob - tanh_log_det`.
    #[track_caller]
    pub fn tanh_log_det(&mut self, u: Var) -> Var {
        let two = T::from_f64(2.0);
        let m2u = self.mul_scalar(u, -two);
        let sp = self.softplus(m2u);
        let s = self.add(u, sp);
        let d = self.add_scalar(s, -T::from_f64(std::f64::consts::LN_2));
        let d = self.mul_scalar(d, -two);
        self.sum_axis(d, 1)
    }
}

#[cfg(test)]
mod tests {
    use crate::Tape;
    use crate::gradcheck::{uniform_away_from, uniform_tensor};
    use crate::ops::test_util::{check, shapes};

    #[test]
    fn gradcheck_sac_pieces() {
        for (i, (r, c)) in shapes(5, 4).into_iter().enumerate() {
            let s = i as u64 * 7;
            let mu = uniform_tensor(r, c, -1.0, 1.0, s);
            let ls = uniform_tensor(r, c, -2.0, 0.5, s + 1);
            let noise = uniform_tensor(r, c, -2.0, 2.0, s + 2);
            let target = uniform_tensor(r, c, -1.0, 1.0, s + 3);
            let n2 = noise.clone();
            check(
                move |t, v| t.gaussian_rsample(v[0], v[1], &n2),
                vec![mu.clone().into(), ls.clone().into()],
            );
            let n3 = noise.clone();
            check(move |t, v| t.gaussian_log_prob(v[0], &n3), vec![ls.into()]);
            // Away from u = 0, where softplus's pieces switch.
            let u = uniform_away_from(r, c, -3.0, 3.0, &[0.0], 0.05, s + 4);
            check(|t, v| t.tanh_log_det(v[0]), vec![u.into()]);
            check(|t, v| t.mse(v[0], v[1]), vec![mu.into(), target.into()]);
        }
    }

    #[test]
    fn sac_pieces_match_closed_forms() {
        let mu = uniform_tensor(2, 3, -1.0, 1.0, 1);
        let ls = uniform_tensor(2, 3, -2.0, 0.5, 2);
        let noise = uniform_tensor(2, 3, -2.0, 2.0, 3);
        let mut t = Tape::<f64>::no_grad();
        let (m, l) = (t.constant(mu.clone()), t.constant(ls.clone()));
        let u = t.gaussian_rsample(m, l, &noise);
        let lp = t.gaussian_log_prob(l, &noise);
        let ld = t.tanh_log_det(u);
        for r in 0..2 {
            let (mut lp_ref, mut ld_ref) = (0.0, 0.0);
            for c in 0..3 {
                let sd = ls.get(r, c).exp();
                let uu = mu.get(r, c) + sd * noise.get(r, c);
                assert!((t.tensor(u).get(r, c) - uu).abs() < 1e-15);
                // Normal density at uu, written out directly.
                let z = (uu - mu.get(r, c)) / sd;
                lp_ref += (-(z * z) / 2.0).exp().ln()
                    - sd.ln()
                    - (2.0 * std::f64::consts::PI).sqrt().ln();
                ld_ref += (1.0 - uu.tanh().powi(2)).ln();
            }
            assert!((t.tensor(lp).get(r, 0) - lp_ref).abs() < 1e-12);
            assert!((t.tensor(ld).get(r, 0) - ld_ref).abs() < 1e-9);
        }
    }
}
