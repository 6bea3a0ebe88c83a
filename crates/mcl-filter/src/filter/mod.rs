//! The particle filter: one [`ParticleFilter::step`] per action and reading, for every algorithm of
//! [`Algorithm`].
//!
//! # One step
//!
//! The set entering a step is the weighted posterior of the previous step, `Bel(x_{t−1}) ≈ {xᵢ, wᵢ}`. A step:
//!
//! 1. **normalises** the weights (log-sum-exp) and measures their effective sample size;
//! 2. for dual approach 3, **builds a belief tree** `b` of `Bel(x_{t−1})` from the weighted set (Table 2, first
//!    line), with [`mcl_density_tree::BeliefTree::rebuild`] on a tree kept inside the filter;
//! 3. **resamples in place** when the policy says so ([`crate::resample::should_resample`]; KLD-sampling and the
//!    any-time mode always resample, to their own count);
//! 4. **chooses the role of each slot**: a uniformly random subset of the slots becomes dual samples (each with
//!    probability φ for Mixture-MCL, all of them for dual MCL), another becomes uniform random samples (`mcl-random`,
//!    `augmented`); the subsets are moved to the end of the set by a partial Fisher–Yates shuffle, so every kind
//!    occupies one contiguous range and batched models see contiguous slices;
//! 5. **predicts**: regular slots are propagated by [`MotionModel::sample`] (Table 1); random slots are drawn from
//!    the uniform proposal; dual slots are drawn from the dual sampler and given their prior factor (below);
//! 6. **corrects**: `log w += log p(o | x′)` for every slot whose weight involves the likelihood, in one batched
//!    call per chunk;
//! 7. handles **degenerate** corrections, limits the weight Mixture-MCL's dual samples owe to the belief's uniform
//!    floor ([`DualShare`], below), applies **sensor resetting**, **normalises** again, fills the report's weight
//!    diagnostics ([`WeightDiagnostics`]) and updates the **Augmented MCL** averages.
//!
//! # Importance weights
//!
//! Let `w̄ᵢ` be the normalised prior weight of slot `i` (`1/n` after resampling) and `1/n` the mean slot weight.
//! Writing the target of eq. (13) as `η p(o | x′) p(x′ | x, a) Bel(x)`, each kind of sample gets target/proposal:
//!
//! | sample | proposal | log weight |
//! | --- | --- | --- |
//! | regular (eqs. 12, 15) | `p(x′ \| x, a) Bel(x)` | `ln w̄ᵢ + ln p(o \| x′)` |
//! | random (`mcl-random`, `augmented`) | uniform `u(x′)` | `−ln n + ln p(o \| x′)` |
//! | dual, approach 1 (eqs. 17–19) | `q̄(x′) Bel(x)`, `x` the slot's particle | `ln w̄ᵢ + ln p(x′ \| x, a) + F` |
//! | dual, approach 2 (eqs. 20–21) | `q̄(x′)` | `−ln n + ln b_pred(x′) + F` |
//! | dual, approach 3 (eqs. 22–26) | `q̄(x′) p(x′ \| x, a) / π(x′ \| a)` | `−ln n + ln b(x) + F` |
//! | sensor reset | `q̄(x′)` | `−ln n + ln u(x′) + F` |
//!
//! with `F = ln p(o | x′) − ln q̄(x′)` for [`DualWeighting::PerSample`] and `F = ln c` for
//! [`DualWeighting::Constant`] (see there for the derivation from eqs. 13, 19, 21, 26; π(x′ | a) = 1 for the odometry
//! model). In approach 1 the dual slot's own particle serves as the draw `x ~ Bel(x_{t−1})`: the slot is a uniformly
//! random one, so its particle is a draw from the weighted set up to the factor `n · w̄ᵢ`, which is where `w̄ᵢ`
//! comes from (after resampling it is `1/n`, the article's form). Approach 2's predictive tree `b_pred` is built from
//! the propagated regular samples of the same step (the forward phase; dual MCL alone runs its own forward phase of
//! `n` samples that are then overwritten). Each kind's expected total weight is proportional to its share of the
//! slots, so all kinds go into one set before normalising (Table 3).
//!
//! ## The balance heuristic
//!
//! Mixture-MCL draws each slot from one of two proposals, the regular one with probability `1 − φ` and the dual
//! one with probability `φ`, so every sample is a draw from their mixture, and the importance weight of any sample
//! can be taken against the mixture instead of against the proposal that happened to draw it (Veach and Guibas'
//! balance heuristic; [`DualWeighting::Balance`], the default through [`DualWeighting::Auto`]).
//! Over the pairs `(x, x′)` of predecessor and pose, with `ℓ` the pair's density under the regular proposal
//! divided by its common factor with the target:
//!
//! | approach | `ℓ` | log weight of every sample, regular or dual |
//! | --- | --- | --- |
//! | 1 | `p(x′ \| x, a)`, `x` the slot's particle | `ln w̄ᵢ + ln p(o \| x′) + ln ℓ − ln((1 − φ) ℓ + φ q̄(x′))` |
//! | 2 | `b_pred(x′)` | `−ln n + ln p(o \| x′) + ln ℓ − ln((1 − φ) ℓ + φ q̄(x′))` |
//! | 3 | `b(x)`, `x` the ancestor or the backward sample | `−ln n + ln p(o \| x′) + ln ℓ − ln((1 − φ) ℓ + φ q̄(x′))` |
//!
//! In approach 3 the regular pair's density is `Bel(x) p(x′ | x, a)` and the dual pair's `q̄(x′) p(x′ | x, a)`
//! (π(x′ | a) = 1), so the motion density cancels and only the belief tree at the predecessor and q̄ at the pose
//! are needed: the regular samples' trees are evaluated at their ancestors before the motion moves them. In
//! approach 1 the predecessor is the slot's own particle for both kinds and `Bel` cancels. Approach 2 needs the
//! density of the regular proposal at `x′`, which its predictive tree estimates (so its accuracy follows the tree's
//! resolution). Approaches 2 and 3 treat the regular samples' ancestors as draws from the belief, which they are
//! after resampling; a step that keeps the weighted set (selective resampling) uses the per-sample weights instead
//! and reports it in [`StepReport::weighting`]. With φ = 1 (dual MCL alone) the balance weight is the per-sample
//! one.
//!
//! Every balance weight is at most `p(o | x′) / (1 − φ)`, and a dual sample inside the belief (where `ℓ ≫ q̄`)
//! weighs what a regular sample at the same place weighs. Far from the belief (`ℓ ≪ q̄`) it is
//! `ℓ · p(o | x′) / (φ q̄(x′))`, the per-sample weight divided by φ.
//!
//! # How one dual sample can carry the whole set
//!
//! All samples are normalised together, so the dual samples' share of the posterior is `D / (R + D)`, with `R` and
//! `D` the regular and dual samples' total weights. Both are importance-sampling estimates of the same evidence
//! (per slot, `R / (n − k)` and `D / k` with `k` dual slots), and the share is about φ when they agree. They are
//! built very differently, though. With per-sample weights, a dual sample at `x′` weighs `b / q̄(x′)` times what a
//! regular sample at `x′` weighs (approach 3: `b` the belief tree at its backward sample), and both factors can be
//! far from one:
//!
//! 1. **A tight belief and a broad sampler.** While tracking, the belief tree's density inside its cluster is high
//!    (e⁵ to e¹⁰ per m²·rad for a cluster a few centimetres and a degree wide), while a learned sampler spreads its
//!    proposals over every place whose reading looks alike (q̄ of e⁻³ to e⁻⁸). About a fraction `q̄ / b` of the dual
//!    samples have a backward sample inside the cluster, and each of them weighs `b / q̄` regular samples: once
//!    `b / q̄ > n − k`, one of them outweighs the whole regular set. The estimate is unbiased (the rare hit makes up
//!    for the many misses) but `D` then rests on a single sample, the effective sample size is about one, and the
//!    set collapses onto that sample at the next resampling, wherever in the cluster's neighbourhood it lies.
//!    The balance heuristic removes this case: such a sample weighs what a regular sample there weighs.
//!    [`DualWeighting::Truncated`] caps `b / q̄` at `1 / (1 − φ)`, the balance heuristic's largest factor, which
//!    removes it too and leaves every regular weight as it is. The balance heuristic does more: it also lowers a
//!    regular sample's weight where the dual sampler proposes much more than the belief, which is where the
//!    descendants of far dual samples stand in the updates after a bad reading (case 2 below).
//! 2. **A reading the belief explains badly.** Away from the belief, the tree's density is its uniform floor,
//!    `b = ε / V` (ε = [`mcl_density_tree::BeliefTreeConfig::prior_weight`], V the root box's volume), and a dual
//!    sample weighs `(ε / V) · p(o | x′) / q̄(x′)`. A range sensor's likelihood is a product over tens of beams, so
//!    likelihood ratios of e¹⁰ to e⁵⁰ between poses are common. When a reading disagrees with every regular
//!    sample (an obstacle not in the map, a few odometry steps that disagree with the scans) and the sampler finds
//!    a far place that fits it better by more than `q̄ V / ε` (e¹¹ for ε = 10⁻³, a map of 2500 m², q̄ = e⁻⁶), the
//!    dual samples there take the posterior in one update and the reported pose jumps. Part of the weight is also
//!    the estimator's: `p / q̄` at one sample estimates `∫ p(o | x) dx`, and a broad sampler that rarely proposes a
//!    pose inside a narrow likelihood peak overestimates it by orders of magnitude when it does. The balance
//!    heuristic does not help here: it divides this weight by φ and the regular ones by 1 − φ, nine times in the
//!    dual samples' favour for φ = 0.1. Normalising each set to its share of the slots does not either: it gives
//!    the dual samples a tenth of the posterior at every update, also when all of them are wrong, and their
//!    descendants then compete with the belief on the next reading.
//!
//! Within the model, case 2 is the posterior the floor implies: each update gives every place of the root box the
//! prior mass ε, which is what lets Mixture-MCL follow a kidnapping, and the more updates a run makes the more
//! chances a bad reading has to be taken for one. [`DualShare::CapFloor`] (the default) bounds what a single update
//! can do: after the correction, each dual sample's weight is split in proportion to its prior factor,
//! `b = (b − ε / V) + ε / V`, into a part supported by the belief and a part owed to the floor, and when the floor
//! parts carry more than the dual samples' share of the slots, `k / n`, they are all scaled by the one factor that
//! makes them carry exactly `k / n`. Then:
//!
//! - dual samples inside the belief keep their weights (so the rule never competes with the balance heuristic,
//!   whose dual samples may rightly carry more than φ where the likelihood is narrower than the belief), and
//!   neither do regular samples change;
//! - no reading can move more than `k / n` (about φ) of the posterior to places the belief did not cover, whatever
//!   the sensor, the sampler and the likelihood ratios;
//! - a real kidnapping is still followed, one update later: the floor parts' share seeds about `k` regular samples
//!   at the new place at the next resampling, the next belief tree covers that place, and the next reading decides
//!   between it and the old cluster on the likelihood alone;
//! - when the model is right the floor's posterior mass is tiny (ε times a likelihood ratio against the belief) and
//!   the rule does not act, so the filter still approaches the exact posterior (`tests/posterior.rs`).
//!
//! [`DualShare::Joint`] keeps the article's normalisation. [`WeightDiagnostics`] reports, for every step, the dual
//! samples' share before and after the rule, the floor's share, the largest weight and its kind, and the heaviest
//! dual sample's factors `ln b`, `ln p(o | x′)` and `ln q̄(x′)`. Approach 1 has no floor (its prior factor is
//! `p(x′ | x, a)` at the slot's own particle), so far dual samples weigh nothing there and the rule never acts.
//!
//! Random and sensor-reset samples estimate the posterior under the mixed prior `(1 − ρ) · predictive + ρ · u`: the
//! random ones because they are weighted by `p(o | x)` like the rest, the sensor-reset ones because
//! `u(x′) · p(o | x′) / q̄(x′)` is the importance weight of a draw from `q̄` for that target. Lenser and Veloso's
//! sensor resetting leaves its samples unweighted by the prior belief; this weight keeps them comparable with the
//! regular samples.
//!
//! # Degenerate updates
//!
//! A correction in which no sample gets a finite weight (every likelihood zero, NaN or −∞, for instance a reading
//! the model cannot explain or every particle off the map) is reported as `degenerate`: the predicted samples keep
//! their prior weights. After [`FilterParams::max_degenerate_steps`] consecutive degenerate steps the set is drawn
//! again from the uniform proposal. A dual sampler that proposes nothing for a reading (`prepare` returned `None`)
//! makes the step use regular samples only, reported as `dual_unavailable`.
//!
//! # KLD-sampling and any-time operation
//!
//! With KLD-sampling (Fox 2003) the resampling draws ancestors one at a time, i.i.d. by binary search on the
//! cumulative weights, and stops once the count reaches the bound of [`crate::kld::kld_bound`] for the number of
//! histogram bins the drawn ancestors occupy (within `min_particles..=max_particles`). The bins are those of the
//! resampled poses, as nav2_amcl does, rather than of the propagated ones (Fox's table), so the count is fixed
//! before the in-place resampling; the difference is one motion step of spread.
//!
//! In the any-time mode (§6.4, §8) the set is resampled to `max_particles` slots, and slots are then taken in
//! batches of 4·[`CHUNK`] in uniformly random order (an incremental Fisher–Yates shuffle), each batch predicted and
//! corrected as above, until the time budget is used (at least `min_particles`, at most `max_particles`). Because
//! the count depends on the wall clock, **this mode is not reproducible run to run**; everything else is, for any
//! number of threads.
//!
//! # Memory
//!
//! The filter keeps its particles (24 bytes of pose and 8 of log weight each), one `u32` of scratch per particle
//! (copy counts during resampling, then flags of zeroed samples during the correction), 8 bytes per dual sample
//! (its prior factor and proposal density in single precision, for the floor rule and the report), one random stream per chunk,
//! the belief tree (dual approaches 2 and 3; built in place by reordering the particles, so only its nodes count,
//! about 10 bytes per particle) and the KLD bins (fixed by the root box). [`ParticleFilter::memory`]
//! reports each part.

