//! A bandwidth probe for the amplitude layout's passes (issue 36, item 2): how much of a large
//! forward pass's time is its memory traffic, and whether that traffic scales to two threads.
//!
//! For the re-uploading ansatz of `N` qubits and `L` layers in f64 (defaults 24 and 5) it
//! times, one thread and then all of rayon's threads, medians of `--reps` runs:
//! 1. `copy`: a contiguous copy of the state (re and im), the stream floor;
//! 2. `tiles`: every pass of the forward call as [`FusedCircuit::explain`] lists it, each
//!    tile's segments gathered into a tile buffer and scattered back with no arithmetic: the
//!    passes' own access pattern, nothing else;
//! 3. `forward`: the compiled engine's forward call itself.
//!
//! `copy` and `tiles` run twice: on buffers of 4 KiB pages, as the engine's states are
//! allocated today, and on buffers advised as transparent huge pages (`madvise(MADV_HUGEPAGE)`,
//! Linux; where the kernel grants them), since a tile's 2 KiB segments sit on 4 KiB pages of
//! their own. Each line gives the bytes read and written and the GB/s they make. Run:
//! `cargo run --release -p qsac-circuits --example bandwidth [-- --qubits 24 --layers 5 --reps 3]`.

use qsac_circuits::engines::fused::{ExplainedLayout, ExplainedPass, FusedCircuit};
use qsac_circuits::{Parallelism, ir::templates};
use rayon::prelude::*;
use std::time::Instant;

/// A raw pointer that tiles share across threads: every tile touches its own amplitudes only.
#[derive(Clone, Copy)]
struct Shared(*mut f64);
unsafe impl Send for Shared {}
unsafe impl Sync for Shared {}

fn median_s(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// `value`'s bits deposited at the positions `bits` (lowest first).
fn deposit(value: usize, bits: &[usize]) -> usize {
    bits.iter()
        .enumerate()
        .fold(0, |acc, (i, &b)| acc | ((value >> i) & 1) << b)
}

/// One pass's traffic: every tile's segments (`2^low` amplitudes at each combination of the
/// high bits) copied into a tile buffer and back, tiles on rayon's threads when `threads`.
fn pass_traffic(re: &mut [f64], im: &mut [f64], n: usize, pass: &ExplainedPass, threads: bool) {
    let low = pass.low_bits;
    let high = &pass.high_bits;
    let other: Vec<usize> = (low..n).filter(|b| !high.contains(b)).collect();
    let seg = 1usize << low;
    let segs = 1usize << high.len();
    let tiles = 1usize << other.len();
    let (pr, pi) = (Shared(re.as_mut_ptr()), Shared(im.as_mut_ptr()));
    let other = &other;
    let tile = move |t: usize, buf: &mut Vec<f64>| {
        let (pr, pi) = (pr, pi);
        let base = deposit(t, other);
        buf.resize(2 * seg * segs, 0.0);
        for s in 0..segs {
            let at = base | deposit(s, high);
            // SAFETY: tile `t`'s segments are disjoint from every other tile's.
            unsafe {
                std::ptr::copy_nonoverlapping(pr.0.add(at), buf.as_mut_ptr().add(s * seg), seg);
                std::ptr::copy_nonoverlapping(
                    pi.0.add(at),
                    buf.as_mut_ptr().add((segs + s) * seg),
                    seg,
                );
            }
        }
        buf[0] += 1e-300;
        for s in 0..segs {
            let at = base | deposit(s, high);
            // SAFETY: as above.
            unsafe {
                std::ptr::copy_nonoverlapping(buf.as_ptr().add(s * seg), pr.0.add(at), seg);
                std::ptr::copy_nonoverlapping(
                    buf.as_ptr().add((segs + s) * seg),
                    pi.0.add(at),
                    seg,
                );
            }
        }
    };
    if threads {
        (0..tiles)
            .into_par_iter()
            .for_each_init(Vec::new, |buf, t| tile(t, buf));
    } else {
        let mut buf = Vec::new();
        (0..tiles).for_each(|t| tile(t, &mut buf));
    }
}

/// `len` values of `value`, the pages advised as transparent huge pages first when `huge`
/// (before any page is touched, so the kernel can back them with 2 MiB pages).
fn buffer(len: usize, value: f64, huge: bool) -> Vec<f64> {
    let mut v: Vec<f64> = Vec::with_capacity(len);
    #[cfg(target_os = "linux")]
    if huge {
        const HUGE: usize = 2 << 20;
        let start = v.as_mut_ptr() as usize;
        let aligned = start.next_multiple_of(HUGE);
        let end = start + len * std::mem::size_of::<f64>();
        if end > aligned {
            // SAFETY: the range lies inside the allocation; advice changes no contents.
            let r = unsafe {
                libc::madvise(
                    aligned as *mut libc::c_void,
                    end - aligned,
                    libc::MADV_HUGEPAGE,
                )
            };
            assert_eq!(r, 0, "madvise(MADV_HUGEPAGE) failed");
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = huge;
    v.resize(len, value);
    v
}

fn arg(name: &str, default: usize) -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name} takes a whole number"))
        })
        .unwrap_or(default)
}

