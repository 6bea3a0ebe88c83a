//! The metrics against values computed by hand.

use mcl_geometry::Pose2;
use mcl_logs::{
    Alignment, Association, ErrorStats, EvaluationConfig, MetricsError, Relation, RelationsConfig, RpeDelta,
    Trajectory, absolute_trajectory_error, associate, convergence, evaluate, fraction_of_time_within,
    longest_time_beyond, relations_error, relative_pose_error,
};

/// A curvy reference trajectory: 50 poses, 1 s apart, along a sine.
fn reference() -> Trajectory {
    Trajectory::from_poses((0..50).map(|i| {
        let t = i as f64;
        let x = 0.5 * t;
        let y = (0.3 * t).sin() * 2.0;
        (t, Pose2::new(x, y, (0.6 * (0.3 * t).cos()).atan2(0.5)))
    }))
}

/// `reference` seen through `estimate_from_reference`: the estimate ⊕-mapped by the transform.
fn mapped(traj: &Trajectory, transform: &Pose2) -> Trajectory {
    traj.transformed(transform)
}

fn assert_close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b}");
}

#[test]
fn error_stats_by_hand() {
    let s = ErrorStats::of(&[3.0, 4.0]);
    assert_close(s.rmse, 12.5f64.sqrt(), 1e-15);
    assert_eq!((s.n, s.mean, s.median, s.std, s.max), (2, 3.5, 3.5, 0.5, 4.0));
    let s = ErrorStats::of(&[5.0, 1.0, 3.0]);
    assert_eq!((s.median, s.max), (3.0, 5.0));
}

#[test]
fn ate_of_a_shifted_trajectory() {
    let r = reference();
    let shift = Pose2::new(0.3, -0.4, 0.0);
    let e = mapped(&r, &shift);
    let pairs = associate(&r, &e, Association::ByIndex).unwrap();
    // Without alignment every position error is the shift's length, 0.5 m; headings agree.
    let ate = absolute_trajectory_error(&pairs, Alignment::None).unwrap();
    assert_close(ate.position.rmse, 0.5, 1e-12);
    assert_close(ate.position.max, 0.5, 1e-12);
    assert_close(ate.position.median, 0.5, 1e-12);
    assert_close(ate.heading_deg.max, 0.0, 1e-12);
    // The best fit undoes it.
    let ate = absolute_trajectory_error(&pairs, Alignment::BestFit).unwrap();
    assert!(ate.position.max < 1e-9, "{ate:?}");
    assert_close(ate.transform.x, -0.3, 1e-9);
    assert_close(ate.transform.y, 0.4, 1e-9);
}

#[test]
fn ate_of_a_rotated_and_shifted_trajectory() {
    let r = reference();
    let estimate_from_reference = Pose2::new(5.0, -2.0, 1.1);
    let e = mapped(&r, &estimate_from_reference);
    let pairs = associate(&r, &e, Association::ByIndex).unwrap();
    let none = absolute_trajectory_error(&pairs, Alignment::None).unwrap();
    // The heading error of every pose is the rotation, 1.1 rad.
    assert_close(none.heading_deg.mean, 1.1f64.to_degrees(), 1e-9);
    assert!(none.position.mean > 1.0);
    for alignment in [Alignment::BestFit, Alignment::Given(estimate_from_reference.inverse())] {
        let ate = absolute_trajectory_error(&pairs, alignment).unwrap();
        assert!(ate.position.max < 1e-9 && ate.heading_deg.max < 1e-7, "{alignment:?}: {ate:?}");
    }
}

#[test]
fn ate_of_a_noisy_trajectory_by_hand() {
    // Reference on the x axis; estimate 0.1 m off in y at odd indices, exactly on at even ones.
    let r = Trajectory::from_poses((0..4).map(|i| (i as f64, Pose2::new(i as f64, 0.0, 0.0))));
    let e = Trajectory::from_poses(
        (0..4).map(|i| (i as f64, Pose2::new(i as f64, if i % 2 == 1 { 0.1 } else { 0.0 }, 0.0))),
    );
    let pairs = associate(&r, &e, Association::ByIndex).unwrap();
    let ate = absolute_trajectory_error(&pairs, Alignment::None).unwrap();
    assert_close(ate.position.rmse, (0.02f64 / 4.0).sqrt(), 1e-12);
    assert_close(ate.position.mean, 0.05, 1e-12);
    assert_close(ate.position.median, 0.05, 1e-12);
}

