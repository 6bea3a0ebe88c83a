//! The laser beam model of the article (§2.2, eqs. 10–11, Fig. 3b) and Probabilistic Robotics (table 6.1).
//!
//! For a pose `x` and a scan `o = (o₁, …, o_K)` (after subsampling to `max_beams` evenly spaced beams, §6.4), each
//! beam `i` has the expected range `gᵢ = g(x, αᵢ)`, the distance from the sensor along the beam's world heading to
//! the first blocking cell of the map, and the beams are combined by the product of eq. (11), in log space:
//!
//! ```text
//! ln p(o | x) = Σᵢ ln p(oᵢ | gᵢ)
//! ```
//!
//! with `p(z | g)` the four-part mixture of [`crate::mixture`] (Gaussian hit, exponential short reading, max-range
//! band, uniform). `g(x, α)` comes from one of two back-ends ([`RaycastBackend`]):
//!
//! - **on line**: exact cell traversal through a [`BlockMask`] ([`BlockMask::cast_grid`], the loop of
//!   [`BlockMask::cast_fan`]): the beam directions are precomputed per reading, so a pose costs one `sin_cos` and
//!   one traversal per beam;
//! - **range table**: a [`RangeTable`] read at the cell containing the sensor and the heading bin nearest each beam
//!   (the article's precomputed distances, 16.9× faster in its §6.4). A sensor outside the free space then sees
//!   range 0 in every direction, as the on-line cast from inside an obstacle does;
//! - **compressed table**: a [`CompressedRangeTable`] (the walls met along parallel lanes of each heading bin):
//!   the beam snaps to its nearest bin, the sensor keeps its position up to half a cell across the beam, and the
//!   table takes a fraction of the full table's memory on a building map, at the cost of a binary search per beam.
//!
//! The expected ranges of a block of beams are cast or looked up first, then their densities are evaluated
//! together by [`Mixture::log_density_block`] (`f32`, vectorised, about 1e-6 per beam from the `f64` reference
//! [`BeamModel::log_likelihood_exact`]); the table back-end also reads the density's `g`-only factors from a
//! per-code table, so that a beam costs a look-up, one exponential and one logarithm.
//!
//! [`BeamModel::simulate`] draws a scan `o ~ p(o | x)` from the same mixture around the exact (on-line) ray-cast
//! range, whatever the back-end. To simulate a sensor that differs from the filter's model (people blocking beams:
//! a high `z_short`), validate a second parameter set for the simulator.

use super::{RaycastBackend, ScanGeometry, no_return_limit, select_beams, usable_sensor};
use crate::mixture::{BLOCK, BeamTerm, BeamTerms32, Mixture, MixtureParams, SensorParamsError};
use crate::scan::RangeScan;
use mcl_filter::{Poses, SensorModel};
use mcl_geometry::{
    BlockMask, CompressedRangeTable, OccupancyGrid, Point2, Pose2, RangeTable, RangeTableConfig, RayCastConfig,
};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::ops::Range;
use std::sync::Arc;

/// The z_short used by [`BeamModelParams::at_noise_level`] (and the sonar's): a fixed 5% of unexpected short
/// readings, independent of the noise level (the noise law of docs/experiments.md sets only σ, z_rand and z_max).
pub const NOISE_LEVEL_Z_SHORT: f64 = 0.05;

