//! Belief trees: kd density trees over weighted poses, rebuilt from the particle set after every update.
//!
//! They turn a sample set into a density that can be evaluated anywhere, which dual MCL needs for its importance
//! factors (the article's §4.2.2–4.2.3, eqs. 20 and 25: "transform the samples into a kernel density tree").
//!
//! # The partition
//!
//! The tree partitions a root box over (x, y, θ) recursively; θ is wrapped into (−π, π] and counts
//! [`BeliefTreeConfig::theta_scale`] metres per radian when sizes are compared. A node holding more than
//! [`BeliefTreeConfig::min_leaf_count`] samples, more than [`BeliefTreeConfig::min_leaf_weight`] of the weight, and
//! less than [`BeliefTreeConfig::max_depth`] deep is split in one of two ways:
//!
//! * **trimming**: when, along some dimension, one side of the node's box is empty over more than the spread of
//!   its samples along that dimension, the empty part is cut off as a leaf of weight zero, at a margin of
//!   `max(spread / count, extent / 1024)` from the outermost sample (`extent` being the root box's along that
//!   dimension). Without this, a compact cluster's outer leaves would reach the walls of the map and smear their
//!   weight over it;
//! * otherwise a **median split** along the dimension in which the samples spread most.
//!
//! A node whose samples all coincide is a leaf. Building costs O(n log n); queries and samples cost O(depth).
//!
//! # The density
//!
//! With `W_l` the normalised weight of leaf `l` and `V_l` its volume,
//!
//! ```text
//! b(x) = (1 − ε) · [(1 − s) · W_l / V_l + s · Σ_{a ∈ anc(l)} W_leafkids(a) / V_a] + ε / V_root,
//! ```
//!
//! where `l` is the leaf containing `x`, `anc(l)` are its proper ancestors and `W_leafkids(a)` the weight of those
//! children of `a` that are leaves. The smoothing term `s` ([`BeliefTreeConfig::smoothing`]) is the mixture "pick a
//! leaf by weight, then draw uniformly inside its parent's box" (a root that is itself a leaf counts as its own
//! parent), which shrinks each leaf's density toward its parent's; `ε` ([`BeliefTreeConfig::prior_weight`]) is a
//! Dirichlet-style pseudo-count spread uniformly over the root box, which keeps the density non-zero everywhere (the
//! article's §6 opening: needed to recover from kidnapping). Each of the three terms is a probability density, so `b`
//! integrates to one, and [`BeliefTree::sample`] draws from exactly this `b`. The density is precomputed per leaf
//! when the tree is built, so a query is a descent and one load.

use mcl_geometry::{Pose2, PoseBox, wrap_angle};
use rand::{Rng, RngExt};
use thiserror::Error;

/// A pose drawn uniformly from a box, `(x, y, θ)` in that order, one uniform number per axis.
pub fn sample_in_box<R: Rng + ?Sized>(bounds: &PoseBox, rng: &mut R) -> [f64; 3] {
    bounds.point_at([rng.random(), rng.random(), rng.random()])
}

/// How a belief tree is grown. Names follow the meaning, with the symbol of the module documentation.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct BeliefTreeConfig {
    /// A node with at most this many samples becomes a leaf.
    pub min_leaf_count: usize,
    /// A node carrying at most this fraction of the total weight becomes a leaf (0 disables the rule).
    pub min_leaf_weight: f64,
    /// Maximum depth of a leaf (the root has depth 0).
    pub max_depth: u8,
    /// Metres that one radian of heading counts as when choosing the split dimension.
    pub theta_scale: f64,
    /// `s`: shrinkage of a leaf's density toward its parent's, in [0, 1] (0: none).
    pub smoothing: f64,
    /// `ε`: weight of the uniform prior over the root box, in [0, 1).
    pub prior_weight: f64,
}

impl Default for BeliefTreeConfig {
    fn default() -> Self {
        Self {
            min_leaf_count: 10,
            min_leaf_weight: 0.0,
            max_depth: 24,
            theta_scale: 1.0,
            smoothing: 0.0,
            prior_weight: 1e-3,
        }
    }
}

/// Why a belief tree could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BeliefTreeError {
    /// A configuration field was out of range.
    #[error("belief tree config: {field} = {value} is out of range ({expected})")]
    Config {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The root box was empty, inverted or not finite.
    #[error("belief tree root box is degenerate or not finite: {0:?}")]
    BadBox(PoseBox),
    /// The coordinate and weight slices differed in length.
    #[error("belief tree input slices differ in length")]
    LengthMismatch,
    /// A deserialised tree was structurally inconsistent (a child index out of range or pointing backwards).
    #[error("belief tree structure is corrupt: {0}")]
    Corrupt(&'static str),
}

impl BeliefTreeConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), BeliefTreeError> {
        let bad = |field, value: f64, expected| Err(BeliefTreeError::Config { field, value, expected });
        if self.min_leaf_count == 0 {
            return bad("min_leaf_count", 0.0, ">= 1");
        }
        if !(0.0..=1.0).contains(&self.min_leaf_weight) {
            return bad("min_leaf_weight", self.min_leaf_weight, "in [0, 1]");
        }
        if !(self.theta_scale.is_finite() && self.theta_scale > 0.0) {
            return bad("theta_scale", self.theta_scale, "> 0");
        }
        if !(0.0..=1.0).contains(&self.smoothing) {
            return bad("smoothing", self.smoothing, "in [0, 1]");
        }
        if !(0.0..1.0).contains(&self.prior_weight) {
            return bad("prior_weight", self.prior_weight, "in [0, 1)");
        }
        Ok(())
    }
}

