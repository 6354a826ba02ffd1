//! How matrix products use threads: the one option a [`Tape`](crate::Tape) carries for its
//! products and the `ops::gemm` kernel reads. It sits below both the tape and the ops, so
//! neither imports the other for it.

/// How the tape's matrix products use threads.
///
/// The default is `Seq`: on the 2-core shared development machine, `benches/mlp.rs`
/// (8-256-256-1, batch 256, f32) ran 0.91-1.41 ms single-threaded against 1.14-1.62 ms with
/// `Rayon(2)` and 1.42-1.62 ms with `Auto`, over three interleaved rounds. Parallelism pays
/// only with idle cores and larger products; choose it per tape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum MatmulPar {
    /// Always single-threaded (deterministic timing, many small independent jobs).
    #[default]
    Seq,
    /// Single thread for small products, rayon's pool for products of at least
    /// [`MatmulPar::AUTO_THRESHOLD`] multiply-adds.
    Auto,
    /// Always rayon with this many threads (0: the pool's size).
    Rayon(usize),
}

impl MatmulPar {
    /// `m * n * k` from which `Auto` goes parallel.
    pub const AUTO_THRESHOLD: usize = 1 << 22;

    /// Threads for an `m x k` by `k x n` product. Any count gives the same bits: each output
    /// is summed whole by one thread (`ops::gemm`).
    pub(crate) fn threads(self, m: usize, n: usize, k: usize) -> usize {
        match self {
            MatmulPar::Seq => 1,
            MatmulPar::Rayon(0) => rayon::current_num_threads(),
            MatmulPar::Rayon(t) => t,
            MatmulPar::Auto if m * n * k >= Self::AUTO_THRESHOLD => rayon::current_num_threads(),
            MatmulPar::Auto => 1,
        }
    }
}
