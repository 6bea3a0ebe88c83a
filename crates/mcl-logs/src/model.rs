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

/// A fixed range value that a log uses for "no return" ([`Log::treat_fixed_no_return`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FixedNoReturn {
    /// The value, metres.
    pub value: f64,
    /// Beams that read it.
    pub n_beams: usize,
    /// Their share of the log's finite readings.
    pub share: f64,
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
    /// Number of messages whose timestamp is earlier than their predecessor's by more than the resolution of the
    /// two as written (one unit of the last digit: `1.13486e+09` is written to 10⁴ s). Smaller steps back are
    /// rounding of the log's own text, not reversals.
    pub n_time_reversals: usize,
    /// Of [`LogSummary::n_time_reversals`], the messages out of place: earlier than the message before them,
    /// with the message after them nearer in time to the one before than to them (one line with a wrong time, as
    /// the corrected-pose `ODOM` lines of SLAM-corrected logs have: 0 or leftover values), as opposed to a clock
    /// that steps back.
    pub n_isolated_reversals: usize,
    /// Laser scans earlier than the scan before them (the order of the trajectory a filter writes), by more
    /// than the text's precision.
    pub n_laser_reversals: usize,
    /// The first of them.
    pub first_laser_reversal: Option<TimeReversal>,
    /// The largest step back in time of a reversal that is not isolated, seconds (0 without one).
    pub largest_step_back: f64,
    /// The first reversal that is not isolated.
    pub first_step_back: Option<TimeReversal>,
    /// The first [`LogSummary::MAX_REVERSALS_KEPT`] reversals.
    pub time_reversals: Vec<TimeReversal>,
    /// A fixed "no return" value found and treated by [`Log::treat_fixed_no_return`].
    pub fixed_no_return: Option<FixedNoReturn>,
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

    /// Finds a fixed value that the log writes for "no return" although it is below the scans' maximum range (a
    /// driver that reports 50 m for no echo, say), and reads those beams as no return: each becomes
    /// `f64::INFINITY` and every scan's `max_range` becomes that value. The value is the largest finite range of
    /// the log, taken as a code when at least 1% of all beams (and at least 20) read exactly it: a real maximum
    /// is reached by a few beams, not by a share of all of them, since a measured range varies from beam to beam
    /// and from scan to scan. Returns what was found, also kept in [`LogSummary::fixed_no_return`].
    pub fn treat_fixed_no_return(&mut self) -> Option<FixedNoReturn> {
        let (mut largest, mut at_largest, mut beams) = (f64::NEG_INFINITY, 0usize, 0usize);
        for r in self.scans().flat_map(|s| s.ranges.iter()).filter(|r| r.is_finite()) {
            beams += 1;
            if *r > largest {
                (largest, at_largest) = (*r, 1);
            } else if *r == largest {
                at_largest += 1;
            }
        }
        if at_largest < 20 || at_largest * 100 < beams {
            return None;
        }
        for e in &mut self.events {
            if let LogEvent::Laser(s) = e {
                s.ranges.iter_mut().filter(|r| **r == largest).for_each(|r| *r = f64::INFINITY);
                s.max_range = s.max_range.min(largest);
            }
        }
        let found = FixedNoReturn { value: largest, n_beams: at_largest, share: at_largest as f64 / beams as f64 };
        self.summary.fixed_no_return = Some(found);
        Some(found)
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
    /// The previous message's time and the resolution of its text.
    previous: Option<(f64, f64)>,
    /// The last message's reversal, until the next message tells whether it was isolated.
    pending: Option<TimeReversal>,
    /// The previous laser scan's time and resolution.
    previous_laser: Option<(f64, f64)>,
}

