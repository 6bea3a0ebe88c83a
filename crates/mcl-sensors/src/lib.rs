//! Sensor models for Monte Carlo localisation. Each model gives `log p(o | x)` for a batch of poses (conditioned
//! once per reading, allocation-free per pose), a simulator `o ~ p(o | x)`, and what its dual sampler needs.
//!
//! - [`scan`]: range scans (laser and sonar readings).
//! - [`mixture`]: the four-part beam mixture p(z | g) shared by the laser beam and sonar models (§2.2, Fig. 3b).
//! - [`laser`]: the laser beam model ([`BeamModel`], on-line or range-table ray casting) and the likelihood field
//!   ([`LikelihoodField`], Probabilistic Robotics §6.4).
//! - [`sonar`]: the sonar ring model ([`SonarModel`], a cone per transducer).
//! - [`em`]: EM fitting of the mixture's parameters from readings at known poses (Probabilistic Robotics §6.3.3).
//! - [`free_space`]: [`FreeSpaceUniform`], the uniform proposal over a map's free space.
//! - [`ceiling`]: the upward ceiling camera (§2.7, §6.3) with an exact dual sampler.
//! - [`features`]: scan features for the learned dual samplers (§5): the article's three and a robust set.
//! - [`learned`]: training learned dual samplers (§5) and the [`LearnedDual`] adaptor to the filter.
//! - [`quantile_features`]: order-statistic scan features (clipped centre of gravity, range quantiles, sector
//!   quantiles) for the nearest-neighbour dual sampler.
//! - [`neighbour_dual`]: training, saving and loading the nearest-neighbour dual sampler ([`NeighbourDual`]), the
//!   real-data default.
//! - [`bearing`]: the bearing camera of the article's simulations (§2.5; the reconstruction is in docs/experiments.md), with an exact dual sampler.

pub mod bearing;
pub mod ceiling;
pub mod em;
pub mod features;
pub mod free_space;
pub mod laser;
pub mod learned;
pub mod mixture;
pub mod neighbour_dual;
pub mod quantile_features;
pub mod scan;
pub mod sonar;

pub use bearing::{BearingCamera, BearingCameraParams, BearingDualSampler, BearingReading, Rect};
pub use ceiling::{CeilingCamera, CeilingDualSampler, CeilingError, CeilingParams, CeilingReading};
pub use em::{BeamSample, EmConfig, EmError, EmFit, fit_mixture};
pub use features::{ArticleFeatures, RobustFeatureConfig, RobustFeatures, ScanFeatures, Subsampled};
pub use free_space::{FreeSpaceError, FreeSpaceUniform};
pub use laser::{
    BeamModel, BeamModelParams, LikelihoodField, LikelihoodFieldParams, RaycastBackend, ScanGeometry, select_beams,
};
pub use learned::{
    ImportanceConfig, LearnedDual, LearnedDualError, SyntheticConfig, TrainingSet, beam_model_fingerprint,
    free_space_of, importance_training_set, recommended_grid_config, synthetic_training_set,
};
pub use mixture::{Mixture, MixtureParams, SensorParamsError};
pub use neighbour_dual::{
    NeighbourDual, NeighbourDualConfig, NeighbourTrainingReport, TrainingLaser, TrainingScanner, load_neighbour_dual,
    load_neighbour_dual_from_path, train_neighbour_dual,
};
pub use quantile_features::{QuantileFeatureConfig, QuantileFeatures};
pub use scan::{RangeScan, ScanError};
pub use sonar::{SonarModel, SonarParams};
