//! Nearest-neighbour pools: an alternative to the fixed feature grid of [`crate::learned`].
//!
//! A grid cell pools the training tuples whose features fall in a box fixed in advance; near a cell's faces that
//! box is lopsided, and with many features most cells are empty. A pool instead takes, for each query, the `K`
//! training tuples whose features are nearest to the query's in standardised feature space (each feature shifted by
//! its training mean and divided by its training standard deviation), and grows a mass tree over their poses
//! ([`crate::mass_tree`]: the same splitting, the same Dirichlet prior, the same exact density).
//!
//! # Cost
//!
//! * Building: standardisation and a kd-tree over the features, O(n log n); no trees over poses yet.
//! * Preparing a query: a k-nearest-neighbour search (O(K log n) for low dimensions), then growing one tree from
//!   `K` poses, O(K log K). With K = 500 this is a few hundred microseconds, paid once per reading; sampling and
//!   density queries then cost O(depth) like the grid sampler's.
//! * Memory: the training set is kept: `(4d + 17)` bytes per tuple (features and poses as `f32`, weights as `f32`,
//!   one byte of kd-tree), so 10⁶ tuples of 3 features take 29 MB; use fewer tuples (a few 10⁵) to stay within a
//!   20 MB budget, or the grid sampler, whose size follows its leaves instead.

use crate::features::FeatureError;
use crate::learned::{InputCounts, LearnedError};
use crate::mass_tree::{DirichletPrior, Item, MNode, MassLeaf, MassTreeConfig, PriorSpread, TreeView, grow_tree};
use crate::persist::{PersistError, SamplerFile, decode_validated};
use crate::sampler::PoseSampler;
use crate::support::FreeSpace;
use mcl_geometry::PoseBox;
use mcl_geometry::{Pose2, wrap_angle};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::BinaryHeap;

/// Everything that defines a pool sampler except its training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoolSamplerConfig {
    /// The pose domain: map bounds × headings.
    pub bounds: PoseBox,
    /// Number of features per tuple.
    pub feature_dim: usize,
    /// `K`: training tuples pooled per query (≥ 1).
    pub pool_size: u32,
    /// How each query's tree is grown.
    pub tree: MassTreeConfig,
    /// The Dirichlet prior on leaf probabilities.
    pub prior: DirichletPrior,
}

impl PoolSamplerConfig {
    /// A configuration with default tree and prior settings and pools of 500.
    pub fn new(bounds: PoseBox, feature_dim: usize) -> Self {
        Self { bounds, feature_dim, pool_size: 500, tree: MassTreeConfig::default(), prior: DirichletPrior::default() }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), LearnedError> {
        if !self.bounds.is_valid() {
            return Err(LearnedError::BadBounds(self.bounds));
        }
        if self.feature_dim == 0 || self.feature_dim > 255 {
            return Err(crate::mass_tree::ConfigError {
                field: "feature_dim",
                value: self.feature_dim as f64,
                expected: "in 1..=255",
            }
            .into());
        }
        if self.pool_size == 0 {
            return Err(crate::mass_tree::ConfigError { field: "pool_size", value: 0.0, expected: ">= 1" }.into());
        }
        self.tree.validate()?;
        self.prior.validate()?;
        Ok(())
    }
}

/// Collects training tuples and builds a [`PoolSampler`].
#[derive(Clone, Debug)]
pub struct PoolSamplerBuilder {
    config: PoolSamplerConfig,
    support: Option<FreeSpace>,
    features: Vec<f64>,
    poses: Vec<[f64; 3]>,
    weights: Vec<f64>,
    counts: InputCounts,
}

impl PoolSamplerBuilder {
    /// A builder for a validated configuration.
    pub fn new(config: PoolSamplerConfig) -> Result<Self, LearnedError> {
        config.validate()?;
        Ok(Self {
            config,
            support: None,
            features: Vec::new(),
            poses: Vec::new(),
            weights: Vec::new(),
            counts: InputCounts::default(),
        })
    }

