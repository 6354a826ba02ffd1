//! What the compiled engine does with a circuit for one call, in words (`qsac circuit explain`):
//! its steps (each fused one-qubit block with its gates, each CNOT as a relabelling or a row
//! swap, each other op through the per-gate kernels), the layout a batch takes (cache-resident
//! batch chunks, or the amplitude layout one sample at a time) and, in the amplitude layout,
//! its passes over the state: the steps and the tile of each pass, and the bytes the passes
//! move, the floor under a forward pass at a given memory bandwidth.

use super::compiled::FusedCircuit;
use super::layout::Step;
use super::one_sample::Blocking;
use super::plan::Plan;
use crate::ir::gate::Gate;
use crate::kernels::Parallelism;
use qsac_autodiff::Scalar;
use std::fmt;

/// One compiled step.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExplainedStep {
    /// A fused block on `wire`: its gates in order; `per_sample` when an input angle is in it
    /// (its 2x2 is then built per sample).
    Block {
        /// The block's wire.
        wire: usize,
        /// Its gates, in application order.
        gates: Vec<Gate>,
        /// Whether an input angle makes its matrix per sample.
        per_sample: bool,
    },
    /// A CNOT: `relabelled` when it composes into the batch layout's row relabelling (no
    /// sweep of its own), otherwise a swap of rows.
    Cx {
        /// Control wire.
        control: usize,
        /// Target wire.
        target: usize,
        /// Whether it is a relabelling rather than a row swap.
        relabelled: bool,
    },
    /// Any other op, through the per-gate kernels.
    Op {
        /// The op's index in the circuit.
        index: usize,
        /// Its gate.
        gate: Gate,
        /// Its wires.
        wires: Vec<usize>,
    },
}

/// One pass of the amplitude layout: `steps` (indices into [`Explanation::steps`]) applied
/// tile by tile over a sample's whole state.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExplainedPass {
    /// The compiled steps of the pass (indices into [`Explanation::steps`]), in the order it
    /// applies them: from 14 qubits a pass may take a later step ahead of steps it commutes
    /// with, so this need not be one range.
    pub steps: Vec<usize>,
    /// Basis bits `[0, low_bits)` are contiguous in every segment of a tile.
    pub low_bits: usize,
    /// The tile's strided basis bits, ascending.
    pub high_bits: Vec<usize>,
    /// CNOTs of the pass folded into the block on their target (one sweep of the tile for
    /// both, a 2x2 per control value) rather than swapping rows in a sweep of their own.
    pub folded_cnots: usize,
    /// Sweeps of each tile in the forward that take two gates at once (a quad of amplitudes
    /// loaded once for both) rather than one.
    pub paired_sweeps: usize,
    /// Blocks of the pass whose one slot's gradient the backward takes from one probed trace
    /// rather than the anti-Hermitian sums and the walk.
    pub probed_blocks: usize,
}

/// How a batch runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ExplainedLayout {
    /// Chunks of `chunk` samples (`chunks` of them), each through every step while its state
    /// stays in cache.
    Chunks {
        /// Samples per chunk.
        chunk: usize,
        /// Chunks in the batch.
        chunks: usize,
    },
    /// One sample at a time through `passes`, each a sweep over the whole state, tile by tile.
    Amplitude {
        /// Bits per tile.
        tile_bits: usize,
        /// The passes of a forward call, in order.
        passes: Vec<ExplainedPass>,
    },
}

/// What [`FusedCircuit::explain`] reports.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Explanation {
    /// Qubits of the circuit.
    pub n_qubits: usize,
    /// Ops of the circuit (before fusion).
    pub n_ops: usize,
    /// The batch the layout was chosen for.
    pub batch: usize,
    /// Bytes of one real number (4 for `f32`, 8 for `f64`).
    pub scalar_bytes: usize,
    /// The compiled steps, in order.
    pub steps: Vec<ExplainedStep>,
    /// The layout the batch takes.
    pub layout: ExplainedLayout,
}

impl Explanation {
    /// Bytes of one sample's state (real and imaginary parts).
    pub fn state_bytes(&self) -> u64 {
        (1u64 << self.n_qubits) * 2 * self.scalar_bytes as u64
    }

    /// Bytes a forward call reads and writes in the amplitude layout's passes (each pass
    /// reads and writes every sample's whole state once); `None` for batch chunks, whose
    /// states stay in cache.
    pub fn forward_pass_bytes(&self) -> Option<u64> {
        match &self.layout {
            ExplainedLayout::Chunks { .. } => None,
            ExplainedLayout::Amplitude { passes, .. } => {
                Some(passes.len() as u64 * 2 * self.state_bytes() * self.batch as u64)
            }
        }
    }
}

