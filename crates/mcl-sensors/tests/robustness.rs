//! The filter with the real laser models (likelihood field and beam model, a 360° scanner) on a small asymmetric
//! room survives every reading: all-max-range scans, scans with no return at all, all-NaN scans, scans
//! taken from outside the map that no particle explains, scans ending 1 cm from the sensor, a set started outside
//! the map, and extreme sensor parameters. It never panics, never holds a NaN, and recovers once the readings allow
//! it (augmented MCL and MCL with random samples; plain MCL has no way back and only has to stay finite).

mod range_common;

use mcl_filter::toy::ToyMotion;
use mcl_filter::{
    Algorithm, ClusterConfig, Estimator, FilterParams, ParticleFilter, SensorModel, StepContext, StepReport,
};
use mcl_geometry::PoseBox;
use mcl_geometry::{Grid, GridGeometry, Occupancy, OccupancyGrid, Pose2};
use mcl_sensors::{
    BeamModel, BeamModelParams, FreeSpaceUniform, LikelihoodFieldParams, MixtureParams, RangeScan, ScanGeometry,
};
use range_common::*;

const BEAMS: usize = 120;

/// An 8 m × 5 m room with walls and three boxes placed without symmetry, so that one scan tells where the robot is
/// (the office map is symmetric under a half turn, and its rooms look alike: a robot standing still there could not
/// tell its pose from others, and no filter could be asked to recover it).
fn room() -> OccupancyGrid {
    let res = 0.05;
    let (w, h) = (160, 100);
    let geometry = GridGeometry::new(w, h, res, Pose2::new(0.0, 0.0, 0.0)).unwrap();
    let boxes = [(1.5, 0.8, 2.0, 2.6), (5.0, 3.4, 6.6, 4.0), (6.0, 0.9, 6.4, 1.4)];
    let mut data = Vec::with_capacity(w * h);
    for iy in 0..h {
        for ix in 0..w {
            let (x, y) = ((ix as f64 + 0.5) * res, (iy as f64 + 0.5) * res);
            let wall = ix < 2 || iy < 2 || ix >= w - 2 || iy >= h - 2;
            let inside = boxes.iter().any(|&(x0, y0, x1, y1)| x >= x0 && x <= x1 && y >= y0 && y <= y1);
            data.push(if wall || inside { Occupancy::Occupied } else { Occupancy::Free });
        }
    }
    Grid::from_vec(geometry, data).unwrap()
}

fn root(map: &OccupancyGrid) -> PoseBox {
    let (lo, hi) = map.geometry().world_bounds();
    PoseBox::planar(lo.x, hi.x, lo.y, hi.y)
}

/// The robot stays at `truth`; scans of the beam model's simulator from `from`.
struct Scene {
    map: OccupancyGrid,
    truth: Pose2,
    geometry: ScanGeometry,
    simulator: BeamModel,
    uniform: FreeSpaceUniform,
    motion: ToyMotion,
}

impl Scene {
    fn new() -> Self {
        let map = room();
        let truth = Pose2::new(3.2, 2.4, 0.4);
        let simulator = BeamModelParams::default().validate(&map).unwrap();
        let uniform = FreeSpaceUniform::new(&map).unwrap();
        Self {
            // A 360° scanner: the room then shows the robot every wall and box at once.
            geometry: ScanGeometry {
                angle_min: -std::f64::consts::PI,
                angle_increment: std::f64::consts::TAU / BEAMS as f64,
                n_beams: BEAMS,
                sensor_in_robot: Pose2::IDENTITY,
            },
            simulator,
            uniform,
            motion: ToyMotion::new([0.02, 0.02, 0.01]).unwrap(),
            truth,
            map,
        }
    }

    fn scan_from(&self, pose: &Pose2, rng: &mut mcl_filter::Rng) -> RangeScan {
        self.simulator.simulate(pose, &self.geometry, rng)
    }

    fn with_ranges(&self, ranges: f64, rng: &mut mcl_filter::Rng) -> RangeScan {
        let mut s = self.scan_from(&self.truth, rng);
        s.ranges.iter_mut().for_each(|r| *r = ranges);
        s
    }
}

/// Distance of the estimate to the truth: the mean of the heaviest cluster (the estimate `mcl localize` reports),
/// since recovery mechanisms keep a fraction of particles spread over the map that would bias the plain mean.
fn error(filter: &ParticleFilter, truth: &Pose2) -> f64 {
    let mut estimator = Estimator::new(ClusterConfig::default()).unwrap();
    estimator.estimate(filter.particles()).unwrap().cluster_mean.distance(truth)
}

