//! Localisation parameter files: YAML with the parameter names of ROS nav2_amcl where the concept is the same, so
//! a nav2 user's file works (every key is described in `docs/parameters.md`).
//!
//! Two layouts are read: a flat mapping of parameters, and nav2's nested `amcl: ros__parameters: {...}` (also
//! `/amcl`, `/ns/amcl`, and ROS 2's wildcard `/**: ros__parameters`, applied first and overridden by the amcl
//! block; other top-level nodes of a full nav2 parameter file, such as `bt_navigator`, are ignored). Errors name
//! the file, the line and the key: an unknown key is an error (with the nearest known key suggested, or the nav2
//! name of a ROS 1 amcl key), a value of the wrong type or out of range is an error naming the field. Keys of
//! nav2_amcl that only concern ROS plumbing (frame names, topics, tf, introspection) are accepted with a note and
//! have no effect; keys of nav2 features this program does not have (beam skipping) are accepted with a note when
//! they are off and refused when they are on.
//!
//! Where this program differs from nav2_amcl, on purpose:
//! - `laser_model_type: likelihood_field` combines beams by the proper product of their likelihoods (nav2 sums
//!   cubes) and uses only `z_hit` and `z_rand` (as nav2 does); they must not sum to more than one, and the rest is
//!   the probability of a max-range reading, used only when simulating.
//! - `laser_model_type: beam` needs `z_hit + z_short + z_max + z_rand = 1` (nav2 does not check; its defaults sum
//!   to 1.1).
//! - nav2 always adapts the particle count between `min_particles` and `max_particles` by KLD-sampling, with
//!   recovery when `recovery_alpha_slow` and `recovery_alpha_fast` are both positive. A file in nav2's layout (or
//!   one that bounds the count) without `algorithm` and `particles` runs exactly that
//!   ([`LocalizationParams::nav2_algorithm`]); otherwise the count of every algorithm but `kld` is `particles`, and
//!   positive recovery alphas select `algorithm: augmented` unless an algorithm is given.
//! - `update_min_d` is compared with the distance travelled since the last update (nav2 compares each of the odometry
//!   frame's |Δx| and |Δy| with it).

use crate::limits::{self, Limit};
use mcl_filter::{Algorithm, DualShare, DualWeighting, FilterParams};
use mcl_geometry::Pose2;
use mcl_geometry::grid::MAX_COORDINATE;
use mcl_maps::spanned::Spanned;
use mcl_maps::spanned::{self as yaml, Node, line_of};
use mcl_motion::{Drive, OdometryParams};
use mcl_sensors::{BeamModelParams, LikelihoodFieldParams, MixtureParams, RaycastBackend};
use serde::Serialize;
use std::fmt;
use std::path::Path;
use thiserror::Error;

/// Which laser model the filter weights particles with (nav2_amcl `laser_model_type`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LaserModelType {
    /// The likelihood field (Probabilistic Robotics §6.4; nav2's default).
    #[default]
    LikelihoodField,
    /// The beam model of the article (§2.2, Fig. 3b; Probabilistic Robotics table 6.1).
    Beam,
}

/// The feature map of the learned dual sampler. The discriminants enter sampler fingerprints: they stay as they
/// are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DualFeatures {
    /// The article's three features: centre of gravity (distance, bearing) and mean range.
    Article = 0,
    /// Centre of gravity of ranges clipped at 8 m and the median range.
    Robust = 1,
    /// The robust set plus minimum, maximum and six sector means.
    Rich = 2,
    /// Seventeen order statistics: the clipped centre of gravity, three range percentiles and twelve sector
    /// medians (`mcl_sensors::QuantileFeatures`), the features of the nearest-neighbour sampler.
    #[default]
    Quantile = 3,
}

impl DualFeatures {
    /// The name in parameter files.
    pub fn name(self) -> &'static str {
        match self {
            DualFeatures::Article => "article",
            DualFeatures::Robust => "robust",
            DualFeatures::Rich => "rich",
            DualFeatures::Quantile => "quantile",
        }
    }

    /// The sampler a file gets when it names these features and no sampler: `neighbour` for `quantile`, `pool`
    /// for the others.
    pub fn default_sampler(self) -> DualSamplerKind {
        match self {
            DualFeatures::Quantile => DualSamplerKind::Neighbour,
            _ => DualSamplerKind::Pool,
        }
    }
}

/// The learned sampler structure. The discriminants enter sampler fingerprints: they stay as they are.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DualSamplerKind {
    /// A grid over the feature values with a kd-tree over poses per cell (the article's §5).
    Grid = 0,
    /// Nearest-neighbour pools of training poses in standardised feature space.
    Pool = 1,
    /// Boxes around the poses of the nearest training scans in rank-normalised, capped feature distance,
    /// restricted to the free space (`mcl_density_tree::NeighbourSampler`), trained for the log's laser: the
    /// real-data default.
    #[default]
    Neighbour = 2,
}

impl DualSamplerKind {
    /// The name in parameter files.
    pub fn name(self) -> &'static str {
        match self {
            DualSamplerKind::Grid => "grid",
            DualSamplerKind::Pool => "pool",
            DualSamplerKind::Neighbour => "neighbour",
        }
    }

    /// The features a file gets when it names this sampler and no features: `quantile` for `neighbour`,
    /// `robust` for the others.
    pub fn default_features(self) -> DualFeatures {
        match self {
            DualSamplerKind::Neighbour => DualFeatures::Quantile,
            _ => DualFeatures::Robust,
        }
    }

    /// Whether this sampler reads `features`: the neighbour sampler reads the quantile features only, the grid
    /// and the pool sampler every other set.
    pub fn reads(self, features: DualFeatures) -> bool {
        (self == DualSamplerKind::Neighbour) == (features == DualFeatures::Quantile)
    }
}

/// Which pose of the particle set is reported as the estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimateKind {
    /// The weighted mean of the heaviest cluster (what nav2_amcl publishes).
    #[default]
    Cluster,
    /// The weighted mean of the whole set (lies between modes when the belief is multimodal).
    Mean,
}