impl FusedCircuit {
    /// The compiled steps and the layout a call with `batch` samples in `T` takes (with this
    /// circuit's [`super::EngineOptions`]).
    pub fn explain<T: Scalar>(&self, batch: usize) -> Explanation {
        let amplitude = self.amplitude_layout::<T>(batch);
        // The amplitude layout swaps rows inside its tiles; only batch chunks relabel.
        let relabel = self.layout.relabel && !amplitude;
        let steps = self
            .steps
            .iter()
            .map(|s| match s {
                Step::Block(b) => ExplainedStep::Block {
                    wire: b.wire(),
                    gates: b.gates().iter().map(|(g, _)| *g).collect(),
                    per_sample: b.is_per_sample(),
                },
                &Step::Cx { control, target } => ExplainedStep::Cx {
                    control,
                    target,
                    relabelled: relabel,
                },
                &Step::Op(index) => {
                    let op = &self.circ.ops()[index];
                    ExplainedStep::Op {
                        index,
                        gate: op.gate,
                        wires: op.wires.clone(),
                    }
                }
            })
            .collect();
        let layout = if amplitude {
            let params = vec![T::zero(); self.circ.n_params()];
            let plan = Plan::new(&self.steps, &self.layout, &params);
            let passes = self.passes(&plan, Parallelism::Serial);
            let folded = passes.folded_cnots();
            let paired = passes.paired_sweeps();
            let probed = passes.probed_blocks();
            let passes = passes
                .groups
                .iter()
                .zip(folded.into_iter().zip(paired).zip(probed))
                .map(
                    |(g, ((folded_cnots, paired_sweeps), probed_blocks))| ExplainedPass {
                        steps: passes.order[g.steps.clone()].to_vec(),
                        low_bits: g.tiling.low,
                        high_bits: g.tiling.high.clone(),
                        folded_cnots,
                        paired_sweeps,
                        probed_blocks,
                    },
                )
                .collect();
            ExplainedLayout::Amplitude {
                tile_bits: Blocking::for_type::<T>(self.options.tile_bits, self.circ.n_qubits())
                    .tile_bits,
                passes,
            }
        } else {
            let (chunk, chunks) = self.chunks::<T>(batch);
            ExplainedLayout::Chunks { chunk, chunks }
        };
        Explanation {
            n_qubits: self.circ.n_qubits(),
            n_ops: self.circ.ops().len(),
            batch,
            scalar_bytes: std::mem::size_of::<T>(),
            steps,
            layout,
        }
    }
}

impl fmt::Display for ExplainedStep {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ExplainedStep::Block {
                wire,
                gates,
                per_sample,
            } => {
                let names: Vec<&str> = gates.iter().map(|g| g.name()).collect();
                let kind = if *per_sample { "per sample" } else { "shared" };
                write!(f, "block q{wire}: {} ({kind})", names.join(" "))
            }
            ExplainedStep::Cx {
                control,
                target,
                relabelled,
            } => {
                let how = if *relabelled {
                    "relabelling"
                } else {
                    "row swap"
                };
                write!(f, "cx q{control} -> q{target} ({how})")
            }
            ExplainedStep::Op { index, gate, wires } => {
                let wires: Vec<String> = wires.iter().map(|w| format!("q{w}")).collect();
                write!(
                    f,
                    "op {index}: {} {} (per-gate kernel)",
                    gate.name(),
                    wires.join(" ")
                )
            }
        }
    }
}

/// `n` bytes as KiB, MiB or GiB.
fn bytes(n: u64) -> String {
    const KIB: f64 = 1024.0;
    let x = n as f64;
    if x >= KIB * KIB * KIB {
        format!("{:.2} GiB", x / (KIB * KIB * KIB))
    } else if x >= KIB * KIB {
        format!("{:.1} MiB", x / (KIB * KIB))
    } else {
        format!("{:.1} KiB", x / KIB)
    }
}

/// Step indices as runs of consecutive ones, in their order: `0..14, 17, 19..21`.
fn runs(steps: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < steps.len() {
        let mut j = i + 1;
        while j < steps.len() && steps[j] == steps[j - 1] + 1 {
            j += 1;
        }
        out.push(match j - i {
            1 => steps[i].to_string(),
            _ => format!("{}..{}", steps[i], steps[j - 1] + 1),
        });
        i = j;
    }
    out.join(", ")
}

