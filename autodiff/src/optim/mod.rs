//! Optimisers with PyTorch's exact update rules ([`Adam`], [`Sgd`]) and the polyak soft update
//! for target networks.
//!
//! An optimiser is made for one [`crate::ParamStore`] and keeps its state aligned
//! with that store's parameter ids. `step` takes the store and the tape's gradients; a
//! parameter without a gradient is skipped, as torch skips `p.grad is None`.

pub mod adam;
pub mod polyak;
pub mod sgd;

pub use adam::{Adam, AdamConfig};
pub use polyak::polyak_update;
pub use sgd::{Sgd, SgdConfig};

use crate::{Gradients, ParamStore, Scalar, Tensor};

/// This store's gradients in id order (owned copies, so the store can then be mutated).
pub(crate) fn collect_grads<T: Scalar>(
    store: &ParamStore<T>,
    grads: &Gradients<T>,
) -> Vec<Option<Tensor<T>>> {
    store
        .ids()
        .map(|id| grads.param(store, id).cloned())
        .collect()
}

/// Trajectories against `torch.optim` in float64, from the committed vectors of
/// `scripts/optim_torch_vectors.py`.
#[cfg(test)]
mod torch_vectors {
    use super::*;
    use crate::Tape;
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Json {
        rows: usize,
        cols: usize,
        data: Vec<f64>,
    }

    impl Json {
        fn tensor(&self) -> Tensor<f64> {
            Tensor::from_vec(self.rows, self.cols, self.data.clone()).unwrap()
        }
    }

    #[derive(Deserialize)]
    struct Case {
        name: String,
        optimizer: String,
        config: serde_json::Value,
        mode: String,
        params0: Vec<Json>,
        targets: Vec<Json>,
        grads: Vec<Vec<Json>>,
        trajectory: Vec<Vec<Json>>,
    }

    #[derive(Deserialize)]
    struct File {
        cases: Vec<Case>,
    }

    enum Opt {
        Adam(Adam<f64>),
        Sgd(Sgd<f64>),
    }

    /// `L = 0.5 sum (p - target)^2` on the tape; returns the gradients in id order.
    fn quadratic_grads(
        store: &ParamStore<f64>,
        targets: &[Tensor<f64>],
    ) -> Vec<Option<Tensor<f64>>> {
        let mut tape = Tape::new();
        let mut terms = Vec::new();
        for (id, t) in store.ids().zip(targets) {
            let p = tape.param(store, id);
            let c = tape.constant(t.clone());
            let d = tape.sub(p, c);
            let s = tape.square(d);
            terms.push(tape.sum(s));
        }
        let mut l = terms[0];
        for &t in &terms[1..] {
            l = tape.add(l, t);
        }
        let l = tape.mul_scalar(l, 0.5);
        let g = tape.backward(l).unwrap();
        collect_grads(store, &g)
    }

    #[test]
    fn trajectories_equal_torch_within_1e_12() {
        let file: File =
            serde_json::from_str(include_str!("../../testdata/optim_torch.json")).unwrap();
        assert_eq!(file.cases.len(), 4);
        for case in &file.cases {
            let mut store = ParamStore::new();
            for (i, p) in case.params0.iter().enumerate() {
                store.add(format!("p{i}"), p.tensor()).unwrap();
            }
            let targets: Vec<_> = case.targets.iter().map(Json::tensor).collect();
            let mut opt = match case.optimizer.as_str() {
                "adam" => Opt::Adam(Adam::new(
                    &store,
                    serde_json::from_value(case.config.clone()).unwrap(),
                )),
                _ => Opt::Sgd(Sgd::new(
                    &store,
                    serde_json::from_value(case.config.clone()).unwrap(),
                )),
            };
            let mut worst = 0.0f64;
            for (step, expected) in case.trajectory.iter().enumerate() {
                let grads = if case.mode == "fixed" {
                    case.grads[step].iter().map(|g| Some(g.tensor())).collect()
                } else {
                    quadratic_grads(&store, &targets)
                };
                match &mut opt {
                    Opt::Adam(a) => a.step_with(&mut store, &grads),
                    Opt::Sgd(s) => s.step_with(&mut store, &grads),
                }
                for (id, e) in store.ids().zip(expected) {
                    worst = worst.max(store.get(id).max_abs_diff(&e.tensor()));
                }
            }
            assert!(worst <= 1e-12, "{}: max deviation {worst:e}", case.name);
            eprintln!("{}: max deviation from torch {worst:e}", case.name);
        }
    }
}