/// Every parameter of a localisation run, with nav2_amcl's names and defaults where the concept is the same.
/// Units: metres, radians, seconds, except keys ending in `_deg`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LocalizationParams {
    /// The filter (the names of `mcl localize --help`). Default `mcl`, or `augmented` when both recovery alphas are positive.
    pub algorithm: Option<Algorithm>,
    /// Particles of every algorithm but `kld`. Default 1000.
    pub particles: usize,
    /// nav2 `min_particles`: lower bound of `kld`. Default 500.
    pub min_particles: usize,
    /// nav2 `max_particles`: upper bound of `kld`. Default 2000.
    pub max_particles: usize,
    /// nav2 `pf_err`: KLD-sampling ε. Default 0.05.
    pub pf_err: f64,
    /// nav2 `pf_z`: KLD-sampling confidence (a probability, not a quantile). Default 0.99.
    pub pf_z: f64,
    /// nav2 `recovery_alpha_slow` (Augmented MCL). Default 0 (nav2's), replaced by 0.001 for `augmented`.
    pub recovery_alpha_slow: f64,
    /// nav2 `recovery_alpha_fast` (Augmented MCL). Default 0 (nav2's), replaced by 0.1 for `augmented`.
    pub recovery_alpha_fast: f64,
    /// nav2 `resample_interval`: only 1 (resample at every update) is supported.
    pub resample_interval: usize,
    /// φ of Mixture-MCL (§4.3). Default 0.1.
    pub mixing_ratio: f64,
    /// Fraction of uniform samples of `mcl-random`. Default 0.05 (the article's 5%, §6.2).
    pub random_fraction: f64,
    /// ln of the mean-likelihood threshold of `sensor-resetting`.
    pub sensor_reset_log_threshold: f64,
    /// nav2 `alpha1`…`alpha5` and `robot_model_type`: the odometry motion model.
    pub motion: OdometryParams,
    /// nav2 `laser_model_type`.
    pub laser_model_type: LaserModelType,
    /// nav2 `z_hit`, `z_short`, `z_max`, `z_rand`, `sigma_hit` (metres) and `lambda_short` (1/m). Defaults
    /// nav2's: 0.5, 0.05, 0.05, 0.5, 0.2 and 0.1 (a 0.1 m band stands for max-range readings).
    pub mixture: MixtureParams,
    /// nav2 `laser_likelihood_max_dist`, metres. Default 2.
    pub laser_likelihood_max_dist: f64,
    /// nav2 `laser_max_range`, metres; `None` (nav2's −1) takes the log's maximum range. Default 100.
    pub laser_max_range: Option<f64>,
    /// nav2 `laser_min_range`, metres: readings at or below it count as "no return", as nav2 does; `None` (nav2's
    /// −1) keeps every reading. Default −1.
    pub laser_min_range: Option<f64>,
    /// nav2 `max_beams`: evenly spaced beams used per scan. Default 60.
    pub max_beams: usize,
    /// Ray casting of the beam model: `online`, `range_table` (every free cell and 1° bin, 2 bytes each) or
    /// `compressed_table` (the walls met along lanes of each 1° bin, a tenth of that on a building map). Default on
    /// line.
    pub beam_raycast: RaycastBackend,
    /// The laser's pose in the robot frame `[x, y, yaw]`; `None` takes it from the log (nav2 reads it from tf).
    pub laser_pose: Option<Pose2>,
    /// nav2 `update_min_d`: distance travelled before a filter update, metres. Default 0.25.
    pub update_min_d: f64,
    /// nav2 `update_min_a`: rotation before a filter update, radians. Default 0.2.
    pub update_min_a: f64,
    /// nav2 `set_initial_pose` + `initial_pose: {x, y, yaw}`: the start pose when no `--init` is given.
    pub initial_pose: Option<Pose2>,
    /// Standard deviation of the initial particles around a known pose, metres. Default 0.5 (nav2's).
    pub initial_std_xy: f64,
    /// Standard deviation of the initial heading around a known pose, degrees. Default 15 (nav2's π/12).
    pub initial_std_theta_deg: f64,
    /// The pose reported as the estimate. Default the heaviest cluster's mean.
    pub estimate: EstimateKind,
    /// Features of the learned dual sampler. Default `quantile` (with `dual_sampler: neighbour`); a file that names
    /// only `dual_sampler` gets that sampler's features ([`DualSamplerKind::default_features`]).
    pub dual_features: DualFeatures,
    /// Structure of the learned dual sampler. Default `neighbour`; a file that names only `dual_features` gets
    /// the sampler of those features ([`DualFeatures::default_sampler`]).
    pub dual_sampler: DualSamplerKind,
    /// Synthetic training scans of the learned dual sampler (the article: about a million). Default 300 000.
    pub dual_training_scans: usize,
    /// Beams of the simulated training scans and of the features of real scans. Default 60.
    pub dual_beams: usize,
    /// How dual samples are weighted (`dual_weighting: auto | balance | truncated | per-sample | constant`, with
    /// `dual_log_c` the ln c of `constant`, and of `auto` when the sampler does not know its density). Default
    /// `auto` (the balance heuristic for Mixture-MCL).
    pub dual_weighting: DualWeighting,
    /// How much of the posterior the dual samples may owe to the belief's uniform floor (`dual_share: cap-floor |
    /// joint`). Default `cap-floor`.
    pub dual_share: DualShare,
    /// KLD-sampling's bin size in x and y, metres (nav2 fixes it at 0.5). Default 0.5.
    pub kld_bin_xy: f64,
    /// KLD-sampling's bin size in heading, degrees (nav2 fixes it at 10). Default 10.
    pub kld_bin_theta_deg: f64,
    /// The dual approach of the dual and mixture algorithms (`dual_approach: 1 | 2 | 3`); `None` takes the
    /// algorithm's own (3 for `dual` and `mixture`, 2 for `dual2` and `mixture2`).
    pub dual_approach: Option<mcl_filter::DualApproach>,
    /// nav2 `random_seed`: the seed of the filter's random stream when the command line gives none (nav2's −1,
    /// a seed from the clock, is taken as "not given": runs here are always reproducible).
    pub random_seed: Option<u64>,
    /// Run nav2_amcl's algorithm when no `algorithm` is given: KLD-sampling between `min_particles` and
    /// `max_particles`, with Augmented MCL's recovery when both recovery alphas are positive. A parameter file
    /// turns it on when it is in nav2's layout (`amcl: ros__parameters`, `/**`) or gives `min_particles` or
    /// `max_particles`, and names neither `algorithm` nor `particles`. Default off.
    pub nav2_algorithm: bool,
}

impl Default for LocalizationParams {
    fn default() -> Self {
        Self {
            algorithm: None,
            particles: 1000,
            min_particles: 500,
            max_particles: 2000,
            pf_err: 0.05,
            pf_z: 0.99,
            recovery_alpha_slow: 0.0,
            recovery_alpha_fast: 0.0,
            resample_interval: 1,
            mixing_ratio: 0.1,
            random_fraction: 0.05,
            sensor_reset_log_threshold: FilterParams::default().sensor_reset_log_threshold,
            motion: OdometryParams::default(),
            laser_model_type: LaserModelType::LikelihoodField,
            mixture: MixtureParams {
                z_hit: 0.5,
                z_short: 0.05,
                z_max: 0.05,
                z_rand: 0.5,
                sigma_hit: 0.2,
                lambda_short: 0.1,
                max_range_width: 0.1,
            },
            laser_likelihood_max_dist: 2.0,
            laser_max_range: Some(100.0),
            laser_min_range: None,
            max_beams: 60,
            beam_raycast: RaycastBackend::Online,
            laser_pose: None,
            update_min_d: 0.25,
            update_min_a: 0.2,
            initial_pose: None,
            initial_std_xy: 0.5,
            initial_std_theta_deg: 15.0,
            estimate: EstimateKind::Cluster,
            dual_features: DualFeatures::Quantile,
            dual_sampler: DualSamplerKind::Neighbour,
            dual_training_scans: 300_000,
            dual_beams: 60,
            dual_weighting: DualWeighting::default(),
            dual_share: DualShare::default(),
            kld_bin_xy: 0.5,
            kld_bin_theta_deg: 10.0,
            dual_approach: None,
            random_seed: None,
            nav2_algorithm: false,
        }
    }
}

/// What was wrong with a parameter file or a parameter.
#[derive(Debug, Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum ParamsErrorKind {
    /// The file could not be read.
    #[error("cannot read the file: {0}")]
    Io(String),
    /// The file is not a regular file, or is larger than the `text_bytes` limit.
    #[error("{0}")]
    File(String),
    /// The file is not valid YAML.
    #[error("YAML syntax: {0}")]
    Syntax(String),
    /// The document (or `amcl: ros__parameters`) is not a mapping.
    #[error("{0}")]
    Layout(String),
    /// A key this program does not know.
    #[error("unknown parameter{}", .suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    UnknownKey {
        /// The nearest known key, if one is close.
        suggestion: Option<String>,
    },
    /// A parameter name of ROS 1 amcl, with the nav2 name this program reads (`None`: nav2 has no such parameter).
    #[error("{}", match .nav2 {
        Some(n) => format!("a ROS 1 amcl name: nav2, and this program, call it `{n}`"),
        None => "a ROS 1 amcl parameter that nav2 does not have (ROS 1 plumbing): remove it".to_string(),
    })]
    Ros1Name {
        /// The nav2 key.
        nav2: Option<&'static str>,
    },
    /// The same key twice.
    #[error("given twice (first on line {first})")]
    Duplicate {
        /// Line of the first occurrence.
        first: u64,
    },
    /// A value of the wrong type.
    #[error("expected {expected}, got {got}")]
    Type {
        /// What was expected.
        expected: &'static str,
        /// What was found, as written.
        got: String,
    },
    /// A value out of its range.
    #[error("{value} is out of range (expected {expected})")]
    Range {
        /// The value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A feature of nav2_amcl this program does not have was switched on.
    #[error("{0}")]
    Unsupported(String),
    /// Two parameters that do not go together.
    #[error("{0}")]
    Conflict(String),
    /// A count above its documented limit ([`crate::limits`]).
    #[error("{0}")]
    Limit(crate::limits::LimitError),
}

/// A parameter error naming the file, the line and the key where known, e.g.
/// `params.yaml:7: parameter 'z_hitt': unknown parameter (did you mean `z_hit`?)`.
#[derive(Debug, Error, Clone, PartialEq)]
pub struct ParamsError {
    /// The file (empty for parameters that did not come from a file).
    pub file: String,
    /// 1-based line of the key, when known.
    pub line: Option<u64>,
    /// The key at fault.
    pub key: Option<String>,
    /// What was wrong.
    #[source]
    pub kind: ParamsErrorKind,
}

impl fmt::Display for ParamsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.file.is_empty() {
            f.write_str("parameters")?;
        } else {
            f.write_str(&self.file)?;
        }
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": parameter '{k}'")?;
        }
        write!(f, ": {}", self.kind)
    }
}

/// A parameter file that was read: the parameters, the line of each key given, and notes about keys that have no
/// effect here.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamsFile {
    /// The parameters (defaults for keys not given).
    pub params: LocalizationParams,
    /// The file's name as given.
    pub file: String,
    /// `(key, line)` of every key read.
    pub lines: Vec<(String, u64)>,
    /// One message per key accepted without effect.
    pub notes: Vec<String>,
    /// Whether the file is in nav2's layout (`amcl: ros__parameters`, `/**: ros__parameters`, or a document of
    /// `ros__parameters`).
    pub nav2_layout: bool,
}

/// nav2_amcl keys that concern ROS plumbing only: accepted, no effect.
const PLUMBING_KEYS: &[&str] = &[
    "base_frame_id",
    "global_frame_id",
    "odom_frame_id",
    "scan_topic",
    "map_topic",
    "tf_broadcast",
    "transform_tolerance",
    "save_pose_rate",
    "use_sim_time",
    "always_reset_initial_pose",
    "first_map_only",
    "service_introspection_mode",
    "bond_heartbeat_period",
];

/// nav2_amcl's beam-skipping keys: accepted while `do_beamskip` is false.
const BEAMSKIP_KEYS: &[&str] = &["beam_skip_distance", "beam_skip_error_threshold", "beam_skip_threshold"];