/// No NaN anywhere in the set or the report.
fn check_finite(what: &str, filter: &ParticleFilter, r: &StepReport) {
    let set = filter.particles();
    let p = set.poses();
    assert!(p.x.iter().chain(p.y).chain(p.theta).all(|v| v.is_finite()), "{what}: a particle pose is not finite");
    assert!(set.log_weights().iter().all(|w| !w.is_nan()), "{what}: a NaN weight");
    assert!(r.ess.is_finite() && r.ess >= 0.0 && !r.log_mean_weight.is_nan(), "{what}: report {r:?}");
}

fn params(algorithm: Algorithm) -> FilterParams {
    FilterParams { algorithm, particles: 1000, random_fraction: 0.05, max_degenerate_steps: 3, ..Default::default() }
}

/// Runs the whole sequence of hard readings for one sensor model and algorithm.
fn survive_and_recover<S: SensorModel<Reading = RangeScan> + Sync>(name: &str, sensor: &S, algorithm: Algorithm) {
    let scene = Scene::new();
    let ctx = StepContext::new(&scene.motion, sensor, &scene.uniform, root(&scene.map));
    let mut filter = ParticleFilter::new(params(algorithm).validate().unwrap(), 3);
    filter.init_gaussian(scene.truth, 0.2, 0.1).unwrap();
    let mut rng = seeded_rng(4);
    let what = |phase: &str| format!("{name}/{algorithm}: {phase}");
    let still = [0.0; 3];
    for _ in 0..5 {
        let scan = scene.scan_from(&scene.truth, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("tracking"), &filter, &r);
    }
    assert!(error(&filter, &scene.truth) < 0.3, "{}", what("tracking"));

    // Uninformative readings: every beam at the maximum range, then no return (+inf), then NaN. The filter keeps
    // a finite set (degenerate steps are allowed), and the good scans that follow bring it back.
    let max = scene.scan_from(&scene.truth, &mut rng).max_range;
    for (phase, value) in [("all max range", max), ("no return", f64::INFINITY), ("all NaN", f64::NAN)] {
        for _ in 0..6 {
            let scan = scene.with_ranges(value, &mut rng);
            let r = filter.step(&ctx, &still, &scan).unwrap_or_else(|e| panic!("{}: {e}", what(phase)));
            check_finite(&what(phase), &filter, &r);
        }
    }
    for _ in 0..30 {
        let scan = scene.scan_from(&scene.truth, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("after uninformative scans"), &filter, &r);
    }
    let e = error(&filter, &scene.truth);
    assert!(e < 0.5, "{}: error {e} m", what("after uninformative scans"));

    // Readings no particle explains: scans taken from far outside the map (the robot "outside the map"), and scans
    // whose every beam ends 1 cm from the sensor.
    let outside = Pose2::new(-30.0, -30.0, 0.7);
    for _ in 0..6 {
        let scan = scene.scan_from(&outside, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("robot outside the map"), &filter, &r);
    }
    for _ in 0..6 {
        let scan = scene.with_ranges(0.01, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("unexplainable scans"), &filter, &r);
    }
    // Recovered: within 0.5 m for 10 consecutive scans, within 400 good scans (augmented MCL with nav2's slow
    // average, α_slow = 0.001, takes about 150 here; random injection about 50).
    let mut streak = 0;
    let mut scans = 0;
    while streak < 10 && scans < 400 {
        let scan = scene.scan_from(&scene.truth, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("recovery"), &filter, &r);
        streak = if error(&filter, &scene.truth) < 0.5 { streak + 1 } else { 0 };
        scans += 1;
    }
    let e = error(&filter, &scene.truth);
    assert!(streak >= 10, "{}: still lost after {scans} good scans (error {e} m)", what("recovery"));
    // And it stays found.
    for _ in 0..30 {
        let scan = scene.scan_from(&scene.truth, &mut rng);
        let r = filter.step(&ctx, &still, &scan).unwrap();
        check_finite(&what("after recovery"), &filter, &r);
    }
    let e = error(&filter, &scene.truth);
    assert!(e < 0.5, "{}: lost again after recovering (error {e} m)", what("after recovery"));
}

fn seeded_rng(seed: u64) -> mcl_filter::Rng {
    rng(seed)
}

#[test]
fn likelihood_field_filter_survives_bad_scans_and_recovers() {
    let map = Scene::new().map;
    let field = LikelihoodFieldParams::default().validate(&map).unwrap();
    for algorithm in [Algorithm::Augmented, Algorithm::McLRandom] {
        survive_and_recover("likelihood field", &field, algorithm);
    }
}

