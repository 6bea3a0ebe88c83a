//! Learned observation-conditioned pose samplers on a feature grid: the article's §5.
//!
//! Training tuples `⟨f(o), x, w⟩` (a feature vector, a pose and a weight) come from the joint `p(x, o)`: either
//! synthetic (x uniform over free space, o ~ p(o | x), w = 1) or real readings with many uniform poses each,
//! weighted by p(o | x) (the article's importance-sampling route). The crate knows no sensor; it sees only ℝᵈ.
//!
//! The feature space is cut into cells by a [`FeatureGrid`]. For every cell holding at least
//! [`FallbackConfig::min_effective_samples`] (Kish effective sample size) a mass tree over poses is grown from the
//! poses whose features fall in the cell ([`crate::mass_tree`]: deeper where more likely, a Dirichlet prior keeping
//! every leaf non-zero). Sampling for a reading draws from the tree of its cell; the density is exact, so the
//! filter can weight dual samples by `p(o | x) / q̄(x)`.
//!
//! # Cells with little or no data ([`FallbackRule`])
//!
//! * `Neighbours { max_radius }`: the mixture of the trees of the populated cells at the smallest Chebyshev distance
//!   `r ≤ max_radius` (in bins) that has any, each weighted by its effective sample size; beyond `max_radius`, the
//!   union tree. Its density is the same mixture, so it stays exact. Preparing costs `Σ_{r ≤ R} (2r + 1)^d` binary
//!   searches in the worst case (d = 3, R = 2: 152).
//! * `Union`: the tree grown from all training tuples (the marginal `p(x)` of the training set).
//! * `Uniform`: the prior alone (uniform over the box, or over the free space if given).
//!
//! Building is parallel over cells (rayon) and deterministic: the same tuples added in the same order give the same
//! sampler, bit for bit, for any number of threads (builders filled in parallel are merged in a fixed order).

use crate::features::{AxisSpec, FeatureError, FeatureGrid};
use crate::mass_tree::{
    ConfigError, DirichletPrior, GrownTree, Item, MNode, MassLeaf, MassTreeConfig, PriorSpread, TreeView, grow_tree,
    leaf_count, uniform_density, uniform_sample, validate_tree,
};
use crate::sampler::PoseSampler;
use crate::support::{FreeSpace, SupportError};
use mcl_geometry::PoseBox;
use mcl_geometry::{Pose2, wrap_angle};
use rand::{Rng, RngExt};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What a cell without enough training data samples from; see the module documentation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FallbackRule {
    /// The populated cells nearest in bins (Chebyshev distance up to `max_radius`), then the union tree.
    Neighbours {
        /// Largest Chebyshev distance searched, in bins.
        max_radius: u32,
    },
    /// The tree of all training data.
    Union,
    /// The uniform prior.
    Uniform,
}

/// When a cell gets its own tree, and what the others do.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FallbackConfig {
    /// A cell gets its own tree when its training weights have at least this Kish effective sample size
    /// `(Σw)² / Σw²` (the tuple count when weights are equal); must be ≥ 1.
    pub min_effective_samples: f64,
    /// What the other cells sample from.
    pub rule: FallbackRule,
}

impl Default for FallbackConfig {
    fn default() -> Self {
        Self { min_effective_samples: 20.0, rule: FallbackRule::Neighbours { max_radius: 2 } }
    }
}

/// Everything that defines a learned sampler except its training data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearnedSamplerConfig {
    /// The pose domain: map bounds × headings (usually `[−π, π]`).
    pub bounds: PoseBox,
    /// One bin specification per feature.
    pub axes: Vec<AxisSpec>,
    /// How each cell's tree is grown.
    pub tree: MassTreeConfig,
    /// The Dirichlet prior on leaf probabilities.
    pub prior: DirichletPrior,
    /// Cells with little data.
    pub fallback: FallbackConfig,
}

/// Largest number of cells a neighbour search may visit (see [`FallbackRule::Neighbours`]).
pub const MAX_NEIGHBOUR_VISITS: u64 = 2_000_000;