/// Parameters of the laser beam model, named as nav2_amcl names them where the concept is the same. Validate them
/// with [`BeamModelParams::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BeamModelParams {
    /// The four-part beam mixture (nav2_amcl's `z_hit`, `z_short`, `z_max`, `z_rand`, `sigma_hit`,
    /// `lambda_short`). Default: z_hit 0.8, z_short 0.1, z_max 0.05, z_rand 0.05, σ_hit 0.2 m and λ_short 0.1 /m
    /// (nav2's σ and λ), a 0.1 m max-range band. The four weights must sum to one (nav2's defaults, 0.5 + 0.05 +
    /// 0.05 + 0.5, do not).
    pub mixture: MixtureParams,
    /// Maximum range R of the laser, metres (PR's z_max; nav2_amcl `laser_max_range`, which must be given here:
    /// nav2's −1 "use the scan's" has no equivalent). Default 100 (nav2's).
    pub laser_max_range: f64,
    /// Number of evenly spaced beams used per scan ([`super::select_beams`]; nav2_amcl `max_beams`). Default 60,
    /// the article's 60 beams over 180° (§6.4).
    pub max_beams: usize,
    /// How the expected ranges are obtained. Default on line.
    pub backend: RaycastBackend,
    /// Which cells stop rays (default: occupied and unknown cells; leaving the map gives the maximum range).
    pub raycast: RayCastConfig,
}

impl Default for BeamModelParams {
    fn default() -> Self {
        Self {
            mixture: MixtureParams {
                z_hit: 0.8,
                z_short: 0.1,
                z_max: 0.05,
                z_rand: 0.05,
                sigma_hit: 0.2,
                lambda_short: 0.1,
                max_range_width: 0.1,
            },
            laser_max_range: 100.0,
            max_beams: 60,
            backend: RaycastBackend::Online,
            raycast: RayCastConfig::default(),
        }
    }
}

impl BeamModelParams {
    /// The laser at noise level `p` (a fraction, 0.01 = 1%): σ_hit = p · 1 m, z_rand = p, z_max = p / 2,
    /// z_short = [`NOISE_LEVEL_Z_SHORT`] and z_hit the rest; the other fields at their defaults. Valid for
    /// `0 < p ≤ (1 − 0.05) / 1.5 ≈ 0.63` (beyond, z_hit would be negative and validation names it).
    pub fn at_noise_level(p: f64) -> Self {
        let d = Self::default();
        Self { mixture: d.mixture.at_noise_level(p), ..d }
    }

    fn check(&self, map: &OccupancyGrid) -> Result<Mixture, SensorParamsError> {
        let mixture = self.mixture.validate_named(self.laser_max_range, "laser_max_range")?;
        if self.max_beams == 0 {
            return Err(SensorParamsError::ZeroCount { field: "max_beams" });
        }
        if let RaycastBackend::RangeTable { angle_bins: 0 } | RaycastBackend::CompressedTable { angle_bins: 0 } =
            self.backend
        {
            return Err(SensorParamsError::ZeroCount { field: "backend.angle_bins" });
        }
        if map.free_count() == 0 {
            return Err(SensorParamsError::NoFreeSpace);
        }
        Ok(mixture)
    }

    /// Checks every field and builds the model for `map`: the ray-casting mask, and for the range-table back-end
    /// the table itself (cast once for every free cell and heading bin: seconds and hundreds of megabytes for a
    /// building; build it once and share it with [`BeamModelParams::validate_with_table`]).
    pub fn validate(&self, map: &OccupancyGrid) -> Result<BeamModel, SensorParamsError> {
        let mixture = self.check(map)?;
        let cfg = |angle_bins| RangeTableConfig { angle_bins, max_range: self.laser_max_range, raycast: self.raycast };
        let (table, compressed) = match self.backend {
            RaycastBackend::Online => (None, None),
            RaycastBackend::RangeTable { angle_bins } => {
                (Some(Arc::new(RangeTable::build(map, &cfg(angle_bins))?)), None)
            }
            RaycastBackend::CompressedTable { angle_bins } => {
                (None, Some(Arc::new(CompressedRangeTable::build(map, &cfg(angle_bins))?)))
            }
        };
        Ok(BeamModel::new(*self, mixture, map, table, compressed))
    }

