//! Robot logs for localisation: readers of CARMEN and CMU logs, a CARMEN writer, trajectory files, and the
//! accuracy metrics used to score a localiser against a reference.
//!
//! - [`carmen`]: `FLASER`, `ROBOTLASER1`, `ODOM`, `PARAM` and comments; other message types are skipped and counted.
//! - [`cmu`]: the CMU Wean Hall `O`/`L` records (centimetres, converted to metres).
//! - [`model`]: the common model, a [`Log`] of [`LogEvent`]s (odometry readings and [`LaserScan`]s, each scan with
//!   the odometry pose at which it was taken) and [`Log::steps`], the odometry motion between consecutive scans.
//! - [`writer`]: a CARMEN writer whose output reads back to the same values.
//! - [`trajectory`]: the project's trajectory text format, TUM, the data folder's join files and relations files.
//! - [`metrics`] and [`alignment`]: ATE, RPE, the relations metric of Kümmerle et al. 2009, time within a distance,
//!   convergence time, and rigid alignment.
//!
//! Parsers take a reader (or bytes) and a name used in error messages; gzip input is detected by its magic bytes;
//! `read_*_file` functions open files, regular files only ([`open_input`]: a FIFO or a device is refused before it
//! is opened). Every reader works within [`InputLimits`] (the longest line, the bytes read after decompression). Bad input is a [`LogError`] naming the input, the line and the field; no
//! input makes a reader panic. Units are metres, radians and seconds; a laser reading without a return is
//! `f64::INFINITY` and the scan keeps the sensor's maximum range.
//!
//! ```
//! use mcl_logs::{CarmenConfig, LogEvent, parse_carmen};
//!
//! // An odometry reading, then a three-beam scan (odd count: −90°, 0°, +90°) whose middle beam saw nothing.
//! let text = "ODOM 1.0 2.0 0.5 0 0 0 100.0 robot 0.0\n\
//!             FLASER 3 1.5 81.91 2.25 1.0 2.0 0.5 1.0 2.0 0.5 100.1 robot 0.1\n";
//! let log = parse_carmen(text.as_bytes(), "example.log", &CarmenConfig::default())?;
//! assert_eq!(log.events.len(), 2);
//! let scan = log.scans().next().unwrap();
//! assert_eq!(scan.timestamp, 100.1); // the ipc_timestamp
//! assert_eq!(scan.ranges, vec![1.5, f64::INFINITY, 2.25]);
//! assert!((scan.angle_min + std::f64::consts::FRAC_PI_2).abs() < 1e-12);
//! assert!(matches!(log.events[0], LogEvent::Odometry(_)));
//! // What a filter consumes: the odometry motion between consecutive scans.
//! let step = log.steps().next().unwrap();
//! assert_eq!((step.from, step.to), (scan.odom_pose, scan.odom_pose));
//!
//! // Errors name the line and the field.
//! let err = parse_carmen("FLASER 3 1.0 abc 2.0 0 0 0 0 0 0 1 h 1\n".as_bytes(), "bad.log", &CarmenConfig::default())
//!     .unwrap_err();
//! assert_eq!(err.to_string(), "bad.log:1: field 'range[1]': `abc` is not a number");
//! # Ok::<(), mcl_logs::LogError>(())
//! ```

/// The README's example, compiled and run as a doctest.
#[doc = include_str!("../README.md")]
#[cfg(doctest)]
pub struct ReadmeDoctests;

pub mod alignment;
pub mod carmen;
pub mod cmu;
pub mod error;
pub mod metrics;
pub mod model;
mod text;
pub mod trajectory;
pub mod writer;

pub use alignment::{
    MapAlignment, fit_rigid_2d, parse_map_alignments, parse_map_alignments_with, read_map_alignments_file,
    read_map_alignments_file_with,
};
pub use carmen::{
    CarmenConfig, CarmenReader, DEFAULT_MAX_RANGE, FlaserAngles, NO_RETURN_CODE, TimestampSource, flaser_beam_angles,
    parse_carmen, parse_carmen_bytes, read_carmen_file,
};
pub use cmu::{CMU_ANGLE_MIN_DEG, CMU_LASER_OFFSET, CmuConfig, CmuReader, parse_cmu, read_cmu_file};
pub use error::{LogError, LogErrorKind};
pub use metrics::{
    Alignment, Association, AteReport, Convergence, ErrorStats, Evaluation, EvaluationConfig, MetricsError, PoseErrors,
    PosePair, RelationsConfig, RelationsReport, RpeDelta, RpeReport, absolute_trajectory_error, alignment_transform,
    associate, convergence, evaluate, fraction_of_time_within, longest_time_beyond, pose_errors, relations_error,
    relative_pose_error,
};
pub use model::{
    FixedNoReturn, LaserOffset, LaserScan, Log, LogEvent, LogSummary, OdomReading, ScanStep, ScanSteps,
    TimeOrderPolicy, TimeReversal, Velocity,
};
pub use text::{GZIP_MAGIC, InputLimits, first_data_line, maybe_gunzip, open_input};
pub use trajectory::{
    Covariance3, FilterStats, INTEL_TIME_OFFSET, InterpolationError, JoinRow, JoinTable, Relation, Trajectory,
    TrajectoryPoint, parse_join_table, parse_join_table_with, parse_relations, parse_relations_with, parse_trajectory,
    parse_trajectory_with, parse_tum, parse_tum_with, read_join_file, read_relations_file, read_trajectory_file,
    read_tum_file, write_trajectory, write_tum,
};
pub use writer::{CarmenWriter, CarmenWriterConfig, follows_flaser_convention};
