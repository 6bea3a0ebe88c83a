//! The sonar ring model: a ring of ultrasonic transducers (12 by default, 24 on a B21), each a cone, scored with
//! the four-part beam mixture of [`crate::mixture`] (the article's §2.2 and §6.4; Probabilistic Robotics §6.3).
//!
//! Transducer `i` sits on a ring of radius `ring_radius` around the sensor origin, facing outwards along its beam
//! angle `αᵢ` (the reading's `angle_min + i · angle_increment`, in the sensor frame `sensor_in_robot`). A sonar
//! echo comes from the nearest surface anywhere in its cone, so the expected range is
//!
//! ```text
//! g(x, αᵢ) = min over the cone  [αᵢ − opening/2, αᵢ + opening/2]  of the ray-cast range
//! ```
//!
//! computed by one of two back-ends:
//!
//! - **on line**: `rays_per_cone` rays evenly spread across the cone, edges included, each cast exactly through the
//!   map's cells, and the minimum taken (a surface narrower than the gap between two rays can be missed);
//! - **range table**: the minimum over the heading bins of a [`RangeTable`] whose centres lie within half the
//!   opening (rounded to the nearest bin) of the transducer's axis, read at the cell containing the transducer.
//!
//! The readings then follow the mixture `p(z | g)`, with the sonar's defaults: wider noise (σ_hit = 0.3 m) and
//! frequent max-range failures (z_max = 0.2), which model specular reflections that send the echo away from the
//! transducer. Transducers are combined by the product of eq. (11), in log space. Readings follow the reading
//! policy of [`crate::laser`] (NaN or negative skipped, `+∞` or beyond range is a max-range reading).

use crate::laser::beam::check_table;
use crate::laser::{RaycastBackend, no_return_limit, usable_sensor};
use crate::mixture::{
    BLOCK, BeamTerm, BeamTerms32, Mixture, MixtureParams, SensorParamsError, check_non_negative, check_positive,
};
use crate::scan::RangeScan;
use mcl_filter::{Poses, SensorModel};
use mcl_geometry::{BlockMask, OccupancyGrid, Point2, Pose2, RangeTable, RangeTableConfig, RayCastConfig};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::sync::Arc;

/// Parameters of the sonar ring model. Mixture fields are named as nav2_amcl names the laser's. Validate them
/// with [`SonarParams::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SonarParams {
    /// The four-part beam mixture of each transducer, with wide noise and frequent max-range failures (specular
    /// reflections). Default: z_hit 0.6, z_short 0.1, z_max 0.2, z_rand 0.1, σ_hit 0.3 m, λ_short 0.5 /m and a
    /// 0.1 m max-range band.
    pub mixture: MixtureParams,
    /// Maximum range R of a transducer, metres. Default 8 (Polaroid transducers of the B21 reach about 10 m).
    pub sonar_max_range: f64,
    /// Number of transducers the simulator places evenly around the ring, starting straight ahead. Default 12
    /// (the article's, §6.4); 24 for a B21.
    pub n_transducers: usize,
    /// Radius of the ring, metres (transducers sit on it, facing outwards). Default 0.25 (a B21's body).
    pub ring_radius: f64,
    /// Full opening angle of each transducer's cone, degrees. Default 15.
    pub cone_opening_deg: f64,
    /// Rays cast across each cone by the on-line back-end (at least 1; 1 casts the axis only). Default 5.
    pub rays_per_cone: usize,
    /// How the expected ranges are obtained. Default on line.
    pub backend: RaycastBackend,
    /// Which cells stop rays.
    pub raycast: RayCastConfig,
}

impl Default for SonarParams {
    fn default() -> Self {
        Self {
            mixture: MixtureParams {
                z_hit: 0.6,
                z_short: 0.1,
                z_max: 0.2,
                z_rand: 0.1,
                sigma_hit: 0.3,
                lambda_short: 0.5,
                max_range_width: 0.1,
            },
            sonar_max_range: 8.0,
            n_transducers: 12,
            ring_radius: 0.25,
            cone_opening_deg: 15.0,
            rays_per_cone: 5,
            backend: RaycastBackend::Online,
            raycast: RayCastConfig::default(),
        }
    }
}

