//! The common log model every reader produces: a sequence of [`LogEvent`]s (odometry readings and laser scans, each
//! scan carrying the odometry pose at which it was taken), the parameters and a [`LogSummary`] of what was read and
//! skipped; and [`Log::steps`], the odometry motion between consecutive scans that a localisation filter consumes.

use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One laser scan in SI units, in the robot's frame.
///
/// Invariants kept by every reader: `ranges` are non-negative; each is either finite and below `max_range`, or
/// `f64::INFINITY` for "no return" (the sensor saw nothing within its range, coded 81.91 m / 8191 cm in the logs).
/// Consumers that want a finite value (the beam model's max-range component) use `max_range` in its place
/// ([`LaserScan::range_or_max`]); a likelihood-field model usually skips such beams. Beam `i` points at
/// `angle_min + i · angle_increment` radians in the laser's frame, counter-clockwise from its forward axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LaserScan {
    /// Time of the scan in seconds (which of a log's clocks is used is chosen by the reader's configuration).
    pub timestamp: f64,
    /// Range of each beam in metres, `f64::INFINITY` for no return.
    pub ranges: Vec<f64>,
    /// Angle of the first beam in the laser's frame, radians.
    pub angle_min: f64,
    /// Angle between consecutive beams, radians (positive: beams run counter-clockwise, from right to left).
    pub angle_increment: f64,
    /// The sensor's maximum range in metres: every finite reading is below it.
    pub max_range: f64,
    /// Pose of the laser in the robot's frame (the mounting offset, `robot_from_laser`).
    pub laser_pose_in_robot: Pose2,
    /// The robot's pose from odometry when the scan was taken (`odom_from_robot`).
    pub odom_pose: Pose2,
}

impl LaserScan {
    /// Number of beams.
    pub fn n_beams(&self) -> usize {
        self.ranges.len()
    }

    /// Angle of beam `beam_idx` in the laser's frame, radians.
    pub fn beam_angle(&self, beam_idx: usize) -> f64 {
        self.angle_min + beam_idx as f64 * self.angle_increment
    }

    /// Angle of the last beam in the laser's frame (equal to `angle_min` for a one-beam scan).
    pub fn angle_max(&self) -> f64 {
        self.beam_angle(self.ranges.len().saturating_sub(1))
    }

    /// The range of beam `beam_idx`, with "no return" replaced by `max_range`.
    ///
    /// # Panics
    /// If `beam_idx >= self.n_beams()`, as slice indexing does.
    pub fn range_or_max(&self, beam_idx: usize) -> f64 {
        let r = self.ranges[beam_idx];
        if r.is_finite() { r } else { self.max_range }
    }

    /// Number of beams without a return (`f64::INFINITY`).
    pub fn n_no_return(&self) -> usize {
        self.ranges.iter().filter(|r| r.is_infinite()).count()
    }

    /// The laser's pose in the odometry frame: `odom_pose ⊕ laser_pose_in_robot`.
    pub fn laser_pose_in_odom(&self) -> Pose2 {
        self.odom_pose.compose(&self.laser_pose_in_robot)
    }
}

/// Translational and rotational velocity of an odometry message.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Velocity {
    /// Translational velocity, m/s.
    pub tv: f64,
    /// Rotational velocity, rad/s.
    pub rv: f64,
    /// Acceleration, m/s² (CARMEN's `accel` field).
    pub accel: f64,
}

/// One odometry reading: the robot's pose in the odometry frame at a time.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OdomReading {
    /// Time in seconds.
    pub timestamp: f64,
    /// The robot's pose from odometry (`odom_from_robot`), metres and radians.
    pub pose: Pose2,
    /// Velocities, when the format records them (CARMEN `ODOM` does, the CMU `O` record does not).
    pub velocity: Option<Velocity>,
}

/// One message of a log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum LogEvent {
    /// An odometry reading.
    Odometry(OdomReading),
    /// A laser scan with the odometry pose at which it was taken.
    Laser(LaserScan),
}

impl LogEvent {
    /// The event's time in seconds.
    pub fn timestamp(&self) -> f64 {
        match self {
            LogEvent::Odometry(o) => o.timestamp,
            LogEvent::Laser(s) => s.timestamp,
        }
    }
}

/// What a reader does when a message's timestamp is earlier than the previous message's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimeOrderPolicy {
    /// Keep the file's order and report the reversals in [`LogSummary`] (the default: some published logs have a
    /// few swapped messages, e.g. the corrected Intel log, and its corrected-pose `ODOM` lines carry timestamp 0).
    #[default]
    Warn,
    /// Fail with [`crate::LogErrorKind::TimeBackwards`] at the first reversal.
    Error,
    /// Report the reversals, then reorder the events by a stable sort on the timestamp.
    Sort,
}

/// Where a laser scan's mounting offset (`laser_pose_in_robot`) comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum LaserOffset {
    /// From the poses on each laser line: `robot_pose⁻¹ ⊕ laser_pose`. For CARMEN `FLASER` the first pose is the
    /// laser's and the second the robot's (both from odometry); for `ROBOTLASER1` `laser_pose_*` and `robot_pose_*`;
    /// for the CMU `L` record `x y theta` and `xl yl thetal`.
    #[default]
    FromPoses,
    /// A fixed offset for every scan (for logs whose first `FLASER` pose is not the laser's odometry pose, e.g. a
    /// SLAM result written beside raw odometry).
    Fixed(Pose2),
}

