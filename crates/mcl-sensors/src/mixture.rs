//! The four-part mixture density of one range beam, shared by the laser beam model and the sonar model
//! (the article's §2.2 and Fig. 3b; Probabilistic Robotics, Thrun, Burgard & Fox 2005, §6.3 and table 6.1).
//!
//! Given the expected range `g = g(x, α)` of a beam (ray-cast in the map), a reading `z ∈ [0, z_max_range]` has
//! the density
//!
//! ```text
//! p(z | g) = z_hit · p_hit(z | g) + z_short · p_short(z | g) + z_max · p_max(z) + z_rand · p_rand(z)
//!
//! p_hit(z | g)   = N(z; g, σ_hit²) / c_hit(g)                  on [0, R],   c_hit(g) = Φ((R − g)/σ) − Φ(−g/σ)
//! p_short(z | g) = λ e^(−λ z) / (1 − e^(−λ g))                 on [0, g]
//! p_max(z)       = 1 / w                                       on [R − w, R]
//! p_rand(z)      = 1 / R                                       on [0, R]
//! ```
//!
//! with `R` the maximum range (nav2_amcl's `laser_max_range`), `σ = sigma_hit`, `λ = lambda_short` and `w =
//! max_range_width`. The Gaussian is normalised over the sensor's range and the exponential over `[0, g]`, as in
//! Probabilistic Robotics (eqs. 6.4–6.7). The max-range failure is a point mass at `R` in the book (and a "narrow
//! uniform density" in the article, §2.2); here it is the uniform of width `w` ending at `R`, so the mixture is an
//! ordinary density on `[0, R]` whose integral is exactly one. Readings at or beyond `R` (and `+∞`, "no return")
//! are clamped to `R` and so fall into that band. The simulator ([`Mixture::sample`]) returns exactly `R` for a
//! max-range failure, as a real sensor does: its draws and the density differ only inside the band `[R − w, R]`,
//! where they have the same mass `z_max` (plus the other components' share of the band).
//!
//! Two guards keep every case a density: the expected range is clamped into `[0, R]` (NaN counts as `R`), and the
//! short component's support is at least [`MIN_SHORT_RANGE`] long (for `g` below it, `p_short` is the exponential
//! over `[0, MIN_SHORT_RANGE]`), so that a pose touching a wall still has a normalised short-reading density.
//!
//! Evaluation comes in two forms. [`BeamTerm`] holds the constants that depend on the reading alone (computed once
//! per reading) and [`BeamTerm::log_density`] evaluates `ln p(z | g)` in `f64` with the library's functions: the
//! reference. The models' hot loops use [`Mixture::log_density_block`] instead: a block of up to [`BLOCK`] beams in
//! `f32`, with polynomial exponentials and logarithm and no branch, which the compiler vectorises; it agrees with
//! the reference to about 1e-6 per beam. With a range table, the factors that depend on `g` alone are
//! precomputed for every table code ([`Mixture::expected_range_factors`],
//! [`Mixture::log_density_block_factored`]), leaving one exponential and one logarithm per beam.

use mcl_filter::math::normal_upper_tail;
use mcl_geometry::RangeTableError;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use thiserror::Error;

/// The shortest support of the short-reading component, metres (see the module documentation).
pub const MIN_SHORT_RANGE: f64 = 1e-3;

/// Beyond this many standard deviations from either end of the range, the Gaussian's truncation mass is below
/// 1e-16 and its normaliser is taken as exactly 1.
const TRUNCATION_FREE_SIGMAS: f64 = 8.5;

/// Why sensor-model parameters (or the map they are validated against) were refused. Every variant names the
/// offending parameter by its user-facing key.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SensorParamsError {
    /// A parameter is outside its allowed range (σ ≤ 0, a negative weight, a non-positive range, ...).
    #[error("sensor parameters: {field} = {value} is out of range ({expected})")]
    OutOfRange {
        /// The parameter's key, e.g. `sigma_hit`.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The mixture weights do not sum to one (within 1e-6).
    #[error("sensor parameters: {fields} = {sum}, expected 1 (within 1e-6)")]
    WeightsDoNotSumToOne {
        /// The weights that were summed, e.g. `z_hit + z_short + z_max + z_rand`.
        fields: &'static str,
        /// Their sum.
        sum: f64,
    },
    /// A count parameter is zero.
    #[error("sensor parameters: {field} must be at least 1")]
    ZeroCount {
        /// The parameter's key, e.g. `max_beams`.
        field: &'static str,
    },
    /// The range table could not be built, or a given table does not fit the model.
    #[error("sensor parameters: range table: {0}")]
    RangeTable(#[from] RangeTableError),
    /// A range table given to the model was built for another map or configuration.
    #[error("sensor parameters: the range table does not fit this model: {0}")]
    TableMismatch(&'static str),
    /// The map has no free cell (nothing to localise in).
    #[error("sensor parameters: the map has no free cell")]
    NoFreeSpace,
    /// A choice this model does not support.
    #[error("sensor parameters: {0}")]
    Unsupported(&'static str),
}

/// Checks `lo ≤ value` (finite), naming the field.
pub(crate) fn check_non_negative(field: &'static str, value: f64) -> Result<(), SensorParamsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SensorParamsError::OutOfRange { field, value, expected: ">= 0 and finite" })
    }
}

/// Checks `0 < value` (finite), naming the field.
pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<(), SensorParamsError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SensorParamsError::OutOfRange { field, value, expected: "> 0 and finite" })
    }
}

