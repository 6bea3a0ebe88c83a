//! Filter parameters: what a user writes ([`FilterParams`], serde-friendly, nav2_amcl names where the concept is the
//! same) and the validated model the filter runs on ([`FilterConfig`]).

use crate::resample::ResampleMethod;
use mcl_density_tree::{BeliefTreeConfig, BeliefTreeError};
use std::fmt;
use std::str::FromStr;
use std::time::Duration;
use thiserror::Error;

/// The filters of the article and its baselines, by the names used on the command line and in every CSV.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum Algorithm {
    /// `mcl`: regular MCL (Table 1).
    #[default]
    Mcl,
    /// `dual`: dual MCL with approach 3 (Table 2).
    Dual,
    /// `dual1`: dual MCL with approach 1 (eqs. 17–19).
    Dual1,
    /// `dual2`: dual MCL with approach 2 (eqs. 20–21).
    Dual2,
    /// `mixture`: Mixture-MCL with approach 3 (Table 3).
    Mixture,
    /// `mixture2`: Mixture-MCL with approach 2.
    Mixture2,
    /// `mcl-random`: MCL with a fixed fraction of samples drawn uniformly each step (the article's Figs. 16, 18).
    McLRandom,
    /// `augmented`: Augmented MCL (Probabilistic Robotics table 8.3; ROS `recovery_alpha_slow/fast`).
    Augmented,
    /// `sensor-resetting`: Sensor Resetting Localization (Lenser and Veloso 2000).
    SensorResetting,
    /// `kld`: MCL with KLD-sampling (Fox 2003).
    Kld,
}

impl Algorithm {
    /// Every algorithm, in the order of the experiments' tables.
    pub const ALL: [Algorithm; 10] = [
        Algorithm::Mcl,
        Algorithm::Dual,
        Algorithm::Dual1,
        Algorithm::Dual2,
        Algorithm::Mixture,
        Algorithm::Mixture2,
        Algorithm::McLRandom,
        Algorithm::Augmented,
        Algorithm::SensorResetting,
        Algorithm::Kld,
    ];

    /// The command-line name.
    pub fn name(&self) -> &'static str {
        match self {
            Algorithm::Mcl => "mcl",
            Algorithm::Dual => "dual",
            Algorithm::Dual1 => "dual1",
            Algorithm::Dual2 => "dual2",
            Algorithm::Mixture => "mixture",
            Algorithm::Mixture2 => "mixture2",
            Algorithm::McLRandom => "mcl-random",
            Algorithm::Augmented => "augmented",
            Algorithm::SensorResetting => "sensor-resetting",
            Algorithm::Kld => "kld",
        }
    }

    /// The dual approach the name implies, for the dual and mixture families.
    pub fn default_dual_approach(&self) -> Option<DualApproach> {
        match self {
            Algorithm::Dual | Algorithm::Mixture => Some(DualApproach::Three),
            Algorithm::Dual1 => Some(DualApproach::One),
            Algorithm::Dual2 | Algorithm::Mixture2 => Some(DualApproach::Two),
            _ => None,
        }
    }
}

impl fmt::Display for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An algorithm name that is not one of [`Algorithm::ALL`].
#[derive(Debug, Error, Clone, PartialEq, Eq)]
#[error(
    "unknown algorithm `{0}` (expected one of mcl, dual, dual1, dual2, mixture, mixture2, mcl-random, augmented, \
     sensor-resetting, kld)"
)]
pub struct UnknownAlgorithm(pub String);

impl FromStr for Algorithm {
    type Err = UnknownAlgorithm;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Algorithm::ALL.into_iter().find(|a| a.name() == s).ok_or_else(|| UnknownAlgorithm(s.to_string()))
    }
}

/// How dual samples get their importance factors (the article's §4.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum DualApproach {
    /// Approach 1 (eqs. 17–19): pair x′ ~ q̄ with x ~ Bel(x_{t−1}); weight p(x′ | x, a).
    One,
    /// Approach 2 (eqs. 20–21): weight = density tree of the predictive belief at x′.
    Two,
    /// Approach 3 (eqs. 22–26): backward-sample x ~ p(x′ | x, a) / π(x′ | a); weight = density tree of
    /// Bel(x_{t−1}) at x.
    Three,
}

