//! [`StatePool`]: the large one-sample states a [`super::FusedCircuit`] call is done with,
//! kept for its next call.
//!
//! A buffer of 32 MiB and more ([`HUGE_PAGE_MIN_BYTES`]: from 23 qubits in f32, 22 in f64)
//! is an mmap of its own, which the kernel faults in and zeroes on its first write and takes
//! back when it is freed: at 24 qubits in f32, 128 MiB a state, `clear_page` alone took 8.8%
//! of a gradient profile (2026-12-24), every call, for a state ψ and an adjoint λ that the
//! next call allocates again. A kept state is handed out as it was left; the callers
//! overwrite every amplitude before reading one (the forward's first pass starts from
//! `|0..0>` without reading the state, [`super::one_sample::Passes::forward_into`]; the
//! adjoint's readout writes all of λ), so what a state held does not reach any result.
//!
//! Smaller states are not kept: the allocator reuses their memory itself (the `qsac` binary
//! keeps freed buffers below 32 MiB in the process, `qsac_autodiff::alloc`), and a kept
//! 4 MiB buffer measured no faster at 20 qubits. At most [`KEPT`] states are kept: the
//! circuit holds their memory until it is dropped or [`super::FusedCircuit::release_states`]
//! is called.

use qsac_autodiff::alloc::HUGE_PAGE_MIN_BYTES;
use qsac_autodiff::{Scalar, StateBatch};
use std::any::Any;
use std::sync::{Mutex, PoisonError};

/// States kept at most: a gradient's ψ and λ.
const KEPT: usize = 2;

/// One-sample states of any precision and size, the most recently returned last.
pub(super) struct StatePool {
    /// Bytes of one buffer (a state's real or imaginary part) from which states are kept.
    min_bytes: usize,
    held: Mutex<Vec<Box<dyn Any + Send>>>,
}

impl Default for StatePool {
    fn default() -> Self {
        StatePool::keeping_from(HUGE_PAGE_MIN_BYTES)
    }
}

impl StatePool {
    /// A pool that keeps states whose buffers have at least `min_bytes` bytes.
    pub(super) fn keeping_from(min_bytes: usize) -> Self {
        StatePool {
            min_bytes,
            held: Mutex::new(Vec::new()),
        }
    }

    /// Whether a one-sample state of `n` qubits in `T` is kept.
    fn keeps<T: Scalar>(&self, n: usize) -> bool {
        (1usize << n) * std::mem::size_of::<T>() >= self.min_bytes
    }

    /// A one-sample state of `n` qubits with whatever amplitudes it was left holding (zero
    /// when fresh): the caller writes every amplitude before it reads one.
    pub(super) fn take<T: Scalar>(&self, n: usize) -> StateBatch<T> {
        if self.keeps::<T>(n) {
            let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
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
        if !self.keeps::<T>(state.n_qubits) || state.batch != 1 {
            return;
        }
        let mut held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
        if held.len() == KEPT {
            held.remove(0);
        }
        held.push(Box::new(state));
    }

    /// Drop every kept state.
    pub(super) fn clear(&self) {
        self.held
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clear();
    }

    /// Bytes of the kept states.
    pub(super) fn bytes(&self) -> usize {
        let held = self.held.lock().unwrap_or_else(PoisonError::into_inner);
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

    /// States from this many qubits are kept by the tests' pools (16 KiB buffers in f32).
    const FROM: usize = 12;

    fn pool() -> StatePool {
        StatePool::keeping_from(4 << FROM)
    }

    #[test]
    fn a_kept_state_is_handed_back_only_for_its_precision_and_size() {
        let pool = pool();
        let mut s = StateBatch::<f32>::zeros(FROM, 1);
        s.re[3] = 7.0;
        pool.give(s);
        assert_eq!(pool.bytes(), (2 * 4) << FROM);
        // Another precision or size is fresh (zero), and the kept state stays.
        let other = pool.take::<f64>(FROM);
        assert!(other.re.iter().all(|v| *v == 0.0));
        assert_eq!(pool.take::<f32>(FROM + 1).n_qubits, FROM + 1);
        let back = pool.take::<f32>(FROM);
        assert_eq!(back.re[3], 7.0);
        assert_eq!(pool.bytes(), 0);
    }

    #[test]
    fn small_states_are_not_kept_and_at_most_two_large_ones_are() {
        let pool = pool();
        pool.give(StateBatch::<f32>::zeros(FROM - 1, 1));
        assert_eq!(pool.bytes(), 0);
        for _ in 0..3 {
            pool.give(StateBatch::<f64>::zeros(FROM, 1));
        }
        assert_eq!(pool.bytes(), (KEPT * 2 * 8) << FROM);
        pool.clear();
        assert_eq!(pool.bytes(), 0);
        // By default, from 32 MiB a buffer: 23 qubits in f32, 22 in f64.
        let default = StatePool::default();
        assert!(!default.keeps::<f32>(22) && default.keeps::<f32>(23));
        assert!(!default.keeps::<f64>(21) && default.keeps::<f64>(22));
    }
}
