//! The real tensor of the tape: a dense 2-D matrix (batch x features), row-major.
//!
//! `data[r * cols + c]` is row `r`, column `c`. A scalar is a 1x1 tensor; a bias is 1 x n and
//! broadcasts over rows (see `ops::elementwise`). The buffer is shared copy-on-write
//! (`Arc`), so binding a parameter onto a tape or making a constant of an input costs no
//! copy; a write to a shared buffer copies it first. Matrix products live in `ops::matmul` (and
//! their kernel in `ops::gemm`); everything here is plain loops the compiler vectorises.

use crate::Scalar;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Errors building a tensor from user data.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TensorError {
    /// The data's length is not `rows * cols`.
    #[error("tensor data has {len} elements, but shape {rows}x{cols} needs {}", rows * cols)]
    LengthMismatch {
        /// Rows asked for.
        rows: usize,
        /// Columns asked for.
        cols: usize,
        /// Elements given.
        len: usize,
    },
    /// Rows of different lengths (`Tensor::from_rows`).
    #[error("ragged rows: row {row} has {got} elements, row 0 has {expected}")]
    RaggedRows {
        /// Index of the first row whose length differs from row 0's.
        row: usize,
        /// That row's length.
        got: usize,
        /// Row 0's length.
        expected: usize,
    },
}

/// A dense row-major `rows x cols` matrix of `T`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "", try_from = "TensorRepr<T>", into = "TensorRepr<T>")]
pub struct Tensor<T: Scalar> {
    rows: usize,
    cols: usize,
    data: Arc<Vec<T>>,
}

/// The serialised form: `{"rows": r, "cols": c, "data": [row-major]}`.
#[derive(Serialize, Deserialize)]
#[serde(bound = "")]
struct TensorRepr<T: Scalar> {
    rows: usize,
    cols: usize,
    data: Vec<T>,
}

impl<T: Scalar> TryFrom<TensorRepr<T>> for Tensor<T> {
    type Error = TensorError;
    fn try_from(r: TensorRepr<T>) -> Result<Self, TensorError> {
        Tensor::from_vec(r.rows, r.cols, r.data)
    }
}

impl<T: Scalar> From<Tensor<T>> for TensorRepr<T> {
    fn from(t: Tensor<T>) -> Self {
        Self {
            rows: t.rows,
            cols: t.cols,
            data: t.into_vec(),
        }
    }
}

impl<T: Scalar> Tensor<T> {
    /// Wrap row-major `data` as a `rows x cols` tensor.
    pub fn from_vec(rows: usize, cols: usize, data: Vec<T>) -> Result<Self, TensorError> {
        if data.len() != rows * cols {
            return Err(TensorError::LengthMismatch {
                rows,
                cols,
                len: data.len(),
            });
        }
        Ok(Self {
            rows,
            cols,
            data: Arc::new(data),
        })
    }

    /// Build from nested rows (tests, small literals). All rows must have equal length.
    pub fn from_rows(rows: &[Vec<T>]) -> Result<Self, TensorError> {
        let cols = rows.first().map_or(0, Vec::len);
        let mut data = Vec::with_capacity(rows.len() * cols);
        for (row, r) in rows.iter().enumerate() {
            if r.len() != cols {
                return Err(TensorError::RaggedRows {
                    row,
                    got: r.len(),
                    expected: cols,
                });
            }
            data.extend_from_slice(r);
        }
        Ok(Self {
            rows: rows.len(),
            cols,
            data: Arc::new(data),
        })
    }

