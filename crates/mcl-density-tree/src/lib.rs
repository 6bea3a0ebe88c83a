//! Kd density trees over robot poses `(x, y, θ)`, after Thrun, Fox, Burgard and Dellaert, "Robust Monte Carlo
//! localization for mobile robots" (Artificial Intelligence 128, 2001):
//!
//! * **Belief trees** ([`belief`], the article's §4.2): a density built from a weighted particle set after every
//!   filter update, evaluated at dual samples for their importance factors (eqs. 20 and 25), with a Dirichlet-style
//!   prior that keeps it positive everywhere. Rebuilding reuses its buffers; queries and samples cost O(depth).
//! * **Learned observation-conditioned samplers** ([`learned`], [`pool`], the article's §5): from training tuples
//!   `⟨f(o), x, w⟩` (a feature vector of a reading, a pose, a weight), a sampler of poses given a new reading's
//!   features, `q̄(x | f(o)) ≈ p(o | x) / π(o)`, that knows its own density exactly so a filter can weight dual
//!   samples by `p(o | x) / q̄(x)`. Two variants share the [`PoseSampler`] trait: a fixed [`FeatureGrid`] with a mass
//!   tree per cell ([`LearnedSampler`]), and nearest-neighbour pools in standardised feature space
//!   ([`PoolSampler`]). The crate knows no sensor: features are plain `&[f64]`.
//! * **Nearest-neighbour box mixtures** ([`neighbour`]): the same estimate with kernels instead of trees: a query
//!   is answered by small boxes around the poses of the training tuples whose rank-normalised features are
//!   nearest (each feature's contribution capped, so that one feature far off does not decide), restricted to the
//!   free space; its density is exact and costs a look-up in a spatial index ([`NeighbourSampler`]).
//! * **Persistence** ([`persist`]): samplers are saved with [postcard](https://docs.rs/postcard) (not bincode,
//!   whose 3.0.0 release is a non-compiling tombstone and which RUSTSEC-2025-0141 marks unmaintained) under a header
//!   with the map's and the sensor's fingerprints, so a stale file is refused.
//!
//! The learned samplers and their persistence are behind the cargo feature `learned` (on by default); without it the
//! crate holds belief trees only, which is all a particle filter needs, and does not depend on postcard.
//!
//! ```
//! use mcl_density_tree::{
//!     AxisSpec, BeliefTree, BeliefTreeConfig, Fingerprints, LearnedSamplerBuilder, LearnedSamplerConfig, PoseBox,
//!     PoseSampler, sample_in_box,
//! };
//! use mcl_geometry::Pose2;
//! use rand::{RngExt, SeedableRng};
//! use rand_xoshiro::Xoshiro256PlusPlus;
//!
//! let map = PoseBox::planar(0.0, 20.0, 0.0, 10.0); // map bounds × [−π, π]
//! let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
//!
//! // A belief tree from weighted particles.
//! let n = 1000;
//! let x: Vec<f64> = (0..n).map(|_| 5.0 + rng.random::<f64>()).collect();
//! let y: Vec<f64> = (0..n).map(|_| 3.0 + rng.random::<f64>()).collect();
//! let theta: Vec<f64> = (0..n).map(|_| rng.random::<f64>() - 0.5).collect();
//! let w = vec![1.0; n];
//! let tree = BeliefTree::build(BeliefTreeConfig::default(), map, &x, &y, &theta, &w)?;
//! assert!(tree.density(&Pose2::new(5.5, 3.5, 0.0)) > tree.density(&Pose2::new(15.0, 8.0, 0.0)));
//!
//! // A learned sampler: here the "reading" is the x coordinate plus noise.
//! let axes = vec![AxisSpec::Uniform { min: 0.0, max: 20.0, bins: 20 }];
//! let mut builder = LearnedSamplerBuilder::new(LearnedSamplerConfig::new(map, axes))?;
//! for _ in 0..50_000 {
//!     let p = sample_in_box(&map, &mut rng);
//!     let feature = p[0] + 0.2 * (rng.random::<f64>() - 0.5);
//!     builder.add(&[feature], Pose2::new(p[0], p[1], p[2]), 1.0)?;
//! }
//! let sampler = builder.build()?;
//! let query = sampler.prepare(&[12.3])?; // once per reading
//! let pose = sampler.sample_prepared(&query, &mut rng);
//! assert!((pose.x - 12.5).abs() < 2.0);
//! let log_q = sampler.log_density_prepared(&query, &pose); // exact density of what was drawn
//! assert!(log_q.is_finite());
//!
//! // Save with the map's and the sensor's fingerprints; loading checks them.
//! let fingerprints = Fingerprints { map: 0xfeed, features: 0xbeef };
//! let mut file = Vec::new();
//! mcl_density_tree::save(&mut file, &sampler, fingerprints)?;
//! let loaded = mcl_density_tree::load(&file[..], fingerprints)?;
//! assert_eq!(loaded, sampler);
//! assert!(mcl_density_tree::load(&file[..], Fingerprints { map: 1, ..fingerprints }).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod belief;
#[cfg(feature = "learned")]
pub mod features;
#[cfg(feature = "learned")]
pub mod learned;
#[cfg(feature = "learned")]
pub mod mass_tree;
#[cfg(feature = "learned")]
pub mod neighbour;
#[cfg(feature = "learned")]
pub mod persist;
#[cfg(feature = "learned")]
pub mod pool;
#[cfg(feature = "learned")]
pub mod sampler;
#[cfg(feature = "learned")]
pub mod support;

pub use belief::{BeliefLeaf, BeliefTree, BeliefTreeConfig, BeliefTreeError, sample_in_box};
#[cfg(feature = "learned")]
pub use features::{AxisSpec, FeatureError, FeatureGrid};
#[cfg(feature = "learned")]
pub use learned::{
    CellQuery, CellStats, Component, FallbackConfig, FallbackRule, InputCounts, LearnedError, LearnedSampler,
    LearnedSamplerBuilder, LearnedSamplerConfig, QuerySource, SamplerStats, TreeId,
};
#[cfg(feature = "learned")]
pub use mass_tree::{ConfigError, DirichletPrior, MassLeaf, MassTreeConfig, PriorSpread, SplitRule};
/// The box of poses every tree and sampler is defined over, re-exported from `mcl-geometry`.
pub use mcl_geometry::PoseBox;
#[cfg(feature = "learned")]
pub use neighbour::{
    NeighbourBox, NeighbourQuery, NeighbourSampler, NeighbourSamplerBuilder, NeighbourSamplerConfig, NeighbourScale,
};
#[cfg(feature = "learned")]
pub use persist::{FingerprintKind, Fingerprints, PersistError, SamplerFile, load, load_from_path, load_sampler, save};
#[cfg(feature = "learned")]
pub use pool::{PoolQuery, PoolSampler, PoolSamplerBuilder, PoolSamplerConfig};
#[cfg(feature = "learned")]
pub use sampler::PoseSampler;
#[cfg(feature = "learned")]
pub use support::{FreeSpace, SupportError};
