//! Resampling: turning a weighted particle set into an unweighted one with the same expected composition.
//!
//! Every scheme here draws `n` ancestors from the categorical distribution of the normalised weights wᵢ and reports
//! them as **copy counts** `cᵢ` (how many times particle `i` is drawn, `Σ cᵢ = n`) or as sorted **indices**. All of
//! them are unbiased, `E[cᵢ] = n·wᵢ` (Douc, Cappé and Moulines 2005, "Comparison of resampling schemes for particle
//! filtering"); they differ in variance:
//!
//! - [`ResampleMethod::Multinomial`]: n i.i.d. draws. Implemented as n sorted uniforms (exponential spacings:
//!   `u₍ₖ₎ = (E₁ + … + Eₖ) / (E₁ + … + Eₙ₊₁)` with `Eⱼ ~ Exp(1)`) merged with the cumulative weights, O(n + m);
//!   never a linear scan per draw.
//! - [`ResampleMethod::Systematic`] (low-variance sampling, Probabilistic Robotics table 4.4): positions `(k + u)/n`
//!   with one uniform `u`; particle `i` gets `⌊n·wᵢ⌋` or `⌈n·wᵢ⌉` copies.
//! - [`ResampleMethod::Stratified`]: positions `(k + uₖ)/n` with one uniform per stratum; `cᵢ` lies within one of
//!   `n·wᵢ` on either side of the systematic bounds.
//! - [`ResampleMethod::ResidualSystematic`], [`ResampleMethod::ResidualMultinomial`] (Liu and Chen 1998): first
//!   `⌊n·wᵢ⌋` copies deterministically, then the remaining `R = n − Σ⌊n·wᵢ⌋` draws from the residual weights
//!   `n·wᵢ − ⌊n·wᵢ⌋` by the systematic or the multinomial scheme.
//!
//! Weights are linear and need not be normalised; NaN, infinite and negative weights count as zero, and if no weight
//! is positive every particle counts equally. Systematic resampling runs in parallel over chunks of [`CHUNK`]
//! weights in closed form; the other schemes are single sequential passes over the weights. Either way the result
//! depends on the weights and the generator state only, never on the thread count.
//!
//! [`resample_in_place`] applies copy counts to a [`ParticleSet`] without a second set of pose arrays: a particle
//! drawn at least once keeps its slot (if it lies below the new length), and its extra copies fill the slots of
//! particles drawn zero times (and new slots at the end if the set grows), chunk by chunk in parallel first. [`should_resample`] is the selective-resampling policy (resample only when
//! the effective sample size falls below a fraction of the set size; Liu and Chen 1995, Doucet et al. 2000).

use crate::particles::ParticleSet;
use crate::pipeline::{map_chunks, sequential};
use crate::rng::CHUNK;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Exp1};
use rayon::prelude::*;
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

/// A resampling scheme (see the module documentation for the distribution of copy counts each one produces).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum ResampleMethod {
    /// n i.i.d. draws (sorted uniforms merged with the cumulative weights).
    Multinomial,
    /// Low-variance sampling: one uniform offset, n equally spaced positions (Probabilistic Robotics table 4.4).
    #[default]
    Systematic,
    /// One uniform per stratum `[k/n, (k+1)/n)`.
    Stratified,
    /// Residual resampling with the residual part drawn systematically.
    ResidualSystematic,
    /// Residual resampling with the residual part drawn by multinomial sampling.
    ResidualMultinomial,
}

impl ResampleMethod {
    /// Every scheme, in a fixed order (for tests and command-line help).
    pub const ALL: [ResampleMethod; 5] = [
        ResampleMethod::Multinomial,
        ResampleMethod::Systematic,
        ResampleMethod::Stratified,
        ResampleMethod::ResidualSystematic,
        ResampleMethod::ResidualMultinomial,
    ];

