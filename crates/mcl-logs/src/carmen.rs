//! Reader of CARMEN text logs (`.clf`, `.log`, optionally gzip-compressed).
//!
//! The messages read, one per line, fields separated by white space (format of the CARMEN logger, as documented in
//! the header its `logger` writes and on the Freiburg SLAM-evaluation pages):
//!
//! - `FLASER n r1 … rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp`: a front laser
//!   scan. `x y theta` is the laser's pose and `odom_x odom_y odom_theta` the robot's pose, both from odometry. The
//!   line carries no angles; they follow the beam-count convention of [`flaser_beam_angles`].
//! - `ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy remission_mode
//!   n r1 … rn m e1 … em laser_pose_x laser_pose_y laser_pose_theta robot_pose_x robot_pose_y robot_pose_theta
//!   laser_tv laser_rv forward_safety_dist side_safety_dist turn_axis ipc_timestamp hostname logger_timestamp`.
//! - `ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp`.
//! - `PARAM name value …`: the value is the token after the name; any trailing timestamp fields are ignored.
//! - `# …` comments and blank lines.
//!
//! Every other message type (`RAWLASER1`…`4`, `ROBOTLASER2`, `RLASER`, `TRUEPOS`, `SYNC`, `NEFF`, ...) is skipped
//! and counted in [`LogSummary::skipped`]; rear lasers are skipped so that one scan stream comes out.
//!
//! **Timestamps.** Each message has two: `ipc_timestamp`, set where the message was created (on the robot, the
//! sensor's time), and `logger_timestamp`, set when the logger received it, often relative to the logger's start.
//! [`TimestampSource::Ipc`] is the default: the join files of the data folder, Kümmerle's relations files and
//! CARMEN's own players key scans by it. Both must be finite numbers. Numbers are parsed in any format Rust's `f64`
//! parser accepts (`1.13486e+09` in the corrected logs, whose 6 significant digits make some timestamps coarse).
//!
//! **Ranges.** NaN and negative readings are errors. +∞ (`inf`) and readings at or above the maximum range are "no
//! return" and become `f64::INFINITY`; the scan keeps the maximum range ([`LaserScan`]).

use crate::error::{LogError, LogErrorKind};
use crate::model::{
    LaserOffset, LaserScan, Log, LogEvent, LogSummary, OdomReading, TimeOrderCheck, TimeOrderPolicy, Velocity,
};
use crate::text::{At, InputLimits, RangeRule, data_tokens, for_each_line, open_input};
use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};
use std::io::BufRead;
use std::path::Path;

/// Which of a CARMEN message's two clocks becomes the event's timestamp.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimestampSource {
    /// `ipc_timestamp`: when the message was created on the robot (the default).
    #[default]
    Ipc,
    /// `logger_timestamp`: when the logger received the message.
    Logger,
}

/// Where the beam angles of `FLASER` messages (which carry none) come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum FlaserAngles {
    /// The beam-count convention of [`flaser_beam_angles`] (the default).
    #[default]
    Convention,
    /// The same angles for every scan.
    Fixed {
        /// Angle of the first beam, radians.
        angle_min: f64,
        /// Angle between beams, radians.
        angle_increment: f64,
    },
}

/// Configuration of the CARMEN reader. Check it with [`CarmenConfig::validate`] or pass it to [`parse_carmen`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarmenConfig {
    /// Which clock gives the timestamps.
    pub timestamp: TimestampSource,
    /// What to do when a timestamp goes backwards.
    pub time_order: TimeOrderPolicy,
    /// Maximum range in metres for `FLASER` scans, and an upper bound for `ROBOTLASER1` scans (whose own
    /// `maximum_range` applies when smaller). Readings at or above it are "no return". Default 81.83 m: these logs
    /// code failed readings at the top of a 13-bit centimetre scale, 8183 to 8191 cm, as SICK LMS lasers report
    /// them. The CSAIL log writes "no return" as 81.91 m, the Intel log as 81.83 m, the Freiburg 101 log both, the
    /// CMU Wean logs 8183, 8187, 8189 and 8191 cm; no other reading of these logs exceeds 73.98 m.
    pub max_range: f64,
    /// Beam angles of `FLASER` scans.
    pub flaser_angles: FlaserAngles,
    /// Where each scan's laser mounting offset comes from.
    pub laser_offset: LaserOffset,
    /// Bounds on the longest line and on the bytes read (after decompression).
    #[serde(default)]
    pub limits: InputLimits,
}

