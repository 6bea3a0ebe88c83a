//! Trajectory files: reading and writing the project's text format and the TUM format, and reading the reference
//! trajectories of the data folder (the raw-vs-corrected join files and Kümmerle's relations files).
//!
//! **Text format** (written by `mcl localize`), one pose per line, `#` comments:
//! `timestamp x y theta [n_particles ess [cov_xx cov_xy cov_xt cov_yy cov_yt cov_tt]]`, so 4, 6 or 12 columns;
//! metres, radians, seconds; the covariance is the upper triangle of the 3 × 3 pose covariance (θ as `t`).
//!
//! **TUM format** (Sturm et al., "A benchmark for the evaluation of RGB-D SLAM systems", IROS 2012):
//! `timestamp tx ty tz qx qy qz qw`; read as the planar pose (tx, ty, yaw of the quaternion), written with tz = 0 and
//! the quaternion of a rotation about z.
//!
//! **Join files** of the data folder: `raw_flaser_index ipc_timestamp raw_odom_x raw_odom_y raw_odom_theta
//! corrected_x corrected_y corrected_theta` (CSAIL, 8 columns) or the same without the index (Intel, 7 columns).
//!
//! **Relations** (Kümmerle et al., "On measuring the accuracy of SLAM algorithms", Autonomous Robots 27(4), 2009):
//! `t1 t2 x y z roll pitch yaw`, the pose of the robot at t2 in the frame of the robot at t1.

use crate::error::{LogError, LogErrorKind};
use crate::model::{LaserScan, Log, LogEvent};
use crate::text::{At, InputLimits, data_tokens, for_each_line, open_input};
use mcl_geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::Path;
use thiserror::Error;

/// Offset between the Intel relations file's absolute timestamps and the corrected Intel log's timestamps, seconds:
/// absolute = corrected-log timestamp + this (data folder README).
pub const INTEL_TIME_OFFSET: f64 = 976_052_857.337;

/// Upper triangle of a 3 × 3 covariance of (x, y, θ): m², m·rad, rad².
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Covariance3 {
    /// Var(x).
    pub xx: f64,
    /// Cov(x, y).
    pub xy: f64,
    /// Cov(x, θ).
    pub xt: f64,
    /// Var(y).
    pub yy: f64,
    /// Cov(y, θ).
    pub yt: f64,
    /// Var(θ).
    pub tt: f64,
}

/// The filter's state at a trajectory point: particle count, effective sample size and (optionally) covariance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FilterStats {
    /// Number of particles.
    pub n_particles: usize,
    /// Effective sample size, 1 / Σ wᵢ² of the normalised weights.
    pub ess: f64,
    /// Covariance of the pose estimate.
    pub covariance: Option<Covariance3>,
}

/// One pose of a trajectory.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// Time, seconds.
    pub timestamp: f64,
    /// Pose, metres and radians.
    pub pose: Pose2,
    /// Filter statistics, when written by a filter.
    pub stats: Option<FilterStats>,
}

/// A sequence of timed poses. Readers keep the file's order; metrics that need time order sort themselves.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// The poses.
    pub points: Vec<TrajectoryPoint>,
}

impl Trajectory {
    /// The pose nearest in time to `t`, if one is within `tolerance` seconds of it.
    pub fn pose_near(&self, t: f64, tolerance: f64) -> Option<Pose2> {
        self.points
            .iter()
            .min_by(|a, b| (a.timestamp - t).abs().total_cmp(&(b.timestamp - t).abs()))
            .filter(|p| (p.timestamp - t).abs() < tolerance)
            .map(|p| p.pose)
    }

    /// A trajectory from `(timestamp, pose)` pairs, without filter statistics.
    pub fn from_poses(poses: impl IntoIterator<Item = (f64, Pose2)>) -> Self {
        Self {
            points: poses
                .into_iter()
                .map(|(timestamp, pose)| TrajectoryPoint { timestamp, pose, stats: None })
                .collect(),
        }
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The timestamps, in order.
    pub fn timestamps(&self) -> impl Iterator<Item = f64> + '_ {
        self.points.iter().map(|p| p.timestamp)
    }