/// `dim` value of a leaf.
const LEAF: u8 = 3;

/// Trimming never leaves a margin narrower than the root extent divided by this (see the module documentation).
const MARGIN_FLOOR_DIVISOR: f64 = 1024.0;

/// One node of the preorder array. The left child of an internal node is `left`, the right child `left + 1`.
#[derive(Clone, Copy, Debug)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
struct Node {
    /// Internal: the split value along `dim` (`p[dim] < a` goes left). Leaf: the density `b(x)` inside the leaf.
    a: f64,
    /// Internal: the probability of the left child given this node. Leaf: its normalised weight `W_l`.
    b: f64,
    /// Index of the left child (internal nodes).
    left: u32,
    /// Split dimension 0, 1, 2, or [`LEAF`].
    dim: u8,
}

impl Node {
    const fn leaf(weight: f64) -> Self {
        Node { a: 0.0, b: weight, left: 0, dim: LEAF }
    }
}

/// One region of the partition, as reported by [`BeliefTree::leaves`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeliefLeaf {
    /// The leaf's box.
    pub bounds: PoseBox,
    /// `W_l`: the normalised weight of the samples that fell into it (the leaf weights sum to one).
    pub weight: f64,
    /// `b(x)` for every `x` inside the leaf (see the module documentation).
    pub density: f64,
}

/// A kd density tree over weighted poses; see the module documentation for the density it represents.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(try_from = "BeliefTreeData"))]
pub struct BeliefTree {
    config: BeliefTreeConfig,
    root: PoseBox,
    nodes: Vec<Node>,
    #[cfg_attr(feature = "serde", serde(skip))]
    prior_density: f64,
    #[cfg_attr(feature = "serde", serde(skip))]
    scratch: Vec<Item>,
    #[cfg_attr(feature = "serde", serde(skip))]
    smooth_stack: Vec<(usize, PoseBox, f64)>,
}

/// The serialised form of a [`BeliefTree`], checked before use.
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
struct BeliefTreeData {
    config: BeliefTreeConfig,
    root: PoseBox,
    nodes: Vec<Node>,
}

#[cfg(feature = "serde")]
impl TryFrom<BeliefTreeData> for BeliefTree {
    type Error = BeliefTreeError;

    fn try_from(d: BeliefTreeData) -> Result<Self, Self::Error> {
        let mut t = BeliefTree::new(d.config, d.root)?;
        if d.nodes.is_empty() {
            return Err(BeliefTreeError::Corrupt("no nodes"));
        }
        for (i, n) in d.nodes.iter().enumerate() {
            match n.dim {
                LEAF => {}
                0..=2 => {
                    // Children come after their parent in preorder, which rules out cycles.
                    let l = n.left as usize;
                    if l <= i || l + 1 >= d.nodes.len() {
                        return Err(BeliefTreeError::Corrupt("child index out of range"));
                    }
                }
                _ => return Err(BeliefTreeError::Corrupt("split dimension out of range")),
            }
        }
        t.nodes = d.nodes;
        Ok(t)
    }
}

/// A cleaned sample: coordinates inside the root box and normalised weight.
#[derive(Clone, Copy, Debug, Default)]
struct Item {
    p: [f64; 3],
    w: f64,
}

impl BeliefTree {
    /// An empty tree (density: uniform over the root box) over `root`, ready for [`BeliefTree::rebuild`].
    pub fn new(config: BeliefTreeConfig, root: PoseBox) -> Result<Self, BeliefTreeError> {
        config.validate()?;
        if !root.is_valid() {
            return Err(BeliefTreeError::BadBox(root));
        }
        let prior_density = 1.0 / root.volume();
        let mut t =
            Self { config, root, nodes: Vec::new(), prior_density, scratch: Vec::new(), smooth_stack: Vec::new() };
        t.nodes.push(Node { a: prior_density, ..Node::leaf(1.0) });
        Ok(t)
    }

    /// Builds a tree from weighted poses (`weights` linear, not necessarily normalised).
    pub fn build(
        config: BeliefTreeConfig,
        root: PoseBox,
        x: &[f64],
        y: &[f64],
        theta: &[f64],
        weights: &[f64],
    ) -> Result<Self, BeliefTreeError> {
        let mut t = Self::new(config, root)?;
        t.rebuild(x, y, theta, weights)?;
        Ok(t)
    }

    /// Rebuilds the tree in place from weighted poses, reusing its allocations (the per-update path). Samples
    /// outside the root box are clamped into it; samples with a non-finite coordinate are ignored; NaN, infinite
    /// and negative weights count as zero. If no weight is positive the samples count equally, and if no sample is
    /// usable the tree is a single leaf (density uniform over the root box).
    pub fn rebuild(&mut self, x: &[f64], y: &[f64], theta: &[f64], weights: &[f64]) -> Result<(), BeliefTreeError> {
        let n = x.len();
        if y.len() != n || theta.len() != n || weights.len() != n {
            return Err(BeliefTreeError::LengthMismatch);
        }
        self.rebuild_with(x, y, theta, |i| clean_weight(weights[i]));
        Ok(())
    }