/// How dual importance factors are made comparable with the regular ones, `p(o | x′)` (§4.3).
///
/// Writing `b` for the approach's prior factor (approach 1: `p(x′ | x, a)`, eq. 19; approach 2: the predictive
/// density at x′, eq. 21; approach 3: `Bel(x)` at the backward sample x, eq. 26), the target/proposal ratios of the
/// article are, up to the common η:
///
/// - regular sample (eq. 15): `p(o | x′)`;
/// - dual sample (eqs. 19, 21, 26): `π(o) · π(x′ | a) · b` (π(x′ | a) appears in approach 3 only; it is 1 for the
///   odometry model and for any motion that is a rigid transform plus noise, since then `∫ p(x′ | x, a) dx = 1`).
///
/// `π(o) = ∫ p(o | x) dx` is unknown in general. The weightings:
///
/// - [`DualWeighting::Constant`]: the article's choice, "we approximate π(o)π(x′|a) by a constant": dual weight
///   `c · b`, with `ln c` given.
/// - [`DualWeighting::PerSample`]: for an exact dual sampler `q̄(x′) = p(o | x′) / π(o)` (eq. 16), so
///   `π(o) = p(o | x′) / q̄(x′)` at every sample, and the dual weight is `b · p(o | x′) / q̄(x′)`. This is the exact
///   target/proposal ratio for *any* proposal density q̄ (the proposal of the pair is `q̄(x′) · Bel(x)` in approach
///   1, `q̄(x′)` in approach 2, `q̄(x′) · p(x′ | x, a) / π(x′ | a)` in approach 3), so it stays right when the
///   sampler is only approximate, as long as it knows its own density ([`crate::DualSampler::log_density`]).
/// - [`DualWeighting::Balance`] (beyond the article; Veach and Guibas 1995, "balance heuristic"): every Mixture-MCL
///   sample, regular or dual, is weighted by target over the density of the *whole* mixture proposal, so that its
///   weight no longer depends on which of the two proposals drew it: `p(o | x′) · ℓ / ((1 − φ) ℓ + φ q̄(x′))`, with
///   `ℓ` the regular proposal's factor (approach 1: `p(x′ | x, a)` at the slot's particle; approach 2: the
///   predictive tree at x′; approach 3: the belief tree at the predecessor, the ancestor of a regular sample or the
///   backward sample of a dual one; see the filter's module documentation). Every weight is then at most
///   `p(o | x′) / (1 − φ)`, and a dual sample inside the belief weighs what a regular sample there weighs instead of
///   `b / q̄` times that. It needs q̄ at every sample (the sampler must know its density, checked at each step) and,
///   for approaches 2 and 3, regular samples drawn from the belief: a step that does not resample uses `PerSample`.
///   Other algorithms than Mixture-MCL use `PerSample` (with φ = 1 the two coincide).
/// - [`DualWeighting::Truncated`] (truncated importance sampling): `PerSample`, except that a dual sample's factor
///   `b / q̄(x′)` is capped at `1 / (1 − φ)`, the largest factor the balance heuristic gives any sample. It removes
///   the case where one dual sample inside a tight belief weighs `b / q̄` regular samples (the filter's module
///   documentation) without touching the regular samples' weights. The cap acts only where the belief is denser
///   than the sampler, i.e. where the regular samples already cover the posterior; the bias it leaves is the
///   dual set's shortfall there.
/// - [`DualWeighting::Auto`] (the default): when the sampler knows its density, `Balance` for Mixture-MCL and
///   `PerSample` for the other algorithms; `Constant` otherwise. Neither needs tuning, and both stay right for
///   approximate samplers, whereas a good constant is the unknown π(o), which for range sensors changes by many
///   orders of magnitude from one reading to the next. With small sets (50 samples, landmark global
///   localisation) `Truncated` is better for approach 3, whose balance factor is the belief tree at the ancestors;
///   on real logs `Balance` is the safer one (docs/experiments.md, "Dual weights").
/// - [`DualShare`] bounds, separately, what the belief's uniform floor can give the dual samples.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum DualWeighting {
    /// `Balance` (Mixture-MCL) or `PerSample` (the others) if the dual sampler knows its density, else
    /// `Constant { log_c }`.
    Auto {
        /// ln c used when the sampler does not know its density.
        log_c: f64,
    },
    /// The article's constant factor: dual weight `c · b`.
    Constant {
        /// ln c, the logarithm of the constant standing for π(o)·π(x′|a).
        log_c: f64,
    },
    /// Dual weight `b · p(o | x′) / q̄(x′)`; the step fails if the sampler does not know q̄.
    PerSample,
    /// Every sample weighted by target / full mixture proposal (Mixture-MCL, any approach).
    Balance,
    /// `PerSample` with every dual weight capped at the balance heuristic's bound `p(o | x′) / (1 − φ)` times the
    /// slot's prior weight: a dual sample never weighs more than about one regular sample at the same pose
    /// (Mixture-MCL; the other algorithms use `PerSample`).
    Truncated,
}

