//! The parts a filter step is made of, each usable alone: propagate (sample the motion model), draw from a
//! proposal, reweight (add sensor log-likelihoods), normalise, and drop the samples a correction zeroed.
//! Resampling is in [`crate::resample`](mod@crate::resample), KLD's particle bound in [`crate::kld`].
//!
//! Every per-particle loop runs in parallel with rayon over chunks of [`CHUNK`] particles; chunk `k` draws from
//! its own stream (the master generator advanced by `k` jumps, [`crate::rng`]), and reductions are computed per
//! chunk and combined in chunk order. Results are therefore bit-identical for any number of threads.
//!
//! The costly loops (motion sampling, the correction, dual draws) hand rayon one chunk per task rather than letting
//! it cut the range into a few long runs: on a machine shared with other processes a worker that is descheduled
//! then holds back at most one chunk, which the other workers cannot steal, instead of a quarter of the set. A task
//! costs well under a microsecond, against tens of microseconds for a chunk of such a loop.
//!
//! The cheap loops (a few nanoseconds per weight: maxima, exponentials, normalisation) run on the calling thread
//! when the set has at most [`SEQUENTIAL_SLOTS`] particles: handing them to the pool's workers would cost more than
//! the loop. They go over the same chunks in the same order either way, so the results do not change.

use crate::model::{MotionModel, Proposal, SensorModel};
use crate::particles::{Poses, PosesMut};
use crate::rng::{CHUNK, Rng, fill_chunk_streams};
use rayon::prelude::*;

/// Sets of at most this many particles run the cheap per-weight loops, and the resampling, on the calling thread.
pub(crate) const SEQUENTIAL_SLOTS: usize = 4 * CHUNK;

/// Whether a cheap loop over `n` items stays on the calling thread ([`SEQUENTIAL_SLOTS`]).
#[inline]
pub(crate) fn sequential(n: usize) -> bool {
    n <= SEQUENTIAL_SLOTS
}

/// `f` of every chunk of [`CHUNK`] values, in chunk order, into `out`; in parallel for large inputs.
pub(crate) fn map_chunks<T, F>(values: &[f64], f: F, out: &mut Vec<T>)
where
    T: Send,
    F: Fn(&[f64]) -> T + Sync + Send,
{
    if sequential(values.len()) {
        out.clear();
        out.extend(values.chunks(CHUNK).map(f));
    } else {
        values.par_chunks(CHUNK).map(f).collect_into_vec(out);
    }
}

/// [`map_chunks`] over mutable chunks.
pub(crate) fn map_chunks_mut<T, F>(values: &mut [f64], f: F, out: &mut Vec<T>)
where
    T: Send,
    F: Fn(&mut [f64]) -> T + Sync + Send,
{
    if sequential(values.len()) {
        out.clear();
        out.extend(values.chunks_mut(CHUNK).map(f));
    } else {
        values.par_chunks_mut(CHUNK).map(f).collect_into_vec(out);
    }
}

/// `f` on every chunk of [`CHUNK`] values; in parallel for large inputs.
pub(crate) fn for_chunks_mut<F>(values: &mut [f64], f: F)
where
    F: Fn(&mut [f64]) + Sync + Send,
{
    if sequential(values.len()) {
        values.chunks_mut(CHUNK).for_each(f);
    } else {
        values.par_chunks_mut(CHUNK).for_each(f);
    }
}

/// Reusable scratch of the parallel loops: the per-chunk random streams and per-chunk partial results. Its size is
/// one entry per chunk of [`CHUNK`] particles (under 0.2 bytes per particle).
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    streams: Vec<Rng>,
    partials: Vec<Partial>,
    pub(crate) resample: crate::resample::ResampleScratch,
}

#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Partial {
    max: f64,
    sum: f64,
    sum2: f64,
    alive: usize,
    invalid: usize,
    zero: usize,
}

impl Workspace {
    /// An empty workspace.
    pub fn new() -> Self {
        Self::default()
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.streams.capacity() * std::mem::size_of::<Rng>()
            + self.partials.capacity() * std::mem::size_of::<Partial>()
            + self.resample.memory_bytes()
    }

