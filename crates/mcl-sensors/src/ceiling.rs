//! The upward-pointed ceiling camera of the article's §2.7 and §6.3 (Minerva in the Smithsonian, Figs. 8, 9, 19).
//!
//! A grey ceiling mosaic registered to the map (a `Grid<f32>` of brightness in [0, 1], as `mcl_maps::load_mosaic`
//! or `mcl_maps::museum_ceiling` give it) is what the camera sees. Since the ceiling height is unknown, only the
//! centre region of the image is used (§2.7): the reading `o ∈ [0, 1]` is the mean brightness of a small window of
//! `w × w` mosaic pixels around the robot's position. The window means `m̄(c)` of every mosaic cell `c` are computed
//! once, with a summed-area table (a box filter; at the mosaic's edges the window is cut to the pixels that exist).
//!
//! # Measurement model
//!
//! For a pose `x` over mosaic cell `c(x)`, heading-independent,
//!
//! ```text
//! p(o | x) = (1 − z_occl) · N_[0,1](o; m̄(c(x)), σ) + z_occl · U(o; 0, 1),       o ∈ [0, 1],
//! ```
//!
//! where `N_[0,1]` is the normal density truncated to [0, 1] (brightness cannot leave that range, so the density
//! integrates to one over the readings) and the uniform is an occlusion: a hand over the lens or dirt on it, which
//! the article's museum data is full of (§6.3). Poses outside the mosaic see an unknown ceiling: `p(o | x) = U(o)`,
//! the same for every reading. Readings outside [0, 1] are clamped into it, and a NaN reading is uninformative
//! (log-likelihood 0 everywhere); [`CeilingCamera::check_reading`] reports both as errors for callers who want them.
//!
//! # Dual sampler
//!
//! [`CeilingDualSampler`] draws from `q̄(x | o) = p(o | x) / π(o)` exactly, over the state space `S` = the mosaic's
//! cells (optionally only those whose centre lies in a map's free space) × headings `[−π, π)`, with `π(x)` uniform
//! over `S`. As `p(o | x)` is constant inside a mosaic cell, per reading it weighs every cell by `p(o | c)`, draws a
//! cell by binary search in the cumulative weights, a position uniformly inside the cell and a uniform heading: the
//! positions whose brightness matches the reading (Fig. 19). Its density is exact,
//!
//! ```text
//! q̄(x | o) = p(o | c(x)) / (Σ_c p(o | c) · A · 2π)    for x over an included cell (A = cell area), else 0,
//! ```
//!
//! and `π(o) = Σ_c p(o | c) / n_cells` ([`CeilingDualSampler::log_evidence`]), so that `q̄ = p(o | x) / π(o)`
//! normalised over `S`.

use mcl_filter::math::normal_cdf;
use mcl_filter::{DualSampler, Poses, Rng, SensorModel};
use mcl_geometry::{Grid, GridGeometry, OccupancyGrid, Point2, Pose2};
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};
use thiserror::Error;

/// Why a ceiling camera could not be made or a reading was refused.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CeilingError {
    /// A parameter was out of range.
    #[error("ceiling camera: {field} = {value} is out of range ({expected})")]
    OutOfRange {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A mosaic pixel was not a brightness in [0, 1].
    #[error("ceiling mosaic: pixel ({ix}, {iy}) has brightness {value}, expected a number in [0, 1]")]
    BadPixel {
        /// Column.
        ix: usize,
        /// Row (from the bottom).
        iy: usize,
        /// The value found.
        value: f32,
    },
    /// A reading was not a brightness in [0, 1].
    #[error("ceiling reading: brightness {0} is not a number in [0, 1]")]
    BadReading(f64),
    /// The free-space mask left no mosaic cell.
    #[error("ceiling dual sampler: no mosaic cell centre lies in the map's free space")]
    NoFreeCell,
}

/// Parameters of the ceiling camera; see the module documentation for the model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CeilingParams {
    /// Side of the centre window in mosaic pixels, odd (default 3: the mean of 3 × 3 pixels).
    pub window_px: u32,
    /// `σ`: standard deviation of the brightness noise before truncation to [0, 1], in (0, 1] (default 0.05).
    pub sigma: f64,
    /// `z_occl`: probability that the reading is an occlusion, uniform over [0, 1] (default 0.1).
    pub z_occlusion: f64,
}