/// Checks that mixture weights (each already checked non-negative) sum to one within 1e-6.
pub(crate) fn check_unit_sum(fields: &'static str, weights: &[f64]) -> Result<(), SensorParamsError> {
    let sum: f64 = weights.iter().sum();
    if (sum - 1.0).abs() <= 1e-6 { Ok(()) } else { Err(SensorParamsError::WeightsDoNotSumToOne { fields, sum }) }
}

/// The parameters of the four-part beam mixture (module documentation), without the sensor's maximum range R,
/// which each sensor's parameters give under their own key (`laser_max_range`, `sonar_max_range`) and
/// [`MixtureParams::validate`] takes. Field names are those of nav2_amcl where the concept is the same.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MixtureParams {
    /// Weight of the correct-range Gaussian, `z_hit` (Probabilistic Robotics table 6.1; nav2_amcl `z_hit`).
    pub z_hit: f64,
    /// Weight of the unexpected-short-reading exponential, `z_short` (PR table 6.1; nav2_amcl `z_short`).
    pub z_short: f64,
    /// Weight of the max-range failure, `z_max` (PR table 6.1; nav2_amcl `z_max`).
    pub z_max: f64,
    /// Weight of the uniform random reading, `z_rand` (PR table 6.1; nav2_amcl `z_rand`).
    pub z_rand: f64,
    /// Standard deviation σ_hit of the correct-range Gaussian, metres (PR eq. 6.4; nav2_amcl `sigma_hit`).
    pub sigma_hit: f64,
    /// Rate λ_short of the short-reading exponential, per metre (PR eq. 6.7; nav2_amcl `lambda_short`).
    pub lambda_short: f64,
    /// Width w of the uniform band `[R − w, R]` standing for the max-range point mass, metres.
    pub max_range_width: f64,
}

impl MixtureParams {
    /// The mixture at noise level `p` (a fraction, 0.01 = 1%): σ_hit = p · 1 m, z_rand = p, z_max = p / 2,
    /// z_short = [`crate::laser::beam::NOISE_LEVEL_Z_SHORT`] and z_hit the rest; λ_short and w kept.
    /// Valid for `0 < p ≤ (1 − 0.05) / 1.5 ≈ 0.63` (beyond, z_hit would be negative and validation names it).
    pub fn at_noise_level(&self, p: f64) -> Self {
        let z_short = crate::laser::beam::NOISE_LEVEL_Z_SHORT;
        Self { z_hit: 1.0 - z_short - 1.5 * p, z_short, z_max: 0.5 * p, z_rand: p, sigma_hit: p, ..*self }
    }

    /// Validates the parameters into a [`Mixture`] over `[0, max_range]`; `max_range_field` is the key under which
    /// the caller exposes the maximum range (for example `laser_max_range`), so errors name it.
    pub(crate) fn validate_named(
        &self,
        max_range: f64,
        max_range_field: &'static str,
    ) -> Result<Mixture, SensorParamsError> {
        check_non_negative("z_hit", self.z_hit)?;
        check_non_negative("z_short", self.z_short)?;
        check_non_negative("z_max", self.z_max)?;
        check_non_negative("z_rand", self.z_rand)?;
        check_unit_sum("z_hit + z_short + z_max + z_rand", &[self.z_hit, self.z_short, self.z_max, self.z_rand])?;
        check_positive("sigma_hit", self.sigma_hit)?;
        check_positive("lambda_short", self.lambda_short)?;
        check_positive(max_range_field, max_range)?;
        check_positive("max_range_width", self.max_range_width)?;
        if self.max_range_width > max_range {
            return Err(SensorParamsError::OutOfRange {
                field: "max_range_width",
                value: self.max_range_width,
                expected: "<= the maximum range",
            });
        }
        Ok(Mixture::new(*self, max_range))
    }

