//! Parameters of the odometry motion model, named as ROS nav2_amcl names them, and their validation into an
//! [`OdometryModel`].

use serde::{Deserialize, Serialize};

/// Default of every `alphaN`: nav2_amcl's default (`alpha1` … `alpha5` = 0.2).
pub const DEFAULT_ALPHA: f64 = 0.2;

/// Default noise floor on each translation parameter, in metres (see [`OdometryParams::min_trans_stddev`]).
pub const DEFAULT_MIN_TRANS_STDDEV: f64 = 1.0e-3;

/// Default noise floor on each rotation parameter, in radians (see [`OdometryParams::min_rot_stddev`]).
pub const DEFAULT_MIN_ROT_STDDEV: f64 = 1.0e-3;

/// The kinematics the odometry is decomposed with (nav2_amcl's `robot_model_type`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Drive {
    /// A differential-drive robot: rotate by rot1, translate by trans, rotate by rot2 (Probabilistic Robotics
    /// §5.4, tables 5.5 and 5.6; nav2_amcl's `DifferentialMotionModel`).
    #[default]
    #[serde(alias = "nav2_amcl::DifferentialMotionModel")]
    Differential,
    /// An omnidirectional (holonomic) robot: translate by trans along the measured direction of travel, with
    /// independent noise along and across it (strafe), and rotate by rot (nav2_amcl's `OmniMotionModel`).
    #[serde(alias = "nav2_amcl::OmniMotionModel")]
    Omni,
}

/// Noise parameters of the odometry motion model (Probabilistic Robotics table 5.6; nav2_amcl).
///
/// The `alphaN` are coefficients of *variances*, with nav2_amcl's meaning and defaults. For the differential drive,
/// with `r̃ = min(|r|, π − |r|)` for a rotation `r` (see [`crate::DifferentialMotion`]):
///
/// * σ²(rot1)  = alpha1 · r̃ot1² + alpha2 · trans² + min_rot_stddev²
/// * σ²(trans) = alpha3 · trans² + alpha4 · (r̃ot1² + r̃ot2²) + min_trans_stddev²
/// * σ²(rot2)  = alpha1 · r̃ot2² + alpha2 · trans² + min_rot_stddev²
///
/// and for the omnidirectional drive (see [`crate::OmniMotion`]):
///
/// * σ²(trans)  = alpha3 · trans² + alpha4 · rot² + min_trans_stddev²
/// * σ²(strafe) = alpha4 · rot² + alpha5 · trans² + min_trans_stddev²
/// * σ²(rot)    = alpha1 · rot² + alpha2 · trans² + min_rot_stddev²
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OdometryParams {
    /// Rotation noise from rotation (nav2 `alpha1`; Probabilistic Robotics α1), dimensionless, ≥ 0.
    pub alpha1: f64,
    /// Rotation noise from translation (nav2 `alpha2`; Probabilistic Robotics α2), rad²/m², ≥ 0.
    pub alpha2: f64,
    /// Translation noise from translation (nav2 `alpha3`; Probabilistic Robotics α3), dimensionless, ≥ 0.
    pub alpha3: f64,
    /// Translation noise from rotation (nav2 `alpha4`; Probabilistic Robotics α4), m²/rad², ≥ 0.
    pub alpha4: f64,
    /// Strafe noise from translation (nav2 `alpha5`), omnidirectional drive only, dimensionless, ≥ 0.
    pub alpha5: f64,
    /// Which kinematics decompose the odometry.
    pub drive: Drive,
    /// Standard deviation, in metres, added in quadrature to every translation parameter (trans, and strafe for
    /// the omnidirectional drive); > 0.
    ///
    /// The α terms vanish for a zero motion, which would make `p(x′ | x, a)` a point mass with no density. The
    /// floor keeps every parameter a proper Gaussian, so `log_density` is a proper density for every action. The
    /// default, 1 mm, is the order of a wheel encoder's resolution: it changes the spread of any real motion by a
    /// negligible amount (0.05 % of the variance of a 10 cm step with alpha3 = 0.2) and keeps the peak of the
    /// density of a zero motion finite and usable as an importance weight.
    pub min_trans_stddev: f64,
    /// Standard deviation, in radians, added in quadrature to every rotation parameter (rot1 and rot2, or rot);
    /// > 0. Same role as [`OdometryParams::min_trans_stddev`]; default 1 mrad (0.057°).
    pub min_rot_stddev: f64,
}

impl Default for OdometryParams {
    fn default() -> Self {
        Self {
            alpha1: DEFAULT_ALPHA,
            alpha2: DEFAULT_ALPHA,
            alpha3: DEFAULT_ALPHA,
            alpha4: DEFAULT_ALPHA,
            alpha5: DEFAULT_ALPHA,
            drive: Drive::Differential,
            min_trans_stddev: DEFAULT_MIN_TRANS_STDDEV,
            min_rot_stddev: DEFAULT_MIN_ROT_STDDEV,
        }
    }
}

/// An invalid [`OdometryParams`] field.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ParamsError {
    /// A noise coefficient is negative, NaN or infinite.
    #[error("odometry parameter `{field}` must be finite and non-negative, got {value}")]
    NegativeOrNonFinite {
        /// The field's name (`alpha1` … `alpha5`).
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A noise floor is zero, negative, NaN or infinite.
    #[error("odometry parameter `{field}` must be finite and positive, got {value}")]
    NotPositive {
        /// The field's name (`min_trans_stddev` or `min_rot_stddev`).
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
}

impl ParamsError {
    /// The name of the offending field.
    pub fn field(&self) -> &'static str {
        match self {
            ParamsError::NegativeOrNonFinite { field, .. } | ParamsError::NotPositive { field, .. } => field,
        }
    }
}

impl OdometryParams {
    /// The default parameters for the given drive.
    pub fn for_drive(drive: Drive) -> Self {
        Self { drive, ..Self::default() }
    }

    /// Checks every field and returns the model: each `alphaN` finite and ≥ 0 (alpha5 is checked for both drives,
    /// so a parameter file stays valid when the drive changes), each noise floor finite and > 0.
    pub fn validate(&self) -> Result<OdometryModel, ParamsError> {
        for (field, value) in [
            ("alpha1", self.alpha1),
            ("alpha2", self.alpha2),
            ("alpha3", self.alpha3),
            ("alpha4", self.alpha4),
            ("alpha5", self.alpha5),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ParamsError::NegativeOrNonFinite { field, value });
            }
        }
        for (field, value) in [("min_trans_stddev", self.min_trans_stddev), ("min_rot_stddev", self.min_rot_stddev)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamsError::NotPositive { field, value });
            }
        }
        Ok(OdometryModel { params: *self })
    }
}

/// The odometry motion model `p(x′ | x, a)` with validated parameters (the article's §2.2;
/// Probabilistic Robotics §5.4). It implements [`mcl_filter::MotionModel`] for the action [`crate::Odometry`].
///
/// Invariant: the parameters passed [`OdometryParams::validate`], so every noise standard deviation is finite and
/// positive and the hot paths need no checks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OdometryModel {
    params: OdometryParams,
}

impl OdometryModel {
    /// The validated parameters.
    pub fn params(&self) -> &OdometryParams {
        &self.params
    }
}