impl Default for CeilingParams {
    fn default() -> Self {
        Self { window_px: 3, sigma: 0.05, z_occlusion: 0.1 }
    }
}

impl CeilingParams {
    /// Checks every field and the mosaic (every pixel finite and in [0, 1]), precomputes the window means and
    /// returns the model.
    pub fn validate(&self, mosaic: Grid<f32>) -> Result<CeilingCamera, CeilingError> {
        let bad = |field, value: f64, expected| Err(CeilingError::OutOfRange { field, value, expected });
        if self.window_px.is_multiple_of(2) {
            return bad("window_px", f64::from(self.window_px), "odd and at least 1");
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0 && self.sigma <= 1.0) {
            return bad("sigma", self.sigma, "in (0, 1]");
        }
        if !(0.0..=1.0).contains(&self.z_occlusion) {
            return bad("z_occlusion", self.z_occlusion, "in [0, 1]");
        }
        let geometry = *mosaic.geometry();
        if let Some(i) = mosaic.data().iter().position(|v| !(0.0..=1.0).contains(v)) {
            let (ix, iy) = geometry.cell_of_index(i);
            return Err(CeilingError::BadPixel { ix, iy, value: mosaic.data()[i] });
        }
        let means = box_filter(&mosaic, self.window_px as usize);
        let sigma = self.sigma;
        // The truncation to [0, 1] depends on the mean only: fold it into a per-cell scale once.
        let norm = (1.0 - self.z_occlusion) / (sigma * TAU.sqrt());
        let scale = means
            .iter()
            .map(|&m| {
                let m = f64::from(m);
                let mass = normal_cdf((1.0 - m) / sigma) - normal_cdf(-m / sigma);
                (norm / mass) as f32
            })
            .collect();
        Ok(CeilingCamera {
            params: *self,
            geometry,
            mosaic,
            means,
            scale,
            inv_two_sigma_sq: 1.0 / (2.0 * sigma * sigma),
        })
    }
}

/// Window means of a mosaic: the mean over the `w × w` pixels centred on each pixel, cut at the edges.
fn box_filter(mosaic: &Grid<f32>, w: usize) -> Vec<f32> {
    let (nx, ny) = (mosaic.width(), mosaic.height());
    let stride = nx + 1;
    // Summed-area table: sat[(iy) * stride + ix] = sum of pixels [0, ix) × [0, iy).
    let mut sat = vec![0.0f64; stride * (ny + 1)];
    for iy in 0..ny {
        let mut row = 0.0;
        for ix in 0..nx {
            row += f64::from(mosaic.data()[iy * nx + ix]);
            sat[(iy + 1) * stride + ix + 1] = sat[iy * stride + ix + 1] + row;
        }
    }
    let h = w / 2;
    let mut out = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        let (y0, y1) = (iy.saturating_sub(h), (iy + h + 1).min(ny));
        for ix in 0..nx {
            let (x0, x1) = (ix.saturating_sub(h), (ix + h + 1).min(nx));
            let sum = sat[y1 * stride + x1] - sat[y0 * stride + x1] - sat[y1 * stride + x0] + sat[y0 * stride + x0];
            let mean = sum / ((x1 - x0) * (y1 - y0)) as f64;
            out.push(mean.clamp(0.0, 1.0) as f32);
        }
    }
    out
}

/// One ceiling-camera reading: the mean brightness of the centre window of the image, in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CeilingReading {
    /// Brightness in [0, 1].
    pub brightness: f64,
}

/// The validated ceiling-camera model; see the module documentation for `p(o | x)`.
#[derive(Clone, Debug)]
pub struct CeilingCamera {
    params: CeilingParams,
    geometry: GridGeometry,
    mosaic: Grid<f32>,
    /// `m̄(c)`, the window mean of every mosaic cell.
    means: Vec<f32>,
    /// `(1 − z_occl) / (σ √(2π) · (Φ((1 − m̄)/σ) − Φ(−m̄/σ)))` per cell.
    scale: Vec<f32>,
    inv_two_sigma_sq: f64,
}

impl CeilingCamera {
    /// The parameters it was made with.
    pub fn params(&self) -> &CeilingParams {
        &self.params
    }

    /// The mosaic's geometry (where it lies in the world).
    pub fn geometry(&self) -> &GridGeometry {
        &self.geometry
    }

    /// The mosaic.
    pub fn mosaic(&self) -> &Grid<f32> {
        &self.mosaic
    }