    /// Validates the parameters into a [`Mixture`] over `[0, max_range]` (errors name `max_range`).
    pub fn validate(&self, max_range: f64) -> Result<Mixture, SensorParamsError> {
        self.validate_named(max_range, "max_range")
    }
}

/// A validated four-part beam mixture `p(z | g)` (module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Mixture {
    params: MixtureParams,
    /// R.
    max_range: f64,
    inv_sigma: f64,
    /// z_hit / (σ √(2π)).
    hit_scale: f64,
    /// z_rand / R.
    rand_density: f64,
    /// z_max / w.
    max_density: f64,
    /// R − w.
    band_start: f64,
    /// Constants of the `f32` block evaluator ([`Mixture::log_density_block`]).
    block: BlockConstants,
}

impl Mixture {
    fn new(params: MixtureParams, max_range: f64) -> Self {
        let hit_scale = params.z_hit / (params.sigma_hit * TAU.sqrt());
        let rand_density = params.z_rand / max_range;
        Self {
            params,
            max_range,
            inv_sigma: 1.0 / params.sigma_hit,
            hit_scale,
            rand_density,
            max_density: params.z_max / params.max_range_width,
            band_start: max_range - params.max_range_width,
            block: BlockConstants {
                usable: rand_density >= 1e-30 && max_range / params.sigma_hit < 1e6,
                hit_scale: hit_scale as f32,
                sigma: params.sigma_hit as f32,
                inv_sigma: (1.0 / params.sigma_hit) as f32,
                lambda: params.lambda_short as f32,
                max_range: max_range as f32,
            },
        }
    }

    /// The parameters.
    #[inline]
    pub fn params(&self) -> &MixtureParams {
        &self.params
    }

    /// The maximum range R, metres.
    #[inline]
    pub fn max_range(&self) -> f64 {
        self.max_range
    }

    /// A reading as the density sees it: readings at or beyond R (and `+∞`) become R. NaN and negative readings
    /// are the caller's to skip; they are passed through unchanged.
    #[inline]
    pub fn clamp_reading(&self, z: f64) -> f64 {
        if z >= self.max_range { self.max_range } else { z }
    }

    /// An expected range clamped into `[0, R]`, NaN counting as R (nothing hit).
    #[inline]
    pub fn clamp_expected(&self, g: f64) -> f64 {
        if g >= 0.0 {
            g.min(self.max_range)
        } else if g < 0.0 {
            0.0
        } else {
            self.max_range
        }
    }

    /// `1 / c_hit(g)`, the normaliser of the Gaussian truncated to `[0, R]` (module documentation); exactly 1 when
    /// `g` is more than 8.5 σ from both ends.
    #[inline]
    pub fn hit_normaliser(&self, g: f64) -> f64 {
        let s = TRUNCATION_FREE_SIGMAS * self.params.sigma_hit;
        if g > s && g < self.max_range - s {
            return 1.0;
        }
        let lo = normal_upper_tail(g * self.inv_sigma);
        let hi = normal_upper_tail((self.max_range - g) * self.inv_sigma);
        1.0 / (1.0 - lo - hi).max(f64::MIN_POSITIVE)
    }

    /// The support `[0, ĝ]` of the short component, `ĝ = max(g, MIN_SHORT_RANGE)`.
    #[inline]
    fn short_support(g: f64) -> f64 {
        g.max(MIN_SHORT_RANGE)
    }

    /// The four unweighted component densities `[p_hit, p_short, p_max, p_rand]` at reading `z` (clamped to R)
    /// given expected range `g` (clamped to `[0, R]`). NaN or negative `z` give zeros.
    pub fn component_densities(&self, z: f64, g: f64) -> [f64; 4] {
        if z.is_nan() || z < 0.0 {
            return [0.0; 4];
        }
        let z = self.clamp_reading(z);
        let g = self.clamp_expected(g);
        let p = &self.params;
        let t = (z - g) * self.inv_sigma;
        let hit = (-0.5 * t * t).exp() * self.inv_sigma / TAU.sqrt() * self.hit_normaliser(g);
        let gs = Self::short_support(g);
        let short =
            if z <= gs { p.lambda_short * (-p.lambda_short * z).exp() / -(-p.lambda_short * gs).exp_m1() } else { 0.0 };
        let max = if z >= self.band_start { 1.0 / p.max_range_width } else { 0.0 };
        let rand = 1.0 / self.max_range;
        [hit, short, max, rand]
    }

