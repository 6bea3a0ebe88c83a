//! Nearest-neighbour box mixtures: a learned dual sampler whose density is a finite mixture of boxes around the
//! poses of the training scans that resemble the query most (the article's §5 learns `q̄(x | f(o))` from tuples
//! `⟨f(o), x⟩`; this is the same estimate with the kd-tree over poses replaced by kernels around the neighbours).
//!
//! # Model
//!
//! Each feature is *rank-normalised* by its training distribution: `u_a = F_a(f_a)` with `F_a` the empirical
//! distribution function of feature `a` over the training set (a table of [`NeighbourSamplerConfig::rank_knots`]
//! quantiles, interpolated linearly between knots; a value shared by several knots gets their mean rank), and
//! stored in 255 steps, `U_a = round(255 u_a)`. Distances are then
//!
//! ```text
//! D(f, g) = Σ_a min(|U_a(f) − U_a(g)|, C)²,     C = round(255 c) (at least 1)
//! ```
//!
//! with the cap `c` of [`NeighbourSamplerConfig::feature_cap`], in exact integer arithmetic, so that features with
//! heavy tails or point masses (a median range clipped at the sensor's range) count by rank, not by metres, and one
//! feature far off (a sector looking through an open door) cannot push a neighbour away.
//!
//! For a query `f`, the training tuples are ranked by distance (ties by training order) and every scale `s` of
//! [`NeighbourSamplerConfig::scales`] spreads its share `σ_s` over its `k_s` nearest tuples: tuple `i` gets the
//! weight `w_i ∝ ω_i Σ_s σ_s / k_s` over the scales that reach it (`ω_i` its training weight, 1 for synthetic
//! training; the `w_i` are normalised to sum to one). Tuple `i`, at pose `(x_i, y_i, θ_i)`, contributes the box
//!
//! ```text
//! B_i = [x_i − h, x_i + h] × [y_i − h, y_i + h] × [θ_i − h_θ, θ_i + h_θ]   (θ modulo 2π)
//! ```
//!
//! (one box per distinct shape `(h, h_θ)` among the scales that reach it), restricted to the free space `F`, with
//! the uniform density on `B_i ∩ F`. With `A_i` the free area of the box's
//! square (exact: a sum of cell overlaps) the density of the query is
//!
//! ```text
//! q̄(x | f) = Σ_i w_i · 1[x ∈ B_i ∩ F] / (A_i · 2 h_θ),     Σ_i w_i = 1,
//! ```
//!
//! which integrates to one over the free space × headings by construction and is zero in walls and unknown space.
//! Drawing picks a box with probability `w_i`, then a point uniform in `B_i ∩ F` (rejection from the square, with an
//! exact draw over the box's free cells after 16 misses), so samples follow `q̄` exactly.
//!
//! # Cost
//!
//! * Building: rank tables (one sort per feature), O(n d log n).
//! * Preparing a query: the k nearest neighbours by one pass over the training ranks, sixteen tuples at a time (a
//!   kd-tree cannot prune with capped distances in a dozen dimensions: a bound on one coordinate is at most `C²`,
//!   below the typical k-th distance), then the free area of each box (a pass over the rows of map cells it
//!   covers) and a spatial index of the boxes: a bit set of the index squares some box touches (each box touches
//!   at most four), with ranks, and the boxes of each such square.
//! * `log_density`: one free-space test, one bit of the index's bit set (a few kilobytes: most poses away from
//!   every box stop there), then a test per box touching the pose's `2h × 2h` index square: O(boxes there), not
//!   O(k).
//! * Sampling: one binary search over the cumulative box weights and, on average, `1 / (free share of the box)`
//!   uniform draws.
//! * Memory (and file size): `d + 6` bytes per training tuple (ranks as one byte, a step of 1/255 in rank, well
//!   below the distances that matter; the pose as three `u16`: x and y in steps of 1/65535 of the map's extent, θ
//!   in steps of 2π/65536), four more when weights are not all equal, plus the rank tables and the free-space bit
//!   set. The stored (quantised) pose is the box centre, so quantisation moves a box by at most half a step and
//!   leaves the density exact.

use crate::features::FeatureError;
use crate::learned::{InputCounts, LearnedError};
use crate::mass_tree::ConfigError;
use crate::persist::{PersistError, SamplerFile, decode_validated};
use crate::sampler::PoseSampler;
use crate::support::FreeSpace;
use mcl_geometry::{Pose2, wrap_angle};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::collections::BinaryHeap;
use std::f64::consts::PI;

/// One scale of the mixture: a share of the probability spread evenly over the `neighbours` nearest training
/// tuples, each a box of half-sides `half_width` (metres) and `half_heading` (radians).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeighbourScale {
    /// `k_s`: nearest training tuples this scale uses (≥ 1; fewer when the training set is smaller).
    pub neighbours: u32,
    /// `σ_s`: the scale's share of the probability, in (0, 1]; the shares of all scales sum to one.
    pub share: f64,
    /// `h`: half-side of each box in x and y, metres, in [0.001, 1000].
    pub half_width: f64,
    /// `h_θ`: half-width of each box in heading, radians, in [10⁻⁶, π].
    pub half_heading: f64,
}

/// Everything that defines a [`NeighbourSampler`] except its training data and free space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NeighbourSamplerConfig {
    /// Number of features per tuple (1 ..= 255).
    pub feature_dim: usize,
    /// The scales of the mixture (at least one, shares summing to one within 1e-9).
    pub scales: Vec<NeighbourScale>,
    /// Quantiles kept per feature for the rank normalisation (≥ 2; the table has `rank_knots + 1` values).
    pub rank_knots: u32,
    /// `c`: the largest rank difference one feature contributes to the distance (module documentation), in rank
    /// units; positive, and 1 or more (`+∞`) for the plain Euclidean distance of the ranks.
    pub feature_cap: f64,
}

