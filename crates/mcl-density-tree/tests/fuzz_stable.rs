//! Stable fuzzing of the learned-sampler file reader inside `cargo test` (the `tree` target of `fuzz/` needs a
//! nightly toolchain). Seeds: the sampler files of `fixtures/bad/` and small grid, pool and neighbour samplers
//! saved here. Mutations: the generic ones of `fuzz/stable.rs` on the whole file (stopped by the header checks),
//! header fields set to hostile values with the checksum recomputed, and mutations of the payload under a header
//! with the expected fingerprints, its length and its checksum recomputed, so that the postcard decoding and the
//! validation of every tree index and probability are reached. A sampler that loads is queried and sampled: its
//! samples must be finite poses and its densities must not be NaN. See `fuzz/stable.rs` for the environment
//! variables (`MCL_FUZZ_CASES`, `MCL_FUZZ_SEED`, `MCL_FUZZ_REPLAY`).

#[path = "../../../fuzz/stable.rs"]
mod stable;

use mcl_density_tree::persist::{FORMAT_VERSION, MAGIC, read_header};
use mcl_density_tree::{
    AxisSpec, Fingerprints, FreeSpace, LearnedSampler, LearnedSamplerBuilder, LearnedSamplerConfig, NeighbourSampler,
    NeighbourSamplerBuilder, NeighbourSamplerConfig, PoolSampler, PoolSamplerBuilder, PoolSamplerConfig, PoseBox,
    PoseSampler, load_sampler, sample_in_box, save,
};
use mcl_geometry::{Fnv1a64, Pose2};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use stable::{Rng, Verdict, bad_files, mutate};

/// Cases in `cargo test`.
const CASES: usize = 20_000;
/// The fingerprints the cases are loaded with.
const FP: Fingerprints = Fingerprints { map: 7, features: 11 };
const HEADER_LEN: usize = 45;

/// A sampler file of `kind` holding `payload`, with the given fingerprints and a valid length and checksum.
fn with_header(kind: u8, fp: Fingerprints, payload: &[u8]) -> Vec<u8> {
    let mut h = Fnv1a64::new();
    h.write(payload);
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&fp.map.to_le_bytes());
    out.extend_from_slice(&fp.features.to_le_bytes());
    out.push(kind);
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&h.finish().to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Small samplers of each kind, trained on poses whose features are their coordinates.
fn saved_samplers() -> Vec<Vec<u8>> {
    let bounds = PoseBox::planar(0.0, 8.0, 0.0, 4.0);
    let free: Vec<bool> = (0..16 * 8).map(|i| i % 7 != 0).collect();
    let support = || FreeSpace::from_mask([0.0, 0.0], 0.5, 16, 8, &free).expect("a valid mask");
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    let poses: Vec<Pose2> = (0..300)
        .map(|_| {
            let p = sample_in_box(&bounds, &mut rng);
            Pose2::new(p[0], p[1], p[2])
        })
        .collect();
    let features = |p: &Pose2| [p.x, p.y + p.theta.cos()];
    let mut out = Vec::new();
    let axes = vec![AxisSpec::Uniform { min: 0.0, max: 8.0, bins: 4 }, AxisSpec::Quantile { bins: 3 }];
    for with_support in [false, true] {
        let mut b = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(bounds, axes.clone())).expect("a config");
        if with_support {
            b = b.with_support(support()).expect("a support inside the bounds");
        }
        for p in &poses {
            b.add(&features(p), *p, 1.0).expect("a training pose");
        }
        let mut file = Vec::new();
        save(&mut file, &b.build().expect("a sampler"), FP).expect("saving to memory");
        out.push(file);
    }
    let mut config = PoolSamplerConfig::new(bounds, 2);
    config.pool_size = 20;
    let mut b = PoolSamplerBuilder::new(config).expect("a config");
    for p in &poses {
        b.add(&features(p), *p, 1.0).expect("a training pose");
    }
    let mut file = Vec::new();
    save(&mut file, &b.build().expect("a sampler"), FP).expect("saving to memory");
    out.push(file);
    let mut b = NeighbourSamplerBuilder::new(NeighbourSamplerConfig::new(2, 5), support()).expect("a config");
    for p in &poses {
        // Poses in a wall cell are dropped by the builder.
        let _ = b.add(&features(p), *p, 1.0);
    }
    let mut file = Vec::new();
    save(&mut file, &b.build().expect("a sampler"), FP).expect("saving to memory");
    out.push(file);
    out
}

