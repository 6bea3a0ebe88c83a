//! Particle sets as structure-of-arrays: one array per pose component and one of log weights.
//!
//! Batched models see poses through [`Poses`] (read) and [`PosesMut`] (write): three parallel slices of equal
//! length, so per-particle loops vectorise and chunks can be handed to threads.

use mcl_geometry::Pose2;
use rayon::prelude::*;

/// Read-only view of a batch of poses: parallel slices `x`, `y`, `theta` of equal length.
#[derive(Clone, Copy, Debug)]
pub struct Poses<'a> {
    /// x positions in metres.
    pub x: &'a [f64],
    /// y positions in metres.
    pub y: &'a [f64],
    /// Headings in radians, in (−π, π].
    pub theta: &'a [f64],
}

impl<'a> Poses<'a> {
    /// A view over three slices; panics if their lengths differ (a programming error, not a data error).
    pub fn new(x: &'a [f64], y: &'a [f64], theta: &'a [f64]) -> Self {
        assert!(x.len() == y.len() && y.len() == theta.len(), "pose component slices differ in length");
        Self { x, y, theta }
    }

    /// Number of poses.
    #[inline]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the batch is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Pose `i`.
    #[inline]
    pub fn get(&self, i: usize) -> Pose2 {
        Pose2 { x: self.x[i], y: self.y[i], theta: self.theta[i] }
    }

    /// The sub-batch `range`.
    #[inline]
    pub fn slice(&self, range: std::ops::Range<usize>) -> Poses<'a> {
        Poses { x: &self.x[range.clone()], y: &self.y[range.clone()], theta: &self.theta[range] }
    }

    /// Iterates over the poses.
    pub fn iter(&self) -> impl Iterator<Item = Pose2> + '_ {
        (0..self.len()).map(|i| self.get(i))
    }
}

/// Mutable view of a batch of poses: parallel slices `x`, `y`, `theta` of equal length.
#[derive(Debug)]
pub struct PosesMut<'a> {
    /// x positions in metres.
    pub x: &'a mut [f64],
    /// y positions in metres.
    pub y: &'a mut [f64],
    /// Headings in radians; writers keep them in (−π, π].
    pub theta: &'a mut [f64],
}

impl<'a> PosesMut<'a> {
    /// A view over three slices; panics if their lengths differ (a programming error, not a data error).
    pub fn new(x: &'a mut [f64], y: &'a mut [f64], theta: &'a mut [f64]) -> Self {
        assert!(x.len() == y.len() && y.len() == theta.len(), "pose component slices differ in length");
        Self { x, y, theta }
    }

    /// Number of poses.
    #[inline]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the batch is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Pose `i`.
    #[inline]
    pub fn get(&self, i: usize) -> Pose2 {
        Pose2 { x: self.x[i], y: self.y[i], theta: self.theta[i] }
    }

    /// Overwrites pose `i`; the heading is stored as given (callers pass wrapped headings).
    #[inline]
    pub fn set(&mut self, i: usize, pose: Pose2) {
        self.x[i] = pose.x;
        self.y[i] = pose.y;
        self.theta[i] = pose.theta;
    }

    /// A read-only view of the same poses.
    #[inline]
    pub fn as_poses(&self) -> Poses<'_> {
        Poses { x: self.x, y: self.y, theta: self.theta }
    }

    /// Re-borrows the view for a shorter lifetime.
    #[inline]
    pub fn reborrow(&mut self) -> PosesMut<'_> {
        PosesMut { x: self.x, y: self.y, theta: self.theta }
    }

    /// Splits the batch in two at `mid`.
    pub fn split_at_mut(self, mid: usize) -> (PosesMut<'a>, PosesMut<'a>) {
        let (x0, x1) = self.x.split_at_mut(mid);
        let (y0, y1) = self.y.split_at_mut(mid);
        let (t0, t1) = self.theta.split_at_mut(mid);
        (PosesMut { x: x0, y: y0, theta: t0 }, PosesMut { x: x1, y: y1, theta: t1 })
    }

    /// Cuts the batch into consecutive chunks of `size` poses (the last may be shorter).
    pub fn into_chunks(self, size: usize) -> Vec<PosesMut<'a>> {
        assert!(size > 0, "chunk size must be positive");
        let mut out = Vec::with_capacity(self.len().div_ceil(size));
        let mut rest = self;
        while rest.len() > size {
            let (head, tail) = rest.split_at_mut(size);
            out.push(head);
            rest = tail;
        }
        if !rest.is_empty() {
            out.push(rest);
        }
        out
    }
}

