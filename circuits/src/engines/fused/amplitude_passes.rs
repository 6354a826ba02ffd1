//! The cores of the amplitude layout ([`super::one_sample`]): one sample's state with its
//! amplitudes contiguous, so the SIMD lanes run across amplitudes instead of across samples.
//! A block's 2x2 on a tile bit, its backward step, and a CNOT.
//!
//! On tile bit `q` the pairs `(i, i + 2^q)` come in runs of `2^q` contiguous amplitudes. From
//! `q = 3` a run fills a register block of [`OCTET`] lanes and the lane cores of
//! [`super::lane_passes`] run on it directly. Below, a run is shorter than a register, so the low
//! cores work on [`OCTET`] consecutive amplitudes in place: each lane reads its pair's two
//! amplitudes (a fixed shuffle for each `q`, `Q` being a const generic) and computes its own
//! row of the 2x2 with the pair cores' operations, so the values are theirs bit for bit. Where
//! AVX2 + FMA run, [`super::low_avx2`] does this with one shuffle per pick (the same bits).
//!
//! **Summation order** of a backward step's anti-Hermitian sums: each of at most
//! [`ACC_LANES`] lanes keeps its own partial sum in index order, and the lanes are added in
//! lane order at the end; from `q = 3` lane `l` holds the pairs at offsets `o` of each run with
//! `o % ACC_LANES == l` (a run of `2^q` pairs is swept in pieces of at most `ACC_LANES`
//! pairs), below it lane `l` of each octet of amplitudes, only the lanes whose bit `q` is
//! clear summed (the other lane of a pair adds the same terms). The cap keeps the lanes in L1 beside the piece
//! they sum: lanes as long as the run (up to `2^14` pairs on a 2^15-amplitude tile) were
//! summed one by one in a dependency chain, which took most of a backward step's time on high
//! tile bits.

use super::lane_passes::{
    ACC_ANTI, ACC_PROBE_X, ACC_PROBE_Y, ACC_PROBE_Z, Axis, Form, FormCore, anti_terms,
    back2_shared, code_lanes, each8, rot2_form_block, rot2_shared, row_dot,
};
use crate::kernels::drivers::insert_zero_bit;
use qsac_autodiff::{Scalar, StateBatch};

/// Pairs per step of the low cores: the lane width of [`rot2`]'s register blocks.
pub(super) const OCTET: usize = 8;

/// Amplitudes per register block of the forward and backward cores under the dispatched
/// level `S`: 16 for f32 under AVX-512 (one 512-bit register), [`SCALAR_WIDTH`] at the scalar
/// level, else [`OCTET`] (f64 fills a 512-bit register at 8). Every amplitude takes the same
/// operations in the same order at any width (a block is straight-line code over its lanes,
/// no lane adds into another, and each lane of a backward step's sums is its own), so the
/// width changes no bit; runs shorter than 16 go through blocks of 8. The backward took 16 only once its sums and its
/// two updates ran in one sweep (`back2_anti`): over three sweeps, 16 wide was slower.
/// A `const fn`, for callers to pick the width in a `const` block: the width not taken is
/// then never instantiated for that level and scalar.
pub(super) const fn block_width<S: pulp::Simd, T>() -> usize {
    let lane_bytes = std::mem::size_of::<S::f32s>();
    if lane_bytes == 64 && std::mem::size_of::<T>() == 4 {
        16
    } else if lane_bytes == std::mem::size_of::<f32>() {
        SCALAR_WIDTH
    } else {
        OCTET
    }
}

/// [`block_width`] at the scalar level (`pulp::Scalar`: no AVX2, or `QSAC_SIMD=scalar`): one
/// amplitude a block. That level is there for the same bits without AVX2, not for speed, and
/// at 8 its unrolled scalar FMA calls were most of this crate's code (the tile walks' scalar
/// copies 7.6 of the unit-test binary's 18.5 MB of text, 2026-12-25) and of its compile time.
const SCALAR_WIDTH: usize = 1;

/// `(a, c) ← M (a, c)` on every pair of tile bit `q` of one sample (`re`, `im`: its
/// amplitudes), `M` of the zero pattern `form` ([`rot2_shared`]: the terms of its zero
/// entries left out) from bit 3 up; the low cores below take every entry.
#[inline(always)]
pub(super) fn rot_bit_form<T: Scalar, const W: usize>(
    re: &mut [T],
    im: &mut [T],
    q: usize,
    m: [T; 8],
    form: Form,
) {
    let h = 1usize << q;
    if h < OCTET && re.len() >= 2 * OCTET {
        match q {
            0 => return rot_low::<T, 0>(re, im, m),
            1 => return rot_low::<T, 1>(re, im, m),
            2 => return rot_low::<T, 2>(re, im, m),
            _ => {}
        }
    }
    for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
        let (r0, r1) = r.split_at_mut(h);
        let (i0, i1) = i.split_at_mut(h);
        rot2_shared::<T, W>(form, m, r0, i0, r1, i1);
    }
}

/// [`rot_bit_form`] for `2^Q < OCTET`, [`OCTET`] consecutive amplitudes at a time
/// ([`rot_in_place`], or its AVX2 form in [`super::low_avx2`]: the same bits).
#[inline(always)]
fn rot_low<T: Scalar, const Q: usize>(re: &mut [T], im: &mut [T], m: [T; 8]) {
    let c = low_coefs::<T, Q>(m);
    #[cfg(target_arch = "x86_64")]
    if super::low_avx2::rot_low::<T, Q>(re, im, &c) {
        return;
    }
    for (r, i) in re.chunks_exact_mut(OCTET).zip(im.chunks_exact_mut(OCTET)) {
        rot_in_place::<T, Q>(&c, r, i);
    }
}

/// A 2x2's coefficients per lane of an octet of amplitudes on bit `Q < 3`, `[first re, first
/// im, second re, second im]`: lane `l` is the first of its pair where bit `Q` of `l` is
/// clear (row 0 of `M`), the second where it is set (row 1); `first` multiplies the pair's
/// first amplitude, `second` its second.
#[inline(always)]
fn low_coefs<T: Scalar, const Q: usize>(m: [T; 8]) -> [[T; OCTET]; 4] {
    let row = |l: usize| if l >> Q & 1 == 1 { 4 } else { 0 };
    [0, 1, 2, 3].map(|e| std::array::from_fn(|l| m[row(l) + e]))
}