/// A timestamp that went backwards.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TimeReversal {
    /// 1-based line of the message whose timestamp is earlier than its predecessor's.
    pub line: usize,
    /// The predecessor's timestamp, seconds.
    pub previous: f64,
    /// This message's timestamp, seconds.
    pub current: f64,
}

/// What a reader saw: counts of each kind of line, the message types it skipped, and timestamp reversals.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LogSummary {
    /// Lines read.
    pub n_lines: usize,
    /// Blank lines and `#` comments.
    pub n_comments: usize,
    /// Laser messages read.
    pub n_laser: usize,
    /// Odometry messages read.
    pub n_odometry: usize,
    /// Parameter messages read.
    pub n_params: usize,
    /// Lines of message types the reader does not know or does not use, by type, with their counts.
    pub skipped: BTreeMap<String, usize>,
    /// Number of messages whose timestamp is earlier than their predecessor's.
    pub n_time_reversals: usize,
    /// The first [`LogSummary::MAX_REVERSALS_KEPT`] reversals.
    pub time_reversals: Vec<TimeReversal>,
    /// Whether the events were reordered by time ([`TimeOrderPolicy::Sort`] and at least one reversal).
    pub sorted: bool,
}

impl LogSummary {
    /// How many reversals are kept in [`LogSummary::time_reversals`]; the rest are only counted.
    pub const MAX_REVERSALS_KEPT: usize = 32;

    /// Number of skipped lines of all types.
    pub fn n_skipped(&self) -> usize {
        self.skipped.values().sum()
    }
}

/// A parsed log: the events in file order (or time order, see [`TimeOrderPolicy::Sort`]), the `PARAM` name–value
/// pairs in file order, and what the reader saw.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// Odometry readings and laser scans.
    pub events: Vec<LogEvent>,
    /// Parameters (`PARAM name value`), in file order.
    pub params: Vec<(String, String)>,
    /// Counts, skipped message types and timestamp reversals.
    pub summary: LogSummary,
}

impl Log {
    /// The laser scans, in event order.
    pub fn scans(&self) -> impl Iterator<Item = &LaserScan> {
        self.events.iter().filter_map(|e| match e {
            LogEvent::Laser(s) => Some(s),
            LogEvent::Odometry(_) => None,
        })
    }

    /// The odometry readings, in event order.
    pub fn odometry(&self) -> impl Iterator<Item = &OdomReading> {
        self.events.iter().filter_map(|e| match e {
            LogEvent::Odometry(o) => Some(o),
            LogEvent::Laser(_) => None,
        })
    }

    /// The value of the last `PARAM` with this name.
    pub fn param(&self, name: &str) -> Option<&str> {
        self.params.iter().rev().find(|(n, _)| n == name).map(|(_, v)| v.as_str())
    }

    /// Earliest and latest timestamp of the laser scans, or `None` without scans.
    pub fn scan_time_span(&self) -> Option<(f64, f64)> {
        self.scans().map(|s| s.timestamp).fold(None, |acc, t| match acc {
            None => Some((t, t)),
            Some((lo, hi)) => Some((lo.min(t), hi.max(t))),
        })
    }

    /// Whether the events' timestamps never decrease.
    pub fn is_time_ordered(&self) -> bool {
        self.events.windows(2).all(|w| w[0].timestamp() <= w[1].timestamp())
    }

    /// For each scan, the odometry motion since the previous scan: what a localisation filter consumes
    /// (`mcl_motion::Odometry { from, to }` is built from the two poses). The first scan's motion is zero
    /// (`from == to`), since nothing is known before it.
    pub fn steps(&self) -> ScanSteps<'_> {
        ScanSteps { events: self.events.iter(), previous: None, scan_idx: 0 }
    }

    /// A log of this log's scans only, in order, the `i`-th with odometry pose `odometry[i]` (scans beyond the
    /// poses are dropped): the same readings replayed with other odometry.
    pub fn with_scan_odometry(&self, odometry: &[Pose2]) -> Log {
        let events = self.scans().zip(odometry).map(|(s, &o)| LogEvent::Laser(LaserScan { odom_pose: o, ..s.clone() }));
        Log { events: events.collect(), ..Log::default() }
    }

    /// Total odometry path length over the scans, metres: the sum of the distances between consecutive scans'
    /// odometry poses.
    pub fn odometry_path_length(&self) -> f64 {
        self.steps().map(|s| s.from.distance(&s.to)).sum()
    }
}

/// One filter step: a scan and the odometry motion `from → to` that led to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanStep<'a> {
    /// 0-based index of the scan among the log's scans.
    pub scan_idx: usize,
    /// Odometry pose at the previous scan (at this scan for the first one).
    pub from: Pose2,
    /// Odometry pose at this scan.
    pub to: Pose2,
    /// The scan.
    pub scan: &'a LaserScan,
}