    /// The poses, in order.
    pub fn poses(&self) -> impl Iterator<Item = Pose2> + '_ {
        self.points.iter().map(|p| p.pose)
    }

    /// Sum of the distances between consecutive positions, metres.
    pub fn path_length(&self) -> f64 {
        self.points.windows(2).map(|w| w[0].pose.distance(&w[1].pose)).sum()
    }

    /// Last minus first timestamp (0 for fewer than two points).
    pub fn duration(&self) -> f64 {
        match (self.points.first(), self.points.last()) {
            (Some(a), Some(b)) => b.timestamp - a.timestamp,
            _ => 0.0,
        }
    }

    /// Whether the timestamps never decrease.
    pub fn is_time_ordered(&self) -> bool {
        self.points.windows(2).all(|w| w[0].timestamp <= w[1].timestamp)
    }

    /// The same trajectory with `offset` seconds added to every timestamp.
    pub fn shifted_in_time(&self, offset: f64) -> Self {
        let mut out = self.clone();
        out.points.iter_mut().for_each(|p| p.timestamp += offset);
        out
    }

    /// The same trajectory with every pose mapped by `transform` (`transform ⊕ pose`), e.g. from a log's frame into
    /// a map's frame with [`crate::MapAlignment::map_from_log`].
    pub fn transformed(&self, transform: &Pose2) -> Self {
        let mut out = self.clone();
        out.points.iter_mut().for_each(|p| p.pose = transform.compose(&p.pose));
        out
    }
}

fn open(path: &Path) -> Result<(std::io::BufReader<std::fs::File>, String), LogError> {
    Ok((open_input(path)?, path.display().to_string()))
}

fn pose_at(tokens: &[&str], names: [&str; 3], at: At) -> Result<Pose2, LogError> {
    Ok(Pose2::new(at.finite(tokens[0], names[0])?, at.finite(tokens[1], names[1])?, at.finite(tokens[2], names[2])?))
}

/// Parses the text trajectory format (4, 6 or 12 columns per line). Timestamps and poses must be finite; ESS and
/// covariance may be any number (NaN included), as a filter in trouble writes them.
pub fn parse_trajectory(input: impl BufRead, name: &str) -> Result<Trajectory, LogError> {
    parse_trajectory_with(input, name, &InputLimits::default())
}

/// [`parse_trajectory`] within `limits` (the longest line and the bytes read).
pub fn parse_trajectory_with(input: impl BufRead, name: &str, limits: &InputLimits) -> Result<Trajectory, LogError> {
    let mut out = Trajectory::default();
    for_each_line(input, name, limits, |line, text| {
        let Some(t) = data_tokens(text) else { return Ok(()) };
        let at = At { name, line };
        if !matches!(t.len(), 4 | 6 | 12) {
            return Err(at.line_err(LogErrorKind::ColumnCount { expected: "4, 6 or 12", found: t.len() }));
        }
        let timestamp = at.finite(t[0], "timestamp")?;
        let pose = pose_at(&t[1..4], ["x", "y", "theta"], at)?;
        let stats = if t.len() >= 6 {
            let n_particles = at.count(t[4], "n_particles")?;
            let ess = at.number(t[5], "ess")?;
            let covariance = if t.len() == 12 {
                let names = ["cov_xx", "cov_xy", "cov_xt", "cov_yy", "cov_yt", "cov_tt"];
                let mut c = [0.0; 6];
                for ((v, tok), field) in c.iter_mut().zip(&t[6..12]).zip(names) {
                    *v = at.number(tok, field)?;
                }
                Some(Covariance3 { xx: c[0], xy: c[1], xt: c[2], yy: c[3], yt: c[4], tt: c[5] })
            } else {
                None
            };
            Some(FilterStats { n_particles, ess, covariance })
        } else {
            None
        };
        out.points.push(TrajectoryPoint { timestamp, pose, stats });
        Ok(())
    })?;
    Ok(out)
}

/// Reads a text trajectory file.
pub fn read_trajectory_file(path: impl AsRef<Path>) -> Result<Trajectory, LogError> {
    let (r, name) = open(path.as_ref())?;
    parse_trajectory(r, &name)
}

/// Writes the text trajectory format: a header comment, then one line per point with as many columns as the point
/// has values (4, 6 or 12). Numbers are written in the shortest form that reads back to the same `f64`.
pub fn write_trajectory(mut out: impl Write, trajectory: &Trajectory) -> std::io::Result<()> {
    writeln!(out, "# timestamp x y theta [n_particles ess [cov_xx cov_xy cov_xt cov_yy cov_yt cov_tt]]")?;
    for p in &trajectory.points {
        write!(out, "{} {} {} {}", p.timestamp, p.pose.x, p.pose.y, p.pose.theta)?;
        if let Some(s) = &p.stats {
            write!(out, " {} {}", s.n_particles, s.ess)?;
            if let Some(c) = &s.covariance {
                write!(out, " {} {} {} {} {} {}", c.xx, c.xy, c.xt, c.yy, c.yt, c.tt)?;
            }
        }
        writeln!(out)?;
    }
    out.flush()
}

