//! Mass trees: the kd-trees over poses of the learned samplers (the article's §5), "whose depth follows the
//! probability mass".
//!
//! A tree is grown from weighted training poses inside a root box. A node is split while it carries more than
//! [`MassTreeConfig::mass_threshold`] of the tree's data mass, holds at least [`MassTreeConfig::min_split_count`]
//! poses and is less than [`MassTreeConfig::max_depth`] deep. It is split across its longest side (θ counted as
//! [`MassTreeConfig::theta_scale`] metres per radian), at the side's midpoint or at the median pose along it
//! ([`SplitRule`]). Likely regions therefore get small leaves and unlikely ones stay coarse.
//!
//! # Leaf probabilities (the Dirichlet prior of the article's §6 opening)
//!
//! The weights are rescaled to sum to the Kish effective sample size `n = (Σw)² / Σw²` (the number of poses when
//! all weights are equal), so a pseudo-count `α` ([`DirichletPrior::pseudo_count`]) is measured in poses. With
//! `W_l` the rescaled data mass of leaf `l`, `V_l` its volume and `L` the number of leaves, the posterior-mean
//! leaf probabilities are
//!
//! ```text
//! P_l = (W_l + α_l) / (n + α),    α_l = α · V_l / V_root  (PriorSpread::Volume)   or   α / L  (PriorSpread::PerLeaf),
//! ```
//!
//! so every leaf has a non-zero probability and dual samples stay possible everywhere, which kidnap recovery needs.
//! Sampling descends from the root by weighted coin flips (the probability of each child given its parent) and
//! draws uniformly inside the leaf; the density it draws from is exactly `q(x) = P_l / V_l` for the leaf holding
//! `x`, which is what `log_density` returns (computed from the same stored coin probabilities, so the two agree to
//! the last bit).
//!
//! When a free-space set is given ([`crate::support::FreeSpace`], `Volume` spread only), the prior's volume is the
//! free space rather than the root box: `q(x) = W_l / ((n + α) V_l) + α / (n + α) · u(x)` with `u` uniform over
//! the free space. That is the same Dirichlet posterior with the pseudo-count spread over free volume; it is sampled
//! as a two-component mixture, and its density stays exact.
//!
//! # Storage
//!
//! Nodes are 12 bytes in preorder (the left child follows its parent): the split value (`f32`), the smaller of the
//! two child probabilities (`f32`, so that a tiny probability keeps its relative precision), and a link word holding
//! the split dimension, which child the probability belongs to, and the right child's index. A leaf is one node,
//! so a tree of `L` leaves takes `(2L − 1) · 12` bytes.

use crate::belief::sample_in_box;
use crate::support::FreeSpace;
use mcl_geometry::PoseBox;
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Where a node is split along its longest side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum SplitRule {
    /// At the midpoint of the side (regular bisection; the tree is a quadtree-like subdivision).
    Midpoint,
    /// At the median training pose along the side (the midpoint when the median sits on the node's faces).
    Median,
}

/// How the Dirichlet prior's pseudo-count is spread over the leaves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PriorSpread {
    /// In proportion to leaf volume: the prior is uniform over the root box (or the free space, if given).
    Volume,
    /// Equally per leaf: small (likely) leaves get more prior density than coarse ones.
    PerLeaf,
}

/// The Dirichlet prior on leaf probabilities (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirichletPrior {
    /// `α`: total pseudo-count, in effective training poses; must be positive.
    pub pseudo_count: f64,
    /// How `α` is spread over the leaves.
    pub spread: PriorSpread,
}

impl Default for DirichletPrior {
    fn default() -> Self {
        Self { pseudo_count: 1.0, spread: PriorSpread::Volume }
    }
}

/// How a mass tree is grown.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MassTreeConfig {
    /// A node carrying more than this fraction of the tree's data mass is split (in (0, 1]).
    pub mass_threshold: f64,
    /// A node is split only if it holds at least this many training poses (≥ 1).
    pub min_split_count: u32,
    /// Maximum depth of a leaf (the root has depth 0), at most 64.
    pub max_depth: u8,
    /// Where splits go.
    pub split: SplitRule,
    /// Metres that one radian of heading counts as when choosing the longest side.
    pub theta_scale: f64,
}

