//! Localisation over a recorded log: the replay loop of `mcl localize` and of the real-data experiments.
//!
//! For each laser scan of the log, in order, the odometry pose at the scan is compared with the one at the last
//! filter update; as nav2_amcl does, the filter is updated only when the robot has moved at least `update_min_d`
//! metres or turned at least `update_min_a` radians since then (and always at the first scan). An update is one
//! [`ParticleFilter::step`] with the odometry motion between the two poses and the scan. Every scan gets a pose in
//! the output trajectory: the estimate of the last update composed with the odometry since it (what a robot running
//! the filter would report at that time), with the particle count, effective sample size and covariance of that
//! update.
//!
//! Optionally, odometry errors are injected (the kidnapping of the article's §6.2, Fig. 18): before each scan, with
//! probability `1 − (1 − rate)^d` for the `d` metres travelled since the previous scan, the odometry motion of that
//! step is followed by a random rigid jump, so the filter's belief is carried away from the true pose; all later
//! odometry is consistent with the jumped pose.

use crate::dual::RealDual;
use crate::error::{Error, Result};
use crate::laser::{LaserModel, ScanConversion, laser_model};
use crate::params::{EstimateKind, LocalizationParams, ParamsError};
use mcl_filter::{
    DualSampler, Estimate, Estimator, FilterConfig, ParticleFilter, ParticleSet, Recovery, StepContext, StepReport,
    seeded,
};
use mcl_geometry::PoseBox;
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_logs::{Covariance3, FilterStats, Log, Trajectory, TrajectoryPoint};
use mcl_motion::{Odometry, OdometryModel};
use mcl_sensors::learned::pose_bounds;
use mcl_sensors::{FreeSpaceUniform, RangeScan};
use rand::RngExt;
use serde::Serialize;
use std::f64::consts::PI;
use std::time::Instant;

/// How the particles start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Init {
    /// A Gaussian around a known pose, with the parameters' `initial_std_xy` and `initial_std_theta_deg`.
    Known(Pose2),
    /// Uniform over the map's free space × headings (global localisation).
    Uniform,
}

/// Random odometry errors (the kidnapping of the article's §6.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct OdometryErrors {
    /// Probability of an error per metre travelled (the article: 0.01).
    pub rate_per_m: f64,
    /// The jump's translation is uniform in length over this range (metres), in a uniformly random direction.
    pub translation_m: (f64, f64),
    /// The jump's rotation is uniform in [−max, max] (radians).
    pub max_rotation: f64,
    /// Seed of the error stream (independent of the filter's).
    pub seed: u64,
}

impl Default for OdometryErrors {
    fn default() -> Self {
        Self { rate_per_m: 0.01, translation_m: (1.0, 3.0), max_rotation: PI, seed: 0 }
    }
}

/// Options of one replay.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunOptions {
    /// How the particles start.
    pub init: Init,
    /// Seed of the filter's random stream.
    pub seed: u64,
    /// Scans before this time are skipped (the replay starts at the first scan at or after it).
    pub start_time: Option<f64>,
    /// Injected odometry errors, if any.
    pub odometry_errors: Option<OdometryErrors>,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self { init: Init::Uniform, seed: 1, start_time: None, odometry_errors: None }
    }
}

/// What a replay tells its caller while it runs: every filter update (for pictures) and its progress through the
/// log (for a progress display). Both methods do nothing by default; `()` observes nothing, and a closure
/// `FnMut(&UpdateView)` observes the updates.
pub trait RunObserver {
    /// Called after every filter update.
    fn update(&mut self, _view: &UpdateView<'_>) {}
    /// Called after every replayed scan with the number of scans done and the number to replay.
    fn progress(&mut self, _done: usize, _total: usize) {}
}

impl RunObserver for () {}

/// An observer made of two closures: one called after every update, one with the progress.
pub struct Observers<U, P> {
    /// Called after every filter update.
    pub update: U,
    /// Called after every replayed scan with the scans done and the scans to replay.
    pub progress: P,
}

impl<U: FnMut(&UpdateView<'_>), P: FnMut(usize, usize)> RunObserver for Observers<U, P> {
    fn update(&mut self, view: &UpdateView<'_>) {
        (self.update)(view)
    }
    fn progress(&mut self, done: usize, total: usize) {
        (self.progress)(done, total)
    }
}

impl<F: FnMut(&UpdateView<'_>)> RunObserver for F {
    fn update(&mut self, view: &UpdateView<'_>) {
        self(view)
    }
}

/// What an observer sees after each filter update (for rendering).
pub struct UpdateView<'a> {
    /// Index of the scan among the log's scans.
    pub scan_idx: usize,
    /// The scan's time.
    pub timestamp: f64,
    /// The scan as the models read it.
    pub scan: &'a RangeScan,
    /// The particle set after the update.
    pub particles: &'a ParticleSet,
    /// The estimate after the update.
    pub estimate: Pose2,
    /// The step's report.
    pub report: &'a StepReport,
}