/// Parses a TUM trajectory (`timestamp tx ty tz qx qy qz qw`) into planar poses: (tx, ty) and the yaw of the
/// quaternion, `atan2(2(qw qz + qx qy), 1 − 2(qy² + qz²))`. The quaternion need not be normalised but must not be
/// zero; tz, roll and pitch are dropped.
pub fn parse_tum(input: impl BufRead, name: &str) -> Result<Trajectory, LogError> {
    parse_tum_with(input, name, &InputLimits::default())
}

/// [`parse_tum`] within `limits` (the longest line and the bytes read).
pub fn parse_tum_with(input: impl BufRead, name: &str, limits: &InputLimits) -> Result<Trajectory, LogError> {
    let mut out = Trajectory::default();
    for_each_line(input, name, limits, |line, text| {
        let Some(t) = data_tokens(text) else { return Ok(()) };
        let at = At { name, line };
        if t.len() != 8 {
            return Err(at.line_err(LogErrorKind::ColumnCount { expected: "8", found: t.len() }));
        }
        let names = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
        let mut v = [0.0; 8];
        for ((slot, tok), field) in v.iter_mut().zip(&t).zip(names) {
            *slot = at.finite(tok, field)?;
        }
        let [timestamp, tx, ty, _tz, qx, qy, qz, qw] = v;
        // Scale by the largest component first so that the squares cannot overflow.
        let scale = qx.abs().max(qy.abs()).max(qz.abs()).max(qw.abs());
        if scale == 0.0 {
            return Err(at.err("qw", LogErrorKind::Invalid("the quaternion is zero".into())));
        }
        let (qx, qy, qz, qw) = (qx / scale, qy / scale, qz / scale, qw / scale);
        let norm2 = qx * qx + qy * qy + qz * qz + qw * qw;
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(norm2 - 2.0 * (qy * qy + qz * qz));
        out.points.push(TrajectoryPoint { timestamp, pose: Pose2::new(tx, ty, yaw), stats: None });
        Ok(())
    })?;
    Ok(out)
}

/// Reads a TUM trajectory file.
pub fn read_tum_file(path: impl AsRef<Path>) -> Result<Trajectory, LogError> {
    let (r, name) = open(path.as_ref())?;
    parse_tum(r, &name)
}

/// Writes a trajectory in the TUM format (what evo reads): z = 0, quaternion (0, 0, sin(θ/2), cos(θ/2)). Timestamps
/// are written with a decimal point (`100.0`, not `100`), so that a reader never takes the file for a join table,
/// whose first column is an integer.
pub fn write_tum(mut out: impl Write, trajectory: &Trajectory) -> std::io::Result<()> {
    writeln!(out, "# timestamp tx ty tz qx qy qz qw")?;
    for p in &trajectory.points {
        let (s, c) = (0.5 * p.pose.theta).sin_cos();
        writeln!(out, "{:?} {} {} 0 0 0 {} {}", p.timestamp, p.pose.x, p.pose.y, s, c)?;
    }
    out.flush()
}

/// One row of a raw-vs-corrected join file: a scan's raw odometry pose and its SLAM-corrected pose.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JoinRow {
    /// 0-based index of the scan among the raw log's `FLASER` lines (CSAIL layout only).
    pub raw_index: Option<usize>,
    /// The scan's `ipc_timestamp`, seconds (absolute).
    pub timestamp: f64,
    /// The raw odometry pose of the scan.
    pub raw_odometry: Pose2,
    /// The SLAM-corrected pose (the reference).
    pub corrected: Pose2,
}

/// A join file: rows in file order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct JoinTable {
    /// The rows.
    pub rows: Vec<JoinRow>,
}

impl JoinTable {
    /// The corrected poses as a reference trajectory.
    pub fn corrected(&self) -> Trajectory {
        Trajectory::from_poses(self.rows.iter().map(|r| (r.timestamp, r.corrected)))
    }

    /// The raw odometry poses as a trajectory.
    pub fn raw_odometry(&self) -> Trajectory {
        Trajectory::from_poses(self.rows.iter().map(|r| (r.timestamp, r.raw_odometry)))
    }
}