    /// As [`BeliefTree::rebuild`], with weights given as natural logarithms (the filter's representation):
    /// `wᵢ = exp(log_weightsᵢ − max)`. NaN counts as −∞.
    pub fn rebuild_from_log_weights(
        &mut self,
        x: &[f64],
        y: &[f64],
        theta: &[f64],
        log_weights: &[f64],
    ) -> Result<(), BeliefTreeError> {
        let n = x.len();
        if y.len() != n || theta.len() != n || log_weights.len() != n {
            return Err(BeliefTreeError::LengthMismatch);
        }
        let max = log_weights.iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max);
        if max.is_finite() {
            self.rebuild_with(x, y, theta, |i| {
                let v = log_weights[i];
                if v.is_nan() { 0.0 } else { (v - max).exp() }
            });
        } else {
            // All −∞ (or +∞): no usable weight information; the samples count equally.
            self.rebuild_with(x, y, theta, |_| 0.0);
        }
        Ok(())
    }

    fn rebuild_with(&mut self, x: &[f64], y: &[f64], theta: &[f64], weight: impl Fn(usize) -> f64) {
        let mut items = std::mem::take(&mut self.scratch);
        items.clear();
        let mut total = 0.0;
        for i in 0..x.len() {
            let mut p = [x[i], y[i], wrap_angle(theta[i])];
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                continue;
            }
            for (d, v) in p.iter_mut().enumerate() {
                *v = v.clamp(self.root.min[d], self.root.max[d]);
            }
            let w = weight(i);
            total += w;
            items.push(Item { p, w });
        }
        let scale = WeightScale::new(total, items.len());
        self.grow_from(ItemSamples { items: &mut items, scale });
        self.scratch = items;
    }

    /// Rebuilds the tree from weighted poses without copying them: the four slices are reordered together (the
    /// set of weighted poses is unchanged), headings are wrapped into (−π, π] in place, and poses with a non-finite
    /// coordinate are moved to the end and ignored. Coordinates outside the root box count as clamped into it, and
    /// weights are linear, not necessarily normalised; NaN, infinite and negative ones count as zero and are
    /// overwritten by 0 (for the finite poses). The tree is
    /// the one [`BeliefTree::rebuild`] builds from the same samples in the same order; this form needs no scratch
    /// of its own, which keeps a particle filter's memory per particle small.
    pub fn rebuild_in_place(
        &mut self,
        x: &mut [f64],
        y: &mut [f64],
        theta: &mut [f64],
        weights: &mut [f64],
    ) -> Result<(), BeliefTreeError> {
        let n = x.len();
        if y.len() != n || theta.len() != n || weights.len() != n {
            return Err(BeliefTreeError::LengthMismatch);
        }
        // Finite poses first, in their order (the non-finite ones go behind them).
        let mut len = 0;
        for i in 0..n {
            let finite = x[i].is_finite() && y[i].is_finite() && theta[i].is_finite();
            if finite {
                if i != len {
                    x.swap(i, len);
                    y.swap(i, len);
                    theta.swap(i, len);
                    weights.swap(i, len);
                }
                len += 1;
            }
        }
        let mut total = 0.0;
        for i in 0..len {
            theta[i] = wrap_angle(theta[i]);
            weights[i] = clean_weight(weights[i]);
            total += weights[i];
        }
        let scale = WeightScale::new(total, len);
        let samples = SoaSamples {
            x: &mut x[..len],
            y: &mut y[..len],
            theta: &mut theta[..len],
            w: &mut weights[..len],
            lo: self.root.min,
            hi: self.root.max,
            scale,
        };
        self.grow_from(samples);
        Ok(())
    }

    /// Grows the node array from cleaned samples.
    fn grow_from<S: Samples>(&mut self, mut samples: S) {
        self.nodes.clear();
        self.nodes.push(Node::leaf(1.0));
        if samples.len() == 0 {
            self.nodes[0].a = self.prior_density;
            return;
        }
        let root = self.root;
        let builder = Builder {
            config: &self.config,
            scale: [1.0, 1.0, self.config.theta_scale],
            floor: [0, 1, 2].map(|d| (root.max[d] - root.min[d]) / MARGIN_FLOOR_DIVISOR),
            prior_density: self.prior_density,
        };
        let stats = samples.stats(0..samples.len());
        builder.grow(&mut self.nodes, 0, &mut samples, root, stats, 0);
        if self.config.smoothing > 0.0 {
            self.smooth();
        }
    }

    /// Rewrites the leaf densities with the smoothing term (a top-down pass; see the module documentation).
    fn smooth(&mut self) {
        let eps = self.config.prior_weight;
        let s = self.config.smoothing;
        if self.nodes[0].dim == LEAF {
            return; // the root is its own parent: smoothing leaves its density unchanged
        }
        // Stack of (node, box, accumulated Σ W_leafkids(a) / V_a over the proper ancestors).
        let mut stack = std::mem::take(&mut self.smooth_stack);
        stack.clear();
        stack.push((0, self.root, 0.0));
        while let Some((i, bx, acc)) = stack.pop() {
            let n = self.nodes[i];
            if n.dim == LEAF {
                let own = n.b / bx.volume();
                self.nodes[i].a = (1.0 - eps) * ((1.0 - s) * own + s * acc) + eps * self.prior_density;
                continue;
            }
            let (l, r) = (n.left as usize, n.left as usize + 1);
            let leaf_kids: f64 = [l, r].iter().filter(|&&c| self.nodes[c].dim == LEAF).map(|&c| self.nodes[c].b).sum();
            let acc = acc + leaf_kids / bx.volume();
            let d = n.dim as usize;
            let (mut bl, mut br) = (bx, bx);
            bl.max[d] = n.a;
            br.min[d] = n.a;
            stack.push((r, br, acc));
            stack.push((l, bl, acc));
        }
        self.smooth_stack = stack;
    }

    /// The configuration the tree was built with.
    pub fn config(&self) -> &BeliefTreeConfig {
        &self.config
    }

    /// The root box.
    pub fn root_box(&self) -> &PoseBox {
        &self.root
    }

    /// Number of leaves.
    pub fn leaf_count(&self) -> usize {
        self.nodes.iter().filter(|n| n.dim == LEAF).count()
    }

    /// Number of nodes (leaves and internal).
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Depth of the deepest leaf (the root has depth 0); queries and samples visit at most this many nodes + 1.
    pub fn depth(&self) -> usize {
        let mut max = 0;
        let mut stack = vec![(0usize, 0usize)];
        while let Some((i, d)) = stack.pop() {
            let n = self.nodes[i];
            if n.dim == LEAF {
                max = max.max(d);
            } else {
                stack.push((n.left as usize, d + 1));
                stack.push((n.left as usize + 1, d + 1));
            }
        }
        max
    }

    /// Heap bytes held by the tree (nodes and build scratch).
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.scratch.capacity() * std::mem::size_of::<Item>()
            + self.smooth_stack.capacity() * std::mem::size_of::<(usize, PoseBox, f64)>()
    }

    /// Every leaf with its box, weight and density, in preorder (for inspection and tests; allocates).
    pub fn leaves(&self) -> Vec<BeliefLeaf> {
        let mut out = Vec::new();
        let mut stack = vec![(0usize, self.root)];
        while let Some((i, bx)) = stack.pop() {
            let n = self.nodes[i];
            if n.dim == LEAF {
                out.push(BeliefLeaf { bounds: bx, weight: n.b, density: n.a });
                continue;
            }
            let d = n.dim as usize;
            let (mut bl, mut br) = (bx, bx);
            bl.max[d] = n.a;
            br.min[d] = n.a;
            stack.push((n.left as usize + 1, br));
            stack.push((n.left as usize, bl));
        }
        out
    }

    /// Index of the leaf containing `p` (θ wrapped, inside the root box).
    #[inline]
    fn locate(&self, p: [f64; 3]) -> usize {
        let mut i = 0usize;
        loop {
            let n = &self.nodes[i];
            if n.dim == LEAF {
                return i;
            }
            i = n.left as usize + usize::from(p[n.dim as usize] >= n.a);
        }
    }

    /// The density b(x) at a pose (θ is wrapped first); zero outside the root box.
    #[inline]
    pub fn density(&self, pose: &Pose2) -> f64 {
        let p = [pose.x, pose.y, wrap_angle(pose.theta)];
        if !self.root.contains(p) {
            return 0.0;
        }
        self.nodes[self.locate(p)].a
    }

    /// `log b(x)`; −∞ outside the root box.
    #[inline]
    pub fn log_density(&self, pose: &Pose2) -> f64 {
        self.density(pose).ln()
    }

    /// `log b(xᵢ)` for a batch of poses given as parallel slices (the filter's structure-of-arrays layout).
    pub fn log_density_batch(
        &self,
        x: &[f64],
        y: &[f64],
        theta: &[f64],
        out: &mut [f64],
    ) -> Result<(), BeliefTreeError> {
        let n = x.len();
        if y.len() != n || theta.len() != n || out.len() != n {
            return Err(BeliefTreeError::LengthMismatch);
        }
        // Eight descents in lock step: their node loads are independent, so they overlap instead of forming one
        // chain of dependent loads per pose. Each finds the leaf `locate` finds, so the values are the same.
        const LANES: usize = 8;
        let mut start = 0;
        while start < n {
            let len = LANES.min(n - start);
            let mut p = [[0.0f64; 3]; LANES];
            let mut inside = [false; LANES];
            for k in 0..len {
                let i = start + k;
                let q = [x[i], y[i], wrap_angle(theta[i])];
                inside[k] = self.root.contains(q);
                // A pose outside the root box descends from the root's lower corner instead (its density is 0).
                p[k] = if inside[k] { q } else { self.root.min };
            }
            let leaves = self.locate_lanes(&p);
            for k in 0..len {
                out[start + k] = if inside[k] { self.nodes[leaves[k]].a.ln() } else { f64::NEG_INFINITY };
            }
            start += len;
        }
        Ok(())
    }

    /// [`BeliefTree::locate`] for several points at once; a lane that reached its leaf stays there.
    #[inline]
    fn locate_lanes<const L: usize>(&self, p: &[[f64; 3]; L]) -> [usize; L] {
        let mut i = [0usize; L];
        loop {
            let mut moved = false;
            for k in 0..L {
                let n = &self.nodes[i[k]];
                let internal = n.dim != LEAF;
                let d = usize::from(n.dim).min(2);
                let child = n.left as usize + usize::from(p[k][d] >= n.a);
                i[k] = if internal { child } else { i[k] };
                moved |= internal;
            }
            if !moved {
                return i;
            }
        }
    }

    /// Draws a pose from b: the prior with probability ε, otherwise a leaf by weighted descent (one coin flip per
    /// node), then uniformly inside the leaf, or with probability `s` inside its parent.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Pose2 {
        let eps = self.config.prior_weight;
        let to_pose = |p: [f64; 3]| Pose2::new(p[0], p[1], p[2]);
        if eps > 0.0 && rng.random::<f64>() < eps {
            return to_pose(sample_in_box(&self.root, rng));
        }
        let mut b = self.root;
        let mut parent_box = self.root;
        let mut i = 0usize;
        loop {
            let n = self.nodes[i];
            if n.dim == LEAF {
                break;
            }
            parent_box = b;
            let d = n.dim as usize;
            if rng.random::<f64>() < n.b {
                b.max[d] = n.a;
                i = n.left as usize;
            } else {
                b.min[d] = n.a;
                i = n.left as usize + 1;
            }
        }
        let s = self.config.smoothing;
        if s > 0.0 && rng.random::<f64>() < s {
            return to_pose(sample_in_box(&parent_box, rng));
        }
        to_pose(sample_in_box(&b, rng))
    }
}