impl Default for DualWeighting {
    fn default() -> Self {
        DualWeighting::Auto { log_c: 0.0 }
    }
}

/// How much of the posterior Mixture-MCL's dual samples may carry after a step (see the filter's module
/// documentation, "How one dual sample can carry the whole set").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum DualShare {
    /// All samples normalised together, as Table 3 does: the dual samples carry whatever their weights say.
    Joint,
    /// Normalised together, but the weight the dual samples owe to the belief tree's uniform floor (the prior mass
    /// ε that the tree spreads over the whole root box, the only prior the belief gives to places it does not
    /// cover) is capped at their share of the slots, `k / n` (about φ). Dual samples inside the belief's support
    /// keep their weights. Dual approach 1 has no floor, so the rule never acts there.
    #[default]
    CapFloor,
}

/// Everything a user sets, with the names of ROS nav2_amcl where the concept is the same. Validate it into a
/// [`FilterConfig`] with [`FilterParams::validate`]. Unknown keys are refused when deserialising.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(default, deny_unknown_fields))]
pub struct FilterParams {
    /// The algorithm (the names of [`Algorithm::name`]).
    pub algorithm: Algorithm,
    /// m: number of particles of the fixed-size filters, and of the initial set of KLD and any-time filters.
    pub particles: usize,
    /// φ: probability that a sample of Mixture-MCL is drawn by the dual (§4.3; the article uses 0.1).
    pub mixing_ratio: f64,
    /// Replaces the dual approach the algorithm name implies (dual and mixture families only), e.g. Mixture-MCL
    /// with approach 1, which has no command-line name.
    pub dual_approach: Option<DualApproach>,
    /// How dual weights are made comparable with regular ones.
    pub dual_weighting: DualWeighting,
    /// How much of the posterior the dual samples may owe to the belief's uniform floor (Mixture-MCL).
    pub dual_share: DualShare,
    /// The resampling scheme.
    pub resample_method: ResampleMethod,
    /// Selective resampling: resample when ESS < threshold · n; 1 resamples every step (the article's tables), 0
    /// never. KLD and any-time filters resample every step.
    pub resample_threshold: f64,
    /// `mcl-random`: fraction of each step's samples drawn from the uniform proposal, in [0, 1].
    pub random_fraction: f64,
    /// `augmented`: α_slow, rate of the slow average of the mean weight (nav2 `recovery_alpha_slow`).
    pub recovery_alpha_slow: f64,
    /// `augmented`: α_fast, rate of the fast average (nav2 `recovery_alpha_fast`); 0 < α_slow < α_fast ≤ 1.
    pub recovery_alpha_fast: f64,
    /// `sensor-resetting`: natural log of the mean-likelihood threshold below which samples are replaced by
    /// sensor-drawn ones. Likelihoods are densities of the reading, so this depends on the sensor model.
    pub sensor_reset_log_threshold: f64,
    /// Lower bound on the particle count of KLD and any-time filters (nav2 `min_particles`).
    pub min_particles: usize,
    /// Upper bound on the particle count of KLD and any-time filters (nav2 `max_particles`).
    pub max_particles: usize,
    /// KLD ε: bound on the K-L divergence (nav2 `pf_err`).
    pub pf_err: f64,
    /// KLD confidence 1 − δ in (0, 1) (nav2 `pf_z`); the normal quantile z₁₋δ is computed from it (see
    /// [`crate::kld`] for the nav2 bug of using it as the quantile itself).
    pub pf_z: f64,
    /// KLD bin size in x and y, metres.
    pub kld_bin_xy: f64,
    /// KLD bin size in heading, degrees.
    pub kld_bin_theta_deg: f64,
    /// Apply KLD-sampling on top of the algorithm (implied by `kld`; allowed with the others, e.g. Mixture-MCL).
    pub kld: bool,
    /// Any-time mode: time budget per update in microseconds (§6.4, §8). Samples are drawn in chunks until the
    /// budget is used, at least `min_particles` and at most `max_particles`. Not reproducible run to run.
    pub anytime_budget_us: Option<f64>,
    /// After this many consecutive degenerate updates (no finite weight) the filter re-initialises from the
    /// uniform proposal.
    pub max_degenerate_steps: usize,
    /// Belief trees of dual approaches 2 and 3 (§4.2).
    pub tree: BeliefTreeConfig,
}