/// One injected odometry error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct InjectedError {
    /// Time of the scan after which it was applied.
    pub timestamp: f64,
    /// The jump, in the robot frame.
    pub jump: Pose2,
}

/// The result of a replay.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RunOutput {
    /// One pose per replayed scan.
    pub trajectory: Trajectory,
    /// Filter updates made.
    pub n_updates: usize,
    /// Updates at which the dual sampler proposed nothing for the scan.
    pub n_dual_unavailable: usize,
    /// Updates in which no particle had a finite weight.
    pub n_degenerate: usize,
    /// Updates after which one dual sample carried more than half of the normalised weight
    /// ([`largest_dual_weight`]).
    pub n_dual_dominated: usize,
    /// The smallest effective sample size of the posterior after an update (`None` before the first update).
    pub min_ess: Option<f64>,
    /// The injected odometry errors.
    pub injected: Vec<InjectedError>,
    /// Wall-clock seconds of the replay.
    pub seconds: f64,
    /// Wall-clock seconds inside filter updates.
    pub filter_seconds: f64,
}

impl RunOutput {
    /// The smallest, median (the lower of the two middle ones for an even count) and largest particle count of the
    /// trajectory's poses, `None` when no pose has filter statistics.
    pub fn particle_counts(&self) -> Option<(usize, usize, usize)> {
        let mut counts: Vec<usize> =
            self.trajectory.points.iter().filter_map(|p| p.stats.as_ref().map(|s| s.n_particles)).collect();
        counts.sort_unstable();
        let (&lo, &hi) = (counts.first()?, counts.last()?);
        Some((lo, counts[(counts.len() - 1) / 2], hi))
    }

    /// What `mcl localize` prints about a finished replay of `log` on `map` with `params`: the counts and times,
    /// the final estimate and the scan fit at the last 10 poses (see [`crate::laser::final_fit`]).
    pub fn summary(&self, params: &LocalizationParams, map: &OccupancyGrid, log: &Log) -> Vec<String> {
        let mut lines = vec![format!(
            "{} scans, {} filter updates ({} without a dual proposal, {} degenerate) in {:.1} s ({:.2} ms per \
             update); algorithm {}",
            self.trajectory.len(),
            self.n_updates,
            self.n_dual_unavailable,
            self.n_degenerate,
            self.seconds,
            1e3 * self.filter_seconds / self.n_updates.max(1) as f64,
            params.algorithm_description(),
        )];
        if let Some((lo, median, hi)) = self.particle_counts().filter(|(lo, _, hi)| lo != hi || params.kld_sampling()) {
            lines.push(format!("particles used per scan: min {lo}, median {median}, max {hi}"));
        }
        if let Some(p) = self.trajectory.points.last().map(|p| p.pose) {
            lines.push(format!("final estimate: x {:.3} m, y {:.3} m, theta {:.4} rad", p.x, p.y, p.theta));
        }
        if let Some(f) = crate::laser::final_fit(map, log, &self.trajectory, 10, 0.2) {
            lines.push(format!(
                "scan fit at the last 10 poses: {:.1}% of the returns end within 0.2 m of an occupied cell",
                100.0 * f
            ));
        }
        lines
    }
}

/// The scan fit at the last 10 poses below which `mcl localize` warns that the estimate does not fit the map.
/// Converged runs on the data folder's logs fit 85–95% (the Wean runs that end in their log's best-fitting cluster
/// average 0.85–0.92; the global-localisation criterion is 80%), and a pose metres away from the truth in a
/// building fits 20–40%: below one half the estimate is more likely wrong than right.
pub const LOW_FIT: f64 = 0.5;

impl RunOutput {
    /// Reasons not to trust a finished replay (each a line starting `warning:`): the final scan fit below
    /// [`LOW_FIT`].
    pub fn warnings(&self, map: &OccupancyGrid, log: &Log) -> Vec<String> {
        let mut warnings = Vec::new();
        if let Some(f) = crate::laser::final_fit(map, log, &self.trajectory, 10, 0.2)
            && f < LOW_FIT
        {
            warnings.push(format!(
                "warning: at the last 10 poses only {:.1}% of the returns end within 0.2 m of an occupied cell \
                 (below {:.0}%): the estimate does not fit the map; the filter has probably not localised (or \
                 the map and the log do not go together)",
                100.0 * f,
                100.0 * LOW_FIT
            ));
        }
        warnings
    }
}

