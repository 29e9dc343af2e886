//! Encoder throughput on 8192 patches: the shipped VAE through trav's folded-BN
//! im2col + GEMM engine, the same weights through candle's forward pass (the crate we
//! train with, as a Rust peer), the int8 engine on each kernel this machine has, and the
//! hand-crafted features.

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use trav_encoder::{
    normalise_patch, Encoder, HandcraftedEncoder, Kernel, QuantisedVae, VaeEncoder, PATCH_LEN,
};
use trav_encoder_train::{draw_patch, Augment, TextureSet, VaeModel};

const N: usize = 8192;
const WEIGHTS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../encoder/weights/vae-default.safetensors"
);

fn patches() -> Vec<f32> {
    let set = TextureSet::default();
    let mut out = vec![0.0; N * PATCH_LEN];
    for (i, p) in out.chunks_exact_mut(PATCH_LEN).enumerate() {
        draw_patch(&set, &Augment::default(), i as u64, p);
    }
    out
}

fn bench(c: &mut Criterion) {
    let raw = patches();
    let vae = VaeEncoder::default_model().expect("shipped weights load");
    let hand = HandcraftedEncoder::default();
    let mut g = c.benchmark_group("encode_8192");
    g.sample_size(10);
    g.throughput(Throughput::Elements(N as u64));
    let mut out = vec![0.0; N * vae.dim()];
    g.bench_function(BenchmarkId::new("trav_vae", N), |b| {
        b.iter(|| vae.encode_into(&raw, &mut out).unwrap())
    });
    let int8 = QuantisedVae::new(&vae);
    for kernel in Kernel::available() {
        let q = int8
            .clone()
            .with_kernel(kernel)
            .expect("an available kernel");
        g.bench_function(
            BenchmarkId::new(format!("trav_vae_int8_{}", kernel.name()), N),
            |b| b.iter(|| q.encode_into(&raw, &mut out).unwrap()),
        );
    }
    let mut out_h = vec![0.0; N * hand.dim()];
    g.bench_function(BenchmarkId::new("trav_handcrafted", N), |b| {
        b.iter(|| hand.encode_into(&raw, &mut out_h).unwrap())
    });
    let mut varmap = VarMap::new();
    let model = VaeModel::new(
        vae.arch(),
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )
    .unwrap();
    varmap.load(WEIGHTS).unwrap();
    g.bench_function(BenchmarkId::new("candle_vae_same_weights", N), |b| {
        b.iter(|| {
            let mut x = vec![0.0f32; N * PATCH_LEN];
            for (s, d) in raw
                .chunks_exact(PATCH_LEN)
                .zip(x.chunks_exact_mut(PATCH_LEN))
            {
                normalise_patch(s, d);
            }
            let x = Tensor::from_vec(x, (N, 4, 16, 16), &Device::Cpu).unwrap();
            model.encode(&x, false).unwrap().0.to_vec2::<f32>().unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