impl LearnedSamplerConfig {
    /// A configuration with default tree, prior and fallback settings.
    pub fn new(bounds: PoseBox, axes: Vec<AxisSpec>) -> Self {
        Self {
            bounds,
            axes,
            tree: MassTreeConfig::default(),
            prior: DirichletPrior::default(),
            fallback: FallbackConfig::default(),
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), LearnedError> {
        if !self.bounds.is_valid() {
            return Err(LearnedError::BadBounds(self.bounds));
        }
        FeatureGrid::validate_specs(&self.axes)?;
        self.tree.validate()?;
        self.prior.validate()?;
        let m = self.fallback.min_effective_samples;
        if !(m.is_finite() && m >= 1.0) {
            return Err(ConfigError { field: "fallback.min_effective_samples", value: m, expected: ">= 1" }.into());
        }
        if let FallbackRule::Neighbours { max_radius } = self.fallback.rule {
            let visits = neighbour_visits(self.axes.len(), max_radius);
            if visits > MAX_NEIGHBOUR_VISITS {
                return Err(LearnedError::NeighbourSearchTooLarge { dim: self.axes.len(), max_radius, visits });
            }
        }
        Ok(())
    }
}

/// Cells visited by a neighbour search of radius up to `r` in `d` dimensions (saturating).
fn neighbour_visits(d: usize, r: u32) -> u64 {
    (1..=u64::from(r)).fold(0u64, |acc, k| acc.saturating_add((2 * k + 1).saturating_pow(d.min(64) as u32)))
}

/// Why a learned sampler could not be built or loaded.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LearnedError {
    /// A configuration field was out of range.
    #[error("learned sampler config: {0}")]
    Config(#[from] ConfigError),
    /// The feature axes or a feature vector were unusable.
    #[error("learned sampler features: {0}")]
    Features(#[from] FeatureError),
    /// The free-space set was unusable.
    #[error("learned sampler free space: {0}")]
    Support(#[from] SupportError),
    /// The pose bounds were degenerate or not finite.
    #[error("learned sampler bounds are degenerate or not finite: {0:?}")]
    BadBounds(PoseBox),
    /// No usable training tuple was added.
    #[error(
        "no usable training tuple ({added} added, {dropped} dropped as non-finite, zero-weight or outside the bounds)"
    )]
    NoTrainingData {
        /// Tuples passed to `add`.
        added: u64,
        /// Tuples dropped.
        dropped: u64,
    },
    /// The free-space grid extends beyond the pose bounds.
    #[error("the free-space grid {grid:?} extends beyond the pose bounds {bounds:?}")]
    SupportOutsideBounds {
        /// The grid's world rectangle `(min, max)`.
        grid: ([f64; 2], [f64; 2]),
        /// The pose bounds.
        bounds: PoseBox,
    },
    /// A free-space set was given with a prior spread other than `Volume`.
    #[error("a free-space set needs the Volume prior spread (the per-leaf prior cannot be restricted exactly)")]
    SupportNeedsVolumePrior,
    /// Two builders with different configurations were merged.
    #[error("cannot merge builders with different configurations or free-space sets")]
    MismatchedBuilders,
    /// The neighbour search would visit too many cells.
    #[error("neighbour search of radius {max_radius} in {dim} dimensions visits {visits} cells (limit 2000000)")]
    NeighbourSearchTooLarge {
        /// Feature dimension.
        dim: usize,
        /// The radius asked for.
        max_radius: u32,
        /// Cells it would visit.
        visits: u64,
    },
    /// More training tuples or tree nodes than the index types hold.
    #[error("too large: {0}")]
    TooLarge(&'static str),
    /// A deserialised sampler was inconsistent.
    #[error("learned sampler data is inconsistent: {0}")]
    Corrupt(&'static str),
}

/// Collects training tuples and builds a [`LearnedSampler`].
#[derive(Clone, Debug)]
pub struct LearnedSamplerBuilder {
    config: LearnedSamplerConfig,
    support: Option<FreeSpace>,
    features: Vec<f64>,
    poses: Vec<[f64; 3]>,
    weights: Vec<f64>,
    counts: InputCounts,
}

/// How many training tuples were accepted and dropped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputCounts {
    /// Tuples kept.
    pub accepted: u64,
    /// Dropped: a feature or pose component was NaN or infinite.
    pub non_finite: u64,
    /// Dropped: the weight was zero, negative or not finite.
    pub bad_weight: u64,
    /// Dropped: the pose lay outside the bounds.
    pub outside_bounds: u64,
}

impl InputCounts {
    fn dropped(&self) -> u64 {
        self.non_finite + self.bad_weight + self.outside_bounds
    }
    fn merge(&mut self, o: &InputCounts) {
        self.accepted += o.accepted;
        self.non_finite += o.non_finite;
        self.bad_weight += o.bad_weight;
        self.outside_bounds += o.outside_bounds;
    }
}

impl LearnedSamplerBuilder {
    /// A builder for a validated configuration.
    pub fn new(config: LearnedSamplerConfig) -> Result<Self, LearnedError> {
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

    /// Restricts the prior (and the `Uniform` fallback) to a free-space set, which must lie inside the bounds.
    pub fn with_support(mut self, support: FreeSpace) -> Result<Self, LearnedError> {
        check_support(&self.config, &support)?;
        self.support = Some(support);
        Ok(self)
    }

    /// Reserves room for `n` more tuples.
    pub fn reserve(&mut self, n: usize) {
        self.features.reserve(n * self.config.axes.len());
        self.poses.reserve(n);
        self.weights.reserve(n);
    }

    /// Adds one training tuple `⟨f(o), x, w⟩`. A feature vector of the wrong length is an `Err`; tuples with a
    /// non-finite value, a weight that is not positive and finite, or a pose outside the bounds (θ wrapped first)
    /// are dropped and counted ([`SamplerStats::input`]).
    pub fn add(&mut self, features: &[f64], pose: Pose2, weight: f64) -> Result<(), LearnedError> {
        let d = self.config.axes.len();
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

    /// Appends another builder's tuples (same configuration and free-space set), e.g. from parallel generation.
    pub fn merge(&mut self, other: LearnedSamplerBuilder) -> Result<(), LearnedError> {
        if other.config != self.config || other.support != self.support {
            return Err(LearnedError::MismatchedBuilders);
        }
        self.features.extend_from_slice(&other.features);
        self.poses.extend_from_slice(&other.poses);
        self.weights.extend_from_slice(&other.weights);
        self.counts.merge(&other.counts);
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

    /// Grows the trees (in parallel over cells) and returns the sampler.
    pub fn build(self) -> Result<LearnedSampler, LearnedError> {
        let n = self.weights.len();
        if n == 0 {
            return Err(LearnedError::NoTrainingData {
                added: self.counts.accepted + self.counts.dropped(),
                dropped: self.counts.dropped(),
            });
        }
        if n > u32::MAX as usize {
            return Err(LearnedError::TooLarge("more than 2^32 training tuples"));
        }
        let cfg = &self.config;
        let d = cfg.axes.len();
        let feats = &self.features;
        let grid = FeatureGrid::from_specs(&cfg.axes, |axis| (0..n).map(|i| feats[i * d + axis]).collect())?;
        // Cell of every tuple, then the tuples grouped by cell (sorting unique (cell, index) pairs: deterministic).
        let mut order: Vec<(u64, u32)> = (0..n)
            .into_par_iter()
            .map(|i| {
                let f = &feats[i * d..(i + 1) * d];
                let cell = f
                    .iter()
                    .enumerate()
                    .fold(0u64, |c, (axis, &v)| c * u64::from(grid.bins_count(axis)) + u64::from(grid.bin(axis, v)));
                (cell, i as u32)
            })
            .collect();
        order.par_sort_unstable();
        let mut groups: Vec<(u64, usize, usize)> = Vec::new();
        let mut start = 0;
        for i in 1..=n {
            if i == n || order[i].0 != order[start].0 {
                groups.push((order[start].0, start, i));
                start = i;
            }
        }
        let min_eff = cfg.fallback.min_effective_samples;
        let weights = &self.weights;
        let n_eff_of = |a: usize, b: usize| {
            let (s, s2) = order[a..b].iter().fold((0.0, 0.0), |(s, s2), &(_, i)| {
                let w = weights[i as usize];
                (s + w, s2 + w * w)
            });
            s * s / s2
        };
        let effective: Vec<f64> = groups.par_iter().map(|&(_, a, b)| n_eff_of(a, b)).collect();
        let populated: Vec<(u64, usize, usize)> =
            groups.iter().zip(&effective).filter(|(_, e)| **e >= min_eff).map(|(g, _)| *g).collect();
        let separate = self.support.is_some();
        let poses = &self.poses;
        let grow = |a: usize, b: usize| {
            let mut items: Vec<Item> =
                order[a..b].iter().map(|&(_, i)| Item { p: poses[i as usize], w: weights[i as usize] }).collect();
            grow_tree(&mut items, &cfg.bounds, &cfg.tree, &cfg.prior, separate)
        };
        let needs_union = !matches!(cfg.fallback.rule, FallbackRule::Uniform);
        let (cell_trees, union): (Vec<GrownTree>, Option<GrownTree>) = rayon::join(
            || populated.par_iter().map(|&(_, a, b)| grow(a, b)).collect(),
            || needs_union.then(|| grow(0, n)),
        );
        let counts: Vec<u32> = populated.iter().map(|&(_, a, b)| (b - a) as u32).collect();
        let n_nodes = cell_trees.iter().chain(union.as_ref()).map(|t| t.nodes.len()).sum();
        let mut nodes: Vec<MNode> = Vec::with_capacity(n_nodes);
        let mut trees = Vec::with_capacity(cell_trees.len() + 1);
        let all = cell_trees.into_iter().zip(counts).chain(union.map(|u| (u, n as u32)));
        for (t, count) in all {
            let offset = u32::try_from(nodes.len()).map_err(|_| LearnedError::TooLarge("more than 2^32 tree nodes"))?;
            let len = u32::try_from(t.nodes.len()).map_err(|_| LearnedError::TooLarge("more than 2^32 tree nodes"))?;
            nodes.extend_from_slice(&t.nodes);
            trees.push(TreeMeta { offset, len, count, n_eff: t.n_eff, prior_frac: t.prior_frac });
        }
        if nodes.len() > u32::MAX as usize {
            return Err(LearnedError::TooLarge("more than 2^32 tree nodes"));
        }
        let sparse = groups.len() - populated.len();
        let cells = CellStats {
            cells_total: grid.cell_count(),
            cells_with_tree: populated.len() as u64,
            cells_sparse: sparse as u64,
            cells_empty: grid.cell_count() - groups.len() as u64,
            tuples_in_tree_cells: populated.iter().map(|&(_, a, b)| (b - a) as u64).sum(),
            tuples_in_sparse_cells: groups
                .iter()
                .zip(&effective)
                .filter(|(_, e)| **e < min_eff)
                .map(|(&(_, a, b), _)| (b - a) as u64)
                .sum(),
        };
        Ok(LearnedSampler {
            config: self.config,
            grid,
            support: self.support,
            nodes,
            trees,
            cell_ids: populated.iter().map(|g| g.0).collect(),
            has_union: needs_union,
            input: self.counts,
            cells,
        })
    }
}

fn check_support(config: &LearnedSamplerConfig, support: &FreeSpace) -> Result<(), LearnedError> {
    if config.prior.spread != PriorSpread::Volume {
        return Err(LearnedError::SupportNeedsVolumePrior);
    }
    let (lo, hi) = support.bounds();
    let b = &config.bounds;
    let tol = |v: f64| 1e-9 * v.abs().max(1.0);
    let inside = (0..2).all(|d| lo[d] >= b.min[d] - tol(b.min[d]) && hi[d] <= b.max[d] + tol(b.max[d]));
    if !inside {
        return Err(LearnedError::SupportOutsideBounds { grid: (lo, hi), bounds: *b });
    }
    Ok(())
}

/// Where a tree lies in the node arena, and its training summary.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct TreeMeta {
    offset: u32,
    len: u32,
    /// Training tuples it was grown from.
    count: u32,
    /// Their Kish effective sample size.
    n_eff: f64,
    /// Weight of the separate free-space prior component.
    prior_frac: f64,
}

/// How the training data spread over the feature cells.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CellStats {
    /// Cells of the grid.
    pub cells_total: u64,
    /// Cells with their own tree.
    pub cells_with_tree: u64,
    /// Cells with some training data, but too little for a tree (they fall back).
    pub cells_sparse: u64,
    /// Cells without training data (they fall back).
    pub cells_empty: u64,
    /// Training tuples in cells with a tree.
    pub tuples_in_tree_cells: u64,
    /// Training tuples in sparse cells (used only by the union tree).
    pub tuples_in_sparse_cells: u64,
}

/// Size and provenance of a learned sampler.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplerStats {
    /// Training tuples accepted and dropped.
    pub input: InputCounts,
    /// Bins per feature dimension.
    pub bins: Vec<u32>,
    /// Spread of the data over the cells.
    pub cells: CellStats,
    /// Trees (one per populated cell, plus the union tree if the fallback uses it).
    pub trees: usize,
    /// Leaves over all trees.
    pub leaf_count: usize,
    /// Nodes over all trees.
    pub node_count: usize,
    /// Heap bytes held by the sampler (nodes, tree table, cell table, grid edges, free-space set).
    pub memory_bytes: usize,
}

/// One component of a prepared query: a tree, or the uniform prior.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    /// The tree with this index.
    Tree(TreeId),
    /// The uniform density over the bounds (or the free space).
    Uniform,
}

/// Index of a tree inside a sampler.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TreeId(pub(crate) u32);

/// How a query was answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QuerySource {
    /// The feature cell has its own tree.
    OwnCell,
    /// A mixture of the populated cells at this Chebyshev distance.
    Neighbours {
        /// The distance in bins.
        radius: u32,
        /// How many cells were mixed.
        cells: u32,
    },
    /// The union tree.
    Union,
    /// The uniform prior.
    Uniform,
}

