//! The experience replay memory `D` of Algorithm 1: a fixed-capacity ring of transitions
//! `(s, a, r, s', terminated)`, preallocated, with uniform sampling from a caller's seeded RNG
//! into a reusable [`Batch`].
//!
//! Storage is one flat `f32` array (what the environments produce), one row per transition:
//! `[s (obs_dim), a (act_dim), r, s' (obs_dim), terminated]`. Pushing and sampling allocate
//! nothing: [`ReplayBuffer::sample_into`] overwrites the batch tensors in place (their buffers
//! are copy-on-write, so a tape that still holds the previous batch keeps its copy, and once the
//! tape is dropped the buffer is unique again and is reused).
//!
//! Only `terminated` is stored: a time-limit truncation is not a terminal state, so its
//! transition is stored with `terminated = false` and the target bootstraps through it.

use qsac_autodiff::{Scalar, Tensor};
use rand::RngExt;

/// Errors of the replay memory.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    /// A transition of the wrong width.
    #[error("replay buffer: {what} has {got} components, expected {expected}")]
    Width {
        /// Which part is too wide or narrow (an observation, an action, a batch row).
        what: &'static str,
        /// Its length.
        got: usize,
        /// The buffer's width for it.
        expected: usize,
    },
    /// A capacity of zero transitions.
    #[error("replay buffer: capacity must be at least 1")]
    ZeroCapacity,
    #[error(
        "replay buffer: {capacity} transitions of {width} floats is more than the {max} floats \
         (4 GiB) qsac allocates for one"
    )]
    /// A buffer larger than qsac allocates (4 GiB of floats).
    TooLarge {
        /// Transitions asked for.
        capacity: usize,
        /// Floats per transition.
        width: usize,
        /// The limit, in floats.
        max: usize,
    },
    /// Sampling from an empty buffer.
    #[error("replay buffer holds {len} transitions, a batch of {batch} needs at least one")]
    Empty {
        /// Transitions stored.
        len: usize,
        /// Rows asked for.
        batch: usize,
    },
    /// A buffer read back from a checkpoint is inconsistent.
    #[error("replay buffer data: {reason}")]
    Corrupt {
        /// What is wrong.
        reason: String,
    },
}

/// A sampled minibatch, `batch` rows each.
#[derive(Clone, Debug)]
pub struct Batch<T: Scalar> {
    /// Observations `s`, `batch x obs_dim`.
    pub obs: Tensor<T>,
    /// Actions `a` taken in `s`, `batch x act_dim`.
    pub act: Tensor<T>,
    /// Rewards `r`, `batch x 1`.
    pub rew: Tensor<T>,
    /// Next observations `s'`, `batch x obs_dim`.
    pub next_obs: Tensor<T>,
    /// 1 where `s'` is terminal (no bootstrap), else 0.
    pub terminated: Tensor<T>,
}

impl<T: Scalar> Batch<T> {
    /// A zeroed batch of `batch` rows.
    pub fn zeros(batch: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            obs: Tensor::zeros(batch, obs_dim),
            act: Tensor::zeros(batch, act_dim),
            rew: Tensor::zeros(batch, 1),
            next_obs: Tensor::zeros(batch, obs_dim),
            terminated: Tensor::zeros(batch, 1),
        }
    }

    /// Rows in the batch.
    pub fn len(&self) -> usize {
        self.obs.rows()
    }

    /// Whether the batch has no rows.
    pub fn is_empty(&self) -> bool {
        self.obs.rows() == 0
    }
}

/// Fixed-capacity ring of transitions; the oldest is overwritten when full.
#[derive(Clone, Debug)]
pub struct ReplayBuffer {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    data: Vec<f32>,
    len: usize,
    head: usize,
}

/// The most floats one replay memory may hold (4 GiB): a size read from a file is checked
/// against it before anything is allocated.
pub const MAX_FLOATS: usize = 1 << 30;