/// nav2_amcl keys of features this program does not have or does differently, accepted with a note saying what
/// happens here instead (a nav2 file runs unchanged).
fn nav2_without_effect(key: &str) -> Option<&'static str> {
    Some(match key {
        "introspection_mode" => "(ROS 2 service introspection) concerns ROS only and has no effect",
        "freespace_downsampling" => {
            "has no effect: uniform poses are drawn from every free cell of the map at its own resolution"
        }
        "laser_check_interval" | "map_check_interval" => "concerns ROS only and has no effect",
        _ => return None,
    })
}

/// ROS 1 amcl's names with the nav2 key of the same parameter (`None`: no nav2 counterpart).
const ROS1_NAMES: &[(&str, Option<&str>)] = &[
    ("odom_alpha1", Some("alpha1")),
    ("odom_alpha2", Some("alpha2")),
    ("odom_alpha3", Some("alpha3")),
    ("odom_alpha4", Some("alpha4")),
    ("odom_alpha5", Some("alpha5")),
    ("odom_model_type", Some("robot_model_type")),
    ("laser_z_hit", Some("z_hit")),
    ("laser_z_short", Some("z_short")),
    ("laser_z_max", Some("z_max")),
    ("laser_z_rand", Some("z_rand")),
    ("laser_sigma_hit", Some("sigma_hit")),
    ("laser_lambda_short", Some("lambda_short")),
    ("laser_max_beams", Some("max_beams")),
    ("kld_err", Some("pf_err")),
    ("kld_z", Some("pf_z")),
    ("initial_pose_x", Some("initial_pose")),
    ("initial_pose_y", Some("initial_pose")),
    ("initial_pose_a", Some("initial_pose")),
    ("initial_cov_xx", Some("initial_std_xy")),
    ("initial_cov_yy", Some("initial_std_xy")),
    ("initial_cov_aa", Some("initial_std_theta_deg")),
    ("use_map_topic", Some("map_topic")),
    ("gui_publish_rate", None),
    ("selective_resampling", None),
    ("restore_defaults", None),
    ("receive_map_topic", None),
];

fn ros1_name(key: &str) -> Option<Option<&'static str>> {
    ROS1_NAMES.iter().find(|(k, _)| *k == key).map(|(_, n)| *n)
}

/// Whether `key` is a parameter of amcl (read here, or accepted as nav2's): what a wildcard `/**` block may set.
fn is_amcl_key(key: &str) -> bool {
    KNOWN_KEYS.contains(&key)
        || PLUMBING_KEYS.contains(&key)
        || BEAMSKIP_KEYS.contains(&key)
        || nav2_without_effect(key).is_some()
}

/// Every key this program reads (besides the plumbing and beam-skipping keys).
pub const KNOWN_KEYS: &[&str] = &[
    "algorithm",
    "particles",
    "min_particles",
    "max_particles",
    "pf_err",
    "pf_z",
    "recovery_alpha_slow",
    "recovery_alpha_fast",
    "resample_interval",
    "mixing_ratio",
    "random_fraction",
    "sensor_reset_log_threshold",
    "alpha1",
    "alpha2",
    "alpha3",
    "alpha4",
    "alpha5",
    "robot_model_type",
    "laser_model_type",
    "z_hit",
    "z_short",
    "z_max",
    "z_rand",
    "sigma_hit",
    "lambda_short",
    "laser_likelihood_max_dist",
    "laser_max_range",
    "laser_min_range",
    "max_beams",
    "beam_raycast",
    "laser_pose",
    "update_min_d",
    "update_min_a",
    "set_initial_pose",
    "initial_pose",
    "initial_std_xy",
    "initial_std_theta_deg",
    "estimate",
    "dual_features",
    "dual_sampler",
    "dual_training_scans",
    "dual_beams",
    "dual_weighting",
    "dual_log_c",
    "dual_share",
    "kld_bin_xy",
    "kld_bin_theta_deg",
    "dual_approach",
    "random_seed",
    "do_beamskip",
];

/// Levenshtein distance, for suggesting the nearest known key.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, &cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != cb)).min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

fn suggest(key: &str) -> Option<String> {
    KNOWN_KEYS
        .iter()
        .chain(PLUMBING_KEYS)
        .chain(BEAMSKIP_KEYS)
        .map(|k| (edit_distance(key, k), *k))
        .filter(|(d, k)| *d <= 2.max(k.len() / 4))
        .min()
        .map(|(_, k)| k.to_string())
}

/// Reads the typed value of one key, with errors naming the file, line and key.
struct Field<'a> {
    file: &'a str,
    key: &'a str,
    line: Option<u64>,
    node: &'a Node,
}

impl Field<'_> {
    fn err(&self, kind: ParamsErrorKind) -> ParamsError {
        ParamsError { file: self.file.to_string(), line: self.line, key: Some(self.key.to_string()), kind }
    }

    fn type_err(&self, expected: &'static str) -> ParamsError {
        self.err(ParamsErrorKind::Type { expected, got: self.node.shown() })
    }

    fn number(&self) -> Result<f64, ParamsError> {
        match self.node.as_f64() {
            Some(v) if v.is_finite() => Ok(v),
            _ => Err(self.type_err("a finite number")),
        }
    }

    fn count(&self) -> Result<usize, ParamsError> {
        self.node.as_count().ok_or_else(|| self.type_err("a non-negative integer"))
    }

    fn boolean(&self) -> Result<bool, ParamsError> {
        self.node.as_bool().ok_or_else(|| self.type_err("true or false"))
    }

    fn text(&self) -> Result<String, ParamsError> {
        match self.node {
            Node::Str(s) => Ok(s.clone()),
            _ => Err(self.type_err("a string")),
        }
    }

    fn choice<T: Copy>(&self, choices: &[(&str, T)]) -> Result<T, ParamsError> {
        let s = self.text()?;
        choices.iter().find(|(name, _)| *name == s).map(|(_, v)| *v).ok_or_else(|| {
            let names: Vec<&str> = choices.iter().map(|(n, _)| *n).collect();
            self.err(ParamsErrorKind::Range {
                value: yaml::shown_text(&s),
                expected: format!("one of {}", names.join(", ")),
            })
        })
    }

    fn pose(&self) -> Result<Pose2, ParamsError> {
        let expected = "a pose [x, y, yaw] (metres, radians) or {x, y, yaw}";
        let values: Vec<f64> = match self.node {
            Node::Seq(items) => {
                items.iter().map(|i| i.value.as_f64().filter(|v| v.is_finite())).collect::<Option<Vec<_>>>()
            }
            Node::Map(_) => {
                // nav2's `initial_pose: {x, y, z, yaw}`: z is accepted and ignored (planar).
                if let Node::Map(entries) = self.node
                    && let Some((k, _)) =
                        entries.iter().find(|(k, _)| !matches!(k.value.as_str(), "x" | "y" | "z" | "yaw"))
                {
                    return Err(ParamsError {
                        file: self.file.to_string(),
                        line: line_of(&k.referenced),
                        key: Some(format!("{}.{}", self.key, k.value)),
                        kind: ParamsErrorKind::UnknownKey { suggestion: None },
                    });
                }
                ["x", "y", "yaw"]
                    .iter()
                    .map(|k| match self.node.get(k) {
                        None => Some(0.0),
                        Some(v) => v.value.as_f64().filter(|v| v.is_finite()),
                    })
                    .collect::<Option<Vec<_>>>()
            }
            _ => None,
        }
        .ok_or_else(|| self.type_err(expected))?;
        match values.as_slice() {
            [x, y, _] if x.abs().max(y.abs()) > MAX_COORDINATE => Err(self.err(ParamsErrorKind::Range {
                value: format!("[{}, {}]", yaml::shown_number(*x), yaml::shown_number(*y)),
                expected: format!("x and y within ±{MAX_COORDINATE:e} m, where maps may lie"),
            })),
            [x, y, yaw] => Ok(Pose2::new(*x, *y, *yaw)),
            _ => Err(self.type_err(expected)),
        }
    }
}

fn layout(file: &str, line: Option<u64>, message: impl Into<String>) -> ParamsError {
    ParamsError { file: file.to_string(), line, key: None, kind: ParamsErrorKind::Layout(message.into()) }
}

/// The entries of a YAML mapping, each key with its value.
type Entries<'a> = &'a [(Spanned<String>, Spanned<Node>)];

/// Where a block of parameters came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Block {
    /// The document itself (the flat layout).
    Flat,
    /// ROS 2's wildcard `/**: ros__parameters:` (or `/**/amcl`), which applies to every node: keys that are not
    /// amcl's belong to other nodes and are ignored with a note.
    Wildcard,
    /// `amcl: ros__parameters:` (or `/amcl`, `/NAMESPACE/amcl`), or a document of `ros__parameters` alone.
    Node,
}

/// Whether a top-level key of a ROS 2 parameter file names the amcl node (`amcl`, `/amcl`, `/ns/amcl`, `/**/amcl`).
fn names_amcl_node(key: &str) -> bool {
    key == "amcl" || key.ends_with("/amcl")
}

