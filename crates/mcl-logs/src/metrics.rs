//! Localisation accuracy metrics: association of an estimated trajectory with a reference, absolute trajectory
//! error, relative pose error, the relations metric of Kümmerle et al., the time-weighted share of time within a
//! distance of the reference, and the time to converge of global localisation.
//!
//! Definitions (errors are computed after mapping each estimate x̂ by the alignment T, x̂′ = T ⊕ x̂):
//!
//! - **Association**: by index (pair i with i), or by timestamp (each reference pose with the estimate nearest in
//!   time, kept when at most `tolerance` seconds away; an estimate may serve several reference poses).
//! - **ATE** (absolute trajectory error; Sturm et al., "A benchmark for the evaluation of RGB-D SLAM systems", IROS
//!   2012): position errors eᵢ = ‖pos(xᵢ) − pos(x̂′ᵢ)‖, summarised by RMSE, mean, median, standard deviation and
//!   maximum; heading errors wrap(θᵢ − θ̂′ᵢ) in degrees, by the same statistics of their absolute values. T is the
//!   identity, a given transform, or the least-squares rigid fit of the positions ([`crate::fit_rigid_2d`],
//!   Horn 1987 / Umeyama 1991, without scale), as ATE tools do.
//! - **RPE** (relative pose error; Sturm et al. 2012 over a time delta, Geiger et al. "Are we ready for autonomous
//!   driving? The KITTI vision benchmark suite", CVPR 2012, over a distance): for each pair i, j the first later
//!   pair at least Δ seconds, or Δ metres of reference path, away: Eᵢ = (xᵢ⁻¹ ⊕ xⱼ)⁻¹ ⊕ (x̂ᵢ⁻¹ ⊕ x̂ⱼ); translational
//!   error ‖trans(Eᵢ)‖, rotational error |rot(Eᵢ)|. It does not depend on any alignment.
//! - **Relations** (Kümmerle et al., "On measuring the accuracy of SLAM algorithms", Autonomous Robots 27(4), 2009):
//!   for each relation (t₁, t₂, δ) whose two timestamps both find an estimate within the tolerance,
//!   δ̂ = x̂₁⁻¹ ⊕ x̂₂ and the error δ⁻¹ ⊕ δ̂, whose translation has the norm ‖trans(δ̂) − trans(δ)‖ and whose rotation
//!   is wrap(θ(δ̂) − θ(δ)). The paper reports mean ± standard deviation of the translational (m) and absolute
//!   rotational (deg) errors; its ε is the mean of the squares, i.e. the RMSE squared.
//! - **Time within d**: the share of the reference's time during which the position error is at most d, each pair
//!   weighted by the time it stands for: half the gap to the previous pair plus half the gap to the next (first and
//!   last pairs get one half gap), so the weights add up to the span of the pairs. With one pair, or a zero span,
//!   every pair counts equally. The **longest excursion** beyond d is the largest total weight of a stretch of
//!   consecutive pairs (in time order) whose errors exceed d.
//! - **Convergence** (global localisation): the first time after which the error stays at most the threshold
//!   (e.g. 0.5 m) until the end; none when the last error exceeds it ("not localised at the end").

use crate::alignment::fit_rigid_2d;
use crate::trajectory::{Relation, Trajectory};
use mcl_geometry::{Pose2, angle_diff};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Why a metric could not be computed.
#[derive(Clone, Debug, PartialEq, Error)]
#[non_exhaustive]
pub enum MetricsError {
    /// The poses cannot be paired as asked (e.g. a reference whose timestamps repeat, paired by time).
    #[error("{0}")]
    Association(String),
    /// No pose pairs to evaluate.
    #[error("no pose pairs to evaluate (check the association tolerance and that both trajectories use one clock)")]
    NoPairs,
    /// A parameter is outside its range.
    #[error("parameter `{name}` = {}: {requirement}", mcl_geometry::shown::shown_number(*value))]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// Two sequences that must have one length do not.
    #[error("{what}: {a} values against {b}")]
    LengthMismatch {
        /// Which sequences.
        what: &'static str,
        /// Length of the first.
        a: usize,
        /// Length of the second.
        b: usize,
    },
    /// A value needed is not finite.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// Where.
        what: &'static str,
    },
    /// No two pairs are at least the requested delta apart.
    #[error("no two poses are at least {delta} {unit} apart")]
    DeltaTooLarge {
        /// The delta.
        delta: f64,
        /// "s" or "m".
        unit: &'static str,
    },
}