impl Default for MassTreeConfig {
    fn default() -> Self {
        Self { mass_threshold: 0.002, min_split_count: 10, max_depth: 40, split: SplitRule::Midpoint, theta_scale: 1.0 }
    }
}

/// A configuration field out of range.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("{field} = {value} is out of range ({expected})")]
pub struct ConfigError {
    /// The offending field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What was expected.
    pub expected: &'static str,
}

impl MassTreeConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, value: f64, expected| Err(ConfigError { field, value, expected });
        if !(self.mass_threshold > 0.0 && self.mass_threshold <= 1.0) {
            return bad("tree.mass_threshold", self.mass_threshold, "in (0, 1]");
        }
        if self.min_split_count == 0 {
            return bad("tree.min_split_count", 0.0, ">= 1");
        }
        if self.max_depth > 64 {
            return bad("tree.max_depth", f64::from(self.max_depth), "<= 64");
        }
        if !(self.theta_scale.is_finite() && self.theta_scale > 0.0) {
            return bad("tree.theta_scale", self.theta_scale, "finite and > 0");
        }
        Ok(())
    }
}

impl DirichletPrior {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(self.pseudo_count.is_finite() && self.pseudo_count > 0.0) {
            return Err(ConfigError {
                field: "prior.pseudo_count",
                value: self.pseudo_count,
                expected: "finite and > 0",
            });
        }
        Ok(())
    }
}

const DIM_MASK: u32 = 0b11;
const LEAF: u32 = 3;
const P_IS_RIGHT: u32 = 0b100;
const SHIFT: u32 = 3;
/// Largest number of nodes in one tree (the right-child index has 29 bits).
pub(crate) const MAX_TREE_NODES: usize = 1 << 29;

/// One node; see the module documentation for the encoding.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct MNode {
    split: f32,
    p: f32,
    link: u32,
}

impl MNode {
    const LEAF: MNode = MNode { split: 0.0, p: 0.0, link: LEAF };

    #[inline]
    fn is_leaf(&self) -> bool {
        self.link & DIM_MASK == LEAF
    }
    #[inline]
    fn dim(&self) -> usize {
        (self.link & DIM_MASK) as usize
    }
    #[inline]
    fn right(&self) -> usize {
        (self.link >> SHIFT) as usize
    }
    /// Probability of the left child given this node.
    #[inline]
    fn p_left(&self) -> f64 {
        if self.link & P_IS_RIGHT != 0 { 1.0 - f64::from(self.p) } else { f64::from(self.p) }
    }
}

/// A training pose (θ wrapped, inside the root box) and its weight.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Item {
    pub p: [f64; 3],
    pub w: f64,
}

/// A grown tree before it is placed in an arena.
#[derive(Debug)]
pub(crate) struct GrownTree {
    pub nodes: Vec<MNode>,
    /// Kish effective sample size of the training poses.
    pub n_eff: f64,
    /// Probability of the separate free-space prior component (0 without a free-space set).
    pub prior_frac: f64,
}

