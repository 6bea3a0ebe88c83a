//! The fixture bags (written by an outside tool, rosbags, from CARMEN logs of the data folder) read back to the
//! logs they came from, as `mcl-logs` reads those logs with the configuration the `mcl` program uses.

use mcl_bags::{BagConfig, BagErrorKind, BagKind, OdometrySource, bag_kind, list_topics, read_bag};
use mcl_logs::{CarmenConfig, LaserScan, Log, LogEvent, read_carmen_file};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures").join(name)
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data").join(name)
}

const CSAIL_LOG: &str = "mit_csail/mit-csail.clf.gz";
const INTEL_LOG: &str = "quick/intel-910scans-raw-odometry-first300.flaser.log.gz";

fn carmen(name: &str) -> Log {
    read_carmen_file(data(name), &CarmenConfig::default()).expect("the CARMEN log reads")
}

fn bag(name: &str) -> Log {
    read_bag(&fixture(name), &BagConfig::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Equal within the rounding of a float32 (the bags store ranges and angles as float32).
fn f32_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-6 * a.abs().max(1.0)
}

fn assert_scan_matches(bag: &LaserScan, log: &LaserScan, i: usize) {
    assert_eq!(bag.ranges.len(), log.ranges.len(), "scan {i}: beam count");
    for (k, (a, b)) in log.ranges.iter().zip(&bag.ranges).enumerate() {
        assert!((a.is_infinite() && b.is_infinite()) || f32_close(*a, *b), "scan {i} beam {k}: log {a}, bag {b}");
    }
    assert!(f32_close(log.angle_min, bag.angle_min), "scan {i}: angle_min {} vs {}", log.angle_min, bag.angle_min);
    assert!(f32_close(log.angle_increment, bag.angle_increment), "scan {i}: angle_increment");
    assert!(f32_close(log.max_range, bag.max_range), "scan {i}: max_range {} vs {}", log.max_range, bag.max_range);
    assert!((log.timestamp - bag.timestamp).abs() <= 1e-6, "scan {i}: time {} vs {}", log.timestamp, bag.timestamp);
    let (p, q) = (log.odom_pose, bag.odom_pose);
    assert!(
        (p.x - q.x).abs() <= 1e-6
            && (p.y - q.y).abs() <= 1e-6
            && mcl_geometry::pose::angle_diff(p.theta, q.theta).abs() <= 1e-6,
        "scan {i}: odometry {p:?} vs {q:?}"
    );
    let (p, q) = (log.laser_pose_in_robot, bag.laser_pose_in_robot);
    assert!(
        (p.x - q.x).abs() <= 1e-6
            && (p.y - q.y).abs() <= 1e-6
            && mcl_geometry::pose::angle_diff(p.theta, q.theta).abs() <= 1e-6,
        "scan {i}: mounting {p:?} vs {q:?}"
    );
}

/// The bag has the log's first `n` scans (all of them when `n` is `None`), matching one by one.
fn assert_bag_matches_log(bag: &Log, log: &Log, n: Option<usize>) {
    let log_scans: Vec<&LaserScan> = log.scans().take(n.unwrap_or(usize::MAX)).collect();
    let bag_scans: Vec<&LaserScan> = bag.scans().collect();
    assert_eq!(bag_scans.len(), log_scans.len(), "scan count");
    assert_eq!(bag.summary.n_laser, bag_scans.len());
    for (i, (b, l)) in bag_scans.iter().zip(&log_scans).enumerate() {
        assert_scan_matches(b, l, i);
    }
    assert!(bag.is_time_ordered());
    assert_eq!(bag.summary.n_time_reversals, 0);
    // No scan was dropped: every one has odometry at its own stamp.
    assert!(bag.summary.skipped.keys().all(|k| !k.starts_with("/scan")), "{:?}", bag.summary.skipped);
}

#[test]
fn csail_ros1_bag_matches_the_carmen_log() {
    let log = carmen(CSAIL_LOG);
    assert_eq!(log.summary.n_laser, 1988);
    assert_bag_matches_log(&bag("mit-csail.bag"), &log, None);
}

#[test]
fn csail_mcap_bag_matches_the_carmen_log() {
    assert_bag_matches_log(&bag("mit-csail-ros2-mcap"), &carmen(CSAIL_LOG), None);
}

#[test]
fn csail_sqlite_bag_matches_the_head_of_the_carmen_log() {
    assert_bag_matches_log(&bag("mit-csail-ros2-sqlite"), &carmen(CSAIL_LOG), Some(200));
}

#[test]
fn intel_bags_match_the_carmen_log() {
    let log = carmen(INTEL_LOG);
    assert_eq!(log.summary.n_laser, 300);
    for name in ["intel-first300.bag", "intel-first300-ros2-mcap", "intel-first300-ros2-sqlite"] {
        assert_bag_matches_log(&bag(name), &log, None);
    }
}

#[test]
fn the_three_formats_give_the_same_log() {
    let ros1 = bag("intel-first300.bag");
    assert_eq!(ros1, bag("intel-first300-ros2-mcap"));
    assert_eq!(ros1, bag("intel-first300-ros2-sqlite"));
    // The storage file inside a rosbag2 folder reads as the folder does.
    assert_eq!(
        ros1,
        read_bag(&fixture("intel-first300-ros2-mcap/intel-first300-ros2-mcap.mcap"), &BagConfig::default()).unwrap()
    );
    assert_eq!(
        ros1,
        read_bag(&fixture("intel-first300-ros2-sqlite/intel-first300-ros2-sqlite.db3"), &BagConfig::default()).unwrap()
    );

    let csail = bag("mit-csail.bag");
    assert_eq!(csail, bag("mit-csail-ros2-mcap"));
    // The SQLite bag holds the first 200 scans: its events are the first events of the others.
    let head = bag("mit-csail-ros2-sqlite");
    assert_eq!(head.events[..], csail.events[..head.events.len()]);
    assert_eq!(head.scans().count(), 200);
}

#[test]
fn odometry_events_carry_the_twist_and_the_frames_are_reported() {
    let log = bag("intel-first300.bag");
    assert_eq!(log.summary.n_odometry, 300);
    let odometry: Vec<_> = log.odometry().collect();
    assert_eq!(odometry.len(), 300);
    assert!(odometry.iter().all(|o| o.velocity.is_some_and(|v| v.tv == 0.0 && v.rv == 0.0 && v.accel == 0.0)));
    assert_eq!(log.param("bag.odometry_source"), Some("/odom"));
    assert_eq!(log.param("bag.odom_frame"), Some("odom"));
    assert_eq!(log.param("bag.base_frame"), Some("base_footprint"));
    // Each scan's odometry pose is the odometry reading at its stamp (the bag has one at each scan's stamp, written
    // after the scan: at equal stamps, events keep the storage order).
    for (scan, odom) in log.scans().zip(&odometry) {
        assert_eq!(odom.timestamp, scan.timestamp);
        assert_eq!(odom.pose, scan.odom_pose);
    }
    assert!(matches!(log.events[0], LogEvent::Laser(_)) && matches!(log.events[1], LogEvent::Odometry(_)));
    // Every message is counted; none of the bag's topics is unused.
    assert_eq!(log.summary.n_lines, 300 * 3 + 1);
    assert!(log.summary.skipped.is_empty(), "{:?}", log.summary.skipped);
}

#[test]
fn odometry_from_tf_gives_the_same_scans() {
    let from_topic = bag("intel-first300-ros2-mcap");
    let config = BagConfig { odometry: OdometrySource::Tf, ..BagConfig::default() };
    let from_tf = read_bag(&fixture("intel-first300-ros2-mcap"), &config).unwrap();
    assert_eq!(from_tf.param("bag.odometry_source"), Some("/tf odom -> base_footprint"));
    let a: Vec<_> = from_topic.scans().collect();
    let b: Vec<_> = from_tf.scans().collect();
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_scan_matches(y, x, i);
    }
    assert!(from_tf.odometry().all(|o| o.velocity.is_none()));
    // The odometry topic, unused, is counted as skipped.
    assert_eq!(from_tf.summary.skipped.get("/odom (nav_msgs/msg/Odometry)"), Some(&300));
}