/// Why corrected poses could not be interpolated between the rows of a join table.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InterpolationError {
    /// The table has no raw scan indices (the layout without them).
    #[error("the join table has no raw scan indices (interpolation needs the 8-column layout)")]
    NoRawIndex,
    /// Fewer than two rows.
    #[error("the join table has {0} row(s); interpolation needs at least two")]
    TooFewRows(usize),
    /// A row's raw scan index is not larger than the previous row's.
    #[error("row {row}: raw scan index {index} does not increase")]
    NotIncreasing {
        /// The row (0-based).
        row: usize,
        /// Its index.
        index: usize,
    },
    /// A row's raw scan index is not a scan of the raw log.
    #[error("row {row}: raw scan index {index} is beyond the raw log's {scans} scans")]
    OutOfRange {
        /// The row (0-based).
        row: usize,
        /// Its index.
        index: usize,
        /// Scans in the raw log.
        scans: usize,
    },
    /// A row's raw odometry is not the raw log's pose of its scan (another log, or another layout).
    #[error("row {row}: raw odometry {table:?} differs from the raw log's pose {log:?} of scan {index}")]
    RawMismatch {
        /// The row (0-based).
        row: usize,
        /// Its raw scan index.
        index: usize,
        /// The table's raw pose.
        table: Pose2,
        /// The log's.
        log: Pose2,
    },
}

impl JoinTable {
    /// A corrected pose for every raw scan from the first row's to the last row's, by spreading what odometry misses
    /// between two consecutive rows linearly over the scans between them. For raw scan `j` between rows `k0` and
    /// `k1` (raw poses `r`, corrected poses `c`):
    ///
    /// `c_j = c_k0 ⊕ (r_k0⁻¹ ⊕ r_j) ⊕ s·E`, with `s = (j − k0) / (k1 − k0)` and `E = (c_k0 ⊕ r_k0⁻¹ ⊕ r_k1)⁻¹ ⊕ c_k1`,
    ///
    /// where `s·E` scales the three components of `E`; so `c_j` is the row's corrected pose at every row. `raw` holds
    /// the raw log's odometry pose of every scan; each row's raw pose must be the log's (within 0.1 mm and 0.1 mrad,
    /// the files' printed precision). Returns `(raw scan index, corrected pose)` in scan order.
    pub fn interpolate(&self, raw: &[Pose2]) -> Result<Vec<(usize, Pose2)>, InterpolationError> {
        if self.rows.len() < 2 {
            return Err(InterpolationError::TooFewRows(self.rows.len()));
        }
        let mut keys = Vec::with_capacity(self.rows.len());
        for (row, r) in self.rows.iter().enumerate() {
            let index = r.raw_index.ok_or(InterpolationError::NoRawIndex)?;
            if keys.last().is_some_and(|&(prev, _)| index <= prev) {
                return Err(InterpolationError::NotIncreasing { row, index });
            }
            let log = *raw.get(index).ok_or(InterpolationError::OutOfRange { row, index, scans: raw.len() })?;
            let d = log.between(&r.raw_odometry);
            if d.x.hypot(d.y) > 1e-4 || d.theta.abs() > 1e-4 {
                return Err(InterpolationError::RawMismatch { row, index, table: r.raw_odometry, log });
            }
            keys.push((index, r.corrected));
        }
        let mut out = Vec::with_capacity(keys[keys.len() - 1].0 - keys[0].0 + 1);
        for w in keys.windows(2) {
            let ((k0, c0), (k1, c1)) = (w[0], w[1]);
            let miss = c0.compose(&raw[k0].between(&raw[k1])).between(&c1);
            for j in k0..k1 {
                let s = (j - k0) as f64 / (k1 - k0) as f64;
                let spread = Pose2::new(s * miss.x, s * miss.y, s * miss.theta);
                out.push((j, c0.compose(&raw[k0].between(&raw[j])).compose(&spread)));
            }
        }
        let (last, c) = keys[keys.len() - 1];
        out.push((last, c));
        Ok(out)
    }

    /// The scans of the raw log `raw` from the first row's to the last row's, each with its interpolated corrected
    /// pose ([`JoinTable::interpolate`]) as its odometry pose: a dense corrected log.
    pub fn dense_log(&self, raw: &Log) -> Result<Log, InterpolationError> {
        let scans: Vec<&LaserScan> = raw.scans().collect();
        let poses: Vec<Pose2> = scans.iter().map(|s| s.odom_pose).collect();
        let events = self
            .interpolate(&poses)?
            .into_iter()
            .map(|(j, c)| LogEvent::Laser(LaserScan { odom_pose: c, ..scans[j].clone() }));
        Ok(Log { events: events.collect(), ..Log::default() })
    }
}