impl Default for FilterParams {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::Mcl,
            particles: 1000,
            mixing_ratio: 0.1,
            dual_approach: None,
            dual_weighting: DualWeighting::default(),
            dual_share: DualShare::default(),
            resample_method: ResampleMethod::Systematic,
            resample_threshold: 1.0,
            random_fraction: 0.05,
            recovery_alpha_slow: 0.001,
            recovery_alpha_fast: 0.1,
            sensor_reset_log_threshold: 0.0,
            min_particles: 500,
            max_particles: 2000,
            pf_err: 0.05,
            pf_z: 0.99,
            kld_bin_xy: 0.5,
            kld_bin_theta_deg: 10.0,
            kld: false,
            anytime_budget_us: None,
            max_degenerate_steps: 5,
            tree: BeliefTreeConfig::default(),
        }
    }
}

/// A parameter out of range or a combination the filter cannot run.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ParamsError {
    /// A field's value is out of range.
    #[error("filter parameter `{field}` = {value} is out of range (expected {expected})")]
    Field {
        /// The parameter name.
        field: &'static str,
        /// Its value (as a float).
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Two settings cannot be combined.
    #[error("filter parameters: {0}")]
    Combination(&'static str),
    /// The belief-tree configuration is invalid.
    #[error("filter parameter `tree`: {0}")]
    Tree(#[from] BeliefTreeError),
}

/// Where a step's samples come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sampling {
    /// Every sample by regular MCL.
    Regular,
    /// Every sample by the dual.
    Dual(DualApproach),
    /// Each sample by the dual with probability φ, else regular.
    Mixture {
        /// The dual approach.
        approach: DualApproach,
        /// φ.
        phi: f64,
    },
}

/// Samples injected or replaced to recover from failures (the baselines).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Injection {
    /// None.
    None,
    /// A fixed fraction of each step's samples drawn from the uniform proposal.
    RandomFraction(f64),
    /// Augmented MCL: per-sample injection probability max(0, 1 − w_fast / w_slow).
    Augmented {
        /// α_slow.
        alpha_slow: f64,
        /// α_fast.
        alpha_fast: f64,
    },
    /// Sensor resetting below the mean-likelihood threshold (log).
    SensorReset {
        /// ln of the threshold.
        log_threshold: f64,
    },
}