/// The state of one build: the output node array and the constants of the split rules.
struct Builder<'a> {
    config: &'a BeliefTreeConfig,
    scale: [f64; 3],
    floor: [f64; 3],
    prior_density: f64,
}

impl Builder<'_> {
    /// Makes `node` a leaf of weight `w` and box `bx` (density without smoothing; [`BeliefTree::smooth`] redoes it).
    fn leaf(&self, nodes: &mut [Node], node: usize, w: f64, bx: &PoseBox) {
        let eps = self.config.prior_weight;
        nodes[node] = Node { a: (1.0 - eps) * w / bx.volume() + eps * self.prior_density, ..Node::leaf(w) };
    }

    /// Makes `node` internal with a split `dim < split`, pushes two children, and returns the left child's index.
    fn split(&self, nodes: &mut Vec<Node>, node: usize, dim: usize, split: f64) -> usize {
        let left = nodes.len();
        grow_capacity(nodes, 2);
        nodes.push(Node::leaf(0.0));
        nodes.push(Node::leaf(0.0));
        nodes[node] = Node { a: split, b: 0.5, left: left as u32, dim: dim as u8 };
        left
    }

    /// Grows the subtree of `node` over `items` (all inside `bx`, summarised by `stats`).
    fn grow<S: Samples>(
        &self,
        nodes: &mut Vec<Node>,
        node: usize,
        items: &mut S,
        bx: PoseBox,
        stats: Stats,
        depth: u8,
    ) {
        let count = items.len();
        let Stats { w, lo, hi } = stats;
        let cfg = self.config;
        if count <= cfg.min_leaf_count
            || depth >= cfg.max_depth
            || (cfg.min_leaf_weight > 0.0 && w <= cfg.min_leaf_weight)
        {
            self.leaf(nodes, node, w, &bx);
            return;
        }
        // Trimming: cut off the largest empty side that is wider than the samples' spread.
        let mut trim: Option<(usize, bool, f64)> = None;
        let mut best_gap = 0.0;
        for d in 0..3 {
            let spread = hi[d] - lo[d];
            let margin = (spread / count as f64).max(self.floor[d]);
            let threshold = spread.max(2.0 * margin);
            for (low_side, gap) in [(true, lo[d] - bx.min[d]), (false, bx.max[d] - hi[d])] {
                if gap > threshold && gap * self.scale[d] > best_gap {
                    best_gap = gap * self.scale[d];
                    trim = Some((d, low_side, if low_side { lo[d] - margin } else { hi[d] + margin }));
                }
            }
        }
        if let Some((d, low_side, cut)) = trim {
            let left = self.split(nodes, node, d, cut);
            let (mut bl, mut br) = (bx, bx);
            bl.max[d] = cut;
            br.min[d] = cut;
            let (empty, full, full_box, empty_box) =
                if low_side { (left, left + 1, br, bl) } else { (left + 1, left, bl, br) };
            self.leaf(nodes, empty, 0.0, &empty_box);
            nodes[node].b = if low_side { 0.0 } else { 1.0 };
            self.grow(nodes, full, items, full_box, stats, depth + 1);
            return;
        }
        // Median split along the dimension of largest (scaled) spread.
        let mut dim = 0;
        let mut best = 0.0;
        for d in 0..3 {
            let spread = (hi[d] - lo[d]) * self.scale[d];
            if spread > best {
                best = spread;
                dim = d;
            }
        }
        if best <= 0.0 {
            self.leaf(nodes, node, w, &bx); // all samples coincide: nothing to split
            return;
        }
        let mut split = median_estimate(items, dim);
        // Ties at the minimum would leave the left child empty, and a split on the box's upper face (samples clamped
        // onto it) would leave the right child no volume: split halfway across the spread instead.
        if !(split > lo[dim] && split < bx.max[dim]) {
            split = 0.5 * (lo[dim] + hi[dim]);
        }
        let (cut, sl, sr) = partition(items, dim, split);
        if cut == 0 || cut == count {
            self.leaf(nodes, node, w, &bx); // lo and hi are adjacent floating-point numbers
            return;
        }
        let left = self.split(nodes, node, dim, split);
        let (mut bl, mut br) = (bx, bx);
        bl.max[dim] = split;
        br.min[dim] = split;
        nodes[node].b = if sl.w + sr.w > 0.0 { sl.w / (sl.w + sr.w) } else { 0.5 };
        let (mut li, mut ri) = items.split(cut);
        if count < PARALLEL_MIN_COUNT {
            self.grow(nodes, left, &mut li, bl, sl, depth + 1);
            self.grow(nodes, left + 1, &mut ri, br, sr, depth + 1);
            return;
        }
        // Large nodes: grow both subtrees in parallel, each into its own array, then lay them out exactly as the
        // sequential recursion would (left subtree first), so the tree does not depend on the number of threads.
        let (mut a, mut b) = (vec![Node::leaf(0.0)], vec![Node::leaf(0.0)]);
        rayon::join(
            || self.grow(&mut a, 0, &mut li, bl, sl, depth + 1),
            || self.grow(&mut b, 0, &mut ri, br, sr, depth + 1),
        );
        let base_a = nodes.len();
        let base_b = base_a + a.len() - 1;
        // Node k >= 1 of a subtree array lands at base + k - 1; its root lands at `left` or `left + 1`.
        let place = |n: Node, base: usize| {
            if n.dim == LEAF { n } else { Node { left: (base + n.left as usize - 1) as u32, ..n } }
        };
        nodes[left] = place(a[0], base_a);
        nodes[left + 1] = place(b[0], base_b);
        grow_capacity(nodes, a.len() + b.len() - 2);
        nodes.extend(a[1..].iter().map(|&n| place(n, base_a)));
        nodes.extend(b[1..].iter().map(|&n| place(n, base_b)));
    }
}

