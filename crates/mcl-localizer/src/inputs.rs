//! Reading the inputs of the real-data commands: logs (CARMEN or CMU, the format sniffed from the first message),
//! maps (ROS map_server YAML, or the CMU `.dat` map), reference trajectories (join files, trajectory files, TUM
//! files, or a corrected CARMEN log), frame transforms and initial-pose specifications. Every error names the file
//! and, where the readers know it, the line. Input files must be regular files (a FIFO or a device is refused
//! before it is opened), and every reader works within the input limits of [`crate::limits`] (`line_bytes`,
//! `input_bytes`, `image_pixels`, `text_bytes`).

use crate::error::{Error, Result};
use crate::limits;
use mcl_geometry::{OccupancyGrid, Pose2};
use mcl_logs::{
    CarmenConfig, CmuConfig, Log, Trajectory, first_data_line, open_input, parse_join_table_with,
    parse_trajectory_with, parse_tum_with, read_carmen_file, read_cmu_file, read_map_alignments_file_with,
};
use mcl_maps::{RosLoadOptions, UnknownFields};
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A log file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LogFormat {
    /// CARMEN text log (`FLASER`, `ROBOTLASER1`, `ODOM`, `PARAM` lines), plain or gzip.
    Carmen,
    /// CMU 16-831 log (`O` and `L` records in centimetres), plain or gzip.
    Cmu,
    /// A ROS bag: ROS 1 `.bag`, rosbag2 MCAP or SQLite, or a rosbag2 folder (`mcl_bags`).
    Bag,
}

impl LogFormat {
    /// The name used on command lines (`carmen`, `cmu`, `bag`).
    pub fn name(&self) -> &'static str {
        match self {
            LogFormat::Carmen => "carmen",
            LogFormat::Cmu => "cmu",
            LogFormat::Bag => "bag",
        }
    }
}

impl FromStr for LogFormat {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "carmen" => Ok(LogFormat::Carmen),
            "cmu" => Ok(LogFormat::Cmu),
            "bag" => Ok(LogFormat::Bag),
            other => Err(format!("unknown log format `{other}` (expected carmen, cmu or bag)")),
        }
    }
}

/// A log as CARMEN text (what `mcl convert` writes): a header, the parameters, then every event in order (scans
/// as `FLASER` where that format can hold them, else `ROBOTLASER1`).
pub fn encode_carmen(log: &Log, out: &Path) -> Result<Vec<u8>> {
    let name = out.display().to_string();
    let config = mcl_logs::CarmenWriterConfig { name, ..mcl_logs::CarmenWriterConfig::default() };
    let mut writer = mcl_logs::CarmenWriter::new(Vec::new(), config)?;
    writer.write_log(log)?;
    Ok(writer.into_inner())
}

/// The first data line of a file (neither blank nor a `#` comment), decompressed if it is gzip, with its number
/// and the number of lines read: any number of comment lines may come first, within the limits of `line_bytes` and
/// `input_bytes`.
fn first_line(path: &Path) -> Result<(Option<(usize, String)>, usize)> {
    let name = path.display().to_string();
    Ok(first_data_line(open_input(path)?, &name, &limits::input_limits()?)?)
}

/// CARMEN message names this program recognises when sniffing (the reader skips other types).
const CARMEN_MESSAGES: &[&str] = &[
    "FLASER",
    "RLASER",
    "ROBOTLASER1",
    "ROBOTLASER2",
    "RAWLASER1",
    "RAWLASER2",
    "RAWLASER3",
    "RAWLASER4",
    "ODOM",
    "PARAM",
    "SYNC",
    "TRUEPOS",
    "NEFF",
    "LASER3",
    "LASER4",
    "REMISSIONFLASER",
];