/// Grows a tree from `items` (weights positive and finite, at least one item; reordered in place).
pub(crate) fn grow_tree(
    items: &mut [Item],
    root: &PoseBox,
    cfg: &MassTreeConfig,
    prior: &DirichletPrior,
    separate_prior: bool,
) -> GrownTree {
    let (sw, sw2) = items.iter().fold((0.0, 0.0), |(a, b), it| (a + it.w, b + it.w * it.w));
    let n_eff = if sw2 > 0.0 { sw * sw / sw2 } else { 0.0 };
    let scale = if sw > 0.0 { n_eff / sw } else { 0.0 };
    items.iter_mut().for_each(|it| it.w *= scale);
    let mut g = Grower {
        cfg,
        threshold: cfg.mass_threshold * n_eff,
        scale: [1.0, 1.0, cfg.theta_scale],
        nodes: Vec::new(),
        mass: Vec::new(),
    };
    g.grow(items, *root, 0);
    let Grower { mut nodes, mut mass, .. } = g;
    // Leaf masses with the prior, then subtree masses bottom-up (children follow their parent in preorder).
    let alpha = prior.pseudo_count;
    let n_leaves = nodes.iter().filter(|n| n.is_leaf()).count() as f64;
    let root_volume = root.volume();
    if !separate_prior {
        // Leaf volumes: one pass down the tree with boxes.
        let mut stack = vec![(0usize, *root)];
        while let Some((i, bx)) = stack.pop() {
            let n = nodes[i];
            if n.is_leaf() {
                mass[i] += match prior.spread {
                    PriorSpread::Volume => alpha * bx.volume() / root_volume,
                    PriorSpread::PerLeaf => alpha / n_leaves,
                };
                continue;
            }
            let (bl, br) = split_box(&bx, n.dim(), f64::from(n.split));
            stack.push((i + 1, bl));
            stack.push((n.right(), br));
        }
    }
    for i in (0..nodes.len()).rev() {
        let n = nodes[i];
        if n.is_leaf() {
            continue;
        }
        let (ml, mr) = (mass[i + 1], mass[n.right()]);
        let total = ml + mr;
        mass[i] = total;
        let pl = if total > 0.0 { ml / total } else { 0.5 };
        let (small, flag) = if pl <= 0.5 { (pl, 0) } else { (mr / total, P_IS_RIGHT) };
        // A positive probability must stay positive in f32 (every leaf reachable, as the prior promises).
        let mut p = small as f32;
        if small > 0.0 && p == 0.0 {
            p = f32::MIN_POSITIVE;
        }
        nodes[i].p = p;
        nodes[i].link = (nodes[i].link & !P_IS_RIGHT) | flag;
    }
    let prior_frac = if separate_prior { alpha / (n_eff + alpha) } else { 0.0 };
    GrownTree { nodes, n_eff, prior_frac }
}

struct Grower<'a> {
    cfg: &'a MassTreeConfig,
    threshold: f64,
    scale: [f64; 3],
    nodes: Vec<MNode>,
    /// Data mass per node (leaves: later plus the prior).
    mass: Vec<f64>,
}

impl Grower<'_> {
    fn grow(&mut self, items: &mut [Item], bx: PoseBox, depth: u8) {
        let idx = self.nodes.len();
        let m: f64 = items.iter().map(|it| it.w).sum();
        self.nodes.push(MNode::LEAF);
        self.mass.push(m);
        let cfg = self.cfg;
        if !(m > self.threshold && items.len() >= cfg.min_split_count as usize && depth < cfg.max_depth)
            || self.nodes.len() + 2 > MAX_TREE_NODES
        {
            return;
        }
        let mut dim = 0;
        let mut best = 0.0;
        for d in 0..3 {
            let side = (bx.max[d] - bx.min[d]) * self.scale[d];
            if side > best {
                best = side;
                dim = d;
            }
        }
        let mid = 0.5 * (bx.min[dim] + bx.max[dim]);
        let split = match cfg.split {
            SplitRule::Midpoint => mid,
            SplitRule::Median => {
                let k = items.len() / 2;
                let (_, it, _) = items.select_nth_unstable_by(k, |a, b| a.p[dim].total_cmp(&b.p[dim]));
                let med = it.p[dim];
                if med > bx.min[dim] && med < bx.max[dim] { med } else { mid }
            }
        };
        // Splits are stored as f32: round first, so that training, sampling and queries use the same value.
        let s32 = split as f32;
        let s = f64::from(s32);
        if !(s > bx.min[dim] && s < bx.max[dim] && s32.is_finite()) {
            return; // the box is too thin to split in f32
        }
        let cut = partition(items, dim, s);
        let (bl, br) = split_box(&bx, dim, s);
        let (li, ri) = items.split_at_mut(cut);
        self.grow(li, bl, depth + 1);
        let right = self.nodes.len();
        self.grow(ri, br, depth + 1);
        self.nodes[idx] = MNode { split: s32, p: 0.5, link: ((right as u32) << SHIFT) | dim as u32 };
    }
}

/// Reorders `items` so that those with `p[dim] < split` come first; returns their number.
fn partition(items: &mut [Item], dim: usize, split: f64) -> usize {
    let mut j = 0;
    for i in 0..items.len() {
        let less = items[i].p[dim] < split;
        items.swap(i, j);
        j += usize::from(less);
    }
    j
}

#[inline]
fn split_box(bx: &PoseBox, dim: usize, s: f64) -> (PoseBox, PoseBox) {
    let (mut l, mut r) = (*bx, *bx);
    l.max[dim] = s;
    r.min[dim] = s;
    (l, r)
}