/// Validated KLD-sampling settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KldConfig {
    /// ε.
    pub epsilon: f64,
    /// z₁₋δ, the standard-normal quantile of the confidence `pf_z`.
    pub z: f64,
    /// Bin size in x and y, metres.
    pub bin_xy: f64,
    /// Bin size in heading, radians.
    pub bin_theta: f64,
    /// Minimum particle count.
    pub min_particles: usize,
    /// Maximum particle count.
    pub max_particles: usize,
}

/// Validated any-time settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnytimeConfig {
    /// Time budget per update.
    pub budget: Duration,
    /// Minimum particle count.
    pub min_particles: usize,
    /// Maximum particle count.
    pub max_particles: usize,
}

/// A validated filter configuration: every field in range, every combination runnable.
#[derive(Clone, Debug, PartialEq)]
pub struct FilterConfig {
    params: FilterParams,
    sampling: Sampling,
    injection: Injection,
    kld: Option<KldConfig>,
    anytime: Option<AnytimeConfig>,
}

impl FilterParams {
    /// Checks every field and combination and resolves the algorithm into its parts.
    pub fn validate(&self) -> Result<FilterConfig, ParamsError> {
        let field = |field, value: f64, expected| Err(ParamsError::Field { field, value, expected });
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        if self.particles == 0 {
            return field("particles", 0.0, ">= 1");
        }
        if !unit(self.mixing_ratio) {
            return field("mixing_ratio", self.mixing_ratio, "in [0, 1]");
        }
        if !unit(self.resample_threshold) {
            return field("resample_threshold", self.resample_threshold, "in [0, 1]");
        }
        if !unit(self.random_fraction) {
            return field("random_fraction", self.random_fraction, "in [0, 1]");
        }
        if !unit(self.recovery_alpha_slow) {
            return field("recovery_alpha_slow", self.recovery_alpha_slow, "in [0, 1]");
        }
        if !unit(self.recovery_alpha_fast) {
            return field("recovery_alpha_fast", self.recovery_alpha_fast, "in [0, 1]");
        }
        if self.sensor_reset_log_threshold.is_nan() || self.sensor_reset_log_threshold == f64::INFINITY {
            return field("sensor_reset_log_threshold", self.sensor_reset_log_threshold, "a number < +inf");
        }
        if self.max_degenerate_steps == 0 {
            return field("max_degenerate_steps", 0.0, ">= 1");
        }
        match self.dual_weighting {
            DualWeighting::Auto { log_c } | DualWeighting::Constant { log_c } if !log_c.is_finite() => {
                return field("dual_weighting.log_c", log_c, "finite");
            }
            _ => {}
        }
        self.tree.validate()?;

        let approach = match (self.algorithm.default_dual_approach(), self.dual_approach) {
            (Some(_), Some(a)) => Some(a),
            (Some(a), None) => Some(a),
            (None, Some(_)) => {
                return Err(ParamsError::Combination("dual_approach applies only to the dual and mixture algorithms"));
            }
            (None, None) => None,
        };
        let sampling = match (self.algorithm, approach) {
            (Algorithm::Dual | Algorithm::Dual1 | Algorithm::Dual2, Some(a)) => Sampling::Dual(a),
            (Algorithm::Mixture | Algorithm::Mixture2, Some(a)) => {
                Sampling::Mixture { approach: a, phi: self.mixing_ratio }
            }
            _ => Sampling::Regular,
        };
        let injection = match self.algorithm {
            Algorithm::McLRandom => Injection::RandomFraction(self.random_fraction),
            Algorithm::Augmented => {
                if !(self.recovery_alpha_slow > 0.0 && self.recovery_alpha_slow < self.recovery_alpha_fast) {
                    return Err(ParamsError::Combination(
                        "augmented needs 0 < recovery_alpha_slow < recovery_alpha_fast <= 1",
                    ));
                }
                Injection::Augmented { alpha_slow: self.recovery_alpha_slow, alpha_fast: self.recovery_alpha_fast }
            }
            Algorithm::SensorResetting => Injection::SensorReset { log_threshold: self.sensor_reset_log_threshold },
            _ => Injection::None,
        };

        let wants_kld = self.kld || self.algorithm == Algorithm::Kld;
        let bounded = wants_kld || self.anytime_budget_us.is_some();
        if bounded {
            if self.min_particles == 0 {
                return field("min_particles", 0.0, ">= 1");
            }
            if self.max_particles < self.min_particles {
                return field("max_particles", self.max_particles as f64, ">= min_particles");
            }
            if self.max_particles > u32::MAX as usize {
                return field("max_particles", self.max_particles as f64, "<= 2^32 - 1");
            }
        }
        if self.particles > u32::MAX as usize {
            return field("particles", self.particles as f64, "<= 2^32 - 1");
        }
        let kld = if wants_kld {
            if !(self.pf_err.is_finite() && self.pf_err > 0.0) {
                return field("pf_err", self.pf_err, "> 0");
            }
            if !(self.pf_z > 0.0 && self.pf_z < 1.0) {
                return field("pf_z", self.pf_z, "a confidence in (0, 1), not a normal quantile");
            }
            if !(self.kld_bin_xy.is_finite() && self.kld_bin_xy > 0.0) {
                return field("kld_bin_xy", self.kld_bin_xy, "> 0");
            }
            if !(self.kld_bin_theta_deg.is_finite() && self.kld_bin_theta_deg > 0.0) {
                return field("kld_bin_theta_deg", self.kld_bin_theta_deg, "> 0");
            }
            Some(KldConfig {
                epsilon: self.pf_err,
                z: crate::kld::inverse_normal_cdf(self.pf_z),
                bin_xy: self.kld_bin_xy,
                bin_theta: self.kld_bin_theta_deg.to_radians(),
                min_particles: self.min_particles,
                max_particles: self.max_particles,
            })
        } else {
            None
        };
        let anytime = match self.anytime_budget_us {
            None => None,
            Some(b) => {
                if !(b.is_finite() && b > 0.0) {
                    return field("anytime_budget_us", b, "> 0");
                }
                if kld.is_some() {
                    return Err(ParamsError::Combination("any-time mode and KLD-sampling both set the particle count"));
                }
                if matches!(
                    sampling,
                    Sampling::Dual(DualApproach::Two) | Sampling::Mixture { approach: DualApproach::Two, .. }
                ) {
                    return Err(ParamsError::Combination(
                        "any-time mode cannot use dual approach 2: its weights need the whole forward phase first",
                    ));
                }
                Some(AnytimeConfig {
                    budget: Duration::from_secs_f64(b * 1e-6),
                    min_particles: self.min_particles,
                    max_particles: self.max_particles,
                })
            }
        };
        Ok(FilterConfig { params: self.clone(), sampling, injection, kld, anytime })
    }
}

