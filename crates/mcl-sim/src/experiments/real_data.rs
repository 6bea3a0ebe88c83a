//! What the `real-*` experiments share: a dataset made ready for runs (log read, map loaded or built, reference
//! mapped into the map's frame), the datasets and cached learned dual samplers of an experiment ([`RealData`]), the
//! experiments' parameter set, and the metrics of one run.

use super::common::ExperimentArgs;
use crate::datasets::{Dataset, MapSource, data_dir, dataset};
use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::Algorithm;
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_harness::runner::Point;
use mcl_localizer::dual::{DualTraining, RealDual, TrainingReport};
use mcl_localizer::inputs::{first_pose, read_log, read_map, read_reference};
use mcl_localizer::laser::{ScanConversion, final_fit};
use mcl_localizer::localize::RunOutput;
use mcl_localizer::localize::{Localizer, RunOptions};
use mcl_localizer::mapping::{MappingConfig, MappingReport, build_map};
use mcl_localizer::params::LocalizationParams;
use mcl_logs::{Log, Relation, Trajectory, read_relations_file};
use mcl_sensors::ScanGeometry;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// A dataset ready for replays.
pub struct Prepared {
    /// The dataset.
    pub dataset: Dataset,
    /// The log.
    pub log: Log,
    /// The map.
    pub map: OccupancyGrid,
    /// How the map was built, for built maps.
    pub mapping: Option<MappingReport>,
    /// The reference in the map's frame.
    pub reference: Option<Trajectory>,
    /// Relations, if any.
    pub relations: Option<Vec<Relation>>,
    /// The log's maximum range, metres.
    pub max_range: f64,
    /// The log's laser (beams and mounting), from its first scan.
    pub laser: ScanGeometry,
    /// The laser's mounting from the log.
    pub laser_pose: Pose2,
}

impl Prepared {
    /// Reads a dataset; a built map is written to `maps_dir/NAME-built.yaml` (and reused from there while its
    /// corrected log is older than it).
    pub fn load(dataset: &Dataset, maps_dir: &Path) -> Result<Self> {
        dataset.check()?;
        let (log, _) = read_log(&dataset.log, None)?;
        let (map, mapping) = match &dataset.map {
            MapSource::File(p) => (read_map(p)?.grid, None),
            MapSource::Built { corrected_log } => {
                let (corrected, _) = read_log(corrected_log, None)?;
                let (grid, report) = build_map(&corrected, &MappingConfig::default())
                    .with_context(|| format!("building the map of {}", dataset.name))?;
                std::fs::create_dir_all(maps_dir).with_context(|| format!("creating {}", maps_dir.display()))?;
                let path = maps_dir.join(format!("{}-built.yaml", dataset.name));
                mcl_maps::save_ros_map(&grid, &path).map_err(|e| anyhow!("{e}"))?;
                (grid, Some(report))
            }
        };
        let reference = match &dataset.reference {
            Some(p) => {
                let t = dataset.reference_frame.resolve()?.unwrap_or(Pose2::IDENTITY);
                Some(read_reference(p)?.transformed(&t))
            }
            None => None,
        };
        let relations = match &dataset.relations {
            Some(p) => Some(read_relations_file(p).map_err(|e| anyhow!("{e}"))?),
            None => None,
        };
        let first = log.scans().next().ok_or_else(|| anyhow!("{}: no scans", dataset.log.display()))?;
        let (max_range, laser_pose) = (first.max_range, first.laser_pose_in_robot);
        let laser = ScanConversion { laser_pose: None, min_range: None }.geometry(first);
        Ok(Self { dataset: dataset.clone(), log, map, mapping, reference, relations, max_range, laser, laser_pose })
    }

    /// The time and pose of the first reference pose that falls within the log (the start of tracking runs).
    pub fn first_reference(&self) -> Option<(f64, Pose2)> {
        let (t0, t1) = self.log.scan_time_span()?;
        let r = self.reference.as_ref()?;
        let inside = Trajectory {
            points: r.points.iter().filter(|p| p.timestamp >= t0 - 1e-6 && p.timestamp <= t1 + 1e-6).copied().collect(),
        };
        first_pose(&inside)
    }

    /// The learned dual sampler for these parameters, from `cache_dir` or trained and saved there.
    pub fn dual(
        &self,
        params: &LocalizationParams,
        cache_dir: &Path,
    ) -> Result<(RealDual, DualTraining, TrainingReport)> {
        let training = DualTraining::of(params, self.laser, self.max_range, 0x7472_6565);
        let path = cache_dir.join(format!("{}-{:016x}.tree", self.dataset.name, training.fingerprint()));
        let (dual, report) = RealDual::load_or_train(&path, &self.map, &training)
            .with_context(|| format!("the learned dual sampler of {}", self.dataset.name))?;
        Ok((dual, training, report))
    }