fn check_param(name: &'static str, value: f64, ok: bool, requirement: &'static str) -> Result<(), MetricsError> {
    if ok { Ok(()) } else { Err(MetricsError::InvalidParameter { name, value, requirement }) }
}

/// How estimated poses are paired with reference poses.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Association {
    /// Pose i with pose i, up to the shorter length.
    ByIndex,
    /// Each reference pose with the estimate nearest in time, if at most `tolerance` seconds away.
    ByTimestamp {
        /// Largest time difference accepted, seconds (≥ 0).
        tolerance: f64,
    },
}

/// A reference pose and the estimate paired with it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PosePair {
    /// The reference pose's timestamp, seconds.
    pub timestamp: f64,
    /// The reference pose.
    pub reference: Pose2,
    /// The estimated pose.
    pub estimate: Pose2,
}

/// Sorted `(timestamp, index)` of a trajectory's points, for nearest-time look-ups.
struct TimeIndex(Vec<(f64, usize)>);

impl TimeIndex {
    fn new(t: &Trajectory) -> Self {
        let mut v: Vec<(f64, usize)> = t.points.iter().enumerate().map(|(i, p)| (p.timestamp, i)).collect();
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self(v)
    }

    /// Index of the point nearest to `t`, if within `tolerance`.
    fn nearest(&self, t: f64, tolerance: f64) -> Option<usize> {
        let k = self.0.partition_point(|&(s, _)| s < t);
        let candidates = [k.checked_sub(1), (k < self.0.len()).then_some(k)];
        candidates
            .into_iter()
            .flatten()
            .map(|c| self.0[c])
            .filter(|(s, _)| (s - t).abs() <= tolerance)
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|(_, i)| i)
    }
}

/// Pairs reference and estimated poses, in reference order.
pub fn associate(
    reference: &Trajectory,
    estimate: &Trajectory,
    association: Association,
) -> Result<Vec<PosePair>, MetricsError> {
    let pairs: Vec<PosePair> = match association {
        Association::ByIndex => reference
            .points
            .iter()
            .zip(&estimate.points)
            .map(|(r, e)| PosePair { timestamp: r.timestamp, reference: r.pose, estimate: e.pose })
            .collect(),
        Association::ByTimestamp { tolerance } => {
            check_param("tolerance", tolerance, tolerance >= 0.0 && tolerance.is_finite(), "finite and >= 0")?;
            let index = TimeIndex::new(estimate);
            reference
                .points
                .iter()
                .filter_map(|r| {
                    index.nearest(r.timestamp, tolerance).map(|i| PosePair {
                        timestamp: r.timestamp,
                        reference: r.pose,
                        estimate: estimate.points[i].pose,
                    })
                })
                .collect()
        }
    };
    if pairs.is_empty() { Err(MetricsError::NoPairs) } else { Ok(pairs) }
}

/// How the estimate is mapped into the reference's frame before absolute errors are computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Alignment {
    /// No mapping: both are in one frame.
    #[default]
    None,
    /// The least-squares rigid transform of the estimated positions onto the reference positions.
    BestFit,
    /// A given transform T, `reference_from_estimate`: each estimate x̂ becomes T ⊕ x̂.
    Given(Pose2),
}

/// The transform an [`Alignment`] applies to the estimates of `pairs`.
pub fn alignment_transform(pairs: &[PosePair], alignment: Alignment) -> Result<Pose2, MetricsError> {
    match alignment {
        Alignment::None => Ok(Pose2::IDENTITY),
        Alignment::Given(t) if t.is_finite() => Ok(t),
        Alignment::Given(_) => Err(MetricsError::NonFinite { what: "the given alignment" }),
        Alignment::BestFit => {
            if pairs.is_empty() {
                return Err(MetricsError::NoPairs);
            }
            fit_rigid_2d(pairs.iter().map(|p| (p.estimate.position(), p.reference.position())))
                .ok_or(MetricsError::NonFinite { what: "the poses to align" })
        }
    }
}

/// Summary statistics of a set of non-negative errors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Number of errors.
    pub n: usize,
    /// Root mean square.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Population standard deviation (divided by n).
    pub std: f64,
    /// Maximum.
    pub max: f64,
}

impl ErrorStats {
    /// Statistics of `values` (all zero for an empty slice). NaN values sort last and make the moments NaN.
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let mean_sq = values.iter().map(|v| v * v).sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len() % 2 == 1 { sorted[mid] } else { 0.5 * (sorted[mid - 1] + sorted[mid]) };
        let max = sorted.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Self { n: values.len(), rmse: mean_sq.sqrt(), mean, median, std: var.sqrt(), max }
    }
}

