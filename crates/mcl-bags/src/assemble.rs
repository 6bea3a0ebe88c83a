//! From decoded messages to a [`Log`]: the odometry readings (an `Odometry` topic or the tf chain from the
//! odometry frame to the robot's), the laser's mounting from tf, and each scan with the odometry pose interpolated
//! at its stamp.

use crate::decode::{self, Encoding, OdomMsg, ScanMsg};
use crate::error::{BagError, BagErrorKind};
use crate::source::Message;
use crate::tf::{TfTree, Transform3, frame_name};
use crate::{BagConfig, OdometrySource, TopicInfo};
use mcl_geometry::Pose2;
use mcl_geometry::pose::angle_diff;
use mcl_logs::{LaserScan, Log, LogEvent, LogSummary, OdomReading, TimeReversal, Velocity};
use std::collections::HashMap;

/// The ROS 2 name of the laser scan type.
pub(crate) const LASER_SCAN: &str = "sensor_msgs/msg/LaserScan";
/// The ROS 2 name of the odometry type.
pub(crate) const ODOMETRY: &str = "nav_msgs/msg/Odometry";
/// The ROS 2 name of the tf message type.
pub(crate) const TF_MESSAGE: &str = "tf2_msgs/msg/TFMessage";

/// The frames tried, in order, as the robot's frame when neither the configuration nor an odometry message names
/// it.
const BASE_FRAME_CANDIDATES: [&str; 2] = ["base_footprint", "base_link"];

/// The largest tilt of the laser's plane from the robot's plane that is accepted (as its cosine): 10°.
const LEVEL_COS: f64 = 0.984_807_753_012_208;

/// Whether a type name from a bag is `expected` (ROS 2 `pkg/msg/Name`) or its ROS 1 spelling `pkg/Name`.
pub(crate) fn same_type(found: &str, expected: &str) -> bool {
    found == expected || found == expected.replacen("/msg/", "/", 1)
}

/// A message's place, for errors raised after the walk.
#[derive(Clone, Debug)]
struct Origin {
    file: usize,
    index: u64,
    seq: u64,
}

/// What a configured topic is used for.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Role {
    Scan,
    Odom,
    Tf { is_static: bool },
}

/// Collects the decoded messages of the configured topics during the walk.
pub(crate) struct Collector<'c> {
    config: &'c BagConfig,
    files: Vec<String>,
    scans: Vec<(Origin, ScanMsg)>,
    odoms: Vec<(Origin, OdomMsg)>,
    tf: TfTree,
    n_messages: usize,
}

impl<'c> Collector<'c> {
    pub fn new(config: &'c BagConfig) -> Self {
        Self { config, files: Vec::new(), scans: Vec::new(), odoms: Vec::new(), tf: TfTree::default(), n_messages: 0 }
    }

    fn role(&self, topic: &str) -> Option<(Role, &'static str)> {
        let c = self.config;
        if topic == c.scan_topic {
            Some((Role::Scan, LASER_SCAN))
        } else if topic == c.odom_topic && c.odometry != OdometrySource::Tf {
            Some((Role::Odom, ODOMETRY))
        } else if topic == c.tf_topic {
            Some((Role::Tf { is_static: false }, TF_MESSAGE))
        } else if topic == c.tf_static_topic {
            Some((Role::Tf { is_static: true }, TF_MESSAGE))
        } else {
            None
        }
    }

    fn file_index(&mut self, file: &str) -> usize {
        if self.files.last().map(String::as_str) != Some(file) {
            self.files.push(file.to_owned());
        }
        self.files.len() - 1
    }

