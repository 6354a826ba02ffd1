//! Polyak (soft) update of a target network: `target = (1 - tau) target + tau online`,
//! computed as Stable-Baselines3 does (`target *= 1 - tau; target += tau * online`).

use crate::{ParamError, ParamStore, Scalar};

/// Soft-update `target` toward `online` (same names and shapes, else an error).
pub fn polyak_update<T: Scalar>(
    target: &mut ParamStore<T>,
    online: &ParamStore<T>,
    tau: f64,
) -> Result<(), ParamError> {
    target.check_same_layout(online)?;
    let (keep, take) = (T::from_f64(1.0 - tau), T::from_f64(tau));
    for id in online.ids() {
        let src = online.get(id);
        for (t, &s) in target.get_mut(id).data_mut().iter_mut().zip(src.data()) {
            *t *= keep;
            *t += take * s;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Tensor;

    #[test]
    fn polyak_closed_form_and_layout_check() {
        let mut online = ParamStore::<f64>::new();
        online.add("w", Tensor::full(2, 2, 1.0)).unwrap();
        let mut target = online.clone();
        target.get_mut(crate::ParamId(0)).data_mut().fill(3.0);
        polyak_update(&mut target, &online, 0.25).unwrap();
        // 0.75 * 3 + 0.25 * 1 = 2.5
        assert!(
            target
                .get(crate::ParamId(0))
                .data()
                .iter()
                .all(|&x| x == 2.5)
        );
        let mut other = ParamStore::<f64>::new();
        other.add("v", Tensor::zeros(2, 2)).unwrap();
        assert!(polyak_update(&mut other, &online, 0.5).is_err());
    }
}