/// `M` on the pairs of bit `Q < 3` inside [`OCTET`] consecutive amplitudes, without moving
/// them: each lane reads its pair's first amplitude (lane `l & !2^Q`) and second (`l | 2^Q`)
/// and computes its own row with [`row_dot`]'s operations in [`row_dot`]'s order, so the
/// values are those of the pair cores bit for bit.
#[inline(always)]
fn rot_in_place<T: Scalar, const Q: usize>(c: &[[T; OCTET]; 4], re: &mut [T], im: &mut [T]) {
    let h = 1usize << Q;
    let xr: [T; OCTET] = re[..OCTET].try_into().expect("an octet");
    let xi: [T; OCTET] = im[..OCTET].try_into().expect("an octet");
    let mut out = [[T::zero(); OCTET]; 2];
    for l in 0..OCTET {
        let (f, s) = (l & !h, l | h);
        (out[0][l], out[1][l]) = row_dot(
            (c[0][l], c[1][l]),
            (c[2][l], c[3][l]),
            (xr[f], xi[f]),
            (xr[s], xi[s]),
        );
    }
    re[..OCTET].copy_from_slice(&out[0]);
    im[..OCTET].copy_from_slice(&out[1]);
}

/// The most lanes a backward step's sums are kept in (see the module doc): a run of `2^q`
/// pairs is swept in pieces of at most this many.
pub(super) const ACC_LANES: usize = 64;

/// The scratch a backward step accumulates in: 4 entries of [`ACC_LANES`] lanes for each of
/// a folded CNOT's two control values.
pub(super) const ACC_LEN: usize = 8 * ACC_LANES;

/// [`back2_shared`] on one run's slots (`psi`, `lam`: `[re0, im0, re1, im1]` of equal length,
/// a power of two) in pieces of at most [`ACC_LANES`] pairs, each into the same lanes of `a`
/// ([`code_lanes`] entries of `min(len, ACC_LANES)` lanes): what the code `ACC` asks for
/// ([`super::lane_passes::accum_code`]) and `D` on ψ and λ in one sweep of the piece, its
/// lanes in L1 beside it.
#[inline(always)]
fn back2_pieces<T: Scalar, const W: usize, const ACC: u8>(
    form: Form,
    d: [T; 8],
    psi: [&mut [T]; 4],
    lam: [&mut [T]; 4],
    a: &mut [T],
) {
    let (n, k) = (psi[0].len(), code_lanes(ACC));
    if n <= ACC_LANES {
        back2_shared::<T, W, ACC>(form, d, psi, lam, &mut a[..k * n]);
        return;
    }
    let a = &mut a[..k * ACC_LANES];
    for (p, l) in pieces(psi, lam, ACC_LANES) {
        back2_shared::<T, W, ACC>(form, d, p, l, a);
    }
}