impl Default for CarmenConfig {
    fn default() -> Self {
        Self {
            timestamp: TimestampSource::Ipc,
            time_order: TimeOrderPolicy::Warn,
            max_range: DEFAULT_MAX_RANGE,
            flaser_angles: FlaserAngles::Convention,
            laser_offset: LaserOffset::FromPoses,
            limits: InputLimits::default(),
        }
    }
}

/// The default maximum range, metres (see [`CarmenConfig::max_range`]).
pub const DEFAULT_MAX_RANGE: f64 = 81.83;

/// The reading CARMEN logs use for "no return", metres (8191 cm, the top of a 13-bit centimetre scale).
pub const NO_RETURN_CODE: f64 = 81.91;

/// Beam angles `(angle_min, angle_increment)` of a `FLASER` scan with `n_beams` beams, all spanning 180° from the
/// right (−90°) counter-clockwise:
///
/// - n = 180: 1° steps from −90° (to +89°); n = 360: 0.5° steps from −90° (to +89.5°);
/// - n = 181 or 361: −90° to +90° in 1° or 0.5° steps;
/// - other even n: steps of 180°/n from −90°; other odd n: −90° to +90° in steps of 180°/(n − 1), which is the rule
///   of the four named counts extended by parity;
/// - n = 1: one beam straight ahead (angle 0, increment 0).
///
/// Source: the conventions of the data folder's README for the CSAIL (361 beams) and Intel (180 beams) logs.
pub fn flaser_beam_angles(n_beams: usize) -> (f64, f64) {
    match n_beams {
        0 | 1 => (0.0, 0.0),
        n if n % 2 == 0 => (-FRAC_PI_2, PI / n as f64),
        n => (-FRAC_PI_2, PI / (n - 1) as f64),
    }
}

/// A checked [`CarmenConfig`], ready to parse logs.
#[derive(Clone, Debug)]
pub struct CarmenReader {
    config: CarmenConfig,
}

impl CarmenConfig {
    /// Checks the configuration: `max_range` finite and positive, fixed angles finite, a fixed offset finite.
    pub fn validate(&self) -> Result<CarmenReader, LogError> {
        let bad = |what: String| Err(LogError::whole("<config>", LogErrorKind::Config(what)));
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad(format!("max_range must be finite and > 0, got {}", self.max_range));
        }
        if let FlaserAngles::Fixed { angle_min, angle_increment } = self.flaser_angles
            && !(angle_min.is_finite() && angle_increment.is_finite())
        {
            return bad(format!("flaser_angles must be finite, got {angle_min}, {angle_increment}"));
        }
        if let LaserOffset::Fixed(p) = self.laser_offset
            && !p.is_finite()
        {
            return bad(format!("laser_offset must be finite, got {p:?}"));
        }
        Ok(CarmenReader { config: self.clone() })
    }
}

/// Parses a CARMEN log from a reader (gzip is detected by its magic bytes). `name` labels error messages.
pub fn parse_carmen(input: impl BufRead, name: &str, config: &CarmenConfig) -> Result<Log, LogError> {
    config.validate()?.parse(input, name)
}

/// Parses a CARMEN log held in memory (plain text or gzip).
pub fn parse_carmen_bytes(bytes: &[u8], name: &str, config: &CarmenConfig) -> Result<Log, LogError> {
    parse_carmen(bytes, name, config)
}

/// Reads a CARMEN log file (plain text or gzip; a regular file, see [`crate::open_input`]); errors carry the file's
/// path.
pub fn read_carmen_file(path: impl AsRef<Path>, config: &CarmenConfig) -> Result<Log, LogError> {
    let path = path.as_ref();
    parse_carmen(open_input(path)?, &path.display().to_string(), config)
}

/// Tokens after the range values of a `FLASER` line: two poses (6), ipc timestamp, host, logger timestamp.
const FLASER_TRAILER: usize = 9;
/// Tokens of an `ODOM` line, the message name included.
const ODOM_TOKENS: usize = 10;
/// Tokens of a `ROBOTLASER1` line besides its ranges and remissions, the message name included: the name, 7 laser
/// parameters, the two counts, 6 pose values, 5 motion values, 3 timestamp fields.
const ROBOTLASER1_FIXED: usize = 24;

impl CarmenReader {
    /// The configuration this reader applies.
    pub fn config(&self) -> &CarmenConfig {
        &self.config
    }