impl NeighbourSamplerConfig {
    /// One scale of `neighbours` boxes of half-sides 0.25 m and 10°, all features weighted alike, 4096 rank
    /// knots.
    pub fn new(feature_dim: usize, neighbours: u32) -> Self {
        Self {
            feature_dim,
            scales: vec![NeighbourScale { neighbours, share: 1.0, half_width: 0.25, half_heading: 10f64.to_radians() }],
            rank_knots: 4096,
            feature_cap: f64::INFINITY,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), LearnedError> {
        let bad = |field: &'static str, value: f64, expected: &'static str| {
            Err(LearnedError::Config(ConfigError { field, value, expected }))
        };
        if self.feature_dim == 0 || self.feature_dim > 255 {
            return bad("feature_dim", self.feature_dim as f64, "in 1..=255");
        }
        if self.scales.is_empty() || self.scales.len() > 16 {
            return bad("scales", self.scales.len() as f64, "1 to 16 scales");
        }
        for s in &self.scales {
            if s.neighbours == 0 {
                return bad("scales.neighbours", 0.0, ">= 1");
            }
            if !(s.share > 0.0 && s.share <= 1.0) {
                return bad("scales.share", s.share, "in (0, 1]");
            }
            if !(1e-3..=1e3).contains(&s.half_width) {
                return bad("scales.half_width", s.half_width, "in [0.001, 1000] m");
            }
            if !(1e-6..=PI).contains(&s.half_heading) {
                return bad("scales.half_heading", s.half_heading, "in [1e-6, pi] rad");
            }
        }
        let total: f64 = self.scales.iter().map(|s| s.share).sum();
        if (total - 1.0).abs() > 1e-9 {
            return bad("scales.share", total, "shares summing to 1");
        }
        if self.feature_cap.is_nan() || self.feature_cap <= 0.0 {
            return bad("feature_cap", self.feature_cap, "> 0");
        }
        if self.rank_knots < 2 || self.rank_knots > 1 << 20 {
            return bad("rank_knots", f64::from(self.rank_knots), "in 2..=1048576");
        }
        Ok(())
    }

    /// The largest `k_s`.
    pub fn max_neighbours(&self) -> u32 {
        self.scales.iter().map(|s| s.neighbours).max().unwrap_or(0)
    }

    /// `C`: the cap in rank steps.
    fn cap_steps(&self) -> u8 {
        (self.feature_cap * 255.0).round().clamp(1.0, 255.0) as u8
    }
}

/// Collects training tuples and builds a [`NeighbourSampler`].
#[derive(Clone, Debug)]
pub struct NeighbourSamplerBuilder {
    config: NeighbourSamplerConfig,
    support: FreeSpace,
    codec: PoseCodec,
    features: Vec<f64>,
    poses: Vec<[u16; 3]>,
    weights: Vec<f32>,
    counts: InputCounts,
}

impl NeighbourSamplerBuilder {
    /// A builder for a validated configuration over the free space `support` (the boxes are restricted to it).
    pub fn new(config: NeighbourSamplerConfig, support: FreeSpace) -> Result<Self, LearnedError> {
        config.validate()?;
        let codec = PoseCodec::of(&support);
        Ok(Self {
            config,
            support,
            codec,
            features: Vec::new(),
            poses: Vec::new(),
            weights: Vec::new(),
            counts: InputCounts::default(),
        })
    }

    /// Reserves room for `n` more tuples.
    pub fn reserve(&mut self, n: usize) {
        self.features.reserve(n * self.config.feature_dim);
        self.poses.reserve(n);
        self.weights.reserve(n);
    }

    /// Adds one training tuple. Tuples with a non-finite feature or pose, a weight that is not finite and positive,
    /// or a pose outside the free space (after quantisation) are dropped and counted; a feature vector of the wrong
    /// length is an error.
    pub fn add(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        let d = self.config.feature_dim;
        if features.len() != d {
            return Err(FeatureError::Dimension { expected: d, got: features.len() }.into());
        }
        if features.iter().any(|v| !v.is_finite()) || !pose.is_finite() {
            self.counts.non_finite += 1;
        } else if !(weight.is_finite() && weight > 0.0 && (weight as f32) > 0.0 && (weight as f32).is_finite()) {
            self.counts.bad_weight += 1;
        } else if let Some(p) = self.codec.encode(&pose).filter(|p| {
            let [x, y, _] = self.codec.decode(p);
            self.support.contains(x, y)
        }) {
            self.features.extend_from_slice(features);
            self.poses.push(p);
            self.weights.push(weight as f32);
            self.counts.accepted += 1;
        } else {
            self.counts.outside_bounds += 1;
        }
        Ok(())
    }