#[test]
fn association_by_timestamp() {
    let r = Trajectory::from_poses([(1.0, Pose2::new(1.0, 0.0, 0.0)), (2.0, Pose2::new(2.0, 0.0, 0.0))]);
    // Unsorted estimates, at 0.9, 2.05 and 1.04 s.
    let e = Trajectory::from_poses([
        (0.9, Pose2::new(10.0, 0.0, 0.0)),
        (2.05, Pose2::new(20.0, 0.0, 0.0)),
        (1.04, Pose2::new(11.0, 0.0, 0.0)),
    ]);
    let pairs = associate(&r, &e, Association::ByTimestamp { tolerance: 0.1 }).unwrap();
    let est_x: Vec<f64> = pairs.iter().map(|p| p.estimate.x).collect();
    assert_eq!(est_x, vec![11.0, 20.0], "nearest in time");
    let pairs = associate(&r, &e, Association::ByTimestamp { tolerance: 0.045 }).unwrap();
    assert_eq!(pairs.len(), 1);
    assert_eq!(associate(&r, &e, Association::ByTimestamp { tolerance: 0.01 }), Err(MetricsError::NoPairs));
    assert!(matches!(
        associate(&r, &e, Association::ByTimestamp { tolerance: -1.0 }),
        Err(MetricsError::InvalidParameter { name: "tolerance", .. })
    ));
}

/// Relations between every pose and the one `k` later, taken from `traj` itself (the ground truth).
fn relations_of(traj: &Trajectory, k: usize) -> Vec<Relation> {
    traj.points
        .windows(k + 1)
        .map(|w| Relation {
            t1: w[0].timestamp,
            t2: w[k].timestamp,
            delta: w[0].pose.between(&w[k].pose),
            z: 0.0,
            roll: 0.0,
            pitch: 0.0,
        })
        .collect()
}

#[test]
fn relations_metric() {
    let r = reference();
    let rel = relations_of(&r, 3);
    let exact = relations_error(&r, &rel, &RelationsConfig::default()).unwrap();
    assert_eq!((exact.n_relations, exact.n_used), (47, 47));
    assert!(exact.translation.max < 1e-12 && exact.rotation_deg.max < 1e-10, "{exact:?}");
    // A rigid transform of the whole estimate does not change relative poses.
    let moved = relations_error(&mapped(&r, &Pose2::new(3.0, 1.0, 2.0)), &rel, &RelationsConfig::default()).unwrap();
    assert!(moved.translation.max < 1e-9 && moved.rotation_deg.max < 1e-9);
    // Pose 10 displaced by 0.1 m and turned by 2°: the relations 7→10 and 10→13 see it.
    let mut bad = r.clone();
    let p = bad.points[10].pose;
    bad.points[10].pose = Pose2::new(p.x + 0.1, p.y, p.theta + 2f64.to_radians());
    let rep = relations_error(&bad, &rel, &RelationsConfig::default()).unwrap();
    // Relation 7→10: the translational error is the displacement, 0.1 m, the rotational error 2°. Relation 10→13:
    // also 2°, and the translation p13 − p10 seen from the displaced, turned pose 10 instead of the true one.
    let (p10, p13, q10) = (r.points[10].pose, r.points[13].pose, bad.points[10].pose);
    let rot = |th: f64, x: f64, y: f64| (th.cos() * x + th.sin() * y, -th.sin() * x + th.cos() * y);
    let est = rot(q10.theta, p13.x - q10.x, p13.y - q10.y);
    let truth = rot(p10.theta, p13.x - p10.x, p13.y - p10.y);
    let second = (est.0 - truth.0).hypot(est.1 - truth.1);
    assert_close(rep.translation.max, second.max(0.1), 1e-12);
    assert_close(rep.translation.mean, (0.1 + second) / 47.0, 1e-12);
    assert_close(rep.rotation_deg.max, 2.0, 1e-9);
    assert_close(rep.rotation_deg.mean, 4.0 / 47.0, 1e-9);
    // Relations whose timestamps are not in the estimate are not used; timestamps can be shifted onto its clock.
    let late = r.shifted_in_time(100.0);
    assert_eq!(relations_error(&late, &rel, &RelationsConfig::default()), Err(MetricsError::NoPairs));
    let cfg = RelationsConfig { tolerance: 1e-6, estimate_time_offset: -100.0 };
    assert_eq!(relations_error(&late, &rel, &cfg).unwrap().n_used, 47);
    let half = Trajectory { points: r.points[..25].to_vec() };
    assert_eq!(relations_error(&half, &rel, &RelationsConfig::default()).unwrap().n_used, 22);
}