/// Iterator of [`Log::steps`].
#[derive(Clone, Debug)]
pub struct ScanSteps<'a> {
    events: std::slice::Iter<'a, LogEvent>,
    previous: Option<Pose2>,
    scan_idx: usize,
}

impl<'a> Iterator for ScanSteps<'a> {
    type Item = ScanStep<'a>;

    fn next(&mut self) -> Option<ScanStep<'a>> {
        for event in self.events.by_ref() {
            if let LogEvent::Laser(scan) = event {
                let to = scan.odom_pose;
                let from = self.previous.replace(to).unwrap_or(to);
                let step = ScanStep { scan_idx: self.scan_idx, from, to, scan };
                self.scan_idx += 1;
                return Some(step);
            }
        }
        None
    }
}

/// Checks the event's timestamp against the previous one and applies the policy: shared by the readers.
pub(crate) struct TimeOrderCheck {
    policy: TimeOrderPolicy,
    previous: Option<f64>,
}

impl TimeOrderCheck {
    pub fn new(policy: TimeOrderPolicy) -> Self {
        Self { policy, previous: None }
    }

    /// Records `t` from line `line`; returns the reversal when `t` is earlier than the previous timestamp and the
    /// policy makes it an error.
    pub fn observe(&mut self, t: f64, line: usize, summary: &mut LogSummary) -> Result<(), TimeReversal> {
        if let Some(prev) = self.previous.replace(t)
            && t < prev
        {
            let reversal = TimeReversal { line, previous: prev, current: t };
            if self.policy == TimeOrderPolicy::Error {
                return Err(reversal);
            }
            summary.n_time_reversals += 1;
            if summary.time_reversals.len() < LogSummary::MAX_REVERSALS_KEPT {
                summary.time_reversals.push(reversal);
            }
        }
        Ok(())
    }

    /// Applies the end-of-input part of the policy (sorting).
    pub fn finish(&self, log: &mut Log) {
        if self.policy == TimeOrderPolicy::Sort && log.summary.n_time_reversals > 0 {
            log.events.sort_by(|a, b| a.timestamp().total_cmp(&b.timestamp()));
            log.summary.sorted = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(t: f64, x: f64) -> LogEvent {
        LogEvent::Laser(LaserScan {
            timestamp: t,
            ranges: vec![1.0, f64::INFINITY],
            angle_min: -0.5,
            angle_increment: 1.0,
            max_range: 10.0,
            laser_pose_in_robot: Pose2::new(0.25, 0.0, 0.0),
            odom_pose: Pose2::new(x, 0.0, 0.0),
        })
    }

    fn odom(t: f64, x: f64) -> LogEvent {
        LogEvent::Odometry(OdomReading { timestamp: t, pose: Pose2::new(x, 0.0, 0.0), velocity: None })
    }

    #[test]
    fn steps_pair_consecutive_scan_poses_and_ignore_odometry() {
        let log = Log {
            events: vec![odom(0.0, -1.0), scan(1.0, 0.0), odom(1.5, 0.7), scan(2.0, 1.0), scan(3.0, 3.0)],
            ..Log::default()
        };
        let steps: Vec<_> = log.steps().map(|s| (s.scan_idx, s.from.x, s.to.x)).collect();
        assert_eq!(steps, vec![(0, 0.0, 0.0), (1, 0.0, 1.0), (2, 1.0, 3.0)]);
        assert_eq!(log.odometry_path_length(), 3.0);
        assert_eq!(log.scan_time_span(), Some((1.0, 3.0)));
        assert!(log.is_time_ordered());
    }

    #[test]
    fn scan_helpers() {
        let LogEvent::Laser(s) = scan(0.0, 2.0) else { unreachable!() };
        assert_eq!(s.n_beams(), 2);
        assert_eq!(s.angle_max(), 0.5);
        assert_eq!(s.range_or_max(1), 10.0);
        assert_eq!(s.n_no_return(), 1);
        assert_eq!(s.laser_pose_in_odom(), Pose2::new(2.25, 0.0, 0.0));
    }

    #[test]
    fn time_check_counts_and_keeps_a_bounded_list() {
        let mut summary = LogSummary::default();
        let mut check = TimeOrderCheck::new(TimeOrderPolicy::Warn);
        for i in 0..100 {
            // 0, 1, 0, 1, ...: every second timestamp goes back.
            check.observe((i % 2) as f64, i + 1, &mut summary).unwrap();
        }
        assert_eq!(summary.n_time_reversals, 49);
        assert_eq!(summary.time_reversals.len(), LogSummary::MAX_REVERSALS_KEPT);
        assert_eq!(summary.time_reversals[0], TimeReversal { line: 3, previous: 1.0, current: 0.0 });
        let mut strict = TimeOrderCheck::new(TimeOrderPolicy::Error);
        strict.observe(2.0, 1, &mut summary).unwrap();
        strict.observe(2.0, 2, &mut summary).unwrap();
        assert_eq!(strict.observe(1.0, 3, &mut summary), Err(TimeReversal { line: 3, previous: 2.0, current: 1.0 }));
    }
}
