//! Cache blocking for large states: the compiled steps grouped into passes ([`group_steps`]
//! in circuit order, [`schedule_steps`] with steps moved past those they commute with),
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

/// Steps grouped into passes as [`group_steps`] does, but a pass also takes later steps
/// that commute with every step it leaves for a later pass (their bits disjoint, so the two
/// act on different tensor factors: the same state up to rounding, in either order). The
/// steps move in `units` (consecutive ranges covering `0..step_bits.len()` in order, each
/// kept together and in order, so that a CNOT stays beside the blocks it folds and pairs
/// with). Each pass scans the units not yet applied in circuit order: a unit joins when no
/// unit left behind shares a bit with it and its bits are in the pass's tile (`pick` says how
/// the tile's bits are chosen); otherwise it stays, and its bits block every later unit on
/// them. Returns the order the steps are applied in (`order[k]`: the index in `step_bits` of
/// the `k`-th) and the passes as ranges of it.
pub(super) fn schedule_steps(
    n: usize,
    step_bits: &[u64],
    units: &[std::ops::Range<usize>],
    tile_bits: usize,
    max_high: usize,
    pick: PassBits,
) -> (Vec<usize>, Vec<Group>) {
    let shape = TileShape {
        n,
        tile_bits,
        max_high,
    };
    let bits_of = |u: &std::ops::Range<usize>| step_bits[u.clone()].iter().fold(0, |m, &b| m | b);
    // A unit no tile spans moves step by step (every pass must take the first unit left).
    let units: Vec<std::ops::Range<usize>> = (units.iter())
        .flat_map(|u| match shape.tiling(bits_of(u)) {
            Some(_) => vec![u.clone()],
            None => u.clone().map(|i| i..i + 1).collect(),
        })
        .collect();
    let unit_bits: Vec<u64> = units.iter().map(bits_of).collect();
    let (unit_order, unit_groups) = schedule_with(shape, &unit_bits, pick);
    let order: Vec<usize> = unit_order.iter().flat_map(|&u| units[u].clone()).collect();
    // A pass's range of units becomes its range of steps.
    let mut ends = Vec::with_capacity(unit_order.len() + 1);
    ends.push(0);
    for &u in &unit_order {
        ends.push(ends[ends.len() - 1] + units[u].len());
    }
    let groups = unit_groups
        .into_iter()
        .map(|g| Group {
            steps: ends[g.steps.start]..ends[g.steps.end],
            tiling: g.tiling,
        })
        .collect();
    (order, groups)
}

/// The bounds a pass's tile keeps to (see [`Tiling::for_bits`]).
#[derive(Clone, Copy)]
struct TileShape {
    n: usize,
    tile_bits: usize,
    max_high: usize,
}

impl TileShape {
    fn tiling(self, mask: u64) -> Option<Tiling> {
        Tiling::for_bits(mask, self.n, self.tile_bits, self.max_high)
    }
}

/// How [`schedule_steps`] picks a pass's tile bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum PassBits {
    /// Each step that joins adds its bits while one tiling spans them.
    AsTheyCome,
    /// Fixed before the scan: the first step's bits, then bit by bit the one with which the
    /// most steps join, while one tiling spans them.
    MostSteps,
}

fn schedule_with(shape: TileShape, step_bits: &[u64], pick: PassBits) -> (Vec<usize>, Vec<Group>) {
    let mut order: Vec<usize> = Vec::with_capacity(step_bits.len());
    let mut groups: Vec<Group> = Vec::new();
    let mut left: Vec<usize> = (0..step_bits.len()).collect();
    while !left.is_empty() {
        let (taken, later) = match pick {
            PassBits::AsTheyCome => {
                let mut grown = 0u64;
                scan_pass(step_bits, &left, |bits| {
                    let fits = shape.tiling(grown | bits).is_some();
                    grown |= if fits { bits } else { 0 };
                    fits
                })
            }
            PassBits::MostSteps => {
                let allowed = most_steps_bits(shape, step_bits, &left);
                scan_pass(step_bits, &left, |bits| bits & !allowed == 0)
            }
        };
        let mask = taken.iter().fold(0, |m, &i| m | step_bits[i]);
        groups.push(Group {
            steps: order.len()..order.len() + taken.len(),
            tiling: shape
                .tiling(mask)
                .expect("the first step left joins, and a tile spans a step's bits"),
        });
        order.extend(taken);
        left = later;
    }
    (order, groups)
}