    /// Decodes one message of a configured topic; other topics are only counted.
    pub fn message(&mut self, m: &Message) -> Result<(), BagError> {
        self.n_messages += 1;
        let Some((role, expected)) = self.role(m.topic) else { return Ok(()) };
        if !same_type(m.type_name, expected) {
            let kind = BagErrorKind::WrongType { topic: m.topic.to_owned(), found: m.type_name.to_owned(), expected };
            return Err(BagError::topic(m.file, m.topic, kind));
        }
        let at = |kind| BagError::message(m.file, m.topic, m.index, kind);
        let encoding = match m.format {
            "ros1" => Encoding::Ros1,
            "cdr" => Encoding::Cdr,
            other => {
                return Err(at(BagErrorKind::Unsupported(format!(
                    "serialization format `{other}` (ROS 1 and CDR are read)"
                ))));
            }
        };
        let origin = Origin { file: self.file_index(m.file), index: m.index, seq: m.seq };
        match role {
            Role::Scan => self.scans.push((origin, decode::laser_scan(m.data, encoding).map_err(at)?)),
            Role::Odom => self.odoms.push((origin, decode::odometry(m.data, encoding).map_err(at)?)),
            Role::Tf { is_static } => {
                for t in decode::tf_message(m.data, encoding).map_err(at)? {
                    let value = Transform3::new(t.translation, t.rotation).ok_or_else(|| {
                        at(BagErrorKind::Invalid(format!(
                            "the transform {} -> {} is not finite or its quaternion is zero",
                            t.header.frame_id, t.child_frame_id
                        )))
                    })?;
                    self.tf.add(&t.header.frame_id, &t.child_frame_id, t.header.stamp, m.seq, value, is_static);
                }
            }
        }
        Ok(())
    }

    fn error_at(&self, origin: &Origin, topic: &str, kind: BagErrorKind) -> BagError {
        BagError::message(&self.files[origin.file], topic, origin.index, kind)
    }

    /// Builds the log once every message was seen; `topics` are the bag's topics, `name` the bag's path.
    pub fn finish(mut self, name: &str, topics: Vec<TopicInfo>) -> Result<Log, BagError> {
        let c = self.config;
        self.tf.finish();
        let find = |topic: &str| topics.iter().find(|t| t.name == topic);
        let missing = |topic: &str| {
            BagError::file(name, BagErrorKind::MissingTopic { topic: topic.to_owned(), available: topics.clone() })
        };
        let scan_info = find(&c.scan_topic).ok_or_else(|| missing(&c.scan_topic))?;
        let wrong_type = |t: &TopicInfo, expected: &'static str| {
            let kind = BagErrorKind::WrongType { topic: t.name.clone(), found: t.type_name.clone(), expected };
            BagError::topic(name, &t.name, kind)
        };
        if !same_type(&scan_info.type_name, LASER_SCAN) {
            return Err(wrong_type(scan_info, LASER_SCAN));
        }
        if self.scans.is_empty() {
            return Err(BagError::topic(
                name,
                &c.scan_topic,
                BagErrorKind::Invalid("the topic has no messages".into()),
            ));
        }
        let odom_info = find(&c.odom_topic);
        let from_topic = match c.odometry {
            OdometrySource::Topic => {
                let info = odom_info.ok_or_else(|| missing(&c.odom_topic))?;
                if !same_type(&info.type_name, ODOMETRY) {
                    return Err(wrong_type(info, ODOMETRY));
                }
                true
            }
            OdometrySource::Tf => false,
            OdometrySource::Auto => match odom_info {
                Some(info) if !same_type(&info.type_name, ODOMETRY) => return Err(wrong_type(info, ODOMETRY)),
                Some(info) => info.message_count > 0,
                None => false,
            },
        };
        let first_odom = self.odoms.first().map(|(_, o)| o);
        let odom_frame = c
            .odom_frame
            .clone()
            .or_else(|| first_odom.map(|o| frame_name(&o.header.frame_id).to_owned()).filter(|f| !f.is_empty()))
            .unwrap_or_else(|| "odom".to_owned());
        let base_frame = c
            .base_frame
            .clone()
            .or_else(|| first_odom.map(|o| frame_name(&o.child_frame_id).to_owned()).filter(|f| !f.is_empty()))
            .or_else(|| BASE_FRAME_CANDIDATES.iter().find(|f| self.tf.has_frame(f)).map(|f| (*f).to_owned()))
            .unwrap_or_else(|| BASE_FRAME_CANDIDATES[1].to_owned());

        let mut readings =
            if from_topic { self.topic_odometry()? } else { self.tf_odometry(name, &odom_frame, &base_frame)? };
        readings.sort_by(|a, b| a.0.timestamp.total_cmp(&b.0.timestamp).then(a.1.cmp(&b.1)));