/// Makes room for `more` nodes, growing the capacity by a quarter at a time rather than doubling it: the node array
/// is kept from build to build, so its slack is memory the filter holds per particle (at most a quarter here).
#[inline]
fn grow_capacity(nodes: &mut Vec<Node>, more: usize) {
    if nodes.len() + more > nodes.capacity() {
        nodes.reserve_exact(more.max(nodes.len() / 4 + 2));
    }
}

/// Weight and bounding box of a node's samples.
#[derive(Clone, Copy, Debug)]
struct Stats {
    w: f64,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Stats {
    const EMPTY: Stats = Stats { w: 0.0, lo: [f64::INFINITY; 3], hi: [f64::NEG_INFINITY; 3] };

    #[inline]
    fn add(&mut self, p: [f64; 3], w: f64) {
        // Plain comparisons (the samples are finite) compile to minsd/maxsd, unlike NaN-aware `f64::min`.
        self.w += w;
        for (d, &v) in p.iter().enumerate() {
            self.lo[d] = if v < self.lo[d] { v } else { self.lo[d] };
            self.hi[d] = if v > self.hi[d] { v } else { self.hi[d] };
        }
    }
}

/// Nodes with at least this many samples grow their two subtrees in parallel (rayon); smaller ones sequentially.
const PARALLEL_MIN_COUNT: usize = 4_096;

/// Number of evenly spaced samples whose median estimates a node's median (exact for smaller nodes).
const MEDIAN_SAMPLE: usize = 15;

/// The median of the samples' coordinate `dim`, exact for at most [`MEDIAN_SAMPLE`] samples, otherwise the median
/// of that many evenly spaced samples (rank error about ±6% of the node; the split stays a sample value, so both
/// sides are non-empty unless ties sit at the minimum). One pass over the samples per level instead of a full
/// selection.
fn median_estimate<S: Samples>(items: &S, dim: usize) -> f64 {
    let n = items.len();
    let k = n.min(MEDIAN_SAMPLE);
    // Unused places hold +∞, so the first k places of the sorted array are the k values in order.
    let mut v = [f64::INFINITY; MEDIAN_SAMPLE];
    for (j, v) in v[..k].iter_mut().enumerate() {
        *v = items.coord(j * n / k, dim);
    }
    // A sorting network: a fixed sequence of compare-exchanges without data-dependent branches. The insertion sort
    // it replaces mispredicted about one branch per value, which made the median the build's largest single cost
    // at m = 10³. Any sort puts the same number at place k / 2.
    sort_15(&mut v);
    v[k / 2]
}

/// Compare-exchanges at fixed places, written out so that the array lives in registers.
macro_rules! compare_exchange {
    ($v:ident; $(($i:literal, $j:literal)),* $(,)?) => {
        $({
            let (a, b) = ($v[$i], $v[$j]);
            // Plain comparisons (the values are finite or +∞) compile to minsd/maxsd.
            ($v[$i], $v[$j]) = if b < a { (b, a) } else { (a, b) };
        })*
    };
}

/// Sorts 15 values: Batcher's odd–even merge sort of 16 places less the four compare-exchanges with place 15 (a
/// 16th place would hold +∞ throughout, so those never exchange); 59 compare-exchanges, checked exhaustively on 0/1
/// inputs in the tests.
#[inline]
fn sort_15(v: &mut [f64; MEDIAN_SAMPLE]) {
    compare_exchange!(v;
        (0, 1), (2, 3), (0, 2), (1, 3), (1, 2), (4, 5), (6, 7), (4, 6), (5, 7), (5, 6), (0, 4), (2, 6), (2, 4), (1, 5),
        (3, 7), (3, 5), (1, 2), (3, 4), (5, 6), (8, 9), (10, 11), (8, 10), (9, 11), (9, 10), (12, 13), (12, 14),
        (13, 14), (8, 12), (10, 14), (10, 12), (9, 13), (11, 13), (9, 10), (11, 12), (13, 14), (0, 8), (4, 12), (4, 8),
        (2, 10), (6, 14), (6, 10), (2, 4), (6, 8), (10, 12), (1, 9), (5, 13), (5, 9), (3, 11), (7, 11), (3, 5), (7, 9),
        (11, 13), (1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14),
    );
}

/// Reorders the samples so that those with coordinate `dim` below `split` come first (in their previous order);
/// returns their number and the statistics of both parts.
///
/// The partition is branch-free (Lomuto's scheme with an unconditional swap): whether a sample goes left is a coin
/// flip to the branch predictor, and a mispredicted branch per sample and level used to dominate the build.
fn partition<S: Samples>(items: &mut S, dim: usize, split: f64) -> (usize, Stats, Stats) {
    let j = items.partition(dim, split);
    let n = items.len();
    (j, items.stats(0..j), items.stats(j..n))
}

/// Clean linear weight: NaN, infinite and negative weights count as zero.
#[inline]
fn clean_weight(w: f64) -> f64 {
    if w.is_finite() && w > 0.0 { w } else { 0.0 }
}

/// How stored (clean, unnormalised) weights become normalised ones: `w / total`, or `1 / count` for every sample
/// when no weight is positive.
/// Branch-free: `w · inv + uniform`, with one of the two terms zero (stored weights are clean, so finite).
#[derive(Clone, Copy, Debug)]
struct WeightScale {
    inv: f64,
    uniform: f64,
}

impl WeightScale {
    fn new(total: f64, count: usize) -> Self {
        if total > 0.0 && total.is_finite() {
            Self { inv: 1.0 / total, uniform: 0.0 }
        } else {
            Self { inv: 0.0, uniform: 1.0 / count.max(1) as f64 }
        }
    }