/// Per-pair errors after alignment, in time order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseErrors {
    /// Reference timestamps, ascending.
    pub timestamps: Vec<f64>,
    /// Position errors, metres.
    pub position: Vec<f64>,
    /// Signed heading errors wrap(θ_ref − θ̂′), radians.
    pub heading: Vec<f64>,
}

/// The errors of each pair after mapping the estimates by `transform`, sorted by timestamp.
pub fn pose_errors(pairs: &[PosePair], transform: &Pose2) -> PoseErrors {
    let mut order: Vec<usize> = (0..pairs.len()).collect();
    order.sort_by(|&a, &b| pairs[a].timestamp.total_cmp(&pairs[b].timestamp));
    let mut out = PoseErrors::default();
    for i in order {
        let p = &pairs[i];
        let e = transform.compose(&p.estimate);
        out.timestamps.push(p.timestamp);
        out.position.push(p.reference.distance(&e));
        out.heading.push(angle_diff(p.reference.theta, e.theta));
    }
    out
}

/// Absolute trajectory error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AteReport {
    /// The transform applied to the estimates (`reference_from_estimate`).
    pub transform: Pose2,
    /// Position errors, metres.
    pub position: ErrorStats,
    /// Absolute heading errors, degrees.
    pub heading_deg: ErrorStats,
}

/// Absolute trajectory error of paired poses under an alignment (definitions in the module docs).
pub fn absolute_trajectory_error(pairs: &[PosePair], alignment: Alignment) -> Result<AteReport, MetricsError> {
    if pairs.is_empty() {
        return Err(MetricsError::NoPairs);
    }
    let transform = alignment_transform(pairs, alignment)?;
    let errors = pose_errors(pairs, &transform);
    let heading_deg: Vec<f64> = errors.heading.iter().map(|h| h.abs().to_degrees()).collect();
    Ok(AteReport { transform, position: ErrorStats::of(&errors.position), heading_deg: ErrorStats::of(&heading_deg) })
}

/// The spacing of the pose pairs compared by the relative pose error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum RpeDelta {
    /// At least this many seconds apart.
    Time(f64),
    /// At least this many metres of reference path apart.
    Distance(f64),
}

/// Relative pose error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RpeReport {
    /// The delta used.
    pub delta: RpeDelta,
    /// Translational errors, metres.
    pub translation: ErrorStats,
    /// Absolute rotational errors, degrees.
    pub rotation_deg: ErrorStats,
}

/// Relative pose error of paired poses (definitions in the module docs).
pub fn relative_pose_error(pairs: &[PosePair], delta: RpeDelta) -> Result<RpeReport, MetricsError> {
    let (d, name, unit) = match delta {
        RpeDelta::Time(d) => (d, "delta_s", "s"),
        RpeDelta::Distance(d) => (d, "delta_m", "m"),
    };
    check_param(name, d, d > 0.0 && d.is_finite(), "finite and > 0")?;
    if pairs.is_empty() {
        return Err(MetricsError::NoPairs);
    }
    let mut sorted = pairs.to_vec();
    sorted.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    // The coordinate along which the delta is measured: time, or distance travelled along the reference.
    let coord: Vec<f64> = match delta {
        RpeDelta::Time(_) => sorted.iter().map(|p| p.timestamp).collect(),
        RpeDelta::Distance(_) => {
            let mut s = 0.0;
            let mut out = Vec::with_capacity(sorted.len());
            for (i, p) in sorted.iter().enumerate() {
                if i > 0 {
                    s += sorted[i - 1].reference.distance(&p.reference);
                }
                out.push(s);
            }
            out
        }
    };
    let (mut trans, mut rot) = (Vec::new(), Vec::new());
    for i in 0..sorted.len() {
        let j = coord.partition_point(|&c| c < coord[i] + d);
        let Some(pj) = sorted.get(j) else { break };
        let pi = &sorted[i];
        let rel_ref = pi.reference.between(&pj.reference);
        let rel_est = pi.estimate.between(&pj.estimate);
        let e = rel_ref.between(&rel_est);
        trans.push(e.x.hypot(e.y));
        rot.push(e.theta.abs().to_degrees());
    }
    if trans.is_empty() {
        return Err(MetricsError::DeltaTooLarge { delta: d, unit });
    }
    Ok(RpeReport { delta, translation: ErrorStats::of(&trans), rotation_deg: ErrorStats::of(&rot) })
}

