//! Small cores, one per matrix structure, over the batch rows handed out by the drivers.
//!
//! Each core loops over the batch index `b` with unit stride on every array, so it
//! auto-vectorises. A coefficient is a [`Coef`]: [`Shared`] (one value for the whole batch,
//! loop invariant) or [`Lane`] (one value per sample, for input-encoding angles); the same
//! core source serves both modes by monomorphisation. Complex products are written out with
//! plain `*`/`+`: no `mul_add` (a library call for `f32` outside target-feature code).

use qsac_autodiff::Scalar;

/// A matrix coefficient as seen from inside a core loop.
pub trait Coef<T>: Copy + Send + Sync {
    /// The coefficient of sample `b`.
    fn at(self, b: usize) -> T;
    /// Restrict to `n` samples (lets the optimiser drop bounds checks).
    fn fit(self, n: usize) -> Self;
    /// Samples `o .. o + W` as an array (a vector register's worth of work).
    fn block<const W: usize>(self, o: usize) -> [T; W];
}

/// The same coefficient for every sample.
#[derive(Clone, Copy, Debug)]
pub struct Shared<T>(pub T);

/// One coefficient per sample.
#[derive(Clone, Copy, Debug)]
pub struct Lane<'a, T>(pub &'a [T]);

impl<T: Scalar> Coef<T> for Shared<T> {
    #[inline(always)]
    fn at(self, _b: usize) -> T {
        self.0
    }
    #[inline(always)]
    fn fit(self, _n: usize) -> Self {
        self
    }
    #[inline(always)]
    fn block<const W: usize>(self, _o: usize) -> [T; W] {
        [self.0; W]
    }
}

impl<T: Scalar> Coef<T> for Lane<'_, T> {
    #[inline(always)]
    fn at(self, b: usize) -> T {
        self.0[b]
    }
    #[inline(always)]
    fn fit(self, n: usize) -> Self {
        Lane(&self.0[..n])
    }
    #[inline(always)]
    fn block<const W: usize>(self, o: usize) -> [T; W] {
        self.0[o..o + W].try_into().expect("W samples")
    }
}

/// A `d x d` matrix (d = 2 or 4) of coefficients, row-major, split re/im.
#[derive(Clone, Copy, Debug)]
pub struct Mat<C, const N: usize> {
    /// Real parts, `re[r * d + c]`.
    pub re: [C; N],
    /// Imaginary parts, `im[r * d + c]`.
    pub im: [C; N],
}

impl<C: Copy, const N: usize> Mat<C, N> {
    #[inline(always)]
    fn fit<T>(self, n: usize) -> Self
    where
        C: Coef<T>,
    {
        Mat {
            re: self.re.map(|c| c.fit(n)),
            im: self.im.map(|c| c.fit(n)),
        }
    }
}

type RowMut<'a, T> = (&'a mut [T], &'a mut [T]);

/// `row *= d` (one diagonal entry).
#[inline(always)]
pub fn scale_row<T: Scalar, C: Coef<T>>(dr: C, di: C, row: RowMut<'_, T>) {
    let n = row.0.len();
    let (re, im) = (&mut row.0[..n], &mut row.1[..n]);
    let (dr, di) = (dr.fit(n), di.fit(n));
    for b in 0..n {
        let (r, i) = (re[b], im[b]);
        let (x, y) = (dr.at(b), di.at(b));
        re[b] = x * r - y * i;
        im[b] = x * i + y * r;
    }
}

/// Dense 2x2 on a pair of rows.
#[inline(always)]
pub fn dense2<T: Scalar, C: Coef<T>>(m: Mat<C, 4>, a: RowMut<'_, T>, c: RowMut<'_, T>) {
    let n = a.0.len();
    let m = m.fit(n);
    let (ar, ai) = (&mut a.0[..n], &mut a.1[..n]);
    let (cr, ci) = (&mut c.0[..n], &mut c.1[..n]);
    for b in 0..n {
        let (xr, xi, yr, yi) = (ar[b], ai[b], cr[b], ci[b]);
        let (m0r, m0i, m1r, m1i) = (m.re[0].at(b), m.im[0].at(b), m.re[1].at(b), m.im[1].at(b));
        let (m2r, m2i, m3r, m3i) = (m.re[2].at(b), m.im[2].at(b), m.re[3].at(b), m.im[3].at(b));
        ar[b] = m0r * xr - m0i * xi + m1r * yr - m1i * yi;
        ai[b] = m0r * xi + m0i * xr + m1r * yi + m1i * yr;
        cr[b] = m2r * xr - m2i * xi + m3r * yr - m3i * yi;
        ci[b] = m2r * xi + m2i * xr + m3r * yi + m3i * yr;
    }
}