    /// The name used in parameter files and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            ResampleMethod::Multinomial => "multinomial",
            ResampleMethod::Systematic => "systematic",
            ResampleMethod::Stratified => "stratified",
            ResampleMethod::ResidualSystematic => "residual-systematic",
            ResampleMethod::ResidualMultinomial => "residual-multinomial",
        }
    }

    /// Draws `n` ancestors from the normalised `weights` and writes their copy counts into `counts` (resized to
    /// `weights.len()`; `Σ counts = n`). With an empty `weights`, `counts` is empty and nothing is drawn.
    ///
    /// Allocates a few bytes of per-chunk scratch; [`ResampleMethod::counts_with`] reuses a caller's.
    pub fn counts<R: Rng + Clone>(&self, weights: &[f64], n: usize, rng: &mut R, counts: &mut Vec<u32>) {
        self.counts_with(weights, n, rng, counts, &mut ResampleScratch::default());
    }

    /// [`ResampleMethod::counts`] with reusable scratch (no allocation once the scratch has grown).
    /// [`ResampleMethod::Systematic`] runs in parallel over chunks of [`CHUNK`] weights, in closed form (particle `i`
    /// gets the number of positions `k + u` below its running sum minus those below the previous one, the running
    /// sums formed from each chunk's offset); its counts depend on the weights and the generator only, never on the
    /// thread count.
    pub fn counts_with<R: Rng + Clone>(
        &self,
        weights: &[f64],
        n: usize,
        rng: &mut R,
        counts: &mut Vec<u32>,
        scratch: &mut ResampleScratch,
    ) {
        counts.clear();
        counts.resize(weights.len(), 0);
        if weights.is_empty() || n == 0 {
            return;
        }
        if *self == ResampleMethod::Systematic {
            let u: f64 = rng.random();
            systematic_counts(weights, n, u, counts, scratch);
            return;
        }
        let w = CleanWeights::new(weights, n as f64);
        match self {
            ResampleMethod::Multinomial => multinomial_core(&|i| w.get(i), weights.len(), n, rng, counts),
            ResampleMethod::Systematic => systematic_core(&|i| w.get(i), weights.len(), n, rng, counts),
            ResampleMethod::Stratified => {
                let mut k = 0usize;
                let mut next = || {
                    let p = k as f64 + rng.random::<f64>();
                    k += 1;
                    p
                };
                merge(&|i| w.get(i), weights.len(), n, &mut next, counts);
            }
            ResampleMethod::ResidualSystematic | ResampleMethod::ResidualMultinomial => {
                let mut assigned = 0usize;
                for (i, c) in counts.iter_mut().enumerate() {
                    let f = w.get(i).floor();
                    *c = f as u32;
                    assigned += f as usize;
                }
                let rest = n.saturating_sub(assigned);
                if rest > 0 {
                    // The residual weights n·wᵢ − ⌊n·wᵢ⌋ sum to `rest` (up to rounding); draw `rest` more ancestors
                    // from them, adding to the deterministic copies.
                    let scale = {
                        let total: f64 = (0..weights.len()).map(|i| w.get(i) - w.get(i).floor()).sum();
                        if total > 0.0 { rest as f64 / total } else { 0.0 }
                    };
                    let residual = |i: usize| (w.get(i) - w.get(i).floor()) * scale;
                    if scale == 0.0 {
                        // Only possible through rounding (every n·wᵢ integral); spread the rest uniformly.
                        let u = |_: usize| rest as f64 / weights.len() as f64;
                        systematic_core(&u, weights.len(), rest, rng, counts);
                    } else if *self == ResampleMethod::ResidualSystematic {
                        systematic_core(&residual, weights.len(), rest, rng, counts);
                    } else {
                        multinomial_core(&residual, weights.len(), rest, rng, counts);
                    }
                } else if assigned > n {
                    // Rounding can only make Σ⌊n·wᵢ⌋ exceed n by a hair; take the excess from the largest counts.
                    trim_excess(counts, assigned - n);
                }
            }
        }
    }

    /// Draws `n` ancestors and writes their indices, in increasing order, into `out` (resized to `n`).
    pub fn indices<R: Rng + Clone>(
        &self,
        weights: &[f64],
        n: usize,
        rng: &mut R,
        counts: &mut Vec<u32>,
        out: &mut Vec<u32>,
    ) {
        self.counts(weights, n, rng, counts);
        counts_to_indices(counts, out);
    }
}