/// The largest normalised weight of a dual sample in `set` after the step that reported `report`: the filter keeps
/// the dual samples of a step in the last `n_dual` slots of its set (`mcl_filter::filter`, step 4). `None` without
/// dual samples, or when the step replaced samples afterwards (sensor resetting, re-initialisation).
pub fn largest_dual_weight(set: &ParticleSet, report: &StepReport) -> Option<f64> {
    let n = set.len();
    if report.n_dual == 0 || report.n_dual > n || !matches!(report.recovery, Recovery::None | Recovery::KeptPrior) {
        return None;
    }
    set.log_weights()[n - report.n_dual..].iter().map(|w| w.exp()).reduce(f64::max)
}

/// The models of a localisation run on one map, validated from a parameter set.
pub struct Localizer {
    params: LocalizationParams,
    config: FilterConfig,
    motion: OdometryModel,
    laser: LaserModel,
    uniform: FreeSpaceUniform,
    root: PoseBox,
    conversion: ScanConversion,
}

impl Localizer {
    /// Validates the parameters into models for `map` and a log whose scans report `log_max_range`.
    pub fn new(params: &LocalizationParams, map: &OccupancyGrid, log_max_range: f64) -> Result<Self, ParamsError> {
        params.validate()?;
        let range = |key: &str, expected: String| ParamsError {
            file: String::new(),
            line: None,
            key: Some(key.to_string()),
            kind: crate::params::ParamsErrorKind::Range { value: String::new(), expected },
        };
        let config = params.filter_params().validate().map_err(|e| range("algorithm", e.to_string()))?;
        let motion = params.motion.validate().map_err(|e| range(e.field(), e.to_string()))?;
        let laser = laser_model(params, map, log_max_range)?;
        let uniform = FreeSpaceUniform::new(map).map_err(|e| range("map", e.to_string()))?;
        Ok(Self {
            params: params.clone(),
            config,
            motion,
            laser,
            uniform,
            root: pose_bounds(map),
            conversion: ScanConversion::of(params),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &LocalizationParams {
        &self.params
    }

    /// Whether the algorithm needs a dual sampler (dual, mixture, sensor resetting).
    pub fn needs_dual(&self) -> bool {
        self.config.uses_dual_sampler()
    }

    /// The scan conversion in use.
    pub fn conversion(&self) -> &ScanConversion {
        &self.conversion
    }

    /// The laser model.
    pub fn laser(&self) -> &LaserModel {
        &self.laser
    }

    /// Replays `log` (module documentation). `dual` is required by the dual, mixture and sensor-resetting
    /// algorithms. `observer` sees every filter update and the progress through the log.
    pub fn run(
        &self,
        log: &Log,
        dual: Option<&RealDual>,
        options: &RunOptions,
        observer: &mut dyn RunObserver,
    ) -> Result<RunOutput> {
        let ctx = StepContext::new(&self.motion, &self.laser, &self.uniform, self.root);
        match dual {
            Some(d) => self.run_with(log, &ctx.with_dual(d), options, observer),
            None if self.needs_dual() => Err(Error::Run(format!(
                "algorithm `{}` needs a learned dual sampler (train one with `mcl tree`, pass it with --tree)",
                self.config.algorithm()
            ))),
            None => self.run_with(log, &ctx, options, observer),
        }
    }

    fn run_with<D>(
        &self,
        log: &Log,
        ctx: &StepContext<'_, OdometryModel, LaserModel, D, FreeSpaceUniform>,
        options: &RunOptions,
        observer: &mut dyn RunObserver,
    ) -> Result<RunOutput>
    where
        D: DualSampler<Reading = RangeScan>,
    {
        let t0 = Instant::now();
        let mut filter = ParticleFilter::new(self.config.clone(), options.seed);
        match options.init {
            Init::Known(pose) => filter
                .init_gaussian(pose, self.params.initial_std_xy, self.params.initial_std_theta_deg.to_radians())
                .map_err(|e| Error::Run(format!("initial pose: {e}")))?,
            Init::Uniform => filter.init_from_proposal(&self.uniform),
        }
        let mut estimator = Estimator::default();
        let mut error_rng = options.odometry_errors.map(|e| seeded(e.seed));
        let steps: Vec<_> =
            log.steps().filter(|s| options.start_time.is_none_or(|t0| s.scan.timestamp >= t0)).collect();
        let mut out = RunOutput::default();
        // Odometry as the filter sees it (with injected errors), at the previous scan and at the last update.
        let mut seen_prev: Option<Pose2> = None;
        let mut true_prev: Option<Pose2> = None;
        let mut last_update: Option<(Pose2, Pose2, FilterStats)> = None; // (odometry, estimate, stats)
        for (done, step) in steps.iter().enumerate() {
            let scan_odom = step.scan.odom_pose;
            // The odometry the filter reads: the previous reading plus this step's true relative motion, plus a
            // jump when an error is injected.
            let seen = match (seen_prev, true_prev) {
                (Some(sp), Some(tp)) => {
                    let rel = tp.between(&scan_odom);
                    let mut seen = sp.compose(&rel);
                    if let (Some(cfg), Some(rng)) = (options.odometry_errors.as_ref(), error_rng.as_mut()) {
                        let d = rel.x.hypot(rel.y);
                        let p = 1.0 - (1.0 - cfg.rate_per_m).powf(d);
                        if d > 0.0 && rng.random::<f64>() < p {
                            let len =
                                cfg.translation_m.0 + (cfg.translation_m.1 - cfg.translation_m.0) * rng.random::<f64>();
                            let dir = rng.random_range(-PI..PI);
                            let rot = rng.random_range(-cfg.max_rotation..=cfg.max_rotation);
                            let jump = Pose2::new(len * dir.cos(), len * dir.sin(), rot);
                            seen = seen.compose(&jump);
                            out.injected.push(InjectedError { timestamp: step.scan.timestamp, jump });
                        }
                    }
                    seen
                }
                _ => scan_odom,
            };
            seen_prev = Some(seen);
            true_prev = Some(scan_odom);

            let due = match &last_update {
                None => true,
                Some((odom, _, _)) => {
                    let rel = odom.between(&seen);
                    rel.x.hypot(rel.y) >= self.params.update_min_d || rel.theta.abs() >= self.params.update_min_a
                }
            };
            if due {
                let from = last_update.as_ref().map_or(seen, |(o, _, _)| *o);
                let scan = self.conversion.convert(step.scan);
                let t_step = Instant::now();
                let report = filter.step(ctx, &Odometry::new(from, seen), &scan).map_err(|source| Error::Step {
                    scan: step.scan_idx,
                    timestamp: step.scan.timestamp,
                    source,
                })?;
                out.filter_seconds += t_step.elapsed().as_secs_f64();
                out.n_updates += 1;
                out.n_dual_unavailable += usize::from(report.dual_unavailable);
                out.n_degenerate += usize::from(report.degenerate);
                out.n_dual_dominated +=
                    usize::from(largest_dual_weight(filter.particles(), &report).is_some_and(|w| w > 0.5));
                out.min_ess = Some(out.min_ess.map_or(report.ess, |m| m.min(report.ess)));
                let est: Estimate = estimator
                    .estimate(filter.particles())
                    .ok_or_else(|| Error::Run(format!("the filter has no particles after scan {}", step.scan_idx)))?;
                let pose = match self.params.estimate {
                    EstimateKind::Cluster => est.cluster_mean,
                    EstimateKind::Mean => est.mean,
                };
                // Finite odometry poses can still describe a motion the models cannot represent (a jump of 1e308 m
                // overflows the motion noise): refuse to report a NaN pose as an answer.
                if !pose.is_finite() {
                    let m = from.between(&seen);
                    return Err(Error::Run(format!(
                        "filter update at scan {} (t = {}): the estimate is not finite; the odometry motion since the \
                         last update is ({:e} m, {:e} m, {} rad) (corrupt odometry poses in the log?)",
                        step.scan_idx, step.scan.timestamp, m.x, m.y, m.theta
                    )));
                }
                let c = est.covariance;
                let stats = FilterStats {
                    n_particles: report.n_particles,
                    ess: report.ess,
                    covariance: Some(Covariance3 {
                        xx: c[0][0],
                        xy: c[0][1],
                        xt: c[0][2],
                        yy: c[1][1],
                        yt: c[1][2],
                        tt: c[2][2],
                    }),
                };
                observer.update(&UpdateView {
                    scan_idx: step.scan_idx,
                    timestamp: step.scan.timestamp,
                    scan: &scan,
                    particles: filter.particles(),
                    estimate: pose,
                    report: &report,
                });
                last_update = Some((seen, pose, stats));
            }
            if let Some((odom, est, stats)) = &last_update {
                let pose = est.compose(&odom.between(&seen));
                let pose = Pose2::new(pose.x, pose.y, pose.theta);
                out.trajectory.points.push(TrajectoryPoint {
                    timestamp: step.scan.timestamp,
                    pose,
                    stats: Some(*stats),
                });
            }
            observer.progress(done + 1, steps.len());
        }
        if steps.is_empty() {
            return Err(Error::Run("no scan to replay (all scans are before the start time?)".into()));
        }
        out.seconds = t0.elapsed().as_secs_f64();
        Ok(out)
    }
}