impl SonarParams {
    /// The sonar at noise level `p`: σ_hit = p · 1 m, z_rand = p, z_max = p / 2, z_short =
    /// [`crate::laser::beam::NOISE_LEVEL_Z_SHORT`], z_hit the rest; the geometry at its defaults.
    pub fn at_noise_level(p: f64) -> Self {
        let d = Self::default();
        Self { mixture: d.mixture.at_noise_level(p), ..d }
    }

    fn check(&self, map: &OccupancyGrid) -> Result<Mixture, SensorParamsError> {
        let mixture = self.mixture.validate_named(self.sonar_max_range, "sonar_max_range")?;
        if self.n_transducers == 0 {
            return Err(SensorParamsError::ZeroCount { field: "n_transducers" });
        }
        if self.rays_per_cone == 0 {
            return Err(SensorParamsError::ZeroCount { field: "rays_per_cone" });
        }
        check_non_negative("ring_radius", self.ring_radius)?;
        check_positive("cone_opening_deg", self.cone_opening_deg)?;
        if self.cone_opening_deg >= 180.0 {
            return Err(SensorParamsError::OutOfRange {
                field: "cone_opening_deg",
                value: self.cone_opening_deg,
                expected: "< 180",
            });
        }
        if let RaycastBackend::RangeTable { angle_bins: 0 } = self.backend {
            return Err(SensorParamsError::ZeroCount { field: "backend.angle_bins" });
        }
        if let RaycastBackend::CompressedTable { .. } = self.backend {
            return Err(SensorParamsError::Unsupported(
                "the sonar's cones read the full range table or cast on line, not the compressed table",
            ));
        }
        if map.free_count() == 0 {
            return Err(SensorParamsError::NoFreeSpace);
        }
        Ok(mixture)
    }

    /// Checks every field and builds the model for `map` (with the range-table back-end, the table too).
    pub fn validate(&self, map: &OccupancyGrid) -> Result<SonarModel, SensorParamsError> {
        let mixture = self.check(map)?;
        let table = match self.backend {
            RaycastBackend::Online | RaycastBackend::CompressedTable { .. } => None,
            RaycastBackend::RangeTable { angle_bins } => Some(Arc::new(RangeTable::build(
                map,
                &RangeTableConfig { angle_bins, max_range: self.sonar_max_range, raycast: self.raycast },
            )?)),
        };
        Ok(SonarModel::new(*self, mixture, map, table))
    }

    /// Like [`SonarParams::validate`] with a range table built before (for the same map and ray-cast
    /// configuration, up to at least `sonar_max_range`); `backend` is set from it.
    pub fn validate_with_table(
        &self,
        map: &OccupancyGrid,
        table: Arc<RangeTable>,
    ) -> Result<SonarModel, SensorParamsError> {
        let params = Self { backend: RaycastBackend::RangeTable { angle_bins: table.angle_bins() }, ..*self };
        let mixture = params.check(map)?;
        check_table(&table, map, &self.raycast, self.sonar_max_range)?;
        Ok(SonarModel::new(params, mixture, map, Some(table)))
    }
}

/// The validated sonar ring model (module documentation).
#[derive(Clone, Debug)]
pub struct SonarModel {
    params: SonarParams,
    mixture: Mixture,
    mask: Arc<BlockMask>,
    table: Option<Arc<RangeTable>>,
    /// Ray offsets across a cone, radians, and their cos/sin.
    cone_offsets: Vec<f64>,
    cone_cos: Vec<f64>,
    cone_sin: Vec<f64>,
    /// Half the cone in range-table bins.
    half_cone_bins: usize,
    yaw_cos: f64,
    yaw_sin: f64,
}

