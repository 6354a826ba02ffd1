//! Index drivers, one per arity: enumerate the amplitude groups a gate mixes, with the
//! insert-a-zero-bit trick, and hand each group's batch rows (unit stride) to a core.
//!
//! Wire `w` of an `n`-qubit state is bit `n - 1 - w` of the basis index (wire 0 = MSB).
//! Every basis index belongs to exactly one group, so groups touch disjoint memory and can
//! run on rayon threads without changing any result (each amplitude is computed by the same
//! arithmetic whatever the thread count: parallel runs are bit-identical to serial ones).

use super::Parallelism;
use qsac_autodiff::{Scalar, StateBatch};
use rayon::prelude::*;

/// Insert a zero bit at position `p` of `k`.
#[inline(always)]
pub fn insert_zero_bit(k: usize, p: usize) -> usize {
    let low = k & ((1usize << p) - 1);
    ((k >> p) << (p + 1)) | low
}

/// The bit position of `wire` in the basis index.
#[inline(always)]
pub fn bit_of(n_qubits: usize, wire: usize) -> usize {
    n_qubits - 1 - wire
}

/// Raw row access for the drivers. The drivers only ever hand out rows of distinct basis
/// indices at the same time, which is what makes the `&mut` slices below disjoint.
pub struct Rows<T> {
    re: *mut T,
    im: *mut T,
    batch: usize,
}

// SAFETY: `Rows` is only used by the drivers in this module, which give each basis index to
// exactly one closure call; the pointers outlive the call (borrowed from a `&mut StateBatch`).
unsafe impl<T: Send> Send for Rows<T> {}
unsafe impl<T: Send> Sync for Rows<T> {}

impl<T> Rows<T> {
    /// Rows of basis index `k`: `(re[k*batch..][..batch], im[..])`.
    ///
    /// # Safety
    /// No other live slice may cover index `k`; `k < dim`.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub unsafe fn row(&self, k: usize) -> (&mut [T], &mut [T]) {
        unsafe {
            (
                std::slice::from_raw_parts_mut(self.re.add(k * self.batch), self.batch),
                std::slice::from_raw_parts_mut(self.im.add(k * self.batch), self.batch),
            )
        }
    }
}

fn rows<T: Scalar>(s: &mut StateBatch<T>) -> Rows<T> {
    assert_eq!(s.re.len(), s.dim() * s.batch);
    assert_eq!(s.im.len(), s.dim() * s.batch);
    Rows {
        re: s.re.as_mut_ptr(),
        im: s.im.as_mut_ptr(),
        batch: s.batch,
    }
}

fn run(groups: usize, work_per_group: usize, par: Parallelism, f: impl Fn(usize) + Sync + Send) {
    match par {
        Parallelism::Rayon { min_elems } if groups * work_per_group >= min_elems && groups > 1 => {
            // At least ~4k elements per task keeps rayon overhead small.
            let min_len = (4096 / work_per_group.max(1)).max(1);
            (0..groups)
                .into_par_iter()
                .with_min_len(min_len)
                .for_each(f)
        }
        _ => (0..groups).for_each(f),
    }
}

/// One-qubit driver: for every index pair `(i0, i1)` differing in `wire`'s bit (`i0` has it
/// clear), call `f(rows(i0), rows(i1))`.
pub fn pairs<T: Scalar>(
    s: &mut StateBatch<T>,
    wire: usize,
    par: Parallelism,
    f: impl Fn((&mut [T], &mut [T]), (&mut [T], &mut [T])) + Sync + Send,
) {
    let n = s.n_qubits;
    assert!(wire < n, "wire {wire} out of range for {n} qubits");
    let p = bit_of(n, wire);
    let r = rows(s);
    let batch = s.batch;
    run(s.dim() / 2, 2 * batch, par, |k| {
        let i0 = insert_zero_bit(k, p);
        // SAFETY: i0 and i0 | 1<<p are distinct and belong to group k only.
        unsafe { f(r.row(i0), r.row(i0 | (1 << p))) }
    });
}

/// Two-qubit driver: for every group of four indices differing in the bits of `w0` (more
/// significant in the gate's local basis) and `w1`, call `f([rows(i00), rows(i01), rows(i10),
/// rows(i11)])` in local order `2*q_w0 + q_w1`.
pub fn quads<T: Scalar>(
    s: &mut StateBatch<T>,
    w0: usize,
    w1: usize,
    par: Parallelism,
    f: impl Fn([(&mut [T], &mut [T]); 4]) + Sync + Send,
) {
    let n = s.n_qubits;
    assert!(
        w0 < n && w1 < n && w0 != w1,
        "bad wires ({w0}, {w1}) for {n} qubits"
    );
    let (p0, p1) = (bit_of(n, w0), bit_of(n, w1));
    let (lo, hi) = (p0.min(p1), p0.max(p1));
    let r = rows(s);
    let batch = s.batch;
    run(s.dim() / 4, 4 * batch, par, |k| {
        let base = insert_zero_bit(insert_zero_bit(k, lo), hi);
        let (b0, b1) = (1 << p0, 1 << p1);
        // SAFETY: the four indices are distinct and belong to group k only.
        unsafe {
            f([
                r.row(base),
                r.row(base | b1),
                r.row(base | b0),
                r.row(base | b0 | b1),
            ])
        }
    });
}

/// Read-only two-state variants for contractions (serial: sums must keep a fixed order).
pub fn pairs_ro(n: usize, wire: usize, mut f: impl FnMut(usize, usize)) {
    let p = bit_of(n, wire);
    for k in 0..(1usize << n) / 2 {
        let i0 = insert_zero_bit(k, p);
        f(i0, i0 | (1 << p));
    }
}

/// Read-only four-index enumeration in the gate's local order (see [`quads`]).
pub fn quads_ro(n: usize, w0: usize, w1: usize, mut f: impl FnMut([usize; 4])) {
    let (p0, p1) = (bit_of(n, w0), bit_of(n, w1));
    let (lo, hi) = (p0.min(p1), p0.max(p1));
    for k in 0..(1usize << n) / 4 {
        let base = insert_zero_bit(insert_zero_bit(k, lo), hi);
        let (b0, b1) = (1 << p0, 1 << p1);
        f([base, base | b1, base | b0, base | b0 | b1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn insert_zero_bit_enumerates_each_pair_once() {
        for p in 0..4 {
            let mut seen = [false; 16];
            for k in 0..8 {
                let i0 = insert_zero_bit(k, p);
                assert_eq!(i0 & (1 << p), 0);
                for i in [i0, i0 | 1 << p] {
                    assert!(!seen[i]);
                    seen[i] = true;
                }
            }
            assert!(seen.iter().all(|&s| s));
        }
    }
}