/// Tells the format of a log from its first message: `O` or `L` records are CMU, CARMEN message names are CARMEN.
/// Comment and blank lines before it are skipped, however many there are (only the `line_bytes` and `input_bytes`
/// limits bound the reading).
pub fn sniff_log_format(path: &Path) -> Result<LogFormat> {
    if mcl_bags::bag_kind(path).is_some() {
        return Ok(LogFormat::Bag);
    }
    let (found, lines) = first_line(path)?;
    let Some((line_no, t)) = found else {
        return Err(Error::input(
            path,
            format!("no log message: the file's {lines} lines are all blank or `#` comments (empty file?)"),
        ));
    };
    let first = t.split_whitespace().next().unwrap_or("");
    if first == "O" || first == "L" {
        return Ok(LogFormat::Cmu);
    }
    if CARMEN_MESSAGES.contains(&first) {
        return Ok(LogFormat::Carmen);
    }
    Err(Error::input_at(
        path,
        line_no,
        format!(
            "cannot tell the log format from `{}` (expected a CARMEN message such as FLASER or ODOM, or a CMU O/L \
             record); give --format",
            first.chars().take(40).collect::<String>()
        ),
    ))
}

/// Reads a log (format sniffed when `format` is `None`) and checks that it has laser scans. Timestamps that go
/// back are kept in file order; [`time_order_warning`] describes them.
pub fn read_log(path: &Path, format: Option<LogFormat>) -> Result<(Log, LogFormat)> {
    read_log_with(path, format, &mcl_bags::BagConfig::default())
}

/// [`read_log`], with the topics and frames of a bag (`bag`; its byte limit is the process's).
pub fn read_log_with(path: &Path, format: Option<LogFormat>, bag: &mcl_bags::BagConfig) -> Result<(Log, LogFormat)> {
    let format = match format {
        Some(f) => f,
        None => sniff_log_format(path)?,
    };
    let limits = limits::input_limits()?;
    let log = match format {
        LogFormat::Carmen => read_carmen_file(path, &CarmenConfig { limits, ..CarmenConfig::default() }),
        LogFormat::Cmu => read_cmu_file(path, &CmuConfig { limits, ..CmuConfig::default() }),
        LogFormat::Bag => {
            return finish_log(path, mcl_bags::read_bag(path, &mcl_bags::BagConfig { limits, ..bag.clone() })?, format);
        }
    }?;
    finish_log(path, log, format)
}

/// The checks and treatment every log gets after it is read: a fixed no-return value, at least one scan.
fn finish_log(path: &Path, log: Log, format: LogFormat) -> Result<(Log, LogFormat)> {
    let mut log = log;
    log.treat_fixed_no_return();
    if log.summary.n_laser == 0 {
        let skipped: Vec<String> = log.summary.skipped.iter().map(|(k, v)| format!("{v} {k}")).collect();
        return Err(Error::input(
            path,
            format!(
                "no laser scans in {} lines (skipped: {})",
                log.summary.n_lines,
                if skipped.is_empty() { "none".to_string() } else { skipped.join(", ") }
            ),
        ));
    }
    Ok((log, format))
}

/// What to tell a user about timestamps that go backwards (the readers keep the file's order, as some published
/// logs need), a line starting `warning:` or `note:`, or `None` when there is nothing worth saying:
/// - laser scans earlier than the message before them: a warning (the trajectory's times will not be in order,
///   and `mcl evaluate` pairs poses by time);
/// - an odometry clock that steps back: a note (each scan carries its own odometry pose, so the filter does not
///   depend on the order of the odometry messages);
/// - nothing for single odometry lines out of place (the corrected-pose lines of SLAM-corrected logs carry 0 or
///   leftover values), nor for steps back within the text's precision (the readers do not count them).
pub fn time_order_warning(path: &Path, log: &Log) -> Option<String> {
    let s = &log.summary;
    if let Some(first) = s.first_laser_reversal {
        return Some(format!(
            "warning: {}: {} laser scan(s) are earlier than the scan before them (first on line {}: {} after {}); \
             the scans are used in file order, so the trajectory's times are not in order",
            path.display(),
            s.n_laser_reversals,
            first.line,
            first.current,
            first.previous
        ));
    }
    let first = s.first_step_back?;
    Some(format!(
        "note: {}: the odometry clock steps back {} time(s), by at most {:.3} s (first on line {}: {} after {}); \
         the messages are used in file order: each scan carries its own odometry pose",
        path.display(),
        s.n_time_reversals - s.n_isolated_reversals,
        s.largest_step_back,
        first.line,
        first.current,
        first.previous
    ))
}