/// A query prepared for one feature vector: a mixture of trees (usually one).
#[derive(Clone, Debug, PartialEq)]
pub struct CellQuery {
    cell: u64,
    source: QuerySource,
    components: Vec<(Component, f64)>,
}

impl CellQuery {
    /// The feature cell of the query.
    pub fn cell(&self) -> u64 {
        self.cell
    }
    /// How it was answered.
    pub fn source(&self) -> QuerySource {
        self.source
    }
    /// The mixture components and their weights (summing to one).
    pub fn components(&self) -> &[(Component, f64)] {
        &self.components
    }
}

/// A learned sampler `q̄(x | f(o))` on a feature grid; see the module documentation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LearnedSamplerData")]
pub struct LearnedSampler {
    config: LearnedSamplerConfig,
    grid: FeatureGrid,
    support: Option<FreeSpace>,
    nodes: Vec<MNode>,
    trees: Vec<TreeMeta>,
    /// Populated cells in increasing order; tree `k` belongs to `cell_ids[k]`, the union tree (if any) is last.
    cell_ids: Vec<u64>,
    has_union: bool,
    input: InputCounts,
    cells: CellStats,
}

/// The serialised form of a [`LearnedSampler`], checked before use.
#[derive(Deserialize)]
pub(crate) struct LearnedSamplerData {
    config: LearnedSamplerConfig,
    grid: FeatureGrid,
    support: Option<FreeSpace>,
    nodes: Vec<MNode>,
    trees: Vec<TreeMeta>,
    cell_ids: Vec<u64>,
    has_union: bool,
    input: InputCounts,
    cells: CellStats,
}