    /// Refills the streams: one per chunk of `n` items, drawn from `master` (which ends advanced past them).
    pub(crate) fn fill_streams(&mut self, master: &mut Rng, n: usize) {
        fill_chunk_streams(master, n, &mut self.streams);
    }

    /// The first streams, enough for `n` items. A filter step fills the streams once and lets its passes continue
    /// them in a fixed order, so chunk `k` of every pass draws from stream `k` after the earlier passes.
    pub(crate) fn streams(&mut self, n: usize) -> &mut [Rng] {
        let k = n.div_ceil(CHUNK).max(1).min(self.streams.len());
        &mut self.streams[..k]
    }
}

/// Runs `f(chunk_index, poses, log_w, rng)` over consecutive chunks of [`CHUNK`] particles in parallel, chunk `k`
/// with stream `k` of `streams`.
pub(crate) fn for_each_chunk<F>(poses: PosesMut<'_>, log_w: &mut [f64], streams: &mut [Rng], f: F)
where
    F: Fn(usize, PosesMut<'_>, &mut [f64], &mut Rng) + Sync,
{
    // A slice of `()` takes no memory, so the plain form is the one with an empty per-item slot.
    let mut none = vec![(); log_w.len()];
    for_each_chunk_aux(poses, log_w, &mut none, streams, |k, poses, w, _, rng| f(k, poses, w, rng));
}

/// [`for_each_chunk`] with one more per-item slice `aux` (same length as the poses), chunked alike.
pub(crate) fn for_each_chunk_aux<T, F>(poses: PosesMut<'_>, log_w: &mut [f64], aux: &mut [T], streams: &mut [Rng], f: F)
where
    T: Send,
    F: Fn(usize, PosesMut<'_>, &mut [f64], &mut [T], &mut Rng) + Sync,
{
    let PosesMut { x, y, theta } = poses;
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(theta.par_chunks_mut(CHUNK))
        .zip(log_w.par_chunks_mut(CHUNK))
        .zip(aux.par_chunks_mut(CHUNK))
        .zip(streams.par_iter_mut())
        .enumerate()
        .with_max_len(1)
        .for_each(|(k, (((((x, y), theta), w), a), rng))| f(k, PosesMut { x, y, theta }, w, a, rng));
}

/// Replaces every pose `x` by a sample `x′ ~ p(x′ | x, a)` (Table 1, second line), in parallel chunks with fresh
/// streams from `master`.
pub fn propagate<M: MotionModel>(
    motion: &M,
    action: &M::Action,
    poses: PosesMut<'_>,
    master: &mut Rng,
    ws: &mut Workspace,
) {
    ws.fill_streams(master, poses.len());
    let n = poses.len();
    propagate_with(motion, action, poses, ws.streams(n));
}

pub(crate) fn propagate_with<M: MotionModel>(motion: &M, action: &M::Action, poses: PosesMut<'_>, streams: &mut [Rng]) {
    let PosesMut { x, y, theta } = poses;
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(theta.par_chunks_mut(CHUNK))
        .zip(streams.par_iter_mut())
        .with_max_len(1)
        .for_each(|(((x, y), theta), rng)| motion.sample(action, PosesMut { x, y, theta }, rng));
}

/// Overwrites every pose by a draw from `proposal`, in parallel chunks with fresh streams from `master`.
pub fn draw_from<P: Proposal + ?Sized>(proposal: &P, poses: PosesMut<'_>, master: &mut Rng, ws: &mut Workspace) {
    ws.fill_streams(master, poses.len());
    let n = poses.len();
    draw_from_with(proposal, poses, ws.streams(n));
}

pub(crate) fn draw_from_with<P: Proposal + ?Sized>(proposal: &P, poses: PosesMut<'_>, streams: &mut [Rng]) {
    let PosesMut { x, y, theta } = poses;
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(theta.par_chunks_mut(CHUNK))
        .zip(streams.par_iter_mut())
        .for_each(|(((x, y), theta), rng)| {
            for i in 0..x.len() {
                let p = proposal.sample(rng);
                x[i] = p.x;
                y[i] = p.y;
                theta[i] = p.theta;
            }
        });
}

/// The largest value (NaN ignored), per chunk in parallel.
fn max_par(values: &[f64], ws: &mut Workspace) -> f64 {
    let chunk_max = |c: &[f64]| Partial {
        max: c.iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max),
        ..Default::default()
    };
    map_chunks(values, chunk_max, &mut ws.partials);
    ws.partials.iter().map(|p| p.max).fold(f64::NEG_INFINITY, f64::max)
}

/// `log Σ exp(log_wᵢ)` and the effective sample size of a set of log weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// `log Σ exp(log_wᵢ)` (NaN counts as −∞); −∞ when no weight is finite, +∞ when one is +∞.
    pub log_sum: f64,
    /// Effective sample size `(Σ wᵢ)² / Σ wᵢ²`; 0 when no weight is finite.
    pub ess: f64,
}

/// [`Summary`] of log weights: one pass for the maximum, one exponential per weight, chunk sums combined in chunk
/// order.
pub fn summarize(log_w: &[f64], ws: &mut Workspace) -> Summary {
    let max = max_par(log_w, ws);
    if !max.is_finite() {
        return Summary { log_sum: max, ess: 0.0 };
    }
    let chunk_sums = |c: &[f64]| {
        let (mut s1, mut s2) = (0.0, 0.0);
        for &v in c {
            if !v.is_nan() {
                let e = (v - max).exp();
                s1 += e;
                s2 += e * e;
            }
        }
        Partial { sum: s1, sum2: s2, ..Default::default() }
    };
    map_chunks(log_w, chunk_sums, &mut ws.partials);
    let (s1, s2) = ws.partials.iter().fold((0.0, 0.0), |(a, b), p| (a + p.sum, b + p.sum2));
    Summary { log_sum: max + s1.ln(), ess: s1 * s1 / s2 }
}

/// `log Σ exp(vᵢ)` computed per chunk in parallel and combined in chunk order (NaN counts as −∞).
pub fn log_sum_exp_par(values: &[f64], ws: &mut Workspace) -> f64 {
    summarize(values, ws).log_sum
}

/// The result of [`normalize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normalized {
    /// `log Σ exp(log_wᵢ)` before normalising (−∞ or +∞ when no weight was usable).
    pub log_sum: f64,
    /// Effective sample size `1 / Σ wᵢ²` of the normalised weights.
    pub ess: f64,
}

/// Normalises log weights so that `Σ exp(log_wᵢ) = 1`. NaN weights become −∞. If no weight is finite, every
/// weight becomes `−ln n` (uniform) and `log_sum` reports what was found.
pub fn normalize(log_w: &mut [f64], ws: &mut Workspace) -> Normalized {
    let summary = summarize(log_w, ws);
    normalize_with(log_w, summary)
}

/// [`normalize`] with a [`Summary`] already computed for these weights.
pub fn normalize_with(log_w: &mut [f64], summary: Summary) -> Normalized {
    let n = log_w.len();
    let log_sum = summary.log_sum;
    if !log_sum.is_finite() {
        let u = -(n.max(1) as f64).ln();
        for_chunks_mut(log_w, |c| c.fill(u));
        return Normalized { log_sum, ess: n as f64 };
    }
    for_chunks_mut(log_w, |c| {
        for w in c.iter_mut() {
            *w = if w.is_nan() { f64::NEG_INFINITY } else { *w - log_sum };
        }
    });
    Normalized { log_sum, ess: summary.ess }
}

/// The result of [`linearize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linearized {
    /// `log Σ exp(log_wᵢ)` of the log weights (−∞ or +∞ when no weight was usable).
    pub log_sum: f64,
    /// Effective sample size of the weights.
    pub ess: f64,
    /// `ln Σ wᵢ` of the linear weights written: [`delinearize`] with it gives normalised log weights.
    pub log_scale: f64,
}