    /// Parses a whole log (gzip is detected by its magic bytes). `name` labels error messages.
    pub fn parse(&self, input: impl BufRead, name: &str) -> Result<Log, LogError> {
        let mut log = Log::default();
        let mut order = TimeOrderCheck::new(self.config.time_order);
        for_each_line(input, name, &self.config.limits, |line_no, text| {
            let at = At { name, line: line_no };
            log.summary.n_lines += 1;
            let Some(tokens) = data_tokens(text) else {
                log.summary.n_comments += 1;
                return Ok(());
            };
            let event = match tokens[0] {
                "FLASER" => LogEvent::Laser(self.flaser(&tokens, at)?),
                "ROBOTLASER1" => LogEvent::Laser(self.robotlaser1(&tokens, at)?),
                "ODOM" => LogEvent::Odometry(self.odom(&tokens, at)?),
                "PARAM" => {
                    if tokens.len() < 3 {
                        return Err(at.line_err(LogErrorKind::Truncated { expected: 3, found: tokens.len() }));
                    }
                    log.params.push((tokens[1].to_owned(), tokens[2].to_owned()));
                    log.summary.n_params += 1;
                    return Ok(());
                }
                other => {
                    skip(&mut log.summary, other);
                    return Ok(());
                }
            };
            // The timestamp's token: `ipc_timestamp hostname logger_timestamp` end every message read.
            let token = match self.config.timestamp {
                TimestampSource::Ipc => tokens[tokens.len() - 3],
                TimestampSource::Logger => tokens[tokens.len() - 1],
            };
            let resolution = crate::model::text_resolution(token);
            order
                .observe(event.timestamp(), resolution, line_no, matches!(event, LogEvent::Laser(_)), &mut log.summary)
                .map_err(|r| {
                    at.err(
                        self.timestamp_field(),
                        LogErrorKind::TimeBackwards { previous: r.previous, current: r.current },
                    )
                })?;
            match &event {
                LogEvent::Laser(_) => log.summary.n_laser += 1,
                LogEvent::Odometry(_) => log.summary.n_odometry += 1,
            }
            log.events.push(event);
            Ok(())
        })?;
        order.finish(&mut log);
        Ok(log)
    }