        let mut summary = LogSummary { n_lines: self.n_messages, ..LogSummary::default() };
        let mut mounts: HashMap<String, Mount> = HashMap::new();
        let mut scans: Vec<(LaserScan, u64)> = Vec::with_capacity(self.scans.len());
        let mut order: Vec<(u64, f64)> = readings.iter().map(|(r, seq)| (*seq, r.timestamp)).collect();
        let dropped = |what: &str, summary: &mut LogSummary| {
            *summary.skipped.entry(format!("{}: scans {what}", c.scan_topic)).or_insert(0) += 1;
        };
        let mut scan_msgs = std::mem::take(&mut self.scans);
        scan_msgs.sort_by(|a, b| a.1.header.stamp.total_cmp(&b.1.header.stamp).then(a.0.seq.cmp(&b.0.seq)));
        for (origin, msg) in &scan_msgs {
            if msg.ranges.is_empty() {
                dropped("without beams", &mut summary);
                continue;
            }
            let odom_pose = match odom_at(&readings, msg.header.stamp) {
                At::Before => {
                    dropped("before the first odometry reading", &mut summary);
                    continue;
                }
                At::After => {
                    dropped("after the last odometry reading", &mut summary);
                    continue;
                }
                At::Pose(p) => p,
            };
            let laser_frame = frame_name(&msg.header.frame_id).to_owned();
            let mount = match mounts.get(&laser_frame) {
                Some(m) => *m,
                None => {
                    let m = mount(&self.tf, &base_frame, &laser_frame)
                        .map_err(|kind| self.error_at(origin, &c.scan_topic, kind))?;
                    mounts.insert(laser_frame, m);
                    m
                }
            };
            let scan = to_scan(msg, mount, odom_pose).map_err(|kind| self.error_at(origin, &c.scan_topic, kind))?;
            order.push((origin.seq, scan.timestamp));
            scans.push((scan, origin.seq));
        }

        // Timestamps going back in storage order are reported, then every event is put in time order.
        order.sort_by_key(|&(seq, _)| seq);
        for w in order.windows(2) {
            if w[1].1 < w[0].1 {
                summary.n_time_reversals += 1;
                if summary.time_reversals.len() < LogSummary::MAX_REVERSALS_KEPT {
                    let line = usize::try_from(w[1].0 + 1).unwrap_or(usize::MAX);
                    summary.time_reversals.push(TimeReversal { line, previous: w[0].1, current: w[1].1 });
                }
            }
        }
        summary.sorted = summary.n_time_reversals > 0;
        summary.n_laser = scans.len();
        summary.n_odometry = readings.len();
        let used = |t: &TopicInfo| {
            t.name == c.scan_topic
                || t.name == c.tf_topic
                || t.name == c.tf_static_topic
                || (from_topic && t.name == c.odom_topic)
        };
        for t in topics.iter().filter(|t| !used(t) && t.message_count > 0) {
            let key = format!("{} ({})", t.name, t.type_name);
            *summary.skipped.entry(key).or_insert(0) += usize::try_from(t.message_count).unwrap_or(usize::MAX);
        }