mod context;
mod params;
mod report;

pub use context::{NoDual, StepContext};
pub use params::{
    Algorithm, AnytimeConfig, DualApproach, DualShare, DualWeighting, FilterConfig, FilterParams, Injection, KldConfig,
    ParamsError, Sampling, UnknownAlgorithm,
};
pub use report::{
    DualFactors, Recovery, SampleKind, StepError, StepReport, StepTiming, UsedWeighting, WeightDiagnostics,
};

use crate::kld::{BinSet, kld_bound};
use crate::math::log_add_exp;
use crate::model::{DualSampler, MotionDensity, MotionModel, Proposal, SensorModel};
use crate::particles::{ParticleSet, PosesMut};
use crate::pipeline::{self, Workspace, for_each_chunk};
use crate::proposal::{GaussianProposal, ProposalError};
use crate::resample::{cumulative_in_place, draw_from_cumulative, resample_in_place_with, should_resample};
use crate::rng::{CHUNK, Rng, seeded};
use mcl_density_tree::BeliefTree;
use mcl_geometry::Pose2;
use mcl_geometry::PoseBox;
use rand::RngExt;
use rand_distr::{Binomial, Distribution};
use rayon::prelude::*;
use std::ops::Range;
use std::time::Instant;
use thiserror::Error;

/// Slots per batch in the any-time mode.
const ANYTIME_BATCH: usize = 4 * CHUNK;

/// Why an initial set was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InitError {
    /// No poses were given.
    #[error("cannot initialise a particle filter from zero poses")]
    Empty,
    /// A pose was not finite.
    #[error("initial pose {index} is not finite: {pose:?}")]
    NotFinite {
        /// Its index.
        index: usize,
        /// The pose.
        pose: Pose2,
    },
    /// The Gaussian was invalid.
    #[error(transparent)]
    Proposal(#[from] ProposalError),
}