    /// The mean fit (share of returns within `tolerance` of an occupied cell, [`mcl_localizer::laser::scan_fit`]) of the
    /// last `n` scans of the log at the trajectory's poses for them.
    pub fn final_fit(&self, trajectory: &Trajectory, n: usize, tolerance: f64) -> Option<f64> {
        final_fit(&self.map, &self.log, trajectory, n, tolerance)
    }
}

/// The datasets of a real-data experiment, loaded, with a learned dual sampler per dataset when an algorithm needs
/// one.
pub struct RealData {
    /// The datasets by name, in name order.
    pub prepared: BTreeMap<String, Prepared>,
    /// The learned dual samplers by dataset name.
    pub duals: BTreeMap<String, RealDual>,
    /// What training made, one markdown line per dataset.
    pub training_notes: String,
}

/// The flags the real-data experiments refuse: they have no noise level and run nav2_amcl's defaults.
pub fn refuse_simulation_flags(name: &str, args: &ExperimentArgs) -> Result<()> {
    if args.noise.is_some() {
        bail!("{name} has no noise levels (real data)");
    }
    if !args.filter_overrides.is_empty() {
        bail!(
            "{name} runs nav2_amcl's default parameters; --filter is not supported here (run `mcl localize --params` \
             for other parameters)"
        );
    }
    Ok(())
}

impl RealData {
    /// Loads the datasets `names` for experiment `experiment` (full data or the quick versions); built maps go to
    /// `out/maps/`, samplers (trained on `training_scans` synthetic scans) are cached in `out/../cache/` (the
    /// harness's cache folder).
    pub fn load(
        experiment: &str,
        names: &[&str],
        args: &ExperimentArgs,
        algorithms: &[Algorithm],
        training_scans: usize,
    ) -> Result<Self> {
        let out = args.out_dir(experiment);
        let data = data_dir(&args.cache_dir(experiment))?;
        let mut prepared = BTreeMap::new();
        for &name in names {
            let ds = dataset(name, &data, args.quick)?;
            prepared.insert(name.to_string(), Prepared::load(&ds, &out.join("maps"))?);
        }
        let mut duals = BTreeMap::new();
        let mut training_notes = String::new();
        let needs_dual =
            algorithms.iter().any(|a| a.default_dual_approach().is_some() || *a == Algorithm::SensorResetting);
        if needs_dual {
            let cache = args.cache_dir(experiment);
            let params = experiment_params(Algorithm::Mixture, 1000, training_scans);
            for (name, p) in &prepared {
                eprintln!(
                    "{experiment}: learned dual sampler for {name} ({training_scans} synthetic scans, cached in {})",
                    cache.display()
                );
                let (dual, training, report) = p.dual(&params, &cache)?;
                let origin = if report.from_cache {
                    "read from the cache".to_string()
                } else {
                    format!("simulated in {:.0} s, built in {:.0} s", report.simulate_s, report.build_s)
                };
                let _ = writeln!(
                    training_notes,
                    "- `{name}`: {} sampler, {} features on {} beams, {} synthetic scans ({origin}), {:.1} MB",
                    training.sampler.name(),
                    training.features.name(),
                    training.beams,
                    training.scans,
                    report.memory_bytes as f64 / 1e6
                );
                duals.insert(name.clone(), dual);
            }
        }
        Ok(Self { prepared, duals, training_notes })
    }

    /// A dataset by name.
    pub fn get(&self, name: &str) -> Result<&Prepared> {
        self.prepared.get(name).ok_or_else(|| anyhow!("dataset `{name}` is not loaded"))
    }

    /// One replay of dataset `name` with parameters `params` and `options`.
    pub fn replay(&self, name: &str, params: &LocalizationParams, options: &RunOptions) -> Result<RunOutput> {
        let p = self.get(name)?;
        let localizer = Localizer::new(params, &p.map, p.max_range).map_err(|e| anyhow!("{e}"))?;
        Ok(localizer.run(&p.log, self.duals.get(name), options, &mut ())?)
    }

    /// The notes on the maps built from corrected logs, as markdown paragraphs.
    pub fn mapping_notes(&self) -> String {
        let mut s = String::new();
        for (name, p) in &self.prepared {
            if let Some(m) = &p.mapping {
                let _ = writeln!(
                    s,
                    "Map of `{name}` built from the corrected log: {} × {} cells at 0.05 m, {} occupied, {} free; \
                     {:.1}% of the corrected scans' end points on or next to an occupied cell (written to \
                     `maps/{name}-built.yaml`).\n",
                    m.width,
                    m.height,
                    m.occupied,
                    m.free,
                    100.0 * m.endpoint_hit_fraction
                );
            }
        }
        s
    }
}

/// One point of a real-data experiment: a dataset, an algorithm and a particle count.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RealPoint {
    /// The dataset's name.
    pub dataset: String,
    /// The algorithm.
    pub algorithm: Algorithm,
    /// m.
    pub particles: usize,
}