impl TryFrom<LearnedSamplerData> for LearnedSampler {
    type Error = LearnedError;

    fn try_from(d: LearnedSamplerData) -> Result<Self, LearnedError> {
        d.config.validate()?;
        if d.grid.dim() != d.config.axes.len() {
            return Err(LearnedError::Corrupt("grid dimension differs from the configuration"));
        }
        if let Some(s) = &d.support {
            check_support(&d.config, s)?;
        }
        if d.has_union != !matches!(d.config.fallback.rule, FallbackRule::Uniform) {
            return Err(LearnedError::Corrupt("union tree presence does not match the fallback rule"));
        }
        if d.trees.len() != d.cell_ids.len() + usize::from(d.has_union) {
            return Err(LearnedError::Corrupt("tree count does not match the cell table"));
        }
        if d.cell_ids.windows(2).any(|w| w[1] <= w[0]) || d.cell_ids.last().is_some_and(|&c| c >= d.grid.cell_count()) {
            return Err(LearnedError::Corrupt("cell table not increasing or out of range"));
        }
        for t in &d.trees {
            let end = t.offset as usize + t.len as usize;
            if end > d.nodes.len() {
                return Err(LearnedError::Corrupt("tree outside the node arena"));
            }
            if !(t.prior_frac >= 0.0 && t.prior_frac < 1.0 && t.n_eff.is_finite() && t.n_eff >= 0.0) {
                return Err(LearnedError::Corrupt("tree summary out of range"));
            }
            if d.support.is_none() && t.prior_frac != 0.0 {
                return Err(LearnedError::Corrupt("separate prior without a free-space set"));
            }
            validate_tree(&d.nodes[t.offset as usize..end], &d.config.bounds).map_err(LearnedError::Corrupt)?;
        }
        Ok(LearnedSampler {
            config: d.config,
            grid: d.grid,
            support: d.support,
            nodes: d.nodes,
            trees: d.trees,
            cell_ids: d.cell_ids,
            has_union: d.has_union,
            input: d.input,
            cells: d.cells,
        })
    }
}

