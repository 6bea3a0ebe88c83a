//! Reader of the CMU robot logs (the Wean Hall data of the CMU 16-831 course), described by its `instruct.txt`:
//!
//! - `O x y theta ts`: odometry, the robot's pose in the odometry frame;
//! - `L x y theta xl yl thetal r1 … r180 ts`: a laser scan with the robot's pose and the laser's pose in the
//!   odometry frame (both interpolated to the scan's time), and 180 ranges spanning 180°, from the right to the left
//!   (counter-clockwise).
//!
//! Lengths are centimetres in the file and metres here; angles are radians; timestamps are seconds from the start of
//! the run. The laser sits 25 cm ahead of the robot's centre: in every `L` record of the four Wean logs,
//! `(xl, yl, thetal)` expressed in the robot's frame is (25.00 cm, 0.00 cm, 0 rad), which is what
//! [`LaserOffset::FromPoses`] derives per scan. Readings at or above [`CmuConfig::max_range`] (the failure codes
//! 8183–8191 cm) are "no return", `f64::INFINITY`; NaN and negative readings are errors. Blank lines and `#`
//! lines are skipped; other record types are counted in [`crate::LogSummary::skipped`].

use crate::carmen::{DEFAULT_MAX_RANGE, laser_offset, skip};
use crate::error::{LogError, LogErrorKind};
use crate::model::{LaserOffset, LaserScan, Log, LogEvent, OdomReading, TimeOrderCheck, TimeOrderPolicy};
use crate::text::{At, InputLimits, RangeRule, data_tokens, for_each_line, open_input};
use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::io::BufRead;
use std::path::Path;

/// Centimetres to metres.
const CM: f64 = 0.01;

/// Tokens of an `L` record besides its ranges: the tag, two poses, the timestamp.
const L_FIXED: usize = 8;

/// Configuration of the CMU reader. Check it with [`CmuConfig::validate`] or pass it to [`parse_cmu`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CmuConfig {
    /// Number of ranges of an `L` record (180 in the format).
    pub n_beams: usize,
    /// Angle of the first (rightmost) beam, radians. Default [`CMU_ANGLE_MIN_DEG`] = −89.2°, measured from the
    /// data (see there).
    pub angle_min: f64,
    /// Angle between beams, radians. Default 1°, so the 180 beams span 179°, as the CARMEN convention for 180 beams
    /// (see [`CMU_ANGLE_MIN_DEG`] for the check against the data).
    pub angle_increment: f64,
    /// Maximum range, metres; readings at or above it are "no return". Default 81.83 m (8183 cm).
    pub max_range: f64,
    /// Where each scan's laser offset comes from.
    pub laser_offset: LaserOffset,
    /// What to do when a timestamp goes backwards.
    pub time_order: TimeOrderPolicy,
    /// Bounds on the longest line and on the bytes read (after decompression).
    #[serde(default)]
    pub limits: InputLimits,
}

impl Default for CmuConfig {
    fn default() -> Self {
        Self {
            n_beams: 180,
            angle_min: CMU_ANGLE_MIN_DEG.to_radians(),
            angle_increment: PI / 180.0,
            max_range: DEFAULT_MAX_RANGE,
            laser_offset: LaserOffset::FromPoses,
            time_order: TimeOrderPolicy::Warn,
            limits: InputLimits::default(),
        }
    }
}

/// Default angle of the first beam of the CMU logs, degrees, measured on the four Wean Hall logs by the example
/// `cmu_beam_angles`: for straight drives of at least 1.5 m, the change of a wall's distance from the laser against
/// the wall's angle in the scan shows that beams assumed at −90° + i·1° sit a further +0.85° (median of 234
/// right-wall pairs) and +0.76° (164 left-wall pairs) counter-clockwise, so the first beam is at about −89.2°.
/// That both sides agree supports the 1° increment: with 180°/179 steps they need +0.61° and −0.03°. (A second
/// check, the angle between the two walls of a corridor, puts the increment between the two, at 1.004°.)
/// The correction includes any misalignment of the laser's mount, which is what a filter using the odometry heading
/// needs.
pub const CMU_ANGLE_MIN_DEG: f64 = -89.2;

/// The laser offset of the CMU robot as `instruct.txt` states it: 25 cm ahead of the centre.
pub const CMU_LASER_OFFSET: Pose2 = Pose2 { x: 0.25, y: 0.0, theta: 0.0 };

/// A checked [`CmuConfig`], ready to parse logs.
#[derive(Clone, Debug)]
pub struct CmuReader {
    config: CmuConfig,
}