/// Parses a join file. The layout is taken from the first data line, 8 columns (with the raw scan index, CSAIL) or
/// 7 (without, Intel), and every line must have it.
pub fn parse_join_table(input: impl BufRead, name: &str) -> Result<JoinTable, LogError> {
    parse_join_table_with(input, name, &InputLimits::default())
}

/// [`parse_join_table`] within `limits` (the longest line and the bytes read).
pub fn parse_join_table_with(input: impl BufRead, name: &str, limits: &InputLimits) -> Result<JoinTable, LogError> {
    let mut table = JoinTable::default();
    let mut width: Option<usize> = None;
    for_each_line(input, name, limits, |line, text| {
        let Some(t) = data_tokens(text) else { return Ok(()) };
        let at = At { name, line };
        let w = *width.get_or_insert(t.len());
        if !matches!(w, 7 | 8) {
            return Err(at.line_err(LogErrorKind::ColumnCount { expected: "7 or 8", found: t.len() }));
        }
        if t.len() != w {
            let expected = if w == 8 { "8, as the first line" } else { "7, as the first line" };
            return Err(at.line_err(LogErrorKind::ColumnCount { expected, found: t.len() }));
        }
        let (raw_index, rest) =
            if w == 8 { (Some(at.count(t[0], "raw_flaser_index")?), &t[1..]) } else { (None, &t[..]) };
        table.rows.push(JoinRow {
            raw_index,
            timestamp: at.finite(rest[0], "ipc_timestamp")?,
            raw_odometry: pose_at(&rest[1..4], ["raw_odom_x", "raw_odom_y", "raw_odom_theta"], at)?,
            corrected: pose_at(&rest[4..7], ["corrected_x", "corrected_y", "corrected_theta"], at)?,
        });
        Ok(())
    })?;
    Ok(table)
}

/// Reads a join file.
pub fn read_join_file(path: impl AsRef<Path>) -> Result<JoinTable, LogError> {
    let (r, name) = open(path.as_ref())?;
    parse_join_table(r, &name)
}

/// A relation of a Kümmerle relations file: the pose of the robot at `t2` in the frame of the robot at `t1`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Relation {
    /// First timestamp, seconds.
    pub t1: f64,
    /// Second timestamp, seconds.
    pub t2: f64,
    /// The planar relative pose (x, y, yaw).
    pub delta: Pose2,
    /// z of the relation (0 in planar data).
    pub z: f64,
    /// Roll (0 in planar data), radians.
    pub roll: f64,
    /// Pitch (0 in planar data), radians.
    pub pitch: f64,
}

/// Parses a relations file (`t1 t2 x y z roll pitch yaw`, 8 columns, `#` comments).
pub fn parse_relations(input: impl BufRead, name: &str) -> Result<Vec<Relation>, LogError> {
    parse_relations_with(input, name, &InputLimits::default())
}

/// [`parse_relations`] within `limits` (the longest line and the bytes read).
pub fn parse_relations_with(input: impl BufRead, name: &str, limits: &InputLimits) -> Result<Vec<Relation>, LogError> {
    let mut out = Vec::new();
    for_each_line(input, name, limits, |line, text| {
        let Some(t) = data_tokens(text) else { return Ok(()) };
        let at = At { name, line };
        if t.len() != 8 {
            return Err(at.line_err(LogErrorKind::ColumnCount { expected: "8", found: t.len() }));
        }
        let names = ["t1", "t2", "x", "y", "z", "roll", "pitch", "yaw"];
        let mut v = [0.0; 8];
        for ((slot, tok), field) in v.iter_mut().zip(&t).zip(names) {
            *slot = at.finite(tok, field)?;
        }
        let [t1, t2, x, y, z, roll, pitch, yaw] = v;
        out.push(Relation { t1, t2, delta: Pose2::new(x, y, yaw), z, roll, pitch });
        Ok(())
    })?;
    Ok(out)
}

/// Reads a relations file.
pub fn read_relations_file(path: impl AsRef<Path>) -> Result<Vec<Relation>, LogError> {
    let (r, name) = open(path.as_ref())?;
    parse_relations(r, &name)
}