/// A warning when the log writes a fixed value for "no return" below its maximum range, which the reader then
/// reads as no return ([`Log::treat_fixed_no_return`]).
pub fn no_return_warning(path: &Path, log: &Log) -> Option<String> {
    let f = log.summary.fixed_no_return?;
    Some(format!(
        "warning: {}: {} beams ({:.1}% of the readings) read exactly {} m, the log's largest value: taken as the \
         log's code for \"no return\" and read as no return (maximum range {} m)",
        path.display(),
        f.n_beams,
        100.0 * f.share,
        f.value,
        f.value
    ))
}

/// A warning when a known start pose is not in the map's free space: outside the map, in an occupied cell, or in
/// an unknown one (a start pose in the wrong frame, or in the wrong units, usually lands there).
pub fn start_pose_warning(grid: &OccupancyGrid, pose: Pose2) -> Option<String> {
    let p = pose.position();
    let (lo, hi) = grid.geometry().world_bounds();
    let place = match grid.at_world(p).copied() {
        None => format!("outside the map (x {:.2} to {:.2} m, y {:.2} to {:.2} m)", lo.x, hi.x, lo.y, hi.y),
        Some(mcl_geometry::Occupancy::Occupied) => "in an occupied cell of the map".to_string(),
        Some(mcl_geometry::Occupancy::Unknown) => "in an unknown cell of the map".to_string(),
        Some(mcl_geometry::Occupancy::Free) => return None,
    };
    Some(format!(
        "warning: the start pose ({:.3}, {:.3}) m is {place}: is it in the map's frame and in metres? The \
         particles start around it all the same",
        pose.x, pose.y
    ))
}

/// A map read from a file.
#[derive(Clone, Debug)]
pub struct LoadedMap {
    /// The occupancy grid.
    pub grid: OccupancyGrid,
    /// The file it came from.
    pub path: PathBuf,
    /// The map's name (the file stem without `.yaml`, `.dat` or `.gz`), used to find its alignment.
    pub name: String,
    /// Warnings about the map, each a line starting `warning: FILE`: keys of the YAML that map_server does not
    /// define (ignored), and a map whose occupied cells cannot bound its free space ([`few_walls_warning`]).
    pub warnings: Vec<String>,
}

/// Checks an output path before anything is read, computed or written: its folder must exist and take a new file
/// (a probe file is created there and removed), and the path must not name one of the inputs, or the image a ROS
/// map YAML among them names (the same file once links and `..` are resolved), so that writing the output cannot
/// destroy an input and a long computation does not end in an unwritable folder. Inputs that are `None` are not
/// given.
pub fn check_output(output: &Path, inputs: &[Option<&Path>]) -> Result<()> {
    probe_folder(output)?;
    let Ok(out) = std::fs::canonicalize(output) else { return Ok(()) };
    let mut named: Vec<(PathBuf, Option<&Path>)> = Vec::new();
    for i in inputs.iter().flatten() {
        named.push((i.to_path_buf(), None));
        if let Some(image) = map_image_of(i) {
            named.push((image, Some(i)));
        }
    }
    match named.iter().find(|(i, _)| std::fs::canonicalize(i).is_ok_and(|c| c == out)) {
        Some((i, None)) => {
            Err(Error::input(output, format!("is also an input ({}): choose another output path", i.display())))
        }
        Some((i, Some(yaml))) => Err(Error::input(
            output,
            format!("is the image of the input map {} ({}): choose another output path", yaml.display(), i.display()),
        )),
        None => Ok(()),
    }
}

/// The image a ROS map YAML names, when `path` is a small regular file that parses as one.
fn map_image_of(path: &Path) -> Option<PathBuf> {
    let lower = path.extension()?.to_string_lossy().to_ascii_lowercase();
    let meta = std::fs::metadata(path).ok()?;
    if !(lower == "yaml" || lower == "yml") || !meta.is_file() || meta.len() > 1 << 20 {
        return None;
    }
    let text = std::fs::read_to_string(path).ok()?;
    mcl_maps::parse_ros_yaml(&text, path).ok().map(|m| m.image)
}