/// A weighted particle set, structure-of-arrays, weights in log space.
///
/// Invariant: all four arrays have the same length. Log weights need not be normalised; [`ParticleSet::normalize`]
/// makes `Σ exp(log_w) = 1` by log-sum-exp.
#[derive(Clone, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ParticleSet {
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
    log_w: Vec<f64>,
}

impl ParticleSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A set of `n` particles at the origin with equal weights, to be overwritten.
    pub fn with_len(n: usize) -> Self {
        let lw = if n > 0 { -(n as f64).ln() } else { 0.0 };
        Self { x: vec![0.0; n], y: vec![0.0; n], theta: vec![0.0; n], log_w: vec![lw; n] }
    }

    /// A set from poses, with equal weights.
    pub fn from_poses(poses: &[Pose2]) -> Self {
        let mut s = Self::with_len(poses.len());
        for (i, p) in poses.iter().enumerate() {
            s.x[i] = p.x;
            s.y[i] = p.y;
            s.theta[i] = p.theta;
        }
        s
    }

    /// Number of particles.
    #[inline]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the set is empty.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Resizes to `n` particles (new ones at the origin with log weight −∞) keeping existing ones.
    pub fn resize(&mut self, n: usize) {
        self.x.resize(n, 0.0);
        self.y.resize(n, 0.0);
        self.theta.resize(n, 0.0);
        self.log_w.resize(n, f64::NEG_INFINITY);
    }

    /// Removes every particle, keeping the allocations.
    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.theta.clear();
        self.log_w.clear();
    }

    /// Appends one particle.
    pub fn push(&mut self, pose: Pose2, log_w: f64) {
        self.x.push(pose.x);
        self.y.push(pose.y);
        self.theta.push(pose.theta);
        self.log_w.push(log_w);
    }

    /// Pose of particle `i`.
    #[inline]
    pub fn pose(&self, i: usize) -> Pose2 {
        Pose2 { x: self.x[i], y: self.y[i], theta: self.theta[i] }
    }

    /// Overwrites pose `i`.
    #[inline]
    pub fn set_pose(&mut self, i: usize, pose: Pose2) {
        self.x[i] = pose.x;
        self.y[i] = pose.y;
        self.theta[i] = pose.theta;
    }

    /// Read-only view of all poses.
    #[inline]
    pub fn poses(&self) -> Poses<'_> {
        Poses { x: &self.x, y: &self.y, theta: &self.theta }
    }

    /// Mutable view of all poses.
    #[inline]
    pub fn poses_mut(&mut self) -> PosesMut<'_> {
        PosesMut { x: &mut self.x, y: &mut self.y, theta: &mut self.theta }
    }

    /// Mutable views of the poses and the log weights at once.
    #[inline]
    pub fn parts_mut(&mut self) -> (PosesMut<'_>, &mut [f64]) {
        (PosesMut { x: &mut self.x, y: &mut self.y, theta: &mut self.theta }, &mut self.log_w)
    }

    /// The log weights.
    #[inline]
    pub fn log_weights(&self) -> &[f64] {
        &self.log_w
    }

    /// The log weights, mutable.
    #[inline]
    pub fn log_weights_mut(&mut self) -> &mut [f64] {
        &mut self.log_w
    }

    /// Normalises the weights so they sum to one, by log-sum-exp, and returns the log of the sum before
    /// normalising. NaN weights count as −∞. If no weight is finite the weights become uniform and the returned
    /// value is −∞ (the caller decides what that means).
    pub fn normalize(&mut self) -> f64 {
        let lse = log_sum_exp(&self.log_w);
        if lse.is_finite() {
            for w in &mut self.log_w {
                *w = if w.is_nan() { f64::NEG_INFINITY } else { *w - lse };
            }
        } else {
            self.set_uniform_weights();
        }
        lse
    }

    /// Sets every weight to 1/n.
    pub fn set_uniform_weights(&mut self) {
        let n = self.len();
        if n > 0 {
            let lw = -(n as f64).ln();
            // Filling is bound by memory bandwidth; only a large set gains from the pool's workers, and a small
            // one would pay more for handing them the work than the fill costs.
            if crate::pipeline::sequential(n) {
                self.log_w.fill(lw);
            } else {
                self.log_w.par_chunks_mut(crate::rng::CHUNK).for_each(|c| c.fill(lw));
            }
        }
    }

    /// The normalised linear weights, written into `out` (resized to the set's length).
    pub fn weights_into(&self, out: &mut Vec<f64>) {
        out.clear();
        let lse = log_sum_exp(&self.log_w);
        if lse.is_finite() {
            out.extend(self.log_w.iter().map(|&w| if w.is_nan() { 0.0 } else { (w - lse).exp() }));
        } else {
            let n = self.len().max(1) as f64;
            out.extend(self.log_w.iter().map(|_| 1.0 / n));
        }
    }

    /// The effective sample size `1 / Σ wᵢ²` of the normalised weights (between 1 and n).
    pub fn effective_sample_size(&self) -> f64 {
        effective_sample_size(&self.log_w)
    }

    /// Shortens the set to `n` particles (no-op if it is not longer), keeping the allocations.
    pub fn truncate(&mut self, n: usize) {
        self.x.truncate(n);
        self.y.truncate(n);
        self.theta.truncate(n);
        self.log_w.truncate(n);
    }

    /// Reserves room for at least `additional` more particles.
    pub fn reserve(&mut self, additional: usize) {
        self.x.reserve(additional);
        self.y.reserve(additional);
        self.theta.reserve(additional);
        self.log_w.reserve(additional);
    }

    /// Swaps particles `i` and `j` (pose and weight).
    #[inline]
    pub fn swap(&mut self, i: usize, j: usize) {
        self.x.swap(i, j);
        self.y.swap(i, j);
        self.theta.swap(i, j);
        self.log_w.swap(i, j);
    }

    /// Copies the pose of particle `from` onto particle `to` (weights untouched).
    #[inline]
    pub fn copy_pose(&mut self, from: usize, to: usize) {
        self.x[to] = self.x[from];
        self.y[to] = self.y[from];
        self.theta[to] = self.theta[from];
    }

    /// Mutable access to the four arrays at once: `(x, y, theta, log_w)`, for parallel loops that zip chunks.
    #[inline]
    pub fn arrays_mut(&mut self) -> (&mut [f64], &mut [f64], &mut [f64], &mut [f64]) {
        (&mut self.x, &mut self.y, &mut self.theta, &mut self.log_w)
    }

    /// Bytes of heap memory held by the set.
    pub fn memory_bytes(&self) -> usize {
        (self.x.capacity() + self.y.capacity() + self.theta.capacity() + self.log_w.capacity())
            * std::mem::size_of::<f64>()
    }
}