impl fmt::Display for Explanation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let is_block = |i: &usize| matches!(self.steps[*i], ExplainedStep::Block { .. });
        let precision = if self.scalar_bytes == 4 { "f32" } else { "f64" };
        writeln!(
            f,
            "{} qubits, {} ops -> {} steps ({} fused blocks), batch {}, {precision}",
            self.n_qubits,
            self.n_ops,
            self.steps.len(),
            (0..self.steps.len()).filter(is_block).count(),
            self.batch
        )?;
        writeln!(f, "steps:")?;
        for (i, s) in self.steps.iter().enumerate() {
            writeln!(f, "  {i:>4}  {s}")?;
        }
        match &self.layout {
            ExplainedLayout::Chunks { chunk, chunks } => write!(
                f,
                "layout: batch chunks of {chunk} samples ({chunks} chunk(s), {} of state each), every step one sweep over a chunk in cache",
                bytes(self.state_bytes() * *chunk as u64)
            ),
            ExplainedLayout::Amplitude { tile_bits, passes } => {
                writeln!(
                    f,
                    "layout: amplitude, one sample at a time; {} passes over the {} state, tiles of 2^{tile_bits} amplitudes:",
                    passes.len(),
                    bytes(self.state_bytes())
                )?;
                for (i, p) in passes.iter().enumerate() {
                    let folded = match p.folded_cnots {
                        0 => String::new(),
                        k => format!(", {k} CNOTs folded into blocks"),
                    };
                    let paired = match p.paired_sweeps {
                        0 => String::new(),
                        k => format!(", {k} forward sweeps of two gates"),
                    };
                    let probed = match p.probed_blocks {
                        0 => String::new(),
                        k => format!(", {k} blocks' gradients probed"),
                    };
                    writeln!(
                        f,
                        "  pass {i:>3}: steps {} ({} blocks{folded}{paired}{probed}), tile bits 0..{} contiguous + high {:?}",
                        runs(&p.steps),
                        p.steps.iter().copied().filter(is_block).count(),
                        p.low_bits,
                        p.high_bits
                    )?;
                }
                write!(
                    f,
                    "a forward call reads and writes {} in these passes ({} passes x 2 x {} x {} sample(s))",
                    bytes(self.forward_pass_bytes().unwrap_or(0)),
                    passes.len(),
                    bytes(self.state_bytes()),
                    self.batch
                )
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::templates;

    #[test]
    fn the_reuploading_ansatz_is_explained_as_compiled() {
        // 3 qubits x 2 layers: per layer one block per wire (encoding + RX RY RZ, per sample)
        // and the ring of CNOTs as relabellings; batch 256 in chunks.
        let circ = templates::reuploading(3, 2);
        let fused = FusedCircuit::new(&circ);
        let e = fused.explain::<f32>(256);
        assert_eq!(e.n_qubits, 3);
        assert_eq!(e.steps.len(), fused.steps.len());
        let blocks = e
            .steps
            .iter()
            .filter(|s| {
                matches!(
                    s,
                    ExplainedStep::Block {
                        per_sample: true,
                        ..
                    }
                )
            })
            .count();
        assert_eq!(blocks, fused.blocks().count());
        assert!(e.steps.iter().all(|s| match s {
            ExplainedStep::Cx { relabelled, .. } => *relabelled,
            _ => true,
        }));
        assert!(matches!(e.layout, ExplainedLayout::Chunks { .. }));
        assert_eq!(e.forward_pass_bytes(), None);
        let text = e.to_string();
        assert!(
            text.contains("block q0:") && text.contains("(relabelling)"),
            "{text}"
        );
    }

    #[test]
    fn a_pass_prints_its_steps_as_runs() {
        assert_eq!(runs(&[0, 1, 2, 5, 7, 8, 3]), "0..3, 5, 7..9, 3");
        assert_eq!(runs(&[4]), "4");
        assert_eq!(runs(&[]), "");
    }

    #[test]
    fn a_large_state_lists_the_passes_the_engine_runs() {
        // 16 qubits at batch 1 take the amplitude layout; the explained passes are the engine's
        // own (large_state_passes) and cover every step once (a pass may take a later step
        // ahead of steps it commutes with, so not necessarily in order).
        let circ = templates::reuploading(16, 2);
        let fused = FusedCircuit::new(&circ);
        let e = fused.explain::<f32>(1);
        let ExplainedLayout::Amplitude { passes, .. } = &e.layout else {
            panic!("16 qubits at batch 1 take the amplitude layout");
        };
        assert_eq!(passes.len(), fused.large_state_passes::<f32>());
        let mut covered: Vec<usize> = passes.iter().flat_map(|p| p.steps.clone()).collect();
        covered.sort_unstable();
        assert_eq!(covered, (0..e.steps.len()).collect::<Vec<_>>());
        assert!(e.steps.iter().any(|s| matches!(
            s,
            ExplainedStep::Cx {
                relabelled: false,
                ..
            }
        )));
        let state = (1u64 << 16) * 2 * 4;
        assert_eq!(
            e.forward_pass_bytes(),
            Some(passes.len() as u64 * 2 * state)
        );
        assert!(e.to_string().contains("pass   0:"), "{e}");
    }
}