/// The blocks that hold the parameters, in the order they apply: the document itself (flat layout), or nav2's
/// layout, where the wildcard `/**: ros__parameters` comes first and the amcl node's `ros__parameters`
/// (`amcl`, `/amcl`, a namespaced `/ns/amcl`) after it and overrides it, as ROS 2 applies them. Other nodes'
/// blocks of a full nav2 file (`bt_navigator`, ...) are skipped.
fn parameter_blocks<'a>(file: &str, root: &'a Spanned<Node>) -> Result<Vec<(Block, Entries<'a>)>, ParamsError> {
    let Node::Map(entries) = &root.value else {
        return Err(layout(
            file,
            line_of(&root.referenced),
            format!("expected a mapping of parameters, got {}", root.value.kind()),
        ));
    };
    let nested = |node: &'a Spanned<Node>, path: &str| -> Result<Entries<'a>, ParamsError> {
        match node.value.get("ros__parameters") {
            Some(inner) => match &inner.value {
                Node::Map(e) => Ok(e.as_slice()),
                Node::Null => Ok(&[]),
                other => Err(layout(
                    file,
                    line_of(&inner.referenced),
                    format!("{path}.ros__parameters must be a mapping, got {}", other.kind()),
                )),
            },
            None => Err(layout(
                file,
                line_of(&node.referenced),
                format!("{path} must hold `ros__parameters` (nav2 layout)"),
            )),
        }
    };
    if root.value.get("ros__parameters").is_some() {
        return Ok(vec![(Block::Node, nested(root, "the document")?)]);
    }
    let wildcard: Vec<_> = entries.iter().filter(|(k, _)| k.value == "/**").collect();
    let nodes: Vec<_> = entries.iter().filter(|(k, _)| names_amcl_node(&k.value)).collect();
    if wildcard.is_empty() && nodes.is_empty() {
        return Ok(vec![(Block::Flat, entries.as_slice())]);
    }
    if let [_, (second, _), ..] = nodes.as_slice() {
        return Err(layout(
            file,
            line_of(&second.referenced),
            format!(
                "a second amcl node block `{}` (the first is `{}`): give one",
                yaml::shown_text(&second.value),
                yaml::shown_text(&nodes[0].0.value)
            ),
        ));
    }
    let mut blocks = Vec::new();
    for (key, node) in wildcard {
        blocks.push((Block::Wildcard, nested(node, &key.value)?));
    }
    for (key, node) in nodes {
        blocks.push((Block::Node, nested(node, &key.value)?));
    }
    Ok(blocks)
}

