//! The compiled engine computes the same bits at every SIMD level: every case runs forward
//! and VJP under the dispatched level (AVX2 + FMA where present; AVX-512 where present for
//! the passes over large states), capped at AVX2 and forced to scalar code, and compares bit
//! for bit. With every other kernel capped at AVX2 (`qsac_autodiff::simd`), this is what
//! makes a result the same on an AVX-512 Xeon, an AVX2 EPYC and under `qemu-x86_64 -cpu
//! Haswell`. (On a CPU without AVX-512 the first two levels are one; the AVX-512 machines
//! this suite runs on compare all three.)

use super::{AmplitudeLayout, FusedCircuit};
use crate::kernels::Parallelism;
use crate::tests::{random_circuit, rotation_layers, vals};
use qsac_autodiff::Scalar;
use qsac_autodiff::simd::{SimdLevel, with_level};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn bits<T: Scalar>(x: &[T]) -> Vec<u64> {
    x.iter().map(|&v| Scalar::to_f64(v).to_bits()).collect()
}

/// `<Z>`, `d params` and `d inputs` of `fc` as bits, at `level`.
fn run<T: Scalar>(
    fc: &FusedCircuit,
    params: &[T],
    inputs: &[T],
    g: &[T],
    batch: usize,
    level: SimdLevel,
) -> [Vec<u64>; 3] {
    with_level(level, || {
        let z = fc
            .z_expectations(params, inputs, batch, Parallelism::Serial)
            .unwrap();
        let v = fc
            .vjp_z(params, inputs, batch, g, Parallelism::Serial)
            .unwrap();
        [bits(&z), bits(&v.d_params), bits(&v.d_inputs)]
    })
}

fn check<T: Scalar>(fc: &FusedCircuit, rng: &mut ChaCha8Rng, batch: usize, what: &str) {
    let c = fc.circuit();
    let to = |x: Vec<f64>| x.into_iter().map(T::from_f64).collect::<Vec<T>>();
    let params = to(vals(rng, c.n_params()));
    let inputs = to(vals(rng, batch * c.n_inputs()));
    let g = to(vals(rng, batch * c.n_qubits()));
    let best = run(fc, &params, &inputs, &g, batch, SimdLevel::Best);
    let avx2 = run(fc, &params, &inputs, &g, batch, SimdLevel::Avx2);
    let scalar = run(fc, &params, &inputs, &g, batch, SimdLevel::Scalar);
    for (k, name) in ["<Z>", "d params", "d inputs"].iter().enumerate() {
        for (level, got) in [("the dispatched level", &best), ("AVX2", &avx2)] {
            assert!(
                got[k] == scalar[k],
                "{what} {} batch {batch}: {name} differs between {level} and scalar",
                T::NAME
            );
        }
    }
}

#[test]
fn dispatched_and_scalar_code_give_the_same_bits() {
    let mut rng = ChaCha8Rng::seed_from_u64(91);
    // The paper's actor and critic circuits at the batches training uses (1: acting, 32 and
    // 256: updates) and ragged ones, plus random circuits over every gate, in both layouts
    // and on the tiled path of large states.
    // (Batch 256 in f32 only: f64 trains nothing, and CI runs this under qemu too.)
    let ansatz = [(6, 5), (8, 20), (10, 2)];
    for (n, layers) in ansatz {
        let fc = FusedCircuit::new(&crate::ir::templates::reuploading(n, layers));
        let what = format!("reuploading {n}x{layers}");
        for batch in [1, 3, 4, 32, 37] {
            check::<f32>(&fc, &mut rng, batch, &what);
            check::<f64>(&fc, &mut rng, batch, &what);
        }
        if n <= 8 {
            check::<f32>(&fc, &mut rng, 256, &what);
        }
    }
    for (i, n) in [3usize, 7, 10].into_iter().enumerate() {
        let circ = random_circuit(&mut rng, n, 40, 3, 2);
        for rule in [AmplitudeLayout::Measured, AmplitudeLayout::LargeStatesOnly] {
            let fc = FusedCircuit::new(&circ).with_options(super::EngineOptions {
                amplitude_layout: rule,
                ..Default::default()
            });
            for batch in [1, 4, 9, 16] {
                let what = format!("random circuit {i} ({n} qubits, {rule:?})");
                check::<f32>(&fc, &mut rng, batch, &what);
                check::<f64>(&fc, &mut rng, batch, &what);
            }
        }
    }
    let large = FusedCircuit::new(&crate::ir::templates::reuploading(
        super::layout::LARGE_MIN_QUBITS,
        2,
    ));
    check::<f32>(&large, &mut rng, 1, "reuploading 14x2");
    check::<f64>(&large, &mut rng, 2, "reuploading 14x2");
    // Random circuits over every gate on the tiled path (folded CNOTs, paired sweeps,
    // unfused ops inside a pass), in the default tiles and in tiles of 2^10 (many tiles and
    // passes, strided segments).
    let n = super::layout::LARGE_MIN_QUBITS;
    let circ = random_circuit(&mut rng, n, 60, 4, 2);
    for tile_bits in [None, Some(10)] {
        let fc = FusedCircuit::new(&circ).with_options(super::EngineOptions {
            tile_bits,
            ..Default::default()
        });
        let what = format!("random circuit ({n} qubits, tile bits {tile_bits:?})");
        check::<f32>(&fc, &mut rng, 1, &what);
        check::<f64>(&fc, &mut rng, 1, &what);
    }
    // Layers of Pauli rotations with CNOT rings: blocks whose gradient comes from a probe,
    // many with a CNOT folded in (each level in its own block width: 16 for f32 under
    // AVX-512, 8, 1 in scalar code).
    let fc = FusedCircuit::new(&rotation_layers(&mut rng, n, 3));
    check::<f32>(&fc, &mut rng, 1, "rotation layers");
    check::<f64>(&fc, &mut rng, 1, "rotation layers");
}