impl LearnedSampler {
    /// The configuration it was built with.
    pub fn config(&self) -> &LearnedSamplerConfig {
        &self.config
    }

    /// The feature grid (with the edges actually used, quantile axes resolved).
    pub fn grid(&self) -> &FeatureGrid {
        &self.grid
    }

    /// The free-space set of the prior, if any.
    pub fn support(&self) -> Option<&FreeSpace> {
        self.support.as_ref()
    }

    /// How the training data spread over the cells.
    pub fn cell_stats(&self) -> CellStats {
        self.cells
    }

    /// Per populated cell: its index, training tuples and effective sample size.
    pub fn cells(&self) -> impl Iterator<Item = (u64, u32, f64)> + '_ {
        self.cell_ids.iter().zip(&self.trees).map(|(&c, t)| (c, t.count, t.n_eff))
    }

    /// Sizes and counts.
    pub fn stats(&self) -> SamplerStats {
        let leaf_count = self.trees.iter().map(|t| leaf_count(self.tree_nodes(t))).sum();
        SamplerStats {
            input: self.input,
            bins: self.grid.bins(),
            cells: self.cells,
            trees: self.trees.len(),
            leaf_count,
            node_count: self.nodes.len(),
            memory_bytes: self.memory_bytes(),
        }
    }

    /// Heap bytes held by the sampler.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<MNode>()
            + self.trees.capacity() * std::mem::size_of::<TreeMeta>()
            + self.cell_ids.capacity() * 8
            + (0..self.grid.dim()).map(|a| self.grid.edges(a).len() * 8).sum::<usize>()
            + self.support.as_ref().map_or(0, FreeSpace::memory_bytes)
    }

    fn tree_nodes(&self, t: &TreeMeta) -> &[MNode] {
        &self.nodes[t.offset as usize..(t.offset + t.len) as usize]
    }

    fn view(&self, id: TreeId) -> TreeView<'_> {
        let t = &self.trees[id.0 as usize];
        TreeView {
            nodes: self.tree_nodes(t),
            root: &self.config.bounds,
            prior_frac: t.prior_frac,
            support: self.support.as_ref(),
        }
    }

    /// The leaves of one tree with their probabilities (for inspection and tests; allocates).
    pub fn leaves(&self, id: TreeId) -> Vec<MassLeaf> {
        self.view(id).leaves()
    }

    /// The union tree, if the fallback rule keeps one.
    pub fn union_tree(&self) -> Option<TreeId> {
        self.has_union.then(|| TreeId(self.trees.len() as u32 - 1))
    }

    /// The tree of a populated cell.
    pub fn cell_tree(&self, cell: u64) -> Option<TreeId> {
        self.cell_ids.binary_search(&cell).ok().map(|k| TreeId(k as u32))
    }

    /// The uniform density of the prior (over the bounds, or the free space) at a pose.
    pub fn uniform_log_density(&self, pose: &Pose2) -> f64 {
        uniform_density(&self.config.bounds, self.support.as_ref(), [pose.x, pose.y, wrap_angle(pose.theta)]).ln()
    }

    fn union_or_uniform(&self, cell: u64) -> CellQuery {
        match self.union_tree() {
            Some(u) => CellQuery { cell, source: QuerySource::Union, components: vec![(Component::Tree(u), 1.0)] },
            None => CellQuery { cell, source: QuerySource::Uniform, components: vec![(Component::Uniform, 1.0)] },
        }
    }

    /// The mixture of populated cells at the smallest Chebyshev distance `1..=max_radius` from `bins`.
    fn neighbours(&self, cell: u64, bins: &[u32], max_radius: u32) -> Option<CellQuery> {
        let d = bins.len();
        let n_bins = self.grid.bins();
        let mut off = vec![0i64; d];
        let mut nb = vec![0u32; d];
        for r in 1..=i64::from(max_radius) {
            let mut found: Vec<(Component, f64)> = Vec::new();
            off.iter_mut().for_each(|o| *o = -r);
            'cube: loop {
                if off.iter().any(|o| o.abs() == r) {
                    let ok = (0..d).all(|a| {
                        let b = i64::from(bins[a]) + off[a];
                        let inside = b >= 0 && b < i64::from(n_bins[a]);
                        if inside {
                            nb[a] = b as u32;
                        }
                        inside
                    });
                    if ok && let Some(id) = self.cell_tree(self.grid.cell_of_bins(&nb)) {
                        found.push((Component::Tree(id), self.trees[id.0 as usize].n_eff));
                    }
                }
                // Advance the odometer over [−r, r]^d.
                for o in off.iter_mut() {
                    if *o < r {
                        *o += 1;
                        continue 'cube;
                    }
                    *o = -r;
                }
                break;
            }
            if !found.is_empty() {
                let total: f64 = found.iter().map(|c| c.1).sum();
                found.iter_mut().for_each(|c| c.1 /= total);
                let cells = found.len() as u32;
                return Some(CellQuery {
                    cell,
                    source: QuerySource::Neighbours { radius: r as u32, cells },
                    components: found,
                });
            }
        }
        None
    }

    fn component_density(&self, c: Component, p: [f64; 3]) -> f64 {
        match c {
            Component::Tree(id) => self.view(id).density(p),
            Component::Uniform => uniform_density(&self.config.bounds, self.support.as_ref(), p),
        }
    }
}