impl fmt::Display for ResampleMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown resampling scheme name.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error(
    "unknown resampling method `{0}` (expected multinomial, systematic, stratified, residual-systematic or residual-multinomial)"
)]
pub struct UnknownResampleMethod(pub String);

impl FromStr for ResampleMethod {
    type Err = UnknownResampleMethod;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ResampleMethod::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| UnknownResampleMethod(s.to_string()))
    }
}

/// Linear weights cleaned (non-finite and negative → 0) and scaled so that they sum to `target`; uniform if no
/// weight is positive.
struct CleanWeights<'a> {
    w: &'a [f64],
    scale: f64,
    uniform: f64,
}

impl<'a> CleanWeights<'a> {
    fn new(w: &'a [f64], target: f64) -> Self {
        let total: f64 = w.iter().map(|&v| clean(v)).sum();
        if total > 0.0 && total.is_finite() {
            Self { w, scale: target / total, uniform: 0.0 }
        } else {
            Self { w, scale: 0.0, uniform: target / w.len() as f64 }
        }
    }

    #[inline]
    fn get(&self, i: usize) -> f64 {
        if self.scale > 0.0 { clean(self.w[i]) * self.scale } else { self.uniform }
    }
}

#[inline]
fn clean(w: f64) -> f64 {
    if w.is_finite() && w > 0.0 { w } else { 0.0 }
}

/// Reusable per-chunk scratch of the parallel resampling passes: one entry per chunk of [`CHUNK`] particles
/// (under 0.05 bytes per particle).
#[derive(Clone, Debug, Default)]
pub struct ResampleScratch {
    sums: Vec<f64>,
    left: Vec<Leftover>,
}

impl ResampleScratch {
    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.sums.capacity() * std::mem::size_of::<f64>() + self.left.capacity() * std::mem::size_of::<Leftover>()
    }
}

/// What one chunk could not settle by itself when copy counts are applied: extra copies without a hole in the
/// chunk, or holes without an extra copy.
#[derive(Clone, Copy, Debug, Default)]
struct Leftover {
    extras: u32,
    holes: u32,
}