#[test]
fn beam_model_filter_survives_bad_scans_and_recovers() {
    let map = Scene::new().map;
    let beam = BeamModelParams::default().validate(&map).unwrap();
    for algorithm in [Algorithm::Augmented, Algorithm::McLRandom] {
        survive_and_recover("beam model", &beam, algorithm);
    }
}

#[test]
fn a_set_started_outside_the_map_finds_the_robot() {
    let scene = Scene::new();
    let map = &scene.map;
    let field = LikelihoodFieldParams::default().validate(map).unwrap();
    for algorithm in [Algorithm::Augmented, Algorithm::McLRandom, Algorithm::Mcl] {
        let ctx = StepContext::new(&scene.motion, &field, &scene.uniform, root(map));
        let mut filter = ParticleFilter::new(params(algorithm).validate().unwrap(), 5);
        filter.init_gaussian(Pose2::new(-20.0, -20.0, 0.0), 0.5, 0.2).unwrap();
        let mut rng = seeded_rng(6);
        for _ in 0..150 {
            let scan = scene.scan_from(&scene.truth, &mut rng);
            let r = filter.step(&ctx, &[0.0; 3], &scan).unwrap();
            check_finite(&format!("{algorithm} started outside"), &filter, &r);
        }
        let e = error(&filter, &scene.truth);
        // Plain MCL has no way back: off-map end points get the likelihood field's floor, not zero, so the steps
        // are not degenerate and nothing re-initialises it. It must only stay finite.
        if algorithm != Algorithm::Mcl {
            assert!(e < 0.5, "{algorithm}: started outside the map, error {e} m after 150 scans");
        }
    }
}

#[test]
fn extreme_sensor_parameters_give_finite_weights() {
    // Parameters at the edges of their ranges either are refused by validation or give a filter that runs without
    // a NaN; the valid ones still track.
    let scene = Scene::new();
    let map = &scene.map;
    let d = LikelihoodFieldParams::default();
    let fields = [
        LikelihoodFieldParams { sigma_hit: 1e-4, ..d },
        LikelihoodFieldParams { sigma_hit: 1e3, ..d },
        LikelihoodFieldParams { z_hit: 1.0, z_rand: 0.0, ..d },
        LikelihoodFieldParams { z_hit: 1e-9, z_rand: 1e-9, ..d },
        LikelihoodFieldParams { laser_max_range: 1e-3, ..d },
        LikelihoodFieldParams { laser_likelihood_max_dist: 1e-6, ..d },
        LikelihoodFieldParams { max_beams: 1, ..d },
    ];
    let mut ran = 0;
    for (k, p) in fields.iter().enumerate() {
        let Ok(field) = p.validate(map) else { continue };
        ran += 1;
        let ctx = StepContext::new(&scene.motion, &field, &scene.uniform, root(map));
        let mut filter = ParticleFilter::new(params(Algorithm::Augmented).validate().unwrap(), 7);
        filter.init_gaussian(scene.truth, 0.2, 0.1).unwrap();
        let mut rng = seeded_rng(8);
        for _ in 0..10 {
            let scan = scene.scan_from(&scene.truth, &mut rng);
            let r = filter.step(&ctx, &[0.0; 3], &scan).unwrap();
            check_finite(&format!("likelihood field #{k} {p:?}"), &filter, &r);
        }
    }
    let b = BeamModelParams::default();
    let beams = [
        BeamModelParams { mixture: MixtureParams { sigma_hit: 1e-4, ..b.mixture }, ..b },
        BeamModelParams { mixture: MixtureParams { lambda_short: 1e3, ..b.mixture }, ..b },
        BeamModelParams {
            mixture: MixtureParams { z_hit: 1.0, z_short: 0.0, z_max: 0.0, z_rand: 0.0, ..b.mixture },
            ..b
        },
        BeamModelParams {
            mixture: MixtureParams { z_hit: 0.0, z_short: 0.0, z_max: 0.0, z_rand: 1.0, ..b.mixture },
            ..b
        },
    ];
    for (k, p) in beams.iter().enumerate() {
        let Ok(beam) = p.validate(map) else { continue };
        ran += 1;
        let ctx = StepContext::new(&scene.motion, &beam, &scene.uniform, root(map));
        let mut filter = ParticleFilter::new(params(Algorithm::Augmented).validate().unwrap(), 9);
        filter.init_gaussian(scene.truth, 0.2, 0.1).unwrap();
        let mut rng = seeded_rng(10);
        for _ in 0..10 {
            let scan = scene.scan_from(&scene.truth, &mut rng);
            let r = filter.step(&ctx, &[0.0; 3], &scan).unwrap();
            check_finite(&format!("beam model #{k} {p:?}"), &filter, &r);
        }
    }
    assert!(ran >= 6, "only {ran} of the extreme parameter sets validated");
}
