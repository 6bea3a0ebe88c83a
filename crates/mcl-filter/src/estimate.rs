//! Pose estimates from a weighted particle set: the weighted mean and covariance, and the mean of the heaviest
//! cluster (a multimodal belief's mean lies between its modes, where the robot is not).
//!
//! - Mean: `x̄ = Σ wᵢ xᵢ`, `ȳ = Σ wᵢ yᵢ`, and the circular mean heading `θ̄ = atan2(Σ wᵢ sin θᵢ, Σ wᵢ cos θᵢ)`.
//! - Covariance: `Σ wᵢ dᵢ dᵢᵀ` with `dᵢ = (xᵢ − x̄, yᵢ − ȳ, wrap(θᵢ − θ̄))` and normalised weights (the
//!   maximum-likelihood form, without a small-sample correction).
//! - Clusters: particles are binned on a regular grid (default 0.5 m × 0.5 m × 10°, as nav2_amcl), and occupied
//!   bins that touch (26-neighbourhood, headings wrapping around the circle) form one cluster, as in amcl's
//!   `pf_cluster_stats`. The heaviest cluster's weighted mean (circular in heading) is `cluster_mean`.
//!
//! Weights are the set's log weights, normalised here (NaN counts as zero; if no weight is finite, all count
//! equally). Sums run in particle order, so the result is deterministic.

use crate::particles::{ParticleSet, log_sum_exp};
use mcl_geometry::{Pose2, wrap_angle};
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use thiserror::Error;

/// A pose estimate with its uncertainty.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Weighted mean pose (circular mean heading).
    pub mean: Pose2,
    /// Weighted covariance of (x, y, θ), headings as wrapped deviations from the mean heading.
    pub covariance: [[f64; 3]; 3],
    /// Weighted mean of the heaviest cluster.
    pub cluster_mean: Pose2,
    /// Total normalised weight of that cluster, in [0, 1].
    pub cluster_weight: f64,
    /// Number of clusters found.
    pub n_clusters: usize,
}

/// Cluster bin sizes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClusterConfig {
    /// Bin size in x and y, metres.
    pub bin_xy: f64,
    /// Bin size in heading, radians.
    pub bin_theta: f64,
}

impl Default for ClusterConfig {
    fn default() -> Self {
        Self { bin_xy: 0.5, bin_theta: 10f64.to_radians() }
    }
}

/// An invalid cluster configuration.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("cluster bin size `{field}` = {value} must be positive and finite")]
pub struct ClusterConfigError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

/// Weighted mean and covariance of a set; `None` for an empty set.
pub fn mean_and_covariance(set: &ParticleSet) -> Option<(Pose2, [[f64; 3]; 3])> {
    if set.is_empty() {
        return None;
    }
    let w = Normalizer::new(set.log_weights());
    let p = set.poses();
    let (mut sx, mut sy, mut ss, mut sc) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..set.len() {
        let wi = w.get(i);
        sx += wi * p.x[i];
        sy += wi * p.y[i];
        ss += wi * p.theta[i].sin();
        sc += wi * p.theta[i].cos();
    }
    let mean = Pose2::new(sx, sy, ss.atan2(sc));
    let mut cov = [[0.0; 3]; 3];
    for i in 0..set.len() {
        let wi = w.get(i);
        let d = [p.x[i] - mean.x, p.y[i] - mean.y, wrap_angle(p.theta[i] - mean.theta)];
        for r in 0..3 {
            for c in r..3 {
                cov[r][c] += wi * d[r] * d[c];
            }
        }
    }
    let upper = cov;
    for (r, row) in cov.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate().take(r) {
            *v = upper[c][r];
        }
    }
    Some((mean, cov))
}

struct Normalizer<'a> {
    lw: &'a [f64],
    lse: f64,
    uniform: f64,
}

impl<'a> Normalizer<'a> {
    fn new(lw: &'a [f64]) -> Self {
        let lse = log_sum_exp(lw);
        Self { lw, lse, uniform: 1.0 / lw.len().max(1) as f64 }
    }

    #[inline]
    fn get(&self, i: usize) -> f64 {
        if !self.lse.is_finite() {
            self.uniform
        } else if self.lw[i].is_nan() {
            0.0
        } else {
            (self.lw[i] - self.lse).exp()
        }
    }
}

#[derive(Clone, Copy, Debug, Default)]
struct Bin {
    key: [i64; 3],
    w: f64,
    sx: f64,
    sy: f64,
    ss: f64,
    sc: f64,
}

/// Computes [`Estimate`]s, keeping its scratch (one entry per occupied bin) between calls.
#[derive(Clone, Debug)]
pub struct Estimator {
    config: ClusterConfig,
    n_theta: i64,
    index: HashMap<[i64; 3], u32, BinHash>,
    bins: Vec<Bin>,
    acc: Vec<Bin>,
    parent: Vec<u32>,
}

impl Estimator {
    /// An estimator with the given cluster bins.
    pub fn new(config: ClusterConfig) -> Result<Self, ClusterConfigError> {
        if !(config.bin_xy.is_finite() && config.bin_xy > 0.0) {
            return Err(ClusterConfigError { field: "bin_xy", value: config.bin_xy });
        }
        if !(config.bin_theta.is_finite() && config.bin_theta > 0.0) {
            return Err(ClusterConfigError { field: "bin_theta", value: config.bin_theta });
        }
        let n_theta = ((TAU / config.bin_theta).ceil() as i64).max(1);
        Ok(Self { config, n_theta, index: HashMap::default(), bins: Vec::new(), acc: Vec::new(), parent: Vec::new() })
    }