    /// The weighted components `[z_hit·p_hit, z_short·p_short, z_max·p_max, z_rand·p_rand]`; they sum to
    /// [`Mixture::density`] and, divided by it, are the EM responsibilities of Probabilistic Robotics table 6.2.
    pub fn weighted_components(&self, z: f64, g: f64) -> [f64; 4] {
        let c = self.component_densities(z, g);
        let p = &self.params;
        [p.z_hit * c[0], p.z_short * c[1], p.z_max * c[2], p.z_rand * c[3]]
    }

    /// The density `p(z | g)` of the module documentation (0 for NaN or negative readings).
    pub fn density(&self, z: f64, g: f64) -> f64 {
        self.weighted_components(z, g).iter().sum()
    }

    /// `ln p(z | g)`.
    pub fn log_density(&self, z: f64, g: f64) -> f64 {
        self.density(z, g).ln()
    }

    /// The reading-dependent constants of `p(z | ·)` for one reading `z` (see [`BeamTerm`]); `None` for a NaN or
    /// negative reading (the models skip such beams).
    #[inline]
    pub fn beam_term(&self, z: f64) -> Option<BeamTerm> {
        if z.is_nan() || z < 0.0 {
            return None;
        }
        let z = self.clamp_reading(z);
        let p = &self.params;
        let mut constant = self.rand_density;
        if z >= self.band_start {
            constant += self.max_density;
        }
        Some(BeamTerm { z, constant, short_numerator: p.z_short * p.lambda_short * (-p.lambda_short * z).exp() })
    }

    /// Draws a reading `z ~ p(z | g)`: the component by its weight, then the Gaussian truncated to `[0, R]` (by
    /// rejection), the truncated exponential (by inversion), exactly R for a max-range failure (module
    /// documentation), or a uniform reading in `[0, R)`.
    pub fn sample<R: Rng + ?Sized>(&self, g: f64, rng: &mut R) -> f64 {
        let p = &self.params;
        let g = self.clamp_expected(g);
        let u: f64 = rng.random::<f64>();
        if u < p.z_hit {
            self.sample_hit(g, rng)
        } else if u < p.z_hit + p.z_short {
            let gs = Self::short_support(g);
            let v: f64 = rng.random::<f64>();
            // Inverse CDF of λe^(−λz) on [0, gs]: z = −ln(1 − v(1 − e^(−λ gs))) / λ.
            let mass = -(-p.lambda_short * gs).exp_m1();
            (-(-v * mass).ln_1p() / p.lambda_short).min(gs)
        } else if u < p.z_hit + p.z_short + p.z_max {
            self.max_range
        } else {
            rng.random::<f64>() * self.max_range
        }
    }

    /// The Gaussian around `g` truncated to `[0, R]`.
    fn sample_hit<R: Rng + ?Sized>(&self, g: f64, rng: &mut R) -> f64 {
        let p = &self.params;
        // Proposing from the untruncated Gaussian accepts with probability c_hit(g), at least about a half unless
        // σ is large against R; after 64 refusals switch to uniform proposals on [0, R] accepted with the
        // Gaussian's relative height, which is efficient exactly in that case.
        for _ in 0..64 {
            let n: f64 = StandardNormal.sample(rng);
            let z = g + p.sigma_hit * n;
            if (0.0..=self.max_range).contains(&z) {
                return z;
            }
        }
        loop {
            let z = rng.random::<f64>() * self.max_range;
            let t = (z - g) * self.inv_sigma;
            if rng.random::<f64>() < (-0.5 * t * t).exp() {
                return z;
            }
        }
    }
}

/// The constants of `p(z | g)` that depend on the reading `z` alone, so that evaluating the density for many
/// expected ranges costs two exponentials and a logarithm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamTerm {
    /// The reading, clamped to R.
    pub z: f64,
    /// `z_rand / R`, plus `z_max / w` when the reading lies in the max-range band.
    pub constant: f64,
    /// `z_short · λ · e^(−λ z)`.
    pub short_numerator: f64,
}

impl BeamTerm {
    /// `p(z | g)` for this term's reading; the same value as [`Mixture::density`] up to rounding.
    #[inline]
    pub fn density(&self, mixture: &Mixture, g: f64) -> f64 {
        let g = mixture.clamp_expected(g);
        let t = (self.z - g) * mixture.inv_sigma;
        let mut p = self.constant + mixture.hit_scale * (-0.5 * t * t).exp() * mixture.hit_normaliser(g);
        let gs = Mixture::short_support(g);
        if self.z <= gs {
            p += self.short_numerator / -(-mixture.params.lambda_short * gs).exp_m1();
        }
        p
    }

