//! Cache blocking for large states: the compiled steps grouped into passes ([`group_steps`]),
//! each pass's [`Tiling`] of the state into cache-sized tiles, and the split of state buffers
//! into the tiles' disjoint segments ([`split`]).
//!
//! A tile is `2^t` amplitudes: every low bit `[0, low)` (one contiguous segment of `2^low`
//! amplitudes) and a few high bits `high` (one segment per value of those bits, `2^|high|`
//! segments, strided). A pass applies every step of its group tile by tile, so a tile is
//! loaded from memory once per group instead of once per step; the tile's own bit order
//! (low bits first, then the high bits ascending) keeps the basis order, so a step on
//! physical bit `p` acts on tile bit [`Tiling::local`]`(p)`. High qubits are not swapped down:
//! a step on a high qubit joins a group by taking that bit into the tile (a strided gather is
//! a qubit swap that costs nothing extra, since the tile is copied into cache anyway), and a
//! step whose bits cannot join the group's tile starts the next group.

/// Which basis bits a pass's tile spans.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Tiling {
    /// Bits `[0, low)` are the contiguous part of every segment.
    pub(super) low: usize,
    /// The tile's high bits, ascending (tile bits `low..low + high.len()`).
    pub(super) high: Vec<usize>,
}

impl Tiling {
    /// Bits per tile.
    pub(super) fn bits(&self) -> usize {
        self.low + self.high.len()
    }

    /// The tile bit of physical bit `p` (which the tile must span).
    pub(super) fn local(&self, p: usize) -> usize {
        if p < self.low {
            return p;
        }
        let r = self.high.iter().position(|&h| h == p);
        self.low + r.expect("the group's bits are in its tile")
    }

    /// The tiling of a group that touches the bits of `mask`, with at most `tile_bits` bits
    /// and `max_high` high bits, the contiguous part as long as it can be; `None` when no
    /// such tile spans the bits.
    fn for_bits(mask: u64, n: usize, tile_bits: usize, max_high: usize) -> Option<Tiling> {
        let t = tile_bits.min(n);
        // The highest `low` with `low + |bits >= low| <= t` (lowering `low` by one adds at
        // most one high bit, so the first feasible one from the top is the longest).
        (0..=t).rev().find_map(|low| {
            let high: Vec<usize> = (low..n).filter(|&p| mask >> p & 1 == 1).collect();
            (high.len() <= max_high && low + high.len() <= t).then_some(Tiling { low, high })
        })
    }
}

/// A pass: the steps `steps` (indices into the compiled steps) applied tile by tile.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Group {
    pub(super) steps: std::ops::Range<usize>,
    pub(super) tiling: Tiling,
}

/// Consecutive steps grouped greedily into passes: a step joins the current group while one
/// tiling (see [`Tiling::for_bits`]) spans the bits of every step in it. `step_bits[i]` is the
/// mask of the basis bits step `i` touches (`n <= 64`).
pub(super) fn group_steps(
    n: usize,
    step_bits: &[u64],
    tile_bits: usize,
    max_high: usize,
) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    let mut mask = 0u64;
    for (i, &bits) in step_bits.iter().enumerate() {
        let grown = Tiling::for_bits(mask | bits, n, tile_bits, max_high);
        match (groups.last_mut(), grown) {
            (Some(g), Some(t)) if g.steps.end == i => {
                g.steps.end = i + 1;
                g.tiling = t;
                mask |= bits;
            }
            _ => {
                let tiling = Tiling::for_bits(bits, n, tile_bits, max_high)
                    .expect("a step touches at most two bits, and a tile spans two");
                groups.push(Group {
                    steps: i..i + 1,
                    tiling,
                });
                mask = bits;
            }
        }
    }
    groups
}

/// One tile's segments of each buffer: `[buffer][segment]`, segment `j` the amplitudes whose
/// high tile bits read `j`.
pub(super) type Tile<'a, T> = Vec<Vec<&'a mut [T]>>;

/// One buffer's segments halved on a bit: (bit clear, bit set).
type Halves<'a, T> = (Vec<&'a mut [T]>, Vec<&'a mut [T]>);