    #[inline]
    fn apply(&self, w: f64) -> f64 {
        w * self.inv + self.uniform
    }
}

/// The samples a tree is grown from, reordered by the build: a copy ([`ItemSamples`]) or the caller's own arrays
/// ([`SoaSamples`]). Both give the same tree for the same samples.
trait Samples: Send {
    /// Number of samples.
    fn len(&self) -> usize;
    /// Coordinate `d` as stored (compared against split values; a stored value outside the root box compares
    /// like its clamped value, because every split lies strictly inside the node's box).
    fn raw(&self, i: usize, d: usize) -> f64;
    /// Coordinate `d` clamped into the root box.
    fn coord(&self, i: usize, d: usize) -> f64;
    /// The point, clamped into the root box.
    #[inline]
    fn point(&self, i: usize) -> [f64; 3] {
        [self.coord(i, 0), self.coord(i, 1), self.coord(i, 2)]
    }
    /// Normalised weight.
    fn weight(&self, i: usize) -> f64;
    /// Reorders the samples so that those with `raw(·, dim) < split` come first, in their previous order (Lomuto's
    /// scheme with an unconditional swap, branch-free); returns their number.
    fn partition(&mut self, dim: usize, split: f64) -> usize;
    /// Weight and bounding box of the samples in `range`.
    fn stats(&self, range: std::ops::Range<usize>) -> Stats {
        let mut st = Stats::EMPTY;
        for i in range {
            st.add(self.point(i), self.weight(i));
        }
        st
    }
    /// The samples before and from `mid`.
    fn split(&mut self, mid: usize) -> (Self, Self)
    where
        Self: Sized;
}

/// Copied samples (coordinates already clamped and wrapped, weights clean).
struct ItemSamples<'a> {
    items: &'a mut [Item],
    scale: WeightScale,
}