/// Whether a new file can be made in the folder of `output` (created and removed at once).
fn probe_folder(output: &Path) -> Result<()> {
    let dir = output.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(Error::input(output, format!("the folder {} does not exist", dir.display())));
    }
    let name = output.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let probe = dir.join(format!(".{name}.probe-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(Error::input(output, format!("cannot be written in {}: {e}", dir.display()))),
    }
}

/// Reads a map: a ROS map_server YAML file (`.yaml`, `.yml`) or a CMU map (`.dat`, `.dat.gz`); checks it has free
/// space. Keys of a map YAML that map_server does not define are warnings, as map_server ignores them
/// ([`LoadedMap::warnings`]); [`read_map_strict`] refuses them.
pub fn read_map(path: &Path) -> Result<LoadedMap> {
    read_map_with(path, UnknownFields::Warn)
}

/// [`read_map`], with unknown keys of a map YAML as errors (`--strict`).
pub fn read_map_strict(path: &Path) -> Result<LoadedMap> {
    read_map_with(path, UnknownFields::Error)
}

fn read_map_with(path: &Path, unknown_fields: UnknownFields) -> Result<LoadedMap> {
    let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let lower = file_name.to_ascii_lowercase();
    let limits = limits::read_limits()?;
    let (grid, mut warnings) = if lower.ends_with(".yaml") || lower.ends_with(".yml") {
        let map = mcl_maps::load_ros_map_with(path, &RosLoadOptions { limits, unknown_fields })?;
        let ignored = map
            .meta
            .warnings
            .iter()
            .map(|w| format!("warning: {w}: ignored, as map_server does (--strict refuses it)"));
        (map.grid, ignored.collect())
    } else if lower.ends_with(".dat") || lower.ends_with(".dat.gz") {
        (mcl_maps::load_cmu_map_with(path, &limits)?.grid, Vec::new())
    } else {
        return Err(Error::input(path, "unknown map format (expected a ROS map .yaml or a CMU map .dat / .dat.gz)"));
    };
    mcl_maps::require_free_space(&grid).map_err(|e| e.in_file(path))?;
    warnings.extend(few_walls_warning(&grid).map(|w| format!("warning: {}: {w}", path.display())));
    let name = ["gz", "yaml", "yml", "dat"]
        .iter()
        .fold(file_name.clone(), |n, ext| n.strip_suffix(&format!(".{ext}")).map(str::to_string).unwrap_or(n));
    Ok(LoadedMap { grid, path: path.to_path_buf(), name, warnings })
}

/// A warning when a map's occupied cells cannot bound its free space: free space is enclosed by walls, and the
/// shortest boundary of a free area `A` is that of a disc, `2√(πA)`; a map whose occupied cells, laid end to end,
/// come to less than a tenth of that has lost its walls (typically walls drawn in grey, between `free_thresh` and
/// `occupied_thresh`, read as unknown), and a range sensor has nothing to match.
pub fn few_walls_warning(grid: &OccupancyGrid) -> Option<String> {
    let res = grid.resolution();
    let free_area = grid.free_count() as f64 * res * res;
    let wall_length = grid.occupied_count() as f64 * res;
    let bound = 2.0 * (std::f64::consts::PI * free_area).sqrt();
    (wall_length < 0.1 * bound).then(|| {
        format!(
            "only {} occupied cells ({:.1} m of wall) bound {:.0} m² of free space (a boundary of at least {:.0} m \
             is expected): are the walls drawn in grey, between free_thresh and occupied_thresh? A range sensor \
             has little to match here",
            grid.occupied_count(),
            wall_length,
            free_area,
            bound
        )
    })
}