/// One pass's scan of the steps `left` (circuit order): a step joins when no step left
/// behind shares a bit with it and `joins` takes its bits; returns (joined, left behind).
fn scan_pass(
    step_bits: &[u64],
    left: &[usize],
    mut joins: impl FnMut(u64) -> bool,
) -> (Vec<usize>, Vec<usize>) {
    let (mut taken, mut later) = (Vec::new(), Vec::with_capacity(left.len()));
    let mut blocked = 0u64;
    for &i in left {
        let bits = step_bits[i];
        if bits & blocked == 0 && joins(bits) {
            taken.push(i);
        } else {
            blocked |= bits;
            later.push(i);
        }
    }
    (taken, later)
}

/// [`PassBits::MostSteps`]'s tile bits for the steps `left` (circuit order).
fn most_steps_bits(shape: TileShape, step_bits: &[u64], left: &[usize]) -> u64 {
    let joining = |allowed: u64| {
        scan_pass(step_bits, left, |bits| bits & !allowed == 0)
            .0
            .len()
    };
    let mut allowed = step_bits[left[0]];
    loop {
        // The lowest of the best bits on a tie, which keeps the contiguous part long.
        let best = (0..shape.n)
            .filter(|&p| allowed >> p & 1 == 0 && shape.tiling(allowed | 1 << p).is_some())
            .map(|p| (joining(allowed | 1 << p), std::cmp::Reverse(p)))
            .max();
        match best {
            Some((_, std::cmp::Reverse(p))) => allowed |= 1 << p,
            None => return allowed,
        }
    }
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
    fn scheduled_passes_move_steps_only_past_steps_they_commute_with() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (n, tile_bits, max_high) = (12, 7, 3);
        let mut fewer = [0; 2];
        for round in 0..40 {
            let pick = [PassBits::AsTheyCome, PassBits::MostSteps][round % 2];
            // One- and two-bit steps on random bits, as a random circuit's blocks and CNOTs.
            let steps: Vec<u64> = (0..60)
                .map(|_| {
                    let a = rng.random_range(0..n);
                    let b = rng.random_range(0..n);
                    if rng.random_bool(0.4) {
                        1 << a | 1 << b
                    } else {
                        1 << a
                    }
                })
                .collect();
            // Units of one to three steps.
            let mut units = Vec::new();
            while units.last().map_or(0, |u: &std::ops::Range<usize>| u.end) < steps.len() {
                let start = units.last().map_or(0, |u| u.end);
                let end = (start + rng.random_range(1..4)).min(steps.len());
                units.push(start..end);
            }
            let (order, groups) = schedule_steps(n, &steps, &units, tile_bits, max_high, pick);
            // A unit's steps stay together, in order, where one tile spans them.
            let spanned = |u: &&std::ops::Range<usize>| {
                let bits = steps[(*u).clone()].iter().fold(0, |m, &b| m | b);
                Tiling::for_bits(bits, n, tile_bits, max_high).is_some()
            };
            for u in units.iter().filter(spanned) {
                let at = order.iter().position(|&i| i == u.start).expect("scheduled");
                assert_eq!(order[at..at + u.len()], u.clone().collect::<Vec<_>>());
            }
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                (0..steps.len()).collect::<Vec<_>>(),
                "a permutation"
            );
            // Two steps that share a bit keep their circuit order.
            for (x, &i) in order.iter().enumerate() {
                for &j in &order[x + 1..] {
                    assert!(i < j || steps[i] & steps[j] == 0, "{i} moved after {j}");
                }
            }
            // The passes cover the order, and each pass's tiling spans its steps' bits.
            assert_eq!(groups.first().map(|g| g.steps.start), Some(0));
            assert_eq!(groups.last().map(|g| g.steps.end), Some(steps.len()));
            for (g, h) in groups.iter().zip(&groups[1..]) {
                assert_eq!(g.steps.end, h.steps.start);
            }
            for g in &groups {
                let t = &g.tiling;
                assert!(t.bits() <= tile_bits && t.high.len() <= max_high);
                for &i in &order[g.steps.clone()] {
                    for p in (0..n).filter(|p| steps[i] >> p & 1 == 1) {
                        assert!(p < t.low || t.high.contains(&p), "bit {p} outside {t:?}");
                    }
                }
            }
            let in_order = group_steps(n, &steps, tile_bits, max_high).len();
            fewer[round % 2] += usize::from(groups.len() < in_order);
        }
        assert!(
            fewer.iter().all(|&f| f > 0),
            "commuting steps never saved a pass: {fewer:?}"
        );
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