        let mut events: Vec<(f64, u64, LogEvent)> = readings
            .into_iter()
            .map(|(r, seq)| (r.timestamp, seq, LogEvent::Odometry(r)))
            .chain(scans.into_iter().map(|(s, seq)| (s.timestamp, seq, LogEvent::Laser(s))))
            .collect();
        events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let source =
            if from_topic { c.odom_topic.clone() } else { format!("{} {odom_frame} -> {base_frame}", c.tf_topic) };
        let params = vec![
            ("bag.odometry_source".to_owned(), source),
            ("bag.odom_frame".to_owned(), odom_frame),
            ("bag.base_frame".to_owned(), base_frame),
        ];
        Ok(Log { events: events.into_iter().map(|(_, _, e)| e).collect(), params, summary })
    }

    /// The readings of the odometry topic, with their storage positions.
    fn topic_odometry(&self) -> Result<Vec<(OdomReading, u64)>, BagError> {
        let topic = &self.config.odom_topic;
        self.odoms
            .iter()
            .map(|(origin, o)| {
                let bad = || {
                    self.error_at(origin, topic, BagErrorKind::Invalid("the pose or the twist is not finite".into()))
                };
                let pose = Transform3::new(o.position, o.orientation).ok_or_else(bad)?.to_pose2();
                let velocity = Velocity { tv: o.linear[0], rv: o.angular[2], accel: 0.0 };
                if !(pose.is_finite() && velocity.tv.is_finite() && velocity.rv.is_finite()) {
                    return Err(bad());
                }
                Ok((OdomReading { timestamp: o.header.stamp, pose, velocity: Some(velocity) }, origin.seq))
            })
            .collect()
    }

    /// The readings of the tf chain `odom_frame → base_frame`, at the stamps of its moving link.
    fn tf_odometry(&self, name: &str, odom_frame: &str, base_frame: &str) -> Result<Vec<(OdomReading, u64)>, BagError> {
        let c = self.config;
        let no_odometry = |why: String| BagError::file(name, BagErrorKind::NoOdometry(why));
        let chain = self.tf.chain(odom_frame, base_frame).ok_or_else(|| {
            let frames = self.tf.frames();
            no_odometry(format!(
                "no topic {} and no transform chain from {odom_frame} to {base_frame} on {}; the tf frames are {}",
                c.odom_topic,
                c.tf_topic,
                if frames.is_empty() { "none".to_owned() } else { frames.join(", ") }
            ))
        })?;
        let series = self.tf.chain_series(&chain);
        if series.is_empty() {
            return Err(no_odometry(format!(
                "no topic {} and the transform chain from {odom_frame} to {base_frame} has no moving link on {}",
                c.odom_topic, c.tf_topic
            )));
        }
        Ok(series
            .into_iter()
            .map(|(t, seq, v)| (OdomReading { timestamp: t, pose: v.to_pose2(), velocity: None }, seq))
            .collect())
    }
}

/// The laser's mounting: its pose in the robot's frame, and whether it is upside down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Mount {
    pub pose: Pose2,
    pub mirrored: bool,
}

/// The mounting of a laser whose frame is `laser` on a robot whose frame is `base`, from the tf tree.
pub(crate) fn mount(tf: &TfTree, base: &str, laser: &str) -> Result<Mount, BagErrorKind> {
    let unreachable =
        || BagErrorKind::FrameUnreachable { from: base.to_owned(), to: laser.to_owned(), frames: tf.frames() };
    let chain = tf.chain(base, laser).ok_or_else(unreachable)?;
    let t = tf.chain_value(&chain, None).ok_or_else(unreachable)?;
    let m = t.matrix();
    let up = m[2][2];
    let mirrored = if up >= LEVEL_COS {
        false
    } else if up <= -LEVEL_COS {
        true
    } else {
        return Err(BagErrorKind::Invalid(format!(
            "the laser's frame {laser} is tilted {:.1}° from the plane of the robot's frame {base} (at most 10° is \
             accepted, or an upside-down laser)",
            up.abs().min(1.0).acos().to_degrees()
        )));
    };
    Ok(Mount { pose: t.to_pose2(), mirrored })
}

enum At {
    Before,
    After,
    Pose(Pose2),
}

/// The odometry pose at `t`: the reading at `t`, or linear interpolation in x, y and (the shorter way) θ between
/// the readings around it.
fn odom_at(readings: &[(OdomReading, u64)], t: f64) -> At {
    let after = readings.partition_point(|(r, _)| r.timestamp <= t);
    let Some(before) = after.checked_sub(1) else { return At::Before };
    let r0 = &readings[before].0;
    if r0.timestamp == t {
        return At::Pose(r0.pose);
    }
    let Some((r1, _)) = readings.get(after) else { return At::After };
    let f = (t - r0.timestamp) / (r1.timestamp - r0.timestamp);
    let (a, b) = (r0.pose, r1.pose);
    At::Pose(Pose2::new(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), a.theta + f * angle_diff(b.theta, a.theta)))
}