    fn timestamp_field(&self) -> &'static str {
        match self.config.timestamp {
            TimestampSource::Ipc => "ipc_timestamp",
            TimestampSource::Logger => "logger_timestamp",
        }
    }

    /// Parses `ipc_timestamp hostname logger_timestamp` and returns the configured one.
    fn timestamps(&self, tokens: &[&str], at: At) -> Result<f64, LogError> {
        let ipc = at.finite(tokens[0], "ipc_timestamp")?;
        let logger = at.finite(tokens[2], "logger_timestamp")?;
        Ok(match self.config.timestamp {
            TimestampSource::Ipc => ipc,
            TimestampSource::Logger => logger,
        })
    }

    fn pose(tokens: &[&str], names: [&str; 3], at: At) -> Result<Pose2, LogError> {
        Ok(Pose2::new(
            at.finite(tokens[0], names[0])?,
            at.finite(tokens[1], names[1])?,
            at.finite(tokens[2], names[2])?,
        ))
    }

    fn offset(&self, robot: &Pose2, laser: &Pose2, at: At) -> Result<Pose2, LogError> {
        laser_offset(self.config.laser_offset, robot, laser).ok_or_else(|| {
            at.line_err(LogErrorKind::Invalid("the laser's offset from the robot pose is not finite".into()))
        })
    }

    fn flaser(&self, tokens: &[&str], at: At) -> Result<LaserScan, LogError> {
        if tokens.len() < 2 {
            return Err(at.line_err(LogErrorKind::Truncated { expected: 2 + FLASER_TRAILER, found: tokens.len() }));
        }
        let n = at.count(tokens[1], "num_readings")?;
        if n == 0 {
            return Err(at.err("num_readings", LogErrorKind::Invalid("a scan needs at least one beam".into())));
        }
        let expected = n.saturating_add(2 + FLASER_TRAILER);
        if tokens.len() != expected {
            return Err(match flaser_count_problem(tokens, n, expected) {
                kind @ LogErrorKind::BeamCount { .. } => at.err("num_readings", kind),
                kind => at.line_err(kind),
            });
        }
        let rule = RangeRule { scale: 1.0, no_return_from: self.config.max_range };
        let ranges =
            tokens[2..2 + n].iter().enumerate().map(|(i, t)| at.range(t, i, rule)).collect::<Result<_, _>>()?;
        let rest = &tokens[2 + n..];
        let laser = Self::pose(&rest[0..3], ["x", "y", "theta"], at)?;
        let robot = Self::pose(&rest[3..6], ["odom_x", "odom_y", "odom_theta"], at)?;
        let timestamp = self.timestamps(&rest[6..9], at)?;
        let (angle_min, angle_increment) = match self.config.flaser_angles {
            FlaserAngles::Convention => flaser_beam_angles(n),
            FlaserAngles::Fixed { angle_min, angle_increment } => (angle_min, angle_increment),
        };
        Ok(LaserScan {
            timestamp,
            ranges,
            angle_min,
            angle_increment,
            max_range: self.config.max_range,
            laser_pose_in_robot: self.offset(&robot, &laser, at)?,
            odom_pose: robot,
        })
    }

    fn robotlaser1(&self, tokens: &[&str], at: At) -> Result<LaserScan, LogError> {
        let truncated = |expected: usize| at.line_err(LogErrorKind::Truncated { expected, found: tokens.len() });
        if tokens.len() < 9 {
            return Err(truncated(ROBOTLASER1_FIXED));
        }
        // laser_type and remission_mode are small integers in CARMEN; accept any number, as its own reader does.
        at.number(tokens[1], "laser_type")?;
        let angle_min = at.finite(tokens[2], "start_angle")?;
        at.finite(tokens[3], "field_of_view")?;
        let angle_increment = at.finite(tokens[4], "angular_resolution")?;
        if angle_increment <= 0.0 {
            let why = format!(
                "{} is not > 0 (the beams of a scan run counter-clockwise, one increment apart)",
                mcl_geometry::shown::shown_number(angle_increment)
            );
            return Err(at.err("angular_resolution", LogErrorKind::Invalid(why)));
        }
        let max_range = at.finite(tokens[5], "maximum_range")?;
        if max_range <= 0.0 {
            return Err(at.err(
                "maximum_range",
                LogErrorKind::Invalid(format!("{} is not > 0", mcl_geometry::shown::shown_number(max_range))),
            ));
        }
        at.number(tokens[6], "accuracy")?;
        at.number(tokens[7], "remission_mode")?;
        let n = at.count(tokens[8], "num_readings")?;
        if n == 0 {
            return Err(at.err("num_readings", LogErrorKind::Invalid("a scan needs at least one beam".into())));
        }
        let n_rem_idx = n.saturating_add(9);
        if tokens.len() <= n_rem_idx {
            return Err(truncated(n.saturating_add(ROBOTLASER1_FIXED)));
        }
        let m = at.count(tokens[n_rem_idx], "num_remissions")?;
        let expected = n.saturating_add(m).saturating_add(ROBOTLASER1_FIXED);
        if tokens.len() < expected {
            return Err(truncated(expected));
        }
        if tokens.len() > expected {
            return Err(at.line_err(LogErrorKind::ExtraFields { expected, found: tokens.len() }));
        }
        let max_range = max_range.min(self.config.max_range);
        let rule = RangeRule { scale: 1.0, no_return_from: max_range };
        let ranges =
            tokens[9..9 + n].iter().enumerate().map(|(i, t)| at.range(t, i, rule)).collect::<Result<_, _>>()?;
        let rem_start = n_rem_idx + 1;
        for (i, t) in tokens[rem_start..rem_start + m].iter().enumerate() {
            at.number(t, &format!("remission[{i}]"))?;
        }
        let rest = &tokens[rem_start + m..];
        let laser = Self::pose(&rest[0..3], ["laser_pose_x", "laser_pose_y", "laser_pose_theta"], at)?;
        let robot = Self::pose(&rest[3..6], ["robot_pose_x", "robot_pose_y", "robot_pose_theta"], at)?;
        for (t, field) in rest[6..10].iter().zip(["laser_tv", "laser_rv", "forward_safety_dist", "side_safety_dist"]) {
            at.number(t, field)?;
        }
        at.number(rest[10], "turn_axis")?;
        let timestamp = self.timestamps(&rest[11..14], at)?;
        Ok(LaserScan {
            timestamp,
            ranges,
            angle_min,
            angle_increment,
            max_range,
            laser_pose_in_robot: self.offset(&robot, &laser, at)?,
            odom_pose: robot,
        })
    }

    fn odom(&self, tokens: &[&str], at: At) -> Result<OdomReading, LogError> {
        if tokens.len() < ODOM_TOKENS {
            return Err(at.line_err(LogErrorKind::Truncated { expected: ODOM_TOKENS, found: tokens.len() }));
        }
        if tokens.len() > ODOM_TOKENS {
            return Err(at.line_err(LogErrorKind::ExtraFields { expected: ODOM_TOKENS, found: tokens.len() }));
        }
        let pose = Self::pose(&tokens[1..4], ["x", "y", "theta"], at)?;
        let velocity = Velocity {
            tv: at.finite(tokens[4], "tv")?,
            rv: at.finite(tokens[5], "rv")?,
            accel: at.finite(tokens[6], "accel")?,
        };
        let timestamp = self.timestamps(&tokens[7..10], at)?;
        Ok(OdomReading { timestamp, pose, velocity: Some(velocity) })
    }
}