/// The resolution of a number as written: one unit of its last digit (`940.654` → 0.001, `1.13486e+09` → 10⁴,
/// `12` → 1).
pub(crate) fn text_resolution(token: &str) -> f64 {
    let (mantissa, exponent) = match token.find(['e', 'E']) {
        Some(i) => (&token[..i], token[i + 1..].parse::<i32>().unwrap_or(0)),
        None => (token, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.chars().filter(char::is_ascii_digit).count());
    10f64.powi(exponent.saturating_sub(i32::try_from(decimals).unwrap_or(i32::MAX)))
}

impl TimeOrderCheck {
    pub fn new(policy: TimeOrderPolicy) -> Self {
        Self { policy, previous: None, pending: None, previous_laser: None }
    }

    /// Whether `(t, res)` is earlier than `(than, res_than)` by more than the coarser of the two resolutions: a
    /// smaller step back is rounding of the text.
    fn earlier((t, res): (f64, f64), (than, res_than): (f64, f64)) -> bool {
        than - t > res.max(res_than)
    }

    /// Records time `t`, written with resolution `resolution` ([`text_resolution`]), from line `line` (`laser` for
    /// a scan); returns the reversal when `t` is earlier than the previous timestamp and the policy makes it an
    /// error.
    pub fn observe(
        &mut self,
        t: f64,
        resolution: f64,
        line: usize,
        laser: bool,
        summary: &mut LogSummary,
    ) -> Result<(), TimeReversal> {
        if let Some(r) = self.pending.take() {
            // Out of place when this message returns to about where the clock was before it.
            if (t - r.previous).abs() < (t - r.current).abs() {
                summary.n_isolated_reversals += 1;
            } else {
                Self::step_back(r, summary);
            }
        }
        let now = (t, resolution);
        if laser {
            if let Some(prev) = self.previous_laser
                && Self::earlier(now, prev)
            {
                summary.n_laser_reversals += 1;
                summary.first_laser_reversal.get_or_insert(TimeReversal { line, previous: prev.0, current: t });
            }
            self.previous_laser = Some(now);
        }
        if let Some(prev) = self.previous.replace(now)
            && Self::earlier(now, prev)
        {
            let reversal = TimeReversal { line, previous: prev.0, current: t };
            if self.policy == TimeOrderPolicy::Error {
                return Err(reversal);
            }
            summary.n_time_reversals += 1;
            self.pending = Some(reversal);
            if summary.time_reversals.len() < LogSummary::MAX_REVERSALS_KEPT {
                summary.time_reversals.push(reversal);
            }
        }
        Ok(())
    }

    /// Records a reversal that the next message did not undo (or the last message's).
    fn step_back(r: TimeReversal, summary: &mut LogSummary) {
        summary.largest_step_back = summary.largest_step_back.max(r.previous - r.current);
        summary.first_step_back.get_or_insert(r);
    }

    /// Applies the end-of-input part of the policy (sorting); a reversal at the last message is a step back.
    pub fn finish(&mut self, log: &mut Log) {
        if let Some(r) = self.pending.take() {
            Self::step_back(r, &mut log.summary);
        }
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
            check.observe((i % 2) as f64, 1e-6, i + 1, false, &mut summary).unwrap();
        }
        assert_eq!(summary.n_time_reversals, 49);
        assert_eq!(summary.time_reversals.len(), LogSummary::MAX_REVERSALS_KEPT);
        assert_eq!(summary.time_reversals[0], TimeReversal { line: 3, previous: 1.0, current: 0.0 });
        let mut strict = TimeOrderCheck::new(TimeOrderPolicy::Error);
        strict.observe(2.0, 1e-6, 1, false, &mut summary).unwrap();
        strict.observe(2.0, 1e-6, 2, false, &mut summary).unwrap();
        assert_eq!(
            strict.observe(1.0, 1e-6, 3, false, &mut summary),
            Err(TimeReversal { line: 3, previous: 2.0, current: 1.0 })
        );
    }

    #[test]
    fn text_resolution_is_one_unit_of_the_last_digit() {
        for (token, res) in [("940.654", 1e-3), ("1.13486e+09", 1e4), ("12", 1.0), ("4.88503", 1e-5), ("2.5E-3", 1e-4)]
        {
            assert!((text_resolution(token) / res - 1.0).abs() < 1e-9, "{token}");
        }
    }

    #[test]
    fn time_check_tells_rounding_and_lines_out_of_place_from_steps_back() {
        let mut summary = LogSummary::default();
        let mut check = TimeOrderCheck::new(TimeOrderPolicy::Warn);
        // 1.13486e+09 then 1.13485e+09: one unit of the sixth significant digit, the text's own precision.
        let timed = [(1.13486e9, true), (1.13485e9, true), (1.13486e9, false)];
        let res = |t: f64| if t > 1e8 { 1e4 } else { 0.01 };
        // Then a line without a time and one with a leftover value (out of place), a scan 0.25 s early and
        // odometry that steps back by 0.5 s and stays there.
        let rest = [(0.0, false), (1.13486e9, false), (4.39, false), (1.2e9, false)];
        let clock = [(10.0, false), (20.0, true), (19.75, true), (20.5, false), (20.0, false), (20.1, false)];
        for (i, (t, laser)) in timed.into_iter().chain(rest).chain(clock).enumerate() {
            check.observe(t, res(t), i + 1, laser, &mut summary).unwrap();
        }
        let mut log = Log { summary, ..Log::default() };
        check.finish(&mut log);
        let s = &log.summary;
        // Reversals: 0.0, 4.39, 10.0 (after 1.2e9: the clock restarts and stays), 19.75, 20.0.
        // Scans: 1.13486e9, 1.13485e9 (rounding), 20.0 and 19.75 (each earlier than the scan before).
        assert_eq!((s.n_time_reversals, s.n_isolated_reversals, s.n_laser_reversals), (5, 3, 2), "{s:?}");
        assert_eq!(s.largest_step_back, 1.2e9 - 10.0);
        assert_eq!(s.first_step_back.map(|r| r.line), Some(8));
        assert_eq!(s.first_laser_reversal, Some(TimeReversal { line: 9, previous: 1.13485e9, current: 20.0 }));
    }

    #[test]
    fn a_fixed_no_return_value_below_the_maximum_range_is_found_and_read_as_no_return() {
        let scan = |ranges: Vec<f64>| {
            LogEvent::Laser(LaserScan {
                timestamp: 0.0,
                ranges,
                angle_min: 0.0,
                angle_increment: 0.01,
                max_range: 81.83,
                laser_pose_in_robot: Pose2::IDENTITY,
                odom_pose: Pose2::IDENTITY,
            })
        };
        // 100 scans of 10 beams; beam 0 reads 50 m (the code) in every scan, the others vary.
        let events: Vec<LogEvent> = (0..100)
            .map(|i| scan((0..10).map(|b| if b == 0 { 50.0 } else { 1.0 + 0.01 * (i * 10 + b) as f64 }).collect()))
            .collect();
        let mut log = Log { events, ..Log::default() };
        let found = log.treat_fixed_no_return().unwrap();
        assert_eq!((found.value, found.n_beams), (50.0, 100));
        assert!((found.share - 0.1).abs() < 1e-12);
        let first = log.scans().next().unwrap();
        assert!(first.ranges[0].is_infinite() && first.ranges[1] == 1.01 && first.max_range == 50.0);
        assert_eq!(log.summary.fixed_no_return, Some(found));
        // A real maximum, reached by a few beams only, is left alone.
        let events: Vec<LogEvent> = (0..100)
            .map(|i| {
                scan((0..10).map(|b| if i < 5 && b == 0 { 30.0 } else { 1.0 + 0.001 * (i * 10 + b) as f64 }).collect())
            })
            .collect();
        let mut log = Log { events, ..Log::default() };
        assert_eq!(log.treat_fixed_no_return(), None);
        assert_eq!(log.scans().next().unwrap().ranges[0], 30.0);
    }
}