/// Heap memory held by a filter, by part, in bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryUse {
    /// Poses and log weights (32 bytes per particle of capacity).
    pub particles: usize,
    /// Per-particle scratch (4 bytes per particle of capacity) and the dual samples' factors (8 bytes per dual
    /// sample).
    pub scratch: usize,
    /// Per-chunk random streams and partial sums.
    pub workspace: usize,
    /// The belief tree (nodes and its build scratch), if any.
    pub tree: usize,
    /// The KLD bins, if any (fixed by the root box, not by the particle count).
    pub kld_bins: usize,
}

impl MemoryUse {
    /// The sum of the parts.
    pub fn total(&self) -> usize {
        self.particles + self.scratch + self.workspace + self.tree + self.kld_bins
    }
}

/// A particle filter for one robot: the particle set, its random generator and all scratch. See the module
/// documentation for what a step does.
#[derive(Clone, Debug)]
pub struct ParticleFilter {
    config: FilterConfig,
    set: ParticleSet,
    rng: Rng,
    ws: Workspace,
    scratch: Vec<u32>,
    tree: Option<BeliefTree>,
    bins: Option<(PoseBox, BinSet)>,
    /// Augmented MCL's `(ln w_slow, ln w_fast)`, `None` before the first update.
    averages: Option<(f64, f64)>,
    degenerate_streak: usize,
    /// The kinds of sample in the step's ranges of the set, with the offset of each dual range in `dual_aux`.
    kinds: Vec<(Range<usize>, SampleKind, usize)>,
    /// Per dual sample of the step: `ln b` (the approach's prior factor) and `ln q̄(x′)`, for the report.
    dual_aux: Vec<[f32; 2]>,
}

/// Where each kind of sample lives in the set during one prediction and correction.
#[derive(Clone, Debug)]
struct Layout {
    /// Propagated by the motion model (the regular samples; for dual MCL with approach 2, the forward phase).
    forward: Range<usize>,
    /// Kept as regular samples.
    regular: Range<usize>,
    /// Drawn from the uniform proposal.
    random: Range<usize>,
    /// Drawn from the dual sampler.
    dual: Range<usize>,
    /// Slots whose weight takes the likelihood.
    corrected: Range<usize>,
}

/// A reading conditioned for the step.
struct Conditioned<'d, S: SensorModel, D: DualSampler> {
    sensor: S::Prepared,
    dual: Option<(&'d D, D::Prepared)>,
    weighting: Option<UsedWeighting>,
}

impl ParticleFilter {
    /// A filter with no particles yet, its generator seeded from `seed`.
    pub fn new(config: FilterConfig, seed: u64) -> Self {
        Self::with_rng(config, seeded(seed))
    }