/// Turns log weights into linear ones in place, `wᵢ = exp(log_wᵢ − max)` (NaN → 0), in one exponential per
/// weight, and reports their log-sum and effective sample size. If no weight is finite every weight becomes 1.
pub fn linearize(log_w: &mut [f64], ws: &mut Workspace) -> Linearized {
    let n = log_w.len();
    let max = max_par(log_w, ws);
    if !max.is_finite() {
        for_chunks_mut(log_w, |c| c.fill(1.0));
        return Linearized { log_sum: max, ess: n as f64, log_scale: (n.max(1) as f64).ln() };
    }
    let chunk_exp = |c: &mut [f64]| {
        let (mut s1, mut s2) = (0.0, 0.0);
        for v in c.iter_mut() {
            let e = if v.is_nan() { 0.0 } else { (*v - max).exp() };
            *v = e;
            s1 += e;
            s2 += e * e;
        }
        Partial { sum: s1, sum2: s2, ..Default::default() }
    };
    map_chunks_mut(log_w, chunk_exp, &mut ws.partials);
    let (s1, s2) = ws.partials.iter().fold((0.0, 0.0), |(a, b), p| (a + p.sum, b + p.sum2));
    Linearized { log_sum: max + s1.ln(), ess: s1 * s1 / s2, log_scale: s1.ln() }
}

