//! The likelihood-field laser model (Probabilistic Robotics §6.4, table 6.3; the default model of nav2_amcl and
//! beluga).
//!
//! Each beam's end point `eᵢ(x) = x ⊕ sensor ⊕ (zᵢ cos αᵢ, zᵢ sin αᵢ)` is scored by its distance `d` to the nearest
//! occupied cell (from the map's [`distance_transform`], clipped at `laser_likelihood_max_dist`), with a Gaussian
//! mixed with a uniform:
//!
//! ```text
//! f(d) = z_hit · N(min(d, d_max); 0, σ_hit²) + z_rand / R
//! ln p(o | x) = Σᵢ ln f(d(eᵢ(x)))        over the beams that are not max-range readings
//! ```
//!
//! - The beams are combined by the **proper product** of their likelihoods (the sum of their logarithms), as
//!   Probabilistic Robotics table 6.3 does. nav2_amcl instead sums cubes, `p = 1 + Σᵢ fᵢ³` (a heuristic that
//!   flattens the likelihood); this model does not.
//! - `N` is the normalised Gaussian density `exp(−d²/2σ²) / (σ√(2π))`, as in the book's `prob(dist, σ_hit)`;
//!   nav2_amcl omits the `1 / (σ√(2π))`, which changes the balance between z_hit and z_rand.
//! - Max-range readings are skipped, as nav2_amcl and table 6.3 do: they say nothing about where obstacles are.
//! - An end point outside the map scores `f(d_max)`, as nav2_amcl does.
//!
//! For speed the model stores `ln f` for every cell as `f32` in a table with a one-cell border holding the
//! outside value, so evaluating a pose is: one `sin_cos`, then per beam two multiply-adds per coordinate (the end
//! point in grid cells, with the beam's end point in the robot frame precomputed per reading), a clamp into the
//! bordered grid (which sends every outside end point to the border), one table look-up and one add, in eight
//! independent `f32` accumulators. End-point coordinates are computed in `f32`, exact to about 1e-4 cell for
//! maps up to a few thousand cells across, and the cell index by float arithmetic that moves cell boundaries by
//! at most 1e-3 cell; only end points that close to a cell boundary can land in the
//! neighbouring cell.
//!
//! **Not a density over readings.** `f` is a likelihood over poses: as a function of the range `z` of one beam it
//! does not integrate to one (it integrates to about one per wall the beam would cross, and more along walls).
//! For simulation, [`LikelihoodField::beam_density`] normalises it along each beam: a beam reads "no return" with
//! probability `z_max`, and otherwise its range has the density `(1 − z_max) · f(d(e(z))) / F` on `[0, R)`, with
//! `F = ∫₀^R f(d(e(z))) dz` computed exactly by walking the beam cell by cell ([`LfBeamDensity`]). The filter's
//! likelihood above leaves out the pose-dependent `F`, as every likelihood-field implementation does.

use super::{ScanGeometry, no_return_limit, select_beams, usable_sensor};
use crate::mixture::{SensorParamsError, check_non_negative, check_positive, check_unit_sum};
use crate::scan::RangeScan;
use mcl_filter::{Poses, SensorModel};
use mcl_geometry::{Grid, GridGeometry, OccupancyGrid, Point2, Pose2, distance_transform};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::sync::Arc;

/// Independent accumulators in the per-pose loop (enough for the compiler to vectorise the index arithmetic and
/// to hide the latency of the additions).
const LANES: usize = 8;

/// Parameters of the likelihood-field model, named as nav2_amcl names them. Validate them with
/// [`LikelihoodFieldParams::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LikelihoodFieldParams {
    /// Weight of the Gaussian around obstacles, z_hit (Probabilistic Robotics table 6.3; nav2_amcl `z_hit`).
    /// Default 0.9.
    pub z_hit: f64,
    /// Weight of random readings, z_rand, spread uniformly over `[0, R]` (PR table 6.3; nav2_amcl `z_rand`).
    /// Default 0.05.
    pub z_rand: f64,
    /// Probability of a max-range reading, z_max (PR table 6.3). The likelihood skips such beams, so z_max only
    /// sets the simulator's rate of "no return" readings and the normalised per-beam density. Default 0.05. The
    /// three weights must sum to one.
    pub z_max: f64,
    /// Standard deviation σ_hit of the Gaussian of the end point's distance to the nearest obstacle, metres (PR
    /// table 6.3; nav2_amcl `sigma_hit`). Default 0.2 (nav2's).
    pub sigma_hit: f64,
    /// Distances to obstacles are clipped at this value, metres, and end points outside the map score as if at
    /// it (nav2_amcl `laser_likelihood_max_dist`). Default 2.0 (nav2's).
    pub laser_likelihood_max_dist: f64,
    /// Maximum range R of the laser, metres; readings at or beyond it are max-range readings (nav2_amcl
    /// `laser_max_range`). Default 100 (nav2's).
    pub laser_max_range: f64,
    /// Number of evenly spaced beams used per scan ([`super::select_beams`]; nav2_amcl `max_beams`). Default 60.
    pub max_beams: usize,
}