    /// Restricts the prior to a free-space set inside the bounds (Volume spread only).
    pub fn with_support(mut self, support: FreeSpace) -> Result<Self, LearnedError> {
        if self.config.prior.spread != PriorSpread::Volume {
            return Err(LearnedError::SupportNeedsVolumePrior);
        }
        check_inside(&self.config.bounds, &support)?;
        self.support = Some(support);
        Ok(self)
    }

    /// Adds one training tuple; the same rules as [`crate::LearnedSamplerBuilder::add`].
    pub fn add(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        let d = self.config.feature_dim;
        if features.len() != d {
            return Err(FeatureError::Dimension { expected: d, got: features.len() }.into());
        }
        let p = [pose.x, pose.y, wrap_angle(pose.theta)];
        if features.iter().chain(&p).any(|v| !v.is_finite()) {
            self.counts.non_finite += 1;
        } else if !(weight.is_finite() && weight > 0.0) {
            self.counts.bad_weight += 1;
        } else if !self.config.bounds.contains(p) {
            self.counts.outside_bounds += 1;
        } else {
            self.features.extend_from_slice(features);
            self.poses.push(p);
            self.weights.push(weight);
            self.counts.accepted += 1;
        }
        Ok(())
    }

    /// Number of tuples kept so far.
    pub fn len(&self) -> usize {
        self.weights.len()
    }

    /// Whether no tuple was kept.
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Standardises the features and builds the kd-tree.
    pub fn build(self) -> Result<PoolSampler, LearnedError> {
        let n = self.weights.len();
        let dropped = self.counts.non_finite + self.counts.bad_weight + self.counts.outside_bounds;
        if n == 0 {
            return Err(LearnedError::NoTrainingData { added: self.counts.accepted + dropped, dropped });
        }
        if n > u32::MAX as usize {
            return Err(LearnedError::TooLarge("more than 2^32 training tuples"));
        }
        let d = self.config.feature_dim;
        let mut mean = vec![0.0; d];
        let mut inv_std = vec![1.0; d];
        for a in 0..d {
            let m = (0..n).map(|i| self.features[i * d + a]).sum::<f64>() / n as f64;
            let var = (0..n).map(|i| (self.features[i * d + a] - m).powi(2)).sum::<f64>() / n as f64;
            mean[a] = m;
            // A constant feature carries no distance information; leave it unscaled.
            inv_std[a] = if var > 0.0 { 1.0 / var.sqrt() } else { 1.0 };
        }
        let mut points: Vec<(Vec<f32>, [f32; 3], f32)> = (0..n)
            .map(|i| {
                let f = (0..d).map(|a| ((self.features[i * d + a] - mean[a]) * inv_std[a]) as f32).collect();
                let p = self.poses[i];
                (f, [p[0] as f32, p[1] as f32, p[2] as f32], self.weights[i] as f32)
            })
            .collect();
        // f32 rounding can move a pose onto or past a face of the bounds, or a weight to zero: pull them back.
        for pt in &mut points {
            for k in 0..3 {
                let (lo, hi) = (self.config.bounds.min[k], self.config.bounds.max[k]);
                let v = f64::from(pt.1[k]);
                if v < lo || v > hi {
                    pt.1[k] = v.clamp(lo, hi) as f32;
                    if f64::from(pt.1[k]) < lo {
                        pt.1[k] = next_up(pt.1[k]);
                    } else if f64::from(pt.1[k]) > hi {
                        pt.1[k] = next_down(pt.1[k]);
                    }
                }
            }
            if pt.2 <= 0.0 || !pt.2.is_finite() {
                pt.2 = f32::MIN_POSITIVE;
            }
        }
        let mut split_dims = vec![0u8; n];
        build_kd(&mut points, &mut split_dims, d);
        let mut features = Vec::with_capacity(n * d);
        let mut poses = Vec::with_capacity(n);
        let mut weights = Vec::with_capacity(n);
        for (f, p, w) in points {
            features.extend_from_slice(&f);
            poses.push(p);
            weights.push(w);
        }
        Ok(PoolSampler {
            config: self.config,
            support: self.support,
            mean,
            inv_std,
            features,
            poses,
            weights,
            split_dims,
            input: self.counts,
        })
    }
}

fn next_up(v: f32) -> f32 {
    if v >= 0.0 { f32::from_bits(v.to_bits() + 1) } else { f32::from_bits(v.to_bits() - 1) }
}