#[test]
fn configured_frames_are_used_and_checked() {
    // With base_link as the robot's frame, the laser frame cannot be reached: the error names both frames and
    // lists the tf's frames.
    let config = BagConfig { base_frame: Some("base_link".into()), ..BagConfig::default() };
    let err = read_bag(&fixture("intel-first300.bag"), &config).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err.kind, BagErrorKind::FrameUnreachable { .. }), "{text}");
    assert!(
        text.contains(
            "topic /scan, message 0: no transform from base_link to laser in the bag's tf; its frames are \
                       base_footprint, laser, odom"
        ),
        "{text}"
    );
    // The laser as the robot's frame: the mounting is the identity.
    let config = BagConfig { base_frame: Some("laser".into()), ..BagConfig::default() };
    let log = read_bag(&fixture("intel-first300-ros2-sqlite"), &config).unwrap();
    assert!(log.scans().all(|s| s.laser_pose_in_robot == mcl_geometry::Pose2::IDENTITY));
}

#[test]
fn topics_are_listed_with_types_and_counts() {
    let topics = list_topics(&fixture("intel-first300.bag")).unwrap();
    let shown: Vec<(String, String, u64)> =
        topics.iter().map(|t| (t.name.clone(), t.type_name.clone(), t.message_count)).collect();
    let want = |t: &str, ty: &str, n: u64| (t.to_string(), ty.to_string(), n);
    assert_eq!(
        shown,
        vec![
            want("/scan", "sensor_msgs/LaserScan", 300),
            want("/odom", "nav_msgs/Odometry", 300),
            want("/tf", "tf2_msgs/TFMessage", 300),
            want("/tf_static", "tf2_msgs/TFMessage", 1),
        ]
    );
    for name in ["intel-first300-ros2-mcap", "intel-first300-ros2-sqlite"] {
        let topics = list_topics(&fixture(name)).unwrap();
        assert_eq!(topics.len(), 4);
        assert_eq!((topics[0].name.as_str(), topics[0].type_name.as_str()), ("/scan", "sensor_msgs/msg/LaserScan"));
        assert_eq!(topics.iter().map(|t| t.message_count).sum::<u64>(), 901);
    }
}