/// Anti-diagonal 2x2 (`[[0, m01], [m10, 0]]`: x, y and the target block of cx, cy).
#[inline(always)]
pub fn anti2<T: Scalar, C: Coef<T>>(m01: (C, C), m10: (C, C), a: RowMut<'_, T>, c: RowMut<'_, T>) {
    let n = a.0.len();
    let (ar, ai) = (&mut a.0[..n], &mut a.1[..n]);
    let (cr, ci) = (&mut c.0[..n], &mut c.1[..n]);
    let (pr, pi, qr, qi) = (m01.0.fit(n), m01.1.fit(n), m10.0.fit(n), m10.1.fit(n));
    for b in 0..n {
        let (xr, xi, yr, yi) = (ar[b], ai[b], cr[b], ci[b]);
        let (pr, pi, qr, qi) = (pr.at(b), pi.at(b), qr.at(b), qi.at(b));
        ar[b] = pr * yr - pi * yi;
        ai[b] = pr * yi + pi * yr;
        cr[b] = qr * xr - qi * xi;
        ci[b] = qr * xi + qi * xr;
    }
}

/// Dense 4x4 on four rows (local order).
#[inline(always)]
pub fn dense4<T: Scalar, C: Coef<T>>(m: Mat<C, 16>, rows: [RowMut<'_, T>; 4]) {
    let [r0, r1, r2, r3] = rows;
    let n = r0.0.len();
    let m = m.fit(n);
    let (r0r, r0i) = (&mut r0.0[..n], &mut r0.1[..n]);
    let (r1r, r1i) = (&mut r1.0[..n], &mut r1.1[..n]);
    let (r2r, r2i) = (&mut r2.0[..n], &mut r2.1[..n]);
    let (r3r, r3i) = (&mut r3.0[..n], &mut r3.1[..n]);
    for b in 0..n {
        let xr = [r0r[b], r1r[b], r2r[b], r3r[b]];
        let xi = [r0i[b], r1i[b], r2i[b], r3i[b]];
        let mut yr = [T::zero(); 4];
        let mut yi = [T::zero(); 4];
        for r in 0..4 {
            for c in 0..4 {
                let (mr, mi) = (m.re[4 * r + c].at(b), m.im[4 * r + c].at(b));
                yr[r] += mr * xr[c] - mi * xi[c];
                yi[r] += mr * xi[c] + mi * xr[c];
            }
        }
        r0r[b] = yr[0];
        r0i[b] = yi[0];
        r1r[b] = yr[1];
        r1i[b] = yi[1];
        r2r[b] = yr[2];
        r2i[b] = yi[2];
        r3r[b] = yr[3];
        r3i[b] = yi[3];
    }
}

/// Permutation of four rows with unit phases: new row `r` = old row `perm[r]` (swap).
#[inline(always)]
pub fn permute4<T: Scalar>(perm: [usize; 4], rows: [RowMut<'_, T>; 4]) {
    let n = rows[0].0.len();
    let [r0, r1, r2, r3] = rows;
    let rr = [r0.0, r1.0, r2.0, r3.0];
    let ii = [r0.1, r1.1, r2.1, r3.1];
    for b in 0..n {
        let xr = [rr[0][b], rr[1][b], rr[2][b], rr[3][b]];
        let xi = [ii[0][b], ii[1][b], ii[2][b], ii[3][b]];
        for r in 0..4 {
            rr[r][b] = xr[perm[r]];
            ii[r][b] = xi[perm[r]];
        }
    }
}

/// `acc[b] += Re Σ_r conj(λ_r) (D ψ)_r` over `D` rows (the derivative contraction; the factor
/// 2 is applied by the caller). `lam`, `psi`: `D` rows each of `(re, im)`.
#[inline(always)]
pub fn contract<T: Scalar, C: Coef<T>, const N: usize, const D: usize>(
    m: Mat<C, N>,
    lam: [(&[T], &[T]); D],
    psi: [(&[T], &[T]); D],
    acc: &mut [T],
) {
    let n = acc.len();
    let m = m.fit(n);
    let acc = &mut acc[..n];
    let lam = lam.map(|(r, i)| (&r[..n], &i[..n]));
    let psi = psi.map(|(r, i)| (&r[..n], &i[..n]));
    // Row by row, so that each inner loop is a plain unit-stride loop over the batch.
    for r in 0..D {
        let (lr, li) = lam[r];
        for b in 0..n {
            let (mut vr, mut vi) = (T::zero(), T::zero());
            for c in 0..D {
                let (mr, mi) = (m.re[D * r + c].at(b), m.im[D * r + c].at(b));
                let (pr, pi) = (psi[c].0[b], psi[c].1[b]);
                vr += mr * pr - mi * pi;
                vi += mr * pi + mi * pr;
            }
            acc[b] += lr[b] * vr + li[b] * vi;
        }
    }
}