impl LocalizationParams {
    /// Parses parameter-file text; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<ParamsFile, ParamsError> {
        let root = yaml::parse(text).map_err(|(line, message)| ParamsError {
            file: file.to_string(),
            line,
            // The parser reports a refused value (`.nan`, `1e400`) by position; the key on that line names it.
            key: line.and_then(|l| yaml::key_on_line(text, l)).map(str::to_string),
            kind: ParamsErrorKind::Syntax(message),
        })?;
        let blocks = parameter_blocks(file, &root)?;
        let mut out = ParamsFile { file: file.to_string(), ..Default::default() };
        out.nav2_layout = blocks.iter().any(|(b, _)| *b != Block::Flat);
        let p = &mut out.params;
        let mut set_initial_pose: Option<(bool, Option<u64>)> = None;
        let mut initial_pose: Option<Pose2> = None;
        let mut beamskip_on = false;
        let mut beamskip_keys = Vec::new();
        let (mut dual_features, mut dual_sampler) = (None, None);
        let (mut log_c, mut weighting) = (None, None);
        let mut seen: Vec<(String, u64, Block)> = Vec::new();
        let entries = blocks.iter().flat_map(|(b, e)| e.iter().map(move |entry| (*b, entry)));
        for (block, (key, value)) in entries {
            let line = line_of(&key.referenced);
            let k = key.value.as_str();
            let at = line.unwrap_or(0);
            if block == Block::Wildcard && !is_amcl_key(k) {
                out.notes.push(format!("{file}:{at}: `{k}` under `/**` is not an amcl parameter: ignored"));
                continue;
            }
            match seen.iter().position(|(name, _, _)| name == k) {
                // The node's block overrides the wildcard's, as in ROS 2.
                Some(i) if seen[i].2 == Block::Wildcard && block == Block::Node => {
                    seen.remove(i);
                }
                Some(i) => {
                    return Err(ParamsError {
                        file: file.to_string(),
                        line,
                        key: Some(k.to_string()),
                        kind: ParamsErrorKind::Duplicate { first: seen[i].1 },
                    });
                }
                None => {}
            }
            seen.push((k.to_string(), at, block));
            let f = Field { file, key: k, line, node: &value.value };
            match k {
                "algorithm" => {
                    let s = f.text()?;
                    p.algorithm = Some(s.parse::<Algorithm>().map_err(|e| {
                        f.err(ParamsErrorKind::Range { value: yaml::shown_text(&s), expected: e.to_string() })
                    })?);
                }
                "particles" => p.particles = f.count()?,
                "min_particles" => p.min_particles = f.count()?,
                "max_particles" => p.max_particles = f.count()?,
                "pf_err" => p.pf_err = f.number()?,
                "pf_z" => p.pf_z = f.number()?,
                "recovery_alpha_slow" => p.recovery_alpha_slow = f.number()?,
                "recovery_alpha_fast" => p.recovery_alpha_fast = f.number()?,
                "resample_interval" => p.resample_interval = f.count()?,
                "mixing_ratio" => p.mixing_ratio = f.number()?,
                "random_fraction" => p.random_fraction = f.number()?,
                "sensor_reset_log_threshold" => p.sensor_reset_log_threshold = f.number()?,
                "alpha1" => p.motion.alpha1 = f.number()?,
                "alpha2" => p.motion.alpha2 = f.number()?,
                "alpha3" => p.motion.alpha3 = f.number()?,
                "alpha4" => p.motion.alpha4 = f.number()?,
                "alpha5" => p.motion.alpha5 = f.number()?,
                "robot_model_type" => {
                    p.motion.drive = f.choice(&[
                        ("nav2_amcl::DifferentialMotionModel", Drive::Differential),
                        ("nav2_amcl::OmniMotionModel", Drive::Omni),
                        ("differential", Drive::Differential),
                        ("omnidirectional", Drive::Omni),
                        ("omni", Drive::Omni),
                    ])?
                }
                "laser_model_type" => {
                    p.laser_model_type = f
                        .choice(&[
                            ("likelihood_field", LaserModelType::LikelihoodField),
                            ("beam", LaserModelType::Beam),
                        ])
                        .map_err(|e| match f.node.as_text().as_deref() {
                            Some("likelihood_field_prob") => f.err(ParamsErrorKind::Unsupported(
                                "likelihood_field_prob (beam skipping) is not implemented; use likelihood_field".into(),
                            )),
                            _ => e,
                        })?
                }
                "z_hit" => p.mixture.z_hit = f.number()?,
                "z_short" => p.mixture.z_short = f.number()?,
                "z_max" => p.mixture.z_max = f.number()?,
                "z_rand" => p.mixture.z_rand = f.number()?,
                "sigma_hit" => p.mixture.sigma_hit = f.number()?,
                "lambda_short" => p.mixture.lambda_short = f.number()?,
                "laser_likelihood_max_dist" => p.laser_likelihood_max_dist = f.number()?,
                "laser_max_range" => {
                    let v = f.number()?;
                    p.laser_max_range = if v < 0.0 { None } else { Some(v) };
                }
                "laser_min_range" => {
                    let v = f.number()?;
                    p.laser_min_range = if v < 0.0 { None } else { Some(v) };
                }
                "max_beams" => p.max_beams = f.count()?,
                "beam_raycast" => {
                    p.beam_raycast = f.choice(&[
                        ("online", RaycastBackend::Online),
                        ("range_table", RaycastBackend::RangeTable { angle_bins: 360 }),
                        ("compressed_table", RaycastBackend::CompressedTable { angle_bins: 360 }),
                    ])?
                }
                "laser_pose" => p.laser_pose = Some(f.pose()?),
                "update_min_d" => p.update_min_d = f.number()?,
                "update_min_a" => p.update_min_a = f.number()?,
                "set_initial_pose" => set_initial_pose = Some((f.boolean()?, line)),
                "initial_pose" => initial_pose = Some(f.pose()?),
                "initial_std_xy" => p.initial_std_xy = f.number()?,
                "initial_std_theta_deg" => p.initial_std_theta_deg = f.number()?,
                "estimate" => {
                    p.estimate = f.choice(&[("cluster", EstimateKind::Cluster), ("mean", EstimateKind::Mean)])?
                }
                "dual_features" => {
                    dual_features = Some(f.choice(&[
                        ("quantile", DualFeatures::Quantile),
                        ("article", DualFeatures::Article),
                        ("robust", DualFeatures::Robust),
                        ("rich", DualFeatures::Rich),
                    ])?)
                }
                "dual_sampler" => {
                    dual_sampler = Some(f.choice(&[
                        ("neighbour", DualSamplerKind::Neighbour),
                        ("grid", DualSamplerKind::Grid),
                        ("pool", DualSamplerKind::Pool),
                    ])?)
                }
                "dual_training_scans" => p.dual_training_scans = f.count()?,
                "dual_beams" => p.dual_beams = f.count()?,
                "do_beamskip" => {
                    beamskip_on = f.boolean()?;
                    if beamskip_on {
                        return Err(f.err(ParamsErrorKind::Unsupported(
                            "beam skipping is not implemented; set do_beamskip: false".into(),
                        )));
                    }
                }
                "random_seed" => {
                    let v = f.number()?;
                    if v.fract() != 0.0 || v < -1.0 || v > u64::MAX as f64 {
                        return Err(f.err(ParamsErrorKind::Range {
                            value: yaml::shown_number(v),
                            expected: "an integer >= 0, or -1 (nav2: a seed from the clock)".into(),
                        }));
                    }
                    if v < 0.0 {
                        out.notes.push(format!(
                            "{file}:{at}: `random_seed: -1` seeds nav2 from the clock; runs here are reproducible \
                             and take the seed of --seed"
                        ));
                    } else {
                        p.random_seed = Some(v as u64);
                    }
                }
                "dual_weighting" => {
                    weighting = Some(f.choice(&[
                        ("auto", "auto"),
                        ("balance", "balance"),
                        ("truncated", "truncated"),
                        ("per-sample", "per-sample"),
                        ("constant", "constant"),
                    ])?)
                }
                "dual_log_c" => log_c = Some((f.number()?, line)),
                "kld_bin_xy" => p.kld_bin_xy = f.number()?,
                "kld_bin_theta_deg" => p.kld_bin_theta_deg = f.number()?,
                "dual_approach" => {
                    use mcl_filter::DualApproach as A;
                    p.dual_approach = Some(match f.count() {
                        Ok(1) => A::One,
                        Ok(2) => A::Two,
                        Ok(3) => A::Three,
                        _ => {
                            return Err(f.err(ParamsErrorKind::Range {
                                value: f.node.shown(),
                                expected: "1, 2 or 3 (the article's approaches, §4.2)".into(),
                            }));
                        }
                    })
                }
                "dual_share" => {
                    p.dual_share = f.choice(&[("cap-floor", DualShare::CapFloor), ("joint", DualShare::Joint)])?
                }
                k if PLUMBING_KEYS.contains(&k) => {
                    out.notes.push(format!("{file}:{at}: `{k}` concerns ROS only and has no effect"))
                }
                k if BEAMSKIP_KEYS.contains(&k) => beamskip_keys.push((k.to_string(), line)),
                k => {
                    if let Some(why) = nav2_without_effect(k) {
                        out.notes.push(format!("{file}:{at}: `{k}` {why}"));
                        continue;
                    }
                    let kind = match ros1_name(k) {
                        Some(nav2) => ParamsErrorKind::Ros1Name { nav2 },
                        None => ParamsErrorKind::UnknownKey { suggestion: suggest(k) },
                    };
                    return Err(ParamsError { file: file.to_string(), line, key: Some(k.to_string()), kind });
                }
            }
        }
        out.lines = seen.into_iter().map(|(k, line, _)| (k, line)).collect();
        let p = &mut out.params;
        p.dual_weighting = match (weighting, log_c) {
            (None | Some("auto"), c) => DualWeighting::Auto { log_c: c.map_or(0.0, |c| c.0) },
            (Some("constant"), c) => DualWeighting::Constant { log_c: c.map_or(0.0, |c| c.0) },
            (Some(w), Some((_, line))) => {
                return Err(ParamsError {
                    file: file.to_string(),
                    line,
                    key: Some("dual_log_c".into()),
                    kind: ParamsErrorKind::Conflict(format!(
                        "`dual_log_c` applies to `dual_weighting: constant` or `auto`, not `{w}`"
                    )),
                });
            }
            (Some("balance"), None) => DualWeighting::Balance,
            (Some("truncated"), None) => DualWeighting::Truncated,
            (Some(_), None) => DualWeighting::PerSample,
        };
        // nav2's algorithm for a nav2 file, or a file that bounds the particle count, unless it names one.
        let given = |key: &str| out.lines.iter().any(|(k, _)| k == key);
        p.nav2_algorithm = !given("algorithm")
            && !given("particles")
            && (out.nav2_layout || given("min_particles") || given("max_particles"));
        if !beamskip_on {
            for (k, line) in beamskip_keys {
                out.notes.push(format!("{file}:{}: `{k}` has no effect (beam skipping is off)", line.unwrap_or(0)));
            }
        }
        match (set_initial_pose, initial_pose) {
            (Some((true, _)), Some(pose)) => out.params.initial_pose = Some(pose),
            (Some((true, line)), None) => {
                return Err(ParamsError {
                    file: file.to_string(),
                    line,
                    key: Some("set_initial_pose".into()),
                    kind: ParamsErrorKind::Range {
                        value: "true".into(),
                        expected: "`initial_pose` to be given as well".into(),
                    },
                });
            }
            _ => {}
        }
        // One of the two dual-sampler keys picks the other's default; both given must go together (validate).
        let p = &mut out.params;
        match (dual_sampler, dual_features) {
            (Some(s), Some(f)) => (p.dual_sampler, p.dual_features) = (s, f),
            (Some(s), None) => (p.dual_sampler, p.dual_features) = (s, s.default_features()),
            (None, Some(f)) => (p.dual_sampler, p.dual_features) = (f.default_sampler(), f),
            (None, None) => {}
        }
        out.params.validate().map_err(|e| out.locate(e))?;
        Ok(out)
    }

    /// Reads and parses a parameter file: a regular file (a FIFO or a device is refused before it is opened) of at
    /// most the `text_bytes` limit of [`crate::limits`].
    pub fn read_file(path: &Path) -> Result<ParamsFile, ParamsError> {
        let file = path.display().to_string();
        let error = |kind| ParamsError { file: file.clone(), line: None, key: None, kind };
        let max = crate::limits::current().map_err(|e| error(ParamsErrorKind::Limit(e)))?.max(Limit::TextBytes);
        let bytes = mcl_maps::read_limited(path, max, Limit::TextBytes.name()).map_err(|e| {
            // The reader's message starts with the file, which this error shows itself.
            let shown = e.to_string();
            let message = shown.strip_prefix(&format!("{file}: ")).unwrap_or(&shown).to_string();
            match e {
                mcl_maps::MapError::Io { source, .. } => error(ParamsErrorKind::Io(source.to_string())),
                mcl_maps::MapError::TooLarge { .. } => {
                    error(ParamsErrorKind::File(format!("{message} {}", crate::limits::raise_hint(Limit::TextBytes))))
                }
                _ => error(ParamsErrorKind::File(message)),
            }
        })?;
        let text = String::from_utf8(bytes)
            .map_err(|_| error(ParamsErrorKind::Io("stream did not contain valid UTF-8".into())))?;
        Self::parse(&text, &file)
    }

    /// The algorithm to run: the one given, else `augmented` when both recovery alphas are positive (nav2's
    /// recovery), else `mcl`.
    pub fn resolved_algorithm(&self) -> Algorithm {
        let recovery = self.recovery_alpha_slow > 0.0 && self.recovery_alpha_fast > 0.0;
        match self.algorithm {
            Some(a) => a,
            None if recovery => Algorithm::Augmented,
            None if self.nav2_algorithm => Algorithm::Kld,
            None => Algorithm::Mcl,
        }
    }

    /// Whether the run adapts its particle count by KLD-sampling between `min_particles` and `max_particles`:
    /// `algorithm: kld`, or nav2's algorithm ([`LocalizationParams::nav2_algorithm`], with or without recovery).
    pub fn kld_sampling(&self) -> bool {
        self.resolved_algorithm() == Algorithm::Kld || (self.algorithm.is_none() && self.nav2_algorithm)
    }

    /// What runs, in words: the algorithm and its particle count or bounds, e.g. `augmented with KLD-sampling
    /// (nav2's algorithm), 500 to 2000 particles`.
    pub fn algorithm_description(&self) -> String {
        let algorithm = self.resolved_algorithm();
        let nav2 = if self.algorithm.is_none() && self.nav2_algorithm { " (nav2's algorithm)" } else { "" };
        match (self.kld_sampling(), algorithm) {
            (true, Algorithm::Kld) => {
                format!("kld{nav2}, {} to {} particles", self.min_particles, self.max_particles)
            }
            (true, a) => {
                format!("{a} with KLD-sampling{nav2}, {} to {} particles", self.min_particles, self.max_particles)
            }
            (false, a) => format!("{a}, {} particles", self.particles),
        }
    }

    /// Checks every field that does not depend on the map or the log, and the counts against the process's
    /// [`crate::limits`]; errors name the field (no file or line: [`ParamsFile`] adds them for parameters read from
    /// a file).
    pub fn validate(&self) -> Result<(), ParamsError> {
        let range = |key: &str, value: f64, expected: &str| ParamsError {
            file: String::new(),
            line: None,
            key: Some(key.to_string()),
            kind: ParamsErrorKind::Range { value: yaml::shown_number(value), expected: expected.to_string() },
        };
        let unit = |v: f64| v.is_finite() && (0.0..=1.0).contains(&v);
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if self.particles == 0 {
            return Err(range("particles", 0.0, ">= 1"));
        }
        if self.min_particles == 0 {
            return Err(range("min_particles", 0.0, ">= 1"));
        }
        if self.max_particles < self.min_particles {
            return Err(range("max_particles", self.max_particles as f64, ">= min_particles"));
        }
        if !positive(self.pf_err) {
            return Err(range("pf_err", self.pf_err, "> 0"));
        }
        if !(self.pf_z > 0.0 && self.pf_z < 1.0) {
            return Err(range("pf_z", self.pf_z, "a confidence in (0, 1)"));
        }
        for (k, v) in
            [("recovery_alpha_slow", self.recovery_alpha_slow), ("recovery_alpha_fast", self.recovery_alpha_fast)]
        {
            if !unit(v) {
                return Err(range(k, v, "in [0, 1]"));
            }
        }
        if self.resample_interval != 1 {
            return Err(ParamsError {
                kind: ParamsErrorKind::Unsupported(format!(
                    "resample_interval = {}: only 1 (resample at every update) is supported",
                    self.resample_interval
                )),
                ..range("resample_interval", 0.0, "")
            });
        }
        if !unit(self.mixing_ratio) {
            return Err(range("mixing_ratio", self.mixing_ratio, "in [0, 1]"));
        }
        if !unit(self.random_fraction) {
            return Err(range("random_fraction", self.random_fraction, "in [0, 1]"));
        }
        for (k, v) in [
            ("alpha1", self.motion.alpha1),
            ("alpha2", self.motion.alpha2),
            ("alpha3", self.motion.alpha3),
            ("alpha4", self.motion.alpha4),
            ("alpha5", self.motion.alpha5),
        ] {
            if !non_negative(v) {
                return Err(range(k, v, ">= 0"));
            }
        }
        for (k, v) in [
            ("z_hit", self.mixture.z_hit),
            ("z_short", self.mixture.z_short),
            ("z_max", self.mixture.z_max),
            ("z_rand", self.mixture.z_rand),
        ] {
            if !unit(v) {
                return Err(range(k, v, "in [0, 1]"));
            }
        }
        match self.laser_model_type {
            LaserModelType::LikelihoodField => {
                let s = self.mixture.z_hit + self.mixture.z_rand;
                if s > 1.0 + 1e-6 || s <= 0.0 {
                    return Err(range(
                        "z_hit",
                        self.mixture.z_hit,
                        "z_hit + z_rand in (0, 1] for the likelihood field (the rest is the max-range probability)",
                    ));
                }
            }
            LaserModelType::Beam => {
                let s = self.mixture.z_hit + self.mixture.z_short + self.mixture.z_max + self.mixture.z_rand;
                if (s - 1.0).abs() > 1e-6 {
                    return Err(range(
                        "z_hit",
                        self.mixture.z_hit,
                        &format!("z_hit + z_short + z_max + z_rand = 1 for the beam model (they sum to {s})"),
                    ));
                }
            }
        }
        if !positive(self.mixture.sigma_hit) {
            return Err(range("sigma_hit", self.mixture.sigma_hit, "> 0"));
        }
        if !positive(self.mixture.lambda_short) {
            return Err(range("lambda_short", self.mixture.lambda_short, "> 0"));
        }
        if !positive(self.laser_likelihood_max_dist) {
            return Err(range("laser_likelihood_max_dist", self.laser_likelihood_max_dist, "> 0"));
        }
        if let Some(r) = self.laser_max_range
            && !positive(r)
        {
            return Err(range("laser_max_range", r, "> 0, or -1 for the log's maximum range"));
        }
        if let (Some(lo), hi) = (self.laser_min_range, self.laser_max_range)
            && hi.is_some_and(|hi| lo >= hi)
        {
            return Err(range("laser_min_range", lo, "< laser_max_range"));
        }
        if self.max_beams == 0 {
            return Err(range("max_beams", 0.0, ">= 1"));
        }
        if let Some(p) = self.laser_pose
            && !p.is_finite()
        {
            return Err(range("laser_pose", f64::NAN, "finite"));
        }
        if !non_negative(self.update_min_d) {
            return Err(range("update_min_d", self.update_min_d, ">= 0"));
        }
        if !non_negative(self.update_min_a) {
            return Err(range("update_min_a", self.update_min_a, ">= 0"));
        }
        if !positive(self.initial_std_xy) {
            return Err(range("initial_std_xy", self.initial_std_xy, "> 0"));
        }
        if !positive(self.initial_std_theta_deg) {
            return Err(range("initial_std_theta_deg", self.initial_std_theta_deg, "> 0"));
        }
        if self.dual_training_scans == 0 {
            return Err(range("dual_training_scans", 0.0, ">= 1"));
        }
        if self.dual_beams < 2 {
            return Err(range("dual_beams", self.dual_beams as f64, ">= 2"));
        }
        if !self.dual_sampler.reads(self.dual_features) {
            let (sampler, features) = (self.dual_sampler.name(), self.dual_features.name());
            let advice = if self.dual_sampler == DualSamplerKind::Neighbour {
                format!(
                    "`dual_sampler: neighbour` reads the quantile features; use `dual_features: quantile`, or \
                     `dual_sampler: grid` or `pool` with the {features} features"
                )
            } else {
                format!(
                    "the quantile features are the neighbour sampler's; use `dual_sampler: neighbour`, or \
                     `dual_features: article`, `robust` or `rich` with the {sampler} sampler"
                )
            };
            return Err(ParamsError {
                file: String::new(),
                line: None,
                key: Some("dual_features".into()),
                kind: ParamsErrorKind::Conflict(format!(
                    "`dual_features: {features}` does not go with `dual_sampler: {sampler}`: {advice}"
                )),
            });
        }
        // Counts above their limits, before anything is sized by them.
        for (key, limit, value) in [
            ("particles", Limit::Particles, self.particles),
            ("max_particles", Limit::Particles, self.max_particles),
            ("dual_training_scans", Limit::TrainingScans, self.dual_training_scans),
            ("dual_beams", Limit::Beams, self.dual_beams),
        ] {
            limits::check(limit, "", value)
                .map_err(|e| ParamsError { kind: ParamsErrorKind::Limit(e), ..range(key, value as f64, "") })?;
        }
        // Combinations the filter checks (e.g. Augmented MCL's 0 < α_slow < α_fast).
        self.filter_params().validate().map_err(|e| match e {
            mcl_filter::ParamsError::Field { field, value, expected } => range(field, value, expected),
            other => ParamsError {
                file: String::new(),
                line: None,
                key: Some("algorithm".into()),
                kind: ParamsErrorKind::Range {
                    value: self.resolved_algorithm().to_string(),
                    expected: other.to_string(),
                },
            },
        })?;
        self.motion.validate().map_err(|e| range(e.field(), f64::NAN, "finite and >= 0"))?;
        Ok(())
    }

    /// The filter's parameters: the resolved algorithm and counts; Augmented MCL without recovery alphas gets
    /// 0.001 and 0.1 (Probabilistic Robotics' example values).
    pub fn filter_params(&self) -> FilterParams {
        let algorithm = self.resolved_algorithm();
        let (slow, fast) = if algorithm == Algorithm::Augmented
            && self.recovery_alpha_slow == 0.0
            && self.recovery_alpha_fast == 0.0
        {
            (0.001, 0.1)
        } else {
            (self.recovery_alpha_slow, self.recovery_alpha_fast)
        };
        FilterParams {
            algorithm,
            particles: self.particles,
            mixing_ratio: self.mixing_ratio,
            random_fraction: self.random_fraction,
            recovery_alpha_slow: slow,
            recovery_alpha_fast: fast,
            sensor_reset_log_threshold: self.sensor_reset_log_threshold,
            min_particles: self.min_particles,
            max_particles: self.max_particles,
            pf_err: self.pf_err,
            pf_z: self.pf_z,
            kld: self.kld_sampling(),
            dual_weighting: self.dual_weighting,
            dual_share: self.dual_share,
            kld_bin_xy: self.kld_bin_xy,
            kld_bin_theta_deg: self.kld_bin_theta_deg,
            dual_approach: self.dual_approach,
            ..FilterParams::default()
        }
    }

    /// The laser's maximum range for a log whose scans report `log_max_range`.
    pub fn max_range_for(&self, log_max_range: f64) -> f64 {
        self.laser_max_range.unwrap_or(log_max_range)
    }

    /// The likelihood-field parameters (z_max = 1 − z_hit − z_rand, see the module documentation).
    pub fn likelihood_field(&self, log_max_range: f64) -> LikelihoodFieldParams {
        LikelihoodFieldParams {
            z_hit: self.mixture.z_hit,
            z_rand: self.mixture.z_rand,
            z_max: (1.0 - self.mixture.z_hit - self.mixture.z_rand).max(0.0),
            sigma_hit: self.mixture.sigma_hit,
            laser_likelihood_max_dist: self.laser_likelihood_max_dist,
            laser_max_range: self.max_range_for(log_max_range),
            max_beams: self.max_beams,
        }
    }

    /// The beam-model parameters.
    pub fn beam(&self, log_max_range: f64) -> BeamModelParams {
        BeamModelParams {
            mixture: self.mixture,
            laser_max_range: self.max_range_for(log_max_range),
            max_beams: self.max_beams,
            backend: self.beam_raycast,
            ..BeamModelParams::default()
        }
    }
}

