//! What one filter step reports: counts, effective sample sizes, the marginal-likelihood estimate, degeneracy and
//! recovery, and timing. The step computes; the caller decides what to log, plot or assert.

use mcl_density_tree::BeliefTreeError;
use mcl_geometry::PoseBox;
use thiserror::Error;

/// The dual weighting a step actually used (after resolving [`crate::DualWeighting::Auto`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UsedWeighting {
    /// `c · b` with this `ln c`.
    Constant(f64),
    /// `b · p(o | x′) / q̄(x′)`.
    PerSample,
    /// The balance heuristic: every sample divided by the density of the whole mixture proposal.
    Balance,
    /// `PerSample` with each dual factor `b / q̄` capped at `1 / (1 − φ)`.
    Truncated,
}

/// The kind of a sample in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SampleKind {
    /// Resampled and propagated by the motion model.
    #[default]
    Regular,
    /// Drawn from the uniform proposal (mcl-random, augmented).
    Random,
    /// Drawn from the dual sampler.
    Dual,
    /// Replaced by sensor resetting.
    SensorReset,
}

/// The factors of one dual sample's importance weight, as logarithms (see the filter's module documentation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DualFactors {
    /// Its normalised weight in the posterior.
    pub weight: f64,
    /// `ln b`: the prior factor of the dual approach (approach 1: `ln p(x′ | x, a)` plus the slot's prior weight
    /// relative to `1/n`; approach 2: the predictive tree at x′; approach 3: the tree of `Bel(x_{t−1})` at the
    /// backward sample x).
    pub log_prior: f64,
    /// `ln p(o | x′)`.
    pub log_likelihood: f64,
    /// `ln q̄(x′)`, if the sampler knows its density.
    pub log_proposal: Option<f64>,
}

/// Where the posterior's weight went in one step: the share of each kind of sample and the heaviest sample.
/// Computed from the normalised weights at the end of the step (before a re-initialisation).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WeightDiagnostics {
    /// Total normalised weight carried by the dual samples (0 without dual samples).
    pub dual_weight: f64,
    /// The dual samples' total weight had all samples been normalised together (before [`crate::DualShare`]).
    pub dual_weight_joint: f64,
    /// The part of it owed to the belief's uniform floor, `ε / V` of the prior factor `b` (before the rule).
    pub floor_weight_joint: f64,
    /// Effective sample size of the dual samples alone, `(Σ w)² / Σ w²` over them (0 without dual samples).
    pub dual_ess: f64,
    /// The largest normalised weight of any sample.
    pub max_weight: f64,
    /// The kind of the sample carrying it.
    pub max_weight_kind: SampleKind,
    /// The heaviest dual sample and its factors, if dual samples were drawn.
    pub heaviest_dual: Option<DualFactors>,
}

/// What the filter did about a degenerate or failing update.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Recovery {
    /// Nothing was needed.
    #[default]
    None,
    /// No sample got a finite weight: the predicted samples were kept with their prior weights.
    KeptPrior,
    /// Sensor resetting replaced this many samples by sensor-drawn ones.
    SensorReset(usize),
    /// After too many consecutive degenerate updates the set was re-drawn from the uniform proposal.
    Reinitialized,
}

/// Wall-clock time of the parts of one step, in microseconds (`std::time::Instant`). Reported, never asserted.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTiming {
    /// The whole step.
    pub total_us: f64,
    /// Normalising, resampling (including KLD draws) and choosing which samples are regular, dual or random.
    pub resample_us: f64,
    /// Building belief trees (dual approaches 2 and 3).
    pub tree_us: f64,
    /// Prediction: motion sampling, dual and random draws with their prior factors.
    pub predict_us: f64,
    /// Correction: sensor likelihoods, weights, sensor resetting, normalisation.
    pub correct_us: f64,
}

/// The outcome of one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Number of particles after the step.
    pub n_particles: usize,
    /// Effective sample size `1 / Σ wᵢ²` of the weights entering the step (the resampling decision's input).
    pub ess_before_resampling: f64,
    /// Whether the step resampled.
    pub resampled: bool,
    /// Effective sample size of the posterior the step produced.
    pub ess: f64,
    /// `ln Σᵢ w̄ᵢ · ℓᵢ`: the log of the mean unnormalised weight, where `w̄ᵢ` are the normalised prior weights of the
    /// slots and `ℓᵢ` the likelihood ratios; with proper importance weights (regular samples, `PerSample` dual
    /// weights) this estimates the marginal likelihood `p(oₜ | o₁..ₜ₋₁, a…)`. −∞ when degenerate.
    pub log_mean_weight: f64,
    /// Samples drawn by regular MCL (resample + propagate).
    pub n_regular: usize,
    /// Samples drawn by the dual sampler.
    pub n_dual: usize,
    /// Samples drawn from the uniform proposal (mcl-random, augmented).
    pub n_random: usize,
    /// Samples replaced by sensor resetting.
    pub n_sensor_reset: usize,
    /// The algorithm wanted dual samples but the sampler proposed none for this reading (`prepare` returned
    /// `None`); only regular samples were used.
    pub dual_unavailable: bool,
    /// The dual weighting used, if dual samples were drawn.
    pub weighting: Option<UsedWeighting>,
    /// Likelihoods that were NaN or +∞ (treated as −∞).
    pub n_invalid_likelihoods: usize,
    /// Samples whose weight became zero (log −∞) in the correction, including the invalid ones.
    pub n_zero_weights: usize,
    /// No sample got a finite weight from the correction.
    pub degenerate: bool,
    /// What was done about it (or about a low likelihood, for sensor resetting).
    pub recovery: Recovery,
    /// Augmented MCL's injection probability max(0, 1 − w_fast / w_slow) used this step (0 otherwise).
    pub injection_probability: f64,
    /// KLD-sampling: number of occupied histogram bins (0 without KLD).
    pub kld_bins: usize,
    /// How the posterior's weight splits between the kinds of samples, and the heaviest samples.
    pub weights: WeightDiagnostics,
    /// Timing.
    pub timing: StepTiming,
}

/// A step that could not run. The particle set is left unchanged.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StepError {
    /// The filter has no particles yet; call one of the `init_*` methods.
    #[error("the filter has no particles; initialise it first")]
    NotInitialized,
    /// The context's root box is degenerate.
    #[error("the step context's root box is degenerate or not finite: {0:?}")]
    BadRootBox(PoseBox),
    /// The algorithm needs a dual sampler and the context has none.
    #[error("algorithm `{0}` needs a dual sampler in the step context")]
    MissingDualSampler(&'static str),
    /// The dual approach pairs dual samples with predecessors (approaches 1 and 3) and the context's motion model
    /// came without its density and backward sampler ([`crate::StepContext::with_dual_sampler`]).
    #[error(
        "dual approach {0} needs the motion model's density and backward sampler: build the step context with          `with_dual` (the motion model must implement `DualMotion`)"
    )]
    MissingDualMotion(u8),
    /// `PerSample` dual weighting was requested but the dual sampler does not know its density.
    #[error("dual weighting `per-sample` needs a dual sampler that knows its density (log_density returned None)")]
    UnknownDualDensity,
    /// A belief tree could not be built.
    #[error("belief tree: {0}")]
    Tree(#[from] BeliefTreeError),
}