    /// The estimate of a set; `None` for an empty set.
    pub fn estimate(&mut self, set: &ParticleSet) -> Option<Estimate> {
        let (mean, covariance) = mean_and_covariance(set)?;
        let w = Normalizer::new(set.log_weights());
        let p = set.poses();
        self.index.clear();
        self.bins.clear();
        let inv = 1.0 / self.config.bin_xy;
        let inv_t = 1.0 / self.config.bin_theta;
        for i in 0..set.len() {
            let wi = w.get(i);
            if wi <= 0.0 || !(p.x[i].is_finite() && p.y[i].is_finite() && p.theta[i].is_finite()) {
                continue;
            }
            let th = wrap_angle(p.theta[i]);
            let key = [
                (p.x[i] * inv).floor() as i64,
                (p.y[i] * inv).floor() as i64,
                (((th + PI) * inv_t).floor() as i64).rem_euclid(self.n_theta),
            ];
            let next = self.bins.len() as u32;
            let b = *self.index.entry(key).or_insert(next);
            if b == next {
                self.bins.push(Bin { key, ..Default::default() });
            }
            let bin = &mut self.bins[b as usize];
            bin.w += wi;
            bin.sx += wi * p.x[i];
            bin.sy += wi * p.y[i];
            bin.ss += wi * th.sin();
            bin.sc += wi * th.cos();
        }
        if self.bins.is_empty() {
            return Some(Estimate { mean, covariance, cluster_mean: mean, cluster_weight: 0.0, n_clusters: 0 });
        }
        // Union-find over occupied bins; bins are visited in first-occupied order, so the result is deterministic.
        self.parent.clear();
        self.parent.extend(0..self.bins.len() as u32);
        for b in 0..self.bins.len() {
            let k = self.bins[b].key;
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dt in -1..=1 {
                        if (dx, dy, dt) == (0, 0, 0) {
                            continue;
                        }
                        // Bins of poses far beyond any map (keys saturated at ±2⁶³) have no neighbour past the end.
                        let (Some(nx), Some(ny)) = (k[0].checked_add(dx), k[1].checked_add(dy)) else { continue };
                        let nk = [nx, ny, (k[2] + dt).rem_euclid(self.n_theta)];
                        if let Some(&o) = self.index.get(&nk) {
                            union(&mut self.parent, b as u32, o);
                        }
                    }
                }
            }
        }
        // Accumulate per root.
        let n = self.bins.len();
        self.acc.clear();
        self.acc.resize(n, Bin::default());
        let acc = &mut self.acc;
        for b in 0..n {
            let r = find(&mut self.parent, b as u32) as usize;
            let s = self.bins[b];
            let a = &mut acc[r];
            a.w += s.w;
            a.sx += s.sx;
            a.sy += s.sy;
            a.ss += s.ss;
            a.sc += s.sc;
        }
        let mut best = 0usize;
        let mut n_clusters = 0usize;
        for r in 0..n {
            if acc[r].w > 0.0 {
                n_clusters += 1;
                if acc[r].w > acc[best].w {
                    best = r;
                }
            }
        }
        let a = acc[best];
        let cluster_mean = Pose2::new(a.sx / a.w, a.sy / a.w, a.ss.atan2(a.sc));
        Some(Estimate { mean, covariance, cluster_mean, cluster_weight: a.w, n_clusters })
    }

    /// Heap bytes held by the scratch.
    pub fn memory_bytes(&self) -> usize {
        (self.bins.capacity() + self.acc.capacity()) * std::mem::size_of::<Bin>()
            + self.parent.capacity() * 4
            + self.index.capacity() * (std::mem::size_of::<[i64; 3]>() + 4 + 1)
    }
}

impl Default for Estimator {
    fn default() -> Self {
        Self::new(ClusterConfig::default()).expect("default cluster config is valid")
    }
}

/// A fast hasher for bin keys (three small integers): a multiply–rotate mix per word, as rustc's FxHash. Keys come
/// from the program's own particles, so the denial-of-service resistance of the default SipHash is not needed, and
/// its cost dominated the estimate of spread-out sets (27 look-ups per occupied bin).
#[derive(Clone, Copy, Debug, Default)]
struct BinHash;

impl std::hash::BuildHasher for BinHash {
    type Hasher = BinHasher;
    fn build_hasher(&self) -> BinHasher {
        BinHasher(0)
    }
}

#[derive(Clone, Copy, Debug)]
struct BinHasher(u64);

impl std::hash::Hasher for BinHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut word = [0u8; 8];
            word[..chunk.len()].copy_from_slice(chunk);
            self.write_u64(u64::from_le_bytes(word));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_i64(&mut self, v: i64) {
        self.write_u64(v as u64);
    }
    fn write_usize(&mut self, v: usize) {
        self.write_u64(v as u64);
    }
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let g = parent[parent[i as usize] as usize];
        parent[i as usize] = g;
        i = g;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        // The smaller index becomes the root, so roots do not depend on the visiting order of equal sets.
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}