/// Systematic copy counts in closed form, in parallel over chunks of [`CHUNK`] weights. With `Cᵢ` the running sum
/// of the clean weights before particle `i`, scaled so that the total is `n`, and `K(c) = #{k ≥ 0 : k + u < c}`
/// (capped at `n`), particle `i` gets `K(Cᵢ₊₁) − K(Cᵢ)` copies: exactly the positions `(k + u)` of low-variance
/// sampling that fall into its interval. The running sums are formed per chunk from the chunk's offset (the sum of
/// the chunks before it), so the last running sum of a chunk is bit for bit the offset of the next one and no
/// position is lost or counted twice; the result depends on the chunking only, never on the thread count. Copies
/// lost to rounding at the top go to the last particle of positive weight, so `Σ cᵢ = n`.
fn systematic_counts(weights: &[f64], n: usize, u: f64, counts: &mut [u32], scratch: &mut ResampleScratch) {
    let len = weights.len();
    let on_caller = sequential(len);
    map_chunks(weights, |c| c.iter().map(|&v| clean(v)).sum::<f64>(), &mut scratch.sums);
    let mut total = 0.0;
    for s in scratch.sums.iter_mut() {
        let v = *s;
        *s = total;
        total += v;
    }
    // No positive weight: every particle counts one.
    let uniform = !(total > 0.0 && total.is_finite());
    let scale = if uniform { n as f64 / len as f64 } else { n as f64 / total };
    let nf = n as f64;
    let k_of = move |c: f64| -> u32 {
        let t = c * scale - u;
        if t <= 0.0 {
            0
        } else if t >= nf {
            n as u32
        } else {
            let f = t as u32;
            f + u32::from((f as f64) < t)
        }
    };
    let sums = &scratch.sums;
    let fill = |(k, (c, w)): (usize, (&mut [u32], &[f64]))| {
        let start = if uniform { (k * CHUNK) as f64 } else { sums[k] };
        let mut prev = k_of(start);
        let mut s = 0.0;
        for (ci, &wi) in c.iter_mut().zip(w) {
            s += if uniform { 1.0 } else { clean(wi) };
            let now = k_of(start + s);
            *ci = now - prev;
            prev = now;
        }
    };
    if on_caller {
        counts.chunks_mut(CHUNK).zip(weights.chunks(CHUNK)).enumerate().for_each(fill);
    } else {
        counts.par_chunks_mut(CHUNK).zip(weights.par_chunks(CHUNK)).enumerate().for_each(fill);
    }
    let drawn = k_of(if uniform { len as f64 } else { total }) as usize;
    if drawn < n {
        let last = if uniform { len - 1 } else { weights.iter().rposition(|&v| clean(v) > 0.0).unwrap_or(len - 1) };
        counts[last] += (n - drawn) as u32;
    }
}

/// Merges a non-decreasing stream of `n` positions in `[0, Σ weights)` with the cumulative weights, adding one copy
/// to the particle whose cumulative interval contains each position. Draws left over by rounding at the top of the
/// cumulative sum go to the last particle with positive weight, so exactly `n` copies are added.
fn merge<W: Fn(usize) -> f64, P: FnMut() -> f64>(weight: &W, len: usize, n: usize, next: &mut P, counts: &mut [u32]) {
    if n == 0 {
        return;
    }
    let mut cum = 0.0;
    let mut drawn = 0usize;
    let mut pos = next();
    let mut last_positive = len - 1;
    for (i, c) in counts.iter_mut().enumerate().take(len) {
        let w = weight(i);
        if w > 0.0 {
            last_positive = i;
        }
        cum += w;
        while pos < cum {
            *c += 1;
            drawn += 1;
            if drawn == n {
                return;
            }
            pos = next();
        }
    }
    counts[last_positive] += (n - drawn) as u32;
}

fn systematic_core<R: Rng + ?Sized, W: Fn(usize) -> f64>(
    weight: &W,
    len: usize,
    n: usize,
    rng: &mut R,
    counts: &mut [u32],
) {
    let u: f64 = rng.random();
    let mut k = 0usize;
    let mut next = || {
        let p = k as f64 + u;
        k += 1;
        p
    };
    merge(weight, len, n, &mut next, counts);
}

/// Multinomial draws as sorted uniforms by exponential spacings. The spacings are generated twice from the same
/// state (once to get their sum, once to merge), and the generator ends advanced past all `n + 1` of them.
fn multinomial_core<R: Rng + Clone, W: Fn(usize) -> f64>(
    weight: &W,
    len: usize,
    n: usize,
    rng: &mut R,
    counts: &mut [u32],
) {
    let mut first = rng.clone();
    let mut total = 0.0;
    for _ in 0..=n {
        let e: f64 = Exp1.sample(&mut first);
        total += e;
    }
    let scale = n as f64 / total;
    let mut acc = 0.0;
    let mut next = || {
        let e: f64 = Exp1.sample(rng);
        acc += e;
        acc * scale
    };
    merge(weight, len, n, &mut next, counts);
    *rng = first;
}