fn line(what: &str, threads: usize, bytes: f64, seconds: f64) {
    println!(
        "{what:<11} {threads} thread(s): {:>8.1} ms, {:>6.2} GB moved, {:>6.2} GB/s",
        seconds * 1e3,
        bytes / 1e9,
        bytes / seconds / 1e9
    );
}

fn main() {
    let n = arg("--qubits", 24);
    let layers = arg("--layers", 5);
    let reps = arg("--reps", 3).max(1);
    let circ = templates::reuploading(n, layers);
    let fused = FusedCircuit::new(&circ);
    let explained = fused.explain::<f64>(1);
    let ExplainedLayout::Amplitude { passes, .. } = &explained.layout else {
        panic!("{n} qubits at batch 1 do not take the amplitude layout: use 14 or more");
    };
    let state_bytes = explained.state_bytes() as f64;
    println!(
        "re-uploading {n} x {layers}, f64, batch 1: {} passes over a {:.0} MiB state; rayon threads: {}",
        passes.len(),
        state_bytes / (1 << 20) as f64,
        rayon::current_num_threads()
    );
    let dim = 1usize << n;
    let params: Vec<f64> = (0..circ.n_params())
        .map(|k| 0.1 + 0.01 * k as f64)
        .collect();
    let inputs: Vec<f64> = (0..circ.n_inputs())
        .map(|k| 0.2 + 0.03 * k as f64)
        .collect();
    for (threads, huge) in [(false, false), (true, false), (false, true), (true, true)] {
        let count = if threads {
            rayon::current_num_threads()
        } else {
            1
        };
        let (mut re, mut im) = (buffer(dim, 1e-3, huge), buffer(dim, 2e-3, huge));
        let (mut re2, mut im2) = (buffer(dim, 0.0, huge), buffer(dim, 0.0, huge));
        let pages = if huge { "huge" } else { "4k" };
        let copy = median_s(reps, || {
            if threads {
                re2.par_chunks_mut(1 << 16)
                    .zip(re.par_chunks(1 << 16))
                    .for_each(|(d, s)| d.copy_from_slice(s));
                im2.par_chunks_mut(1 << 16)
                    .zip(im.par_chunks(1 << 16))
                    .for_each(|(d, s)| d.copy_from_slice(s));
            } else {
                re2.copy_from_slice(&re);
                im2.copy_from_slice(&im);
            }
        });
        line(&format!("copy/{pages}"), count, 2.0 * state_bytes, copy);
        let tiles = median_s(reps, || {
            for p in passes {
                pass_traffic(&mut re, &mut im, n, p, threads);
            }
        });
        line(
            &format!("tiles/{pages}"),
            count,
            2.0 * state_bytes * passes.len() as f64,
            tiles,
        );
        if huge {
            // The engine allocates its own states (4 KiB pages): its forward is timed once.
            continue;
        }
        let par = if threads {
            Parallelism::AUTO
        } else {
            Parallelism::Serial
        };
        let forward = median_s(reps, || {
            let s = fused.forward::<f64>(&params, &inputs, 1, par).unwrap();
            std::hint::black_box(s);
        });
        line(
            "forward",
            count,
            2.0 * state_bytes * passes.len() as f64,
            forward,
        );
    }
}
