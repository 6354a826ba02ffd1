//! numpy arguments in and out: the float dtype a call computes in, reading an argument into an
//! owned C-order buffer (so the GIL can be released while Rust works on it), shape checks whose
//! errors name the argument and the expected shape, and arrays back to Python.
//!
//! Rules, stated once: an `ndarray` argument must be `float32` or `float64` (anything else is a
//! `TypeError`); every `ndarray` argument of one call has the same dtype, which is the dtype the
//! call computes in and returns; a non-array argument (a list, a scalar) is converted to that
//! dtype (to `float64` when no argument is an array). Non-contiguous arrays are accepted.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{
    Element, IntoPyArray, PyArrayDescrMethods, PyArrayDyn, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

/// The two float dtypes the simulator computes in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dtype {
    F32,
    F64,
}

impl Dtype {
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F32 => "float32",
            Dtype::F64 => "float64",
        }
    }
}

/// `str(obj.dtype)` (`"int64"`), for messages.
fn dtype_name(obj: &Bound<'_, PyAny>) -> String {
    obj.getattr("dtype")
        .and_then(|d| d.str())
        .map_or_else(|_| "?".into(), |s| s.to_string())
}

/// The float dtype of `obj` if it is an `ndarray`; `None` for other objects (lists, scalars).
fn array_dtype(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Option<Dtype>> {
    let Ok(arr) = obj.cast::<PyUntypedArray>() else {
        return Ok(None);
    };
    let dt = arr.dtype();
    let py = obj.py();
    if dt.is_equiv_to(&numpy::dtype::<f32>(py)) {
        Ok(Some(Dtype::F32))
    } else if dt.is_equiv_to(&numpy::dtype::<f64>(py)) {
        Ok(Some(Dtype::F64))
    } else {
        Err(PyTypeError::new_err(format!(
            "{name}: expected a float32 or float64 array, got dtype {} (convert it with .astype(np.float32) or .astype(np.float64))",
            dtype_name(obj)
        )))
    }
}

/// The dtype a call computes in: that of its `ndarray` arguments, which must agree.
pub fn common_dtype(args: &[(&str, Option<&Bound<'_, PyAny>>)]) -> PyResult<Dtype> {
    let mut found: Option<(&str, Dtype)> = None;
    for (name, obj) in args {
        let Some(obj) = obj else { continue };
        if let Some(d) = array_dtype(name, obj)? {
            match found {
                None => found = Some((name, d)),
                Some((first, fd)) if fd != d => {
                    return Err(PyTypeError::new_err(format!(
                        "{name} is {} but {first} is {}: pass every array in one dtype",
                        d.name(),
                        fd.name()
                    )));
                }
                Some(_) => {}
            }
        }
    }
    Ok(found.map_or(Dtype::F64, |(_, d)| d))
}

/// An argument read into an owned C-order buffer, with its shape.
pub struct Owned<T> {
    pub data: Vec<T>,
    pub shape: Vec<usize>,
}

/// Reads `obj` as a `T` array (after [`common_dtype`] chose `T`): arrays of another float dtype
/// are a `TypeError`, other objects go through `numpy.asarray(obj, dtype=T)`.
pub fn read<T: Element + Copy>(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<Owned<T>> {
    let py = obj.py();
    let converted;
    let obj = if obj.cast::<PyUntypedArray>().is_ok() {
        obj
    } else {
        let np = py.import("numpy")?;
        converted = np
            .call_method1("asarray", (obj, numpy::dtype::<T>(py)))
            .map_err(|e| {
                PyTypeError::new_err(format!("{name}: not convertible to a float array ({e})"))
            })?;
        &converted
    };
    let arr = obj.cast::<PyArrayDyn<T>>().map_err(|_| {
        PyTypeError::new_err(format!(
            "{name}: expected dtype {}, got {}",
            numpy::dtype::<T>(py)
                .str()
                .map_or_else(|_| "?".into(), |s| s.to_string()),
            dtype_name(obj)
        ))
    })?;
    let ro = arr.readonly();
    let shape = ro.shape().to_vec();
    // `as_slice` also accepts Fortran order, whose memory is not C order: check first.
    let data = match ro.as_slice() {
        Ok(s) if ro.is_c_contiguous() => s.to_vec(),
        _ => ro.as_array().iter().copied().collect(),
    };
    Ok(Owned { data, shape })
}

/// One dimension of an expected shape: a fixed size, or a free one with a name (`batch`).
#[derive(Clone, Copy, Debug)]
pub enum Dim {
    Is(usize),
    Any(&'static str),
}

fn show(dims: impl Iterator<Item = String>) -> String {
    let v: Vec<String> = dims.collect();
    if v.len() == 1 {
        format!("({},)", v[0])
    } else {
        format!("({})", v.join(", "))
    }
}

/// `Ok` when `got` matches `want` (free dimensions match anything); otherwise a `ValueError`
/// such as `inputs: expected shape (batch, 8), got (256, 7)`.
pub fn check_shape(name: &str, got: &[usize], want: &[Dim]) -> PyResult<()> {
    let fits = got.len() == want.len()
        && got.iter().zip(want).all(|(g, w)| match w {
            Dim::Is(n) => g == n,
            Dim::Any(_) => true,
        });
    if fits {
        return Ok(());
    }
    let want_s = show(want.iter().map(|w| match w {
        Dim::Is(n) => n.to_string(),
        Dim::Any(s) => s.to_string(),
    }));
    let got_s = show(got.iter().map(|g| g.to_string()));
    Err(PyValueError::new_err(format!(
        "{name}: expected shape {want_s}, got {got_s}"
    )))
}

/// A new numpy array of `shape` owning `data` (C order).
pub fn to_numpy<'py, T: Element>(
    py: Python<'py>,
    data: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<T>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyValueError::new_err(format!("internal shape error: {e}")))?;
    Ok(a.into_pyarray(py))
}
