//! Corrected poses interpolated between the rows of a join table: exact where odometry is exact up to a rigid
//! transform, linear where odometry misses a constant share of the motion, the rows' poses at the rows, and errors
//! for tables that do not describe the raw log.

use mcl_geometry::Pose2;
use mcl_logs::{InterpolationError, JoinRow, JoinTable};

fn table(rows: &[(usize, Pose2, Pose2)]) -> JoinTable {
    JoinTable {
        rows: rows
            .iter()
            .map(|&(i, raw, corrected)| JoinRow {
                raw_index: Some(i),
                timestamp: i as f64,
                raw_odometry: raw,
                corrected,
            })
            .collect(),
    }
}

fn close(a: &Pose2, b: &Pose2, tol: f64) -> bool {
    a.distance(b) <= tol && mcl_geometry::angle_diff(a.theta, b.theta).abs() <= tol
}

/// A curving raw path.
fn raw_path(n: usize) -> Vec<Pose2> {
    let mut p = Pose2::new(3.0, -1.0, 0.4);
    let mut out = vec![p];
    for j in 1..n {
        p = p.compose(&Pose2::new(0.1 + 0.01 * (j % 3) as f64, 0.005, 0.03 * ((j as f64) * 0.7).sin()));
        out.push(p);
    }
    out
}

#[test]
fn exact_odometry_gives_the_rigidly_moved_raw_path() {
    let raw = raw_path(40);
    let t = Pose2::new(-5.0, 2.0, 1.2);
    let rows: Vec<_> = [2usize, 9, 10, 25, 39].iter().map(|&i| (i, raw[i], t.compose(&raw[i]))).collect();
    let out = table(&rows).interpolate(&raw).unwrap();
    assert_eq!(out.len(), 38);
    for (k, (j, c)) in out.iter().enumerate() {
        assert_eq!(*j, k + 2);
        assert!(close(c, &t.compose(&raw[*j]), 1e-12), "scan {j}: {c:?}");
    }
}

#[test]
fn a_constant_shortfall_is_spread_linearly() {
    // Odometry reports 0.1 m per scan along x; the robot drove 0.11 m.
    let raw: Vec<Pose2> = (0..21).map(|j| Pose2::new(0.1 * j as f64, 0.0, 0.0)).collect();
    let truth = |j: usize| Pose2::new(1.0 + 0.11 * j as f64, 2.0, 0.0);
    let rows: Vec<_> = [0usize, 7, 20].iter().map(|&i| (i, raw[i], truth(i))).collect();
    let out = table(&rows).interpolate(&raw).unwrap();
    assert_eq!(out.len(), 21);
    for (j, c) in &out {
        assert!(close(c, &truth(*j), 1e-12), "scan {j}: {c:?}");
    }
}

#[test]
fn rows_are_reproduced_and_a_rotation_error_is_spread() {
    let raw = raw_path(30);
    // Corrected poses that odometry does not explain: each row off by its own rigid error.
    let rows: Vec<_> = [0usize, 11, 29]
        .iter()
        .enumerate()
        .map(|(k, &i)| (i, raw[i], Pose2::new(0.2 * k as f64, -0.1, 0.05 * k as f64).compose(&raw[i])))
        .collect();
    let out = table(&rows).interpolate(&raw).unwrap();
    for &(i, _, c) in &rows {
        let (_, got) = out.iter().find(|(j, _)| *j == i).unwrap();
        assert!(close(got, &c, 1e-12), "row at scan {i}: {got:?} against {c:?}");
    }
    // Halfway between two rows, half of what odometry misses is applied.
    let (c0, c1) = (rows[0].2, rows[1].2);
    let miss = c0.compose(&raw[0].between(&raw[11])).between(&c1);
    let (_, mid) = out[5];
    let s = 5.0 / 11.0;
    let expected = c0.compose(&raw[0].between(&raw[5])).compose(&Pose2::new(s * miss.x, s * miss.y, s * miss.theta));
    assert!(close(&mid, &expected, 1e-12));
}

#[test]
fn tables_that_do_not_describe_the_log_are_refused() {
    let raw = raw_path(10);
    let ok = |i: usize| (i, raw[i], raw[i]);
    assert_eq!(table(&[ok(1)]).interpolate(&raw), Err(InterpolationError::TooFewRows(1)));
    assert_eq!(table(&[ok(4), ok(2)]).interpolate(&raw), Err(InterpolationError::NotIncreasing { row: 1, index: 2 }));
    let beyond = (12, raw[3], raw[3]);
    assert_eq!(
        table(&[ok(1), beyond]).interpolate(&raw),
        Err(InterpolationError::OutOfRange { row: 1, index: 12, scans: 10 })
    );
    let shifted = (5, raw[5].compose(&Pose2::new(0.01, 0.0, 0.0)), raw[5]);
    assert!(matches!(
        table(&[ok(1), shifted]).interpolate(&raw),
        Err(InterpolationError::RawMismatch { row: 1, index: 5, .. })
    ));
    let mut no_index = table(&[ok(1), ok(3)]);
    no_index.rows[0].raw_index = None;
    assert_eq!(no_index.interpolate(&raw), Err(InterpolationError::NoRawIndex));
}

#[test]
fn a_dense_log_carries_the_raw_scans_at_their_corrected_poses() {
    use mcl_logs::{LaserScan, Log, LogEvent};
    let raw = raw_path(12);
    let scan = |j: usize| LaserScan {
        timestamp: 100.0 + j as f64,
        ranges: vec![j as f64 + 0.5],
        angle_min: 0.0,
        angle_increment: 0.0,
        max_range: 80.0,
        laser_pose_in_robot: Pose2::IDENTITY,
        odom_pose: raw[j],
    };
    let log = Log { events: (0..12).map(|j| LogEvent::Laser(scan(j))).collect(), ..Log::default() };
    let t = Pose2::new(1.0, 1.0, -0.3);
    let dense = table(&[(3, raw[3], t.compose(&raw[3])), (9, raw[9], t.compose(&raw[9]))]).dense_log(&log).unwrap();
    let scans: Vec<&LaserScan> = dense.scans().collect();
    assert_eq!(scans.len(), 7);
    for (k, s) in scans.iter().enumerate() {
        assert_eq!((s.timestamp, s.ranges[0]), (103.0 + k as f64, 3.5 + k as f64));
        assert!(close(&s.odom_pose, &t.compose(&raw[3 + k]), 1e-12));
    }
    // Replayed with other odometry: the same readings.
    let other: Vec<Pose2> = (0..7).map(|k| Pose2::new(k as f64, 0.0, 0.0)).collect();
    let moved = dense.with_scan_odometry(&other);
    assert!(moved.scans().zip(&scans).all(|(a, b)| a.ranges == b.ranges && a.timestamp == b.timestamp));
    assert_eq!(moved.scans().map(|s| s.odom_pose).collect::<Vec<_>>(), other);
}