/// Settings of the relations metric.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelationsConfig {
    /// Largest time difference between a relation's timestamp and the estimate used for it, seconds.
    pub tolerance: f64,
    /// Added to the estimate's timestamps before matching (e.g. [`crate::INTEL_TIME_OFFSET`] for a trajectory on
    /// the corrected Intel log's clock).
    pub estimate_time_offset: f64,
}

impl Default for RelationsConfig {
    fn default() -> Self {
        Self { tolerance: 1e-3, estimate_time_offset: 0.0 }
    }
}

/// The relations metric of Kümmerle et al. 2009.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelationsReport {
    /// Relations given.
    pub n_relations: usize,
    /// Relations whose two timestamps found an estimate (the statistics are over these).
    pub n_used: usize,
    /// Translational errors, metres (the paper's mean ± std are `mean` and `std`).
    pub translation: ErrorStats,
    /// Absolute rotational errors, degrees.
    pub rotation_deg: ErrorStats,
}

/// The relations metric of an estimated trajectory (definitions in the module docs). Fails when no relation can be
/// used.
pub fn relations_error(
    estimate: &Trajectory,
    relations: &[Relation],
    config: &RelationsConfig,
) -> Result<RelationsReport, MetricsError> {
    let tol = config.tolerance;
    check_param("tolerance", tol, tol >= 0.0 && tol.is_finite(), "finite and >= 0")?;
    let off = config.estimate_time_offset;
    check_param("estimate_time_offset", off, off.is_finite(), "finite")?;
    let index = TimeIndex::new(&estimate.shifted_in_time(off));
    let (mut trans, mut rot) = (Vec::new(), Vec::new());
    for r in relations {
        let (Some(i), Some(j)) = (index.nearest(r.t1, tol), index.nearest(r.t2, tol)) else { continue };
        let est = estimate.points[i].pose.between(&estimate.points[j].pose);
        let e = r.delta.between(&est);
        trans.push(e.x.hypot(e.y));
        rot.push(e.theta.abs().to_degrees());
    }
    if trans.is_empty() {
        return Err(MetricsError::NoPairs);
    }
    Ok(RelationsReport {
        n_relations: relations.len(),
        n_used: trans.len(),
        translation: ErrorStats::of(&trans),
        rotation_deg: ErrorStats::of(&rot),
    })
}

fn check_series(timestamps: &[f64], errors: &[f64], threshold: f64) -> Result<Vec<usize>, MetricsError> {
    check_param("threshold", threshold, threshold > 0.0 && threshold.is_finite(), "finite and > 0")?;
    if timestamps.len() != errors.len() {
        return Err(MetricsError::LengthMismatch {
            what: "timestamps and errors",
            a: timestamps.len(),
            b: errors.len(),
        });
    }
    if timestamps.is_empty() {
        return Err(MetricsError::NoPairs);
    }
    if timestamps.iter().any(|t| !t.is_finite()) {
        return Err(MetricsError::NonFinite { what: "the timestamps" });
    }
    let mut order: Vec<usize> = (0..timestamps.len()).collect();
    order.sort_by(|&a, &b| timestamps[a].total_cmp(&timestamps[b]));
    Ok(order)
}

/// The time each pair of a series stands for, in time order (module docs, "Time within d"): `(index, weight)`.
fn time_weights(timestamps: &[f64], order: &[usize]) -> Vec<(usize, f64)> {
    let t: Vec<f64> = order.iter().map(|&i| timestamps[i]).collect();
    let n = t.len();
    let span = t[n - 1] - t[0];
    order
        .iter()
        .enumerate()
        .map(|(k, &i)| {
            let w = if n == 1 || span <= 0.0 {
                1.0
            } else {
                let before = if k > 0 { t[k] - t[k - 1] } else { 0.0 };
                let after = if k + 1 < n { t[k + 1] - t[k] } else { 0.0 };
                0.5 * (before + after)
            };
            (i, w)
        })
        .collect()
}

/// Share of time (0 to 1) during which the error is at most `threshold`, time-weighted (module docs). A NaN error
/// counts as not within.
pub fn fraction_of_time_within(timestamps: &[f64], errors: &[f64], threshold: f64) -> Result<f64, MetricsError> {
    let order = check_series(timestamps, errors, threshold)?;
    let (mut within, mut total) = (0.0, 0.0);
    for (i, w) in time_weights(timestamps, &order) {
        total += w;
        if errors[i] <= threshold {
            within += w;
        }
    }
    Ok(within / total)
}

