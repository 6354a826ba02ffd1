//! `qsac._native`, the Rust half of the `qsac` Python package (PyO3 and numpy, abi3 for
//! CPython 3.9+): the robotic arm and its vectorised form (`env`), the deterministic
//! inverse-kinematics benchmark (`benchmark`), circuits with their expectations and
//! gradients on numpy arrays (`circuit`), and the numpy argument rules they share
//! (`arrays`). The Python half (`pysrc/qsac/`) adds the Gymnasium classes and the torch layer.
//!
//! Every call that simulates releases the GIL while Rust computes.

use pyo3::prelude::*;

mod arrays;
mod benchmark;
mod circuit;
mod env;

#[pymodule]
#[pyo3(name = "_native")]
fn native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("DEFAULT_C1", qsac::rl::benchmark::DEFAULT_C1)?;
    m.add("DEFAULT_C2", qsac::rl::benchmark::DEFAULT_C2)?;
    m.add_class::<env::ArmCore>()?;
    m.add_class::<env::ArmVectorCore>()?;
    m.add_function(wrap_pyfunction!(env::arm_rollout, m)?)?;
    m.add_class::<benchmark::PyIkPolicy>()?;
    m.add_function(wrap_pyfunction!(benchmark::ik_benchmark, m)?)?;
    m.add_function(wrap_pyfunction!(benchmark::episode_seed, m)?)?;
    m.add_class::<circuit::PyCircuit>()?;
    m.add_class::<circuit::CircuitStates>()?;
    Ok(())
}