/// Checks a deserialised tree: links in range and pointing forward (so descents terminate), probabilities in
/// [0, 1], splits strictly inside their node's box (so every leaf has a positive volume).
pub(crate) fn validate_tree(nodes: &[MNode], root: &PoseBox) -> Result<(), &'static str> {
    if nodes.is_empty() {
        return Err("empty tree");
    }
    let mut seen = 0usize;
    let mut stack = vec![(0usize, *root)];
    while let Some((i, bx)) = stack.pop() {
        seen += 1;
        if seen > nodes.len() {
            return Err("tree nodes are shared or cyclic");
        }
        let n = nodes[i];
        if n.is_leaf() {
            if n.link != LEAF {
                return Err("leaf with a link");
            }
            continue;
        }
        let r = n.right();
        if i + 1 >= nodes.len() || r <= i + 1 || r >= nodes.len() {
            return Err("child index out of range");
        }
        if !(n.p >= 0.0 && n.p <= 0.5) {
            return Err("branch probability out of range");
        }
        let s = f64::from(n.split);
        let d = n.dim();
        if !(s > bx.min[d] && s < bx.max[d]) {
            return Err("split outside its node");
        }
        let (bl, br) = split_box(&bx, d, s);
        stack.push((i + 1, bl));
        stack.push((r, br));
    }
    if seen != nodes.len() {
        return Err("unreachable tree nodes");
    }
    Ok(())
}

/// A tree inside an arena, with what it needs to sample and evaluate its density.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TreeView<'a> {
    pub nodes: &'a [MNode],
    pub root: &'a PoseBox,
    pub prior_frac: f64,
    pub support: Option<&'a FreeSpace>,
}

/// The uniform density over the free space × headings (or over the root box without a free-space set) at `p`.
#[inline]
pub(crate) fn uniform_density(root: &PoseBox, support: Option<&FreeSpace>, p: [f64; 3]) -> f64 {
    match support {
        Some(s) => {
            if p[2] >= root.min[2] && p[2] <= root.max[2] && s.contains(p[0], p[1]) {
                1.0 / (s.area() * (root.max[2] - root.min[2]))
            } else {
                0.0
            }
        }
        None => {
            if root.contains(p) {
                1.0 / root.volume()
            } else {
                0.0
            }
        }
    }
}

/// A draw from the uniform density of [`uniform_density`].
pub(crate) fn uniform_sample<R: Rng + ?Sized>(root: &PoseBox, support: Option<&FreeSpace>, rng: &mut R) -> [f64; 3] {
    match support {
        Some(s) => {
            let [x, y] = s.sample(rng);
            let t = root.min[2] + rng.random::<f64>() * (root.max[2] - root.min[2]);
            [x, y, t]
        }
        None => sample_in_box(root, rng),
    }
}

impl TreeView<'_> {
    /// The density `q(x)` of the module documentation at `p` (θ already wrapped).
    pub fn density(&self, p: [f64; 3]) -> f64 {
        let tree = if self.root.contains(p) {
            let mut bx = *self.root;
            let mut prob = 1.0;
            let mut i = 0usize;
            loop {
                let n = self.nodes[i];
                if n.is_leaf() {
                    break;
                }
                let d = n.dim();
                let s = f64::from(n.split);
                let pl = n.p_left();
                if p[d] < s {
                    prob *= pl;
                    bx.max[d] = s;
                    i += 1;
                } else {
                    prob *= 1.0 - pl;
                    bx.min[d] = s;
                    i = n.right();
                }
            }
            prob / bx.volume()
        } else {
            0.0
        };
        if self.prior_frac > 0.0 {
            (1.0 - self.prior_frac) * tree + self.prior_frac * uniform_density(self.root, self.support, p)
        } else {
            tree
        }
    }

    /// A draw from `q`.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> [f64; 3] {
        if self.prior_frac > 0.0 && rng.random::<f64>() < self.prior_frac {
            return uniform_sample(self.root, self.support, rng);
        }
        let mut bx = *self.root;
        let mut i = 0usize;
        loop {
            let n = self.nodes[i];
            if n.is_leaf() {
                break;
            }
            let d = n.dim();
            let s = f64::from(n.split);
            if rng.random::<f64>() < n.p_left() {
                bx.max[d] = s;
                i += 1;
            } else {
                bx.min[d] = s;
                i = n.right();
            }
        }
        sample_in_box(&bx, rng)
    }

    /// Every leaf with its box and probability (the tree's own, without the separate prior component).
    pub fn leaves(&self) -> Vec<MassLeaf> {
        let mut out = Vec::new();
        let mut stack = vec![(0usize, *self.root, 1.0f64)];
        while let Some((i, bx, prob)) = stack.pop() {
            let n = self.nodes[i];
            if n.is_leaf() {
                out.push(MassLeaf {
                    bounds: bx,
                    probability: prob,
                    density: (1.0 - self.prior_frac) * prob / bx.volume(),
                });
                continue;
            }
            let pl = n.p_left();
            let (bl, br) = split_box(&bx, n.dim(), f64::from(n.split));
            stack.push((n.right(), br, prob * (1.0 - pl)));
            stack.push((i + 1, bl, prob * pl));
        }
        out
    }
}