    /// Tuples kept so far.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether no tuple was kept.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Rank-normalises the features (in parallel; the result does not depend on the number of threads).
    pub fn build(self) -> Result<NeighbourSampler, LearnedError> {
        let n = self.poses.len();
        if n == 0 {
            return Err(LearnedError::NoTrainingData {
                added: self.counts.accepted
                    + self.counts.non_finite
                    + self.counts.bad_weight
                    + self.counts.outside_bounds,
                dropped: self.counts.non_finite + self.counts.bad_weight + self.counts.outside_bounds,
            });
        }
        if n >= u32::MAX as usize {
            return Err(LearnedError::TooLarge("more than 2^32 - 1 training tuples"));
        }
        let d = self.config.feature_dim;
        let m = self.config.rank_knots as usize;
        // Rank tables: knot j of feature a is the training value of rank round(j (n − 1) / m).
        let knots: Vec<Vec<f64>> = {
            use rayon::prelude::*;
            (0..d)
                .into_par_iter()
                .map(|a| {
                    let mut col: Vec<f64> = (0..n).map(|i| self.features[i * d + a]).collect();
                    col.sort_unstable_by(f64::total_cmp);
                    (0..=m).map(|j| col[((j as u128 * (n as u128 - 1) + m as u128 / 2) / m as u128) as usize]).collect()
                })
                .collect()
        };
        let table = RankTable { knots: knots.concat(), dim: d, knots_per_feature: m as u32 };
        let mut ranks = vec![0u8; n * d];
        for i in 0..n {
            for a in 0..d {
                ranks[i * d + a] = to_u8(table.rank(a, self.features[i * d + a]));
            }
        }
        let uniform = self.weights.iter().all(|&w| w == self.weights[0]);
        let blocks = block_layout(&ranks, n, d);
        let poses = self.poses.concat();
        let weights = if uniform { Vec::new() } else { self.weights };
        let cap = self.config.cap_steps();
        Ok(NeighbourSampler {
            config: self.config,
            support: self.support,
            table,
            ranks: blocks,
            poses,
            weights,
            input: self.counts,
            cap,
            codec: self.codec,
        })
    }
}

/// Tuples per block of the rank array: the distance scan handles one block of tuples per step (16 bytes, one
/// vector register of most machines).
const LANES: usize = 16;

/// Row-major ranks (`n × d`) in blocks of [`LANES`] tuples, feature-major inside a block: the rank of feature `a`
/// of tuple `b · LANES + l` is at `(b · d + a) · LANES + l`. The last block is padded with zeros.
fn block_layout(ranks: &[u8], n: usize, d: usize) -> Vec<u8> {
    let blocks = n.div_ceil(LANES);
    let mut out = vec![0u8; blocks * d * LANES];
    for i in 0..n {
        let (b, l) = (i / LANES, i % LANES);
        for a in 0..d {
            out[(b * d + a) * LANES + l] = ranks[i * d + a];
        }
    }
    out
}

/// Quantile tables of the rank normalisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RankTable {
    /// `dim × (knots_per_feature + 1)` values, feature by feature, each run non-decreasing.
    knots: Vec<f64>,
    dim: usize,
    knots_per_feature: u32,
}

impl RankTable {
    /// `F_a(v)` in [0, 1] (module documentation).
    fn rank(&self, a: usize, v: f64) -> f64 {
        let m = self.knots_per_feature as usize;
        let k = &self.knots[a * (m + 1)..(a + 1) * (m + 1)];
        let lo = k.partition_point(|&q| q < v);
        let hi = k.partition_point(|&q| q <= v);
        if hi > lo {
            // v equals knots lo..hi: their mean rank.
            return (lo + hi - 1) as f64 / (2 * m) as f64;
        }
        if lo == 0 {
            return 0.0;
        }
        if lo > m {
            return 1.0;
        }
        let (a0, a1) = (k[lo - 1], k[lo]);
        ((lo - 1) as f64 + (v - a0) / (a1 - a0)) / m as f64
    }
}

#[inline]
fn to_u8(u: f64) -> u8 {
    (u.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// A learned dual sampler of nearest-neighbour boxes; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NeighbourSampler {
    config: NeighbourSamplerConfig,
    support: FreeSpace,
    table: RankTable,
    /// Rank-normalised features, one byte each (0 ↔ rank 0, 255 ↔ rank 1), in blocks ([`block_layout`]).
    ranks: Vec<u8>,
    /// Quantised poses in training order, three values per tuple ([`PoseCodec`]).
    #[serde(with = "packed_u16")]
    poses: Vec<u16>,
    /// Weights in training order; empty when all tuples weigh the same.
    weights: Vec<f32>,
    input: InputCounts,
    #[serde(skip)]
    cap: u8,
    #[serde(skip)]
    codec: PoseCodec,
}

#[derive(Deserialize)]
struct NeighbourSamplerData {
    config: NeighbourSamplerConfig,
    support: FreeSpace,
    table: RankTable,
    ranks: Vec<u8>,
    #[serde(with = "packed_u16")]
    poses: Vec<u16>,
    weights: Vec<f32>,
    input: InputCounts,
}

impl TryFrom<NeighbourSamplerData> for NeighbourSampler {
    type Error = LearnedError;

    fn try_from(mut d: NeighbourSamplerData) -> Result<Self, LearnedError> {
        let corrupt = LearnedError::Corrupt;
        d.config.validate()?;
        let dim = d.config.feature_dim;
        let n = d.poses.len() / 3;
        if n == 0 || !d.poses.len().is_multiple_of(3) {
            return Err(corrupt("no training tuple, or a pose array not in threes"));
        }
        if d.ranks.len() != n.div_ceil(LANES) * dim * LANES {
            return Err(corrupt("array lengths differ from the tuple count"));
        }
        if !d.weights.is_empty() && (d.weights.len() != n || d.weights.iter().any(|w| !(w.is_finite() && *w > 0.0))) {
            return Err(corrupt("weights not one finite positive value per tuple"));
        }
        let tail = n % LANES;
        if tail != 0 {
            let last = (n / LANES) * dim * LANES;
            if d.ranks[last..].chunks_exact(LANES).any(|lanes| lanes[tail..].iter().any(|&r| r != 0)) {
                return Err(corrupt("padding of the last rank block is not zero"));
            }
        }
        let m = d.config.rank_knots;
        if d.table.dim != dim || d.table.knots_per_feature != m || d.table.knots.len() != dim * (m as usize + 1) {
            return Err(corrupt("rank table does not match the configuration"));
        }
        for run in d.table.knots.chunks_exact(m as usize + 1) {
            if run.iter().any(|v| !v.is_finite()) || run.windows(2).any(|w| w[1] < w[0]) {
                return Err(corrupt("rank table values not finite and non-decreasing"));
            }
        }
        let codec = PoseCodec::of(&d.support);
        if d.poses.chunks_exact(3).any(|p| {
            let [x, y, _] = codec.decode(&[p[0], p[1], p[2]]);
            !d.support.contains(x, y)
        }) {
            return Err(corrupt("a training pose lies outside the free space"));
        }
        let cap = d.config.cap_steps();
        // Decoding grows the arrays by doubling: keep what a built sampler holds.
        d.ranks.shrink_to_fit();
        d.poses.shrink_to_fit();
        d.weights.shrink_to_fit();
        d.table.knots.shrink_to_fit();
        Ok(NeighbourSampler {
            config: d.config,
            support: d.support,
            table: d.table,
            ranks: d.ranks,
            poses: d.poses,
            weights: d.weights,
            input: d.input,
            cap,
            codec,
        })
    }
}

impl<'de> Deserialize<'de> for NeighbourSampler {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        let data = NeighbourSamplerData::deserialize(de)?;
        NeighbourSampler::try_from(data).map_err(serde::de::Error::custom)
    }
}

