//! The helpers the real-data experiments share: settling times, jumps of the estimate beyond what odometry
//! explains, and position errors paired by nearest time.

use mcl_geometry::Pose2;
use mcl_localizer::localize::RunOutput;
use mcl_logs::{Log, Trajectory};
use mcl_sim::experiments::real_data::{errors_against, last_jump, settles_at};

#[test]
fn settling() {
    let v = [(0.0, 3.0), (1.0, 0.4), (2.0, 0.7), (3.0, 0.2), (4.0, 0.1)];
    assert_eq!(settles_at(&v, 0.5), Some(3.0));
    assert_eq!(settles_at(&v, 5.0), Some(0.0));
    assert_eq!(settles_at(&[(0.0, 1.0)], 0.5), None);
}

#[test]
fn jumps_are_corrections_beyond_the_odometry() {
    use mcl_logs::{LaserScan, LogEvent};
    let scan = |t: f64, x: f64| {
        LogEvent::Laser(LaserScan {
            timestamp: t,
            ranges: vec![1.0],
            angle_min: 0.0,
            angle_increment: 0.0,
            max_range: 10.0,
            laser_pose_in_robot: Pose2::IDENTITY,
            odom_pose: Pose2::new(x, 0.0, 0.0),
        })
    };
    let log = Log { events: (0..5).map(|i| scan(i as f64, 0.1 * i as f64)).collect(), ..Log::default() };
    // The estimate follows the odometry except for a 2 m correction at t = 2.
    let xs = [5.0, 5.1, 7.2, 7.3, 7.4];
    let traj = Trajectory::from_poses(xs.iter().enumerate().map(|(i, &x)| (i as f64, Pose2::new(x, 1.0, 0.0))));
    assert_eq!(last_jump(&traj, &log, 0.5), Some(2.0));
    let smooth = Trajectory::from_poses((0..5).map(|i| (i as f64, Pose2::new(0.1 * i as f64, 0.0, 0.0))));
    assert_eq!(last_jump(&smooth, &log, 0.5), Some(0.0));
}

#[test]
fn errors_pair_by_nearest_time() {
    let est = RunOutput {
        trajectory: Trajectory::from_poses([(0.0, Pose2::new(0.0, 0.0, 0.0)), (1.0, Pose2::new(1.0, 0.0, 0.0))]),
        ..Default::default()
    };
    let reference = Trajectory::from_poses([
        (0.02, Pose2::new(0.0, 1.0, 0.0)),
        (0.9, Pose2::new(1.0, 0.5, 0.0)),
        (5.0, Pose2::IDENTITY),
    ]);
    let e = errors_against(&est, &reference, 0.15);
    assert_eq!(e, vec![(0.02, 1.0), (0.9, 0.5)]);
}
