//! Fuzzes the learned-sampler file reader (`mcl_density_tree::persist`): raw bytes through `read_header` and
//! `load_sampler`, and — since the checksum stops random payloads early — the same bytes as the payload of a file
//! with a valid header, so the postcard decoding and the validation of every tree index and probability are reached.
//! A sampler that loads is then queried and sampled: validation must have refused anything that would panic there.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mcl_density_tree::persist::{FORMAT_VERSION, Fingerprints, MAGIC, load_sampler, read_header};
use mcl_density_tree::{LearnedSampler, PoolSampler, PoseSampler};
use mcl_geometry::Fnv1a64;
use rand::SeedableRng;

const FP: Fingerprints = Fingerprints { map: 7, features: 11 };

fn with_header(kind: u8, payload: &[u8]) -> Vec<u8> {
    let mut h = Fnv1a64::new();
    h.write(payload);
    let mut out = Vec::with_capacity(45 + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&FP.map.to_le_bytes());
    out.extend_from_slice(&FP.features.to_le_bytes());
    out.push(kind);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&h.finish().to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn exercise<S: PoseSampler>(s: &S, data: &[u8]) {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(1);
    let dim = s.feature_dim().min(64);
    let zeros = vec![0.0; dim];
    let from_data: Vec<f64> = (0..dim).map(|i| *data.get(i).unwrap_or(&0) as f64 / 16.0).collect();
    for f in [&zeros, &from_data] {
        if let Ok(q) = s.prepare(f) {
            let p = s.sample_prepared(&q, &mut rng);
            let _ = s.log_density_prepared(&q, &p);
        }
    }
}

fuzz_target!(|data: &[u8]| {
    let _ = read_header(data);
    let _ = load_sampler::<LearnedSampler, _>(data, FP);
    let _ = load_sampler::<PoolSampler, _>(data, FP);
    if let Ok(s) = load_sampler::<LearnedSampler, _>(&with_header(1, data)[..], FP) {
        exercise(&s, data);
    }
    if let Ok(s) = load_sampler::<PoolSampler, _>(&with_header(2, data)[..], FP) {
        exercise(&s, data);
    }
});