impl SamplerFile for NeighbourSampler {
    const KIND: u8 = 3;

    fn decode(payload: &[u8]) -> Result<Self, PersistError> {
        decode_validated::<NeighbourSamplerData, NeighbourSampler>(payload)
    }
}

/// One box of a prepared query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourBox {
    /// Centre `(x, y, θ)`: the pose of a training tuple.
    pub centre: [f64; 3],
    /// Half-side in x and y, metres.
    pub half_width: f64,
    /// Half-width in heading, radians.
    pub half_heading: f64,
    /// Mixture weight `w_i`.
    pub weight: f64,
    /// Free area of the box's square, m² (`A_i`).
    pub free_area: f64,
    /// `w_i / (A_i · 2 h_θ)`: what the box adds to the density inside its free part.
    pub density: f64,
    /// Rank of the training tuple among the query's neighbours (0: nearest).
    pub rank: u32,
}

/// A query: the boxes of the nearest training tuples, with a spatial index over them.
#[derive(Clone, Debug, PartialEq)]
pub struct NeighbourQuery {
    boxes: Vec<NeighbourBox>,
    /// Cumulative box weights, for drawing.
    cumulative: Vec<f64>,
    /// The spatial index: the plane is cut into squares; `occupied` has one bit per square (row by row), set where
    /// some box touches the square; `rank[w]` counts the set bits of the words before word `w`; the `r`-th
    /// occupied square's boxes are `index[offsets[r]..offsets[r + 1]]`.
    occupied: Vec<u64>,
    rank: Vec<u32>,
    offsets: Vec<u32>,
    index: Vec<u32>,
    index_origin: [f64; 2],
    index_cell: f64,
    index_width: u64,
    index_height: u64,
    /// Distance (rank units) to the farthest neighbour used.
    radius: f64,
}

impl NeighbourQuery {
    /// The mixture's boxes.
    pub fn boxes(&self) -> &[NeighbourBox] {
        &self.boxes
    }

    /// Distance, in rank units (`√D / 255`), from the query to the farthest neighbour used.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// Number of `(index cell, box)` entries of the spatial index.
    pub fn index_len(&self) -> usize {
        self.index.len()
    }

    /// The square of a point, `None` off the indexed area.
    #[inline]
    fn square(&self, x: f64, y: f64) -> Option<u64> {
        let gx = (x - self.index_origin[0]) / self.index_cell;
        let gy = (y - self.index_origin[1]) / self.index_cell;
        // Truncation is the floor for the non-negative values kept.
        if gx >= 0.0 && gy >= 0.0 && gx < self.index_width as f64 && gy < self.index_height as f64 {
            Some(gy as u64 * self.index_width + gx as u64)
        } else {
            None
        }
    }

    /// The boxes touching square `sq` (their indices, ascending).
    #[inline]
    fn boxes_at(&self, sq: u64) -> &[u32] {
        let (w, bit) = ((sq / 64) as usize, sq % 64);
        let word = self.occupied[w];
        if word >> bit & 1 == 0 {
            return &[];
        }
        let r = (self.rank[w] + (word & ((1u64 << bit) - 1)).count_ones()) as usize;
        &self.index[self.offsets[r] as usize..self.offsets[r + 1] as usize]
    }
}

/// A candidate neighbour: distance `D`, then training index (so ties resolve the same way every time).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
struct Cand {
    dist: u32,
    pos: u32,
}

/// `acc[l] += min(|q − lanes[l]|, cap)²` for the sixteen lanes of one feature, in two passes (bytes, then sums)
/// that map onto vector instructions.
#[inline(always)]
fn add_capped_squares<A: Accumulator>(acc: &mut [A; LANES], lanes: &[u8; LANES], q: u8, cap: u8) {
    let mut t = [0u8; LANES];
    for l in 0..LANES {
        t[l] = (q.max(lanes[l]) - q.min(lanes[l])).min(cap);
    }
    for l in 0..LANES {
        acc[l] = acc[l].add_square(A::from_u8(t[l]));
    }
}

/// The per-lane sum of the distance scan: `u16` when it cannot overflow (twice the lanes per instruction), else
/// `u32`.
trait Accumulator: Copy {
    const ZERO: Self;
    fn from_u8(v: u8) -> Self;
    fn add_square(self, t: Self) -> Self;
    fn to_u32(self) -> u32;
}

impl Accumulator for u16 {
    const ZERO: Self = 0;
    #[inline]
    fn from_u8(v: u8) -> Self {
        u16::from(v)
    }
    #[inline]
    fn add_square(self, t: Self) -> Self {
        self.wrapping_add(t.wrapping_mul(t))
    }
    #[inline]
    fn to_u32(self) -> u32 {
        u32::from(self)
    }
}