fn trim_excess(counts: &mut [u32], mut excess: usize) {
    while excess > 0 {
        let (i, _) = counts.iter().enumerate().max_by_key(|&(i, &c)| (c, std::cmp::Reverse(i))).expect("non-empty");
        counts[i] -= 1;
        excess -= 1;
    }
}

/// Expands copy counts into sorted ancestor indices (`out` is resized to `Σ counts`).
pub fn counts_to_indices(counts: &[u32], out: &mut Vec<u32>) {
    out.clear();
    for (i, &c) in counts.iter().enumerate() {
        out.extend(std::iter::repeat_n(i as u32, c as usize));
    }
}

/// Turns linear weights into their running sums in place and returns the total (NaN, infinite and negative weights
/// count as zero). With [`draw_from_cumulative`] this gives i.i.d. draws in random order by binary search, as
/// KLD-sampling needs (its stopping rule must see the draws in the order they are made).
pub fn cumulative_in_place(weights: &mut [f64]) -> f64 {
    let mut acc = 0.0;
    for w in weights.iter_mut() {
        acc += clean(*w);
        *w = acc;
    }
    acc
}

/// One ancestor index drawn from running sums `cumulative` (from [`cumulative_in_place`]) with total `total`, by
/// binary search (O(log m)). With a non-positive total the draw is uniform.
pub fn draw_from_cumulative<R: Rng + ?Sized>(cumulative: &[f64], total: f64, rng: &mut R) -> usize {
    let n = cumulative.len();
    if !(total > 0.0 && total.is_finite()) {
        return rng.random_range(0..n);
    }
    let u = rng.random::<f64>() * total;
    // The first index whose running sum exceeds u; its own weight is then positive.
    cumulative.partition_point(|&c| c <= u).min(n - 1)
}

/// Why copy counts could not be applied.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum ResampleError {
    /// `counts` did not have one entry per particle.
    #[error("copy counts have {counts} entries for {particles} particles")]
    LengthMismatch {
        /// Entries in the counts slice.
        counts: usize,
        /// Particles in the set.
        particles: usize,
    },
}

/// Applies copy counts in place: afterwards the set holds `cᵢ` copies of every particle `i` (`Σ cᵢ` particles in
/// all) with equal weights. A particle with `cᵢ ≥ 1` keeps its slot if it lies below the new length; extra copies
/// fill the slots of particles with `cᵢ = 0` and then new slots at the end; if the set shrinks, the particles beyond
/// the new length move into the remaining empty slots. `counts` is used as scratch and left unspecified. No pose
/// array is allocated (the set only grows its own arrays when `Σ cᵢ` exceeds its length); the per-chunk scratch is
/// allocated here, [`resample_in_place_with`] reuses a caller's.
pub fn resample_in_place(set: &mut ParticleSet, counts: &mut [u32]) -> Result<(), ResampleError> {
    resample_in_place_with(set, counts, &mut ResampleScratch::default())
}

