//! The five entry points of the API in one program, the code that `docs/api.md` shows: the
//! model builder, a `Vqc` layer, the circuit builder, the tape, and SAC.
//!
//! `cargo run --release --example api_tour`

use qsac::models::{Entangler, Model, Readout, Vqc};
use qsac::rl::replay::Batch;
use qsac::rl::sac::{Sac, SacConfig};
use qsac_autodiff::nn::Activation;
use qsac_autodiff::{Tape, Tensor};
use qsac_circuits::kernels::Parallelism;
use qsac_circuits::{Angle, Circuit, Gate, evaluate};
use rand::SeedableRng;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);

    // 1-2. The model builder with a Vqc layer: the paper's quantum actor, state (6) -> VQC
    // (6 qubits, 4 layers, <Z> on each) -> dense 4 (mean and log-std of 2 actions).
    let actor = Model::<f32>::builder(6)
        .vqc(
            Vqc::reuploading(6, 4)
                .entangle(Entangler::Ring)
                .readout(Readout::ZEach),
        )
        .dense(4, Activation::Identity)
        .build(&mut rng)?;
    let critic = || {
        Model::<f32>::builder(8)
            .dense(64, Activation::Relu)
            .dense(64, Activation::Relu)
            .dense(1, Activation::Identity)
            .build(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1))
    };
    println!("{}", actor.summary());

    // 3. The circuit builder: RX(x_0) encodes an input, RY(theta_0) is trainable, and the
    // adjoint VJP gives d<Z_0>/dtheta and d<Z_0>/dx for a batch of 3.
    let mut circ = Circuit::new(2)?;
    circ.rot(Gate::Rx, &[0], Angle::Input(0))?
        .rot(Gate::Ry, &[0], Angle::Param(0))?
        .fixed(Gate::Cx, &[0, 1])?;
    let (theta, x) = ([0.3f64], [0.0, 0.7, -1.2]);
    let g = [1.0, 0.0].repeat(3); // the cotangent: <Z_0> of each sample
    let vjp = evaluate::vjp_z(&circ, &theta, &x, 3, &g, Parallelism::Serial)?;
    println!("<Z_q> = {:?}, dL/dtheta = {:?}", vjp.z, vjp.d_params);

    // 4. The tape: a leaf with a gradient, ops, backward, the gradient by Var.
    let mut tape = Tape::<f32>::new();
    let a = tape.leaf_with_grad(Tensor::from_vec(2, 2, vec![1.0, 2.0, 3.0, 4.0])?);
    let t = tape.tanh(a);
    let y = tape.mul(t, a);
    let loss = tape.mean(y);
    let grads = tape.backward(loss)?;
    println!(
        "d mean(a tanh a) / da = {:?}",
        grads.tensor(a).map(|g| g.data().to_vec())
    );

    // 5. SAC: the agent from an actor and two critics, one update on a (zero) batch of 32.
    let mut sac = Sac::new(
        SacConfig::default(),
        actor,
        [critic()?, critic()?],
        6,
        &[-1.0, -1.0],
        &[1.0, 1.0],
    )?;
    let stats = sac.update(&Batch::zeros(32, 6, 2), &mut rng)?;
    let obs = Tensor::zeros(1, 6);
    let actions = sac.act(&obs, None); // None: the deterministic mean action
    println!(
        "one SAC update: critic loss {:.4}, actor loss {:.4}, alpha {}; action at 0: {:?}",
        stats.critic_loss,
        stats.actor_loss,
        stats.alpha,
        actions.data()
    );
    Ok(())
}