impl ReplayBuffer {
    /// Preallocates `capacity` transitions (`capacity * (2 obs_dim + act_dim + 2)` floats).
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::ZeroCapacity);
        }
        let width = obs_dim
            .checked_mul(2)
            .and_then(|w| w.checked_add(act_dim))
            .and_then(|w| w.checked_add(2));
        let floats = width.and_then(|w| w.checked_mul(capacity));
        let Some(floats) = floats.filter(|&n| n <= MAX_FLOATS) else {
            return Err(ReplayError::TooLarge {
                capacity,
                width: width.unwrap_or(usize::MAX),
                max: MAX_FLOATS,
            });
        };
        Ok(Self {
            obs_dim,
            act_dim,
            capacity,
            data: vec![0.0; floats],
            len: 0,
            head: 0,
        })
    }

    fn width(&self) -> usize {
        2 * self.obs_dim + self.act_dim + 2
    }

    /// Most transitions held; older ones are overwritten first.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions stored (at most the capacity).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no transition is stored yet.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Width of an observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Width of an action.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Stores one transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        act: &[f32],
        rew: f32,
        next_obs: &[f32],
        terminated: bool,
    ) -> Result<(), ReplayError> {
        for (what, got, expected) in [
            ("observation", obs.len(), self.obs_dim),
            ("action", act.len(), self.act_dim),
            ("next observation", next_obs.len(), self.obs_dim),
        ] {
            if got != expected {
                return Err(ReplayError::Width {
                    what,
                    got,
                    expected,
                });
            }
        }
        let w = self.width();
        let row = &mut self.data[self.head * w..(self.head + 1) * w];
        let (o, rest) = row.split_at_mut(self.obs_dim);
        let (a, rest) = rest.split_at_mut(self.act_dim);
        let (r, rest) = rest.split_at_mut(1);
        let (o2, d) = rest.split_at_mut(self.obs_dim);
        o.copy_from_slice(obs);
        a.copy_from_slice(act);
        r[0] = rew;
        o2.copy_from_slice(next_obs);
        d[0] = if terminated { 1.0 } else { 0.0 };
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// Fills `batch` with `batch.len()` transitions drawn uniformly with replacement.
    pub fn sample_into<T: Scalar, R: rand::Rng + ?Sized>(
        &self,
        batch: &mut Batch<T>,
        rng: &mut R,
    ) -> Result<(), ReplayError> {
        let n = batch.len();
        if self.len == 0 {
            return Err(ReplayError::Empty {
                len: self.len,
                batch: n,
            });
        }
        let (od, ad, w) = (self.obs_dim, self.act_dim, self.width());
        if batch.obs.cols() != od || batch.act.cols() != ad {
            return Err(ReplayError::Width {
                what: "batch",
                got: batch.obs.cols() + batch.act.cols(),
                expected: od + ad,
            });
        }
        let (obs, act, rew, nobs, term) = (
            batch.obs.data_mut(),
            batch.act.data_mut(),
            batch.rew.data_mut(),
            batch.next_obs.data_mut(),
            batch.terminated.data_mut(),
        );
        let cast = |dst: &mut [T], src: &[f32]| {
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = T::from_f64(s as f64);
            }
        };
        for b in 0..n {
            let i = rng.random_range(0..self.len);
            let row = &self.data[i * w..(i + 1) * w];
            cast(&mut obs[b * od..(b + 1) * od], &row[..od]);
            cast(&mut act[b * ad..(b + 1) * ad], &row[od..od + ad]);
            rew[b] = T::from_f64(row[od + ad] as f64);
            cast(
                &mut nobs[b * od..(b + 1) * od],
                &row[od + ad + 1..2 * od + ad + 1],
            );
            term[b] = T::from_f64(row[w - 1] as f64);
        }
        Ok(())
    }

    /// `(len, head)` and the stored rows as little-endian bytes (for checkpoints).
    pub fn to_bytes(&self) -> (usize, usize, Vec<u8>) {
        let used = &self.data[..self.len * self.width()];
        let mut out = Vec::with_capacity(used.len() * 4);
        for v in used {
            out.extend_from_slice(&v.to_le_bytes());
        }
        (self.len, self.head, out)
    }

    /// Restores the contents written by [`ReplayBuffer::to_bytes`] into this (empty or not)
    /// buffer of the same shape.
    pub fn restore(&mut self, len: usize, head: usize, bytes: &[u8]) -> Result<(), ReplayError> {
        let w = self.width();
        if len > self.capacity || head >= self.capacity || bytes.len() != len * w * 4 {
            return Err(ReplayError::Corrupt {
                reason: format!(
                    "len {len}, head {head}, {} bytes for capacity {} and row width {w}",
                    bytes.len(),
                    self.capacity
                ),
            });
        }
        for (d, c) in self.data.iter_mut().zip(bytes.chunks_exact(4)) {
            *d = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
        self.len = len;
        self.head = head;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn sizes_beyond_the_bound_are_an_error_not_an_allocation() {
        for capacity in [100_000_000_000, usize::MAX / 2, usize::MAX] {
            let Err(e) = ReplayBuffer::new(capacity, 6, 2) else {
                panic!("{capacity} transitions were accepted");
            };
            assert!(e.to_string().contains("more than"), "{e}");
        }
        assert!(ReplayBuffer::new(1000, usize::MAX, 2).is_err());
    }

    #[test]
    fn ring_overwrites_oldest_and_samples_stored_rows() {
        let mut rb = ReplayBuffer::new(3, 1, 1).unwrap();
        for k in 0..5 {
            let x = k as f32;
            rb.push(&[x], &[-x], 10.0 * x, &[x + 0.5], k % 2 == 0)
                .unwrap();
        }
        // Capacity 3: transitions 2, 3, 4 remain.
        assert_eq!(rb.len(), 3);
        let mut batch = Batch::<f64>::zeros(64, 1, 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        rb.sample_into(&mut batch, &mut rng).unwrap();
        let mut seen = [false; 5];
        for b in 0..64 {
            let x = batch.obs.get(b, 0);
            assert!((2.0..=4.0).contains(&x), "{x}");
            assert_eq!(batch.act.get(b, 0), -x);
            assert_eq!(batch.rew.get(b, 0), 10.0 * x);
            assert_eq!(batch.next_obs.get(b, 0), x + 0.5);
            assert_eq!(
                batch.terminated.get(b, 0),
                if (x as usize).is_multiple_of(2) {
                    1.0
                } else {
                    0.0
                }
            );
            seen[x as usize] = true;
        }
        // 64 uniform draws from 3 rows miss one with probability 3 (2/3)^64 < 1e-10.
        assert_eq!(seen, [false, false, true, true, true]);
    }

    #[test]
    fn sampling_reuses_the_batch_buffer_and_is_seeded() {
        let mut rb = ReplayBuffer::new(100, 2, 1).unwrap();
        for k in 0..100 {
            let x = k as f32;
            rb.push(&[x, x], &[x], x, &[x, x], false).unwrap();
        }
        let mut a = Batch::<f32>::zeros(8, 2, 1);
        let ptr = a.obs.data().as_ptr();
        let mut r1 = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        rb.sample_into(&mut a, &mut r1).unwrap();
        assert_eq!(a.obs.data().as_ptr(), ptr);
        let mut b = Batch::<f32>::zeros(8, 2, 1);
        let mut r2 = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        rb.sample_into(&mut b, &mut r2).unwrap();
        assert_eq!(a.obs, b.obs);
    }

    #[test]
    fn bytes_round_trip_and_errors() {
        let mut rb = ReplayBuffer::new(4, 2, 1).unwrap();
        for k in 0..6 {
            let x = k as f32 * 0.1;
            rb.push(&[x, -x], &[x], x, &[x, x], true).unwrap();
        }
        let (len, head, bytes) = rb.to_bytes();
        let mut back = ReplayBuffer::new(4, 2, 1).unwrap();
        back.restore(len, head, &bytes).unwrap();
        assert_eq!(back.data, rb.data);
        assert_eq!((back.len, back.head), (rb.len, rb.head));
        assert!(back.restore(5, 0, &bytes).is_err());
        assert_eq!(
            rb.push(&[1.0], &[0.0], 0.0, &[0.0, 0.0], false),
            Err(ReplayError::Width {
                what: "observation",
                got: 1,
                expected: 2
            })
        );
        assert_eq!(
            ReplayBuffer::new(0, 1, 1).unwrap_err(),
            ReplayError::ZeroCapacity
        );
    }
}