/// Split equal-length buffers of an `n`-bit state into `tiling`'s tiles, in the order of the
/// bits outside the tile (tile `k` holds the amplitudes whose outside bits, read from the
/// lowest up, spell `k`). Safe borrows only: the buffers are halved bit by bit from the top, a
/// tile bit keeping both halves in one tile, any other bit making two tiles.
pub(super) fn split<'a, T>(bufs: Vec<&'a mut [T]>, n: usize, tiling: &Tiling) -> Vec<Tile<'a, T>> {
    let mut tiles: Vec<Tile<'a, T>> = vec![bufs.into_iter().map(|b| vec![b]).collect()];
    for p in (tiling.low..n).rev() {
        let inside = tiling.high.contains(&p);
        let mut next = Vec::with_capacity(if inside { tiles.len() } else { 2 * tiles.len() });
        for tile in tiles {
            let halves: Vec<Halves<'a, T>> = tile
                .into_iter()
                .map(|segs| {
                    let mut lo = Vec::with_capacity(segs.len());
                    let mut hi = Vec::with_capacity(segs.len());
                    for s in segs {
                        let h = s.len() / 2;
                        let (a, b) = s.split_at_mut(h);
                        lo.push(a);
                        hi.push(b);
                    }
                    (lo, hi)
                })
                .collect();
            if inside {
                // Bit `p` becomes the lowest high bit so far: segment `2j + bit`.
                next.push(
                    halves
                        .into_iter()
                        .map(|(lo, hi)| lo.into_iter().zip(hi).flat_map(|(a, b)| [a, b]).collect())
                        .collect(),
                );
            } else {
                let (lo, hi): (Tile<'a, T>, Tile<'a, T>) = halves.into_iter().unzip();
                next.push(lo);
                next.push(hi);
            }
        }
        tiles = next;
    }
    // Each outside bit split every tile into neighbours, the highest first, so the lowest
    // outside bit is the fastest: the plain order.
    tiles
}

/// Copy a tile's segments into `out` (contiguous, tile order).
pub(super) fn gather<T: Copy>(segs: &[&mut [T]], out: &mut [T]) {
    let len = segs[0].len();
    for (j, s) in segs.iter().enumerate() {
        out[j * len..(j + 1) * len].copy_from_slice(s);
    }
}

/// Copy `buf` back into a tile's segments.
pub(super) fn scatter<T: Copy>(buf: &[T], segs: &mut [&mut [T]]) {
    let len = segs[0].len();
    for (j, s) in segs.iter_mut().enumerate() {
        s.copy_from_slice(&buf[j * len..(j + 1) * len]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_partition_the_state_in_basis_order() {
        // Every amplitude lands in exactly one tile, at the tile index that keeps the tile
        // bits in place: physical index = outside bits of the tile number + local bits.
        let n = 7;
        for tiling in [
            Tiling {
                low: 3,
                high: vec![],
            },
            Tiling {
                low: 2,
                high: vec![5],
            },
            Tiling {
                low: 1,
                high: vec![3, 6],
            },
            Tiling {
                low: 0,
                high: vec![0, 4],
            },
            Tiling {
                low: 7,
                high: vec![],
            },
        ] {
            let mut v: Vec<usize> = (0..1 << n).collect();
            let tiles = split(vec![&mut v[..]], n, &tiling);
            let outside: Vec<usize> = (tiling.low..n)
                .filter(|p| !tiling.high.contains(p))
                .collect();
            assert_eq!(tiles.len(), 1 << outside.len());
            for (k, tile) in tiles.iter().enumerate() {
                let mut buf = vec![0; 1 << tiling.bits()];
                gather(&tile[0], &mut buf);
                for (l, &phys) in buf.iter().enumerate() {
                    let mut want = 0;
                    for (b, &p) in outside.iter().enumerate() {
                        want |= (k >> b & 1) << p;
                    }
                    for p in 0..n {
                        if p < tiling.low || tiling.high.contains(&p) {
                            want |= (l >> tiling.local(p) & 1) << p;
                        }
                    }
                    assert_eq!(phys, want, "{tiling:?}");
                }
            }
        }
    }

    #[test]
    fn groups_take_steps_while_one_tile_spans_them() {
        // 10 bits, tiles of 6 with at most 2 high bits.
        let b = |ps: &[usize]| ps.iter().fold(0u64, |m, &p| m | 1 << p);
        let steps = [
            b(&[0]),
            b(&[5]),
            b(&[9]),
            b(&[8, 9]),
            b(&[7]),
            b(&[1, 2]),
            b(&[3]),
        ];
        let g = group_steps(10, &steps, 6, 2);
        // {0, 5, 9}: low 4 and high {5, 9}; adding {8, 9} would need a third high bit.
        assert_eq!(g[0].steps, 0..3);
        assert_eq!(
            g[0].tiling,
            Tiling {
                low: 4,
                high: vec![5, 9]
            }
        );
        assert_eq!(g[1].steps, 3..4);
        assert_eq!(
            g[1].tiling,
            Tiling {
                low: 4,
                high: vec![8, 9]
            }
        );
        assert_eq!(g[2].steps, 4..7);
        assert_eq!(
            g[2].tiling,
            Tiling {
                low: 5,
                high: vec![7]
            }
        );
        // A state no larger than a tile is one pass.
        let g = group_steps(5, &steps[..2], 6, 2);
        assert_eq!(g.len(), 1);
        assert_eq!(
            g[0].tiling,
            Tiling {
                low: 5,
                high: vec![]
            }
        );
    }
}