/// Number of leaves of a tree.
pub(crate) fn leaf_count(nodes: &[MNode]) -> usize {
    nodes.iter().filter(|n| n.is_leaf()).count()
}

/// One leaf of a learned tree, as reported for inspection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassLeaf {
    /// The leaf's box.
    pub bounds: PoseBox,
    /// `P_l`: the probability that a draw from the tree (not from the separate free-space prior) lands here.
    pub probability: f64,
    /// The tree's share of the sampler density inside the leaf, `(1 − π₀) · P_l / V_l`, where `π₀` is the weight of
    /// the separate free-space prior (0 without a free-space set).
    pub density: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn items(n: usize, seed: u64) -> Vec<Item> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let g: f64 = (0..4).map(|_| rng.random::<f64>()).sum::<f64>() / 4.0;
                Item { p: [10.0 * g, 5.0 * rng.random::<f64>(), 6.0 * rng.random::<f64>() - 3.0], w: rng.random() }
            })
            .collect()
    }

    #[test]
    fn leaves_partition_the_box_and_probabilities_sum_to_one() {
        let root = PoseBox::planar(0.0, 10.0, 0.0, 5.0);
        for split in [SplitRule::Midpoint, SplitRule::Median] {
            for spread in [PriorSpread::Volume, PriorSpread::PerLeaf] {
                let cfg = MassTreeConfig { split, min_split_count: 1, mass_threshold: 0.01, ..Default::default() };
                let prior = DirichletPrior { pseudo_count: 2.0, spread };
                let mut it = items(3000, 1);
                let t = grow_tree(&mut it, &root, &cfg, &prior, false);
                validate_tree(&t.nodes, &root).unwrap();
                let view = TreeView { nodes: &t.nodes, root: &root, prior_frac: t.prior_frac, support: None };
                let leaves = view.leaves();
                let p: f64 = leaves.iter().map(|l| l.probability).sum();
                let v: f64 = leaves.iter().map(|l| l.bounds.volume()).sum();
                assert!((p - 1.0).abs() < 1e-9 && (v / root.volume() - 1.0).abs() < 1e-9);
                assert!(leaves.iter().all(|l| l.probability > 0.0));
                // Mass-following depth (no count limit here): no leaf carries more than the threshold plus its prior.
                let bound = cfg.mass_threshold + prior.pseudo_count / t.n_eff;
                let big = leaves.iter().filter(|l| l.probability > bound * 1.01).count();
                assert_eq!(big, 0, "{split:?} {spread:?}");
            }
        }
    }

    #[test]
    fn corrupt_trees_are_refused() {
        let root = PoseBox::planar(0.0, 10.0, 0.0, 5.0);
        let mut it = items(500, 2);
        let t = grow_tree(&mut it, &root, &MassTreeConfig::default(), &DirichletPrior::default(), false);
        let mut bad = t.nodes.clone();
        bad[0].link = (1 << SHIFT) | (bad[0].link & 0b111); // right child == left child
        assert!(validate_tree(&bad, &root).is_err());
        let mut bad = t.nodes.clone();
        bad[0].split = 1e9;
        assert!(validate_tree(&bad, &root).is_err());
        let mut bad = t.nodes.clone();
        bad[0].p = 0.75;
        assert!(validate_tree(&bad, &root).is_err());
        assert!(validate_tree(&[], &root).is_err());
    }
}