impl CmuConfig {
    /// Checks the configuration: at least one beam, finite angles, a finite positive maximum range, a finite offset.
    pub fn validate(&self) -> Result<CmuReader, LogError> {
        let bad = |what: String| Err(LogError::whole("<config>", LogErrorKind::Config(what)));
        if self.n_beams == 0 {
            return bad("n_beams must be at least 1".to_owned());
        }
        if !(self.angle_min.is_finite() && self.angle_increment.is_finite()) {
            return bad(format!("angles must be finite, got {}, {}", self.angle_min, self.angle_increment));
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad(format!("max_range must be finite and > 0, got {}", self.max_range));
        }
        if let LaserOffset::Fixed(p) = self.laser_offset
            && !p.is_finite()
        {
            return bad(format!("laser_offset must be finite, got {p:?}"));
        }
        Ok(CmuReader { config: self.clone() })
    }
}

/// Parses a CMU log from a reader (gzip is detected by its magic bytes). `name` labels error messages.
pub fn parse_cmu(input: impl BufRead, name: &str, config: &CmuConfig) -> Result<Log, LogError> {
    config.validate()?.parse(input, name)
}

/// Reads a CMU log file (a regular file, see [`crate::open_input`]); errors carry the file's path.
pub fn read_cmu_file(path: impl AsRef<Path>, config: &CmuConfig) -> Result<Log, LogError> {
    let path = path.as_ref();
    parse_cmu(open_input(path)?, &path.display().to_string(), config)
}

impl CmuReader {
    /// The configuration this reader applies.
    pub fn config(&self) -> &CmuConfig {
        &self.config
    }

    /// Parses a whole log. `name` labels error messages.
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
                "O" => LogEvent::Odometry(odom(&tokens, at)?),
                "L" => LogEvent::Laser(self.laser(&tokens, at)?),
                other => {
                    skip(&mut log.summary, other);
                    return Ok(());
                }
            };
            order
                .observe(
                    event.timestamp(),
                    crate::model::text_resolution(tokens[tokens.len() - 1]),
                    line_no,
                    matches!(event, LogEvent::Laser(_)),
                    &mut log.summary,
                )
                .map_err(|r| at.err("ts", LogErrorKind::TimeBackwards { previous: r.previous, current: r.current }))?;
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

    fn laser(&self, tokens: &[&str], at: At) -> Result<LaserScan, LogError> {
        let n = self.config.n_beams;
        let expected = n.saturating_add(L_FIXED);
        if tokens.len() != expected {
            return Err(l_count_problem(tokens, n, expected, at));
        }
        let robot = pose_cm(&tokens[1..4], ["x", "y", "theta"], at)?;
        let laser = pose_cm(&tokens[4..7], ["xl", "yl", "thetal"], at)?;
        let rule = RangeRule { scale: CM, no_return_from: self.config.max_range };
        let ranges =
            tokens[7..7 + n].iter().enumerate().map(|(i, t)| at.range(t, i, rule)).collect::<Result<_, _>>()?;
        let timestamp = at.finite(tokens[7 + n], "ts")?;
        let laser_pose_in_robot = laser_offset(self.config.laser_offset, &robot, &laser).ok_or_else(|| {
            at.line_err(LogErrorKind::Invalid("the laser's offset from the robot pose is not finite".into()))
        })?;
        Ok(LaserScan {
            timestamp,
            ranges,
            angle_min: self.config.angle_min,
            angle_increment: self.config.angle_increment,
            max_range: self.config.max_range,
            laser_pose_in_robot,
            odom_pose: robot,
        })
    }
}

fn odom(tokens: &[&str], at: At) -> Result<OdomReading, LogError> {
    const O_TOKENS: usize = 5;
    if tokens.len() < O_TOKENS {
        return Err(at.line_err(LogErrorKind::Truncated { expected: O_TOKENS, found: tokens.len() }));
    }
    if tokens.len() > O_TOKENS {
        return Err(at.line_err(LogErrorKind::ExtraFields { expected: O_TOKENS, found: tokens.len() }));
    }
    let pose = pose_cm(&tokens[1..4], ["x", "y", "theta"], at)?;
    let timestamp = at.finite(tokens[4], "ts")?;
    Ok(OdomReading { timestamp, pose, velocity: None })
}

fn pose_cm(tokens: &[&str], names: [&str; 3], at: At) -> Result<Pose2, LogError> {
    Ok(Pose2::new(
        at.finite(tokens[0], names[0])? * CM,
        at.finite(tokens[1], names[1])? * CM,
        at.finite(tokens[2], names[2])?,
    ))
}

/// Tells a wrong beam count from a truncated line: the ranges of the CMU logs are integers and the closing timestamp
/// has a decimal point, so a short line whose last token has one is complete and has too few beams.
fn l_count_problem(tokens: &[&str], declared: usize, expected: usize, at: At) -> LogError {
    let last_is_timestamp = tokens.last().is_some_and(|t| t.contains('.') && t.parse::<f64>().is_ok());
    if tokens.len() > expected || (tokens.len() >= L_FIXED && last_is_timestamp) {
        let found = tokens.len().saturating_sub(L_FIXED);
        at.err("ranges", LogErrorKind::BeamCount { declared, found })
    } else {
        at.line_err(LogErrorKind::Truncated { expected, found: tokens.len() })
    }
}