    /// The window means `m̄(c)` of every mosaic cell, in the mosaic's storage order.
    pub fn window_means(&self) -> &[f32] {
        &self.means
    }

    /// Index of the mosaic cell under a position, if any.
    #[inline]
    pub fn cell_at(&self, p: Point2) -> Option<usize> {
        self.geometry.world_to_cell(p).map(|(ix, iy)| self.geometry.index(ix, iy))
    }

    /// The expected brightness `m̄(x)` at a position (the window mean of its cell), if it is over the mosaic.
    pub fn expected_brightness(&self, p: Point2) -> Option<f64> {
        self.cell_at(p).map(|c| f64::from(self.means[c]))
    }

    /// `p(o | c)` for a reading already clamped into [0, 1] and a mosaic cell.
    #[inline]
    fn cell_likelihood(&self, o: f64, cell: usize) -> f64 {
        let d = o - f64::from(self.means[cell]);
        f64::from(self.scale[cell]) * (-d * d * self.inv_two_sigma_sq).exp() + self.params.z_occlusion
    }

    /// `p(o | x)` (module documentation); the reading is clamped into [0, 1], a NaN reading gives 1.
    pub fn likelihood(&self, reading: &CeilingReading, pose: &Pose2) -> f64 {
        let Some(o) = clamp_reading(reading.brightness) else { return 1.0 };
        match self.cell_at(pose.position()) {
            Some(c) => self.cell_likelihood(o, c),
            None => 1.0,
        }
    }

    /// Draws a reading `o ~ p(o | x)`: with probability `z_occl` uniform over [0, 1], else normal around `m̄(x)`
    /// truncated to [0, 1] (by rejection; `σ ≤ 1` keeps the acceptance rate above 34%). Off the mosaic: uniform.
    pub fn simulate(&self, pose: &Pose2, rng: &mut Rng) -> CeilingReading {
        let cell = self.cell_at(pose.position());
        let brightness = match cell {
            Some(c) if rng.random::<f64>() >= self.params.z_occlusion => {
                let m = f64::from(self.means[c]);
                loop {
                    let n: f64 = StandardNormal.sample(rng);
                    let o = m + self.params.sigma * n;
                    if (0.0..=1.0).contains(&o) {
                        break o;
                    }
                }
            }
            _ => rng.random::<f64>(),
        };
        CeilingReading { brightness }
    }

    /// Checks that a reading is a brightness in [0, 1].
    pub fn check_reading(&self, reading: &CeilingReading) -> Result<(), CeilingError> {
        if (0.0..=1.0).contains(&reading.brightness) {
            Ok(())
        } else {
            Err(CeilingError::BadReading(reading.brightness))
        }
    }
}

/// A reading clamped into [0, 1], or `None` for NaN.
#[inline]
fn clamp_reading(o: f64) -> Option<f64> {
    (!o.is_nan()).then(|| o.clamp(0.0, 1.0))
}

/// A ceiling reading conditioned for evaluation: the brightness clamped into [0, 1], or `None` if it was NaN.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PreparedCeiling {
    brightness: Option<f64>,
}

impl SensorModel for CeilingCamera {
    type Reading = CeilingReading;
    type Prepared = PreparedCeiling;

    fn prepare(&self, reading: &CeilingReading) -> PreparedCeiling {
        PreparedCeiling { brightness: clamp_reading(reading.brightness) }
    }

    fn log_likelihoods(&self, prepared: &PreparedCeiling, poses: Poses<'_>, out: &mut [f64]) {
        let Some(o) = prepared.brightness else {
            out.iter_mut().take(poses.len()).for_each(|v| *v = 0.0);
            return;
        };
        for (i, v) in out.iter_mut().enumerate().take(poses.len()) {
            let p = poses.get(i).position();
            *v = match self.cell_at(p) {
                Some(c) => self.cell_likelihood(o, c).ln(),
                None => 0.0,
            };
        }
    }
}

/// The exact dual sampler of the ceiling camera (module documentation).
#[derive(Clone, Debug)]
pub struct CeilingDualSampler {
    camera: CeilingCamera,
    /// Mosaic cells of the state space, increasing.
    cells: Vec<u32>,
    /// Per mosaic cell, whether it belongs to the state space.
    included: Vec<bool>,
    /// `ln(A · 2π)`: log volume of one cell × headings.
    log_cell_volume: f64,
}