impl Samples for ItemSamples<'_> {
    #[inline]
    fn len(&self) -> usize {
        self.items.len()
    }
    #[inline]
    fn raw(&self, i: usize, d: usize) -> f64 {
        self.items[i].p[d]
    }
    #[inline]
    fn coord(&self, i: usize, d: usize) -> f64 {
        self.items[i].p[d]
    }
    #[inline]
    fn weight(&self, i: usize) -> f64 {
        self.scale.apply(self.items[i].w)
    }
    fn partition(&mut self, dim: usize, split: f64) -> usize {
        let mut j = 0;
        for i in 0..self.items.len() {
            let less = self.items[i].p[dim] < split;
            self.items.swap(i, j);
            j += usize::from(less);
        }
        j
    }
    fn split(&mut self, mid: usize) -> (Self, Self) {
        let items = std::mem::take(&mut self.items);
        let (a, b) = items.split_at_mut(mid);
        (ItemSamples { items: a, scale: self.scale }, ItemSamples { items: b, scale: self.scale })
    }
}

impl SoaSamples<'_> {
    /// Clamping is monotone, so the box of the clamped samples is the clamped box of the samples (an empty box
    /// stays empty).
    fn clamp_box(&self, st: &mut Stats) {
        for d in 0..3 {
            if st.lo[d] <= st.hi[d] {
                st.lo[d] = st.lo[d].clamp(self.lo[d], self.hi[d]);
                st.hi[d] = st.hi[d].clamp(self.lo[d], self.hi[d]);
            }
        }
    }
}

/// The caller's structure-of-arrays samples (finite, headings wrapped; coordinates clamped and weights cleaned on
/// reading).
struct SoaSamples<'a> {
    x: &'a mut [f64],
    y: &'a mut [f64],
    theta: &'a mut [f64],
    w: &'a mut [f64],
    lo: [f64; 3],
    hi: [f64; 3],
    scale: WeightScale,
}