impl Default for LikelihoodFieldParams {
    fn default() -> Self {
        Self {
            z_hit: 0.9,
            z_rand: 0.05,
            z_max: 0.05,
            sigma_hit: 0.2,
            laser_likelihood_max_dist: 2.0,
            laser_max_range: 100.0,
            max_beams: 60,
        }
    }
}

impl LikelihoodFieldParams {
    /// The laser at noise level `p` (a fraction): σ_hit = p · 1 m, z_rand = p, z_max = p / 2, z_hit the
    /// rest; other fields at their defaults. Valid for `0 < p ≤ 2/3`.
    pub fn at_noise_level(p: f64) -> Self {
        Self { z_hit: 1.0 - 1.5 * p, z_rand: p, z_max: 0.5 * p, sigma_hit: p, ..Self::default() }
    }

    /// Checks every field and builds the model for `map`: the distance transform and the per-cell table of
    /// `ln f` (module documentation).
    pub fn validate(&self, map: &OccupancyGrid) -> Result<LikelihoodField, SensorParamsError> {
        check_non_negative("z_hit", self.z_hit)?;
        check_non_negative("z_rand", self.z_rand)?;
        check_non_negative("z_max", self.z_max)?;
        check_unit_sum("z_hit + z_rand + z_max", &[self.z_hit, self.z_rand, self.z_max])?;
        check_positive("sigma_hit", self.sigma_hit)?;
        check_positive("laser_likelihood_max_dist", self.laser_likelihood_max_dist)?;
        check_positive("laser_max_range", self.laser_max_range)?;
        if self.max_beams == 0 {
            return Err(SensorParamsError::ZeroCount { field: "max_beams" });
        }
        if self.z_hit + self.z_rand <= 0.0 {
            return Err(SensorParamsError::OutOfRange {
                field: "z_max",
                value: self.z_max,
                expected: "< 1 (z_hit + z_rand must be positive)",
            });
        }
        if map.free_count() == 0 {
            return Err(SensorParamsError::NoFreeSpace);
        }
        let cells = (map.width() + 2) as f64 * (map.height() + 2) as f64;
        if cells > f64::from(1u32 << 30) || map.width().max(map.height()) + 2 >= 1 << 22 {
            return Err(SensorParamsError::OutOfRange {
                field: "map",
                value: cells,
                expected: "at most 2^30 cells and 2^22 a side (with a one-cell border) for the likelihood-field table",
            });
        }
        Ok(LikelihoodField::new(*self, map))
    }
}

/// The validated likelihood-field model (module documentation). Cheap to clone: the tables are shared.
#[derive(Clone, Debug)]
pub struct LikelihoodField {
    params: LikelihoodFieldParams,
    geometry: GridGeometry,
    /// Distance to the nearest occupied cell centre, metres (`+∞` without obstacles).
    distances: Arc<Grid<f32>>,
    /// `ln f` per cell of the bordered grid, `(height + 2)` rows of `width + 2`, padded with the outside value to
    /// a power-of-two length so that `index & mask` is always in bounds.
    table: Arc<[f32]>,
    mask: usize,
    /// Whether the table has fewer than 2²³ entries, so that [`float_index`] applies.
    float_index: bool,
    stride: usize,
    max_ix: f32,
    max_iy: f32,
    /// z_hit / (σ√(2π)), 1 / (2σ²), z_rand / R.
    hit_scale: f64,
    inv_two_sigma_sq: f64,
    rand_density: f64,
}

/// A scan conditioned for the likelihood field: each used beam's end point in the robot frame, in grid cells
/// (metres divided by the map's resolution), as two `f32` arrays. The arrays are padded to a multiple of eight
/// with end points at the robot's own position, whose contribution the per-pose loop takes back out, so that it
/// runs over whole chunks.
#[derive(Clone, Debug, Default)]
pub struct PreparedEndpoints {
    ex: Vec<f32>,
    ey: Vec<f32>,
    n_used: usize,
    n_skipped: usize,
    n_max: usize,
}