/// The longest excursion beyond `threshold`: of the stretches of consecutive pairs (in time order) whose error
/// exceeds it, the largest total time, each pair weighted as in [`fraction_of_time_within`]; 0 when no error
/// exceeds it. A NaN error counts as beyond.
pub fn longest_time_beyond(timestamps: &[f64], errors: &[f64], threshold: f64) -> Result<f64, MetricsError> {
    let order = check_series(timestamps, errors, threshold)?;
    let (mut longest, mut current) = (0.0f64, 0.0);
    for (i, w) in time_weights(timestamps, &order) {
        if errors[i] <= threshold {
            current = 0.0;
        } else {
            current += w;
            longest = longest.max(current);
        }
    }
    Ok(longest)
}

/// When global localisation converged.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Convergence {
    /// Timestamp from which the error stays at most the threshold until the end.
    pub converged_at: Option<f64>,
    /// `converged_at` minus the first timestamp of the series, seconds.
    pub time_to_converge: Option<f64>,
    /// Whether the last error is at most the threshold.
    pub localized_at_end: bool,
    /// The last error.
    pub final_error: f64,
}

/// Time to converge: the first time after which the error stays at most `threshold` until the end (module docs).
pub fn convergence(timestamps: &[f64], errors: &[f64], threshold: f64) -> Result<Convergence, MetricsError> {
    let order = check_series(timestamps, errors, threshold)?;
    let mut first_of_run = order.len();
    while first_of_run > 0 && errors[order[first_of_run - 1]] <= threshold {
        first_of_run -= 1;
    }
    let final_error = errors[order[order.len() - 1]];
    let converged_at = order.get(first_of_run).map(|&i| timestamps[i]);
    Ok(Convergence {
        converged_at,
        time_to_converge: converged_at.map(|t| t - timestamps[order[0]]),
        localized_at_end: converged_at.is_some(),
        final_error,
    })
}

/// Settings of [`evaluate`]: the evaluation `mcl evaluate` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluationConfig {
    /// How poses are paired.
    pub association: Association,
    /// How the estimate is aligned with the reference.
    pub alignment: Alignment,
    /// Distances for the share of time within, metres (default 0.25 and 2).
    pub within: Vec<f64>,
    /// Threshold of the convergence time, metres (default 0.5).
    pub convergence_threshold: f64,
    /// Delta of the relative pose error, if wanted.
    pub rpe: Option<RpeDelta>,
}

impl Default for EvaluationConfig {
    fn default() -> Self {
        Self {
            association: Association::ByTimestamp { tolerance: 0.05 },
            alignment: Alignment::None,
            within: vec![0.25, 2.0],
            convergence_threshold: 0.5,
            rpe: None,
        }
    }
}

/// Result of [`evaluate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Reference poses.
    pub n_reference: usize,
    /// Pairs formed.
    pub n_pairs: usize,
    /// Absolute trajectory error.
    pub ate: AteReport,
    /// `(d, share of time within d)` for each distance of the configuration.
    pub within: Vec<(f64, f64)>,
    /// Convergence at the configured threshold.
    pub convergence: Convergence,
    /// Relative pose error, if configured and computable.
    pub rpe: Option<RpeReport>,
}

/// Pairs the trajectories and computes ATE, the shares of time within the distances, the convergence and
/// optionally the RPE, all after one alignment.
pub fn evaluate(
    reference: &Trajectory,
    estimate: &Trajectory,
    config: &EvaluationConfig,
) -> Result<Evaluation, MetricsError> {
    let pairs = associate(reference, estimate, config.association)?;
    let ate = absolute_trajectory_error(&pairs, config.alignment)?;
    let errors = pose_errors(&pairs, &ate.transform);
    let within = config
        .within
        .iter()
        .map(|&d| fraction_of_time_within(&errors.timestamps, &errors.position, d).map(|f| (d, f)))
        .collect::<Result<_, _>>()?;
    let convergence = convergence(&errors.timestamps, &errors.position, config.convergence_threshold)?;
    let rpe = match config.rpe {
        Some(delta) => match relative_pose_error(&pairs, delta) {
            Ok(r) => Some(r),
            Err(MetricsError::DeltaTooLarge { .. }) => None,
            Err(e) => return Err(e),
        },
        None => None,
    };
    Ok(Evaluation { n_reference: reference.len(), n_pairs: pairs.len(), ate, within, convergence, rpe })
}