impl Samples for SoaSamples<'_> {
    #[inline]
    fn len(&self) -> usize {
        self.x.len()
    }
    #[inline]
    fn raw(&self, i: usize, d: usize) -> f64 {
        match d {
            0 => self.x[i],
            1 => self.y[i],
            _ => self.theta[i],
        }
    }
    #[inline]
    fn coord(&self, i: usize, d: usize) -> f64 {
        let v = self.raw(i, d);
        // As `f64::clamp` (the value is finite).
        if v < self.lo[d] {
            self.lo[d]
        } else if v > self.hi[d] {
            self.hi[d]
        } else {
            v
        }
    }
    #[inline]
    fn weight(&self, i: usize) -> f64 {
        self.scale.apply(self.w[i])
    }
    fn partition(&mut self, dim: usize, split: f64) -> usize {
        let n = self.x.len();
        let (x, y, t, w) = (&mut self.x[..n], &mut self.y[..n], &mut self.theta[..n], &mut self.w[..n]);
        let mut j = 0;
        for i in 0..n {
            let key = match dim {
                0 => x[i],
                1 => y[i],
                _ => t[i],
            };
            let less = key < split;
            x.swap(i, j);
            y.swap(i, j);
            t.swap(i, j);
            w.swap(i, j);
            j += usize::from(less);
        }
        j
    }
    fn stats(&self, range: std::ops::Range<usize>) -> Stats {
        let mut st = Stats::EMPTY;
        let x = &self.x[range.clone()];
        let n = x.len();
        let (y, t, w) = (&self.y[range.clone()][..n], &self.theta[range.clone()][..n], &self.w[range][..n]);
        for i in 0..n {
            st.add([x[i], y[i], t[i]], self.scale.apply(w[i]));
        }
        self.clamp_box(&mut st);
        st
    }
    fn split(&mut self, mid: usize) -> (Self, Self) {
        let (xa, xb) = std::mem::take(&mut self.x).split_at_mut(mid);
        let (ya, yb) = std::mem::take(&mut self.y).split_at_mut(mid);
        let (ta, tb) = std::mem::take(&mut self.theta).split_at_mut(mid);
        let (wa, wb) = std::mem::take(&mut self.w).split_at_mut(mid);
        let (lo, hi, scale) = (self.lo, self.hi, self.scale);
        (
            SoaSamples { x: xa, y: ya, theta: ta, w: wa, lo, hi, scale },
            SoaSamples { x: xb, y: yb, theta: tb, w: wb, lo, hi, scale },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_network_sorts_fifteen_places() {
        // The 0/1 principle: a comparator network that sorts every 0/1 input sorts every input.
        for bits in 0u32..1 << 15 {
            let mut v: [f64; 15] = std::array::from_fn(|i| f64::from((bits >> i) & 1));
            sort_15(&mut v);
            assert!(v.is_sorted(), "input {bits:015b} gave {v:?}");
        }
        // The estimate is the middle one of the evenly spaced values, for every node size up to and beyond 15.
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        for n in 1..40usize {
            let x: Vec<f64> = (0..n)
                .map(|_| {
                    state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
                    (state >> 11) as f64 / (1u64 << 53) as f64 * 10.0
                })
                .collect();
            let mut items: Vec<Item> = x.iter().map(|&v| Item { p: [v, 0.0, 0.0], w: 1.0 }).collect();
            let samples = ItemSamples { items: &mut items, scale: WeightScale::new(n as f64, n) };
            let k = n.min(MEDIAN_SAMPLE);
            let mut picked: Vec<f64> = (0..k).map(|j| x[j * n / k]).collect();
            picked.sort_by(f64::total_cmp);
            assert_eq!(median_estimate(&samples, 0), picked[k / 2], "n = {n}");
        }
    }

    #[test]
    fn bad_config_is_refused() {
        let root = PoseBox::planar(0.0, 1.0, 0.0, 1.0);
        let cfg = BeliefTreeConfig { prior_weight: 1.0, ..Default::default() };
        assert!(matches!(BeliefTree::new(cfg, root), Err(BeliefTreeError::Config { field: "prior_weight", .. })));
        let bad_box = PoseBox::planar(1.0, 0.0, 0.0, 1.0);
        assert!(matches!(BeliefTree::new(BeliefTreeConfig::default(), bad_box), Err(BeliefTreeError::BadBox(_))));
        let mut t = BeliefTree::new(BeliefTreeConfig::default(), root).unwrap();
        assert_eq!(t.rebuild(&[0.0], &[], &[0.0], &[1.0]), Err(BeliefTreeError::LengthMismatch));
    }

    #[test]
    fn in_place_build_gives_the_copying_build_and_keeps_the_samples() {
        let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
        let n = 20_000; // above the parallel threshold
        let mut state = 12345u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut x, mut y, mut t, mut w) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for i in 0..n {
            let c = if i % 3 == 0 { 2.0 } else { 7.0 };
            x.push(c + next() - 0.5 + if i % 101 == 0 { 20.0 } else { 0.0 }); // some outside the box
            y.push(c + 2.0 * next() - 1.0);
            t.push(if i % 7 == 0 { 9.0 * next() } else { next() - 0.5 }); // some to be wrapped
            w.push(match i % 53 {
                0 => f64::NAN,
                1 => -1.0,
                _ => next(),
            });
        }
        x[17] = f64::NAN;
        t[40] = f64::INFINITY;
        for smoothing in [0.0, 0.3] {
            let cfg = BeliefTreeConfig { smoothing, ..Default::default() };
            let copied = BeliefTree::build(cfg, root, &x, &y, &t, &w).unwrap();
            let (mut xi, mut yi, mut ti, mut wi) = (x.clone(), y.clone(), t.clone(), w.clone());
            let mut inplace = BeliefTree::new(cfg, root).unwrap();
            inplace.rebuild_in_place(&mut xi, &mut yi, &mut ti, &mut wi).unwrap();
            assert_eq!(copied.leaves(), inplace.leaves());
            // The parallel splits lay the tree out as the sequential recursion does.
            let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
            let serial = one.install(|| BeliefTree::build(cfg, root, &x, &y, &t, &w).unwrap());
            assert_eq!(serial.leaves(), copied.leaves());
            assert_eq!(inplace.scratch.capacity(), 0, "the in-place build needs no copy");
            // The same weighted samples, reordered (headings wrapped, invalid weights zeroed).
            let key = |x: f64, y: f64, t: f64, w: f64| (x.to_bits(), y.to_bits(), wrap_angle(t).to_bits(), w.to_bits());
            let mut a: Vec<_> = (0..n).map(|i| key(x[i], y[i], t[i], clean_weight(w[i]))).collect();
            let mut b: Vec<_> = (0..n).map(|i| key(xi[i], yi[i], ti[i], wi[i])).collect();
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b);
        }
    }
}