/// `log Σ exp(vᵢ)`, stable for large and small values; NaN entries count as −∞; −∞ for an empty or all −∞ input.
pub fn log_sum_exp(values: &[f64]) -> f64 {
    let max = values.iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max);
    if max == f64::INFINITY {
        return f64::INFINITY;
    }
    if max == f64::NEG_INFINITY {
        return f64::NEG_INFINITY;
    }
    let s: f64 = values.iter().filter(|v| !v.is_nan()).map(|&v| (v - max).exp()).sum();
    max + s.ln()
}

/// Effective sample size `(Σ wᵢ)² / Σ wᵢ²` of weights given in log space (1 when at most one weight is non-zero,
/// n for equal weights; 0 for an empty set or when no weight is finite).
pub fn effective_sample_size(log_w: &[f64]) -> f64 {
    let max = log_w.iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return 0.0;
    }
    let (mut s1, mut s2) = (0.0, 0.0);
    for &v in log_w {
        if !v.is_nan() {
            let w = (v - max).exp();
            s1 += w;
            s2 += w * w;
        }
    }
    s1 * s1 / s2
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalize_by_log_sum_exp_handles_extreme_values() {
        let mut s = ParticleSet::with_len(3);
        s.log_weights_mut().copy_from_slice(&[-1000.0, -1001.0, f64::NAN]);
        let lse = s.normalize();
        assert!((lse - (-1000.0 + (1.0 + (-1.0f64).exp()).ln())).abs() < 1e-12);
        let mut w = Vec::new();
        s.weights_into(&mut w);
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(w[2], 0.0);
    }

    #[test]
    fn all_minus_infinity_becomes_uniform() {
        let mut s = ParticleSet::with_len(4);
        s.log_weights_mut().fill(f64::NEG_INFINITY);
        assert_eq!(s.normalize(), f64::NEG_INFINITY);
        assert!(s.log_weights().iter().all(|&w| (w - (0.25f64).ln()).abs() < 1e-12));
    }

    #[test]
    fn effective_sample_size_bounds() {
        assert!((effective_sample_size(&[0.0; 10]) - 10.0).abs() < 1e-9);
        assert!((effective_sample_size(&[0.0, f64::NEG_INFINITY, f64::NEG_INFINITY]) - 1.0).abs() < 1e-12);
        assert_eq!(effective_sample_size(&[]), 0.0);
    }

    #[test]
    fn chunks_cover_every_pose() {
        let mut s = ParticleSet::with_len(10);
        let chunks = s.poses_mut().into_chunks(4);
        assert_eq!(chunks.iter().map(|c| c.len()).collect::<Vec<_>>(), vec![4, 4, 2]);
    }
}