fn next_down(v: f32) -> f32 {
    if v > 0.0 { f32::from_bits(v.to_bits() - 1) } else { f32::from_bits(v.to_bits() + 1) }
}

fn check_inside(bounds: &PoseBox, support: &FreeSpace) -> Result<(), LearnedError> {
    let (lo, hi) = support.bounds();
    let tol = |v: f64| 1e-9 * v.abs().max(1.0);
    if (0..2).all(|d| lo[d] >= bounds.min[d] - tol(bounds.min[d]) && hi[d] <= bounds.max[d] + tol(bounds.max[d])) {
        Ok(())
    } else {
        Err(LearnedError::SupportOutsideBounds { grid: (lo, hi), bounds: *bounds })
    }
}

/// Arranges points as an implicit kd-tree: the range `[lo, hi)` has its splitting point at `mid = (lo + hi) / 2`,
/// split along `split_dims[mid]` (the dimension of largest spread), with smaller values in `[lo, mid)` and larger
/// ones in `(mid, hi)`.
fn build_kd(points: &mut [(Vec<f32>, [f32; 3], f32)], dims: &mut [u8], d: usize) {
    if points.len() <= 1 {
        return;
    }
    let mut best = (0usize, -1.0f32);
    for a in 0..d {
        let (lo, hi) =
            points.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| (l.min(p.0[a]), h.max(p.0[a])));
        if hi - lo > best.1 {
            best = (a, hi - lo);
        }
    }
    let a = best.0;
    let mid = points.len() / 2;
    points.select_nth_unstable_by(mid, |x, y| x.0[a].total_cmp(&y.0[a]));
    dims[mid] = a as u8;
    let (lp, rest) = points.split_at_mut(mid);
    let (ld, rd) = dims.split_at_mut(mid);
    let rp = &mut rest[1..];
    let rd = &mut rd[1..];
    if lp.len() + rp.len() > 4096 {
        rayon::join(|| build_kd(lp, ld, d), || build_kd(rp, rd, d));
    } else {
        build_kd(lp, ld, d);
        build_kd(rp, rd, d);
    }
}

/// A learned sampler over nearest-neighbour pools; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PoolSamplerData")]
pub struct PoolSampler {
    config: PoolSamplerConfig,
    support: Option<FreeSpace>,
    mean: Vec<f64>,
    inv_std: Vec<f64>,
    /// Standardised features, `n × d`, in kd-tree order.
    features: Vec<f32>,
    poses: Vec<[f32; 3]>,
    weights: Vec<f32>,
    split_dims: Vec<u8>,
    input: InputCounts,
}

/// The serialised form of a [`PoolSampler`], checked before use.
#[derive(Deserialize)]
pub(crate) struct PoolSamplerData {
    config: PoolSamplerConfig,
    support: Option<FreeSpace>,
    mean: Vec<f64>,
    inv_std: Vec<f64>,
    features: Vec<f32>,
    poses: Vec<[f32; 3]>,
    weights: Vec<f32>,
    split_dims: Vec<u8>,
    input: InputCounts,
}

impl TryFrom<PoolSamplerData> for PoolSampler {
    type Error = LearnedError;

    fn try_from(d: PoolSamplerData) -> Result<Self, LearnedError> {
        d.config.validate()?;
        let dim = d.config.feature_dim;
        let n = d.poses.len();
        let corrupt = LearnedError::Corrupt;
        if let Some(s) = &d.support {
            if d.config.prior.spread != PriorSpread::Volume {
                return Err(LearnedError::SupportNeedsVolumePrior);
            }
            check_inside(&d.config.bounds, s)?;
        }
        if n == 0 || d.weights.len() != n || d.split_dims.len() != n || d.features.len() != n * dim {
            return Err(corrupt("array lengths disagree"));
        }
        if d.mean.len() != dim || d.inv_std.len() != dim {
            return Err(corrupt("standardisation has the wrong dimension"));
        }
        if d.mean.iter().chain(&d.inv_std).any(|v| !v.is_finite()) || d.inv_std.iter().any(|&v| v <= 0.0) {
            return Err(corrupt("standardisation not finite"));
        }
        if d.features.iter().any(|v| !v.is_finite()) || d.weights.iter().any(|&w| !(w.is_finite() && w > 0.0)) {
            return Err(corrupt("non-finite feature or weight"));
        }
        let b = &d.config.bounds;
        if d.poses.iter().any(|p| !b.contains([f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])) {
            return Err(corrupt("training pose outside the bounds"));
        }
        if d.split_dims.iter().any(|&a| a as usize >= dim) {
            return Err(corrupt("kd-tree split dimension out of range"));
        }
        Ok(PoolSampler {
            config: d.config,
            support: d.support,
            mean: d.mean,
            inv_std: d.inv_std,
            features: d.features,
            poses: d.poses,
            weights: d.weights,
            split_dims: d.split_dims,
            input: d.input,
        })
    }
}