impl Point for RealPoint {
    fn key(&self) -> String {
        format!("{}/{}/{}", self.dataset, self.algorithm.name(), self.particles)
    }
}

/// Every combination of datasets, algorithms and particle counts, in dataset, algorithm-name and particle order.
pub fn real_points(datasets: &[&str], algorithms: &[Algorithm], particles: &[usize]) -> Vec<RealPoint> {
    let mut points: Vec<RealPoint> = datasets
        .iter()
        .flat_map(|d| {
            algorithms.iter().flat_map(move |&a| {
                particles.iter().map(move |&m| RealPoint { dataset: d.to_string(), algorithm: a, particles: m })
            })
        })
        .collect();
    points.sort_by(|a, b| {
        (&a.dataset, a.algorithm.name(), a.particles).cmp(&(&b.dataset, b.algorithm.name(), b.particles))
    });
    points.dedup();
    points
}

/// The filter's seed of run `r` of a point.
pub fn run_seed(seed: u64, point: &RealPoint, r: u64) -> u64 {
    use rand::Rng as _;
    mcl_filter::seeded_for(seed, mcl_harness::runner::point_hash(&point.key()), r).next_u64()
}

/// The parameters of the real-data experiments: nav2_amcl's defaults (the likelihood field with z_hit = z_rand =
/// 0.5, σ_hit = 0.2 m, 60 beams, alpha1…4 = 0.2, updates after 0.25 m or 0.2 rad), the algorithm and particle count
/// of the point, Mixture-MCL's φ = 0.1 (the article's), MCL with random samples at 5% (the article's §6.2), and the
/// dual sampler's training size.
pub fn experiment_params(algorithm: Algorithm, particles: usize, training_scans: usize) -> LocalizationParams {
    LocalizationParams {
        algorithm: Some(algorithm),
        particles,
        random_fraction: 0.05,
        mixing_ratio: 0.1,
        dual_training_scans: training_scans,
        ..LocalizationParams::default()
    }
}

/// Position errors of a run against the reference, by reference time: `(t, error)` for each reference pose that
/// has an estimate within `tolerance` seconds.
pub fn errors_against(out: &RunOutput, reference: &Trajectory, tolerance: f64) -> Vec<(f64, f64)> {
    let est = &out.trajectory.points;
    let mut v = Vec::new();
    for r in &reference.points {
        let k = est.partition_point(|p| p.timestamp < r.timestamp);
        let best = [k.checked_sub(1), (k < est.len()).then_some(k)]
            .into_iter()
            .flatten()
            .map(|i| &est[i])
            .filter(|p| (p.timestamp - r.timestamp).abs() <= tolerance)
            .min_by(|a, b| (a.timestamp - r.timestamp).abs().total_cmp(&(b.timestamp - r.timestamp).abs()));
        if let Some(p) = best {
            v.push((r.timestamp, p.pose.distance(&r.pose)));
        }
    }
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    v
}

/// The time of the last filter correction larger than `threshold` metres: at each scan the pose odometry predicts
/// from the previous scan's estimate (`previous ⊕ odometry motion`) is compared with the estimate; a larger
/// difference is a jump of the estimate. `None` when there is no such jump (the first pose counts as one, so a run
/// that never jumps converged at its start). Without a reference, the time after which the estimate no longer jumps
/// is when the filter committed to the pose it tracks.
pub fn last_jump(trajectory: &Trajectory, log: &Log, threshold: f64) -> Option<f64> {
    let mut odom: Vec<(f64, Pose2)> = log.scans().map(|s| (s.timestamp, s.odom_pose)).collect();
    odom.sort_by(|a, b| a.0.total_cmp(&b.0));
    let odom_at = |t: f64| {
        let k = odom.partition_point(|o| o.0 < t);
        [k.checked_sub(1), (k < odom.len()).then_some(k)]
            .into_iter()
            .flatten()
            .map(|i| odom[i])
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|o| o.1)
    };
    let pts = &trajectory.points;
    let mut last = pts.first().map(|p| p.timestamp);
    for w in pts.windows(2) {
        let (Some(o0), Some(o1)) = (odom_at(w[0].timestamp), odom_at(w[1].timestamp)) else { continue };
        let predicted = w[0].pose.compose(&o0.between(&o1));
        if predicted.distance(&w[1].pose) > threshold {
            last = Some(w[1].timestamp);
        }
    }
    last
}

/// The first time after which `values` stay at most `threshold` until the end, or `None` when the last value
/// exceeds it.
pub fn settles_at(values: &[(f64, f64)], threshold: f64) -> Option<f64> {
    let mut first = values.len();
    while first > 0 && values[first - 1].1 <= threshold {
        first -= 1;
    }
    values.get(first).map(|v| v.0)
}