/// Undoes [`linearize`]: `log_wᵢ = ln wᵢ − log_scale`, normalised log weights when `log_scale = ln Σ wᵢ`.
pub fn delinearize(w: &mut [f64], log_scale: f64) {
    for_chunks_mut(w, |c| c.iter_mut().for_each(|v| *v = v.ln() - log_scale));
}

/// Counts from [`reweight`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReweightStats {
    /// Samples whose new weight is finite.
    pub alive: usize,
    /// Likelihoods that were NaN or +∞ (treated as −∞).
    pub invalid: usize,
    /// Samples whose new weight is −∞ (including the invalid ones).
    pub zero: usize,
}

/// The correction (Table 1, `w′ = p(o | x′)`, in log space): `log_wᵢ += log p(o | xᵢ)`, evaluated in parallel
/// chunks through [`SensorModel::log_likelihoods`] with a stack buffer (no allocation).
///
/// A sample whose new weight would not be finite (likelihood −∞, NaN or +∞) keeps its old weight and is flagged in
/// `dead` (1; 0 otherwise), so that the caller can either zero the flagged samples ([`kill_flagged`]) or, when every
/// sample is flagged, keep the prior weights.
pub fn reweight<S: SensorModel>(
    sensor: &S,
    prepared: &S::Prepared,
    poses: Poses<'_>,
    log_w: &mut [f64],
    dead: &mut [u32],
    ws: &mut Workspace,
) -> ReweightStats {
    let Poses { x, y, theta } = poses;
    x.par_chunks(CHUNK)
        .zip(y.par_chunks(CHUNK))
        .zip(theta.par_chunks(CHUNK))
        .zip(log_w.par_chunks_mut(CHUNK))
        .zip(dead.par_chunks_mut(CHUNK))
        .with_max_len(1)
        .map(|((((x, y), theta), w), dead)| {
            let mut buf = [0.0f64; CHUNK];
            let ll = &mut buf[..x.len()];
            sensor.log_likelihoods(prepared, Poses { x, y, theta }, ll);
            let mut p = Partial::default();
            for i in 0..ll.len() {
                let mut l = ll[i];
                if l.is_nan() || l == f64::INFINITY {
                    p.invalid += 1;
                    l = f64::NEG_INFINITY;
                }
                let s = w[i] + l;
                if s.is_finite() {
                    w[i] = s;
                    dead[i] = 0;
                    p.alive += 1;
                } else {
                    dead[i] = 1;
                    p.zero += 1;
                }
            }
            p
        })
        .collect_into_vec(&mut ws.partials);
    let mut stats = ReweightStats::default();
    for p in &ws.partials {
        stats.alive += p.alive;
        stats.invalid += p.invalid;
        stats.zero += p.zero;
    }
    stats
}

/// Sets the weight of every sample flagged in `dead` to −∞.
pub fn kill_flagged(log_w: &mut [f64], dead: &[u32]) {
    let kill = |(w, d): (&mut [f64], &[u32])| {
        for (w, &d) in w.iter_mut().zip(d) {
            if d != 0 {
                *w = f64::NEG_INFINITY;
            }
        }
    };
    if sequential(log_w.len()) {
        log_w.chunks_mut(CHUNK).zip(dead.chunks(CHUNK)).for_each(kill);
    } else {
        log_w.par_chunks_mut(CHUNK).zip(dead.par_chunks(CHUNK)).for_each(kill);
    }
}