/// A `LaserScan` of the log model from a message: no-return beams become `f64::INFINITY`, an upside-down laser's
/// beams are mirrored, and beams are put counter-clockwise.
pub(crate) fn to_scan(msg: &ScanMsg, mount: Mount, odom_pose: Pose2) -> Result<LaserScan, BagErrorKind> {
    let range_max = msg.range_max;
    if !(range_max.is_finite() && range_max > 0.0) {
        return Err(BagErrorKind::Invalid(format!("range_max is {range_max}, not a positive number")));
    }
    if !(msg.angle_min.is_finite() && msg.angle_increment.is_finite()) {
        return Err(BagErrorKind::Invalid(format!(
            "angle_min {} or angle_increment {} is not finite",
            msg.angle_min, msg.angle_increment
        )));
    }
    let n = msg.ranges.len();
    if n > 1 && msg.angle_increment == 0.0 {
        return Err(BagErrorKind::Invalid(format!("angle_increment is 0 in a scan of {n} beams")));
    }
    let range_min = if msg.range_min.is_nan() { 0.0 } else { msg.range_min.max(0.0) };
    let mut ranges: Vec<f64> = msg
        .ranges
        .iter()
        .map(|&r| if r.is_finite() && r >= range_min && r < range_max { f64::from(r) } else { f64::INFINITY })
        .collect();
    let mut angle_min = f64::from(msg.angle_min);
    let mut angle_increment = f64::from(msg.angle_increment);
    if mount.mirrored {
        // Upside down, beam angle a in the laser's frame points at −a in the frame of an upright laser with the
        // same heading.
        angle_min = -angle_min;
        angle_increment = -angle_increment;
    }
    if angle_increment < 0.0 {
        angle_min += (n - 1) as f64 * angle_increment;
        angle_increment = -angle_increment;
        ranges.reverse();
    }
    Ok(LaserScan {
        timestamp: msg.header.stamp,
        ranges,
        angle_min,
        angle_increment,
        max_range: f64::from(range_max),
        laser_pose_in_robot: mount.pose,
        odom_pose,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::Header;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn msg(ranges: Vec<f32>, angle_min: f32, angle_increment: f32) -> ScanMsg {
        ScanMsg {
            header: Header { stamp: 10.0, frame_id: "laser".into() },
            angle_min,
            angle_max: angle_min + angle_increment * (ranges.len() as f32 - 1.0),
            angle_increment,
            range_min: 0.1,
            range_max: 20.0,
            ranges,
        }
    }

    /// The direction of every finite beam in the robot's frame, with its range.
    fn beams(s: &LaserScan) -> Vec<(f64, f64)> {
        s.ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite())
            .map(|(i, &r)| (mcl_geometry::pose::wrap_angle(s.laser_pose_in_robot.theta + s.beam_angle(i)), r))
            .collect()
    }

    const UPRIGHT: Mount = Mount { pose: Pose2 { x: 0.0, y: 0.0, theta: 0.0 }, mirrored: false };

    #[test]
    fn no_return_beams_become_infinity() {
        let m = msg(vec![1.0, f32::NAN, f32::INFINITY, -1.0, 0.05, 20.0, 19.99, f32::NEG_INFINITY], -1.0, 0.25);
        let s = to_scan(&m, UPRIGHT, Pose2::IDENTITY).unwrap();
        let inf = f64::INFINITY;
        assert_eq!(s.ranges, vec![1.0, inf, inf, inf, inf, inf, f64::from(19.99f32), inf]);
        assert_eq!(s.max_range, 20.0);
        assert_eq!(s.angle_min, -1.0);
    }

    #[test]
    fn clockwise_scans_are_put_counter_clockwise() {
        let m = msg(vec![1.0, 2.0, 3.0], 0.5, -0.5);
        let s = to_scan(&m, UPRIGHT, Pose2::IDENTITY).unwrap();
        assert_eq!((s.angle_min, s.angle_increment), (-0.5, 0.5));
        assert_eq!(s.ranges, vec![3.0, 2.0, 1.0]);
        let ccw = to_scan(&msg(vec![3.0, 2.0, 1.0], -0.5, 0.5), UPRIGHT, Pose2::IDENTITY).unwrap();
        assert_eq!(beams(&s), beams(&ccw));
    }

    #[test]
    fn an_upside_down_laser_is_mirrored() {
        // Rolled by π about its forward axis, 0.2 m ahead, facing forward: a beam at +0.5 rad in its own frame
        // points to the robot's right, at −0.5 rad.
        let mut tf = TfTree::default();
        let roll = Transform3::new([0.2, 0.0, 0.3], [1.0, 0.0, 0.0, 0.0]).unwrap();
        tf.add("base_link", "laser", 0.0, 0, roll, true);
        let m = mount(&tf, "base_link", "laser").unwrap();
        assert!(m.mirrored);
        assert!((m.pose.x - 0.2).abs() < 1e-12 && m.pose.theta.abs() < 1e-12);
        let s = to_scan(&msg(vec![1.0, 2.0, 3.0], -0.5, 0.5), m, Pose2::IDENTITY).unwrap();
        assert!(s.angle_increment > 0.0);
        let got = beams(&s);
        let want = [(-0.5, 3.0), (0.0, 2.0), (0.5, 1.0)];
        for ((ga, gr), (wa, wr)) in got.iter().zip(want) {
            assert!((ga - wa).abs() < 1e-6 && *gr == wr, "{got:?}");
        }
        // Mounted backwards and upside down (pitch π): heading π, and beam +0.5 points at π − 0.5.
        let mut tf = TfTree::default();
        tf.add("base_link", "laser", 0.0, 0, Transform3::new([0.0; 3], [0.0, 1.0, 0.0, 0.0]).unwrap(), true);
        let m = mount(&tf, "base_link", "laser").unwrap();
        assert!(m.mirrored);
        let s = to_scan(&msg(vec![1.0], 0.5, 0.0), m, Pose2::IDENTITY).unwrap();
        let (a, _) = beams(&s)[0];
        assert!((mcl_geometry::pose::angle_diff(a, PI - 0.5)).abs() < 1e-6, "{a}");
    }

    #[test]
    fn a_tilted_laser_is_refused_and_an_unknown_frame_lists_the_frames() {
        let mut tf = TfTree::default();
        let pitch = 0.5f64; // about 57° of tilt
        tf.add(
            "base_link",
            "laser",
            0.0,
            0,
            Transform3::new([0.0; 3], [0.0, pitch.sin(), 0.0, pitch.cos()]).unwrap(),
            true,
        );
        let err = mount(&tf, "base_link", "laser").unwrap_err();
        assert!(err.to_string().contains("tilted 57.3°"), "{err}");
        let err = mount(&tf, "base_link", "camera").unwrap_err();
        assert_eq!(
            err.to_string(),
            "no transform from base_link to camera in the bag's tf; its frames are base_link, laser"
        );
        let same = mount(&TfTree::default(), "base_link", "base_link").unwrap();
        assert_eq!(same, Mount { pose: Pose2::IDENTITY, mirrored: false });
    }

    #[test]
    fn odometry_is_interpolated_the_short_way() {
        let r = |t: f64, x: f64, th: f64| {
            (OdomReading { timestamp: t, pose: Pose2::new(x, 2.0 * x, th), velocity: None }, t as u64)
        };
        let readings = vec![r(1.0, 0.0, PI - 0.1), r(2.0, 1.0, -PI + 0.1), r(3.0, 5.0, FRAC_PI_2)];
        assert!(matches!(odom_at(&readings, 0.5), At::Before));
        assert!(matches!(odom_at(&readings, 3.5), At::After));
        let At::Pose(p) = odom_at(&readings, 1.5) else { panic!() };
        assert!((p.x - 0.5).abs() < 1e-12 && (p.y - 1.0).abs() < 1e-12);
        assert!((p.theta.abs() - PI).abs() < 1e-12, "{p:?}");
        let At::Pose(p) = odom_at(&readings, 3.0) else { panic!() };
        assert_eq!(p, Pose2::new(5.0, 10.0, FRAC_PI_2));
        let At::Pose(p) = odom_at(&readings, 1.0) else { panic!() };
        assert_eq!(p, readings[0].0.pose);
    }

    #[test]
    fn ros1_type_names_match() {
        assert!(same_type("sensor_msgs/LaserScan", LASER_SCAN));
        assert!(same_type("sensor_msgs/msg/LaserScan", LASER_SCAN));
        assert!(!same_type("sensor_msgs/PointCloud2", LASER_SCAN));
    }
}