/// Reads a trajectory, a reference or an estimate. The format is taken from the first data line: a CARMEN log (its scans' poses: the
/// corrected poses of a corrected log), a join file (7 columns, or 8 with an integer first column: the corrected
/// poses), the trajectory format (4, 6 or 12 columns), or TUM (8 columns).
pub fn read_reference(path: &Path) -> Result<Trajectory> {
    let (found, _) = first_line(path)?;
    let (_, first) = found.ok_or_else(|| Error::input(path, "no data line"))?;
    let tokens: Vec<&str> = first.split_whitespace().collect();
    let name = path.display().to_string();
    if tokens[0].chars().next().is_some_and(|c| c.is_ascii_alphabetic()) {
        let (log, _) = read_log(path, None)?;
        return Ok(Trajectory::from_poses(log.scans().map(|s| (s.timestamp, s.odom_pose))));
    }
    let limits = limits::input_limits()?;
    let open = || -> Result<_> { Ok(open_input(path)?) };
    Ok(match tokens.len() {
        7 => parse_join_table_with(open()?, &name, &limits)?.corrected(),
        8 if tokens[0].parse::<u64>().is_ok() => parse_join_table_with(open()?, &name, &limits)?.corrected(),
        8 => parse_tum_with(open()?, &name, &limits)?,
        _ => parse_trajectory_with(open()?, &name, &limits)?,
    })
}

/// The bytes of a trajectory file for `path`: TUM (`timestamp tx ty tz qx qy qz qw`, what evo and most SLAM
/// evaluation tools read) when its name ends in `.tum`, the program's own format (`timestamp x y theta`, then the
/// particle count, ESS and covariance) otherwise. [`read_reference`] reads both back.
pub fn encode_trajectory(path: &Path, trajectory: &Trajectory) -> std::io::Result<Vec<u8>> {
    let mut buf = Vec::new();
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("tum")) {
        mcl_logs::write_tum(&mut buf, trajectory)?;
    } else {
        mcl_logs::write_trajectory(&mut buf, trajectory)?;
    }
    Ok(buf)
}

/// A rigid transform between frames, as given on the command line.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameSpec {
    /// No transform.
    None,
    /// Best-fit rigid alignment (evaluation only).
    BestFit,
    /// `transform:phi_deg,tx,ty`: rotation in degrees, translation in metres.
    Transform(Pose2),
    /// `map-alignment:FILE:NAME`: the line for map NAME of an `ALIGNMENT_derived.txt` file.
    MapAlignment {
        /// The alignment file.
        file: PathBuf,
        /// The map name.
        name: String,
    },
}

impl FromStr for FrameSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "none" {
            return Ok(FrameSpec::None);
        }
        if s == "best-fit" {
            return Ok(FrameSpec::BestFit);
        }
        if let Some(rest) = s.strip_prefix("transform:") {
            let v: Vec<f64> = rest
                .split(',')
                .map(|t| t.trim().parse::<f64>().map_err(|_| format!("`{t}` is not a number")))
                .collect::<Result<_, _>>()?;
            return match v.as_slice() {
                [phi, tx, ty] if v.iter().all(|x| x.is_finite()) => {
                    Ok(FrameSpec::Transform(Pose2::new(*tx, *ty, phi.to_radians())))
                }
                _ => Err(format!("`{s}`: expected transform:PHI_DEG,TX,TY (three finite numbers)")),
            };
        }
        if let Some(rest) = s.strip_prefix("map-alignment:") {
            let (file, name) =
                rest.rsplit_once(':').ok_or_else(|| format!("`{s}`: expected map-alignment:FILE:NAME"))?;
            if file.is_empty() || name.is_empty() {
                return Err(format!("`{s}`: expected map-alignment:FILE:NAME"));
            }
            return Ok(FrameSpec::MapAlignment { file: file.into(), name: name.into() });
        }
        Err(format!("`{s}`: expected none, best-fit, transform:PHI_DEG,TX,TY or map-alignment:FILE:NAME"))
    }
}

impl FrameSpec {
    /// The frames of an evaluation: `none` the same frame, `best-fit` a fitted alignment, `transform:` maps the
    /// estimate into the reference's frame, `map-alignment:` the reference into the map's (the alignment file is
    /// read).
    pub fn frames(&self) -> Result<crate::evaluate::Frames> {
        use crate::evaluate::Frames;
        Ok(match self {
            FrameSpec::None => Frames::Same,
            FrameSpec::BestFit => Frames::BestFit,
            FrameSpec::Transform(t) => Frames::EstimateToReference(*t),
            spec @ FrameSpec::MapAlignment { .. } => {
                Frames::ReferenceToEstimate(spec.resolve()?.unwrap_or(Pose2::IDENTITY))
            }
        })
    }