    /// Like [`BeamModelParams::validate`] with the range-table back-end, reusing a table built before (for the same
    /// map, ray-cast configuration, and a maximum range at least `laser_max_range`); `backend` is set from it.
    pub fn validate_with_table(
        &self,
        map: &OccupancyGrid,
        table: Arc<RangeTable>,
    ) -> Result<BeamModel, SensorParamsError> {
        let params = Self { backend: RaycastBackend::RangeTable { angle_bins: table.angle_bins() }, ..*self };
        let mixture = params.check(map)?;
        check_table(&table, map, &self.raycast, self.laser_max_range)?;
        Ok(BeamModel::new(params, mixture, map, Some(table), None))
    }
}

/// Checks that a range table was built for `map`, with `raycast`, up to at least `max_range`.
pub(crate) fn check_table(
    table: &RangeTable,
    map: &OccupancyGrid,
    raycast: &RayCastConfig,
    max_range: f64,
) -> Result<(), SensorParamsError> {
    if !table.is_for_map(map) {
        return Err(SensorParamsError::TableMismatch("it was built for another map"));
    }
    if table.config().raycast != *raycast {
        return Err(SensorParamsError::TableMismatch("its ray-cast configuration differs from the model's"));
    }
    if table.config().max_range < max_range {
        return Err(SensorParamsError::TableMismatch("its maximum range is shorter than the model's"));
    }
    Ok(())
}

/// The validated laser beam model (module documentation). Cheap to clone: the mask and table are shared.
#[derive(Clone, Debug)]
pub struct BeamModel {
    params: BeamModelParams,
    mixture: Mixture,
    mask: Arc<BlockMask>,
    table: Option<Arc<RangeTable>>,
    /// The compressed table of the compressed back-end.
    compressed: Option<Arc<CompressedRangeTable>>,
    /// With the table back-end, [`Mixture::expected_range_factors`] of every table code.
    code_factors: Option<Arc<[[f32; 2]]>>,
    /// cos and sin of the map's yaw, to rotate robot-frame directions into the grid frame.
    yaw_cos: f64,
    yaw_sin: f64,
}

/// A scan conditioned for the beam model: the used beams' directions and the reading-dependent constants of
/// their densities (see [`BeamTerm`]), as structure of arrays.
#[derive(Clone, Debug, Default)]
pub struct PreparedBeams {
    /// Sensor position in the robot frame.
    sensor: Point2,
    /// Beam direction in the robot frame rotated into the grid's axes (unit vectors), for on-line casting.
    dir_x: Vec<f64>,
    dir_y: Vec<f64>,
    /// Beam heading in the robot frame (sensor yaw + beam angle), for the range table's bins.
    heading: Vec<f64>,
    /// The same headings in range-table bins (`heading · bins / 2π`), for the table back-end's bin arithmetic.
    heading_bins: Vec<f64>,
    terms: Vec<BeamTerm>,
    /// The same constants in `f32`, for the block evaluator.
    terms32: BeamTerms32,
    /// Σᵢ ln p(oᵢ | 0): the log-likelihood of a sensor outside the table's free space.
    blocked_log_likelihood: f64,
    n_skipped: usize,
    n_max: usize,
}

impl PreparedBeams {
    /// Number of beams used.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Whether no beam is used.
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Number of selected beams skipped for a NaN or negative range or a non-finite angle.
    pub fn n_skipped(&self) -> usize {
        self.n_skipped
    }

    /// Number of used beams that are max-range readings.
    pub fn n_max(&self) -> usize {
        self.n_max
    }

    /// The used beams' headings in the robot frame, radians.
    pub fn headings(&self) -> &[f64] {
        &self.heading
    }

    /// The used beams' readings, clamped to the maximum range.
    pub fn readings(&self) -> impl Iterator<Item = f64> + '_ {
        self.terms.iter().map(|t| t.z)
    }
}