#[test]
fn relations_translation_error_of_one_relation_by_hand() {
    // Reference: (0,0,0) → (1,0,0). Estimate: (0,0,0) → (1, 0.2, 0.1).
    let rel = [Relation { t1: 0.0, t2: 1.0, delta: Pose2::new(1.0, 0.0, 0.0), z: 0.0, roll: 0.0, pitch: 0.0 }];
    let est = Trajectory::from_poses([(0.0, Pose2::IDENTITY), (1.0, Pose2::new(1.0, 0.2, 0.1))]);
    let rep = relations_error(&est, &rel, &RelationsConfig::default()).unwrap();
    assert_close(rep.translation.mean, 0.2, 1e-12);
    assert_close(rep.rotation_deg.mean, 0.1f64.to_degrees(), 1e-12);
    assert_eq!(rep.translation.std, 0.0);
}

#[test]
fn relative_pose_error_by_hand() {
    // Reference at 1 m/s along x, estimate at 1.1 m/s: every 1 s step is 0.1 m too long.
    let r = Trajectory::from_poses((0..11).map(|i| (i as f64, Pose2::new(i as f64, 0.0, 0.0))));
    let e = Trajectory::from_poses((0..11).map(|i| (i as f64, Pose2::new(1.1 * i as f64, 0.0, 0.0))));
    let pairs = associate(&r, &e, Association::ByIndex).unwrap();
    let rpe = relative_pose_error(&pairs, RpeDelta::Time(1.0)).unwrap();
    assert_eq!(rpe.translation.n, 10);
    assert_close(rpe.translation.rmse, 0.1, 1e-12);
    assert_close(rpe.translation.max, 0.1, 1e-12);
    let rpe = relative_pose_error(&pairs, RpeDelta::Distance(2.0)).unwrap();
    assert_eq!(rpe.translation.n, 9);
    assert_close(rpe.translation.mean, 0.2, 1e-12);
    assert_eq!(
        relative_pose_error(&pairs, RpeDelta::Time(11.0)),
        Err(MetricsError::DeltaTooLarge { delta: 11.0, unit: "s" })
    );
    assert!(matches!(relative_pose_error(&pairs, RpeDelta::Distance(0.0)), Err(MetricsError::InvalidParameter { .. })));
    // A rigid transform of the estimate does not change the relative error.
    let moved = mapped(&e, &Pose2::new(1.0, 2.0, 0.5));
    let pairs = associate(&r, &moved, Association::ByIndex).unwrap();
    assert_close(relative_pose_error(&pairs, RpeDelta::Time(1.0)).unwrap().translation.rmse, 0.1, 1e-12);
}

#[test]
fn time_within_is_time_weighted() {
    // Weights: 0.5, (1 + 2)/2, (2 + 1)/2, 0.5 over a span of 4 s.
    let t = [0.0, 1.0, 3.0, 4.0];
    let e = [0.1, 0.3, 0.1, 3.0];
    assert_close(fraction_of_time_within(&t, &e, 0.25).unwrap(), 2.0 / 4.0, 1e-15);
    assert_close(fraction_of_time_within(&t, &e, 2.0).unwrap(), 3.5 / 4.0, 1e-15);
    assert_close(fraction_of_time_within(&t, &e, 0.05).unwrap(), 0.0, 0.0);
    // Order does not matter; NaN is not within; one sample counts alone.
    assert_close(fraction_of_time_within(&[3.0, 0.0, 4.0, 1.0], &[0.1, 0.1, 3.0, 0.3], 0.25).unwrap(), 0.5, 1e-15);
    assert_close(fraction_of_time_within(&t, &[0.1, f64::NAN, 0.1, 0.1], 0.25).unwrap(), 2.5 / 4.0, 1e-15);
    assert_eq!(fraction_of_time_within(&[5.0], &[0.1], 0.25), Ok(1.0));
    assert!(matches!(fraction_of_time_within(&t, &e[..3], 0.25), Err(MetricsError::LengthMismatch { .. })));
    assert!(matches!(fraction_of_time_within(&t, &e, 0.0), Err(MetricsError::InvalidParameter { .. })));
}