/// The seeds: the saved samplers and every sampler file of `fixtures/bad/`, those with a header also with their
/// payload under a header of [`FP`] (the fixtures were saved for another map, so this makes the stale one load).
fn seeds() -> Vec<Vec<u8>> {
    let mut seeds = saved_samplers();
    for file in bad_files("tree-", ".tree") {
        if file.len() >= HEADER_LEN && file.starts_with(&MAGIC) {
            seeds.push(with_header(file[28], FP, &file[HEADER_LEN..]));
        }
        seeds.push(file);
    }
    seeds
}

/// A header field of a file set to a hostile value, the checksum then recomputed over the payload that follows.
fn mutate_header(rng: &mut Rng, file: &[u8]) -> Vec<u8> {
    let mut out = file.to_vec();
    if out.len() < HEADER_LEN {
        return mutate(rng, file, &[file.to_vec()]);
    }
    let hostile_u64 = |rng: &mut Rng| -> u64 {
        *rng.pick(&[0, 1, 2, 44, 45, 255, 1 << 32, 1 << 62, u64::MAX, u64::MAX - 1, (file.len() - HEADER_LEN) as u64])
    };
    match rng.below(5) {
        0 => out[8..12].copy_from_slice(&(*rng.pick(&[0u32, 2, 255, u32::MAX])).to_le_bytes()),
        1 => {
            let at = 12 + 8 * rng.below(2);
            let v = hostile_u64(rng);
            out[at..at + 8].copy_from_slice(&v.to_le_bytes());
        }
        2 => out[28] = *rng.pick(&[0, 1, 2, 3, 4, 255]),
        3 => {
            let v = hostile_u64(rng);
            out[29..37].copy_from_slice(&v.to_le_bytes());
        }
        _ => out[rng.below(8)] ^= 1 << rng.below(8),
    }
    let mut h = Fnv1a64::new();
    h.write(&out[HEADER_LEN..]);
    out[37..45].copy_from_slice(&h.finish().to_le_bytes());
    out
}

fn mutator(rng: &mut Rng, seed: &[u8], donors: &[Vec<u8>]) -> Vec<u8> {
    let payloads: Vec<Vec<u8>> =
        donors.iter().filter(|d| d.len() > HEADER_LEN).map(|d| d[HEADER_LEN..].to_vec()).collect();
    match rng.below(8) {
        0 => mutate(rng, seed, donors),
        1 => mutate_header(rng, seed),
        _ if seed.len() >= HEADER_LEN => {
            let kind = if rng.one_in(8) { 1 + rng.below(3) as u8 } else { seed[28] };
            // One mutation more often than not: postcard payloads rarely decode after several.
            let mut payload = seed[HEADER_LEN..].to_vec();
            if rng.one_in(3) {
                payload = mutate(rng, &payload, &payloads);
            } else {
                stable::mutate_once(rng, &mut payload, &payloads);
            }
            with_header(kind, FP, &payload)
        }
        _ => mutate(rng, seed, donors),
    }
}

/// Queries and samples a loaded sampler with features of zeros, of the input's bytes and of huge values.
fn exercise<S: PoseSampler>(s: &S, data: &[u8]) -> Verdict {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let dim = s.feature_dim().min(64);
    let zeros = vec![0.0; dim];
    let from_data: Vec<f64> = (0..dim).map(|i| *data.get(HEADER_LEN + i).unwrap_or(&0) as f64 / 16.0).collect();
    let huge = vec![1e300; dim];
    for f in [&zeros, &from_data, &huge] {
        if let Ok(q) = s.prepare(f) {
            for _ in 0..4 {
                let p = s.sample_prepared(&q, &mut rng);
                assert!(p.is_finite(), "a sample {p:?} for features {f:?}");
                let d = s.log_density_prepared(&q, &p);
                assert!(!d.is_nan(), "log density NaN at {p:?} for features {f:?}");
            }
        }
    }
    Verdict::Accepted
}

#[test]
fn sampler_files_are_refused_or_load_samplers_that_sample() {
    stable::run("tree", &seeds(), CASES, mutator, |data| {
        let _ = read_header(data);
        let mut verdict = Verdict::Refused;
        if let Ok(s) = load_sampler::<LearnedSampler, _>(data, FP) {
            verdict = exercise(&s, data);
        }
        if let Ok(s) = load_sampler::<PoolSampler, _>(data, FP) {
            verdict = exercise(&s, data);
        }
        if let Ok(s) = load_sampler::<NeighbourSampler, _>(data, FP) {
            verdict = exercise(&s, data);
        }
        verdict
    });
}