/// A reading conditioned for dual sampling: the cumulative cell weights `Σ_{k ≤ j} p(o | c_k)`.
#[derive(Clone, Debug, Default)]
pub struct PreparedCeilingDual {
    brightness: f64,
    cdf: Vec<f64>,
    total: f64,
}

impl PreparedCeilingDual {
    /// The (clamped) reading it was prepared for.
    pub fn brightness(&self) -> f64 {
        self.brightness
    }
}

impl CeilingDualSampler {
    /// A dual sampler over the whole mosaic.
    pub fn new(camera: CeilingCamera) -> Self {
        let n = camera.geometry.len();
        let cells = (0..n as u32).collect();
        Self::from_cells(camera, cells, vec![true; n])
    }

    /// A dual sampler over the mosaic cells whose centre lies in a free cell of `map` (the map and the mosaic may
    /// have different geometries).
    pub fn with_free_space(camera: CeilingCamera, map: &OccupancyGrid) -> Result<Self, CeilingError> {
        let g = camera.geometry;
        let included: Vec<bool> = (0..g.len())
            .map(|i| {
                let (ix, iy) = g.cell_of_index(i);
                map.is_free_at(g.cell_center(ix, iy))
            })
            .collect();
        let cells: Vec<u32> = (0..g.len() as u32).filter(|&i| included[i as usize]).collect();
        if cells.is_empty() {
            return Err(CeilingError::NoFreeCell);
        }
        Ok(Self::from_cells(camera, cells, included))
    }

    fn from_cells(camera: CeilingCamera, cells: Vec<u32>, included: Vec<bool>) -> Self {
        let r = camera.geometry.resolution();
        Self { log_cell_volume: (r * r * TAU).ln(), camera, cells, included }
    }

    /// The camera model.
    pub fn camera(&self) -> &CeilingCamera {
        &self.camera
    }

    /// Number of mosaic cells in the state space.
    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// Area of the state space's positions, m².
    pub fn area(&self) -> f64 {
        let r = self.camera.geometry.resolution();
        self.cells.len() as f64 * r * r
    }

    /// Conditions on a reading, reusing `prepared`'s buffer (no allocation once it has grown to the cell count).
    /// A NaN reading gives the uniform distribution over the state space (every cell weighs the same), and so does
    /// a reading that no cell explains at all (every weight zero, possible only with `z_occl = 0`).
    pub fn prepare_into(&self, reading: &CeilingReading, prepared: &mut PreparedCeilingDual) {
        let mut o = clamp_reading(reading.brightness);
        loop {
            prepared.cdf.clear();
            let mut total = 0.0;
            for &c in &self.cells {
                total += o.map_or(1.0, |o| self.camera.cell_likelihood(o, c as usize));
                prepared.cdf.push(total);
            }
            prepared.total = total;
            prepared.brightness = o.unwrap_or(f64::NAN);
            if total > 0.0 && total.is_finite() || o.is_none() {
                return;
            }
            o = None;
        }
    }

    fn weight(&self, prepared: &PreparedCeilingDual, cell: usize) -> f64 {
        if prepared.brightness.is_nan() { 1.0 } else { self.camera.cell_likelihood(prepared.brightness, cell) }
    }

    /// `ln π(o)`, the evidence of the prepared reading under a uniform pose prior over the state space:
    /// `π(o) = Σ_c p(o | c) / n_cells`.
    pub fn log_evidence(&self, prepared: &PreparedCeilingDual) -> f64 {
        (prepared.total / self.cells.len() as f64).ln()
    }
}

impl DualSampler for CeilingDualSampler {
    type Reading = CeilingReading;
    type Prepared = PreparedCeilingDual;

    fn prepare(&self, reading: &CeilingReading) -> Option<PreparedCeilingDual> {
        let mut p = PreparedCeilingDual { cdf: Vec::with_capacity(self.cells.len()), ..Default::default() };
        self.prepare_into(reading, &mut p);
        Some(p)
    }