#[test]
fn longest_excursion_is_the_longest_stretch_beyond() {
    // Weights 0.5, 1, 1.5, 1.5, 1, 1, 0.5 at t = 0, 1, 2, 4, 5, 6, 7 (module docs).
    let t = [0.0, 1.0, 2.0, 4.0, 5.0, 6.0, 7.0];
    let e = [2.0, 0.5, 1.5, 3.0, 0.2, 1.1, 1.2];
    // Stretches beyond 1 m: {0} = 0.5 s, {2, 4} = 1.5 + 1.5 s, {6, 7} = 1 + 0.5 s.
    assert_close(longest_time_beyond(&t, &e, 1.0).unwrap(), 3.0, 1e-15);
    assert_close(longest_time_beyond(&t, &e, 2.5).unwrap(), 1.5, 1e-15);
    assert_eq!(longest_time_beyond(&t, &e, 5.0), Ok(0.0));
    // Pairs count in time order, whatever their order in the slices; NaN counts as beyond.
    assert_close(longest_time_beyond(&[2.0, 0.0, 1.0], &[3.0, 0.1, 3.0], 1.0).unwrap(), 1.5, 1e-15);
    assert_close(longest_time_beyond(&[0.0, 1.0, 2.0], &[0.1, f64::NAN, 0.1], 1.0).unwrap(), 1.0, 1e-15);
    // The stretches and the time within partition the span.
    let beyond: f64 = 0.5 + 3.0 + 1.5;
    assert_close(fraction_of_time_within(&t, &e, 1.0).unwrap(), 1.0 - beyond / 7.0, 1e-15);
    assert!(matches!(longest_time_beyond(&t, &e[..2], 1.0), Err(MetricsError::LengthMismatch { .. })));
    assert!(matches!(longest_time_beyond(&t, &e, f64::NAN), Err(MetricsError::InvalidParameter { .. })));
}

#[test]
fn time_to_converge() {
    let t: Vec<f64> = (10..17).map(f64::from).collect();
    // Below 0.5 m from t = 12, but 0.6 at t = 13: converged from t = 14.
    let c = convergence(&t, &[5.0, 3.0, 0.4, 0.6, 0.3, 0.2, 0.1], 0.5).unwrap();
    assert_eq!(
        (c.converged_at, c.time_to_converge, c.localized_at_end, c.final_error),
        (Some(14.0), Some(4.0), true, 0.1)
    );
    // Lost again at the end: not localised.
    let c = convergence(&t, &[5.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.7], 0.5).unwrap();
    assert_eq!((c.converged_at, c.time_to_converge, c.localized_at_end), (None, None, false));
    // Localised from the start; the threshold itself counts as within.
    let c = convergence(&t, &[0.5; 7], 0.5).unwrap();
    assert_eq!(c.time_to_converge, Some(0.0));
    assert_eq!(convergence(&[], &[], 0.5), Err(MetricsError::NoPairs));
}

#[test]
fn evaluate_puts_it_together() {
    let r = reference();
    // The estimate starts 3 m off (global localisation) and is exact from t = 20 s on.
    let mut e = r.clone();
    for p in e.points.iter_mut().filter(|p| p.timestamp < 20.0) {
        p.pose = Pose2::new(p.pose.x + 3.0, p.pose.y, p.pose.theta);
    }
    let config = EvaluationConfig { rpe: Some(RpeDelta::Time(5.0)), ..EvaluationConfig::default() };
    let ev = evaluate(&r, &e, &config).unwrap();
    assert_eq!((ev.n_reference, ev.n_pairs), (50, 50));
    assert_eq!(ev.convergence.converged_at, Some(20.0));
    // Within 0.25 m: t = 20 … 48 stand for 1 s each, t = 49 for half a second: 29.5 s of the 49 s span.
    let (d, f) = ev.within[0];
    assert_eq!(d, 0.25);
    assert_close(f, 29.5 / 49.0, 1e-12);
    assert!(ev.rpe.is_some());
    assert_close(ev.ate.position.max, 3.0, 1e-12);
}