    /// All zeros.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self::full(rows, cols, T::zero())
    }

    /// Every element equal to `v`.
    pub fn full(rows: usize, cols: usize, v: T) -> Self {
        Self {
            rows,
            cols,
            data: Arc::new(vec![v; rows * cols]),
        }
    }

    /// A 1x1 tensor.
    pub fn scalar(v: T) -> Self {
        Self::full(1, 1, v)
    }

    /// Element `(r, c)` from a function of the index.
    pub fn from_fn(rows: usize, cols: usize, mut f: impl FnMut(usize, usize) -> T) -> Self {
        let mut data = Vec::with_capacity(rows * cols);
        for r in 0..rows {
            for c in 0..cols {
                data.push(f(r, c));
            }
        }
        Self {
            rows,
            cols,
            data: Arc::new(data),
        }
    }

    /// Number of rows (the batch dimension in layers).
    #[inline]
    pub fn rows(&self) -> usize {
        self.rows
    }
    /// Number of columns (features).
    #[inline]
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// `(rows, cols)`.
    #[inline]
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }
    /// Number of elements, `rows * cols`.
    #[inline]
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// Whether the tensor has no elements (a zero dimension).
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    /// Row-major elements.
    #[inline]
    pub fn data(&self) -> &[T] {
        &self.data
    }
    /// Mutable elements (copies the buffer first if it is shared).
    #[inline]
    pub fn data_mut(&mut self) -> &mut [T] {
        Arc::make_mut(&mut self.data).as_mut_slice()
    }
    /// The elements (copied only if the buffer is shared).
    pub fn into_vec(self) -> Vec<T> {
        Arc::try_unwrap(self.data).unwrap_or_else(|shared| (*shared).clone())
    }
    /// Whether two tensors share one buffer (tests of copy-on-write).
    pub fn shares_buffer(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.data, &other.data)
    }
    /// Element at row `r`, column `c` (panics out of range).
    #[inline]
    pub fn get(&self, r: usize, c: usize) -> T {
        self.data[r * self.cols + c]
    }
    /// Set the element at row `r`, column `c` (copies the buffer first if it is shared).
    #[inline]
    pub fn set(&mut self, r: usize, c: usize, v: T) {
        let cols = self.cols;
        self.data_mut()[r * cols + c] = v;
    }
    /// Row `r` as a slice.
    #[inline]
    pub fn row(&self, r: usize) -> &[T] {
        &self.data[r * self.cols..(r + 1) * self.cols]
    }
    /// The single element of a 1x1 tensor (panics otherwise: a programming error).
    #[track_caller]
    pub fn item(&self) -> T {
        assert_eq!(self.shape(), (1, 1), "item() of a non-scalar tensor");
        self.data[0]
    }

    /// Elementwise map into a new tensor.
    pub fn map(&self, f: impl Fn(T) -> T) -> Self {
        Self {
            rows: self.rows,
            cols: self.cols,
            data: Arc::new(self.data.iter().map(|&x| f(x)).collect()),
        }
    }

    /// Same-shape elementwise combination into a new tensor.
    #[track_caller]
    pub fn zip_map(&self, other: &Self, f: impl Fn(T, T) -> T) -> Self {
        assert_eq!(self.shape(), other.shape(), "zip_map shape mismatch");
        Self {
            rows: self.rows,
            cols: self.cols,
            data: Arc::new(
                self.data
                    .iter()
                    .zip(other.data.iter())
                    .map(|(&a, &b)| f(a, b))
                    .collect(),
            ),
        }
    }

    /// `self += other` (same shape; gradient accumulation).
    #[track_caller]
    pub fn add_assign(&mut self, other: &Self) {
        assert_eq!(self.shape(), other.shape(), "add_assign shape mismatch");
        for (a, &b) in self.data_mut().iter_mut().zip(other.data.iter()) {
            *a += b;
        }
    }

    /// `self *= s`.
    pub fn scale(&mut self, s: T) {
        for a in self.data_mut() {
            *a *= s;
        }
    }

    /// Sum of all elements.
    pub fn sum(&self) -> T {
        self.data.iter().copied().sum()
    }

    /// Size in bytes of the element buffer.
    pub fn nbytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<T>()
    }

    /// Largest absolute elementwise difference (tests).
    #[track_caller]
    pub fn max_abs_diff(&self, other: &Self) -> T {
        assert_eq!(self.shape(), other.shape(), "max_abs_diff shape mismatch");
        self.data
            .iter()
            .zip(other.data.iter())
            .fold(T::zero(), |m, (&a, &b)| m.max((a - b).abs()))
    }

    /// Convert precision (f64 gradient checks of f32 models, and back).
    pub fn cast<U: Scalar>(&self) -> Tensor<U> {
        Tensor {
            rows: self.rows,
            cols: self.cols,
            data: Arc::new(
                self.data
                    .iter()
                    .map(|x| U::from_f64(Scalar::to_f64(*x)))
                    .collect(),
            ),
        }
    }

    /// Sum `self` down to shape `(rows, cols)`, where each target dimension is either equal
    /// or 1: the one place where broadcast gradients are reduced back to their source shape.
    /// Returns `self` unchanged (no copy) when the shapes already agree.
    #[track_caller]
    pub fn sum_to_shape(self, rows: usize, cols: usize) -> Self {
        if self.shape() == (rows, cols) {
            return self;
        }
        self.reduced_to(rows, cols)
    }

    /// [`Tensor::sum_to_shape`] from a borrow (copies when the shapes agree).
    #[track_caller]
    pub fn reduced_to(&self, rows: usize, cols: usize) -> Self {
        if self.shape() == (rows, cols) {
            return self.clone();
        }
        assert!(
            (rows == self.rows || rows == 1) && (cols == self.cols || cols == 1),
            "cannot reduce {}x{} to {rows}x{cols}",
            self.rows,
            self.cols
        );
        let mut out = vec![T::zero(); rows * cols];
        for r in 0..self.rows {
            let ro = if rows == 1 { 0 } else { r };
            let src = self.row(r);
            if cols == 1 {
                out[ro] += src.iter().copied().sum::<T>();
            } else {
                for (o, &s) in out[ro * cols..(ro + 1) * cols].iter_mut().zip(src) {
                    *o += s;
                }
            }
        }
        Self {
            rows,
            cols,
            data: Arc::new(out),
        }
    }

    /// Repeat `self` (each dimension equal or 1) up to `(rows, cols)`.
    #[track_caller]
    pub fn broadcast_to(&self, rows: usize, cols: usize) -> Self {
        if self.shape() == (rows, cols) {
            return self.clone();
        }
        assert!(
            (self.rows == rows || self.rows == 1) && (self.cols == cols || self.cols == 1),
            "cannot broadcast {}x{} to {rows}x{cols}",
            self.rows,
            self.cols
        );
        Self::from_fn(rows, cols, |r, c| {
            self.get(
                if self.rows == 1 { 0 } else { r },
                if self.cols == 1 { 0 } else { c },
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_vec_checks_length() {
        let e = Tensor::<f64>::from_vec(2, 3, vec![0.0; 5]).unwrap_err();
        assert_eq!(
            e,
            TensorError::LengthMismatch {
                rows: 2,
                cols: 3,
                len: 5
            }
        );
    }

    #[test]
    fn clones_share_until_written() {
        let a = Tensor::<f64>::full(2, 2, 1.0);
        let mut b = a.clone();
        assert!(a.shares_buffer(&b));
        b.set(0, 0, 5.0);
        assert!(!a.shares_buffer(&b));
        assert_eq!((a.get(0, 0), b.get(0, 0)), (1.0, 5.0));
        let json = serde_json::to_string(&b).unwrap();
        assert_eq!(json, r#"{"rows":2,"cols":2,"data":[5.0,1.0,1.0,1.0]}"#);
        assert_eq!(serde_json::from_str::<Tensor<f64>>(&json).unwrap(), b);
        assert!(
            serde_json::from_str::<Tensor<f64>>(r#"{"rows":2,"cols":2,"data":[1.0]}"#).is_err()
        );
    }

    #[test]
    fn sum_to_shape_and_broadcast_are_adjoint() {
        // <broadcast(a), g> == <a, sum_to_shape(g)> for every target shape.
        let g = Tensor::<f64>::from_fn(3, 4, |r, c| (r * 4 + c) as f64 * 0.5 - 1.0);
        for (r, c) in [(1, 4), (3, 1), (1, 1), (3, 4)] {
            let a = Tensor::<f64>::from_fn(r, c, |i, j| 1.0 + i as f64 - 0.3 * j as f64);
            let lhs: f64 = a
                .broadcast_to(3, 4)
                .data()
                .iter()
                .zip(g.data())
                .map(|(x, y)| x * y)
                .sum();
            let red = g.clone().sum_to_shape(r, c);
            let rhs: f64 = a.data().iter().zip(red.data()).map(|(x, y)| x * y).sum();
            assert!((lhs - rhs).abs() < 1e-12, "{r}x{c}: {lhs} vs {rhs}");
        }
    }
}
