//! The paper's hybrid critic in a few lines, one backward pass through it, and its summary.
//!
//! `cargo run --release --example hybrid` (the README shows the same code).

use qsac::models::{Entangler, Model, Readout, Vqc};
use qsac_autodiff::nn::{Activation, Module};
use qsac_autodiff::{Tape, Tensor};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    // state (6) ++ action (2) -> dense -> VQC (8 qubits, 20 layers) -> dense.
    let critic = Model::<f32>::builder(8)
        .dense(8, Activation::Identity)
        .vqc(
            Vqc::reuploading(8, 20)
                .entangle(Entangler::Ring)
                .readout(Readout::ZEach),
        )
        .dense(8, Activation::Relu)
        .dense(1, Activation::Identity)
        .build(&mut rng)?;
    println!("{}", critic.summary());

    // Every gate is a node of the same tape as the dense layers: backward reaches the circuit's
    // angles, the dense weights and the input (dQ/da for SAC's actor update).
    let mut tape = Tape::new();
    let x = tape.leaf_with_grad(Tensor::zeros(256, 8));
    let q = critic.forward(&mut tape, x);
    let loss = tape.mean(q);
    let grads = tape.backward(loss)?;
    let dq_dx = grads.tensor(x).ok_or("no gradient for the input")?;
    println!(
        "dL/dx: {} x {}, peak tape memory {} bytes",
        dq_dx.rows(),
        dq_dx.cols(),
        tape.stats().peak_bytes
    );
    Ok(())
}
