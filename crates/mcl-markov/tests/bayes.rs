//! One prediction and one correction of the grid against the Bayes update computed directly from its definition
//! over the same cells (no kernels, no translation invariance), to 1e-9.

mod common;

use common::*;
use mcl_filter::toy::{ToyMotion, ToySensor};
use mcl_filter::{SensorModel, seeded};
use mcl_geometry::PoseBox;
use mcl_geometry::{Point2, Pose2};
use mcl_markov::{KernelParams, MarkovGrid, MarkovParams, Region};
use mcl_motion::{Odometry, OdometryParams};

/// Kernels with no truncation: the window grows until its faces carry no mass.
fn exact_kernel(subdivisions: usize) -> KernelParams {
    KernelParams { tolerance: 0.0, source_subdivisions: subdivisions, ..Default::default() }
}

#[test]
fn odometry_step_on_a_yawed_map_equals_brute_force_bayes() {
    // A 2 m × 1.5 m room at 12.5 cm whose frame is turned by 0.3 rad, cells of 25 cm, 45° heading bins.
    let map = room(16, 12, 0.125, Pose2::new(1.0, -0.5, 0.3));
    // Every third cell: the convolution adds whole rows; every eleventh: it adds cell by cell.
    for (subdivisions, every) in [(1, 3), (2, 3), (2, 11)] {
        let config = MarkovParams {
            resolution: 0.25,
            angular_resolution_deg: 45.0,
            kernel: exact_kernel(subdivisions),
            ..Default::default()
        }
        .validate()
        .unwrap();
        let mut grid = MarkovGrid::over_map(&map, &config).unwrap();
        assert_eq!(grid.layout().n_cells(), 8 * 6 * 8);
        grid.set_probabilities(&sparse_prior(grid.layout().n_cells(), every)).unwrap();
        let prior = grid.probabilities().to_vec();

        let motion = OdometryParams::default().validate().unwrap();
        let action = Odometry::new(Pose2::new(3.0, 1.0, 0.2), Pose2::new(3.3, 1.05, 0.5));
        let origin = map.geometry().origin();
        let sensor = Bearings {
            landmarks: vec![
                origin.transform_point(Point2::new(0.0, 0.0)),
                origin.transform_point(Point2::new(2.0, 1.5)),
                origin.transform_point(Point2::new(0.3, 1.6)),
            ],
            sigma: 0.3,
        };
        let truth = grid.layout().cell_pose(5 * 48 + 2 * 8 + 3).unwrap();
        let reading = sensor.simulate(&truth, &mut seeded(11));

        let mut expected = brute_force_predict(&grid, &prior, &motion, &action, subdivisions, 8, 0);
        let retained = normalise(&mut expected);
        let predict = grid.predict(&motion, &action).unwrap();
        assert!((predict.retained_mass - retained).abs() < 1e-9, "{} vs {retained}", predict.retained_mass);
        assert!(retained < 0.999, "some mass must hit the walls for the test to mean something: {retained}");
        let d = max_abs_diff(grid.probabilities(), &expected);
        assert!(d < 1e-9, "prediction differs by {d} (s = {subdivisions}, every {every})");

        let expected = brute_force_correct(&grid, &expected, |p| sensor.log_likelihood(&reading, p));
        let correct = grid.correct(&sensor, &reading);
        assert!(correct.applied);
        let d = max_abs_diff(grid.probabilities(), &expected);
        assert!(d < 1e-9, "posterior differs by {d} (s = {subdivisions}, every {every})");
        let total: f64 = grid.probabilities().iter().sum();
        assert!((total - 1.0).abs() < 1e-12);
        // Cells that are not free hold nothing.
        let l = grid.layout();
        assert!((0..l.n_cells()).filter(|&i| !l.is_free(i)).all(|i| grid.probabilities()[i] == 0.0));
    }
}

#[test]
fn toy_step_over_a_box_with_a_partial_heading_range_equals_brute_force_bayes() {
    // Headings in [−0.5, 0.5]: four bins of 0.25 rad that do not wrap, so mass turning out of them is lost too.
    let region = PoseBox { min: [0.0, 0.0, -0.5], max: [1.5, 1.0, 0.5] };
    let config = MarkovParams {
        resolution: 0.125,
        angular_resolution_deg: 0.25f64.to_degrees(),
        kernel: exact_kernel(1),
        ..Default::default()
    }
    .validate()
    .unwrap();
    let mut grid = MarkovGrid::new(Region::Box(region), &config).unwrap();
    assert_eq!((grid.layout().n_xy(), grid.layout().n_theta()), (12 * 8, 4));
    assert!(!grid.layout().headings().is_periodic());
    grid.set_probabilities(&uneven_prior(grid.layout().n_cells())).unwrap();
    let prior = grid.probabilities().to_vec();

    let motion = ToyMotion::new([0.1, 0.07, 0.15]).unwrap();
    let u = [0.2, -0.1, 0.2];
    let sensor = ToySensor::new([0.3, 0.2, 0.4]).unwrap();
    let reading = [0.8, 0.4, 0.1];

    let mut expected = brute_force_predict(&grid, &prior, &motion, &u, 1, 16, 8);
    let retained = normalise(&mut expected);
    let predict = grid.predict(&motion, &u).unwrap();
    assert!((predict.retained_mass - retained).abs() < 1e-9, "{} vs {retained}", predict.retained_mass);
    assert!(retained < 0.95, "mass leaves the box: {retained}");
    let d = max_abs_diff(grid.probabilities(), &expected);
    assert!(d < 1e-9, "prediction differs by {d}");

    let prepared = sensor.prepare(&reading);
    let expected = brute_force_correct(&grid, &expected, |p| {
        let mut out = [0.0];
        sensor.log_likelihoods(&prepared, mcl_filter::Poses::new(&[p.x], &[p.y], &[p.theta]), &mut out);
        out[0]
    });
    grid.correct(&sensor, &reading);
    let d = max_abs_diff(grid.probabilities(), &expected);
    assert!(d < 1e-9, "posterior differs by {d}");
}

#[test]
fn truncated_kernels_stay_close_to_the_exact_update() {
    // With the default tolerance (10⁻⁶ of the mass per kernel) the update moves each cell by at most about that.
    let map = room(16, 12, 0.125, Pose2::IDENTITY);
    let motion = OdometryParams::default().validate().unwrap();
    let action = Odometry::new(Pose2::IDENTITY, Pose2::new(0.3, 0.0, 0.3));
    let run = |kernel: KernelParams| {
        let config = MarkovParams { resolution: 0.125, angular_resolution_deg: 30.0, kernel, ..Default::default() };
        let mut grid = MarkovGrid::over_map(&map, &config.validate().unwrap()).unwrap();
        grid.set_probabilities(&uneven_prior(grid.layout().n_cells())).unwrap();
        let report = grid.predict(&motion, &action).unwrap();
        (grid.probabilities().to_vec(), report.kernel_entries)
    };
    let (exact, n_exact) = run(KernelParams { tolerance: 1e-13, ..Default::default() });
    let (approx, n_approx) = run(KernelParams::default());
    assert!(n_approx < n_exact, "truncation keeps fewer entries: {n_approx} vs {n_exact}");
    let d = max_abs_diff(&exact, &approx);
    assert!(d < 1e-5, "{d}");
}