impl Accumulator for u32 {
    const ZERO: Self = 0;
    #[inline]
    fn from_u8(v: u8) -> Self {
        u32::from(v)
    }
    #[inline]
    fn add_square(self, t: Self) -> Self {
        self.wrapping_add(t.wrapping_mul(t))
    }
    #[inline]
    fn to_u32(self) -> u32 {
        self
    }
}
/// A half-width with the slack of box membership tests.
#[inline]
fn slack(h: f64) -> f64 {
    h * (1.0 + 1e-12) + 1e-12
}

/// Misses of the rejection draw before a box is sampled over its free cells.
const REJECTION_TRIES: usize = 16;

impl NeighbourSampler {
    /// The configuration it was built with.
    pub fn config(&self) -> &NeighbourSamplerConfig {
        &self.config
    }

    /// The free space the boxes are restricted to.
    pub fn support(&self) -> &FreeSpace {
        &self.support
    }

    /// Training tuples kept.
    pub fn len(&self) -> usize {
        self.poses.len() / 3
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
        self.ranks.capacity()
            + self.poses.capacity() * 2
            + self.weights.capacity() * 4
            + self.table.knots.capacity() * 8
            + self.support.memory_bytes()
    }

    /// The rank-normalised features `u = F(f)` of a feature vector (each in [0, 1]).
    pub fn ranks_of(&self, features: &[f64]) -> Result<Vec<f64>, FeatureError> {
        let d = self.config.feature_dim;
        if features.len() != d {
            return Err(FeatureError::Dimension { expected: d, got: features.len() });
        }
        if let Some((index, &value)) = features.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FeatureError::NonFinite { index, value });
        }
        Ok((0..d).map(|a| self.table.rank(a, features[a])).collect())
    }

    /// `D` of tuple `i` from the quantised query `q` (module documentation), computed alone.
    #[cfg(test)]
    fn distance(&self, q: &[u8], i: usize) -> u32 {
        let d = self.config.feature_dim;
        let (b, l) = (i / LANES, i % LANES);
        (0..d)
            .map(|a| {
                let t = u32::from(q[a].abs_diff(self.ranks[(b * d + a) * LANES + l]).min(self.cap));
                t * t
            })
            .sum()
    }

    /// The `k` training tuples nearest to rank vector `q`, nearest first (ties: earlier tuple first). One pass over
    /// all tuples, a block of [`LANES`] at a time in integer arithmetic (16-bit sums when `d C²` fits them); a tuple
    /// enters the running selection only when it beats the selection's worst member.
    fn nearest(&self, q: &[f64], k: usize) -> Vec<Cand> {
        let qb: Vec<u8> = q.iter().map(|&u| to_u8(u)).collect();
        let cap = u32::from(self.cap);
        if self.config.feature_dim as u32 * cap * cap <= u32::from(u16::MAX) {
            self.scan::<u16>(&qb, k)
        } else {
            self.scan::<u32>(&qb, k)
        }
    }

    fn scan<A: Accumulator>(&self, q: &[u8], k: usize) -> Vec<Cand> {
        let d = self.config.feature_dim;
        let n = self.len();
        let cap = self.cap;
        let mut heap: BinaryHeap<Cand> = BinaryHeap::with_capacity(k + 1);
        let mut worst = u32::MAX;
        for (b, block) in self.ranks.chunks_exact(d * LANES).enumerate() {
            let mut acc = [A::ZERO; LANES];
            for (lanes, &qa) in block.chunks_exact(LANES).zip(q) {
                let lanes: &[u8; LANES] = lanes.try_into().unwrap_or(&[0; LANES]);
                add_capped_squares(&mut acc, lanes, qa, cap);
                // Keeps the compiler from vectorising across features (gathering bytes 16 apart) instead of across
                // the lanes of one feature; it emits no instruction.
                std::hint::black_box(());
            }
            for (l, s) in acc.iter().enumerate() {
                let dist = s.to_u32();
                let i = b * LANES + l;
                if dist > worst || i >= n {
                    continue;
                }
                let c = Cand { dist, pos: i as u32 };
                if heap.len() < k {
                    heap.push(c);
                } else if heap.peek().is_some_and(|w| c < *w) {
                    heap.pop();
                    heap.push(c);
                }
                if heap.len() == k {
                    worst = heap.peek().map_or(u32::MAX, |w| w.dist);
                }
            }
        }
        heap.into_sorted_vec()
    }

    /// The free area of the square `[cx − h, cx + h] × [cy − h, cy + h]`: the sum of its overlaps with free cells,
    /// row by row (the first and last columns with their partial widths, the cells between counted by popcount).
    fn free_area(&self, cx: f64, cy: f64, h: f64) -> f64 {
        let r = self.support.resolution();
        let [ox, oy] = self.support.origin();
        let (w, hgt) = self.support.size();
        let (x0, x1, y0, y1) = (cx - h, cx + h, cy - h, cy + h);
        let i0 = ((x0 - ox) / r).floor().max(0.0);
        let i1 = ((x1 - ox) / r).floor().min(f64::from(w) - 1.0);
        let j0 = ((y0 - oy) / r).floor().max(0.0);
        let j1 = ((y1 - oy) / r).floor().min(f64::from(hgt) - 1.0);
        if !(i0 <= i1 && j0 <= j1) {
            return 0.0;
        }
        let (i0, i1, j0, j1) = (i0 as u32, i1 as u32, j0 as u32, j1 as u32);
        let overlap = |lo: f64, hi: f64, cell: u32, origin: f64| {
            let c0 = origin + f64::from(cell) * r;
            (hi.min(c0 + r) - lo.max(c0)).max(0.0)
        };
        let (first, last) = (overlap(x0, x1, i0, ox), overlap(x0, x1, i1, ox));
        let mut area = 0.0;
        for j in j0..=j1 {
            let yov = overlap(y0, y1, j, oy);
            if yov <= 0.0 {
                continue;
            }
            let mut row = 0.0;
            if self.support.is_free(i0, j) {
                row += first;
            }
            if i1 > i0 {
                if self.support.is_free(i1, j) {
                    row += last;
                }
                row += f64::from(self.support.free_cells_in_row(j, i0 + 1..i1)) * r;
            }
            area += row * yov;
        }
        area
    }

    /// Calls `f(x-range, y-range, area)` for the overlap of the square with every free cell, in a fixed order.
    fn for_free_overlaps(&self, cx: f64, cy: f64, h: f64, mut f: impl FnMut([f64; 2], [f64; 2], f64)) {
        let r = self.support.resolution();
        let [ox, oy] = self.support.origin();
        let (w, hgt) = self.support.size();
        let (x0, x1, y0, y1) = (cx - h, cx + h, cy - h, cy + h);
        let i0 = ((x0 - ox) / r).floor().max(0.0);
        let i1 = ((x1 - ox) / r).floor().min(f64::from(w) - 1.0);
        let j0 = ((y0 - oy) / r).floor().max(0.0);
        let j1 = ((y1 - oy) / r).floor().min(f64::from(hgt) - 1.0);
        if !(i0 <= i1 && j0 <= j1) {
            return;
        }
        let (i0, i1, j0, j1) = (i0 as u32, i1 as u32, j0 as u32, j1 as u32);
        for j in j0..=j1 {
            let cy0 = oy + f64::from(j) * r;
            let ya = y0.max(cy0);
            let yb = y1.min(cy0 + r);
            if yb <= ya {
                continue;
            }
            for i in i0..=i1 {
                let cx0 = ox + f64::from(i) * r;
                let xa = x0.max(cx0);
                let xb = x1.min(cx0 + r);
                if xb <= xa || !self.support.is_free(i, j) {
                    continue;
                }
                f([xa, xb], [ya, yb], (xb - xa) * (yb - ya));
            }
        }
    }

    /// Conditions on a vector of rank-normalised features (as [`NeighbourSampler::ranks_of`] gives).
    pub fn prepare_ranks(&self, q: &[f64]) -> Result<NeighbourQuery, FeatureError> {
        let d = self.config.feature_dim;
        if q.len() != d {
            return Err(FeatureError::Dimension { expected: d, got: q.len() });
        }
        if let Some((index, &value)) = q.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(FeatureError::NonFinite { index, value });
        }
        let n = self.len();
        let kmax = (self.config.max_neighbours() as usize).min(n);
        let found = self.nearest(q, kmax);
        let radius = found.last().map_or(0.0, |c| f64::from(c.dist).sqrt() / 255.0);
        // Scales with the same box shape share boxes: weight of rank r = Σ_s σ_s / k_s over the scales reaching r.
        let mut shapes: Vec<(f64, f64)> = Vec::new();
        for s in &self.config.scales {
            if !shapes.contains(&(s.half_width, s.half_heading)) {
                shapes.push((s.half_width, s.half_heading));
            }
        }
        let mut boxes = Vec::with_capacity(found.len() * shapes.len());
        for &(hw, ht) in &shapes {
            for (r, c) in found.iter().enumerate() {
                let mut w = 0.0;
                for s in &self.config.scales {
                    let ks = (s.neighbours as usize).min(n);
                    if (s.half_width, s.half_heading) == (hw, ht) && r < ks {
                        w += s.share / ks as f64;
                    }
                }
                if w > 0.0 {
                    let i = c.pos as usize;
                    let centre = self.codec.decode(&[self.poses[3 * i], self.poses[3 * i + 1], self.poses[3 * i + 2]]);
                    let tw = if self.weights.is_empty() { 1.0 } else { f64::from(self.weights[c.pos as usize]) };
                    boxes.push(NeighbourBox {
                        centre,
                        half_width: hw,
                        half_heading: ht,
                        weight: w * tw,
                        free_area: 0.0,
                        density: 0.0,
                        rank: r as u32,
                    });
                }
            }
        }
        let total: f64 = boxes.iter().map(|b| b.weight).sum();
        let mut cumulative = Vec::with_capacity(boxes.len());
        let mut acc = 0.0;
        for b in &mut boxes {
            b.weight /= total;
            b.free_area = self.free_area(b.centre[0], b.centre[1], b.half_width);
            // The centre lies in a free cell and h > 0, so the free area is positive.
            b.density = b.weight / (b.free_area * 2.0 * b.half_heading);
            acc += b.weight;
            cumulative.push(acc);
        }
        // Index squares at least as wide as the widest box, so that a box touches at most 2 × 2 of them; coarser
        // on a vast map, so that the bit set stays within 2²⁰ squares (128 KB).
        let ([ox, oy], [x1, y1]) = self.support.bounds();
        let mut index_cell = 2.0 * shapes.iter().map(|s| s.0).fold(0.0, f64::max);
        let squares = |c: f64| (((x1 - ox) / c).ceil() as u64 + 2, ((y1 - oy) / c).ceil() as u64 + 2);
        while squares(index_cell).0 * squares(index_cell).1 > 1 << 20 {
            index_cell *= 2.0;
        }
        let (index_width, index_height) = squares(index_cell);
        let words = (index_width * index_height).div_ceil(64) as usize;
        let mut q = NeighbourQuery {
            boxes,
            cumulative,
            occupied: vec![0; words],
            rank: Vec::with_capacity(words),
            offsets: Vec::new(),
            index: Vec::new(),
            // One square beyond the map on each side, so that every box corner lies on a square.
            index_origin: [ox - index_cell, oy - index_cell],
            index_cell,
            index_width,
            index_height,
            radius,
        };
        let mut entries: Vec<(u64, u32)> = Vec::with_capacity(q.boxes.len() * 4);
        for (i, b) in q.boxes.iter().enumerate() {
            // The faces with the slack of `inside`, so that a point a rounding error outside still finds its box.
            let h = slack(b.half_width);
            let (Some(c0), Some(c1)) =
                (q.square(b.centre[0] - h, b.centre[1] - h), q.square(b.centre[0] + h, b.centre[1] + h))
            else {
                continue;
            };
            let (x0, y0, x1, y1) = (c0 % index_width, c0 / index_width, c1 % index_width, c1 / index_width);
            for gy in y0..=y1 {
                for gx in x0..=x1 {
                    entries.push((gy * index_width + gx, i as u32));
                }
            }
        }
        entries.sort_unstable();
        for run in entries.chunk_by(|a, b| a.0 == b.0) {
            let sq = run[0].0;
            q.occupied[(sq / 64) as usize] |= 1 << (sq % 64);
            q.offsets.push(q.index.len() as u32);
            q.index.extend(run.iter().map(|e| e.1));
        }
        q.offsets.push(q.index.len() as u32);
        let mut total = 0u32;
        for w in &q.occupied {
            q.rank.push(total);
            total += w.count_ones();
        }
        Ok(q)
    }

    /// Draws a point uniform in the free part of box `b`'s square.
    fn sample_square<R: Rng + ?Sized>(&self, b: &NeighbourBox, rng: &mut R) -> [f64; 2] {
        let h = b.half_width;
        for _ in 0..REJECTION_TRIES {
            let x = b.centre[0] + h * (2.0 * rng.random::<f64>() - 1.0);
            let y = b.centre[1] + h * (2.0 * rng.random::<f64>() - 1.0);
            if self.support.contains(x, y) {
                return [x, y];
            }
        }
        // Exact draw over the free cells the square overlaps: a cell with probability ∝ its overlap, then a point
        // uniform in the overlap (the same distribution as the rejection draw).
        let target = rng.random::<f64>() * b.free_area;
        let mut acc = 0.0;
        let mut chosen = None;
        let mut last = None;
        self.for_free_overlaps(b.centre[0], b.centre[1], h, |xr, yr, a| {
            acc += a;
            last = Some((xr, yr));
            if chosen.is_none() && acc > target {
                chosen = Some((xr, yr));
            }
        });
        let Some((xr, yr)) = chosen.or(last) else { return [b.centre[0], b.centre[1]] };
        for _ in 0..4 {
            let x = xr[0] + (xr[1] - xr[0]) * rng.random::<f64>();
            let y = yr[0] + (yr[1] - yr[0]) * rng.random::<f64>();
            if self.support.contains(x, y) {
                return [x, y];
            }
        }
        // Rounding put every try on the cell's far face: the overlap's centre is inside.
        [0.5 * (xr[0] + xr[1]), 0.5 * (yr[0] + yr[1])]
    }

    /// Whether `(x, y, θ)`, θ in [−π, π], lies in box `b` (with a hair of slack, so that rounding in the draw
    /// never puts a sample just outside its own box).
    #[inline]
    fn inside(b: &NeighbourBox, x: f64, y: f64, theta: f64) -> bool {
        let h = slack(b.half_width);
        if (x - b.centre[0]).abs() > h || (y - b.centre[1]).abs() > h {
            return false;
        }
        // Both headings lie in [−π, π]: one turn at most brings the difference into [−π, π].
        let mut d = theta - b.centre[2];
        if d > PI {
            d -= 2.0 * PI;
        } else if d < -PI {
            d += 2.0 * PI;
        }
        d.abs() <= slack(b.half_heading)
    }

    /// `q̄(x | f)` of a prepared query (not its logarithm).
    pub fn density_prepared(&self, q: &NeighbourQuery, pose: &Pose2) -> f64 {
        let (x, y, t) = (pose.x, pose.y, wrap_angle(pose.theta));
        if !(x.is_finite() && y.is_finite() && t.is_finite() && self.support.contains(x, y)) {
            return 0.0;
        }
        let Some(sq) = q.square(x, y) else { return 0.0 };
        q.boxes_at(sq)
            .iter()
            .map(|&i| &q.boxes[i as usize])
            .filter(|b| Self::inside(b, x, y, t))
            .map(|b| b.density)
            .sum()
    }

    /// `q̄(x | f)` by a pass over every box, without the spatial index (a reference for tests).
    pub fn density_brute_force(&self, q: &NeighbourQuery, pose: &Pose2) -> f64 {
        let (x, y, t) = (pose.x, pose.y, wrap_angle(pose.theta));
        if !self.support.contains(x, y) {
            return 0.0;
        }
        q.boxes.iter().filter(|b| Self::inside(b, x, y, t)).map(|b| b.density).sum()
    }
}