/// A sonar reading conditioned for the model: per used transducer, its position and axis in the robot frame and
/// the reading's density constants.
#[derive(Clone, Debug, Default)]
pub struct PreparedSonar {
    pos_x: Vec<f64>,
    pos_y: Vec<f64>,
    /// Axis heading in the robot frame.
    heading: Vec<f64>,
    /// Axis direction in the robot frame rotated into the grid's axes.
    dir_x: Vec<f64>,
    dir_y: Vec<f64>,
    terms: Vec<BeamTerm>,
    terms32: BeamTerms32,
    n_skipped: usize,
}

impl PreparedSonar {
    /// Number of transducers used.
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Whether no transducer is used.
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// Number of transducers skipped for a NaN or negative range or a non-finite angle.
    pub fn n_skipped(&self) -> usize {
        self.n_skipped
    }
}

impl SonarModel {
    fn new(params: SonarParams, mixture: Mixture, map: &OccupancyGrid, table: Option<Arc<RangeTable>>) -> Self {
        let opening = params.cone_opening_deg.to_radians();
        let n = params.rays_per_cone;
        let cone_offsets: Vec<f64> = if n == 1 {
            vec![0.0]
        } else {
            (0..n).map(|k| -0.5 * opening + opening * k as f64 / (n - 1) as f64).collect()
        };
        let (cone_sin, cone_cos) = cone_offsets.iter().map(|a| a.sin_cos()).unzip();
        let half_cone_bins =
            table.as_ref().map_or(0, |t| (0.5 * opening * t.angle_bins() as f64 / TAU).round() as usize);
        let (yaw_sin, yaw_cos) = map.geometry().origin().theta.sin_cos();
        Self {
            params,
            mixture,
            mask: Arc::new(map.block_mask(&params.raycast)),
            table,
            cone_offsets,
            cone_cos,
            cone_sin,
            half_cone_bins,
            yaw_cos,
            yaw_sin,
        }
    }

    /// The parameters.
    pub fn params(&self) -> &SonarParams {
        &self.params
    }

    /// The per-transducer mixture.
    pub fn mixture(&self) -> &Mixture {
        &self.mixture
    }

    /// The exact range of a single ray from `origin` (world) along the world heading `heading`.
    pub fn cast(&self, origin: Point2, heading: f64) -> f64 {
        self.mask.cast(origin, heading, self.params.sonar_max_range)
    }

    /// The exact on-line expected range of a transducer at `origin` (world) with axis along the world heading
    /// `heading`: the minimum over the cone's rays.
    pub fn cone_range(&self, origin: Point2, heading: f64) -> f64 {
        let r = self.params.sonar_max_range;
        self.cone_offsets.iter().map(|o| self.mask.cast(origin, heading + o, r)).fold(r, f64::min)
    }

    /// The expected range through the model's back-end of a transducer at `origin` (world) with axis `heading`.
    pub fn expected_range(&self, origin: Point2, heading: f64) -> f64 {
        match &self.table {
            None => self.cone_range(origin, heading),
            Some(t) => match t.cell_row(origin) {
                Some(row) => self.table_cone_min(t, row, heading),
                None => 0.0,
            },
        }
    }

    #[inline]
    fn table_cone_min(&self, table: &RangeTable, row: &[u16], heading: f64) -> f64 {
        let bins = table.angle_bins();
        let centre = table.bin_of(heading);
        let half = self.half_cone_bins.min(bins / 2);
        let mut best = u16::MAX;
        // (centre − half + k) mod bins for k = 0..=2·half, without going negative and with one division.
        let mut b = (centre + bins - half) % bins;
        for _ in 0..=2 * half {
            best = best.min(row.get(b).copied().unwrap_or(0));
            b += 1;
            if b == bins {
                b = 0;
            }
        }
        table.decode(best)
    }