impl BeamModel {
    fn new(
        params: BeamModelParams,
        mixture: Mixture,
        map: &OccupancyGrid,
        table: Option<Arc<RangeTable>>,
        compressed: Option<Arc<CompressedRangeTable>>,
    ) -> Self {
        let (yaw_sin, yaw_cos) = map.geometry().origin().theta.sin_cos();
        let code_factors =
            table.as_ref().map(|t| (0..=u16::MAX).map(|c| mixture.expected_range_factors(t.decode(c))).collect());
        Self {
            params,
            mixture,
            mask: Arc::new(map.block_mask(&params.raycast)),
            table,
            compressed,
            code_factors,
            yaw_cos,
            yaw_sin,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &BeamModelParams {
        &self.params
    }

    /// The per-beam mixture.
    pub fn mixture(&self) -> &Mixture {
        &self.mixture
    }

    /// The maximum range, metres.
    pub fn max_range(&self) -> f64 {
        self.params.laser_max_range
    }

    /// The range table of the table back-end.
    pub fn range_table(&self) -> Option<&Arc<RangeTable>> {
        self.table.as_ref()
    }

    /// The compressed table of the compressed back-end.
    pub fn compressed_table(&self) -> Option<&Arc<CompressedRangeTable>> {
        self.compressed.as_ref()
    }

    /// The ray-casting mask (used on line, and by the simulator whatever the back-end).
    pub fn block_mask(&self) -> &BlockMask {
        &self.mask
    }

    /// The exact on-line expected range from `origin` along the world heading `heading`.
    pub fn cast(&self, origin: Point2, heading: f64) -> f64 {
        self.mask.cast(origin, heading, self.params.laser_max_range)
    }

    /// The expected ranges `gᵢ(x)` of the prepared beams from `pose` through the model's back-end, into `out`
    /// (one per used beam).
    ///
    /// # Panics
    /// If `out.len() != prepared.len()` (a caller bug).
    pub fn expected_ranges(&self, prepared: &PreparedBeams, pose: &Pose2, out: &mut [f64]) {
        assert_eq!(out.len(), prepared.len(), "expected_ranges: out and the prepared beams differ in length");
        let mut i = 0;
        self.for_each_expected(prepared, pose, |_, g| {
            out[i] = g;
            i += 1;
        });
        if i == 0 {
            // Sensor outside the table's free space.
            out.fill(0.0);
        }
    }

    /// Calls `f(beam_index, g)` for every used beam; with the table back-end and a sensor outside the free space,
    /// calls nothing.
    #[inline(always)]
    fn for_each_expected(&self, prep: &PreparedBeams, pose: &Pose2, mut f: impl FnMut(usize, f64)) {
        let (s, c) = pose.theta.sin_cos();
        let sensor =
            Point2::new(pose.x + c * prep.sensor.x - s * prep.sensor.y, pose.y + s * prep.sensor.x + c * prep.sensor.y);
        let max_range = self.params.laser_max_range;
        if let Some(ct) = &self.compressed {
            if let Some(g) = ct.free_grid_point(sensor) {
                for (i, &h) in prep.heading.iter().enumerate() {
                    f(i, ct.range_grid(g, ct.bin_of(pose.theta + h)));
                }
            }
            return;
        }
        match &self.table {
            None => {
                let g0 = self.mask.geometry().world_to_grid(sensor);
                for (i, (&dx, &dy)) in prep.dir_x.iter().zip(&prep.dir_y).enumerate() {
                    let d = Point2::new(c * dx - s * dy, s * dx + c * dy);
                    f(i, self.mask.cast_grid(g0, d, max_range));
                }
            }
            Some(table) => {
                if let Some(row) = table.cell_row(sensor) {
                    for (i, &h) in prep.heading.iter().enumerate() {
                        let code = row.get(table.bin_of(pose.theta + h)).copied().unwrap_or(0);
                        f(i, table.decode(code));
                    }
                }
            }
        }
    }

    /// `ln p(o | x)` for one pose. The densities are evaluated in blocks of [`BLOCK`] beams by
    /// [`Mixture::log_density_block`] (`f32`, vectorised; about 1e-6 per beam from the exact value) after the
    /// block's expected ranges are cast or looked up; [`BeamModel::log_likelihood_exact`] is the `f64` reference.
    pub fn log_likelihood(&self, prepared: &PreparedBeams, pose: &Pose2) -> f64 {
        if !self.mixture.block_usable() {
            return self.log_likelihood_exact(prepared, pose);
        }
        let n = prepared.len();
        let max_range = self.params.laser_max_range;
        let t32 = &prepared.terms32;
        let mut g = [0.0f32; BLOCK];
        let mut d = [0.0f32; BLOCK];
        let mut sum = 0.0;
        let mut start = 0;
        if let (Some(table), Some(factors)) = (&self.table, &self.code_factors) {
            // Range table: the g-only factors of each code are precomputed, so the densities cost one exponential
            // and one logarithm per beam. The beam headings do not depend on the sensor's position, so a sensor at
            // the robot's centre needs no trigonometry at all.
            let sensor = if prepared.sensor == Point2::new(0.0, 0.0) {
                Point2::new(pose.x, pose.y)
            } else {
                let (s, c) = pose.theta.sin_cos();
                Point2::new(
                    pose.x + c * prepared.sensor.x - s * prepared.sensor.y,
                    pose.y + s * prepared.sensor.x + c * prepared.sensor.y,
                )
            };
            let Some(row) = table.cell_row(sensor) else { return prepared.blocked_log_likelihood };
            let mut hf = [0.0f32; BLOCK];
            let mut sf = [0.0f32; BLOCK];
            let bins = table.angle_bins();
            let nb = bins as f64;
            // The nearest bin of θ + hᵢ is ⌊(θ + hᵢ) · bins / 2π + ½⌋ mod bins. With hᵢ in (−π, π] and |θ| ≤ 2π,
            // shifting by two turns makes the argument lie in [bins/2, 3.5 bins], so the floor is a truncation and
            // the modulo at most three subtractions (other headings take `bin_of`).
            let base = pose.theta * nb / TAU + 0.5 + 2.0 * nb;
            let fast_bins = pose.theta.abs() <= TAU;
            let quantum = table.quantum();
            let max_code = table.encode(max_range);
            while start < n {
                let end = (start + BLOCK).min(n);
                let m = end - start;
                let beams = prepared.heading_bins[start..end].iter().zip(&prepared.terms[start..end]);
                for (k, (&hb, t)) in beams.enumerate().take(m) {
                    let b = if fast_bins {
                        shifted_bin(base, hb, bins)
                    } else {
                        table.bin_of(pose.theta + prepared.heading[start + k])
                    };
                    // Codes beyond the model's maximum range (a table cast farther) read as that range.
                    let code = row.get(b).copied().unwrap_or(0).min(max_code);
                    let r = f64::from(code) * quantum;
                    let [a, s] = factors.get(usize::from(code)).copied().unwrap_or([1.0, 1.0]);
                    g[k] = r as f32;
                    d[k] = (t.z - r) as f32;
                    hf[k] = a;
                    sf[k] = s;
                }
                sum += self.mixture.log_density_block_factored(
                    &t32.z[start..end],
                    &t32.constant[start..end],
                    &t32.short_numerator[start..end],
                    &g[..m],
                    &d[..m],
                    &hf[..m],
                    &sf[..m],
                );
                start = end;
            }
            return sum;
        }
        let (s, c) = pose.theta.sin_cos();
        let sensor = Point2::new(
            pose.x + c * prepared.sensor.x - s * prepared.sensor.y,
            pose.y + s * prepared.sensor.x + c * prepared.sensor.y,
        );
        if let Some(ct) = &self.compressed {
            let Some(g0) = ct.free_grid_point(sensor) else { return prepared.blocked_log_likelihood };
            // The nearest bins as on the full table's path.
            let bins = ct.angle_bins();
            let nb = bins as f64;
            let base = pose.theta * nb / TAU + 0.5 + 2.0 * nb;
            let fast_bins = pose.theta.abs() <= TAU;
            let (hb, h) = (&prepared.heading_bins, &prepared.heading);
            let mut b = [0usize; BLOCK];
            return self.sum_blocks(prepared, |beams, out| {
                let b = &mut b[..beams.len()];
                for (b, i) in b.iter_mut().zip(beams) {
                    *b = if fast_bins { shifted_bin(base, hb[i], bins) } else { ct.bin_of(pose.theta + h[i]) };
                }
                ct.ranges_grid(g0, b, out);
            });
        }
        let g0 = self.mask.geometry().world_to_grid(sensor);
        let (dx, dy) = (&prepared.dir_x, &prepared.dir_y);
        self.sum_blocks(prepared, |beams, out| {
            for (o, i) in out.iter_mut().zip(beams) {
                *o = self.mask.cast_grid(g0, Point2::new(c * dx[i] - s * dy[i], s * dx[i] + c * dy[i]), max_range);
            }
        })
    }

    /// `Σᵢ ln p(oᵢ | gᵢ)` over the prepared beams, evaluated in blocks of [`BLOCK`] beams by
    /// [`Mixture::log_density_block`] (the on-line and compressed-table paths); `ranges(beams, out)` writes the
    /// expected ranges `gᵢ` of a block of beams.
    #[inline(always)]
    fn sum_blocks(&self, prepared: &PreparedBeams, mut ranges: impl FnMut(Range<usize>, &mut [f64])) -> f64 {
        let n = prepared.len();
        let t32 = &prepared.terms32;
        let (mut g, mut d, mut r) = ([0.0f32; BLOCK], [0.0f32; BLOCK], [0.0f64; BLOCK]);
        let mut sum = 0.0;
        let mut start = 0;
        while start < n {
            let end = (start + BLOCK).min(n);
            let (gb, db, rb) = (&mut g[..end - start], &mut d[..end - start], &mut r[..end - start]);
            ranges(start..end, rb);
            for ((gk, dk), (t, &r)) in gb.iter_mut().zip(db.iter_mut()).zip(prepared.terms[start..end].iter().zip(&*rb))
            {
                *gk = r as f32;
                *dk = (t.z - r) as f32;
            }
            sum += self.mixture.log_density_block(
                &t32.z[start..end],
                &t32.constant[start..end],
                &t32.short_numerator[start..end],
                gb,
                db,
            );
            start = end;
        }
        sum
    }

    /// `ln p(o | x)` for one pose in `f64`, beam by beam with [`BeamTerm::log_density`]: the reference the fast
    /// [`BeamModel::log_likelihood`] is tested against, and its fallback when the block evaluator does not apply.
    pub fn log_likelihood_exact(&self, prepared: &PreparedBeams, pose: &Pose2) -> f64 {
        let mut sum = 0.0;
        let mut seen = false;
        self.for_each_expected(prepared, pose, |i, g| {
            sum += prepared.terms[i].log_density(&self.mixture, g);
            seen = true;
        });
        if seen || prepared.is_empty() { sum } else { prepared.blocked_log_likelihood }
    }

    /// The (z, g) pairs of a scan taken at a known pose, one per used beam: the input of the EM fit
    /// ([`crate::em::fit_mixture`]).
    pub fn beam_samples(&self, scan: &RangeScan, pose: &Pose2, out: &mut Vec<crate::em::BeamSample>) {
        let prepared = self.prepare(scan);
        let mut g = vec![0.0; prepared.len()];
        self.expected_ranges(&prepared, pose, &mut g);
        out.extend(prepared.terms.iter().zip(&g).map(|(t, &g)| crate::em::BeamSample { z: t.z, g }));
    }

    /// Draws a scan `o ~ p(o | x)` with the given geometry: per beam, the mixture's sample around the exact
    /// on-line ray-cast range from the sensor pose `x ⊕ sensor_in_robot`. Max-range failures read exactly the
    /// maximum range, which is also the scan's `max_range`.
    pub fn simulate<R: Rng + ?Sized>(&self, pose: &Pose2, geometry: &ScanGeometry, rng: &mut R) -> RangeScan {
        let sensor = pose.compose(&geometry.sensor_in_robot);
        let ranges = (0..geometry.n_beams)
            .map(|i| {
                let g = self.cast(sensor.position(), sensor.theta + geometry.angle(i));
                self.mixture.sample(g, rng)
            })
            .collect();
        RangeScan {
            angle_min: geometry.angle_min,
            angle_increment: geometry.angle_increment,
            max_range: self.params.laser_max_range,
            sensor_in_robot: geometry.sensor_in_robot,
            ranges,
        }
    }
}

impl SensorModel for BeamModel {
    type Reading = RangeScan;
    type Prepared = PreparedBeams;

    /// Selects `max_beams` evenly spaced beams, applies the reading policy of [`super`] (NaN and negative ranges
    /// skipped, `+∞` and ranges beyond the limits read as max range), and precomputes each beam's direction and
    /// density constants.
    fn prepare(&self, scan: &RangeScan) -> PreparedBeams {
        let mut p = PreparedBeams::default();
        let Some(sensor) = usable_sensor(scan) else {
            p.n_skipped = scan.len().min(self.params.max_beams);
            return p;
        };
        p.sensor = sensor.position();
        let limit = no_return_limit(scan, self.params.laser_max_range);
        let max_range = self.params.laser_max_range;
        for i in select_beams(scan.len(), self.params.max_beams) {
            let heading = sensor.theta + scan.angle(i);
            let r = scan.ranges[i];
            let r = if r >= limit { max_range } else { r };
            let term = match (heading.is_finite(), self.mixture.beam_term(r)) {
                (true, Some(t)) => t,
                _ => {
                    p.n_skipped += 1;
                    continue;
                }
            };
            if term.z >= max_range {
                p.n_max += 1;
            }
            let (hs, hc) = heading.sin_cos();
            // Rotate by the map's −yaw so that the per-pose rotation lands in the grid frame.
            p.dir_x.push(self.yaw_cos * hc + self.yaw_sin * hs);
            p.dir_y.push(-self.yaw_sin * hc + self.yaw_cos * hs);
            p.heading.push(heading);
            // Wrapped into (−π, π] (bins are periodic), so the bin arithmetic of the table path stays in range.
            let wrapped = mcl_geometry::wrap_angle(heading);
            let bins = match (&self.table, &self.compressed) {
                (Some(t), _) => t.angle_bins(),
                (None, Some(t)) => t.angle_bins(),
                (None, None) => 0,
            };
            p.heading_bins.push(wrapped * bins as f64 / TAU);
            p.blocked_log_likelihood += term.log_density(&self.mixture, 0.0);
            p.terms32.push(&term);
            p.terms.push(term);
        }
        p
    }

    fn log_likelihoods(&self, prepared: &PreparedBeams, poses: Poses<'_>, out: &mut [f64]) {
        for (((o, &x), &y), &theta) in out.iter_mut().zip(poses.x).zip(poses.y).zip(poses.theta) {
            *o = self.log_likelihood(prepared, &Pose2 { x, y, theta });
        }
    }
}

/// The nearest of `bins` heading bins to `θ + h`, from `base = θ · bins / 2π + ½ + 2 · bins` and
/// `hb = h · bins / 2π` with `|θ| ≤ 2π` and `h` in (−π, π]: the argument then lies in [bins/2, 3.5 bins], so the
/// floor is a truncation and the modulo at most three subtractions.
#[inline(always)]
fn shifted_bin(base: f64, hb: f64, bins: usize) -> usize {
    let mut b = (base + hb) as i64 as usize;
    for _ in 0..3 {
        if b >= bins {
            b -= bins;
        }
    }
    b
}