/// Tells a wrong beam count from a truncated line when a `FLASER` line has the wrong number of tokens: a line cut
/// short in its ranges has a number where the host name should be, a complete line with a wrong count does not.
fn flaser_count_problem(tokens: &[&str], declared: usize, expected: usize) -> LogErrorKind {
    let after_count = tokens.len() - 2;
    if after_count < FLASER_TRAILER {
        return LogErrorKind::Truncated { expected, found: tokens.len() };
    }
    let found = after_count - FLASER_TRAILER;
    let host_slot_is_number = tokens[tokens.len() - 2].parse::<f64>().is_ok();
    if found < declared && host_slot_is_number {
        LogErrorKind::Truncated { expected, found: tokens.len() }
    } else {
        LogErrorKind::BeamCount { declared, found }
    }
}

/// The laser's pose in the robot's frame under `rule`, or `None` when it is not finite (poses so large that
/// `robot⁻¹ ⊕ laser` overflows).
pub(crate) fn laser_offset(rule: LaserOffset, robot: &Pose2, laser: &Pose2) -> Option<Pose2> {
    let offset = match rule {
        LaserOffset::FromPoses => robot.between(laser),
        LaserOffset::Fixed(p) => p,
    };
    offset.is_finite().then_some(offset)
}

pub(crate) fn skip(summary: &mut LogSummary, message: &str) {
    // Bound the key so that a line of garbage does not become a huge map key.
    let key: String = message.chars().take(32).collect();
    *summary.skipped.entry(key).or_insert(0) += 1;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn degrees(n: usize) -> (f64, f64) {
        let (a, d) = flaser_beam_angles(n);
        (a.to_degrees(), d.to_degrees())
    }

    #[test]
    fn beam_count_conventions() {
        let close = |(a, b): (f64, f64), (c, d): (f64, f64)| (a - c).abs() < 1e-9 && (b - d).abs() < 1e-9;
        assert!(close(degrees(180), (-90.0, 1.0)));
        assert!(close(degrees(181), (-90.0, 1.0)));
        assert!(close(degrees(360), (-90.0, 0.5)));
        assert!(close(degrees(361), (-90.0, 0.5)));
        // The last beam of the odd counts is +90°, of the even ones one step short of it.
        let (a, d) = flaser_beam_angles(361);
        assert!((a + 360.0 * d - FRAC_PI_2).abs() < 1e-12);
        let (a, d) = flaser_beam_angles(180);
        assert!((a + 179.0 * d - 89f64.to_radians()).abs() < 1e-12);
        assert_eq!(flaser_beam_angles(1), (0.0, 0.0));
    }

    #[test]
    fn config_validation() {
        let ok = CarmenConfig::default();
        assert!(ok.validate().is_ok());
        for bad in [
            CarmenConfig { max_range: 0.0, ..ok.clone() },
            CarmenConfig { max_range: f64::NAN, ..ok.clone() },
            CarmenConfig {
                flaser_angles: FlaserAngles::Fixed { angle_min: f64::NAN, angle_increment: 0.1 },
                ..ok.clone()
            },
            CarmenConfig {
                laser_offset: LaserOffset::Fixed(Pose2 { x: f64::INFINITY, y: 0.0, theta: 0.0 }),
                ..ok.clone()
            },
        ] {
            let err = bad.validate().unwrap_err();
            assert!(matches!(err.kind, LogErrorKind::Config(_)), "{err}");
        }
    }
}