impl crate::persist::SamplerFile for LearnedSampler {
    const KIND: u8 = 1;

    fn decode(payload: &[u8]) -> Result<Self, crate::persist::PersistError> {
        crate::persist::decode_validated::<LearnedSamplerData, LearnedSampler>(payload)
    }
}

impl PoseSampler for LearnedSampler {
    type Query = CellQuery;

    fn feature_dim(&self) -> usize {
        self.grid.dim()
    }

    fn prepare(&self, features: &[f64]) -> Result<CellQuery, FeatureError> {
        let cell = self.grid.cell(features)?;
        if let Some(id) = self.cell_tree(cell) {
            return Ok(CellQuery { cell, source: QuerySource::OwnCell, components: vec![(Component::Tree(id), 1.0)] });
        }
        Ok(match self.config.fallback.rule {
            FallbackRule::Neighbours { max_radius } => {
                let mut bins = vec![0u32; self.grid.dim()];
                self.grid.bins_of(features, &mut bins)?;
                self.neighbours(cell, &bins, max_radius).unwrap_or_else(|| self.union_or_uniform(cell))
            }
            FallbackRule::Union | FallbackRule::Uniform => self.union_or_uniform(cell),
        })
    }

    fn sample_prepared<R: Rng + ?Sized>(&self, query: &CellQuery, rng: &mut R) -> Pose2 {
        let comps = &query.components;
        let mut c = comps[comps.len() - 1].0;
        if comps.len() > 1 {
            let mut u: f64 = rng.random();
            for &(comp, w) in comps {
                if u < w {
                    c = comp;
                    break;
                }
                u -= w;
            }
        }
        let p = match c {
            Component::Tree(id) => self.view(id).sample(rng),
            Component::Uniform => uniform_sample(&self.config.bounds, self.support.as_ref(), rng),
        };
        Pose2::new(p[0], p[1], p[2])
    }

    fn log_density_prepared(&self, query: &CellQuery, pose: &Pose2) -> f64 {
        let p = [pose.x, pose.y, wrap_angle(pose.theta)];
        query.components.iter().map(|&(c, w)| w * self.component_density(c, p)).sum::<f64>().ln()
    }
}

impl FeatureGrid {
    /// Number of bins of one axis.
    #[inline]
    pub(crate) fn bins_count(&self, axis: usize) -> u32 {
        (self.edges(axis).len() - 1) as u32
    }
}