    /// A filter with no particles yet, drawing from `rng`.
    pub fn with_rng(config: FilterConfig, rng: Rng) -> Self {
        Self {
            config,
            set: ParticleSet::new(),
            rng,
            ws: Workspace::new(),
            scratch: Vec::new(),
            tree: None,
            bins: None,
            averages: None,
            degenerate_streak: 0,
            kinds: Vec::new(),
            dual_aux: Vec::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// The current (normalised after every step) particle set.
    pub fn particles(&self) -> &ParticleSet {
        &self.set
    }

    /// Replaces the particle set (for example restoring a saved one); resets the degeneracy count and the Augmented
    /// MCL averages.
    pub fn set_particles(&mut self, set: ParticleSet) {
        self.set = set;
        self.reset_state();
    }

    /// The generator's current state.
    pub fn rng(&self) -> &Rng {
        &self.rng
    }

    /// The belief tree of the last step that built one (dual approaches 2 and 3).
    pub fn belief_tree(&self) -> Option<&BeliefTree> {
        self.tree.as_ref()
    }

    fn reset_state(&mut self) {
        self.averages = None;
        self.degenerate_streak = 0;
    }

    /// Draws the initial set from a proposal (uniform for global localisation, §2.3), with
    /// [`FilterConfig::initial_particles`] particles of equal weight.
    pub fn init_from_proposal<P: Proposal + ?Sized>(&mut self, proposal: &P) {
        let n = self.config.initial_particles();
        self.set.resize(n);
        self.set.truncate(n);
        pipeline::draw_from(proposal, self.set.poses_mut(), &mut self.rng, &mut self.ws);
        self.set.set_uniform_weights();
        self.reset_state();
    }

    /// Draws the initial set from a Gaussian around a known pose (§2.3: "a narrow Gaussian centered on the correct
    /// pose"), standard deviations in metres (x and y) and radians (heading).
    pub fn init_gaussian(&mut self, mean: Pose2, std_xy: f64, std_theta: f64) -> Result<(), InitError> {
        let g = GaussianProposal::new(mean, [std_xy, std_xy, std_theta])?;
        self.init_from_proposal(&g);
        Ok(())
    }

    /// Sets the particles to the given poses with equal weights.
    pub fn init_from_poses(&mut self, poses: &[Pose2]) -> Result<(), InitError> {
        if poses.is_empty() {
            return Err(InitError::Empty);
        }
        if let Some((index, pose)) = poses.iter().enumerate().find(|(_, p)| !p.is_finite()) {
            return Err(InitError::NotFinite { index, pose: *pose });
        }
        self.set.clear();
        for p in poses {
            self.set.push(Pose2::new(p.x, p.y, p.theta), 0.0);
        }
        self.set.set_uniform_weights();
        self.reset_state();
        Ok(())
    }

    /// Heap memory held, by part.
    pub fn memory(&self) -> MemoryUse {
        MemoryUse {
            particles: self.set.memory_bytes(),
            scratch: self.scratch.capacity() * std::mem::size_of::<u32>()
                + self.dual_aux.capacity() * std::mem::size_of::<[f32; 2]>()
                + self.kinds.capacity() * std::mem::size_of::<(Range<usize>, SampleKind, usize)>(),
            workspace: self.ws.memory_bytes(),
            tree: self.tree.as_ref().map_or(0, |t| t.memory_bytes()),
            kld_bins: self.bins.as_ref().map_or(0, |(_, b)| b.memory_bytes()),
        }
    }

    /// Total heap memory held, in bytes.
    pub fn memory_bytes(&self) -> usize {
        self.memory().total()
    }

    /// One update with action `a` (odometry since the last step) and reading `o`: the algorithm of the
    /// configuration, as described in the module documentation. The models and the root box come in `ctx`.
    ///
    /// Returns an error, leaving the set unchanged, when the filter is not initialised, the root box is
    /// degenerate, a needed dual sampler is missing, or `PerSample` weighting is requested from a sampler that does
    /// not know its density. Everything about the data (zero, NaN or −∞ likelihoods, no dual proposal) is reported
    /// in the [`StepReport`] instead.
    pub fn step<M, S, D, U>(
        &mut self,
        ctx: &StepContext<'_, M, S, D, U>,
        action: &M::Action,
        reading: &S::Reading,
    ) -> Result<StepReport, StepError>
    where
        M: MotionModel,
        S: SensorModel,
        D: DualSampler<Reading = S::Reading>,
        U: Proposal,
    {
        let t_start = Instant::now();
        if self.set.is_empty() {
            return Err(StepError::NotInitialized);
        }
        if !ctx.root.is_valid() {
            return Err(StepError::BadRootBox(ctx.root));
        }
        let mut cond = self.condition(ctx, reading)?;
        let mut report = StepReport::default();
        self.kinds.clear();
        self.dual_aux.clear();
        let sampling = self.config.sampling();
        let approach = self.config.dual_approach();
        report.dual_unavailable = approach.is_some() && cond.dual.is_none();
        let dual_on = cond.dual.is_some() && approach.is_some();

        // 1. The weights entering the step, made linear (one exponential each) for the tree and the resampling.
        let t_resample = Instant::now();
        let lin = pipeline::linearize(self.set.log_weights_mut(), &mut self.ws);
        report.ess_before_resampling = lin.ess;
        report.timing.resample_us += micros(t_resample);

        // 2. Approach 3: the belief tree of Bel(x_{t−1}) from the weighted set.
        if dual_on && approach == Some(DualApproach::Three) {
            let t = Instant::now();
            self.build_tree(ctx.root, 0..self.set.len())?;
            report.timing.tree_us += micros(t);
        }

        // 3. Resample in place when the policy says so, and choose the slots of dual and random samples.
        let t_resample = Instant::now();
        let n_old = self.set.len();
        let anytime = self.config.anytime().copied();
        let kld = self.config.kld().copied();
        let resample = kld.is_some()
            || anytime.is_some()
            || should_resample(lin.ess, n_old, self.config.params().resample_threshold);
        let injection = self.config.injection();
        if let (Injection::Augmented { .. }, Some((ls, lf))) = (injection, self.averages) {
            // Augmented MCL's injection probability from the averages of the previous steps.
            report.injection_probability = if ls.is_finite() { (1.0 - (lf - ls).exp()).max(0.0) } else { 0.0 };
        }
        let method = self.config.params().resample_method;
        // Dual samples of approaches 2 and 3 and random samples need no ancestor: with a fixed count, only the
        // regular samples are resampled and the others take fresh slots at the end (their roles are drawn first,
        // each sample dual with probability φ as in Table 3).
        let fresh_roles = resample
            && kld.is_none()
            && anytime.is_none()
            && !matches!(sampling, Sampling::Dual(DualApproach::Two))
            && (approach != Some(DualApproach::One) || !dual_on);
        let mut roles = None;
        if fresh_roles {
            let n = self.config.params().particles;
            let n_dual = self.dual_count(dual_on, sampling, n);
            let n_random = self.random_count(n, report.injection_probability).min(n - n_dual);
            method.counts_with(
                self.set.log_weights(),
                n - n_dual - n_random,
                &mut self.rng,
                &mut self.scratch,
                &mut self.ws.resample,
            );
            resample_in_place_with(&mut self.set, &mut self.scratch, &mut self.ws.resample)
                .expect("counts have one entry per particle");
            self.set.resize(n);
            self.set.set_uniform_weights();
            roles = Some((n_random, n_dual));
        } else if resample {
            if let Some(kld) = kld {
                report.kld_bins = self.kld_counts(&kld, &ctx.root);
            } else {
                let n_new = anytime.map_or(self.config.params().particles, |a| a.max_particles);
                method.counts_with(
                    self.set.log_weights(),
                    n_new,
                    &mut self.rng,
                    &mut self.scratch,
                    &mut self.ws.resample,
                );
            }
            resample_in_place_with(&mut self.set, &mut self.scratch, &mut self.ws.resample)
                .expect("counts have one entry per particle");
        } else {
            pipeline::delinearize(self.set.log_weights_mut(), lin.log_scale);
        }
        report.resampled = resample;
        // The balance heuristic of approaches 2 and 3 treats the regular samples as draws from the belief, which
        // they are after resampling; a step that keeps the weighted set uses the per-sample weights instead.
        if cond.weighting == Some(UsedWeighting::Balance) && !resample && approach != Some(DualApproach::One) {
            cond.weighting = Some(UsedWeighting::PerSample);
        }
        report.weighting = cond.weighting;
        let n = self.set.len();
        self.scratch.clear();
        self.scratch.resize(n, 0);
        let slot_prior = -(n as f64).ln();
        report.timing.resample_us += micros(t_resample);

        // 4–6. Roles, prediction, correction.
        let mut alive = 0usize;
        let mut done = n;
        match anytime {
            None => {
                let t = Instant::now();
                let (n_random, n_dual) = match roles {
                    Some(r) => r,
                    None => {
                        let n_dual = self.dual_count(dual_on, sampling, n);
                        let n_random = self.random_count(n, report.injection_probability).min(n - n_dual);
                        if n_dual + n_random < n {
                            choose_tail(&mut self.set, &mut self.rng, n_dual + n_random);
                        }
                        (n_random, n_dual)
                    }
                };
                let layout = self.layout(0..n, n_random, n_dual, sampling, &cond);
                self.ws.fill_streams(&mut self.rng, n);
                report.timing.resample_us += micros(t);
                alive += self.predict_correct(ctx, action, &cond, &layout, slot_prior, resample, &mut report)?;
            }
            Some(at) => {
                let mut start = 0;
                loop {
                    let t = Instant::now();
                    let end = (start + ANYTIME_BATCH).min(n);
                    for p in start..end {
                        let j = self.rng.random_range(p..n);
                        self.set.swap(p, j);
                    }
                    let len = end - start;
                    let n_dual = self.dual_count(dual_on, sampling, len);
                    let n_random = self.random_count(len, report.injection_probability).min(len - n_dual);
                    let layout = self.layout(start..end, n_random, n_dual, sampling, &cond);
                    self.ws.fill_streams(&mut self.rng, len);
                    report.timing.resample_us += micros(t);
                    alive += self.predict_correct(ctx, action, &cond, &layout, slot_prior, true, &mut report)?;
                    start = end;
                    if start >= n || (start >= at.min_particles && t_start.elapsed() >= at.budget) {
                        break;
                    }
                }
                done = start;
            }
        }

        // 7. Degeneracy, sensor resetting, normalisation, averages.
        let t_correct = Instant::now();
        if alive > 0 {
            pipeline::kill_flagged(&mut self.set.log_weights_mut()[..done], &self.scratch[..done]);
        } else {
            report.degenerate = true;
            report.recovery = Recovery::KeptPrior;
        }
        self.set.truncate(done);
        let mut summary = pipeline::summarize(self.set.log_weights(), &mut self.ws);
        let log_mean = if alive > 0 { summary.log_sum + (n as f64 / done as f64).ln() } else { f64::NEG_INFINITY };
        report.log_mean_weight = log_mean;
        let share = self.config.params().dual_share;
        // The uniform floor ε / V of the belief trees of approaches 2 and 3 (approach 1's prior factor has none).
        let log_floor = match approach {
            Some(DualApproach::Two | DualApproach::Three) => {
                self.config.params().tree.prior_weight.ln() - ctx.root.volume().ln()
            }
            _ => f64::NEG_INFINITY,
        };
        if alive > 0 && self.apply_dual_share(share, log_floor, &mut report.weights) {
            summary = pipeline::summarize(self.set.log_weights(), &mut self.ws);
        }

        let mut recovered = false;
        if let (Injection::SensorReset { log_threshold }, Some((dual, dprep))) = (injection, cond.dual.as_ref())
            && log_mean < log_threshold
        {
            let n = self.set.len();
            let frac = 1.0 - (log_mean - log_threshold).exp();
            let n_reset = ((frac * n as f64).round() as usize).min(n);
            if n_reset > 0 {
                let weighting = cond.weighting.unwrap_or(UsedWeighting::Constant(0.0));
                recovered = self.sensor_reset(ctx, &cond.sensor, *dual, dprep, weighting, n_reset);
                report.n_sensor_reset = n_reset;
                report.n_regular -= n_reset.min(report.n_regular);
                report.recovery = Recovery::SensorReset(n_reset);
                let n = self.set.len();
                self.kinds.clear();
                self.kinds.push((0..n - n_reset, SampleKind::Regular, 0));
                self.kinds.push((n - n_reset..n, SampleKind::SensorReset, 0));
                summary = pipeline::summarize(self.set.log_weights(), &mut self.ws);
            }
        }
        let post = pipeline::normalize_with(self.set.log_weights_mut(), summary);
        report.ess = post.ess;
        report.weights = WeightDiagnostics {
            dual_weight_joint: report.weights.dual_weight_joint,
            floor_weight_joint: report.weights.floor_weight_joint,
            ..self.weight_diagnostics(ctx.sensor, &cond)
        };
        if let Injection::Augmented { alpha_slow, alpha_fast } = injection {
            let lm = report.log_mean_weight;
            self.averages = Some(match self.averages {
                None => (lm, lm),
                Some((ls, lf)) => (
                    log_add_exp((1.0 - alpha_slow).ln() + ls, alpha_slow.ln() + lm),
                    log_add_exp((1.0 - alpha_fast).ln() + lf, alpha_fast.ln() + lm),
                ),
            });
        }
        if report.degenerate && !recovered {
            self.degenerate_streak += 1;
            if self.degenerate_streak >= self.config.params().max_degenerate_steps {
                let n = self.config.initial_particles();
                self.set.resize(n);
                self.set.truncate(n);
                pipeline::draw_from(ctx.uniform, self.set.poses_mut(), &mut self.rng, &mut self.ws);
                self.set.set_uniform_weights();
                self.degenerate_streak = 0;
                report.recovery = Recovery::Reinitialized;
                report.ess = n as f64;
            }
        } else {
            self.degenerate_streak = 0;
        }
        report.n_particles = self.set.len();
        report.timing.correct_us += micros(t_correct);
        report.timing.total_us = micros(t_start);
        Ok(report)
    }

    /// Conditions the sensor and the dual sampler on the reading and resolves the dual weighting.
    fn condition<'d, M, S, D, U>(
        &self,
        ctx: &StepContext<'d, M, S, D, U>,
        reading: &S::Reading,
    ) -> Result<Conditioned<'d, S, D>, StepError>
    where
        M: MotionModel,
        S: SensorModel,
        D: DualSampler<Reading = S::Reading>,
        U: Proposal,
    {
        let needs_dual = self.config.uses_dual_sampler();
        if needs_dual && ctx.dual.is_none() {
            return Err(StepError::MissingDualSampler(self.config.algorithm().name()));
        }
        match self.config.dual_approach() {
            Some(DualApproach::One) if ctx.motion_density.is_none() => return Err(StepError::MissingDualMotion(1)),
            Some(DualApproach::Three) if ctx.backward_motion.is_none() => return Err(StepError::MissingDualMotion(3)),
            _ => {}
        }
        let dual = if needs_dual { ctx.dual.and_then(|d| d.prepare(reading).map(|p| (d, p))) } else { None };
        let weighting = match &dual {
            None => None,
            Some((d, p)) => {
                let probe = Pose2::new(
                    0.5 * (ctx.root.min[0] + ctx.root.max[0]),
                    0.5 * (ctx.root.min[1] + ctx.root.max[1]),
                    0.0,
                );
                let known = d.log_density(p, &probe).is_some();
                let mixture = matches!(self.config.sampling(), Sampling::Mixture { .. });
                Some(match self.config.params().dual_weighting {
                    DualWeighting::PerSample if !known => return Err(StepError::UnknownDualDensity),
                    DualWeighting::PerSample => UsedWeighting::PerSample,
                    DualWeighting::Balance if !known => return Err(StepError::UnknownDualDensity),
                    // Only Mixture-MCL mixes two proposals; with φ = 1 the balance heuristic is the per-sample weight.
                    DualWeighting::Balance if !mixture => UsedWeighting::PerSample,
                    DualWeighting::Balance => UsedWeighting::Balance,
                    DualWeighting::Truncated if !known => return Err(StepError::UnknownDualDensity),
                    DualWeighting::Truncated if !mixture => UsedWeighting::PerSample,
                    DualWeighting::Truncated => UsedWeighting::Truncated,
                    DualWeighting::Constant { log_c } => UsedWeighting::Constant(log_c),
                    DualWeighting::Auto { log_c } => match (known, mixture) {
                        (true, true) => UsedWeighting::Balance,
                        (true, false) => UsedWeighting::PerSample,
                        (false, _) => UsedWeighting::Constant(log_c),
                    },
                })
            }
        };
        Ok(Conditioned { sensor: ctx.sensor.prepare(reading), dual, weighting })
    }

    /// Rebuilds the belief tree from the poses in `range`, whose entries of the log-weight array currently hold
    /// linear weights; the particles of the range are reordered.
    fn build_tree(&mut self, root: PoseBox, range: Range<usize>) -> Result<(), StepError> {
        if self.tree.as_ref().is_none_or(|t| *t.root_box() != root) {
            self.tree = Some(BeliefTree::new(self.config.params().tree, root)?);
        }
        let tree = self.tree.as_mut().expect("just created");
        // In place: the build reorders the samples of the range (the weighted set is unchanged) instead of copying
        // them, so a tree costs the filter no per-particle scratch.
        let (x, y, th, w) = self.set.arrays_mut();
        tree.rebuild_in_place(&mut x[range.clone()], &mut y[range.clone()], &mut th[range.clone()], &mut w[range])?;
        Ok(())
    }

    /// KLD-sampling's resampling counts (the log-weight array holds linear weights); returns the occupied bins.
    fn kld_counts(&mut self, kld: &KldConfig, root: &PoseBox) -> usize {
        match &mut self.bins {
            Some((r, b)) if r == root => b.clear(),
            _ => self.bins = Some((*root, BinSet::new(root, kld.bin_xy, kld.bin_theta))),
        }
        let (_, bins) = self.bins.as_mut().expect("just set");
        let n_old = self.set.len();
        self.scratch.clear();
        self.scratch.resize(n_old, 0);
        let total = cumulative_in_place(self.set.log_weights_mut());
        let mut n = 0usize;
        let mut bound = 0usize;
        while n < kld.max_particles && (n < kld.min_particles || n < bound) {
            let j = draw_from_cumulative(self.set.log_weights(), total, &mut self.rng);
            self.scratch[j] += 1;
            n += 1;
            if bins.insert(&self.set.pose(j)) {
                bound = kld_bound(bins.occupied(), kld.epsilon, kld.z);
            }
        }
        bins.occupied()
    }

    /// Number of dual samples among `len` slots: all for dual MCL, each with probability φ for Mixture-MCL.
    fn dual_count(&mut self, dual_on: bool, sampling: Sampling, len: usize) -> usize {
        match (dual_on, sampling) {
            (false, _) | (_, Sampling::Regular) => 0,
            (true, Sampling::Dual(_)) => len,
            (true, Sampling::Mixture { phi, .. }) => binomial(&mut self.rng, len, phi),
        }
    }

    /// Number of uniform random samples among `len` slots.
    fn random_count(&mut self, len: usize, injection_probability: f64) -> usize {
        match self.config.injection() {
            Injection::RandomFraction(f) => (f * len as f64).round() as usize,
            Injection::Augmented { .. } if injection_probability > 0.0 => {
                binomial(&mut self.rng, len, injection_probability)
            }
            _ => 0,
        }
    }

    /// The ranges of each kind within `slots`, whose last `n_dual` slots are dual and the `n_random` before them
    /// random.
    fn layout<S: SensorModel, D: DualSampler>(
        &self,
        slots: Range<usize>,
        n_random: usize,
        n_dual: usize,
        sampling: Sampling,
        cond: &Conditioned<'_, S, D>,
    ) -> Layout {
        let dual_start = slots.end - n_dual;
        let random_start = dual_start - n_random;
        let regular = slots.start..random_start;
        let forward = match sampling {
            Sampling::Dual(DualApproach::Two) if n_dual > 0 => slots.clone(),
            _ => regular.clone(),
        };
        let corrected_end = match cond.weighting {
            Some(UsedWeighting::Constant(_)) => dual_start,
            _ => slots.end,
        };
        Layout {
            forward,
            regular,
            random: random_start..dual_start,
            dual: dual_start..slots.end,
            corrected: slots.start..corrected_end,
        }
    }

    /// Prediction and correction of the slots of one layout; returns how many slots got a finite weight.
    #[allow(clippy::too_many_arguments)]
    fn predict_correct<M, S, D, U>(
        &mut self,
        ctx: &StepContext<'_, M, S, D, U>,
        action: &M::Action,
        cond: &Conditioned<'_, S, D>,
        layout: &Layout,
        slot_prior: f64,
        uniform_prior: bool,
        report: &mut StepReport,
    ) -> Result<usize, StepError>
    where
        M: MotionModel,
        S: SensorModel,
        D: DualSampler<Reading = S::Reading>,
        U: Proposal,
    {
        let t_predict = Instant::now();
        let approach = self.config.dual_approach();
        let weighting = cond.weighting.unwrap_or(UsedWeighting::Constant(0.0));
        let phi = match self.config.sampling() {
            Sampling::Mixture { phi, .. } => phi,
            _ => 1.0,
        };
        let (log_phi, log_1m_phi) = (phi.ln(), (1.0 - phi).ln());
        // The balance heuristic divides every sample, regular or dual, by the mixture proposal's density.
        let balance = match (weighting, cond.dual.as_ref()) {
            (UsedWeighting::Balance, Some((dual, dprep))) => Some((*dual, dprep)),
            _ => None,
        };
        for (range, kind) in [(&layout.regular, SampleKind::Regular), (&layout.random, SampleKind::Random)] {
            if !range.is_empty() {
                self.kinds.push((range.clone(), kind, 0));
            }
        }
        // Regular samples (and the forward phase): x′ ~ p(x′ | x, a).
        {
            let (x, y, th, w) = self.set.arrays_mut();
            let f = layout.forward.clone();
            let poses = PosesMut { x: &mut x[f.clone()], y: &mut y[f.clone()], theta: &mut th[f.clone()] };
            let streams = self.ws.streams(f.len());
            match (balance, approach) {
                (Some((dual, dprep)), Some(a @ (DualApproach::One | DualApproach::Three))) => {
                    let mix = MixtureWeights { log_phi, log_1m_phi };
                    let tree = self.tree.as_ref();
                    propagate_balanced(
                        ctx.motion,
                        ctx.motion_density,
                        action,
                        a,
                        tree,
                        dual,
                        dprep,
                        mix,
                        poses,
                        &mut w[f],
                        streams,
                    );
                }
                _ => pipeline::propagate_with(ctx.motion, action, poses, streams),
            }
        }
        // Random samples: x′ ~ u.
        if !layout.random.is_empty() {
            let (x, y, th, w) = self.set.arrays_mut();
            let r = layout.random.clone();
            pipeline::draw_from_with(
                ctx.uniform,
                PosesMut { x: &mut x[r.clone()], y: &mut y[r.clone()], theta: &mut th[r.clone()] },
                self.ws.streams(r.len()),
            );
            w[r].iter_mut().for_each(|w| *w = slot_prior);
        }
        let mut predict_us = micros(t_predict);

        // Approach 2: the predictive belief tree from the forward phase (needed by the dual samples' prior factor
        // and, with the balance heuristic, by every sample's mixture density).
        let needs_pred_tree = !layout.dual.is_empty() || balance.is_some();
        if let (Some(DualApproach::Two), Some(_), true) = (approach, cond.dual.as_ref(), needs_pred_tree) {
            let t = Instant::now();
            let f = layout.forward.clone();
            let restore = f != layout.dual; // dual MCL alone overwrites its forward phase anyway
            let mut max = 0.0;
            if uniform_prior {
                self.set.log_weights_mut()[f.clone()].iter_mut().for_each(|w| *w = 1.0);
            } else {
                let w = &mut self.set.log_weights_mut()[f.clone()];
                max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                if !max.is_finite() {
                    max = 0.0;
                }
                w.iter_mut().for_each(|v| *v = (*v - max).exp());
            }
            let built = self.build_tree(ctx.root, f.clone());
            if restore {
                let w = &mut self.set.log_weights_mut()[f];
                if uniform_prior {
                    w.iter_mut().for_each(|w| *w = slot_prior);
                } else {
                    // Back from linear weights relative to the largest to the log weights.
                    w.iter_mut().for_each(|v| *v = v.ln() + max);
                }
            }
            built?;
            report.timing.tree_us += micros(t);
        }

        // Dual samples: x′ ~ q̄ with the prior factor of the approach.
        let t_dual = Instant::now();
        if let (Some(approach), Some((dual, dprep)), false) = (approach, cond.dual.as_ref(), layout.dual.is_empty()) {
            let tree = self.tree.as_ref();
            // Approach 1 needs the motion model's density, approach 3 its backward sampler (checked when
            // conditioning, before anything changed).
            let (density, backward) = (ctx.motion_density, ctx.backward_motion);
            match approach {
                DualApproach::One if density.is_none() => return Err(StepError::MissingDualMotion(1)),
                DualApproach::Three if backward.is_none() => return Err(StepError::MissingDualMotion(3)),
                _ => {}
            }
            let dual = *dual;
            let d = layout.dual.clone();
            let aux_offset = self.dual_aux.len();
            self.kinds.push((d.clone(), SampleKind::Dual, aux_offset));
            self.dual_aux.resize(aux_offset + d.len(), [f32::NEG_INFINITY, f32::NAN]);
            let aux = &mut self.dual_aux[aux_offset..];
            let (x, y, th, w) = self.set.arrays_mut();
            let streams = self.ws.streams(d.len());
            pipeline::for_each_chunk_aux(
                PosesMut { x: &mut x[d.clone()], y: &mut y[d.clone()], theta: &mut th[d.clone()] },
                &mut w[d],
                aux,
                streams,
                |_, mut poses, w, aux, rng| {
                    // Approach 3 draws the predecessors in batches, so the motion model conditions once per batch.
                    const BATCH: usize = 64;
                    let mut from_buf = [[0.0f64; BATCH]; 3];
                    let mut to_buf = [[0.0f64; BATCH]; 3];
                    let mut log_b_buf = [0.0f64; BATCH];
                    for (i, (w, aux)) in w.iter_mut().zip(aux.iter_mut()).enumerate() {
                        let k = i % BATCH;
                        if approach == DualApproach::Three && k == 0 {
                            let n = BATCH.min(poses.len() - i);
                            let [tx, ty, tt] = &mut to_buf;
                            for ((x, y), t) in tx[..n].iter_mut().zip(&mut ty[..n]).zip(&mut tt[..n]) {
                                let p = dual.sample(dprep, rng);
                                (*x, *y, *t) = (p.x, p.y, p.theta);
                            }
                            let [fx, fy, ft] = &mut from_buf;
                            if let Some(backward) = backward {
                                backward.sample_backward_batch(
                                    action,
                                    crate::particles::Poses::new(&to_buf[0][..n], &to_buf[1][..n], &to_buf[2][..n]),
                                    PosesMut::new(&mut fx[..n], &mut fy[..n], &mut ft[..n]),
                                    rng,
                                );
                            }
                            tree_log_densities(tree, [&fx[..n], &fy[..n], &ft[..n]], &mut log_b_buf[..n]);
                        }
                        let to = if approach == DualApproach::Three {
                            Pose2 { x: to_buf[0][k], y: to_buf[1][k], theta: to_buf[2][k] }
                        } else {
                            dual.sample(dprep, rng)
                        };
                        // The slot's prior weight (approach 1: its own particle's) and the prior factor ln b.
                        let (base, log_b) = match approach {
                            DualApproach::One => {
                                (*w, density.map_or(f64::NEG_INFINITY, |m| m.log_density(&to, &poses.get(i), action)))
                            }
                            DualApproach::Two => (slot_prior, tree.map_or(f64::NEG_INFINITY, |t| t.log_density(&to))),
                            DualApproach::Three => (slot_prior, log_b_buf[k]),
                        };
                        let log_q = match weighting {
                            UsedWeighting::Constant(_) => f64::NAN,
                            _ => dual.log_density(dprep, &to).unwrap_or(f64::NAN),
                        };
                        let v = base
                            + log_b
                            + match weighting {
                                UsedWeighting::Constant(log_c) => log_c,
                                UsedWeighting::PerSample => -log_q,
                                UsedWeighting::Balance => -log_add_exp(log_1m_phi + log_b, log_phi + log_q),
                                // ln b − ln q̄ capped at −ln(1 − φ); the factor ln b is added above.
                                UsedWeighting::Truncated => -log_q.max(log_b + log_1m_phi),
                            };
                        *w = if v.is_nan() || v == f64::INFINITY { f64::NEG_INFINITY } else { v };
                        *aux = [(base - slot_prior + log_b) as f32, log_q as f32];
                        poses.set(i, to);
                    }
                },
            );
        }
        // Balance heuristic, approach 2: the regular samples' weights divide by the mixture density too (approaches
        // 1 and 3 did it while propagating).
        if let (Some((dual, dprep)), Some(DualApproach::Two)) = (balance, approach) {
            let tree = self.tree.as_ref();
            let r = layout.regular.clone();
            let (x, y, th, w) = self.set.arrays_mut();
            let (x, y, th, w) = (&x[r.clone()], &y[r.clone()], &th[r.clone()], &mut w[r]);
            w.par_chunks_mut(CHUNK).enumerate().for_each(|(k, w)| {
                let c = k * CHUNK..k * CHUNK + w.len();
                let mut log_b = [0.0f64; CHUNK];
                tree_log_densities(tree, [&x[c.clone()], &y[c.clone()], &th[c]], &mut log_b[..w.len()]);
                for (j, w) in w.iter_mut().enumerate() {
                    let i = k * CHUNK + j;
                    let p = Pose2 { x: x[i], y: y[i], theta: th[i] };
                    let b = log_b[j];
                    let q = dual.log_density(dprep, &p).unwrap_or(f64::NEG_INFINITY);
                    let v = *w + b - log_add_exp(log_1m_phi + b, log_phi + q);
                    *w = if v.is_nan() || v == f64::INFINITY { f64::NEG_INFINITY } else { v };
                }
            });
        }
        predict_us += micros(t_dual);
        report.timing.predict_us += predict_us;

        // Correction: log w += log p(o | x′) for the corrected slots.
        let t_correct = Instant::now();
        let c = layout.corrected.clone();
        let stats = {
            let (x, y, th, w) = self.set.arrays_mut();
            pipeline::reweight(
                ctx.sensor,
                &cond.sensor,
                crate::particles::Poses { x: &x[c.clone()], y: &y[c.clone()], theta: &th[c.clone()] },
                &mut w[c.clone()],
                &mut self.scratch[c.clone()],
                &mut self.ws,
            )
        };
        // Slots outside the corrected range (dual samples with a constant factor) count when finite.
        let uncorrected = c.end..layout.dual.end.max(c.end);
        let mut alive = stats.alive;
        for i in uncorrected {
            self.scratch[i] = 0;
            if self.set.log_weights()[i].is_finite() {
                alive += 1;
            }
        }
        report.n_invalid_likelihoods += stats.invalid;
        report.n_zero_weights += stats.zero;
        report.n_regular += layout.regular.len();
        report.n_random += layout.random.len();
        report.n_dual += layout.dual.len();
        report.timing.correct_us += micros(t_correct);
        Ok(alive)
    }

    /// Records the dual samples' share of the unnormalised weights and the part of it owed to the belief's
    /// uniform floor (`log_floor` = ln(ε / V)), and applies [`DualShare::CapFloor`]: when the floor parts carry
    /// more than the dual samples' share of the slots, `k / n`, they are scaled down to carry exactly that (module
    /// documentation). Returns whether any weight changed.
    fn apply_dual_share(&mut self, share: DualShare, log_floor: f64, diag: &mut WeightDiagnostics) -> bool {
        if !self.kinds.iter().any(|(_, k, _)| *k == SampleKind::Dual) {
            return false;
        }
        let w = self.set.log_weights();
        let n = w.len() as f64;
        let (mut dual, mut rest) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut n_dual = 0usize;
        for (range, kind, _) in &self.kinds {
            let lse = pipeline::summarize(&w[range.clone()], &mut self.ws).log_sum;
            if *kind == SampleKind::Dual {
                dual = log_add_exp(dual, lse);
                n_dual += range.len();
            } else {
                rest = log_add_exp(rest, lse);
            }
        }
        let total = log_add_exp(dual, rest);
        if !total.is_finite() {
            return false;
        }
        diag.dual_weight_joint = (dual - total).exp();
        // A dual sample's weight splits in proportion to its prior factor b = (belief part) + ε / V: the floor part
        // is its weight times (ε / V) / b, the supported part the rest.
        // `ln b` is kept in single precision: a prior factor within its rounding (a relative 10⁻⁶ of ln b, padded to
        // 10⁻⁴) of the floor is all floor, or the rounding would leave a spurious supported part.
        let log_f = |aux: &[f32; 2]| {
            let d = log_floor - f64::from(aux[0]);
            if d > -1e-4 * log_floor.abs().max(1.0) { 0.0 } else { d }
        };
        let (mut floor, mut supported) = (f64::NEG_INFINITY, rest);
        for (range, kind, offset) in &self.kinds {
            if *kind == SampleKind::Dual {
                for (i, a) in range.clone().zip(&self.dual_aux[*offset..]) {
                    let lf = log_f(a);
                    floor = log_add_exp(floor, w[i] + lf);
                    supported = log_add_exp(supported, w[i] + (-lf.exp()).ln_1p());
                }
            }
        }
        diag.floor_weight_joint = (floor - total).exp();
        let target = n_dual as f64 / n;
        if share == DualShare::Joint
            || !(floor.is_finite() && supported.is_finite())
            || target >= 1.0
            || floor - total <= target.ln()
        {
            return false;
        }
        // Scale the floor parts by λ so that they carry `target` of the total: λ F / (λ F + S) = target.
        let log_lambda = target.ln() - (-target).ln_1p() + supported - floor;
        let w = self.set.log_weights_mut();
        for (range, kind, offset) in &self.kinds {
            if *kind == SampleKind::Dual {
                for (i, a) in range.clone().zip(&self.dual_aux[*offset..]) {
                    let lf = log_f(a);
                    w[i] = log_add_exp(w[i] + (-lf.exp()).ln_1p(), log_lambda + w[i] + lf);
                }
            }
        }
        true
    }

    /// The weight diagnostics of the normalised set: shares, the heaviest sample and the heaviest dual sample with
    /// its factors (its likelihood evaluated again, one pose).
    fn weight_diagnostics<S: SensorModel, D: DualSampler>(
        &self,
        sensor: &S,
        cond: &Conditioned<'_, S, D>,
    ) -> WeightDiagnostics {
        let w = self.set.log_weights();
        let mut out = WeightDiagnostics::default();
        let (mut imax, mut wmax) = (0usize, f64::NEG_INFINITY);
        for (i, &v) in w.iter().enumerate() {
            if v > wmax {
                (imax, wmax) = (i, v);
            }
        }
        out.max_weight = if wmax.is_finite() { wmax.exp() } else { 0.0 };
        out.max_weight_kind =
            self.kinds.iter().find(|(r, _, _)| r.contains(&imax)).map_or(SampleKind::Regular, |(_, k, _)| *k);
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        let mut heaviest: Option<(usize, usize, f64)> = None; // (slot, aux index, log weight)
        for (range, kind, offset) in &self.kinds {
            if *kind != SampleKind::Dual {
                continue;
            }
            for i in range.clone() {
                if i >= w.len() {
                    break;
                }
                let e = w[i].exp();
                s1 += e;
                s2 += e * e;
                if heaviest.is_none_or(|(_, _, h)| w[i] > h) {
                    heaviest = Some((i, offset + (i - range.start), w[i]));
                }
            }
        }
        out.dual_weight = s1;
        out.dual_ess = if s2 > 0.0 { s1 * s1 / s2 } else { 0.0 };
        if let Some((i, a, lw)) = heaviest {
            let pose = self.set.pose(i);
            let mut ll = [f64::NEG_INFINITY];
            sensor.log_likelihoods(
                &cond.sensor,
                crate::particles::Poses::new(&[pose.x], &[pose.y], &[pose.theta]),
                &mut ll,
            );
            let [log_prior, log_q] =
                self.dual_aux.get(a).map_or([f64::NAN, f64::NAN], |&[b, q]| [f64::from(b), f64::from(q)]);
            out.heaviest_dual = Some(DualFactors {
                weight: if lw.is_finite() { lw.exp() } else { 0.0 },
                log_prior,
                log_likelihood: ll[0],
                log_proposal: (!log_q.is_nan()).then_some(log_q),
            });
        }
        out
    }

    /// Replaces `n_reset` uniformly chosen samples by sensor-drawn ones with weight `u(x′) · F` (module
    /// documentation); returns whether any of them got a finite weight.
    fn sensor_reset<M, S, D, U>(
        &mut self,
        ctx: &StepContext<'_, M, S, D, U>,
        sensor_prep: &S::Prepared,
        dual: &D,
        dprep: &D::Prepared,
        weighting: UsedWeighting,
        n_reset: usize,
    ) -> bool
    where
        M: MotionModel,
        S: SensorModel,
        D: DualSampler<Reading = S::Reading>,
        U: Proposal,
    {
        let n = self.set.len();
        if n_reset < n {
            choose_tail(&mut self.set, &mut self.rng, n_reset);
        }
        let r = n - n_reset..n;
        let slot_prior = -(n as f64).ln();
        let uniform = ctx.uniform;
        {
            let (x, y, th, w) = self.set.arrays_mut();
            self.ws.fill_streams(&mut self.rng, r.len());
            let streams = self.ws.streams(r.len());
            for_each_chunk(
                PosesMut { x: &mut x[r.clone()], y: &mut y[r.clone()], theta: &mut th[r.clone()] },
                &mut w[r.clone()],
                streams,
                |_, mut poses, w, rng| {
                    for (i, w) in w.iter_mut().enumerate() {
                        let to = dual.sample(dprep, rng);
                        let factor = match weighting {
                            UsedWeighting::Constant(log_c) => log_c,
                            UsedWeighting::PerSample | UsedWeighting::Balance | UsedWeighting::Truncated => {
                                -dual.log_density(dprep, &to).unwrap_or(f64::INFINITY)
                            }
                        };
                        let v = slot_prior + uniform.log_density(&to) + factor;
                        *w = if v.is_nan() || v == f64::INFINITY { f64::NEG_INFINITY } else { v };
                        poses.set(i, to);
                    }
                },
            );
        }
        if !matches!(weighting, UsedWeighting::Constant(_)) {
            let (x, y, th, w) = self.set.arrays_mut();
            self.scratch.resize(n, 0);
            let stats = pipeline::reweight(
                ctx.sensor,
                sensor_prep,
                crate::particles::Poses { x: &x[r.clone()], y: &y[r.clone()], theta: &th[r.clone()] },
                &mut w[r.clone()],
                &mut self.scratch[r.clone()],
                &mut self.ws,
            );
            pipeline::kill_flagged(&mut w[r.clone()], &self.scratch[r]);
            stats.alive > 0
        } else {
            self.set.log_weights()[r].iter().any(|w| w.is_finite())
        }
    }
}

/// `ln φ` and `ln (1 − φ)` of a Mixture-MCL step.
#[derive(Clone, Copy, Debug)]
struct MixtureWeights {
    log_phi: f64,
    log_1m_phi: f64,
}

/// Propagates the regular samples of dual approach 1 or 3 under the balance heuristic: each pose `x` becomes
/// `x′ ~ p(x′ | x, a)` (the same draws as [`pipeline::propagate_with`]) and its log weight gains
/// `ln ℓ − ln((1 − φ) ℓ + φ q̄(x′))`, where `ℓ` is the pair's regular proposal factor: `p(x′ | x, a)` for approach
/// 1, the belief tree at the ancestor `x` for approach 3 (module documentation).
#[allow(clippy::too_many_arguments)]
fn propagate_balanced<M: MotionModel, D: DualSampler>(
    motion: &M,
    density: Option<&dyn MotionDensity<Action = M::Action>>,
    action: &M::Action,
    approach: DualApproach,
    tree: Option<&BeliefTree>,
    dual: &D,
    dprep: &D::Prepared,
    mix: MixtureWeights,
    poses: PosesMut<'_>,
    log_w: &mut [f64],
    streams: &mut [Rng],
) {
    for_each_chunk(poses, log_w, streams, |_, mut poses, w, rng| {
        let n = w.len();
        // The ancestors, and for approach 3 the tree's density at them, before the motion overwrites them.
        let mut from = [[0.0f64; CHUNK]; 3];
        let mut log_l = [0.0f64; CHUNK];
        let [fx, fy, ft] = &mut from;
        for (i, ((x, y), t)) in fx[..n].iter_mut().zip(&mut fy[..n]).zip(&mut ft[..n]).enumerate() {
            let p = poses.get(i);
            (*x, *y, *t) = (p.x, p.y, p.theta);
        }
        if approach == DualApproach::Three {
            tree_log_densities(tree, [&from[0][..n], &from[1][..n], &from[2][..n]], &mut log_l[..n]);
        }
        motion.sample(action, poses.reborrow(), rng);
        for (i, w) in w.iter_mut().enumerate() {
            let to = poses.get(i);
            if approach == DualApproach::One {
                let anc = Pose2 { x: from[0][i], y: from[1][i], theta: from[2][i] };
                log_l[i] = density.map_or(f64::NEG_INFINITY, |m| m.log_density(&to, &anc, action));
            }
            let q = dual.log_density(dprep, &to).unwrap_or(f64::NEG_INFINITY);
            let v = *w + log_l[i] - log_add_exp(mix.log_1m_phi + log_l[i], mix.log_phi + q);
            *w = if v.is_nan() || v == f64::INFINITY { f64::NEG_INFINITY } else { v };
        }
    });
}

/// `ln b` of the belief tree at each pose of `[x, y, θ]` (−∞ everywhere without a tree), a batch at a time.
fn tree_log_densities(tree: Option<&BeliefTree>, [x, y, th]: [&[f64]; 3], out: &mut [f64]) {
    match tree.map(|t| t.log_density_batch(x, y, th, out)) {
        Some(Ok(())) => {}
        // No tree, or slices of unequal length (not produced here): the density is unknown, so nothing is owed to
        // the belief.
        _ => out.fill(f64::NEG_INFINITY),
    }
}

/// Moves `k` uniformly chosen slots to the end of the set (partial Fisher–Yates), so that the last `k` slots are a
/// uniformly random subset.
fn choose_tail(set: &mut ParticleSet, rng: &mut Rng, k: usize) {
    let n = set.len();
    for t in 0..k.min(n) {
        let hi = n - t;
        let j = rng.random_range(0..hi);
        set.swap(j, hi - 1);
    }
}

fn binomial(rng: &mut Rng, n: usize, p: f64) -> usize {
    if p <= 0.0 || n == 0 {
        return 0;
    }
    if p >= 1.0 {
        return n;
    }
    Binomial::new(n as u64, p).map_or(0, |b| b.sample(rng) as usize)
}

#[inline]
fn micros(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e6
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::{ToyDual, ToyMotion, ToySensor};
    use crate::{UniformBox, seeded};

    /// Bit patterns of the particle set after a few steps of `algorithm` at `m` particles on `threads` threads.
    fn run(algorithm: Algorithm, m: usize, threads: usize) -> Vec<u64> {
        let motion = ToyMotion::new([0.05, 0.05, 0.02]).unwrap();
        let sensor = ToySensor::new([0.1, 0.1, 0.05]).unwrap();
        let dual = ToyDual::new([0.1, 0.1, 0.05]).unwrap();
        let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
        let uniform = UniformBox::new(root).unwrap();
        let ctx = StepContext::new(&motion, &sensor, &uniform, root).with_dual(&dual);
        let config = FilterParams { algorithm, particles: m, ..Default::default() }.validate().unwrap();
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut filter = ParticleFilter::new(config, 3);
            filter.init_gaussian(Pose2::new(3.0, 3.0, 0.0), 1.0, 0.5).unwrap();
            let mut world = seeded(4);
            let u = [0.2, 0.1, 0.01];
            let mut truth = Pose2::new(3.0, 3.0, 0.0);
            for _ in 0..3 {
                truth = Pose2::new(truth.x + u[0], truth.y + u[1], truth.theta + u[2]);
                filter.step(&ctx, &u, &sensor.simulate(&truth, &mut world)).unwrap();
            }
            let s = filter.particles();
            let p = s.poses();
            (0..s.len()).flat_map(|i| [p.x[i], p.y[i], p.theta[i], s.log_weights()[i]].map(f64::to_bits)).collect()
        })
    }

    #[test]
    fn large_sets_are_identical_on_one_and_two_threads() {
        // Above the sizes at which belief trees split in parallel and resampling leaves cross-chunk leftovers.
        for algorithm in [Algorithm::Mcl, Algorithm::Mixture, Algorithm::Mixture2] {
            let one = run(algorithm, 10_000, 1);
            assert_eq!(one.len(), 40_000);
            assert!(one == run(algorithm, 10_000, 2), "{algorithm}: 1 and 2 threads differ");
        }
    }
}