impl FilterConfig {
    /// The parameters this configuration was validated from.
    pub fn params(&self) -> &FilterParams {
        &self.params
    }

    /// The algorithm.
    pub fn algorithm(&self) -> Algorithm {
        self.params.algorithm
    }

    /// Where samples come from.
    pub fn sampling(&self) -> Sampling {
        self.sampling
    }

    /// The recovery injection.
    pub fn injection(&self) -> Injection {
        self.injection
    }

    /// KLD settings, if KLD-sampling is on.
    pub fn kld(&self) -> Option<&KldConfig> {
        self.kld.as_ref()
    }

    /// Any-time settings, if the any-time mode is on.
    pub fn anytime(&self) -> Option<&AnytimeConfig> {
        self.anytime.as_ref()
    }

    /// The dual approach in use, if any.
    pub fn dual_approach(&self) -> Option<DualApproach> {
        match self.sampling {
            Sampling::Regular => None,
            Sampling::Dual(a) | Sampling::Mixture { approach: a, .. } => Some(a),
        }
    }

    /// Whether the step needs a dual sampler (dual, mixture and sensor resetting).
    pub fn uses_dual_sampler(&self) -> bool {
        self.dual_approach().is_some() || matches!(self.injection, Injection::SensorReset { .. })
    }

    /// The particle count a (re-)initialisation draws: `particles`, or `max_particles` for KLD and any-time
    /// filters (as amcl, which starts global localisation with its maximum).
    pub fn initial_particles(&self) -> usize {
        if self.kld.is_some() || self.anytime.is_some() { self.params.max_particles } else { self.params.particles }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_match_spec() {
        let names: Vec<String> = Algorithm::ALL.iter().map(|a| a.to_string()).collect();
        assert_eq!(
            names,
            [
                "mcl",
                "dual",
                "dual1",
                "dual2",
                "mixture",
                "mixture2",
                "mcl-random",
                "augmented",
                "sensor-resetting",
                "kld"
            ]
        );
        for a in Algorithm::ALL {
            assert_eq!(a.name().parse::<Algorithm>(), Ok(a));
        }
        assert!("grid".parse::<Algorithm>().is_err());
    }

    #[test]
    fn validation_names_the_field() {
        let check = |p: FilterParams, want: &str| match p.validate() {
            Err(ParamsError::Field { field, .. }) => assert_eq!(field, want),
            other => panic!("expected an error on {want}, got {other:?}"),
        };
        check(FilterParams { particles: 0, ..Default::default() }, "particles");
        check(FilterParams { mixing_ratio: 1.5, ..Default::default() }, "mixing_ratio");
        check(FilterParams { mixing_ratio: f64::NAN, ..Default::default() }, "mixing_ratio");
        check(FilterParams { resample_threshold: -0.1, ..Default::default() }, "resample_threshold");
        check(FilterParams { random_fraction: 2.0, ..Default::default() }, "random_fraction");
        check(FilterParams { algorithm: Algorithm::Kld, pf_z: 2.33, ..Default::default() }, "pf_z");
        check(
            FilterParams { algorithm: Algorithm::Kld, min_particles: 10, max_particles: 5, ..Default::default() },
            "max_particles",
        );
        check(FilterParams { anytime_budget_us: Some(0.0), ..Default::default() }, "anytime_budget_us");
        check(FilterParams { max_degenerate_steps: 0, ..Default::default() }, "max_degenerate_steps");
        check(
            FilterParams { dual_weighting: DualWeighting::Constant { log_c: f64::INFINITY }, ..Default::default() },
            "dual_weighting.log_c",
        );
    }

    #[test]
    fn combinations_are_checked() {
        let bad = [
            FilterParams { dual_approach: Some(DualApproach::One), ..Default::default() },
            FilterParams {
                algorithm: Algorithm::Augmented,
                recovery_alpha_slow: 0.2,
                recovery_alpha_fast: 0.1,
                ..Default::default()
            },
            FilterParams { algorithm: Algorithm::Kld, anytime_budget_us: Some(1000.0), ..Default::default() },
            FilterParams { algorithm: Algorithm::Mixture2, anytime_budget_us: Some(1000.0), ..Default::default() },
        ];
        for p in bad {
            assert!(matches!(p.validate(), Err(ParamsError::Combination(_))), "{p:?}");
        }
        let cfg = FilterParams {
            algorithm: Algorithm::Mixture,
            dual_approach: Some(DualApproach::One),
            ..Default::default()
        }
        .validate()
        .unwrap();
        assert_eq!(cfg.sampling(), Sampling::Mixture { approach: DualApproach::One, phi: 0.1 });
        // The balance heuristic applies to Mixture-MCL with any approach and resampling policy (a step that does
        // not resample falls back to per-sample weights); other algorithms accept it and use per-sample weights.
        for (algorithm, threshold) in [(Algorithm::Mixture, 1.0), (Algorithm::Mixture2, 0.5), (Algorithm::Mcl, 1.0)] {
            let p = FilterParams {
                algorithm,
                dual_weighting: DualWeighting::Balance,
                resample_threshold: threshold,
                ..Default::default()
            };
            assert!(p.validate().is_ok(), "{p:?}");
        }
        let kld = FilterParams { algorithm: Algorithm::Kld, ..Default::default() }.validate().unwrap();
        assert!((kld.kld().unwrap().z - 2.326_347_874_040_841).abs() < 1e-9);
    }
}