/// [`resample_in_place`] with reusable scratch. It works in two passes. First, in parallel, each chunk of
/// [`CHUNK`] slots fills its own holes with its own extra copies (in slot order), which settles most copies since
/// a chunk's expected count is its length. Then, sequentially, the extra copies left over go to the holes left
/// over (chunks in order, slots in order), then to new slots; and when the set shrinks, live particles beyond the
/// new length move into the holes below it. The arrangement depends on the counts only, never on the thread count.
pub fn resample_in_place_with(
    set: &mut ParticleSet,
    counts: &mut [u32],
    scratch: &mut ResampleScratch,
) -> Result<(), ResampleError> {
    let n_old = set.len();
    if counts.len() != n_old {
        return Err(ResampleError::LengthMismatch { counts: counts.len(), particles: n_old });
    }
    // A small set is resampled on the calling thread: the work (a few nanoseconds per slot) is then below what
    // handing it to the pool's workers costs. The result is the same either way: the chunks are the same.
    let on_caller = sequential(n_old);
    let n_new: usize =
        if on_caller { counts.iter().map(|&c| c as usize).sum() } else { counts.par_iter().map(|&c| c as usize).sum() };
    if n_new > n_old {
        set.resize(n_new);
    }
    {
        let (x, y, th, _) = set.arrays_mut();
        let (x, y, th) = (&mut x[..n_old], &mut y[..n_old], &mut th[..n_old]);
        if on_caller {
            scratch.left.clear();
            let chunks = x.chunks_mut(CHUNK).zip(y.chunks_mut(CHUNK)).zip(th.chunks_mut(CHUNK));
            let filled = chunks.zip(counts.chunks_mut(CHUNK)).map(|(((x, y), th), c)| fill_local(x, y, th, c));
            scratch.left.extend(filled);
        } else {
            x.par_chunks_mut(CHUNK)
                .zip(y.par_chunks_mut(CHUNK))
                .zip(th.par_chunks_mut(CHUNK))
                .zip(counts.par_chunks_mut(CHUNK))
                .map(|(((x, y), th), c)| fill_local(x, y, th, c))
                .collect_into_vec(&mut scratch.left);
        }
    }
    let left = &mut scratch.left;
    // A filled hole is marked with count 1, so it is never a hole again nor a source of extra copies.
    let below = n_new.min(n_old);
    let (mut hc, mut hp) = (0usize, 0usize);
    let mut grow = n_old;
    for k in 0..left.len() {
        if left[k].extras == 0 {
            continue;
        }
        for i in k * CHUNK..((k + 1) * CHUNK).min(n_old) {
            while counts[i] > 1 {
                let to = match next_hole(counts, left, &mut hc, &mut hp, below) {
                    Some(h) => {
                        counts[h] = 1;
                        h
                    }
                    None if grow < n_new => {
                        grow += 1;
                        grow - 1
                    }
                    None => break, // unreachable: Σ cᵢ = n_new leaves a slot for every copy
                };
                set.copy_pose(i, to);
                counts[i] -= 1;
            }
        }
    }
    if n_new < n_old {
        // Live particles beyond the new length move into the holes left below it.
        let (mut hc, mut hp) = (0usize, 0usize);
        for hi in n_new..n_old {
            if counts[hi] == 0 {
                continue;
            }
            let Some(lo) = next_hole(counts, left, &mut hc, &mut hp, n_new) else { break };
            set.copy_pose(hi, lo);
            counts[lo] = 1;
        }
        set.truncate(n_new);
    }
    set.set_uniform_weights();
    Ok(())
}

/// Within one chunk, fills the holes (count 0) with the extra copies (count > 1), both in slot order; returns what
/// is left over.
fn fill_local(x: &mut [f64], y: &mut [f64], th: &mut [f64], c: &mut [u32]) -> Leftover {
    let len = c.len();
    let mut h = 0usize;
    'sources: for i in 0..len {
        while c[i] > 1 {
            while h < len && c[h] != 0 {
                h += 1;
            }
            if h == len {
                break 'sources;
            }
            (x[h], y[h], th[h]) = (x[i], y[i], th[i]);
            c[h] = 1;
            c[i] -= 1;
        }
    }
    let mut left = Leftover::default();
    for &v in c.iter() {
        left.extras += v.saturating_sub(1);
        left.holes += u32::from(v == 0);
    }
    left
}

/// The next slot below `limit` with count 0, searching chunk by chunk from `(chunk, pos)` and skipping chunks with
/// no hole left.
fn next_hole(counts: &[u32], left: &mut [Leftover], chunk: &mut usize, pos: &mut usize, limit: usize) -> Option<usize> {
    while *chunk < left.len() && *chunk * CHUNK < limit {
        if left[*chunk].holes > 0 {
            let end = ((*chunk + 1) * CHUNK).min(limit);
            *pos = (*pos).max(*chunk * CHUNK);
            while *pos < end {
                let p = *pos;
                *pos += 1;
                if counts[p] == 0 {
                    left[*chunk].holes -= 1;
                    return Some(p);
                }
            }
        }
        *chunk += 1;
    }
    None
}