    /// The expected range read from `table` in the row of the transducer's cell (`None`: the cell is not free, range
    /// 0) along `heading`.
    #[inline(always)]
    fn table_range(&self, table: &RangeTable, row: Option<&[u16]>, heading: f64) -> f64 {
        row.map_or(0.0, |row| self.table_cone_min(table, row, heading).min(self.params.sonar_max_range))
    }

    /// Where prepared transducer `i` sits when the robot is at `pose` (heading sine `s`, cosine `c`).
    #[inline(always)]
    fn transducer_origin(&self, prepared: &PreparedSonar, i: usize, pose: &Pose2, s: f64, c: f64) -> Point2 {
        let (px, py) = (prepared.pos_x[i], prepared.pos_y[i]);
        Point2::new(pose.x + c * px - s * py, pose.y + s * px + c * py)
    }

    /// The expected range of prepared transducer `i` from `pose` through the model's back-end.
    #[inline(always)]
    fn transducer_range(&self, prepared: &PreparedSonar, i: usize, pose: &Pose2, s: f64, c: f64) -> f64 {
        let max_range = self.params.sonar_max_range;
        let origin = self.transducer_origin(prepared, i, pose, s, c);
        match &self.table {
            None => {
                let g0 = self.mask.geometry().world_to_grid(origin);
                let (dx, dy) = (prepared.dir_x[i], prepared.dir_y[i]);
                // Axis in the grid frame, then each cone ray rotated from it.
                let (ax, ay) = (c * dx - s * dy, s * dx + c * dy);
                let mut g = max_range;
                for (&oc, &os) in self.cone_cos.iter().zip(&self.cone_sin) {
                    let d = Point2::new(oc * ax - os * ay, os * ax + oc * ay);
                    g = g.min(self.mask.cast_grid(g0, d, max_range));
                }
                g
            }
            Some(t) => self.table_range(t, t.cell_row(origin), pose.theta + prepared.heading[i]),
        }
    }

    /// `ln p(o | x)` for one pose, the densities evaluated in blocks by [`Mixture::log_density_block`] (`f32`,
    /// about 1e-6 per transducer from [`SonarModel::log_likelihood_exact`]).
    pub fn log_likelihood(&self, prepared: &PreparedSonar, pose: &Pose2) -> f64 {
        if !self.mixture.block_usable() {
            return self.log_likelihood_exact(prepared, pose);
        }
        let (s, c) = pose.theta.sin_cos();
        let t32 = &prepared.terms32;
        let n = prepared.len();
        let mut g = [0.0f32; BLOCK];
        let mut d = [0.0f32; BLOCK];
        let mut sum = 0.0;
        let mut start = 0;
        let mut rows: [Option<&[u16]>; BLOCK] = [None; BLOCK];
        let mut r = [0.0f64; BLOCK];
        while start < n {
            let end = (start + BLOCK).min(n);
            let r = &mut r[..end - start];
            if let Some(t) = &self.table {
                // The rows of the whole block first: every transducer reads its own cell's row, and for a pose away
                // from the others (a dual sample) each is a cache miss; found together, their misses overlap.
                for (row, i) in rows.iter_mut().zip(start..end) {
                    *row = t.cell_row(self.transducer_origin(prepared, i, pose, s, c));
                }
                for ((r, &row), i) in r.iter_mut().zip(&rows).zip(start..end) {
                    *r = self.table_range(t, row, pose.theta + prepared.heading[i]);
                }
            } else {
                for (r, i) in r.iter_mut().zip(start..end) {
                    *r = self.transducer_range(prepared, i, pose, s, c);
                }
            }
            for (k, (&r, i)) in r.iter().zip(start..end).enumerate() {
                g[k] = r as f32;
                d[k] = (prepared.terms[i].z - r) as f32;
            }
            let m = end - start;
            sum += self.mixture.log_density_block(
                &t32.z[start..end],
                &t32.constant[start..end],
                &t32.short_numerator[start..end],
                &g[..m],
                &d[..m],
            );
            start = end;
        }
        sum
    }