#[test]
fn kinds_are_sniffed_from_the_content() {
    assert_eq!(bag_kind(&fixture("mit-csail.bag")), Some(BagKind::Ros1));
    assert_eq!(bag_kind(&fixture("mit-csail-ros2-mcap")), Some(BagKind::Rosbag2Folder));
    assert_eq!(bag_kind(&fixture("mit-csail-ros2-mcap/mit-csail-ros2-mcap.mcap")), Some(BagKind::Mcap));
    assert_eq!(bag_kind(&fixture("mit-csail-ros2-sqlite/mit-csail-ros2-sqlite.db3")), Some(BagKind::Sqlite));
    assert_eq!(bag_kind(&data(CSAIL_LOG)), None);
    assert_eq!(bag_kind(&fixture("make_bags.py")), None);
    assert_eq!(bag_kind(&fixture("no-such-file.bag")), None);
    assert_eq!(bag_kind(&data("maps")), None);
}

#[test]
fn missing_and_mistyped_topics_are_explained() {
    let path = fixture("intel-first300.bag");
    let config = BagConfig { scan_topic: "/base_scan".into(), ..BagConfig::default() };
    let err = read_bag(&path, &config).unwrap_err();
    assert!(matches!(&err.kind, BagErrorKind::MissingTopic { available, .. } if available.len() == 4));
    assert_eq!(
        err.to_string(),
        format!(
            "{}: no topic /base_scan; the bag has /scan (sensor_msgs/LaserScan, 300 messages), /odom \
             (nav_msgs/Odometry, 300 messages), /tf (tf2_msgs/TFMessage, 300 messages), /tf_static \
             (tf2_msgs/TFMessage, 1 messages)",
            path.display()
        )
    );
    let config = BagConfig { scan_topic: "/odom".into(), odom_topic: "/wheel_odom".into(), ..BagConfig::default() };
    let err = read_bag(&fixture("intel-first300-ros2-mcap"), &config).unwrap_err();
    assert!(
        err.to_string()
            .ends_with("topic /odom: topic /odom has type nav_msgs/msg/Odometry, expected sensor_msgs/msg/LaserScan"),
        "{err}"
    );
    let config = BagConfig { odom_topic: "/tf_static".into(), ..BagConfig::default() };
    let err = read_bag(&fixture("intel-first300-ros2-sqlite"), &config).unwrap_err();
    assert!(matches!(err.kind, BagErrorKind::WrongType { expected: "nav_msgs/msg/Odometry", .. }), "{err}");
    let config =
        BagConfig { odometry: OdometrySource::Topic, odom_topic: "/wheel_odom".into(), ..BagConfig::default() };
    let err = read_bag(&path, &config).unwrap_err();
    assert!(err.to_string().contains("no topic /wheel_odom; the bag has /scan"), "{err}");
    let config = BagConfig { scan_topic: "/tf".into(), ..BagConfig::default() };
    assert!(matches!(read_bag(&path, &config).unwrap_err().kind, BagErrorKind::Config(_)));
}

#[test]
fn the_byte_limit_is_kept() {
    let mut config = BagConfig::default();
    config.limits.input_bytes = 100_000;
    for name in ["intel-first300.bag", "intel-first300-ros2-mcap", "intel-first300-ros2-sqlite"] {
        let err = read_bag(&fixture(name), &config).unwrap_err();
        assert!(matches!(err.kind, BagErrorKind::TooLarge { limit: 100_000 }), "{name}: {err}");
    }
}