/// Resamples a set in place to `n` particles by `method`: its log weights are turned into linear weights
/// `exp(log_wᵢ − max)` (one exponential each; the counts normalise them, and NaN weights count as 0), copy counts
/// drawn into `counts` (scratch, resized to the set's length) and applied by [`resample_in_place`]. Afterwards the
/// weights are uniform. If no weight is finite every particle weighs the same.
pub fn resample<R: Rng + Clone>(
    set: &mut ParticleSet,
    method: ResampleMethod,
    n: usize,
    rng: &mut R,
    counts: &mut Vec<u32>,
) -> Result<(), ResampleError> {
    let max = set.log_weights().iter().copied().filter(|v| !v.is_nan()).fold(f64::NEG_INFINITY, f64::max);
    for w in set.log_weights_mut() {
        *w = if max.is_finite() { (*w - max).exp() } else { 1.0 };
    }
    method.counts(set.log_weights(), n, rng, counts);
    resample_in_place(set, counts)
}

/// The selective-resampling policy: resample when `ess < threshold · n`, and always when `threshold ≥ 1`
/// (`threshold = 0` never resamples). The effective sample size is `1 / Σ wᵢ²` of the normalised weights.
#[inline]
pub fn should_resample(ess: f64, n: usize, threshold: f64) -> bool {
    threshold >= 1.0 || ess < threshold * n as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;
    use mcl_geometry::Pose2;

    #[test]
    fn every_scheme_draws_exactly_n() {
        let w = [0.1, 0.0, f64::NAN, 0.3, 0.6, -1.0, 1e-300];
        let mut rng = seeded(3);
        let mut counts = Vec::new();
        for m in ResampleMethod::ALL {
            for n in [0, 1, 2, 7, 100, 1001] {
                m.counts(&w, n, &mut rng, &mut counts);
                assert_eq!(counts.iter().map(|&c| c as usize).sum::<usize>(), n, "{m} n={n}");
                assert_eq!(counts[1] + counts[2] + counts[5], 0, "{m}: zero weights drawn");
            }
        }
    }

    #[test]
    fn all_zero_weights_resample_uniformly() {
        let mut rng = seeded(4);
        let mut counts = Vec::new();
        ResampleMethod::Systematic.counts(&[0.0, f64::NAN, 0.0, -2.0], 8, &mut rng, &mut counts);
        assert_eq!(counts, vec![2, 2, 2, 2]);
    }

    #[test]
    fn names_round_trip() {
        for m in ResampleMethod::ALL {
            assert_eq!(m.to_string().parse::<ResampleMethod>(), Ok(m));
        }
        assert!("linear".parse::<ResampleMethod>().is_err());
    }

    /// Weights over several chunks: smooth, with runs of zeros and a few heavy particles.
    fn many_weights(len: usize) -> Vec<f64> {
        (0..len)
            .map(|i| match i % 97 {
                0..=9 => 0.0,
                50 => 40.0,
                k => (-0.5 * ((k as f64 - 50.0) / 20.0).powi(2)).exp(),
            })
            .collect()
    }

    #[test]
    fn chunked_systematic_counts_are_floor_or_ceil_and_sum_to_n() {
        for (len, n) in [(3 * CHUNK + 17, 3 * CHUNK + 17), (5 * CHUNK, 2 * CHUNK + 3), (2 * CHUNK + 1, 9 * CHUNK)] {
            let w = many_weights(len);
            let total: f64 = w.iter().sum();
            let mut rng = seeded(11);
            let mut counts = Vec::new();
            ResampleMethod::Systematic.counts(&w, n, &mut rng, &mut counts);
            assert_eq!(counts.iter().map(|&c| c as usize).sum::<usize>(), n);
            for (c, wi) in counts.iter().zip(&w) {
                let e = n as f64 * wi / total;
                assert!((*c as f64) >= (e - 1e-9).floor() && (*c as f64) <= (e + 1e-9).ceil(), "{c} for {e}");
            }
            // Uniform fallback over chunks: every particle gets n/len copies, up to one.
            let zeros = vec![0.0; len];
            ResampleMethod::Systematic.counts(&zeros, n, &mut rng, &mut counts);
            assert_eq!(counts.iter().map(|&c| c as usize).sum::<usize>(), n);
            let e = n as f64 / len as f64;
            assert!(counts.iter().all(|&c| (c as f64) >= e.floor() && (c as f64) <= e.ceil()));
        }
    }

    #[test]
    fn chunked_systematic_counts_do_not_depend_on_the_thread_count() {
        for len in [3 * CHUNK + 5, 7 * CHUNK + 5] {
            systematic_counts_agree_across_thread_counts(len);
        }
    }

    fn systematic_counts_agree_across_thread_counts(len: usize) {
        let w = many_weights(len);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut counts = Vec::new();
            pool.install(|| ResampleMethod::Systematic.counts(&w, w.len(), &mut seeded(5), &mut counts));
            counts
        };
        assert_eq!(run(1), run(2));
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn in_place_over_many_chunks_keeps_the_multiset() {
        // Sets on both sides of the size below which the calling thread does the work alone.
        for len in [crate::pipeline::SEQUENTIAL_SLOTS - 33, crate::pipeline::SEQUENTIAL_SLOTS + 33] {
            in_place_keeps_the_multiset(len);
        }
    }

    fn in_place_keeps_the_multiset(len: usize) {
        let w = many_weights(len);
        for n_new in [len, len - 300, len / 3, len + 2 * CHUNK + 9] {
            let poses: Vec<Pose2> = (0..len).map(|i| Pose2::new(i as f64, -(i as f64), 0.0)).collect();
            let mut counts = Vec::new();
            ResampleMethod::Systematic.counts(&w, n_new, &mut seeded(9), &mut counts);
            let want_counts = counts.clone();
            let mut set = ParticleSet::from_poses(&poses);
            let mut scratch = ResampleScratch::default();
            resample_in_place_with(&mut set, &mut counts, &mut scratch).unwrap();
            assert_eq!(set.len(), n_new);
            let mut got = vec![0u32; len];
            for (x, y) in set.poses().x.iter().zip(set.poses().y) {
                assert_eq!(*x, -*y, "a pose was torn apart");
                got[*x as usize] += 1;
            }
            assert_eq!(got, want_counts, "n_new = {n_new}");
        }
    }

    #[test]
    fn in_place_shrinks_and_grows() {
        let poses: Vec<Pose2> = (0..5).map(|i| Pose2::new(i as f64, 0.0, 0.0)).collect();
        for counts in [vec![0u32, 3, 0, 0, 1], vec![0, 0, 0, 0, 2], vec![2, 2, 2, 2, 2], vec![1, 0, 0, 0, 0]] {
            let mut set = ParticleSet::from_poses(&poses);
            let mut c = counts.clone();
            resample_in_place(&mut set, &mut c).unwrap();
            let mut got: Vec<i64> = set.poses().x.iter().map(|&x| x as i64).collect();
            got.sort();
            let mut want: Vec<i64> = Vec::new();
            for (i, &k) in counts.iter().enumerate() {
                want.extend(std::iter::repeat_n(i as i64, k as usize));
            }
            assert_eq!(got, want);
            let n = want.len() as f64;
            assert!(set.log_weights().iter().all(|&w| (w + n.ln()).abs() < 1e-12));
        }
        let mut set = ParticleSet::from_poses(&poses);
        assert!(matches!(resample_in_place(&mut set, &mut [1, 1]), Err(ResampleError::LengthMismatch { .. })));
    }
}