impl SamplerFile for PoolSampler {
    const KIND: u8 = 2;

    fn decode(payload: &[u8]) -> Result<Self, PersistError> {
        decode_validated::<PoolSamplerData, PoolSampler>(payload)
    }
}

/// A pool query: the tree grown from the `K` nearest training tuples.
#[derive(Clone, Debug, PartialEq)]
pub struct PoolQuery {
    nodes: Vec<MNode>,
    prior_frac: f64,
    n_eff: f64,
    radius: f64,
}

impl PoolQuery {
    /// Distance (standardised feature units) from the query to the farthest pooled tuple.
    pub fn radius(&self) -> f64 {
        self.radius
    }
    /// Kish effective sample size of the pooled weights.
    pub fn effective_samples(&self) -> f64 {
        self.n_eff
    }
    /// Number of leaves of the query's tree.
    pub fn leaf_count(&self) -> usize {
        self.nodes.len().div_ceil(2)
    }
}

/// A candidate neighbour: squared distance, then index (so ties resolve the same way every time).
#[derive(Clone, Copy, Debug)]
struct Cand(f64, u32);
impl PartialEq for Cand {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o).is_eq()
    }
}
impl Eq for Cand {}
impl PartialOrd for Cand {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cand {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&o.0).then(self.1.cmp(&o.1))
    }
}

impl PoolSampler {
    /// The configuration it was built with.
    pub fn config(&self) -> &PoolSamplerConfig {
        &self.config
    }

    /// Training tuples kept.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether the sampler holds no tuple (never true for a built sampler).
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Training tuples accepted and dropped.
    pub fn input(&self) -> InputCounts {
        self.input
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.features.capacity() * 4
            + self.poses.capacity() * 12
            + self.weights.capacity() * 4
            + self.split_dims.capacity()
            + (self.mean.capacity() + self.inv_std.capacity()) * 8
            + self.support.as_ref().map_or(0, FreeSpace::memory_bytes)
    }

    /// Indices of the `k` training tuples nearest to standardised `q`, nearest first.
    fn nearest(&self, q: &[f64], k: usize) -> Vec<Cand> {
        let d = self.config.feature_dim;
        let mut heap: BinaryHeap<Cand> = BinaryHeap::with_capacity(k + 1);
        // Explicit stack of ranges [lo, hi) still to visit, with the squared distance bound of their side.
        let mut stack: Vec<(usize, usize, f64)> = vec![(0, self.poses.len(), 0.0)];
        while let Some((lo, hi, bound)) = stack.pop() {
            if heap.len() == k && heap.peek().is_some_and(|w| bound > w.0) {
                continue;
            }
            if hi - lo <= 8 {
                for i in lo..hi {
                    self.offer(&mut heap, k, q, i, d);
                }
                continue;
            }
            let mid = (lo + hi) / 2;
            self.offer(&mut heap, k, q, mid, d);
            let a = self.split_dims[mid] as usize;
            let diff = q[a] - f64::from(self.features[mid * d + a]);
            let (near, far) = if diff < 0.0 { ((lo, mid), (mid + 1, hi)) } else { ((mid + 1, hi), (lo, mid)) };
            // Far side first on the stack, so the near side is searched first.
            stack.push((far.0, far.1, bound.max(diff * diff)));
            stack.push((near.0, near.1, bound));
        }
        heap.into_sorted_vec()
    }