/// The `w`-pair pieces of a run's slots, ψ's and λ's `[re0, im0, re1, im1]` side by side, in
/// index order.
#[inline(always)]
fn pieces<'a, T>(
    psi: [&'a mut [T]; 4],
    lam: [&'a mut [T]; 4],
    w: usize,
) -> impl Iterator<Item = ([&'a mut [T]; 4], [&'a mut [T]; 4])> {
    let [pr0, pi0, pr1, pi1] = psi;
    let [lr0, li0, lr1, li1] = lam;
    pr0.chunks_exact_mut(w)
        .zip(pi0.chunks_exact_mut(w))
        .zip(pr1.chunks_exact_mut(w))
        .zip(pi1.chunks_exact_mut(w))
        .zip(
            lr0.chunks_exact_mut(w)
                .zip(li0.chunks_exact_mut(w))
                .zip(lr1.chunks_exact_mut(w))
                .zip(li1.chunks_exact_mut(w)),
        )
        .map(|((((a0, b0), a1), b1), (((c0, e0), c1), e1))| ([a0, b0, a1, b1], [c0, e0, c1, e1]))
}

/// The runs of `2h` amplitudes of `[ψ re, ψ im, λ re, λ im]`, each split at `h` into the
/// pairs' slots: ψ's and λ's `[re0, im0, re1, im1]`, in index order.
#[inline(always)]
fn runs<T>(bufs: [&mut [T]; 4], h: usize) -> impl Iterator<Item = ([&mut [T]; 4], [&mut [T]; 4])> {
    let [pr, pi, lr, li] = bufs;
    pr.chunks_exact_mut(2 * h)
        .zip(pi.chunks_exact_mut(2 * h))
        .zip(lr.chunks_exact_mut(2 * h))
        .zip(li.chunks_exact_mut(2 * h))
        .map(move |(((pr, pi), lr), li)| {
            let (pr0, pr1) = pr.split_at_mut(h);
            let (pi0, pi1) = pi.split_at_mut(h);
            let (lr0, lr1) = lr.split_at_mut(h);
            let (li0, li1) = li.split_at_mut(h);
            ([pr0, pi0, pr1, pi1], [lr0, li0, lr1, li1])
        })
}

/// The backward step of a block on tile bit `q`: `ψ ← D ψ`, `λ ← D λ` (`D = M^†`, of the
/// zero pattern `form` from bit 3 up, as in [`rot_bit_form`]), returning the anti-Hermitian
/// lanes of `Σ ψ λ^†` before the step (in the order the module doc gives). `acc`: at least
/// [`ACC_LEN`] lanes of scratch.
#[inline(always)]
pub(super) fn back_bit_form<T: Scalar, const W: usize>(
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    acc: &mut [T],
    q: usize,
    d: [T; 8],
    form: Form,
) -> [T; 4] {
    back_bit_on::<T, W, ACC_ANTI>(
        [&mut psi.re, &mut psi.im, &mut lam.re, &mut lam.im],
        acc,
        q,
        d,
        form,
    )
}

/// [`back_bit_form`]'s step with the probe of `axis` for the sums
/// ([`super::lane_passes::Accum::Probe`]): the block's `Im Tr(P Σ ψ λ^†)` at its input, one
/// lane where `A` is four. For `q` from 3 up
/// (below, [`back_bit_form`]'s registers hold their four sums anyway).
#[inline(always)]
pub(super) fn back_bit_probe<T: Scalar, const W: usize>(
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    acc: &mut [T],
    q: usize,
    d: [T; 8],
    form: Form,
    axis: Axis,
) -> T {
    debug_assert!(1usize << q >= OCTET, "a probe from tile bit 3 up");
    let bufs = [&mut psi.re[..], &mut psi.im, &mut lam.re, &mut lam.im];
    let sums = match axis {
        Axis::X => back_bit_on::<T, W, ACC_PROBE_X>(bufs, acc, q, d, form),
        Axis::Y => back_bit_on::<T, W, ACC_PROBE_Y>(bufs, acc, q, d, form),
        Axis::Z => back_bit_on::<T, W, ACC_PROBE_Z>(bufs, acc, q, d, form),
    };
    sums[0]
}

/// [`back_bit_form`] on `[ψ re, ψ im, λ re, λ im]` of equal lengths (a state or a part of one
/// that holds whole pairs of bit `q`), the sums those of the code `ACC`
/// ([`super::lane_passes::accum_code`]; its lanes first, zeros after).
#[inline(always)]
fn back_bit_on<T: Scalar, const W: usize, const ACC: u8>(
    bufs: [&mut [T]; 4],
    acc: &mut [T],
    q: usize,
    d: [T; 8],
    form: Form,
) -> [T; 4] {
    let h = 1usize << q;
    if ACC == ACC_ANTI && h < OCTET && bufs[0].len() >= 2 * OCTET {
        match q {
            0 => return back_low::<T, 0>(bufs, d),
            1 => return back_low::<T, 1>(bufs, d),
            2 => return back_low::<T, 2>(bufs, d),
            _ => {}
        }
    }
    let lanes = h.min(ACC_LANES);
    let acc = &mut acc[..code_lanes(ACC) * lanes];
    acc.fill(T::zero());
    for (p, l) in runs(bufs, h) {
        back2_pieces::<T, W, ACC>(form, d, p, l, acc);
    }
    lane_sums::<T, ACC>(acc, lanes)
}

/// The sums of `acc`'s lanes of the code `ACC`, `lanes` per sum, zeros after them.
fn lane_sums<T: Scalar, const ACC: u8>(acc: &[T], lanes: usize) -> [T; 4] {
    std::array::from_fn(|e| {
        if e < code_lanes(ACC) {
            lane_sum(&acc[e * lanes..(e + 1) * lanes])
        } else {
            T::zero()
        }
    })
}

fn lane_sum<T: Scalar>(lanes: &[T]) -> T {
    let mut t = T::zero();
    for &v in lanes {
        t += v;
    }
    t
}

/// [`back_bit_form`] for `2^Q < OCTET`, [`OCTET`] consecutive amplitudes at a time, in place
/// as [`rot_in_place`]: every lane adds its pair's anti-Hermitian terms ([`anti_terms`]) to
/// its own sums, then `D` runs on ψ's and λ's lanes. The two lanes of a pair add the same
/// terms, so only the lanes with bit `Q` clear are summed (in lane order). The AVX2 form in
/// [`super::low_avx2`] gives the same bits.
#[inline(always)]
fn back_low<T: Scalar, const Q: usize>(bufs: [&mut [T]; 4], d: [T; 8]) -> [T; 4] {
    let c = low_coefs::<T, Q>(d);
    let mut acc = [[T::zero(); OCTET]; 4];
    let [pr, pi, lr, li] = bufs;
    #[cfg(target_arch = "x86_64")]
    let done =
        super::low_avx2::back_low::<T, Q>([&mut *pr, &mut *pi, &mut *lr, &mut *li], &c, &mut acc);
    #[cfg(not(target_arch = "x86_64"))]
    let done = false;
    if !done {
        let h = 1usize << Q;
        let octets = pr
            .chunks_exact_mut(OCTET)
            .zip(pi.chunks_exact_mut(OCTET))
            .zip(lr.chunks_exact_mut(OCTET))
            .zip(li.chunks_exact_mut(OCTET));
        for (((pr, pi), lr), li) in octets {
            for l in 0..OCTET {
                let (f, s) = (l & !h, l | h);
                let [u, v, p, q] = &mut acc;
                anti_terms(
                    [&mut u[l], &mut v[l], &mut p[l], &mut q[l]],
                    [(pr[f], pi[f]), (pr[s], pi[s])],
                    [(lr[f], li[f]), (lr[s], li[s])],
                );
            }
            rot_in_place::<T, Q>(&c, pr, pi);
            rot_in_place::<T, Q>(&c, lr, li);
        }
    }
    std::array::from_fn(|e| {
        let mut t = T::zero();
        for (l, &v) in acc[e].iter().enumerate() {
            if l >> Q & 1 == 0 {
                t += v;
            }
        }
        t
    })
}

/// A block on tile bit `q` with a CNOT from tile bit `c` folded into it
/// ([`super::one_sample`]'s `TileStep::Ctrl`): `m[0]` on the pairs whose bit `c` is clear,
/// `m[1]` on the others. The pairs of one control value come in contiguous runs (of `2^c`
/// pairs below `q`, of whole `2^c`-amplitude halves above it), each through the cores above,
/// so a folded CNOT costs no pass of its own.
#[inline(always)]
pub(super) fn rot_bit_ctrl<T: Scalar, const W: usize>(
    re: &mut [T],
    im: &mut [T],
    q: usize,
    c: usize,
    m: [[T; 8]; 2],
    forms: [Form; 2],
) {
    if c > q {
        let h = 1usize << c;
        for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
            let (r0, r1) = r.split_at_mut(h);
            let (i0, i1) = i.split_at_mut(h);
            rot_bit_form::<T, W>(r0, i0, q, m[0], forms[0]);
            rot_bit_form::<T, W>(r1, i1, q, m[1], forms[1]);
        }
        return;
    }
    let (h, s) = (1usize << q, 1usize << c);
    for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
        let (r0, r1) = r.split_at_mut(h);
        let (i0, i1) = i.split_at_mut(h);
        let subs = r0
            .chunks_exact_mut(s)
            .zip(i0.chunks_exact_mut(s))
            .zip(r1.chunks_exact_mut(s))
            .zip(i1.chunks_exact_mut(s));
        for (k, (((a, b), x), y)) in subs.enumerate() {
            rot2_shared::<T, W>(forms[k & 1], m[k & 1], a, b, x, y);
        }
    }
}

/// One gate of a [`rot_pair`]: a 2x2 on tile bit `q` for each value of the pair's other bit
/// (`m[v]`, of zero pattern `forms[v]`): one 2x2 twice for a block, a folded CNOT's two when
/// its control is that bit.
#[derive(Clone, Copy, Debug)]
pub(super) struct QuadGate<T> {
    pub(super) q: usize,
    pub(super) m: [[T; 8]; 2],
    pub(super) forms: [Form; 2],
}

/// `first`, then `second`, on two different tile bits from 3 up, in one sweep of the tile:
/// each quad of amplitudes `(i, i + 2^lo, i + 2^hi, i + 2^lo + 2^hi)` is loaded once, goes
/// through both gates in registers and is stored once, where a sweep per gate loads and
/// stores it twice. Every amplitude takes the operations of the two sweeps in their order
/// ([`rot2_regs`]), so the values are theirs bit for bit.
#[inline(always)]
pub(super) fn rot_pair<T: Scalar, const W: usize>(
    re: &mut [T],
    im: &mut [T],
    first: &QuadGate<T>,
    second: &QuadGate<T>,
) {
    let (lo, hi) = (first.q.min(second.q), first.q.max(second.q));
    assert!(
        lo >= 3 && lo < hi,
        "a pair's bits are apart and fill a register"
    );
    // Quads in runs shorter than `W` go through registers of 8 (the same operations per
    // amplitude, so the same bits); a `const` test, so that widths of 8 and less instantiate
    // no other.
    if const { W > OCTET } && (1usize << lo) < W {
        return rot_pair::<T, OCTET>(re, im, first, second);
    }
    if first.q == lo {
        pair_quads::<T, true, W>(re, im, lo, hi, first, second)
    } else {
        pair_quads::<T, false, W>(re, im, lo, hi, first, second)
    }
}