    /// `ln p(z | g)`. When every other component vanishes and the Gaussian underflows, the logarithm of the
    /// Gaussian term is returned in closed form rather than −∞.
    #[inline]
    pub fn log_density(&self, mixture: &Mixture, g: f64) -> f64 {
        let p = self.density(mixture, g);
        if p > 0.0 {
            return p.ln();
        }
        let g = mixture.clamp_expected(g);
        let t = (self.z - g) * mixture.inv_sigma;
        if mixture.hit_scale > 0.0 {
            mixture.hit_scale.ln() + mixture.hit_normaliser(g).ln() - 0.5 * t * t
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// Model constants of the block evaluator, in `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct BlockConstants {
    /// Whether the block evaluator applies: `z_rand / R` is a comfortable `f32` (so every density is at least that
    /// and its logarithm is finite) and `R / σ` is moderate.
    usable: bool,
    hit_scale: f32,
    sigma: f32,
    inv_sigma: f32,
    lambda: f32,
    max_range: f32,
}

/// The reading-dependent constants of a set of beams in `f32`, as structure of arrays: what
/// [`Mixture::log_density_block`] reads.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BeamTerms32 {
    /// Readings clamped to R.
    pub z: Vec<f32>,
    /// [`BeamTerm::constant`].
    pub constant: Vec<f32>,
    /// [`BeamTerm::short_numerator`].
    pub short_numerator: Vec<f32>,
}

impl BeamTerms32 {
    /// Appends one beam's term.
    pub fn push(&mut self, t: &BeamTerm) {
        self.z.push(t.z as f32);
        self.constant.push(t.constant as f32);
        self.short_numerator.push(t.short_numerator as f32);
    }

    /// Number of beams.
    pub fn len(&self) -> usize {
        self.z.len()
    }

    /// Whether there is no beam.
    pub fn is_empty(&self) -> bool {
        self.z.is_empty()
    }
}

/// Beams evaluated per block by [`Mixture::log_density_block`]: the models cast or look up this many expected
/// ranges into a stack buffer, then evaluate their densities in one loop.
pub const BLOCK: usize = 64;

impl Mixture {
    /// Whether [`Mixture::log_density_block`] may be used (else evaluate beam by beam with [`BeamTerm`]): true
    /// unless `z_rand / R` is below 1e-30 or `R / σ_hit` above 1e6.
    #[inline]
    pub fn block_usable(&self) -> bool {
        self.block.usable
    }

    /// `Σₖ ln p(zₖ | gₖ)` over a block of beams, in `f32`: the hot loop of the beam and sonar models.
    ///
    /// `z`, `constant` and `short` are the beams' constants ([`BeamTerms32`]), `g` their expected ranges and
    /// `d = z − g` the residuals computed in `f64` before rounding (so that long ranges keep the residual's
    /// precision); slices are cut to the shortest. The loop has no branch, no call and no table look-up, so the
    /// compiler vectorises it: the exponentials and the logarithm are polynomials (relative error about 2e-7) and
    /// the Gaussian's normaliser uses the tail approximation of Abramowitz & Stegun 7.1.26 (absolute error 1.5e-7).
    /// The result agrees with the sum of [`BeamTerm::log_density`] to about 1e-6 per beam; use it only when
    /// [`Mixture::block_usable`].
    #[inline]
    pub fn log_density_block(&self, z: &[f32], constant: &[f32], short: &[f32], g: &[f32], d: &[f32]) -> f64 {
        let c = &self.block;
        let n = z.len().min(constant.len()).min(short.len()).min(g.len()).min(d.len());
        let (z, constant, short, g, d) = (&z[..n], &constant[..n], &short[..n], &g[..n], &d[..n]);
        // Eight independent lanes over exact chunks: no bounds checks, no loop-carried chain but the lanes' sums.
        let mut acc = [0.0f32; 8];
        let chunks = z
            .chunks_exact(8)
            .zip(constant.chunks_exact(8))
            .zip(short.chunks_exact(8))
            .zip(g.chunks_exact(8))
            .zip(d.chunks_exact(8));
        // The Gaussian's truncation matters only within 6 σ of either end of the range; a chunk whose expected
        // ranges all lie farther away skips those terms (a branch per chunk of eight, not per beam).
        let (lo_edge, hi_edge) = (6.0 * c.sigma, c.max_range - 6.0 * c.sigma);
        for ((((z, k), s), g), d) in chunks {
            let lo = g.iter().any(|&v| v < lo_edge);
            let hi = g.iter().any(|&v| v > hi_edge);
            match (lo, hi) {
                (false, false) => {
                    for lane in 0..8 {
                        acc[lane] += c.log_density::<false, false>(z[lane], k[lane], s[lane], g[lane], d[lane]);
                    }
                }
                _ => {
                    for lane in 0..8 {
                        acc[lane] += c.log_density::<true, true>(z[lane], k[lane], s[lane], g[lane], d[lane]);
                    }
                }
            }
        }
        let tail = n - n % 8;
        for (lane, i) in (tail..n).enumerate() {
            acc[lane] += c.log_density::<true, true>(z[i], constant[i], short[i], g[i], d[i]);
        }
        let pairs = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
        f64::from((pairs[0] + pairs[2]) + (pairs[1] + pairs[3]))
    }
}

impl Mixture {
    /// The two factors of `p(z | g)` that depend on `g` alone, `[1 / c_hit(g), 1 / (1 − e^(−λ ĝ))]` (the
    /// Gaussian's normaliser and the short component's), in `f32`: precomputed once per range-table code by the
    /// table back-ends, so that [`Mixture::log_density_block_factored`] needs one exponential and one logarithm per
    /// beam.
    pub fn expected_range_factors(&self, g: f64) -> [f32; 2] {
        let g = self.clamp_expected(g);
        let x = self.params.lambda_short * Self::short_support(g);
        [self.hit_normaliser(g) as f32, (1.0 / -(-x).exp_m1()) as f32]
    }