    #[inline]
    fn offer(&self, heap: &mut BinaryHeap<Cand>, k: usize, q: &[f64], i: usize, d: usize) {
        let f = &self.features[i * d..(i + 1) * d];
        let dist: f64 = f.iter().zip(q).map(|(&a, &b)| (f64::from(a) - b).powi(2)).sum();
        let c = Cand(dist, i as u32);
        if heap.len() < k {
            heap.push(c);
        } else if heap.peek().is_some_and(|w| c < *w) {
            heap.pop();
            heap.push(c);
        }
    }

    fn view<'a>(&'a self, q: &'a PoolQuery) -> TreeView<'a> {
        TreeView {
            nodes: &q.nodes,
            root: &self.config.bounds,
            prior_frac: q.prior_frac,
            support: self.support.as_ref(),
        }
    }

    /// The leaves of a query's tree with their probabilities (for inspection and tests; allocates).
    pub fn leaves(&self, q: &PoolQuery) -> Vec<MassLeaf> {
        self.view(q).leaves()
    }
}

impl PoseSampler for PoolSampler {
    type Query = PoolQuery;

    fn feature_dim(&self) -> usize {
        self.config.feature_dim
    }

    fn prepare(&self, features: &[f64]) -> Result<PoolQuery, FeatureError> {
        let d = self.config.feature_dim;
        if features.len() != d {
            return Err(FeatureError::Dimension { expected: d, got: features.len() });
        }
        if let Some((index, &value)) = features.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FeatureError::NonFinite { index, value });
        }
        let q: Vec<f64> = (0..d).map(|a| (features[a] - self.mean[a]) * self.inv_std[a]).collect();
        let k = (self.config.pool_size as usize).min(self.poses.len());
        let found = self.nearest(&q, k);
        let radius = found.last().map_or(0.0, |c| c.0.sqrt());
        let mut items: Vec<Item> = found
            .iter()
            .map(|c| {
                let p = self.poses[c.1 as usize];
                Item {
                    p: [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])],
                    w: f64::from(self.weights[c.1 as usize]),
                }
            })
            .collect();
        let t =
            grow_tree(&mut items, &self.config.bounds, &self.config.tree, &self.config.prior, self.support.is_some());
        Ok(PoolQuery { nodes: t.nodes, prior_frac: t.prior_frac, n_eff: t.n_eff, radius })
    }

    fn sample_prepared<R: Rng + ?Sized>(&self, query: &PoolQuery, rng: &mut R) -> Pose2 {
        let p = self.view(query).sample(rng);
        Pose2::new(p[0], p[1], p[2])
    }

    fn log_density_prepared(&self, query: &PoolQuery, pose: &Pose2) -> f64 {
        self.view(query).density([pose.x, pose.y, wrap_angle(pose.theta)]).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    #[test]
    fn nearest_neighbours_match_brute_force() {
        let bounds = PoseBox::planar(0.0, 1.0, 0.0, 1.0);
        let mut cfg = PoolSamplerConfig::new(bounds, 3);
        cfg.pool_size = 37;
        let mut b = PoolSamplerBuilder::new(cfg).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        for i in 0..5000 {
            let f = [rng.random::<f64>() * 10.0, rng.random::<f64>(), (i % 7) as f64];
            b.add(&f, Pose2::new(0.5, 0.5, 0.0), 1.0).unwrap();
        }
        let s = b.build().unwrap();
        for _ in 0..50 {
            let q: Vec<f64> = (0..3).map(|_| rng.random::<f64>() * 2.0 - 1.0).collect();
            let got: Vec<u32> = s.nearest(&q, 37).iter().map(|c| c.1).collect();
            let mut all: Vec<Cand> = (0..s.len())
                .map(|i| {
                    let f = &s.features[i * 3..i * 3 + 3];
                    Cand(f.iter().zip(&q).map(|(&a, &b)| (f64::from(a) - b).powi(2)).sum(), i as u32)
                })
                .collect();
            all.sort();
            let want: Vec<u32> = all[..37].iter().map(|c| c.1).collect();
            assert_eq!(got, want);
        }
    }
}