    /// The transform, reading the alignment file if needed; `None` for [`FrameSpec::BestFit`].
    pub fn resolve(&self) -> Result<Option<Pose2>> {
        Ok(match self {
            FrameSpec::None => Some(Pose2::IDENTITY),
            FrameSpec::BestFit => None,
            FrameSpec::Transform(t) => Some(*t),
            FrameSpec::MapAlignment { file, name } => {
                let all = read_map_alignments_file_with(file, &limits::input_limits()?)?;
                let a = all.iter().find(|a| a.is_for(name)).ok_or_else(|| {
                    let names: Vec<&str> = all.iter().map(|a| a.map.as_str()).collect();
                    Error::input(file, format!("no alignment for map `{name}` (it has {})", names.join(", ")))
                })?;
                Some(a.map_from_log())
            }
        })
    }
}

/// How the filter starts.
#[derive(Clone, Debug, PartialEq)]
pub enum InitSpec {
    /// `known:x,y,theta`: a Gaussian around a pose (metres, radians).
    Known(Pose2),
    /// `uniform`: uniform over the map's free space (global localisation).
    Uniform,
    /// `first-reference:FILE`: the earliest pose of a reference trajectory; the replay starts at its time.
    FirstReference(PathBuf),
}

impl InitSpec {
    /// Where the filter starts and the time the replay starts at: `spec` (a first reference pose mapped by
    /// `reference_frame`, the replay starting just before its time), else the parameters' `initial_pose`, else
    /// uniform.
    pub fn resolve(
        spec: Option<&InitSpec>,
        reference_frame: &FrameSpec,
        initial_pose: Option<Pose2>,
    ) -> Result<(crate::localize::Init, Option<f64>)> {
        use crate::localize::Init;
        Ok(match spec {
            Some(InitSpec::Known(p)) => (Init::Known(*p), None),
            Some(InitSpec::Uniform) => (Init::Uniform, None),
            Some(InitSpec::FirstReference(file)) => {
                let reference = read_reference(file)?;
                let frame = reference_frame
                    .resolve()?
                    .ok_or_else(|| Error::input(file, "--reference-frame cannot be best-fit"))?;
                let (t, pose) = first_pose(&reference).ok_or_else(|| Error::input(file, "no pose"))?;
                (Init::Known(frame.compose(&pose)), Some(t - 1e-6))
            }
            None => (initial_pose.map_or(Init::Uniform, Init::Known), None),
        })
    }
}

impl FromStr for InitSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "uniform" {
            return Ok(InitSpec::Uniform);
        }
        if let Some(rest) = s.strip_prefix("known:") {
            let v: Vec<f64> = rest
                .split(',')
                .map(|t| t.trim().parse::<f64>().map_err(|_| format!("`{t}` is not a number")))
                .collect::<Result<_, _>>()?;
            return match v.as_slice() {
                [x, y, _] if x.abs().max(y.abs()) > mcl_geometry::grid::MAX_COORDINATE => Err(format!(
                    "`{s}`: X and Y must lie within ±{:e} m, where maps may lie",
                    mcl_geometry::grid::MAX_COORDINATE
                )),
                [x, y, theta] if v.iter().all(|a| a.is_finite()) => Ok(InitSpec::Known(Pose2::new(*x, *y, *theta))),
                _ => Err(format!("`{s}`: expected known:X,Y,THETA (metres, radians)")),
            };
        }
        if let Some(file) = s.strip_prefix("first-reference:") {
            if file.is_empty() {
                return Err("first-reference: needs a file".into());
            }
            return Ok(InitSpec::FirstReference(file.into()));
        }
        Err(format!("`{s}`: expected known:X,Y,THETA, uniform or first-reference:FILE"))
    }
}

/// A command-line number that must be finite (a `value_parser` for clap): `nan` and `inf` are refused naming the
/// value instead of reaching the computation.
pub fn parse_finite(s: &str) -> std::result::Result<f64, String> {
    parse_number(s, |v| v.is_finite(), "a finite number")
}