    /// `ln p(o | x)` for one pose in `f64`, transducer by transducer with [`BeamTerm::log_density`].
    pub fn log_likelihood_exact(&self, prepared: &PreparedSonar, pose: &Pose2) -> f64 {
        let (s, c) = pose.theta.sin_cos();
        (0..prepared.len())
            .map(|i| prepared.terms[i].log_density(&self.mixture, self.transducer_range(prepared, i, pose, s, c)))
            .sum()
    }

    /// Draws a reading `o ~ p(o | x)`: `n_transducers` transducers evenly around the ring starting straight ahead,
    /// each reading the mixture's sample around its exact on-line cone range.
    pub fn simulate<R: Rng + ?Sized>(&self, pose: &Pose2, rng: &mut R) -> RangeScan {
        let n = self.params.n_transducers;
        let increment = TAU / n as f64;
        let ranges = (0..n)
            .map(|i| {
                let a = i as f64 * increment;
                let (s, c) = a.sin_cos();
                let origin =
                    pose.transform_point(Point2::new(self.params.ring_radius * c, self.params.ring_radius * s));
                let g = self.cone_range(origin, pose.theta + a);
                self.mixture.sample(g, rng)
            })
            .collect();
        RangeScan {
            angle_min: 0.0,
            angle_increment: increment,
            max_range: self.params.sonar_max_range,
            sensor_in_robot: Pose2::IDENTITY,
            ranges,
        }
    }

    /// The transducer poses (robot frame) of a reading, as the model uses them.
    pub fn transducer_poses(&self, reading: &RangeScan) -> Vec<Pose2> {
        let sensor = reading.sensor_in_robot;
        (0..reading.len())
            .map(|i| {
                let a = reading.angle(i);
                let (s, c) = a.sin_cos();
                let p = sensor.transform_point(Point2::new(self.params.ring_radius * c, self.params.ring_radius * s));
                Pose2::new(p.x, p.y, sensor.theta + a)
            })
            .collect()
    }
}

impl SensorModel for SonarModel {
    type Reading = RangeScan;
    type Prepared = PreparedSonar;

    fn prepare(&self, reading: &RangeScan) -> PreparedSonar {
        let mut p = PreparedSonar::default();
        let Some(sensor) = usable_sensor(reading) else {
            p.n_skipped = reading.len();
            return p;
        };
        let limit = no_return_limit(reading, self.params.sonar_max_range);
        let max_range = self.params.sonar_max_range;
        for i in 0..reading.len() {
            let a = reading.angle(i);
            let r = reading.ranges[i];
            let r = if r >= limit { max_range } else { r };
            let term = match (a.is_finite(), self.mixture.beam_term(r)) {
                (true, Some(t)) => t,
                _ => {
                    p.n_skipped += 1;
                    continue;
                }
            };
            let (s, c) = a.sin_cos();
            let pos = sensor.transform_point(Point2::new(self.params.ring_radius * c, self.params.ring_radius * s));
            let heading = sensor.theta + a;
            let (hs, hc) = heading.sin_cos();
            p.pos_x.push(pos.x);
            p.pos_y.push(pos.y);
            p.heading.push(heading);
            p.dir_x.push(self.yaw_cos * hc + self.yaw_sin * hs);
            p.dir_y.push(-self.yaw_sin * hc + self.yaw_cos * hs);
            p.terms32.push(&term);
            p.terms.push(term);
        }
        p
    }

    fn log_likelihoods(&self, prepared: &PreparedSonar, poses: Poses<'_>, out: &mut [f64]) {
        for (((o, &x), &y), &theta) in out.iter_mut().zip(poses.x).zip(poses.y).zip(poses.theta) {
            *o = self.log_likelihood(prepared, &Pose2 { x, y, theta });
        }
    }
}
