//! Behaviour of the grid over runs: convergence, normalisation, degenerate readings and actions, determinism
//! across thread counts, the kernel's properties and errors.

mod common;

use common::*;
use mcl_filter::seeded;
use mcl_filter::toy::ToyMotion;
use mcl_geometry::PoseBox;
use mcl_geometry::{Point2, Pose2, angle_diff};
use mcl_markov::{InitError, KernelError, LayoutError, MarkovGrid, MarkovParams, Region, SelectiveUpdate, StepError};
use mcl_motion::{Odometry, OdometryParams};
use std::f64::consts::PI;

fn small_room() -> mcl_geometry::OccupancyGrid {
    room(40, 30, 0.1, Pose2::IDENTITY)
}

fn bearings() -> Bearings {
    Bearings {
        landmarks: vec![Point2::new(0.3, 0.3), Point2::new(3.7, 2.6), Point2::new(0.4, 2.7), Point2::new(3.5, 0.2)],
        sigma: 5f64.to_radians(),
    }
}

/// A simulated drive: global localisation from uniform with the odometry model and the bearing sensor. Returns the
/// grid and the true pose at the end.
fn drive(selective: SelectiveUpdate, steps: usize) -> (MarkovGrid, Pose2, Vec<f64>) {
    let map = small_room();
    let config = MarkovParams { resolution: 0.1, angular_resolution_deg: 10.0, selective, ..Default::default() };
    let mut grid = MarkovGrid::over_map(&map, &config.validate().unwrap()).unwrap();
    let motion = OdometryParams { alpha1: 0.05, alpha2: 0.05, alpha3: 0.05, alpha4: 0.05, ..Default::default() }
        .validate()
        .unwrap();
    let sensor = bearings();
    let mut rng = seeded(21);
    let mut truth = Pose2::new(0.8, 0.7, 0.2);
    let mut errors = Vec::new();
    for i in 0..steps {
        let step = Pose2::new(0.15, 0.0, if i % 6 < 3 { 0.15 } else { -0.1 });
        truth = truth.compose(&step);
        let reading = sensor.simulate(&truth, &mut rng);
        let report = grid.step(&motion, &sensor, &Odometry::from_relative(step), &reading).unwrap();
        assert!(report.correct.applied);
        let total: f64 = grid.probabilities().iter().sum();
        assert!((total - 1.0).abs() < 1e-12, "step {i}: sum {total}");
        assert!(grid.probabilities().iter().all(|p| p.is_finite() && *p >= 0.0));
        errors.push(grid.estimate().max_cell.distance(&truth));
    }
    (grid, truth, errors)
}

#[test]
fn the_max_cell_converges_to_the_true_pose() {
    for selective in [SelectiveUpdate::Off, SelectiveUpdate::Mass { epsilon: 1e-6 }] {
        let (grid, truth, errors) = drive(selective, 10);
        let est = grid.estimate();
        assert!(est.max_cell.distance(&truth) < 0.15, "{selective:?}: max cell {:?}, truth {truth:?}", est.max_cell);
        assert!(angle_diff(est.max_cell.theta, truth.theta).abs() < 15f64.to_radians());
        assert!(est.mean.distance(&truth) < 0.15, "{selective:?}: mean {:?}", est.mean);
        assert!(est.covariance[0][0].sqrt() < 0.15 && est.covariance[1][1].sqrt() < 0.15);
        assert!(errors[errors.len() - 3..].iter().all(|&e| e < 0.2), "{errors:?}");
    }
}