/// [`rot_pair`] with `FIRST_LO`: whether `first` is on the lower bit. A quad's slots are
/// `x{2 * (bit hi) + (bit lo)}`; a gate on `lo` pairs `(x0, x1)` (bit `hi` clear) and `(x2,
/// x3)`, one on `hi` pairs `(x0, x2)` (bit `lo` clear) and `(x1, x3)`.
#[inline(always)]
fn pair_quads<T: Scalar, const FIRST_LO: bool, const W: usize>(
    re: &mut [T],
    im: &mut [T],
    lo: usize,
    hi: usize,
    first: &QuadGate<T>,
    second: &QuadGate<T>,
) {
    type Reg<T, const W: usize> = ([T; W], [T; W]);
    #[inline(always)]
    fn gate<T: Scalar, const W: usize>(
        g: &QuadGate<T>,
        v: usize,
        x: &mut Reg<T, W>,
        y: &mut Reg<T, W>,
    ) {
        let [xr, xi, yr, yi] = rot2_regs::<T, W>(g.forms[v], &g.m[v], *x, *y);
        (*x, *y) = ((xr, xi), (yr, yi));
    }
    #[inline(always)]
    fn ld<T: Scalar, const W: usize>(r: &[T], i: &[T], o: usize) -> Reg<T, W> {
        let r: [T; W] = r[o..o + W].try_into().expect("a register block");
        let i: [T; W] = i[o..o + W].try_into().expect("a register block");
        (r, i)
    }
    #[inline(always)]
    fn st<T: Scalar, const W: usize>(r: &mut [T], i: &mut [T], o: usize, x: Reg<T, W>) {
        r[o..o + W].copy_from_slice(&x.0);
        i[o..o + W].copy_from_slice(&x.1);
    }
    let (l, h) = (1usize << lo, 1usize << hi);
    for (r, i) in re.chunks_exact_mut(2 * h).zip(im.chunks_exact_mut(2 * h)) {
        let (r0, r1) = r.split_at_mut(h);
        let (i0, i1) = i.split_at_mut(h);
        let quads = r0
            .chunks_exact_mut(2 * l)
            .zip(i0.chunks_exact_mut(2 * l))
            .zip(r1.chunks_exact_mut(2 * l))
            .zip(i1.chunks_exact_mut(2 * l));
        for (((a, b), c), d) in quads {
            let (q0r, q1r) = a.split_at_mut(l);
            let (q0i, q1i) = b.split_at_mut(l);
            let (q2r, q3r) = c.split_at_mut(l);
            let (q2i, q3i) = d.split_at_mut(l);
            for o in (0..l).step_by(W) {
                let (mut x0, mut x1) = (ld::<T, W>(q0r, q0i, o), ld::<T, W>(q1r, q1i, o));
                let (mut x2, mut x3) = (ld::<T, W>(q2r, q2i, o), ld::<T, W>(q3r, q3i, o));
                if FIRST_LO {
                    gate(first, 0, &mut x0, &mut x1);
                    gate(first, 1, &mut x2, &mut x3);
                    gate(second, 0, &mut x0, &mut x2);
                    gate(second, 1, &mut x1, &mut x3);
                } else {
                    gate(first, 0, &mut x0, &mut x2);
                    gate(first, 1, &mut x1, &mut x3);
                    gate(second, 0, &mut x0, &mut x1);
                    gate(second, 1, &mut x2, &mut x3);
                }
                st(q0r, q0i, o, x0);
                st(q1r, q1i, o, x1);
                st(q2r, q2i, o, x2);
                st(q3r, q3i, o, x3);
            }
        }
    }
}

/// One register block of pairs `(x, y)` (`(re, im)` of [`OCTET`] lanes each) through a
/// shared 2x2 `m` of zero pattern `form`: `rot2_form`'s operations lane by lane, so the
/// same bits as a sweep of [`rot2_shared`] over those pairs.
#[inline(always)]
pub(super) fn rot2_regs<T: Scalar, const W: usize>(
    form: Form,
    m: &[T; 8],
    x: ([T; W], [T; W]),
    y: ([T; W], [T; W]),
) -> [[T; W]; 4] {
    struct Core<'a, T, const W: usize> {
        m: &'a [T; 8],
        x: ([T; W], [T; W]),
        y: ([T; W], [T; W]),
    }
    impl<T: Scalar, const W: usize> FormCore for Core<'_, T, W> {
        type Out = [[T; W]; 4];
        #[inline(always)]
        fn run<const R0: u8, const R1: u8>(self) -> [[T; W]; 4] {
            // The shared coefficients broadcast to blocks: the same operations per lane.
            let mb = each8(self.m, |c| [c; W]);
            rot2_form_block::<T, R0, R1, W>(&mb, [self.x.0, self.x.1, self.y.0, self.y.1])
        }
    }
    form.run(Core::<T, W> { m, x, y })
}

/// The backward step of [`rot_bit_ctrl`] with `d[j]` the inverse of `m[j]`: the
/// anti-Hermitian sums of the pairs whose bit `c` is clear (`[0]`) and set (`[1]`), each in
/// the slots' order, before the step (or, for a probe's code `ACC`, each half's trace after
/// it, in lane 0). Each sum adds its runs' sums in index order (in at most
/// [`ACC_LANES`] lanes, as the module doc says), so it does not depend on the thread count.
///
/// The runs come from the [`runs`] iterator, the loop bodies written here: one shared helper
/// taking the run's body as a closure was measured (2026-12-24, AMD EPYC with AVX-512, 20 x 5
/// in f32) to make the adjoint gradient 20x slower, its cores no longer vectorised.
#[inline(always)]
pub(super) fn back_bit_ctrl<T: Scalar, const W: usize, const ACC: u8>(
    psi: &mut StateBatch<T>,
    lam: &mut StateBatch<T>,
    acc: &mut [T],
    q: usize,
    c: usize,
    d: [[T; 8]; 2],
    forms: [Form; 2],
) -> [[T; 4]; 2] {
    let mut out = [[T::zero(); 4]; 2];
    let bufs: [&mut [T]; 4] = [&mut psi.re, &mut psi.im, &mut lam.re, &mut lam.im];
    let (k, sums) = (code_lanes(ACC), lane_sums::<T, ACC>);
    if ACC == ACC_ANTI && c > q && (1usize << q) < OCTET {
        // The low cores keep their sums in registers: one call per half (a probe is taken
        // from bit 3 up only, [`back_bit_probe`]).
        for ([pr0, pi0, pr1, pi1], [lr0, li0, lr1, li1]) in runs(bufs, 1usize << c) {
            for (j, half) in [[pr0, pi0, lr0, li0], [pr1, pi1, lr1, li1]]
                .into_iter()
                .enumerate()
            {
                let a = back_bit_on::<T, W, ACC>(half, acc, q, d[j], forms[j]);
                for e in 0..4 {
                    out[j][e] += a[e];
                }
            }
        }
        return out;
    }
    let (h, s) = (1usize << q, 1usize << c);
    if c > q {
        // Runs of `2^q` pairs, those of each control value into one set of lane sums.
        let lanes = h.min(ACC_LANES);
        let (acc0, acc1) = acc[..2 * k * lanes].split_at_mut(k * lanes);
        acc0.fill(T::zero());
        acc1.fill(T::zero());
        for (r, (p, l)) in runs(bufs, h).enumerate() {
            // Run `r` starts at `2 r h`: its control bit is bit `c - q - 1` of `r`.
            let j = r >> (c - q - 1) & 1;
            let acc = if j == 0 { &mut *acc0 } else { &mut *acc1 };
            back2_pieces::<T, W, ACC>(forms[j], d[j], p, l, acc);
        }
        return [sums(acc0, lanes), sums(acc1, lanes)];
    }
    let lanes = s.min(ACC_LANES);
    let (acc0, acc1) = acc[..2 * k * lanes].split_at_mut(k * lanes);
    acc0.fill(T::zero());
    acc1.fill(T::zero());
    for (p, l) in runs(bufs, h) {
        let subs = pieces(p, l, s);
        for (i, (p, l)) in subs.enumerate() {
            let acc = if i & 1 == 0 { &mut *acc0 } else { &mut *acc1 };
            back2_pieces::<T, W, ACC>(forms[i & 1], d[i & 1], p, l, acc);
        }
    }
    [sums(acc0, lanes), sums(acc1, lanes)]
}