    /// [`Mixture::log_density_block`] with the `g`-only factors given per beam ([`Mixture::expected_range_factors`]
    /// of each beam's `g`): `hit_factor` and `short_factor`. Same accuracy; slices are cut to the shortest.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    pub fn log_density_block_factored(
        &self,
        z: &[f32],
        constant: &[f32],
        short: &[f32],
        g: &[f32],
        d: &[f32],
        hit_factor: &[f32],
        short_factor: &[f32],
    ) -> f64 {
        let c = &self.block;
        let n = z.len().min(constant.len()).min(short.len()).min(g.len()).min(d.len());
        let n = n.min(hit_factor.len()).min(short_factor.len());
        let min_short = MIN_SHORT_RANGE as f32;
        let one = |z: f32, k: f32, s: f32, g: f32, d: f32, hf: f32, sf: f32| {
            let t = d * c.inv_sigma;
            let half_t2 = 0.5 * t * t;
            let gauss = if half_t2 < 80.0 { fast32::exp(-half_t2) } else { 0.0 };
            let short = if z <= g.max(min_short) { s * sf } else { 0.0 };
            fast32::ln(k + c.hit_scale * gauss * hf + short)
        };
        let mut acc = [0.0f32; 8];
        let chunks = z[..n]
            .chunks_exact(8)
            .zip(constant[..n].chunks_exact(8))
            .zip(short[..n].chunks_exact(8))
            .zip(g[..n].chunks_exact(8))
            .zip(d[..n].chunks_exact(8))
            .zip(hit_factor[..n].chunks_exact(8))
            .zip(short_factor[..n].chunks_exact(8));
        for ((((((z, k), s), g), d), hf), sf) in chunks {
            for lane in 0..8 {
                acc[lane] += one(z[lane], k[lane], s[lane], g[lane], d[lane], hf[lane], sf[lane]);
            }
        }
        for (lane, i) in (n - n % 8..n).enumerate() {
            acc[lane] += one(z[i], constant[i], short[i], g[i], d[i], hit_factor[i], short_factor[i]);
        }
        let pairs = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
        f64::from((pairs[0] + pairs[2]) + (pairs[1] + pairs[3]))
    }
}

impl BlockConstants {
    /// One beam of [`Mixture::log_density_block`]: straight-line code, every condition a select. `LO` and `HI`
    /// say whether the Gaussian's truncation at 0 and at R must be computed (it is below `f32` resolution when
    /// `g` is more than 6 σ from that end).
    #[inline(always)]
    fn log_density<const LO: bool, const HI: bool>(&self, z: f32, constant: f32, short: f32, g: f32, d: f32) -> f32 {
        let g = g.max(0.0).min(self.max_range);
        let t = d * self.inv_sigma;
        let half_t2 = 0.5 * t * t;
        // Beyond 80 (e^−80 ≈ 2e-35) the Gaussian is negligible against z_rand / R ≥ 1e-30.
        let gauss = if half_t2 < 80.0 { fast32::exp(-half_t2) } else { 0.0 };
        let lo = if LO { fast32::upper_tail(g * self.inv_sigma) } else { 0.0 };
        let hi = if HI { fast32::upper_tail((self.max_range - g) * self.inv_sigma) } else { 0.0 };
        let hit = if LO || HI { self.hit_scale * gauss / (1.0 - lo - hi).max(1e-30) } else { self.hit_scale * gauss };
        let gs = g.max(MIN_SHORT_RANGE as f32);
        let x = self.lambda * gs;
        let series = x * (1.0 - 0.5 * x * (1.0 - x * (1.0 / 3.0)));
        let one_minus = if x < 1e-3 { series } else { 1.0 - fast32::exp(-x) };
        let s = if z <= gs { short / one_minus } else { 0.0 };
        fast32::ln(constant + hit + s)
    }
}