#[test]
fn results_do_not_depend_on_the_number_of_threads() {
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| drive(SelectiveUpdate::Off, 3).0.probabilities().to_vec())
    };
    let (one, two) = (run(1), run(2));
    assert!(one.iter().zip(&two).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
fn broken_readings_leave_the_belief_as_predicted() {
    let map = small_room();
    let config = MarkovParams { resolution: 0.2, angular_resolution_deg: 30.0, ..Default::default() };
    let mut grid = MarkovGrid::over_map(&map, &config.validate().unwrap()).unwrap();
    grid.init_gaussian(&Pose2::new(2.0, 1.5, 0.0), [0.5, 0.5, 1.0]).unwrap();
    let before = grid.probabilities().to_vec();
    for value in [f64::NAN, f64::NEG_INFINITY, f64::INFINITY] {
        let report = grid.correct(&Constant(value), &());
        assert!(!report.applied, "{value}");
        assert_eq!(report.log_evidence, f64::NEG_INFINITY);
        let invalid = if value.is_nan() || value == f64::INFINITY { grid.layout().n_free_cells() } else { 0 };
        assert_eq!(report.invalid_likelihoods, invalid, "{value}");
        assert_eq!(grid.probabilities(), &before[..]);
    }
    // A reading that says nothing changes nothing, even at an extreme log likelihood (up to the rounding of
    // `ln p − 10⁶`, about 10⁶ · 2⁻⁵³ ≈ 10⁻¹⁰ relative).
    let report = grid.correct(&Constant(-1e6), &());
    assert!(report.applied);
    let rel = grid.probabilities().iter().zip(&before).map(|(a, b)| (a - b).abs() / b.max(1e-300)).fold(0.0, f64::max);
    assert!(rel < 1e-9, "{rel}");
}

#[test]
fn losing_all_mass_resets_to_uniform() {
    let region = PoseBox::planar(0.0, 1.0, 0.0, 1.0);
    let config = MarkovParams { resolution: 0.1, angular_resolution_deg: 90.0, ..Default::default() };
    let mut grid = MarkovGrid::over_box(&region, &config.validate().unwrap()).unwrap();
    let motion = ToyMotion::new([0.05, 0.05, 0.05]).unwrap();
    let report = grid.predict(&motion, &[30.0, 0.0, 0.0]).unwrap();
    assert!(report.reset_to_uniform);
    assert_eq!(report.retained_mass, 0.0);
    let p = 1.0 / grid.layout().n_cells() as f64;
    assert!(grid.probabilities().iter().all(|&v| (v - p).abs() < 1e-15));
}

#[test]
fn non_finite_actions_are_errors() {
    let region = PoseBox::planar(0.0, 1.0, 0.0, 1.0);
    let config = MarkovParams { resolution: 0.1, angular_resolution_deg: 90.0, ..Default::default() };
    let mut grid = MarkovGrid::over_box(&region, &config.validate().unwrap()).unwrap();
    let motion = OdometryParams::default().validate().unwrap();
    let bad = Odometry::new(Pose2::IDENTITY, Pose2 { x: f64::NAN, y: 0.0, theta: 0.0 });
    let err = grid.predict(&motion, &bad).unwrap_err();
    assert!(matches!(err, StepError::Kernel(KernelError::NonFiniteSample { .. })), "{err}");
    let total: f64 = grid.probabilities().iter().sum();
    assert!((total - 1.0).abs() < 1e-12);
}

#[test]
fn kernels_are_distributions_centred_on_the_motion() {
    // The toy motion moves by u in the world frame: every heading bin's kernel has mean u (in cells) and sums to 1.
    let region = PoseBox::planar(0.0, 4.0, 0.0, 4.0);
    let config = MarkovParams { resolution: 0.1, angular_resolution_deg: 30.0, ..Default::default() };
    let mut grid = MarkovGrid::over_box(&region, &config.validate().unwrap()).unwrap();
    let motion = ToyMotion::new([0.08, 0.05, 0.1]).unwrap();
    let u = [0.43, -0.21, 0.55];
    grid.predict(&motion, &u).unwrap();
    let k = grid.kernel();
    assert_eq!(k.n_theta(), 12);
    for bin in 0..12 {
        let (mut sum, mut mx, mut my, mut mt) = (0.0, 0.0, 0.0, 0.0);
        for dt in -6..6 {
            for dy in -20..=20 {
                for dx in -20..=20 {
                    let w = k.weight(bin, dx, dy, dt);
                    sum += w;
                    mx += w * dx as f64;
                    my += w * dy as f64;
                    mt += w * dt as f64;
                }
            }
        }
        assert!((sum - 1.0).abs() < 1e-12, "bin {bin}: {sum}");
        // Lattice means of a Gaussian sampled at unit spacing with σ ≥ 0.5 cells are the continuous means.
        assert!((mx - 4.3).abs() < 1e-3 && (my + 2.1).abs() < 1e-3, "bin {bin}: ({mx}, {my})");
        // 0.55 rad = 1.05 bins of 30°, σ = 0.19 bins: the lattice mean is 1 to within the sub-bin offsets.
        assert!((mt - 0.55 / 30f64.to_radians()).abs() < 0.1, "bin {bin}: {mt}");
    }
    // The odometry model turns its displacement with the source heading.
    let motion = OdometryParams::default().validate().unwrap();
    grid.predict(&motion, &Odometry::from_relative(Pose2::new(0.5, 0.0, 0.0))).unwrap();
    let k = grid.kernel();
    for bin in [0, 3, 7] {
        let theta = grid.layout().headings().centres()[bin];
        let (mut mx, mut my) = (0.0, 0.0);
        for dt in -6..6 {
            for dy in -20..=20 {
                for dx in -20..=20 {
                    let w = k.weight(bin, dx, dy, dt);
                    mx += w * dx as f64 * 0.1;
                    my += w * dy as f64 * 0.1;
                }
            }
        }
        let (ex, ey) = (0.5 * theta.cos(), 0.5 * theta.sin());
        assert!((mx - ex).hypot(my - ey) < 0.05, "bin {bin}: ({mx}, {my}) vs ({ex}, {ey})");
    }
}

#[test]
fn a_short_step_moves_the_belief_with_source_subdivisions() {
    // A 3 cm step on 10 cm cells: from the cell centre alone the mean hardly moves; the sub-cell points move it.
    let region = PoseBox::planar(0.0, 3.0, 0.0, 3.0);
    let motion = ToyMotion::new([0.01, 0.01, 0.01]).unwrap();
    let moved = |s: usize| {
        let mut p = MarkovParams { resolution: 0.1, angular_resolution_deg: 90.0, ..Default::default() };
        p.kernel.source_subdivisions = s;
        let mut grid = MarkovGrid::over_box(&region, &p.validate().unwrap()).unwrap();
        grid.init_gaussian(&Pose2::new(1.5, 1.5, 0.0), [0.2, 0.2, 0.3]).unwrap();
        let before = grid.estimate().mean;
        for _ in 0..10 {
            grid.predict(&motion, &[0.03, 0.0, 0.0]).unwrap();
        }
        grid.estimate().mean.x - before.x
    };
    let (centre, sub) = (moved(1), moved(8));
    assert!(centre < 0.05, "from the centre: {centre}");
    assert!((sub - 0.3).abs() < 0.04, "with 8 points per axis: {sub}");
}

#[test]
fn bad_regions_and_initial_beliefs_are_errors_naming_the_field() {
    let config = MarkovParams::default().validate().unwrap();
    let flat = PoseBox { min: [0.0, 1.0, -PI], max: [2.0, 1.0, PI] };
    match MarkovGrid::over_box(&flat, &config) {
        Err(e @ LayoutError::EmptyRegion { field: "region.y", .. }) => assert!(e.to_string().contains("region.y")),
        other => panic!("expected an empty region error, got {other:?}"),
    }
    let nan = PoseBox { min: [f64::NAN, 0.0, -PI], max: [1.0, 1.0, PI] };
    assert!(matches!(MarkovGrid::over_box(&nan, &config), Err(LayoutError::EmptyRegion { field: "region.x", .. })));
    let e = MarkovParams { resolution: -0.08, ..Default::default() }.validate().unwrap_err();
    assert_eq!(e.field, "resolution");
    let e = MarkovParams { angular_resolution_deg: 0.0, ..Default::default() }.validate().unwrap_err();
    assert_eq!(e.field, "angular_resolution_deg");

    let mut grid = MarkovGrid::new(Region::Box(PoseBox::planar(0.0, 1.0, 0.0, 1.0)), &config).unwrap();
    let e = grid.init_gaussian(&Pose2::new(0.5, 0.5, 0.0), [0.1, 0.0, 0.1]).unwrap_err();
    assert!(matches!(e, InitError::BadField { field: "std.y", .. }), "{e}");
    let e = grid.init_gaussian(&Pose2 { x: f64::INFINITY, y: 0.5, theta: 0.0 }, [0.1, 0.1, 0.1]).unwrap_err();
    assert!(matches!(e, InitError::BadField { field: "mean.x", .. }), "{e}");
    let n = grid.layout().n_cells();
    assert!(matches!(grid.set_probabilities(&[1.0]), Err(InitError::WrongLength { .. })));
    assert!(matches!(grid.set_probabilities(&vec![0.0; n]), Err(InitError::NoMass)));
    let mut v = vec![1.0; n];
    v[3] = -1.0;
    assert!(matches!(grid.set_probabilities(&v), Err(InitError::BadProbability { index: 3, .. })));
    assert!(matches!(grid.init_from_log_density(|_| f64::NEG_INFINITY), Err(InitError::NoMass)));
}

#[test]
fn a_gaussian_start_peaks_at_its_mean_and_memory_is_reported() {
    let map = small_room();
    let config = MarkovParams { resolution: 0.1, angular_resolution_deg: 10.0, ..Default::default() };
    let mut grid = MarkovGrid::over_map(&map, &config.validate().unwrap()).unwrap();
    let start = Pose2::new(1.52, 1.13, -2.0);
    grid.init_gaussian(&start, [0.2, 0.2, 0.3]).unwrap();
    let est = grid.estimate();
    assert_eq!(grid.layout().cell_index(&est.max_cell), grid.layout().cell_index(&start));
    assert!(est.mean.distance(&start) < 0.02 && angle_diff(est.mean.theta, start.theta).abs() < 0.02);
    assert!((est.covariance[0][0].sqrt() - 0.2).abs() < 0.02);
    // 40 × 30 cells × 36 headings × 16 bytes, plus the rest.
    let m = grid.memory();
    assert_eq!(m.belief + m.scratch, 40 * 30 * 36 * MarkovGrid::BYTES_PER_CELL);
    assert!(grid.memory_bytes() >= m.belief + m.scratch + m.layout);
    assert!(grid.memory_bytes() < 2 * (m.belief + m.scratch) + (1 << 20));
}