/// The anti-Hermitian part `[Im R00, Im R11, Re R01 - Re R10, Im R01 + Im R10]` of `X R X`
/// from that of `R`: the sums of pairs read in swapped slots.
pub(super) fn anti_swapped<T: Scalar>(a: [T; 4]) -> [T; 4] {
    [a[1], a[0], -a[2], a[3]]
}

/// CNOT on tile bits: swap the amplitudes with control bit `qc` set and target bit `qt`
/// clear with their partners. From bit 3 up the swapped amplitudes come in contiguous runs
/// of `2^min(qc, qt)`, swapped slice by slice; below, an octet at a time ([`swap_low`]).
#[inline(always)]
pub(super) fn swap_bits<T: Scalar>(v: &mut [T], qc: usize, qt: usize) {
    let (lo, hi) = (qc.min(qt), qc.max(qt));
    let run = 1usize << lo;
    if run < OCTET && v.len() >= 2 * OCTET {
        return swap_low(v, qc, qt);
    }
    if run < OCTET {
        for k in 0..v.len() / 4 {
            let i = insert_zero_bit(insert_zero_bit(k, lo), hi) | 1 << qc;
            v.swap(i, i | 1 << qt);
        }
        return;
    }
    let step = 1usize << qt;
    for r in 0..v.len() / 4 / run {
        let i = insert_zero_bit(insert_zero_bit(r * run, lo), hi) | 1 << qc;
        let (a, b) = v.split_at_mut(i + step);
        a[i..i + run].swap_with_slice(&mut b[..run]);
    }
}

/// [`swap_bits`] with a bit below 3, on a tile of at least two octets, an octet (`OCTET`
/// consecutive amplitudes) at a time with the bits as const generics, so that each case is a
/// fixed shuffle or blend of registers: an element-wise loop here (index arithmetic and a
/// scalar swap per amplitude) took a large share of the random circuits' backward passes,
/// measured with `perf` (2026-12-24).
#[inline(always)]
fn swap_low<T: Scalar>(v: &mut [T], qc: usize, qt: usize) {
    match (qc, qt) {
        (0, 1) => permute_octets::<T, 0, 1>(v),
        (0, 2) => permute_octets::<T, 0, 2>(v),
        (1, 0) => permute_octets::<T, 1, 0>(v),
        (1, 2) => permute_octets::<T, 1, 2>(v),
        (2, 0) => permute_octets::<T, 2, 0>(v),
        (2, 1) => permute_octets::<T, 2, 1>(v),
        (_, 0) => flip_octets::<T, 0>(v, qc),
        (_, 1) => flip_octets::<T, 1>(v, qc),
        (_, 2) => flip_octets::<T, 2>(v, qc),
        (0, _) => blend_octets::<T, 0>(v, qt),
        (1, _) => blend_octets::<T, 1>(v, qt),
        (2, _) => blend_octets::<T, 2>(v, qt),
        _ => unreachable!("swap_low takes a CNOT with a bit below 3"),
    }
}

/// Both bits inside an octet: the same permutation of every octet.
#[inline(always)]
fn permute_octets<T: Scalar, const QC: usize, const QT: usize>(v: &mut [T]) {
    for o in v.chunks_exact_mut(OCTET) {
        let a: [T; OCTET] = (&*o).try_into().expect("an octet");
        let p: [T; OCTET] =
            std::array::from_fn(|j| a[if j >> QC & 1 == 1 { j ^ 1 << QT } else { j }]);
        o.copy_from_slice(&p);
    }
}

/// Target bit `QT` inside an octet, control bit `qc` (3 or more) above: the octets whose
/// amplitudes have the control set swap their halves of bit `QT`.
#[inline(always)]
fn flip_octets<T: Scalar, const QT: usize>(v: &mut [T], qc: usize) {
    let half = 1usize << qc;
    for chunk in v.chunks_exact_mut(2 * half) {
        for o in chunk[half..].chunks_exact_mut(OCTET) {
            let a: [T; OCTET] = (&*o).try_into().expect("an octet");
            let p: [T; OCTET] = std::array::from_fn(|j| a[j ^ 1 << QT]);
            o.copy_from_slice(&p);
        }
    }
}

/// Control bit `QC` inside an octet, target bit `qt` (3 or more) above: the octet pairs
/// `2^qt` apart exchange the amplitudes whose bit `QC` is set.
#[inline(always)]
fn blend_octets<T: Scalar, const QC: usize>(v: &mut [T], qt: usize) {
    #[cfg(target_arch = "x86_64")]
    if super::low_avx2::blend_octets::<T, QC>(v, qt) {
        return;
    }
    let half = 1usize << qt;
    for chunk in v.chunks_exact_mut(2 * half) {
        let (lo, hi) = chunk.split_at_mut(half);
        for (x, y) in lo.chunks_exact_mut(OCTET).zip(hi.chunks_exact_mut(OCTET)) {
            let a: [T; OCTET] = (&*x).try_into().expect("an octet");
            let b: [T; OCTET] = (&*y).try_into().expect("an octet");
            let set = |j: usize| j >> QC & 1 == 1;
            let a2: [T; OCTET] = std::array::from_fn(|j| if set(j) { b[j] } else { a[j] });
            let b2: [T; OCTET] = std::array::from_fn(|j| if set(j) { a[j] } else { b[j] });
            x.copy_from_slice(&a2);
            y.copy_from_slice(&b2);
        }
    }
}

#[cfg(test)]
mod tests {
    //! The low cores against the run cores they stand in for, at every low bit, the
    //! slice-swapping CNOT against the element-wise one, folded CNOTs and sparse forms
    //! against the steps they stand for.
    use super::super::lane_passes::{dagger8, entries, rot2};
    use super::*;
    use crate::ir::gate::Gate;
    use crate::kernels::structure_loops::Shared;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_state(rng: &mut ChaCha8Rng, bits: usize) -> StateBatch<f64> {
        let mut s = StateBatch::zeros(bits, 1);
        for v in s.re.iter_mut().chain(s.im.iter_mut()) {
            *v = rng.random_range(-1.0..1.0);
        }
        s
    }