/// A command-line number that must be finite and at least zero.
pub fn parse_non_negative(s: &str) -> std::result::Result<f64, String> {
    parse_number(s, |v| v.is_finite() && v >= 0.0, "a finite number ≥ 0")
}

/// A command-line number that must be finite and above zero.
pub fn parse_positive(s: &str) -> std::result::Result<f64, String> {
    parse_number(s, |v| v.is_finite() && v > 0.0, "a finite number > 0")
}

fn parse_number(s: &str, ok: impl Fn(f64) -> bool, expected: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if ok(v) => Ok(v),
        _ => Err(format!("expected {expected}, got {}", mcl_maps::spanned::shown_text(s))),
    }
}

/// The earliest pose of a trajectory.
pub fn first_pose(t: &Trajectory) -> Option<(f64, Pose2)> {
    t.points.iter().min_by(|a, b| a.timestamp.total_cmp(&b.timestamp)).map(|p| (p.timestamp, p.pose))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_and_init_specs_parse() {
        assert_eq!("none".parse::<FrameSpec>(), Ok(FrameSpec::None));
        let FrameSpec::Transform(t) = "transform:90,1,2".parse::<FrameSpec>().unwrap() else { panic!() };
        assert!((t.theta - std::f64::consts::FRAC_PI_2).abs() < 1e-12 && t.x == 1.0 && t.y == 2.0);
        assert_eq!(
            "map-alignment:a/b.txt:csail".parse::<FrameSpec>(),
            Ok(FrameSpec::MapAlignment { file: "a/b.txt".into(), name: "csail".into() })
        );
        assert!("transform:1,2".parse::<FrameSpec>().is_err());
        assert!("transform:a,b,c".parse::<FrameSpec>().is_err());
        assert!("sideways".parse::<FrameSpec>().is_err());
        assert_eq!("known:1,2,0.5".parse::<InitSpec>(), Ok(InitSpec::Known(Pose2::new(1.0, 2.0, 0.5))));
        assert_eq!("uniform".parse::<InitSpec>(), Ok(InitSpec::Uniform));
        assert!("known:1,2".parse::<InitSpec>().is_err());
        let far = "known:1e308,0,0".parse::<InitSpec>().unwrap_err();
        assert!(far.contains("within ±1e8 m"), "{far}");
        assert!("known:-1e8,1e8,0".parse::<InitSpec>().is_ok());
        assert!("first-reference:".parse::<InitSpec>().is_err());
        assert_eq!(parse_finite("-0.5"), Ok(-0.5));
        assert_eq!(parse_finite("nan"), Err("expected a finite number, got \"nan\"".into()));
        assert!(parse_finite("inf").is_err() && parse_non_negative("-1").is_err() && parse_positive("0").is_err());
        assert_eq!(parse_non_negative("0"), Ok(0.0));
    }

    #[test]
    fn a_trajectory_written_as_tum_or_natively_reads_back() {
        let dir = std::env::temp_dir().join(format!("mcl-inputs-traj-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // Whole-second timestamps: TUM must not be taken for a join file (whose first column is an integer).
        let t = Trajectory::from_poses([(100.0, Pose2::new(1.0, 2.0, 0.5)), (101.0, Pose2::new(1.5, 2.0, -3.0))]);
        for name in ["a.tum", "a.TUM", "a.traj"] {
            let path = dir.join(name);
            let bytes = encode_trajectory(&path, &t).unwrap();
            let first = String::from_utf8_lossy(&bytes).lines().nth(1).unwrap().to_string();
            assert_eq!(first.split_whitespace().count(), if name == "a.traj" { 4 } else { 8 }, "{name}: {first}");
            std::fs::write(&path, &bytes).unwrap();
            let back = read_reference(&path).unwrap();
            assert_eq!(back.points.len(), 2);
            for (a, b) in back.points.iter().zip(&t.points) {
                assert_eq!(a.timestamp, b.timestamp, "{name}");
                assert!(a.pose.distance(&b.pose) < 1e-12 && (a.pose.theta - b.pose.theta).abs() < 1e-12, "{name}");
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