/// `exp`, `ln` and the normal upper tail in `f32` as straight-line polynomials, for vectorised loops.
mod fast32 {
    /// `e^x` with relative error below 2e-7 for `x ∈ [−80, 80]`; the argument is clamped to that interval, so
    /// the result is never subnormal (subnormal arithmetic costs a hundred cycles per operation on x86).
    #[inline(always)]
    #[allow(clippy::manual_clamp)] // `max` then `min` also maps NaN to −80, where `clamp` would keep it.
    pub(super) fn exp(x: f32) -> f32 {
        let x = x.max(-80.0).min(80.0);
        // Round x·log₂e to the nearest integer by adding and subtracting 1.5 · 2²³.
        let k = (x * std::f32::consts::LOG2_E + 12_582_912.0) - 12_582_912.0;
        let r = (x - k * 0.693_359_4) - k * -2.121_944_4e-4;
        let p = 1.0 / 5040.0;
        let p = 1.0 / 720.0 + r * p;
        let p = 1.0 / 120.0 + r * p;
        let p = 1.0 / 24.0 + r * p;
        let p = 1.0 / 6.0 + r * p;
        let p = 0.5 + r * p;
        let p = 1.0 + r * p;
        let p = 1.0 + r * p;
        p * f32::from_bits(((k as i32 + 127) as u32) << 23)
    }

