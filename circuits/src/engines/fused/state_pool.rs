//! [`StatePool`]: the large one-sample states a [`super::FusedCircuit`] call is done with,
//! kept for its next call.
//!
//! A fresh state of 24 qubits in f32 is 128 MiB from `mmap`, and the kernel faults it in
//! and zeroes it page by page on its first write: `clear_page` alone took 8.8% of a
//! 24-qubit gradient profile (2026-12-24), every call, for a state ψ and an adjoint λ that
//! the next call allocates again. A kept state is handed out as it was left; the callers
//! overwrite every amplitude before reading one (the forward's first pass starts from
//! `|0..0>` without reading the state, [`super::one_sample::Passes::forward_into`]; the
//! adjoint's readout writes all of λ), so what a state held does not reach any result.
//!
//! Below [`LARGE_MIN_QUBITS`] qubits nothing is kept (the allocator reuses small buffers
//! itself), and at most [`KEPT`] states are: the circuit holds their memory until it is
//! dropped or [`super::FusedCircuit::release_states`] is called.

use super::layout::LARGE_MIN_QUBITS;
use qsac_autodiff::{Scalar, StateBatch};
use std::any::Any;
use std::sync::{Mutex, PoisonError};

/// States kept at most: a gradient's ψ and λ.
const KEPT: usize = 2;

/// One-sample states of any precision and size, the most recently returned last.
#[derive(Default)]
pub(super) struct StatePool(Mutex<Vec<Box<dyn Any + Send>>>);

impl StatePool {
    /// A one-sample state of `n` qubits with whatever amplitudes it was left holding (zero
    /// when fresh): the caller writes every amplitude before it reads one.
    pub(super) fn take<T: Scalar>(&self, n: usize) -> StateBatch<T> {
        if n >= LARGE_MIN_QUBITS {
            let mut held = self.0.lock().unwrap_or_else(PoisonError::into_inner);
            let fits = |s: &Box<dyn Any + Send>| {
                s.downcast_ref::<StateBatch<T>>()
                    .is_some_and(|s| s.n_qubits == n && s.batch == 1)
            };
            if let Some(i) = held.iter().rposition(fits) {
                let kept = held.remove(i).downcast::<StateBatch<T>>();
                return *kept.expect("a state of T, as `fits` checked");
            }
        }
        StateBatch::zeros(n, 1)
    }

    /// Keep `state` for a later [`StatePool::take`] (the oldest kept state goes when
    /// [`KEPT`] are held).
    pub(super) fn give<T: Scalar>(&self, state: StateBatch<T>) {
        if state.n_qubits < LARGE_MIN_QUBITS || state.batch != 1 {
            return;
        }
        let mut held = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        if held.len() == KEPT {
            held.remove(0);
        }
        held.push(Box::new(state));
    }

    /// Drop every kept state.
    pub(super) fn clear(&self) {
        self.0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clear();
    }

    /// Bytes of the kept states.
    pub(super) fn bytes(&self) -> usize {
        let held = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        held.iter()
            .map(|s| {
                let one = |re: usize, im: usize, size: usize| (re + im) * size;
                if let Some(s) = s.downcast_ref::<StateBatch<f32>>() {
                    one(s.re.len(), s.im.len(), 4)
                } else if let Some(s) = s.downcast_ref::<StateBatch<f64>>() {
                    one(s.re.len(), s.im.len(), 8)
                } else {
                    0
                }
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kept_state_is_handed_back_only_for_its_precision_and_size() {
        let pool = StatePool::default();
        let mut s = StateBatch::<f32>::zeros(LARGE_MIN_QUBITS, 1);
        s.re[3] = 7.0;
        pool.give(s);
        assert_eq!(pool.bytes(), (2 * 4) << LARGE_MIN_QUBITS);
        // Another precision or size is fresh (zero), and the kept state stays.
        let other = pool.take::<f64>(LARGE_MIN_QUBITS);
        assert!(other.re.iter().all(|v| *v == 0.0));
        assert_eq!(
            pool.take::<f32>(LARGE_MIN_QUBITS + 1).n_qubits,
            LARGE_MIN_QUBITS + 1
        );
        let back = pool.take::<f32>(LARGE_MIN_QUBITS);
        assert_eq!(back.re[3], 7.0);
        assert_eq!(pool.bytes(), 0);
    }

    #[test]
    fn small_states_are_not_kept_and_at_most_two_large_ones_are() {
        let pool = StatePool::default();
        pool.give(StateBatch::<f64>::zeros(LARGE_MIN_QUBITS - 1, 1));
        assert_eq!(pool.bytes(), 0);
        for _ in 0..3 {
            pool.give(StateBatch::<f64>::zeros(LARGE_MIN_QUBITS, 1));
        }
        assert_eq!(pool.bytes(), (KEPT * 2 * 8) << LARGE_MIN_QUBITS);
        pool.clear();
        assert_eq!(pool.bytes(), 0);
    }
}
