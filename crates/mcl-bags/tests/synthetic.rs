//! Small bags built here (MCAP through the `mcap` crate's writer, messages serialized by hand) for what the
//! fixtures do not show: interpolated odometry, dropped scans, odometry from a tf chain, an upside-down laser,
//! stamps out of storage order, ROS 1 messages in MCAP.

use mcl_bags::{BagConfig, BagErrorKind, read_bag};
use mcl_geometry::Pose2;
use mcl_geometry::pose::angle_diff;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use tempfile::TempPath;

/// Serializes messages field by field, in CDR (little endian) or ROS 1.
struct Ser {
    buf: Vec<u8>,
    cdr: bool,
}

impl Ser {
    fn new(cdr: bool) -> Self {
        Self { buf: if cdr { vec![0, 1, 0, 0] } else { Vec::new() }, cdr }
    }
    fn pad(&mut self, n: usize) {
        if self.cdr {
            while !(self.buf.len() - 4).is_multiple_of(n) {
                self.buf.push(0);
            }
        }
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.pad(4);
        self.buf.extend(v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.u32(v.to_bits())
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.pad(8);
        self.buf.extend(v.to_le_bytes());
        self
    }
    fn string(&mut self, s: &str) -> &mut Self {
        self.u32(s.len() as u32 + u32::from(self.cdr));
        self.buf.extend(s.as_bytes());
        if self.cdr {
            self.buf.push(0);
        }
        self
    }
    fn header(&mut self, t: f64, frame: &str) -> &mut Self {
        if !self.cdr {
            self.u32(0);
        }
        let sec = t.floor();
        self.u32(sec as u32).u32(((t - sec) * 1e9).round() as u32).string(frame)
    }
}

fn yaw_quat(theta: f64) -> [f64; 4] {
    [0.0, 0.0, (theta / 2.0).sin(), (theta / 2.0).cos()]
}

fn scan(cdr: bool, t: f64, frame: &str, ranges: &[f32]) -> Vec<u8> {
    let mut s = Ser::new(cdr);
    s.header(t, frame);
    let n = ranges.len() as f32;
    s.f32(-0.5).f32(-0.5 + 0.5 * (n - 1.0)).f32(0.5).f32(0.0).f32(0.0).f32(0.1).f32(10.0);
    s.u32(ranges.len() as u32);
    for &r in ranges {
        s.f32(r);
    }
    s.u32(0);
    s.buf
}

fn odom(cdr: bool, t: f64, pose: Pose2, tv: f64, rv: f64) -> Vec<u8> {
    let mut s = Ser::new(cdr);
    s.header(t, "odom").string("base_link");
    s.f64(pose.x).f64(pose.y).f64(0.0);
    for q in yaw_quat(pose.theta) {
        s.f64(q);
    }
    for _ in 0..36 {
        s.f64(9.0);
    }
    s.f64(tv).f64(0.0).f64(0.0).f64(0.0).f64(0.0).f64(rv);
    for _ in 0..36 {
        s.f64(9.0);
    }
    s.buf
}

/// A TFMessage of transforms `(parent, child, translation, rotation)` at `t`.
fn tf(cdr: bool, t: f64, transforms: &[(&str, &str, [f64; 3], [f64; 4])]) -> Vec<u8> {
    let mut s = Ser::new(cdr);
    s.u32(transforms.len() as u32);
    for (parent, child, tr, q) in transforms {
        s.header(t, parent).string(child);
        for v in tr.iter().chain(q) {
            s.f64(*v);
        }
    }
    s.buf
}

/// Writes an MCAP file of `(topic, type, encoding, payload)` messages, in that order, under the system's temporary
/// folder; returns its path, which removes the file when dropped (also when the test fails).
fn write_mcap(tag: &str, messages: &[(&str, &str, &str, Vec<u8>)]) -> TempPath {
    let (file, path) = tempfile::Builder::new()
        .prefix(&format!("mcl-bags-synthetic-{tag}-"))
        .suffix(".mcap")
        .tempfile()
        .unwrap()
        .into_parts();
    let file = std::io::BufWriter::new(file);
    let mut w = mcap::Writer::new(file).unwrap();
    let mut channels: BTreeMap<String, u16> = BTreeMap::new();
    for (seq, (topic, type_name, encoding, data)) in messages.iter().enumerate() {
        let channel = match channels.get(*topic) {
            Some(&c) => c,
            None => {
                let schema_encoding = if *encoding == "cdr" { "ros2msg" } else { "ros1msg" };
                let schema = w.add_schema(type_name, schema_encoding, b"").unwrap();
                let c = w.add_channel(schema, topic, encoding, &BTreeMap::new()).unwrap();
                channels.insert(topic.to_string(), c);
                c
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq as u32,
            log_time: seq as u64,
            publish_time: seq as u64,
        };
        w.write_to_known_channel(&header, data).unwrap();
    }
    w.finish().unwrap();
    path
}

const SCAN: &str = "sensor_msgs/msg/LaserScan";
const ODOM: &str = "nav_msgs/msg/Odometry";
const TF: &str = "tf2_msgs/msg/TFMessage";

fn close(a: Pose2, b: Pose2) -> bool {
    (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9 && angle_diff(a.theta, b.theta).abs() < 1e-9
}

#[test]
fn odometry_is_interpolated_and_scans_outside_it_are_dropped() {
    let q_roll = [1.0, 0.0, 0.0, 0.0]; // upside down
    let path = write_mcap(
        "interpolate",
        &[
            ("/tf_static", TF, "cdr", tf(true, 0.0, &[("base_link", "laser", [0.3, 0.1, 0.2], q_roll)])),
            ("/scan", SCAN, "cdr", scan(true, 0.5, "laser", &[1.0, 2.0, 3.0])),
            ("/odom", ODOM, "cdr", odom(true, 1.0, Pose2::new(0.0, 0.0, PI - 0.2), 0.5, 0.1)),
            ("/scan", SCAN, "cdr", scan(true, 1.25, "laser", &[1.0, 20.0, 3.0])),
            ("/odom", ODOM, "cdr", odom(true, 2.0, Pose2::new(2.0, -4.0, -PI + 0.2), 0.7, -0.2)),
            ("/scan", SCAN, "cdr", scan(true, 2.5, "laser", &[])),
            ("/scan", SCAN, "cdr", scan(true, 3.0, "laser", &[1.0, 2.0, 3.0])),
            ("/camera", "sensor_msgs/msg/Image", "cdr", vec![0, 1, 0, 0]),
        ],
    );
    let log = read_bag(&path, &BagConfig::default()).unwrap();
    path.close().unwrap();
    let scans: Vec<_> = log.scans().collect();
    assert_eq!(scans.len(), 1);
    let s = scans[0];
    assert_eq!(s.timestamp, 1.25);
    // A quarter of the way, θ through ±π the short way.
    assert!(close(s.odom_pose, Pose2::new(0.5, -1.0, PI - 0.1)), "{:?}", s.odom_pose);
    // Upside down: mirrored, beams still counter-clockwise, 20 m beyond range_max.
    assert!(close(s.laser_pose_in_robot, Pose2::new(0.3, 0.1, 0.0)));
    assert_eq!((s.angle_min, s.angle_increment), (-0.5, 0.5));
    assert_eq!(s.ranges, vec![3.0, f64::INFINITY, 1.0]);
    assert_eq!(s.max_range, 10.0);
    let skipped = &log.summary.skipped;
    assert_eq!(skipped.get("/scan: scans before the first odometry reading"), Some(&1));
    assert_eq!(skipped.get("/scan: scans after the last odometry reading"), Some(&1));
    assert_eq!(skipped.get("/scan: scans without beams"), Some(&1));
    assert_eq!(skipped.get("/camera (sensor_msgs/msg/Image)"), Some(&1));
    let odometry: Vec<_> = log.odometry().collect();
    assert_eq!(odometry.len(), 2);
    let v = odometry[1].velocity.unwrap();
    assert_eq!((v.tv, v.rv, v.accel), (0.7, -0.2, 0.0));
    assert_eq!(log.summary.n_lines, 8);
    assert_eq!(log.param("bag.base_frame"), Some("base_link"));
}

#[test]
fn odometry_from_a_tf_chain_and_a_composed_mounting() {
    // No odometry topic: odom -> base_footprint moves on /tf; base_footprint -> base_link -> laser are static.
    let statics = tf(
        true,
        0.0,
        &[
            ("base_footprint", "base_link", [0.0, 0.0, 0.1], yaw_quat(0.0)),
            ("base_link", "laser", [0.2, 0.0, 0.3], yaw_quat(PI / 2.0)),
        ],
    );
    let moving = |t: f64, x: f64| tf(true, t, &[("odom", "base_footprint", [x, 0.0, 0.0], yaw_quat(0.0))]);
    let path = write_mcap(
        "tf-chain",
        &[
            ("/tf_static", TF, "cdr", statics),
            ("/tf", TF, "cdr", moving(1.0, 0.0)),
            ("/scan", SCAN, "cdr", scan(true, 1.5, "/laser", &[1.0])),
            ("/tf", TF, "cdr", moving(2.0, 1.0)),
        ],
    );
    let log = read_bag(&path, &BagConfig::default()).unwrap();
    path.close().unwrap();
    assert_eq!(log.param("bag.odometry_source"), Some("/tf odom -> base_footprint"));
    let s = log.scans().next().unwrap();
    assert!(close(s.odom_pose, Pose2::new(0.5, 0.0, 0.0)), "{:?}", s.odom_pose);
    assert!(close(s.laser_pose_in_robot, Pose2::new(0.2, 0.0, PI / 2.0)), "{:?}", s.laser_pose_in_robot);
    assert_eq!(log.odometry().count(), 2);

    // Without any odometry, the error says what was looked for.
    let path = write_mcap("no-odometry", &[("/scan", SCAN, "cdr", scan(true, 1.5, "laser", &[1.0]))]);
    let err = read_bag(&path, &BagConfig::default()).unwrap_err();
    path.close().unwrap();
    assert!(matches!(err.kind, BagErrorKind::NoOdometry(_)), "{err}");
    assert!(err.to_string().contains("no topic /odom and no transform chain from odom to base_link on /tf"), "{err}");
}

#[test]
fn stamps_out_of_storage_order_are_sorted_and_reported() {
    let path = write_mcap(
        "reversed",
        &[
            ("/odom", ODOM, "cdr", odom(true, 1.0, Pose2::new(0.0, 0.0, 0.0), 0.0, 0.0)),
            ("/odom", ODOM, "cdr", odom(true, 3.0, Pose2::new(2.0, 0.0, 0.0), 0.0, 0.0)),
            ("/scan", SCAN, "cdr", scan(true, 2.5, "base_link", &[1.0])),
            ("/scan", SCAN, "cdr", scan(true, 1.5, "base_link", &[2.0])),
        ],
    );
    let log = read_bag(&path, &BagConfig::default()).unwrap();
    path.close().unwrap();
    assert!(log.is_time_ordered());
    assert_eq!(log.summary.n_time_reversals, 2);
    assert!(log.summary.sorted);
    assert_eq!(log.summary.time_reversals[0].line, 3);
    let t: Vec<f64> = log.events.iter().map(|e| e.timestamp()).collect();
    assert_eq!(t, vec![1.0, 1.5, 2.5, 3.0]);
    let x: Vec<f64> = log.scans().map(|s| s.odom_pose.x).collect();
    assert_eq!(x, vec![0.5, 1.5]);
    assert!(log.scans().all(|s| s.laser_pose_in_robot == Pose2::IDENTITY));
}

#[test]
fn ros1_messages_in_mcap_read_as_cdr_ones_do() {
    let messages = |cdr: bool, enc: &'static str| {
        vec![
            ("/tf_static", TF, enc, tf(cdr, 0.0, &[("base_link", "laser", [0.1, 0.0, 0.0], yaw_quat(0.0))])),
            ("/odom", ODOM, enc, odom(cdr, 1.0, Pose2::new(0.0, 1.0, 0.3), 0.0, 0.0)),
            ("/scan", SCAN, enc, scan(cdr, 1.5, "laser", &[1.0, 2.0])),
            ("/odom", ODOM, enc, odom(cdr, 2.0, Pose2::new(1.0, 1.0, 0.5), 0.0, 0.0)),
        ]
    };
    let a = write_mcap("ros1-in-mcap", &messages(false, "ros1"));
    let b = write_mcap("cdr-in-mcap", &messages(true, "cdr"));
    let (la, lb) = (read_bag(&a, &BagConfig::default()).unwrap(), read_bag(&b, &BagConfig::default()).unwrap());
    a.close().unwrap();
    b.close().unwrap();
    assert_eq!(la, lb);
    assert_eq!(la.scans().count(), 1);

    let c = write_mcap("json-in-mcap", &[("/scan", SCAN, "json", b"{}".to_vec())]);
    let err = read_bag(&c, &BagConfig::default()).unwrap_err();
    c.close().unwrap();
    assert!(err.to_string().contains("topic /scan, message 0: unsupported: serialization format `json`"), "{err}");
}

#[test]
fn a_hostile_scan_in_mcap_names_its_index() {
    let mut bad = scan(true, 1.5, "laser", &[1.0]);
    let at = bad.len() - 12; // the ranges count: count, one range, intensities count
    bad[at..at + 4].copy_from_slice(&(1u32 << 31).to_le_bytes());
    let path =
        write_mcap("hostile", &[("/scan", SCAN, "cdr", scan(true, 1.0, "laser", &[1.0])), ("/scan", SCAN, "cdr", bad)]);
    let err = read_bag(&path, &BagConfig::default()).unwrap_err();
    path.close().unwrap();
    assert!(
        err.to_string()
            .contains("topic /scan, message 1: message truncated: field `ranges` at byte 52 needs 8589934592 bytes"),
        "{err}"
    );
}