impl PreparedEndpoints {
    /// Number of beams scored (selected, valid and not max-range).
    pub fn len(&self) -> usize {
        self.n_used
    }

    /// Whether no beam is scored.
    pub fn is_empty(&self) -> bool {
        self.n_used == 0
    }

    /// Number of selected beams skipped for a NaN or negative range or a non-finite angle.
    pub fn n_skipped(&self) -> usize {
        self.n_skipped
    }

    /// Number of selected beams skipped as max-range readings.
    pub fn n_max(&self) -> usize {
        self.n_max
    }

    /// The end points in the robot frame, in grid cells (x, y).
    pub fn endpoints(&self) -> (&[f32], &[f32]) {
        (&self.ex[..self.n_used], &self.ey[..self.n_used])
    }
}

impl LikelihoodField {
    fn new(params: LikelihoodFieldParams, map: &OccupancyGrid) -> Self {
        let geometry = *map.geometry();
        let distances = distance_transform(map);
        let sigma = params.sigma_hit;
        let hit_scale = params.z_hit / (sigma * TAU.sqrt());
        let inv_two_sigma_sq = 1.0 / (2.0 * sigma * sigma);
        let rand_density = params.z_rand / params.laser_max_range;
        let f = |d: f64| {
            let d = d.min(params.laser_likelihood_max_dist);
            hit_scale * (-d * d * inv_two_sigma_sq).exp() + rand_density
        };
        let outside = f(params.laser_likelihood_max_dist).ln() as f32;
        let (w, h) = (geometry.width(), geometry.height());
        let stride = w + 2;
        let len = (stride * (h + 2)).next_power_of_two();
        let mut table = vec![outside; len];
        for (iy, row) in distances.data().chunks_exact(w).enumerate() {
            let dst = &mut table[(iy + 1) * stride + 1..(iy + 1) * stride + 1 + w];
            for (t, &d) in dst.iter_mut().zip(row) {
                *t = f(f64::from(d)).ln() as f32;
            }
        }
        Self {
            params,
            geometry,
            distances: Arc::new(distances),
            table: table.into(),
            mask: len - 1,
            float_index: stride * (h + 2) < 1 << 23,
            stride,
            max_ix: (w + 1) as f32,
            max_iy: (h + 1) as f32,
            hit_scale,
            inv_two_sigma_sq,
            rand_density,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &LikelihoodFieldParams {
        &self.params
    }

    /// The map's distance transform (metres to the nearest occupied cell centre).
    pub fn distances(&self) -> &Grid<f32> {
        &self.distances
    }

    /// Memory held by the look-up table, bytes.
    pub fn table_bytes(&self) -> usize {
        self.table.len() * std::mem::size_of::<f32>()
    }

    /// `f(d)` (module documentation) for a distance `d` in metres.
    #[inline]
    pub fn likelihood_at_distance(&self, d: f64) -> f64 {
        let d = d.min(self.params.laser_likelihood_max_dist);
        self.hit_scale * (-d * d * self.inv_two_sigma_sq).exp() + self.rand_density
    }

    /// `f` at a world point: the Gaussian of its cell's distance to the nearest obstacle plus the uniform, or
    /// `f(d_max)` outside the map (computed in `f64` from the distance transform, not from the table).
    pub fn endpoint_likelihood(&self, p: Point2) -> f64 {
        match self.distances.at_world(p) {
            Some(&d) => self.likelihood_at_distance(f64::from(d)),
            None => self.likelihood_at_distance(self.params.laser_likelihood_max_dist),
        }
    }

    /// The table entry of the bordered grid cell containing grid point `(gx, gy)` (already shifted by the
    /// border), clamping outside points onto the border.
    #[inline(always)]
    fn index(&self, gx: f32, gy: f32) -> u32 {
        floor_index(gx, self.max_ix) + floor_index(gy, self.max_iy) * self.stride as u32
    }

    /// `ln p(o | x)` for one pose (module documentation).
    #[inline]
    pub fn log_likelihood(&self, prepared: &PreparedEndpoints, pose: &Pose2) -> f64 {
        let frame = self.pose_frame(pose);
        if self.float_index { self.sum_at::<true>(prepared, frame) } else { self.sum_at::<false>(prepared, frame) }
    }

    /// What the beam loop needs from a pose: its position in bordered grid cells and the rotation into the grid,
    /// `(ax, ay, sin, cos)`.
    #[inline(always)]
    fn pose_frame(&self, pose: &Pose2) -> [f32; 4] {
        let g = self.geometry.world_to_grid(Point2::new(pose.x, pose.y));
        let (s, c) = sin_cos_f32(pose.theta - self.geometry.origin().theta);
        [(g.x + 1.0) as f32, (g.y + 1.0) as f32, s, c]
    }

    /// The beam loop for one pose frame; `FLOAT` computes the cell index in `f32` arithmetic ([`float_index`],
    /// tables below 2²³ entries), else with integers ([`floor_index`]).
    #[inline(always)]
    fn sum_at<const FLOAT: bool>(&self, prepared: &PreparedEndpoints, frame: [f32; 4]) -> f64 {
        let [ax, ay, s, c] = frame;
        let table: &[f32] = &self.table;
        if table.is_empty() {
            return 0.0;
        }
        // A power-of-two length: `i & mask` is in bounds, which the compiler can see, so the look-ups carry no
        // bounds check.
        let mask = table.len() - 1;
        let index = |gx: f32, gy: f32| {
            if FLOAT { float_index(gx, gy, self.max_ix, self.max_iy, self.stride as f32) } else { self.index(gx, gy) }
        };
        let mut acc = [0.0f32; LANES];
        for (cx, cy) in prepared.ex.chunks_exact(LANES).zip(prepared.ey.chunks_exact(LANES)) {
            // Indices first (straight-line arithmetic the compiler vectorises), then the look-ups.
            let mut idx = [0u32; LANES];
            for k in 0..LANES {
                idx[k] = index(ax + c * cx[k] - s * cy[k], ay + s * cx[k] + c * cy[k]);
            }
            // Through memory: built for AVX (`-C target-cpu=native`), the compiler otherwise keeps the eight indices
            // in one vector register, takes them out one by one and puts the eight loaded values back together
            // with a chain of inserts, which made that build twice as slow. The additions are the same either way.
            let idx = std::hint::black_box(idx);
            for k in 0..LANES {
                acc[k] += table[idx[k] as usize & mask];
            }
        }
        // The padding end points sit at the robot's position (prepare): take their look-ups back out.
        let padding = (prepared.ex.len() - prepared.n_used) as f32 * table[index(ax, ay) as usize & mask];
        let pairs = [acc[0] + acc[4], acc[1] + acc[5], acc[2] + acc[6], acc[3] + acc[7]];
        f64::from(((pairs[0] + pairs[2]) + (pairs[1] + pairs[3])) - padding)
    }

    /// The table indices the per-pose loop reads for `pose`, appended to `out`: for benchmarks that time the
    /// look-ups alone, and for tests.
    pub fn table_indices(&self, prepared: &PreparedEndpoints, pose: &Pose2, out: &mut Vec<u32>) {
        let g = self.geometry.world_to_grid(Point2::new(pose.x, pose.y));
        let (s, c) = sin_cos_f32(pose.theta - self.geometry.origin().theta);
        let (ax, ay) = ((g.x + 1.0) as f32, (g.y + 1.0) as f32);
        let (ex, ey) = prepared.endpoints();
        out.extend(ex.iter().zip(ey).map(|(&ex, &ey)| {
            let gx = ax + c * ex - s * ey;
            let gy = ay + s * ex + c * ey;
            let i = if self.float_index {
                float_index(gx, gy, self.max_ix, self.max_iy, self.stride as f32)
            } else {
                self.index(gx, gy)
            };
            (i as usize & self.mask) as u32
        }));
    }

    /// The table itself (bordered grid padded to a power of two; see [`LikelihoodField::table_indices`]).
    pub fn table(&self) -> &[f32] {
        &self.table
    }

    /// The normalised density of one beam's range from the sensor pose `sensor` (world frame) along the world
    /// heading `heading` (module documentation).
    pub fn beam_density(&self, sensor: &Pose2, heading: f64) -> LfBeamDensity {
        let mut d = LfBeamDensity::empty(self.params.z_max, self.params.laser_max_range);
        self.fill_beam_density(sensor.position(), heading, &mut d);
        d
    }

    fn fill_beam_density(&self, origin: Point2, heading: f64, out: &mut LfBeamDensity) {
        out.segments.clear();
        out.cumulative.clear();
        let res = self.geometry.resolution();
        let g0 = self.geometry.world_to_grid(origin);
        let (s, c) = self.geometry.world_to_grid_angle(heading).sin_cos();
        let outside = self.likelihood_at_distance(self.params.laser_likelihood_max_dist);
        let (w, h) = (self.geometry.width(), self.geometry.height());
        let mut push = |t0: f64, t1: f64, v: f64| {
            if t1 > t0 {
                out.segments.push(Segment { start: t0 * res, end: t1 * res, value: v });
            }
        };
        let len = self.params.laser_max_range / res;
        walk_cells(w, h, g0, Point2::new(c, s), len, |t0, t1, cell| {
            let v = match cell {
                Some((ix, iy)) => self.likelihood_at_distance(f64::from(self.distances[(ix, iy)])),
                None => outside,
            };
            push(t0, t1, v);
        });
        let mut acc = 0.0;
        for seg in &out.segments {
            acc += seg.value * (seg.end - seg.start);
            out.cumulative.push(acc);
        }
        out.normaliser = acc;
    }

    /// Draws a scan `o ~ p(o | x)` from the normalised per-beam densities (module documentation) with the given
    /// geometry; "no return" reads exactly the maximum range.
    pub fn simulate<R: Rng + ?Sized>(&self, pose: &Pose2, geometry: &ScanGeometry, rng: &mut R) -> RangeScan {
        let sensor = pose.compose(&geometry.sensor_in_robot);
        let mut density = LfBeamDensity::empty(self.params.z_max, self.params.laser_max_range);
        let ranges = (0..geometry.n_beams)
            .map(|i| {
                self.fill_beam_density(sensor.position(), sensor.theta + geometry.angle(i), &mut density);
                density.sample(rng)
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

impl SensorModel for LikelihoodField {
    type Reading = RangeScan;
    type Prepared = PreparedEndpoints;

    /// Selects `max_beams` evenly spaced beams, skips max-range readings and invalid beams (the reading policy of
    /// [`super`]), and stores each remaining end point in the robot frame, in grid cells.
    fn prepare(&self, scan: &RangeScan) -> PreparedEndpoints {
        let mut p = PreparedEndpoints::default();
        let Some(sensor) = usable_sensor(scan) else {
            p.n_skipped = scan.len().min(self.params.max_beams);
            return p;
        };
        let limit = no_return_limit(scan, self.params.laser_max_range);
        let inv_res = 1.0 / self.geometry.resolution();
        for i in select_beams(scan.len(), self.params.max_beams) {
            let r = scan.ranges[i];
            let angle = sensor.theta + scan.angle(i);
            if r.is_nan() || r < 0.0 || !angle.is_finite() {
                p.n_skipped += 1;
                continue;
            }
            if r >= limit {
                p.n_max += 1;
                continue;
            }
            let (s, c) = angle.sin_cos();
            p.ex.push(((sensor.x + r * c) * inv_res) as f32);
            p.ey.push(((sensor.y + r * s) * inv_res) as f32);
        }
        p.n_used = p.ex.len();
        let padded = p.n_used.next_multiple_of(LANES);
        p.ex.resize(padded, 0.0);
        p.ey.resize(padded, 0.0);
        p
    }

    /// Poses are taken sixteen at a time: their frames (the trigonometry, a long dependency chain) are computed
    /// together first, so that they overlap instead of stalling each pose's beam loop.
    fn log_likelihoods(&self, prepared: &PreparedEndpoints, poses: Poses<'_>, out: &mut [f64]) {
        const GROUP: usize = 16;
        let n = out.len().min(poses.len());
        let mut start = 0;
        while start < n {
            let end = (start + GROUP).min(n);
            let mut frames = [[0.0f32; 4]; GROUP];
            for (f, i) in frames.iter_mut().zip(start..end) {
                *f = self.pose_frame(&Pose2 { x: poses.x[i], y: poses.y[i], theta: poses.theta[i] });
            }
            for (o, f) in out[start..end].iter_mut().zip(&frames) {
                *o = if self.float_index {
                    self.sum_at::<true>(prepared, *f)
                } else {
                    self.sum_at::<false>(prepared, *f)
                };
            }
            start = end;
        }
    }
}

/// `⌊v⌋` of `v` clamped into `[0, max]` (`max < 2²²`; NaN counts as 0), in straight-line `f32` and integer
/// arithmetic that vectorises (Rust's saturating `as` conversion does not, on baseline x86-64).
///
/// Rounding `v + ½ + 2⁻¹⁰` to the nearest integer gives `⌊v⌋ + 1` except for the last thousandth of each cell,
/// which goes to the next cell: cell boundaries move by at most 1e-3 cell, within the precision of the `f32` end
/// points. The sum with 2²³ lies in [2²³, 2²⁴), where the spacing of `f32` is 1, so the addition does the rounding
/// and the integer lands in the mantissa bits.
#[inline(always)]
fn floor_index(v: f32, max: f32) -> u32 {
    #[allow(clippy::manual_clamp)] // `max` then `min` maps NaN to 0, where `clamp` would keep it.
    let v = v.max(0.0).min(max);
    (((v + 0.500_976_56) + 8_388_608.0).to_bits() & 0x007f_ffff).wrapping_sub(1)
}

/// `(sin θ, cos θ)` rounded to `f32`, by polynomials after reduction to `[−π/4, π/4]` (the library's `sin_cos` for
/// `|θ| > 10⁵`, where the reduction would lose digits): the per-pose trigonometry of the likelihood field, whose
/// end points are computed in `f32` anyway. The polynomials' truncation error is below 1e-12.
#[inline(always)]
fn sin_cos_f32(theta: f64) -> (f32, f32) {
    if theta.is_nan() || theta.abs() > 1e5 {
        let (s, c) = theta.sin_cos();
        return (s as f32, c as f32);
    }
    // Round to the nearest integer by adding and subtracting 1.5 · 2⁵² (`round` is a library call on baseline
    // x86-64).
    let k = (theta * std::f64::consts::FRAC_2_PI + 6_755_399_441_055_744.0) - 6_755_399_441_055_744.0;
    // π/2 in two parts, so that k · π/2 is subtracted to full precision for the k that can occur.
    let r = (theta - k * std::f64::consts::FRAC_PI_2) - k * 6.123_233_995_736_766e-17;
    let r2 = r * r;
    // Taylor series to r¹³ and r¹⁴: with |r| ≤ π/4 the next terms are below 1e-12.
    let sin = r
        * (1.0
            + r2 * (-1.0 / 6.0
                + r2 * (1.0 / 120.0
                    + r2 * (-1.0 / 5040.0
                        + r2 * (1.0 / 362_880.0 + r2 * (-1.0 / 39_916_800.0 + r2 * (1.0 / 6_227_020_800.0)))))));
    let cos = 1.0
        + r2 * (-0.5
            + r2 * (1.0 / 24.0
                + r2 * (-1.0 / 720.0
                    + r2 * (1.0 / 40_320.0
                        + r2 * (-1.0 / 3_628_800.0 + r2 * (1.0 / 479_001_600.0 - r2 * (1.0 / 87_178_291_200.0)))))));
    // Quadrant q = k mod 4, without branches: odd quadrants swap sine and cosine; the sine is negative in
    // quadrants 2 and 3, the cosine in 1 and 2.
    // Written as exact arithmetic with 0/1 factors rather than selects, which the compiler turns into branches.
    let q = (k as i64) & 3;
    let odd = (q & 1) as f64;
    let (s, c) = (sin * (1.0 - odd) + cos * odd, cos * (1.0 - odd) + sin * odd);
    let s = s * (1.0 - 2.0 * ((q >> 1) & 1) as f64);
    let c = c * (1.0 - 2.0 * (((q + 1) >> 1) & 1) as f64);
    (s as f32, c as f32)
}

/// The bordered table index `⌊gy⌋ · stride + ⌊gx⌋` of a grid point, both coordinates clamped into the bordered
/// grid (NaN counts as 0), all in `f32` arithmetic: the floors as in [`floor_index`] but kept as floats (exact
/// integers below 2²³), the index as a float (exact below 2²³ entries, which the caller guarantees), and its
/// integer from the mantissa bits. On baseline x86-64 this is a dozen vector instructions per four beams.
#[inline(always)]
fn float_index(gx: f32, gy: f32, max_x: f32, max_y: f32, stride: f32) -> u32 {
    const MAGIC: f32 = 8_388_608.0;
    let floor = |v: f32, max: f32| {
        // `max` then `min` maps NaN to 0 (f32::max returns the non-NaN operand).
        #[allow(clippy::manual_clamp)]
        let v = v.max(0.0).min(max);
        ((v + 0.500_976_56) + MAGIC) - (MAGIC + 1.0)
    };
    let index = floor(gy, max_y) * stride + floor(gx, max_x);
    (index + MAGIC).to_bits() & 0x007f_ffff
}

/// One piece of a beam over which the likelihood field is constant: ranges `[start, end)` in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Segment {
    start: f64,
    end: f64,
    value: f64,
}

/// The normalised density of one beam's range under the likelihood field (module documentation): the point mass
/// `z_max` at the maximum range R, and `(1 − z_max) · f(z) / F` on `[0, R)`, with `f` piecewise constant over the
/// cells the beam crosses.
#[derive(Clone, Debug, PartialEq)]
pub struct LfBeamDensity {
    segments: Vec<Segment>,
    cumulative: Vec<f64>,
    normaliser: f64,
    z_max: f64,
    max_range: f64,
}

impl LfBeamDensity {
    fn empty(z_max: f64, max_range: f64) -> Self {
        Self { segments: Vec::new(), cumulative: Vec::new(), normaliser: 0.0, z_max, max_range }
    }

    /// `F = ∫₀^R f(z) dz`, metres times likelihood.
    pub fn normaliser(&self) -> f64 {
        self.normaliser
    }

    /// The probability of a max-range reading, z_max.
    pub fn max_mass(&self) -> f64 {
        self.z_max
    }

    /// The unnormalised likelihood `f(z)` along the beam (0 outside `[0, R)`).
    pub fn likelihood(&self, z: f64) -> f64 {
        if !(z >= 0.0 && z < self.max_range) {
            return 0.0;
        }
        // The last segment starting at or before z.
        let k = self.segments.partition_point(|s| s.start <= z);
        if k == 0 { 0.0 } else { self.segments[k - 1].value }
    }

    /// The density of a range `z ∈ [0, R)`, `(1 − z_max) · f(z) / F` (the point mass at R is [`Self::max_mass`]).
    pub fn density(&self, z: f64) -> f64 {
        if self.normaliser > 0.0 { (1.0 - self.z_max) * self.likelihood(z) / self.normaliser } else { 0.0 }
    }

    /// Draws a range: R with probability z_max, else by inversion of the piecewise-linear CDF.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        if rng.random::<f64>() < self.z_max || self.normaliser.is_nan() || self.normaliser <= 0.0 {
            return self.max_range;
        }
        let u = rng.random::<f64>() * self.normaliser;
        let k = self.cumulative.partition_point(|&c| c <= u).min(self.segments.len() - 1);
        let seg = self.segments[k];
        let before = if k == 0 { 0.0 } else { self.cumulative[k - 1] };
        let z = seg.start + (u - before) / seg.value;
        z.clamp(seg.start, seg.end).min(self.max_range * (1.0 - f64::EPSILON))
    }
}

/// Walks the ray `g0 + t·d` (grid units, `d` a unit vector) for `t ∈ [0, len]` and calls `visit(t0, t1, cell)`
/// for consecutive pieces, with `cell = Some((ix, iy))` inside the `width × height` grid and `None` outside, in
/// order and covering `[0, len]` (the traversal of Amanatides & Woo, Eurographics 1987).
fn walk_cells(
    width: usize,
    height: usize,
    g0: Point2,
    d: Point2,
    len: f64,
    mut visit: impl FnMut(f64, f64, Option<(usize, usize)>),
) {
    if len.is_nan() || len <= 0.0 {
        return;
    }
    if !(g0.x.is_finite() && g0.y.is_finite() && d.x.is_finite() && d.y.is_finite()) {
        visit(0.0, len, None);
        return;
    }
    let (w, h) = (width as f64, height as f64);
    let (mut t_in, mut t_out) = (0.0f64, len);
    for (o, dir, size) in [(g0.x, d.x, w), (g0.y, d.y, h)] {
        if dir != 0.0 {
            let (t1, t2) = ((0.0 - o) / dir, (size - o) / dir);
            t_in = t_in.max(t1.min(t2));
            t_out = t_out.min(t1.max(t2));
        } else if !(o >= 0.0 && o < size) {
            t_out = -1.0;
        }
    }
    if t_in.is_nan() || t_out.is_nan() || t_in >= t_out {
        visit(0.0, len, None);
        return;
    }
    visit(0.0, t_in, None);
    let px = g0.x + d.x * t_in;
    let py = g0.y + d.y * t_in;
    let mut ix = (px.floor() as isize).clamp(0, width as isize - 1);
    let mut iy = (py.floor() as isize).clamp(0, height as isize - 1);
    let next = |i: isize, o: f64, dir: f64| {
        if dir > 0.0 {
            ((i + 1) as f64 - o) / dir
        } else if dir < 0.0 {
            (i as f64 - o) / dir
        } else {
            f64::INFINITY
        }
    };
    let (sx, sy) = (if d.x > 0.0 { 1 } else { -1 }, if d.y > 0.0 { 1 } else { -1 });
    let mut tx = next(ix, g0.x, d.x);
    let mut ty = next(iy, g0.y, d.y);
    let mut t = t_in;
    loop {
        let t_next = tx.min(ty).min(t_out).max(t);
        visit(t, t_next, Some((ix as usize, iy as usize)));
        if t_next >= t_out {
            break;
        }
        if tx <= ty {
            ix += sx;
            tx = next(ix, g0.x, d.x);
        } else {
            iy += sy;
            ty = next(iy, g0.y, d.y);
        }
        if ix < 0 || iy < 0 || ix >= width as isize || iy >= height as isize {
            // Rounding left the grid a hair before t_out: the rest of the inside part is outside.
            visit(t_next, t_out, None);
            break;
        }
        t = t_next;
    }
    visit(t_out, len, None);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floor_index_is_the_floor_away_from_cell_boundaries() {
        for i in 0..400_000 {
            let v = i as f32 * 0.01037;
            let frac = v - v.floor();
            if frac < 0.999 {
                assert_eq!(floor_index(v, 5000.0), v.floor() as u32, "{v}");
            } else {
                assert!(floor_index(v, 5000.0) - v.floor() as u32 <= 1, "{v}");
            }
        }
        assert_eq!(floor_index(-3.0, 10.0), 0);
        assert_eq!(floor_index(f32::NAN, 10.0), 0);
        assert_eq!(floor_index(1e30, 10.0), 10);
        assert_eq!(floor_index(f32::NEG_INFINITY, 10.0), 0);
        assert_eq!(floor_index(7.0, 10.0), 7);
    }

    #[test]
    fn fast_sin_cos_matches_the_library() {
        for i in 0..100_000 {
            let t = -20.0 + 40.0 * i as f64 / 100_000.0;
            let (s, c) = sin_cos_f32(t);
            assert!((f64::from(s) - t.sin()).abs() < 1e-7 && (f64::from(c) - t.cos()).abs() < 1e-7, "{t}");
        }
        for t in [1e6, -3e7, f64::NAN, f64::INFINITY] {
            let (s, c) = sin_cos_f32(t);
            assert!((s.is_nan() && t.is_nan() || !t.is_finite()) || (f64::from(s) - t.sin()).abs() < 1e-7, "{t}");
            assert!(c.is_nan() || (f64::from(c) - t.cos()).abs() < 1e-7);
        }
    }

    #[test]
    fn float_index_matches_the_integer_one() {
        let (mx, my, stride) = (1598.0, 1209.0, 1599.0);
        for i in 0..200_000 {
            let gx = -50.0 + i as f32 * 0.00937;
            let gy = 1300.0 - i as f32 * 0.00711;
            let a = float_index(gx, gy, mx, my, stride);
            let b = floor_index(gx, mx) + floor_index(gy, my) * stride as u32;
            assert_eq!(a, b, "{gx} {gy}");
        }
        assert_eq!(float_index(f32::NAN, f32::NAN, mx, my, stride), 0);
        assert_eq!(float_index(1e30, -1e30, mx, my, stride), 1598);
    }

    #[test]
    fn walk_cells_covers_the_ray_in_order() {
        for (g0, angle, len) in [
            (Point2::new(0.5, 0.5), 0.3, 20.0),
            (Point2::new(-3.0, 2.5), 0.0, 10.0),
            (Point2::new(4.5, 2.5), 2.0, 7.0),
            (Point2::new(2.0, 2.0), std::f64::consts::FRAC_PI_4, 3.0),
            (Point2::new(9.0, 9.0), -2.5, 4.0),
            (Point2::new(-1.0, -1.0), -1.0, 4.0),
        ] {
            let d = Point2::new(angle.cos(), angle.sin());
            let mut pieces = Vec::new();
            walk_cells(5, 4, g0, d, len, |a, b, c| pieces.push((a, b, c)));
            let mut t = 0.0;
            for &(a, b, c) in &pieces {
                assert!((a - t).abs() < 1e-9 && b >= a, "{pieces:?}");
                if let Some((ix, iy)) = c {
                    // The midpoint of the piece lies in the cell.
                    let m = 0.5 * (a + b);
                    let (px, py) = (g0.x + d.x * m, g0.y + d.y * m);
                    if b - a > 1e-9 {
                        assert_eq!((px.floor() as usize, py.floor() as usize), (ix, iy), "{pieces:?}");
                    }
                }
                t = b;
            }
            assert!((t - len).abs() < 1e-9, "{pieces:?}");
        }
    }
}