    fn sample(&self, prepared: &PreparedCeilingDual, rng: &mut Rng) -> Pose2 {
        let u = rng.random::<f64>() * prepared.total;
        // The first cell whose cumulative weight exceeds u; every weight is ≥ z_occl ≥ 0, and positive unless
        // z_occl = 0 and the reading is far from a cell's mean, in which case that cell is never chosen.
        let k = prepared.cdf.partition_point(|&c| c <= u).min(self.cells.len() - 1);
        let g = &self.camera.geometry;
        let (ix, iy) = g.cell_of_index(self.cells[k] as usize);
        let mut p = g.grid_to_world(Point2::new(ix as f64 + rng.random::<f64>(), iy as f64 + rng.random::<f64>()));
        // Rounding can put a point on the far face of its cell, i.e. in the neighbour: use the centre then.
        if g.world_to_cell(p) != Some((ix, iy)) {
            p = g.cell_center(ix, iy);
        }
        Pose2::new(p.x, p.y, PI * (2.0 * rng.random::<f64>() - 1.0))
    }

    fn log_density(&self, prepared: &PreparedCeilingDual, pose: &Pose2) -> Option<f64> {
        // The density is uniform in heading, so the pose's heading does not enter.
        Some(match self.camera.cell_at(pose.position()) {
            Some(c) if self.included[c] => self.weight(prepared, c).ln() - prepared.total.ln() - self.log_cell_volume,
            _ => f64::NEG_INFINITY,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mosaic(values: &[f32], w: usize) -> Grid<f32> {
        let g = GridGeometry::new(w, values.len() / w, 0.5, Pose2::IDENTITY).unwrap();
        Grid::from_vec(g, values.to_vec()).unwrap()
    }

    #[test]
    fn box_filter_cuts_the_window_at_the_edges() {
        // 3 × 2 mosaic, rows from the bottom: [0, 0.3, 0.6], [0.9, 0.6, 0.3].
        let m = mosaic(&[0.0, 0.3, 0.6, 0.9, 0.6, 0.3], 3);
        let means = box_filter(&m, 3);
        // Corner (0, 0): pixels (0..2) × (0..2) = 0, 0.3, 0.9, 0.6 → 0.45.
        assert!((means[0] - 0.45).abs() < 1e-6);
        // Middle bottom (1, 0): all six pixels → 2.7 / 6.
        assert!((means[1] - 0.45).abs() < 1e-6);
        // Corner (2, 1): 0.3, 0.6, 0.6, 0.3 → 0.45.
        assert!((means[5] - 0.45).abs() < 1e-6);
        assert_eq!(box_filter(&m, 1), m.data().to_vec());
    }

    #[test]
    fn invalid_parameters_and_mosaics_are_refused() {
        let m = mosaic(&[0.5; 4], 2);
        let bad = |p: CeilingParams| p.validate(m.clone()).unwrap_err();
        assert!(matches!(
            bad(CeilingParams { window_px: 2, ..Default::default() }),
            CeilingError::OutOfRange { field: "window_px", .. }
        ));
        assert!(matches!(
            bad(CeilingParams { sigma: 0.0, ..Default::default() }),
            CeilingError::OutOfRange { field: "sigma", .. }
        ));
        assert!(matches!(
            bad(CeilingParams { z_occlusion: 1.5, ..Default::default() }),
            CeilingError::OutOfRange { field: "z_occlusion", .. }
        ));
        let e = CeilingParams::default().validate(mosaic(&[0.5, 0.5, f32::NAN, 0.5], 2)).unwrap_err();
        assert!(matches!(e, CeilingError::BadPixel { ix: 0, iy: 1, .. }), "{e}");
        let cam = CeilingParams::default().validate(m).unwrap();
        assert!(cam.check_reading(&CeilingReading { brightness: 1.2 }).is_err());
        assert!(cam.check_reading(&CeilingReading { brightness: 0.2 }).is_ok());
    }

    #[test]
    fn readings_off_the_mosaic_and_nan_readings_are_uninformative() {
        let cam = CeilingParams::default().validate(mosaic(&[0.2, 0.8, 0.5, 0.5], 2)).unwrap();
        let off = Pose2::new(-3.0, 0.1, 0.0);
        assert_eq!(cam.likelihood(&CeilingReading { brightness: 0.3 }, &off), 1.0);
        let on = Pose2::new(0.1, 0.1, 0.0);
        assert_eq!(cam.likelihood(&CeilingReading { brightness: f64::NAN }, &on), 1.0);
        // Clamping: a reading above 1 is read as 1.
        let a = cam.likelihood(&CeilingReading { brightness: 1.7 }, &on);
        let b = cam.likelihood(&CeilingReading { brightness: 1.0 }, &on);
        assert_eq!(a, b);
    }
}