impl ParamsFile {
    /// A note when the file bounds the particle count (`min_particles`, `max_particles`) but `params` (the file's,
    /// after the command line's changes) run a fixed count, so that the bounds do not go unused silently.
    pub fn unused_bounds_note(&self, params: &LocalizationParams) -> Option<String> {
        let given: Vec<&(String, u64)> =
            self.lines.iter().filter(|(k, _)| k == "min_particles" || k == "max_particles").collect();
        if given.is_empty() || params.kld_sampling() {
            return None;
        }
        let keys: Vec<String> = given.iter().map(|(k, l)| format!("`{k}` (line {l})")).collect();
        Some(format!(
            "{}: {} have no effect: {} runs a fixed count of {} particles (`particles`); KLD-sampling uses them \
             (`algorithm: kld`, or no `algorithm` and no `particles` for nav2's algorithm)",
            self.file,
            keys.join(" and "),
            params.resolved_algorithm(),
            params.particles
        ))
    }

    /// Adds the file name and the key's line to an error of [`LocalizationParams::validate`].
    pub fn locate(&self, mut e: ParamsError) -> ParamsError {
        if e.file.is_empty() {
            e.file = self.file.clone();
        }
        if e.line.is_none()
            && let Some(k) = &e.key
        {
            e.line = self.lines.iter().find(|(name, _)| name == k).map(|(_, l)| *l).filter(|&l| l > 0);
        }
        e
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> ParamsError {
        LocalizationParams::parse(text, "p.yaml").unwrap_err()
    }

    #[test]
    fn flat_and_nested_layouts_give_the_same_parameters() {
        let flat = LocalizationParams::parse(
            "alpha1: 0.1\nmax_beams: 30\nlaser_model_type: beam\nz_hit: 0.8\nz_short: 0.1\nz_max: 0.05\nz_rand: 0.05\n",
            "f",
        )
        .unwrap();
        let nested = LocalizationParams::parse(
            "amcl:\n  ros__parameters:\n    alpha1: 0.1\n    max_beams: 30\n    laser_model_type: \"beam\"\n    z_hit: 0.8\n    z_short: 0.1\n    z_max: 0.05\n    z_rand: 0.05\nbt_navigator:\n  ros__parameters:\n    whatever: 1\n",
            "n",
        )
        .unwrap();
        // The nav2 layout runs nav2's algorithm; everything else is the same.
        assert!(nested.nav2_layout && nested.params.nav2_algorithm && !flat.params.nav2_algorithm);
        assert_eq!(flat.params, LocalizationParams { nav2_algorithm: false, ..nested.params.clone() });
        assert_eq!(flat.params.motion.alpha1, 0.1);
        assert_eq!(flat.params.max_beams, 30);
        assert_eq!(flat.params.laser_model_type, LaserModelType::Beam);
        assert_eq!(nested.lines.iter().find(|(k, _)| k == "max_beams").map(|(_, l)| *l), Some(4));
    }

    #[test]
    fn unknown_keys_name_the_line_and_suggest() {
        let e = err("alpha1: 0.2\nz_hitt: 0.5\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(2), Some("z_hitt")));
        assert_eq!(e.to_string(), "p.yaml:2: parameter 'z_hitt': unknown parameter (did you mean `z_hit`?)");
        let e = err("amcl:\n  ros__parameters:\n    frobnicate: 3\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(3), Some("frobnicate")));
        assert!(matches!(e.kind, ParamsErrorKind::UnknownKey { suggestion: None }));
    }

    #[test]
    fn out_of_range_and_wrong_types_name_the_field() {
        let e = err("x: 1\nsigma_hit: -0.2\n");
        assert_eq!(e.key.as_deref(), Some("x"));
        let e = err("sigma_hit: -0.2\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(1), Some("sigma_hit")));
        let e = err("alpha3: 0.1\nmax_beams: many\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(2), Some("max_beams")));
        assert!(matches!(e.kind, ParamsErrorKind::Type { .. }));
        let e = err("laser_model_type: beam\n");
        assert_eq!(e.key.as_deref(), Some("z_hit"), "nav2's weights sum to 1.1: {e}");
        let e = err("particles: 0\n");
        assert_eq!(e.key.as_deref(), Some("particles"));
        let e = err("mixing_ratio: 1.5\n");
        assert_eq!(e.key.as_deref(), Some("mixing_ratio"));
        let e = err("algorithm: augmented\nrecovery_alpha_slow: 0.5\nrecovery_alpha_fast: 0.1\n");
        assert_eq!(e.key.as_deref(), Some("algorithm"), "{e}");
        let e = err("pf_z: 2.33\n");
        assert_eq!(e.key.as_deref(), Some("pf_z"));
        let e = err("alpha1: 0.1\nalpha1: 0.2\n");
        assert_eq!(e.line, Some(2), "{e}");
        assert!(
            e.to_string().contains("alpha1") && e.to_string().to_lowercase().contains("duplicate")
                || matches!(e.kind, ParamsErrorKind::Duplicate { first: 1 }),
            "{e}"
        );
        let e = err("do_beamskip: true\n");
        assert!(matches!(e.kind, ParamsErrorKind::Unsupported(_)));
        let e = err("a: [1\n");
        assert!(matches!(e.kind, ParamsErrorKind::Syntax(_)) && e.line.is_some(), "{e}");
    }

    #[test]
    fn nav2_specials() {
        let f = LocalizationParams::parse(
            "laser_max_range: -1.0\nlaser_min_range: -1.0\nrecovery_alpha_slow: 0.001\nrecovery_alpha_fast: 0.1\n\
             base_frame_id: base_footprint\nset_initial_pose: true\ninitial_pose: {x: 1.0, y: 2.0, z: 0.0, yaw: 0.5}\n\
             beam_skip_distance: 0.5\ndo_beamskip: false\n",
            "p",
        )
        .unwrap();
        assert_eq!(f.params.laser_max_range, None);
        assert_eq!(f.params.max_range_for(81.83), 81.83);
        assert_eq!(f.params.resolved_algorithm(), Algorithm::Augmented);
        assert_eq!(f.params.initial_pose, Some(Pose2::new(1.0, 2.0, 0.5)));
        assert_eq!(f.notes.len(), 2, "{:?}", f.notes);
        let lf = f.params.likelihood_field(81.83);
        assert_eq!((lf.z_hit, lf.z_rand, lf.z_max), (0.5, 0.5, 0.0));
        assert_eq!(LocalizationParams::parse("", "p").unwrap().params, LocalizationParams::default());
    }

    #[test]
    fn one_dual_key_picks_the_other_and_impossible_pairs_are_refused() {
        let pair = |text: &str| {
            let p = LocalizationParams::parse(text, "p.yaml").unwrap().params;
            (p.dual_sampler, p.dual_features)
        };
        use DualFeatures as F;
        use DualSamplerKind as S;
        assert_eq!(pair(""), (S::Neighbour, F::Quantile));
        assert_eq!(pair("dual_sampler: grid\n"), (S::Grid, F::Robust));
        assert_eq!(pair("dual_sampler: pool\n"), (S::Pool, F::Robust));
        assert_eq!(pair("dual_sampler: neighbour\n"), (S::Neighbour, F::Quantile));
        assert_eq!(pair("dual_features: article\n"), (S::Pool, F::Article));
        assert_eq!(pair("dual_features: quantile\n"), (S::Neighbour, F::Quantile));
        assert_eq!(pair("dual_sampler: grid\ndual_features: rich\n"), (S::Grid, F::Rich));
        // Both given and not going together: the error names the file, the features' line and both keys.
        let e = err("particles: 100\ndual_features: article\ndual_sampler: neighbour\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(2), Some("dual_features")), "{e}");
        assert!(matches!(e.kind, ParamsErrorKind::Conflict(_)), "{e}");
        let text = e.to_string();
        assert!(text.starts_with("p.yaml:2: parameter 'dual_features': "), "{text}");
        assert!(text.contains("`dual_features: article` does not go with `dual_sampler: neighbour`"), "{text}");
        assert!(text.contains("dual_features: quantile"), "{text}");
        let e = err("dual_sampler: pool\ndual_features: quantile\n");
        assert_eq!((e.line, e.key.as_deref()), (Some(2), Some("dual_features")), "{e}");
        assert!(e.to_string().contains("dual_sampler: neighbour"), "{e}");
        // Parameters built in code are checked alike.
        let p = LocalizationParams { dual_sampler: S::Grid, ..LocalizationParams::default() };
        assert!(matches!(p.validate().unwrap_err().kind, ParamsErrorKind::Conflict(_)));
        // Misspelt choices list every name.
        let e = err("dual_sampler: neighbor\n");
        assert!(e.to_string().contains("neighbour, grid, pool"), "{e}");
        let e = err("dual_features: quantiles\n");
        assert!(e.to_string().contains("quantile, article, robust, rich"), "{e}");
    }

    #[test]
    fn counts_above_their_limits_name_the_line_the_key_and_the_way_to_raise_them() {
        for (text, line, key, limit) in [
            ("alpha1: 0.2\nparticles: 1e9\n", 2, "particles", "particles"),
            ("max_particles: 20000000\n", 1, "max_particles", "particles"),
            ("dual_training_scans: 1e12\n", 1, "dual_training_scans", "training_scans"),
            ("amcl:\n  ros__parameters:\n    dual_beams: 1000000000\n", 3, "dual_beams", "beams"),
        ] {
            let e = err(text);
            assert_eq!((e.line, e.key.as_deref()), (Some(line), Some(key)), "{e}");
            assert!(matches!(e.kind, ParamsErrorKind::Limit(_)), "{e}");
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("p.yaml:{line}: parameter '{key}': ")), "{msg}");
            assert!(msg.contains("is above the limit of"), "{msg}");
            assert!(msg.contains(&format!("MCL_LIMITS={limit}=N")), "{msg}");
        }
        // At the limit is accepted.
        assert!(LocalizationParams::parse("dual_beams: 10000\n", "p.yaml").is_ok());
    }

    #[test]
    fn the_nav2_file_that_ships_with_ros_2_navigation_runs_unchanged_as_nav2_runs_it() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/nav2/nav2_params.yaml");
        let file = LocalizationParams::read_file(Path::new(path)).unwrap();
        let p = &file.params;
        // KLD-sampling between the file's bounds (its recovery alphas are 0).
        assert_eq!((p.resolved_algorithm(), p.kld_sampling()), (Algorithm::Kld, true));
        assert_eq!((p.min_particles, p.max_particles), (500, 2000));
        let f = p.filter_params();
        assert!(f.kld && f.min_particles == 500 && f.max_particles == 2000);
        assert_eq!(p.algorithm_description(), "kld (nav2's algorithm), 500 to 2000 particles");
        // nav2 keys without effect here are notes naming the line.
        for key in ["random_seed", "introspection_mode", "base_frame_id", "scan_topic", "beam_skip_distance"] {
            assert!(file.notes.iter().any(|n| n.contains(&format!("`{key}")) && n.contains(".yaml:")), "{key}");
        }
        assert_eq!(p.random_seed, None);
        assert!(file.unused_bounds_note(p).is_none());
    }

    #[test]
    fn nav2_recovery_alphas_run_augmented_mcl_with_kld_sampling() {
        let text = "amcl:\n  ros__parameters:\n    min_particles: 100\n    max_particles: 700\n    \
                    recovery_alpha_slow: 0.001\n    recovery_alpha_fast: 0.1\n";
        let file = LocalizationParams::parse(text, "n.yaml").unwrap();
        let p = &file.params;
        assert_eq!((p.resolved_algorithm(), p.kld_sampling()), (Algorithm::Augmented, true));
        let config = p.filter_params().validate().unwrap();
        assert_eq!(config.kld().map(|k| (k.min_particles, k.max_particles)), Some((100, 700)));
        assert!(format!("{:?}", config.injection()).starts_with("Augmented"));
        assert_eq!(p.algorithm_description(), "augmented with KLD-sampling (nav2's algorithm), 100 to 700 particles");
        // The same alphas in a flat file without bounds: Augmented MCL with the fixed count, as before.
        let flat = LocalizationParams::parse("recovery_alpha_slow: 0.001\nrecovery_alpha_fast: 0.1\n", "f").unwrap();
        assert_eq!((flat.params.resolved_algorithm(), flat.params.kld_sampling()), (Algorithm::Augmented, false));
        // Bounds in a flat file: nav2's algorithm too; with `algorithm` or `particles`, a fixed count and a note.
        let bounded = LocalizationParams::parse("max_particles: 3000\n", "b").unwrap();
        assert!(bounded.params.kld_sampling() && bounded.unused_bounds_note(&bounded.params).is_none());
        let fixed = LocalizationParams::parse("algorithm: mixture\nmax_particles: 3000\n", "x.yaml").unwrap();
        assert!(!fixed.params.kld_sampling());
        let note = fixed.unused_bounds_note(&fixed.params).unwrap();
        assert!(note.contains("`max_particles` (line 2) have no effect") && note.contains("mixture"), "{note}");
        let counted = LocalizationParams::parse("particles: 300\nmin_particles: 10\n", "c").unwrap();
        assert!(!counted.params.kld_sampling() && counted.unused_bounds_note(&counted.params).is_some());
    }

    #[test]
    fn the_ros_2_wildcard_block_applies_first_and_the_amcl_block_overrides_it() {
        let text = "/**:\n  ros__parameters:\n    use_sim_time: true\n    max_beams: 30\n    z_hit: 0.4\n    \
                    controller_frequency: 20.0\namcl:\n  ros__parameters:\n    max_beams: 40\n";
        let file = LocalizationParams::parse(text, "w.yaml").unwrap();
        assert_eq!((file.params.max_beams, file.params.mixture.z_hit), (40, 0.4));
        assert_eq!(file.lines.iter().find(|(k, _)| k == "max_beams").map(|(_, l)| *l), Some(9));
        assert!(file.notes.iter().any(|n| n.contains("`controller_frequency` under `/**` is not an amcl parameter")));
        assert!(file.params.nav2_algorithm);
        // The wildcard alone, and a namespaced node.
        let alone = LocalizationParams::parse("/**:\n  ros__parameters:\n    max_beams: 25\n", "a").unwrap();
        assert_eq!(alone.params.max_beams, 25);
        let ns = LocalizationParams::parse("/robot1/amcl:\n  ros__parameters:\n    max_beams: 35\n", "s").unwrap();
        assert_eq!(ns.params.max_beams, 35);
        // A key twice within one block is still an error, and an unknown key in the amcl block too.
        let e = err("amcl:\n  ros__parameters:\n    max_beams: 30\n    max_beams: 31\n");
        assert!(
            matches!(e.kind, ParamsErrorKind::Duplicate { .. }) || matches!(e.kind, ParamsErrorKind::Syntax(_)),
            "{e}"
        );
        let e = err("/**:\n  ros__parameters:\n    max_beams: 30\namcl:\n  ros__parameters:\n    frobnicate: 1\n");
        assert_eq!(e.to_string(), "p.yaml:6: parameter 'frobnicate': unknown parameter");
        let e = err("amcl:\n  ros__parameters: {}\n/amcl:\n  ros__parameters: {}\n");
        assert!(e.to_string().contains("a second amcl node block"), "{e}");
    }

    #[test]
    fn ros_1_names_get_the_nav2_name_and_nav2_keys_without_effect_get_notes() {
        let e = err("odom_alpha1: 0.2\n");
        assert_eq!(
            e.to_string(),
            "p.yaml:1: parameter 'odom_alpha1': a ROS 1 amcl name: nav2, and this program, call it `alpha1`"
        );
        assert_eq!(err("kld_err: 0.01\n").kind, ParamsErrorKind::Ros1Name { nav2: Some("pf_err") });
        assert_eq!(err("laser_z_hit: 0.9\n").kind, ParamsErrorKind::Ros1Name { nav2: Some("z_hit") });
        assert_eq!(err("gui_publish_rate: 10\n").kind, ParamsErrorKind::Ros1Name { nav2: None });
        let file =
            LocalizationParams::parse("introspection_mode: disabled\nfreespace_downsampling: true\n", "n").unwrap();
        assert_eq!(file.notes.len(), 2);
        // A misspelt key still gets the nearest key.
        assert_eq!(err("z_hitt: 0.5\n").kind, ParamsErrorKind::UnknownKey { suggestion: Some("z_hit".into()) });
    }

    #[test]
    fn dual_weighting_dual_share_and_random_seed_are_set_from_a_file() {
        let p = |t: &str| LocalizationParams::parse(t, "d").unwrap().params;
        assert_eq!(p("dual_weighting: truncated\n").dual_weighting, DualWeighting::Truncated);
        assert_eq!(p("dual_weighting: balance\n").dual_weighting, DualWeighting::Balance);
        assert_eq!(p("dual_weighting: per-sample\n").dual_weighting, DualWeighting::PerSample);
        assert_eq!(
            p("dual_weighting: constant\ndual_log_c: -3\n").dual_weighting,
            DualWeighting::Constant { log_c: -3.0 }
        );
        assert_eq!(p("dual_log_c: 2\n").dual_weighting, DualWeighting::Auto { log_c: 2.0 });
        assert_eq!(p("dual_share: joint\n").dual_share, DualShare::Joint);
        let f = p("dual_weighting: truncated\ndual_share: joint\n").filter_params();
        assert_eq!((f.dual_weighting, f.dual_share), (DualWeighting::Truncated, DualShare::Joint));
        assert!(matches!(err("dual_weighting: balance\ndual_log_c: 1\n").kind, ParamsErrorKind::Conflict(_)));
        assert!(matches!(err("dual_weighting: heavy\n").kind, ParamsErrorKind::Range { .. }));
        let f = p("kld_bin_xy: 0.25\nkld_bin_theta_deg: 5\n").filter_params();
        assert_eq!((f.kld_bin_xy, f.kld_bin_theta_deg), (0.25, 5.0));
        let mixture1 = p("algorithm: mixture\ndual_approach: 1\n");
        assert_eq!(mixture1.filter_params().validate().unwrap().dual_approach(), Some(mcl_filter::DualApproach::One));
        assert!(matches!(err("dual_approach: 4\n").kind, ParamsErrorKind::Range { .. }));
        // An approach for an algorithm without one is refused naming the key.
        assert_eq!(err("algorithm: mcl\ndual_approach: 2\n").key.as_deref(), Some("algorithm"));
        assert_eq!(p("random_seed: 42\n").random_seed, Some(42));
        assert_eq!(p("random_seed: -1\n").random_seed, None);
        assert!(matches!(err("random_seed: 1.5\n").kind, ParamsErrorKind::Range { .. }));
        assert!(matches!(err("random_seed: -2\n").kind, ParamsErrorKind::Range { .. }));
    }
}