impl PoseSampler for NeighbourSampler {
    type Query = NeighbourQuery;

    fn feature_dim(&self) -> usize {
        self.config.feature_dim
    }

    fn prepare(&self, features: &[f64]) -> Result<NeighbourQuery, FeatureError> {
        let q = self.ranks_of(features)?;
        self.prepare_ranks(&q)
    }

    fn sample_prepared<R: Rng + ?Sized>(&self, query: &NeighbourQuery, rng: &mut R) -> Pose2 {
        let u = rng.random::<f64>() * query.cumulative.last().copied().unwrap_or(1.0);
        let i = query.cumulative.partition_point(|&c| c <= u).min(query.boxes.len() - 1);
        let b = &query.boxes[i];
        let [x, y] = self.sample_square(b, rng);
        let theta = b.centre[2] + b.half_heading * (2.0 * rng.random::<f64>() - 1.0);
        Pose2::new(x, y, theta)
    }

    fn log_density_prepared(&self, query: &NeighbourQuery, pose: &Pose2) -> f64 {
        let q = self.density_prepared(query, pose);
        // Most poses a filter asks about lie outside every box: no logarithm of zero for them.
        if q > 0.0 { q.ln() } else { f64::NEG_INFINITY }
    }
}

/// Quantisation of poses to three `u16`: x and y in 65535 steps over the free-space grid's extent, θ in 65536 steps
/// of the circle from −π.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct PoseCodec {
    origin: [f64; 2],
    step: [f64; 2],
}