    /// `ln x` for a normal positive `x`, relative error below 2e-7.
    #[inline(always)]
    pub(super) fn ln(x: f32) -> f32 {
        let bits = x.to_bits();
        let e = ((bits >> 23) & 0xff) as i32 - 127;
        let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000);
        let big = m > std::f32::consts::SQRT_2;
        let m = if big { 0.5 * m } else { m };
        let e = if big { e + 1 } else { e } as f32;
        let s = (m - 1.0) / (m + 1.0);
        let s2 = s * s;
        let q = 1.0 / 9.0;
        let q = 1.0 / 7.0 + s2 * q;
        let q = 1.0 / 5.0 + s2 * q;
        let q = 1.0 / 3.0 + s2 * q;
        let q = 1.0 + s2 * q;
        e * std::f32::consts::LN_2 + 2.0 * s * q
    }

    /// `Q(t) = P(N(0, 1) > t)` for `t ≥ 0`: Abramowitz & Stegun 7.1.26 for erfc(t/√2), absolute error 1.5e-7.
    /// `t` is clamped at 6 (`Q(6) ≈ 1e-9`, below the `f32` resolution of the normaliser `1 − Q`), which also keeps
    /// every intermediate value normal.
    #[inline(always)]
    pub(super) fn upper_tail(t: f32) -> f32 {
        let x = t.min(6.0) * std::f32::consts::FRAC_1_SQRT_2;
        let tau = 1.0 / (1.0 + 0.327_591_1 * x);
        let p = 1.061_405_4;
        let p = -1.453_152_1 + tau * p;
        let p = 1.421_413_7 + tau * p;
        let p = -0.284_496_74 + tau * p;
        let p = 0.254_829_6 + tau * p;
        0.5 * tau * p * exp(-x * x)
    }

    #[cfg(test)]
    mod tests {
        #[test]
        fn polynomials_match_the_library() {
            let (mut e, mut l, mut q) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..100_000 {
                let x = -80.0 + 160.0 * (i as f32 + 0.5) / 100_000.0;
                let exact = f64::from(x).exp();
                e = e.max(((f64::from(super::exp(x)) - exact) / exact).abs());
                let y = (x / 4.0).exp();
                if y.is_normal() {
                    let exact = f64::from(y).ln();
                    l = l.max((f64::from(super::ln(y)) - exact).abs() / exact.abs().max(1.0));
                }
                let t = 6.0 * i as f32 / 100_000.0;
                q = q.max((f64::from(super::upper_tail(t)) - mcl_filter::math::normal_upper_tail(f64::from(t))).abs());
            }
            // The tail's bound covers A&S's 1.5e-7 on erfc, f32 rounding and the reference's own 1.2e-7 relative error.
            assert!(e < 3e-7 && l < 3e-7 && q < 5e-7, "{e} {l} {q}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> MixtureParams {
        MixtureParams {
            z_hit: 0.7,
            z_short: 0.1,
            z_max: 0.1,
            z_rand: 0.1,
            sigma_hit: 0.2,
            lambda_short: 0.5,
            max_range_width: 0.1,
        }
    }

    #[test]
    fn beam_term_agrees_with_the_density() {
        let m = params().validate(10.0).unwrap();
        for z in [0.0, 0.3, 2.0, 9.95, 10.0, 50.0, f64::INFINITY] {
            let term = m.beam_term(z).unwrap();
            for g in [0.0, 1e-4, 0.5, 2.0, 9.9, 10.0, 12.0] {
                let a = m.density(z, g);
                let b = term.density(&m, g);
                assert!((a - b).abs() <= 1e-12 * a.max(1.0), "z {z} g {g}: {a} vs {b}");
            }
        }
        assert!(m.beam_term(f64::NAN).is_none() && m.beam_term(-1.0).is_none());
        assert_eq!(m.density(f64::NAN, 1.0), 0.0);
    }

    #[test]
    fn block_evaluation_matches_the_exact_one() {
        for p in [params(), MixtureParams { sigma_hit: 0.01, lambda_short: 1e-6, ..params() }] {
            let m = p.validate(10.0).unwrap();
            assert!(m.block_usable());
            let mut worst = 0.0f64;
            for i in 0..300 {
                let z = 10.5 * i as f64 / 300.0;
                let term = m.beam_term(z).unwrap();
                let mut terms = BeamTerms32::default();
                let (mut g, mut d) = (Vec::new(), Vec::new());
                let mut exact = 0.0;
                for j in 0..BLOCK - 3 {
                    let gj = (10.0 * (j as f64 + 0.5 + 0.37 * i as f64) / BLOCK as f64) % 10.0;
                    terms.push(&term);
                    g.push(gj as f32);
                    d.push((term.z - gj) as f32);
                    exact += m.density(z, gj).ln();
                }
                let fast = m.log_density_block(&terms.z, &terms.constant, &terms.short_numerator, &g, &d);
                let (hf, sf): (Vec<f32>, Vec<f32>) =
                    g.iter().map(|&v| m.expected_range_factors(f64::from(v))).map(|[a, b]| (a, b)).unzip();
                let factored =
                    m.log_density_block_factored(&terms.z, &terms.constant, &terms.short_numerator, &g, &d, &hf, &sf);
                worst = worst.max((factored - exact).abs() / exact.abs().max(1.0));
                // Per beam about 1e-6 of max(1, |ln p|).
                worst = worst.max((fast - exact).abs() / (BLOCK as f64 * exact.abs().max(1.0) / BLOCK as f64));
            }
            assert!(worst < 2e-5, "{p:?}: worst relative difference {worst}");
        }
    }

    #[test]
    fn log_density_survives_underflow() {
        let p = MixtureParams { z_hit: 1.0, z_short: 0.0, z_max: 0.0, z_rand: 0.0, sigma_hit: 0.1, ..params() };
        let m = p.validate(10.0).unwrap();
        let term = m.beam_term(9.5).unwrap();
        let l = term.log_density(&m, 5.0);
        // 45 σ away (e^(−1012.5) underflows) and far from both ends of the range: ln(1 / (σ√2π)) − 1012.5.
        let expected = (1.0 / (0.1 * TAU.sqrt())).ln() - 0.5 * 45.0 * 45.0;
        assert!((l - expected).abs() < 1e-9, "{l} vs {expected}");
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let check = |p: MixtureParams, field: &str| match p.validate(10.0) {
            Err(SensorParamsError::OutOfRange { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected an error on {field}, got {other:?}"),
        };
        check(MixtureParams { sigma_hit: 0.0, ..params() }, "sigma_hit");
        check(MixtureParams { lambda_short: -1.0, ..params() }, "lambda_short");
        assert!(matches!(params().validate(0.0), Err(SensorParamsError::OutOfRange { field: "max_range", .. })));
        check(MixtureParams { z_rand: -0.1, z_hit: 0.9, ..params() }, "z_rand");
        check(MixtureParams { max_range_width: 20.0, ..params() }, "max_range_width");
        assert!(matches!(
            MixtureParams { z_hit: 0.8, ..params() }.validate(10.0),
            Err(SensorParamsError::WeightsDoNotSumToOne { .. })
        ));
    }
}