    /// The run cores' result for bit `q`, however short the runs.
    fn rot_runs(s: &mut StateBatch<f64>, q: usize, m: [f64; 8]) {
        let h = 1 << q;
        for (r, i) in
            s.re.chunks_exact_mut(2 * h)
                .zip(s.im.chunks_exact_mut(2 * h))
        {
            let (r0, r1) = r.split_at_mut(h);
            let (i0, i1) = i.split_at_mut(h);
            rot2(m.map(Shared), r0, i0, r1, i1);
        }
    }

    #[test]
    fn low_cores_match_the_run_cores() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let m: [f64; 8] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        for bits in [4, 5, 7] {
            for q in 0..3 {
                let s0 = random_state(&mut rng, bits);
                let (mut a, mut b) = (s0.clone(), s0.clone());
                rot_bit_form::<_, OCTET>(&mut a.re, &mut a.im, q, m, Form::Full);
                rot_runs(&mut b, q, m);
                // Same arithmetic per pair: the same bits.
                assert_eq!(a.re, b.re, "bits {bits} q {q}");
                assert_eq!(a.im, b.im, "bits {bits} q {q}");

                let (mut p, mut l) = (s0.clone(), random_state(&mut rng, bits));
                let (mut p2, mut l2) = (p.clone(), l.clone());
                let mut acc = vec![0.0; ACC_LEN];
                let got = back_bit_form::<_, OCTET>(&mut p, &mut l, &mut acc, q, m, Form::Full);
                // The reference: the anti-Hermitian sums pair by pair, then `D` by runs.
                let mut want = [0.0; 4];
                let h = 1 << q;
                for k in 0..(1 << (bits - 1)) {
                    let i = insert_zero_bit(k, q);
                    let x = [(p2.re[i], p2.im[i]), (p2.re[i + h], p2.im[i + h])];
                    let y = [(l2.re[i], l2.im[i]), (l2.re[i + h], l2.im[i + h])];
                    let [u, v, pp, qq] = &mut want;
                    anti_terms([u, v, pp, qq], x, y);
                }
                for e in 0..4 {
                    assert!((got[e] - want[e]).abs() < 1e-12, "bits {bits} q {q} e {e}");
                }
                rot_runs(&mut p2, q, m);
                rot_runs(&mut l2, q, m);
                assert_eq!((p.re, p.im, l.re, l.im), (p2.re, p2.im, l2.re, l2.im));
            }
        }
    }

    /// The low cores on `s` (forward) and on `(s, l)` (backward) at the calling thread's level.
    fn low_steps<T: Scalar>(s: &StateBatch<T>, l: &StateBatch<T>, q: usize, m: [T; 8]) -> Vec<T> {
        let (mut a, mut p, mut l) = (s.clone(), s.clone(), l.clone());
        rot_bit_form::<_, OCTET>(&mut a.re, &mut a.im, q, m, Form::Full);
        let mut acc = vec![T::zero(); ACC_LEN];
        let sums = back_bit_form::<_, OCTET>(&mut p, &mut l, &mut acc, q, m, Form::Full);
        [a.re, a.im, p.re, p.im, l.re, l.im, sums.to_vec()].concat()
    }

    fn same_bits_at_every_level<T: Scalar>(rng: &mut ChaCha8Rng) {
        use qsac_autodiff::simd::{SimdLevel, with_level};
        let m: [T; 8] = std::array::from_fn(|_| T::from_f64(rng.random_range(-1.0..1.0)));
        let cast = |s: StateBatch<f64>| {
            let mut t = StateBatch::<T>::zeros(s.n_qubits, 1);
            for (d, v) in t.re.iter_mut().zip(&s.re).chain(t.im.iter_mut().zip(&s.im)) {
                *d = T::from_f64(*v);
            }
            t
        };
        for bits in [4, 6] {
            for q in 0..3 {
                let (s, l) = (cast(random_state(rng, bits)), cast(random_state(rng, bits)));
                let best = low_steps(&s, &l, q, m);
                let scalar = with_level(SimdLevel::Scalar, || low_steps(&s, &l, q, m));
                let bits_of = |v: &[T]| {
                    v.iter()
                        .map(|x| Scalar::to_f64(*x).to_bits())
                        .collect::<Vec<_>>()
                };
                assert_eq!(
                    bits_of(&best),
                    bits_of(&scalar),
                    "{} bits {bits} q {q}",
                    T::NAME
                );
            }
        }
    }

    #[test]
    fn low_cores_give_the_same_bits_with_and_without_avx2() {
        // Where the CPU has AVX2 + FMA the hand-written cores of `low_avx2` run; the scalar
        // level runs the portable ones, which must give the same values and sums.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        same_bits_at_every_level::<f32>(&mut rng);
        same_bits_at_every_level::<f64>(&mut rng);
    }

    #[test]
    fn backward_sums_keep_at_most_acc_lanes_lanes_in_the_documented_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let m: [f64; 8] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let bits = 10;
        for q in [3, 6, 7, 9] {
            let (mut p, mut l) = (random_state(&mut rng, bits), random_state(&mut rng, bits));
            let (p0, l0) = (p.clone(), l.clone());
            let mut acc = vec![0.0; ACC_LEN];
            let got = back_bit_form::<_, OCTET>(&mut p, &mut l, &mut acc, q, m, Form::Full);
            // The module doc's order: lane `o % ACC_LANES` of each run in index order, then
            // the lanes in lane order.
            let (h, lanes) = (1usize << q, (1usize << q).min(ACC_LANES));
            let mut sums = vec![[0.0; 4]; lanes];
            for run in 0..(1usize << (bits - 1 - q)) {
                for o in 0..h {
                    let i = 2 * run * h + o;
                    let x = [(p0.re[i], p0.im[i]), (p0.re[i + h], p0.im[i + h])];
                    let y = [(l0.re[i], l0.im[i]), (l0.re[i + h], l0.im[i + h])];
                    let [u, v, pp, qq] = &mut sums[o % lanes];
                    anti_terms([u, v, pp, qq], x, y);
                }
            }
            let want: [f64; 4] = std::array::from_fn(|e| sums.iter().fold(0.0, |t, s| t + s[e]));
            assert_eq!(got, want, "q {q}");
        }
    }

    #[test]
    fn slice_swaps_match_element_swaps() {
        // In both types: the AVX2 blends of `low_avx2` take f32 and f64 apart.
        fn check<T: Scalar>() {
            let bits = 7;
            let v0: Vec<T> = (0..1 << bits).map(|i| T::from_f64(i as f64)).collect();
            for qc in 0..bits {
                for qt in (0..bits).filter(|&t| t != qc) {
                    let mut a = v0.clone();
                    swap_bits(&mut a, qc, qt);
                    let want: Vec<T> = (0..1usize << bits)
                        .map(|i| {
                            let j = if i >> qc & 1 == 1 { i ^ 1 << qt } else { i };
                            T::from_f64(j as f64)
                        })
                        .collect();
                    assert_eq!(a, want, "{} qc {qc} qt {qt}", T::NAME);
                }
            }
        }
        check::<f32>();
        check::<f64>();
    }

    #[test]
    fn a_folded_cnot_is_the_block_then_the_swap_bit_for_bit() {
        // Block on q, then CNOT c -> q: one sweep with `X M` where c reads 1, the same
        // arithmetic as the two sweeps; and its backward step, whose sums on the control's
        // pairs read in swapped slots, against the CNOT undone then the block's backward step.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let m: [f64; 8] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        let xm = [m[4], m[5], m[6], m[7], m[0], m[1], m[2], m[3]];
        let bits = 7;
        for (q, c) in [(0, 4), (2, 5), (3, 6), (5, 3), (6, 4), (4, 0), (1, 2)] {
            let s0 = random_state(&mut rng, bits);
            let (mut a, mut b) = (s0.clone(), s0.clone());
            rot_bit_ctrl::<_, OCTET>(&mut a.re, &mut a.im, q, c, [m, xm], [Form::Full; 2]);
            rot_bit_form::<_, OCTET>(&mut b.re, &mut b.im, q, m, Form::Full);
            swap_bits(&mut b.re, c, q);
            swap_bits(&mut b.im, c, q);
            assert_eq!((&a.re, &a.im), (&b.re, &b.im), "q {q} c {c}");

            let (mut p, mut l) = (a.clone(), random_state(&mut rng, bits));
            let (mut p2, mut l2) = (p.clone(), l.clone());
            let mut acc = vec![0.0; ACC_LEN];
            let [a0, a1] = back_bit_ctrl::<_, OCTET, ACC_ANTI>(
                &mut p,
                &mut l,
                &mut acc,
                q,
                c,
                [m, xm].map(dagger8),
                [Form::Full; 2],
            );
            for v in [&mut p2.re, &mut p2.im, &mut l2.re, &mut l2.im] {
                swap_bits(v, c, q);
            }
            let want =
                back_bit_form::<_, OCTET>(&mut p2, &mut l2, &mut acc, q, dagger8(m), Form::Full);
            let swapped = anti_swapped(a1);
            for e in 0..4 {
                let got = a0[e] + swapped[e];
                assert!((got - want[e]).abs() < 1e-12, "q {q} c {c} e {e}");
            }
            assert!(
                p.max_abs_diff(&p2) < 1e-14 && l.max_abs_diff(&l2) < 1e-14,
                "q {q} c {c}"
            );
        }
    }

    #[test]
    fn sparse_forms_are_the_full_sweep_up_to_the_sign_of_a_zero() {
        // Each rotation gate's 2x2, and its rows and its columns swapped (a folded CNOT), has
        // the form its zeros say, and the sweep and backward step of that form give the
        // values (`==`: -0 equals 0) of the full ones.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let bits = 8;
        for (gate, want) in [
            (Gate::Rx, [Form::RealDiagonal, Form::RealOffDiagonal]),
            (Gate::Ry, [Form::Real, Form::Real]),
            (Gate::Rz, [Form::Diagonal, Form::OffDiagonal]),
            (Gate::H, [Form::Real, Form::Real]),
            (Gate::U3, [Form::Full, Form::Full]),
        ] {
            let angles: Vec<f64> = (0..gate.n_angles())
                .map(|_| rng.random_range(-3.0..3.0))
                .collect();
            let m: [f64; 8] = entries(&gate.matrix(&angles));
            let rows = [m[4], m[5], m[6], m[7], m[0], m[1], m[2], m[3]];
            let cols = [m[2], m[3], m[0], m[1], m[6], m[7], m[4], m[5]];
            assert_eq!(Form::of(&m), want[0], "{gate:?}");
            assert_eq!(Form::of(&rows), want[1], "{gate:?} X M");
            assert_eq!(Form::of(&cols), want[1], "{gate:?} M X");
            for (mat, form) in [(m, want[0]), (rows, want[1]), (cols, want[1])] {
                for q in [3, 5, 7] {
                    let s0 = random_state(&mut rng, bits);
                    let (mut a, mut b) = (s0.clone(), s0.clone());
                    rot_bit_form::<_, OCTET>(&mut a.re, &mut a.im, q, mat, form);
                    rot_bit_form::<_, OCTET>(&mut b.re, &mut b.im, q, mat, Form::Full);
                    assert!(a.re == b.re && a.im == b.im, "{gate:?} {form:?} q {q}");
                    let l0 = random_state(&mut rng, bits);
                    let (mut p, mut l, mut p2, mut l2) = (a.clone(), l0.clone(), a, l0);
                    let mut acc = vec![0.0; ACC_LEN];
                    let d = dagger8(mat);
                    let got = back_bit_form::<_, OCTET>(&mut p, &mut l, &mut acc, q, d, form);
                    let full =
                        back_bit_form::<_, OCTET>(&mut p2, &mut l2, &mut acc, q, d, Form::Full);
                    assert_eq!(got, full, "{gate:?} {form:?} q {q}");
                    assert!(p.re == p2.re && p.im == p2.im && l.re == l2.re && l.im == l2.im);
                }
            }
        }
    }

    #[test]
    fn a_pair_sweep_is_its_two_sweeps_bit_for_bit() {
        // Two gates on bits from 3 up, each a rotation's block (its sparse form) or a block
        // with a CNOT from the other's bit folded in, in either order of bits, in f32 and f64:
        // one sweep of `rot_pair` gives the bits of the two sweeps one after the other.
        fn check<T: Scalar>(rng: &mut ChaCha8Rng) {
            let bits = 9;
            let gates = [Gate::Rx, Gate::Ry, Gate::Rz, Gate::U3];
            let gate = |rng: &mut ChaCha8Rng| {
                let g = gates[rng.random_range(0..gates.len())];
                let angles: Vec<f64> = (0..g.n_angles())
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                let m: [f64; 8] = entries(&g.matrix(&angles));
                m.map(T::from_f64)
            };
            for (qa, qb) in [(3, 4), (4, 3), (3, 8), (8, 5), (6, 7)] {
                for ctrl in [[false, false], [true, false], [false, true], [true, true]] {
                    let (ma, mb) = (gate(rng), gate(rng));
                    // A folded CNOT's second 2x2: `X M` (rows swapped).
                    let xm = |m: [T; 8]| [m[4], m[5], m[6], m[7], m[0], m[1], m[2], m[3]];
                    let quad = |q: usize, m: [T; 8], ctrl: bool| {
                        let m = if ctrl { [m, xm(m)] } else { [m, m] };
                        QuadGate {
                            q,
                            m,
                            forms: m.map(|m| Form::of(&m)),
                        }
                    };
                    let (a, b) = (quad(qa, ma, ctrl[0]), quad(qb, mb, ctrl[1]));
                    let mut re: Vec<T> = (0..1 << bits)
                        .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
                        .collect();
                    let mut im: Vec<T> = (0..1 << bits)
                        .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
                        .collect();
                    let (mut re2, mut im2) = (re.clone(), im.clone());
                    // The pair in blocks of 16 (f32 under AVX-512) against the two sweeps
                    // in blocks of 8: the width changes no bit either.
                    let (mut re8, mut im8) = (re.clone(), im.clone());
                    rot_pair::<_, 16>(&mut re, &mut im, &a, &b);
                    rot_pair::<_, OCTET>(&mut re8, &mut im8, &a, &b);
                    for (g, other, ctrl) in [(&a, qb, ctrl[0]), (&b, qa, ctrl[1])] {
                        if ctrl {
                            rot_bit_ctrl::<_, OCTET>(&mut re2, &mut im2, g.q, other, g.m, g.forms);
                        } else {
                            rot_bit_form::<_, OCTET>(&mut re2, &mut im2, g.q, g.m[0], g.forms[0]);
                        }
                    }
                    let bits_of = |v: &[T]| {
                        v.iter()
                            .map(|x| Scalar::to_f64(*x).to_bits())
                            .collect::<Vec<_>>()
                    };
                    assert!(
                        bits_of(&re) == bits_of(&re2) && bits_of(&im) == bits_of(&im2),
                        "bits {qa} {qb} ctrl {ctrl:?}"
                    );
                    assert!(
                        bits_of(&re8) == bits_of(&re2) && bits_of(&im8) == bits_of(&im2),
                        "bits {qa} {qb} ctrl {ctrl:?}, blocks of 8"
                    );
                }
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        check::<f32>(&mut rng);
        check::<f64>(&mut rng);
    }

    #[test]
    fn the_cores_give_the_same_bits_in_blocks_of_16_as_of_8() {
        // A block (each rotation's sparse form and a full one) and a block with a folded
        // CNOT, on every tile bit from 0 up of a 10-bit tile, control below and above: the
        // cores in blocks of 16 (f32 under AVX-512, [`block_width`]) against blocks of 8,
        // forward and backward (ψ, λ and the sums).
        fn check<T: Scalar>(rng: &mut ChaCha8Rng) {
            let bits = 10;
            let bits_of =
                |v: &[T]| -> Vec<u64> { v.iter().map(|x| Scalar::to_f64(*x).to_bits()).collect() };
            let state = |rng: &mut ChaCha8Rng| -> Vec<T> {
                (0..1 << bits)
                    .map(|_| T::from_f64(rng.random_range(-1.0..1.0)))
                    .collect()
            };
            for gate in [Gate::Rx, Gate::Ry, Gate::Rz, Gate::U3] {
                let angles: Vec<f64> = (0..gate.n_angles())
                    .map(|_| rng.random_range(-3.0..3.0))
                    .collect();
                let m: [T; 8] = entries::<f64>(&gate.matrix(&angles)).map(T::from_f64);
                let xm = [m[4], m[5], m[6], m[7], m[0], m[1], m[2], m[3]];
                let forms = [Form::of(&m), Form::of(&xm)];
                for q in 0..bits {
                    let (re, im) = (state(rng), state(rng));
                    let (mut a, mut b) = ((re.clone(), im.clone()), (re.clone(), im.clone()));
                    rot_bit_form::<T, 16>(&mut a.0, &mut a.1, q, m, forms[0]);
                    rot_bit_form::<T, OCTET>(&mut b.0, &mut b.1, q, m, forms[0]);
                    assert!(bits_of(&a.0) == bits_of(&b.0) && bits_of(&a.1) == bits_of(&b.1));
                    for c in [3, 4, 6, 9].into_iter().filter(|&c| c != q && q >= 3) {
                        let (mut a, mut b) = ((re.clone(), im.clone()), (re.clone(), im.clone()));
                        rot_bit_ctrl::<T, 16>(&mut a.0, &mut a.1, q, c, [m, xm], forms);
                        rot_bit_ctrl::<T, OCTET>(&mut b.0, &mut b.1, q, c, [m, xm], forms);
                        let same = bits_of(&a.0) == bits_of(&b.0) && bits_of(&a.1) == bits_of(&b.1);
                        assert!(same, "{gate:?} q {q} c {c} {}", T::NAME);
                    }
                    let d = dagger8(m);
                    let dforms = [Form::of(&d), Form::of(&dagger8(xm))];
                    let one_sample = |re: Vec<T>, im: Vec<T>| StateBatch {
                        n_qubits: bits,
                        batch: 1,
                        re,
                        im,
                    };
                    let lam = one_sample(state(rng), state(rng));
                    let psi = one_sample(re.clone(), im.clone());
                    let mut acc = vec![T::zero(); ACC_LEN];
                    let states_bits = |p: &StateBatch<T>, l: &StateBatch<T>| {
                        [&p.re, &p.im, &l.re, &l.im].map(|v| bits_of(v))
                    };
                    let (mut p16, mut l16) = (psi.clone(), lam.clone());
                    let (mut p8, mut l8) = (psi.clone(), lam.clone());
                    let s16 = back_bit_form::<T, 16>(&mut p16, &mut l16, &mut acc, q, d, dforms[0]);
                    let s8 = back_bit_form::<T, OCTET>(&mut p8, &mut l8, &mut acc, q, d, dforms[0]);
                    assert!(bits_of(&s16) == bits_of(&s8), "sums, {gate:?} q {q}");
                    assert!(
                        states_bits(&p16, &l16) == states_bits(&p8, &l8),
                        "{gate:?} q {q}"
                    );
                    for c in [3, 4, 6, 9].into_iter().filter(|&c| c != q && q >= 3) {
                        let ds = [d, dagger8(xm)];
                        let (mut p16, mut l16) = (psi.clone(), lam.clone());
                        let (mut p8, mut l8) = (psi.clone(), lam.clone());
                        let s16 = back_bit_ctrl::<T, 16, ACC_ANTI>(
                            &mut p16, &mut l16, &mut acc, q, c, ds, dforms,
                        );
                        let s8 = back_bit_ctrl::<T, OCTET, ACC_ANTI>(
                            &mut p8, &mut l8, &mut acc, q, c, ds, dforms,
                        );
                        let sums = s16.iter().zip(&s8).all(|(a, b)| bits_of(a) == bits_of(b));
                        assert!(sums, "sums, {gate:?} q {q} c {c}");
                        let same = states_bits(&p16, &l16) == states_bits(&p8, &l8);
                        assert!(same, "{gate:?} q {q} c {c} {}", T::NAME);
                    }
                }
            }
        }
        // f32 only: no level runs f64 in blocks of 16 ([`block_width`]), and each scalar's
        // check is about 1.4 MB of this test binary's code.
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        check::<f32>(&mut rng);
    }
}