impl PoseCodec {
    fn of(support: &FreeSpace) -> Self {
        let (lo, hi) = support.bounds();
        Self { origin: lo, step: [(hi[0] - lo[0]) / 65535.0, (hi[1] - lo[1]) / 65535.0] }
    }

    /// The code of a pose, `None` off the grid.
    fn encode(&self, p: &Pose2) -> Option<[u16; 3]> {
        let qx = ((p.x - self.origin[0]) / self.step[0]).round();
        let qy = ((p.y - self.origin[1]) / self.step[1]).round();
        if !((0.0..=65535.0).contains(&qx) && (0.0..=65535.0).contains(&qy)) {
            return None;
        }
        let qt = ((wrap_angle(p.theta) + PI) / (2.0 * PI) * 65536.0).round() as u32 % 65536;
        Some([qx as u16, qy as u16, qt as u16])
    }

    /// The pose of a code, θ in [−π, π).
    #[inline]
    fn decode(&self, q: &[u16; 3]) -> [f64; 3] {
        [
            self.origin[0] + f64::from(q[0]) * self.step[0],
            self.origin[1] + f64::from(q[1]) * self.step[1],
            -PI + f64::from(q[2]) * (2.0 * PI / 65536.0),
        ]
    }
}

/// `Vec<u16>` stored as little-endian bytes (postcard writes bytes verbatim, but each `u16` of a sequence as a
/// variable-length integer of up to three bytes).
mod packed_u16 {
    use serde::de::{Error, SeqAccess, Visitor};
    use serde::{Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &[u16], s: S) -> Result<S::Ok, S::Error> {
        let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        s.serialize_bytes(&bytes)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u16>, D::Error> {
        d.deserialize_bytes(Packed)
    }

    struct Packed;

    impl<'de> Visitor<'de> for Packed {
        type Value = Vec<u16>;

        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an even number of bytes")
        }

        fn visit_bytes<E: Error>(self, b: &[u8]) -> Result<Vec<u16>, E> {
            if !b.len().is_multiple_of(2) {
                return Err(E::custom("packed u16 array with an odd number of bytes"));
            }
            Ok(b.chunks_exact(2).map(|c| u16::from_le_bytes([c[0], c[1]])).collect())
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Vec<u16>, A::Error> {
            let mut bytes = Vec::new();
            while let Some(b) = seq.next_element::<u8>()? {
                bytes.push(b);
            }
            self.visit_bytes(&bytes)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn open_space() -> FreeSpace {
        FreeSpace::from_mask([0.0, 0.0], 0.1, 50, 40, &[true; 2000]).unwrap()
    }

    #[test]
    fn nearest_neighbours_match_brute_force() {
        let mut cfg = NeighbourSamplerConfig::new(3, 37);
        cfg.feature_cap = 0.2;
        let mut b = NeighbourSamplerBuilder::new(cfg, open_space()).unwrap();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        for i in 0..5000 {
            let f = [rng.random::<f64>() * 10.0, rng.random::<f64>().powi(3), (i % 7) as f64];
            b.add(&f, Pose2::new(2.5, 2.0, 0.0), 1.0).unwrap();
        }
        let s = b.build().unwrap();
        for cap in [0.2, 1.0] {
            // A cap of 1 needs 32-bit sums (3 · 255² > 65535), 0.2 fits 16-bit ones.
            let mut s = s.clone();
            s.cap = NeighbourSamplerConfig { feature_cap: cap, ..s.config.clone() }.cap_steps();
            for _ in 0..50 {
                let q: Vec<f64> = (0..3).map(|_| rng.random::<f64>()).collect();
                let qb: Vec<u8> = q.iter().map(|&u| to_u8(u)).collect();
                let got: Vec<Cand> = s.nearest(&q, 37);
                let mut all: Vec<Cand> =
                    (0..s.len()).map(|pos| Cand { dist: s.distance(&qb, pos), pos: pos as u32 }).collect();
                all.sort();
                assert_eq!(got, all[..37].to_vec());
            }
        }
    }

    #[test]
    fn ranks_follow_the_training_distribution() {
        let mut cfg = NeighbourSamplerConfig::new(1, 5);
        cfg.rank_knots = 100;
        let mut b = NeighbourSamplerBuilder::new(cfg, open_space()).unwrap();
        // 1000 values 0..999, plus 1000 copies of 2000 (a point mass at the top).
        for i in 0..2000 {
            let v = if i < 1000 { f64::from(i) } else { 2000.0 };
            b.add(&[v], Pose2::new(1.0, 1.0, 0.0), 1.0).unwrap();
        }
        let s = b.build().unwrap();
        let r = |v: f64| s.ranks_of(&[v]).unwrap()[0];
        assert_eq!(r(-5.0), 0.0);
        assert_eq!(r(5000.0), 1.0);
        assert!((r(499.5) - 0.25).abs() < 0.01, "{}", r(499.5));
        // The point mass holds ranks 0.5 ..= 1: its mean rank.
        assert!((r(2000.0) - 0.75).abs() < 0.01, "{}", r(2000.0));
        assert!(r(100.0) < r(200.0));
    }
}
