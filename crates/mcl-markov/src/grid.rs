//! The Markov localisation grid: a histogram `Bel(c)` over (x, y, θ) cells, updated by the Bayes filter of the
//! article's §2.1 (eqs. 5–6) with the same motion and sensor models as MCL, through the traits of `mcl-filter`.
//!
//! # Prediction
//!
//! `Bel⁻(c′) ∝ Σ_c Bel(c) · k(c′ | c)` with the discretised motion kernel `k` of [`crate::kernel`], summed over the
//! source cells of non-zero probability. The kernel is a distribution over all destination cells, including cells
//! outside the region and cells that are not free. **That mass is discarded**: the robot is known to be inside the
//! region's free space, so the predicted belief is conditioned on it by renormalising over the free cells. The
//! fraction kept is [`PredictReport::retained_mass`]; if nothing is kept (every hypothesis drove into a wall or out
//! of the region), the belief is reset to uniform over the free cells and the report says so.
//!
//! The convolution runs in parallel over destination heading bins; each bin's slab is accumulated by one task in
//! a fixed order, so results are bit-identical for any number of threads.
//!
//! # Correction
//!
//! `Bel(c) ← p(o | x(c)) · Bel⁻(c) / Σ_c′ p(o | x(c′)) · Bel⁻(c′)` with `x(c)` the cell centre (eq. 5). The free
//! cells' centres are kept as a structure of arrays, so the sensor model sees batches of [`CHUNK`] poses of one
//! heading bin (the heading slice of a batch is a constant array); batches run in parallel with rayon. The product
//! is formed in log space, `ln Bel⁻ + ln p(o | x)`, and normalised by log-sum-exp over per-batch partial sums
//! combined in a fixed order, so laser likelihoods far below the smallest double do not underflow before
//! normalisation. NaN and +∞ likelihoods count as −∞ and are reported. If no cell keeps a finite weight, the
//! correction is not applied (the belief stays the predicted one) and the report says so.
//!
//! # Selective update
//!
//! With [`SelectiveUpdate`] other than `Off`, cells at or below the threshold are passive (see
//! [`SelectiveUpdate`]): they stay in place in prediction and are multiplied by the a priori likelihood `p̃(o)` in
//! correction; only active cells are propagated and evaluated.
//!
//! # Storage
//!
//! Probabilities are `f64` (not log values: a cell of probability below 10⁻³⁰⁸ is zero). Each cell holds its
//! probability and one scratch value (the prediction's destination, or the correction's log weight): 16 bytes
//! per cell, over the whole spatial grid times the heading bins, plus 21 bytes per spatial cell for the free mask,
//! indices and centres. See [`MarkovGrid::memory`].

use crate::kernel::{KernelError, MotionKernel};
use crate::layout::{BYTES_PER_CELL, CellLayout, LayoutError, Region};
use crate::params::{MarkovConfig, SelectiveUpdate};
use mcl_filter::{CHUNK, MotionDensity, Poses, SensorModel, log_sum_exp};
use mcl_geometry::PoseBox;
use mcl_geometry::{OccupancyGrid, Pose2, wrap_angle};
use rayon::prelude::*;
use std::time::Instant;
use thiserror::Error;

/// Bins of the histogram used to find the threshold of [`SelectiveUpdate::Mass`]: the top 15 bits of a positive
/// double (its exponent and 4 mantissa bits).
const MASS_HISTOGRAM_BINS: usize = 1 << 15;
const MASS_HISTOGRAM_SHIFT: u32 = 48;

/// Why a prediction failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum StepError {
    /// The motion kernel could not be built from the action.
    #[error(transparent)]
    Kernel(#[from] KernelError),
}

/// Why a belief could not be initialised.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum InitError {
    /// A parameter of the initial belief was out of range.
    #[error("initial belief field `{field}` = {value} must be {reason}")]
    BadField {
        /// The field: `mean.x`, `std.theta`, ...
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
    /// A probability array had the wrong length.
    #[error("a belief over {expected} cells needs {expected} values, got {got}")]
    WrongLength {
        /// Number of cells.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// A probability was negative or not finite.
    #[error("probability of cell {index} is {value}: it must be finite and non-negative")]
    BadProbability {
        /// Cell index.
        index: usize,
        /// The value.
        value: f64,
    },
    /// No free cell received a positive probability.
    #[error("the initial belief puts no probability on any free cell")]
    NoMass,
}

/// The outcome of a prediction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PredictReport {
    /// Time to build the motion kernel, µs.
    pub kernel_us: f64,
    /// Time of the whole prediction (kernel included), µs.
    pub predict_us: f64,
    /// Weights of the kernel over all source heading bins.
    pub kernel_entries: usize,
    /// Fraction of the probability that stayed in the region's free cells before renormalising.
    pub retained_mass: f64,
    /// Whether all mass left the free cells and the belief was reset to uniform.
    pub reset_to_uniform: bool,
    /// Source cells propagated through the kernel (probability above the threshold).
    pub active_cells: usize,
    /// The threshold τ on a cell's probability (0 without selective update).
    pub threshold: f64,
}

/// The outcome of a correction.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CorrectReport {
    /// Time of the correction, µs.
    pub correct_us: f64,
    /// `ln Σ_c p(o | x(c)) · Bel⁻(c)`, the log evidence of the reading under the predicted belief (passive cells
    /// counted with `p̃(o)`); −∞ when the correction was not applied.
    pub log_evidence: f64,
    /// Whether the correction was applied (false when no cell had a finite positive weight).
    pub applied: bool,
    /// Likelihoods that were NaN or +∞ (counted as −∞).
    pub invalid_likelihoods: usize,
    /// Cells whose likelihood entered the update (probability above the threshold).
    pub active_cells: usize,
    /// The threshold τ on a cell's probability (0 without selective update).
    pub threshold: f64,
    /// `ln p̃(o)`, the a priori log likelihood given to passive cells, when some cell was passive.
    pub log_prior_likelihood: Option<f64>,
}

/// The outcome of one step (prediction, then correction).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepReport {
    /// Time of the prediction, µs.
    pub predict_us: f64,
    /// Time of the correction, µs.
    pub correct_us: f64,
    /// The prediction's details.
    pub predict: PredictReport,
    /// The correction's details.
    pub correct: CorrectReport,
}

/// Estimates from the belief.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridEstimate {
    /// Mean over cell centres weighted by probability; circular mean heading `atan2(Σ p sin θ, Σ p cos θ)`.
    pub mean: Pose2,
    /// Covariance of (x, y, θ) about the mean, headings as wrapped deviations from the mean heading.
    pub covariance: [[f64; 3]; 3],
    /// Centre of the most probable cell (the lowest index among ties).
    pub max_cell: Pose2,
    /// Index of that cell.
    pub max_index: usize,
    /// Its probability.
    pub max_probability: f64,
}

/// Heap memory of a grid, bytes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryUse {
    /// Probabilities, one `f64` per cell.
    pub belief: usize,
    /// Scratch, one `f64` per cell.
    pub scratch: usize,
    /// The layout: free mask, indices, centres.
    pub layout: usize,
    /// The motion kernel and its construction scratch.
    pub kernel: usize,
    /// Everything else: per-batch partial sums, the probe set, the selective update's active lists.
    pub workspace: usize,
}

impl MemoryUse {
    /// The sum of the parts.
    pub fn total(&self) -> usize {
        self.belief + self.scratch + self.layout + self.kernel + self.workspace
    }
}

/// Partial log-sum-exp of one batch: its maximum and `Σ exp(v − max)`.
#[derive(Clone, Copy, Debug)]
struct PieceStats {
    max: f64,
    sum: f64,
    invalid: usize,
    positive: usize,
}

impl Default for PieceStats {
    fn default() -> Self {
        Self { max: f64::NEG_INFINITY, sum: 0.0, invalid: 0, positive: 0 }
    }
}

impl PieceStats {
    /// Stats of log weights (already cleaned of NaN).
    fn of(values: &[f64]) -> Self {
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let sum = if max.is_finite() { values.iter().map(|&v| (v - max).exp()).sum() } else { 0.0 };
        Self { max, sum, invalid: 0, positive: 0 }
    }

    /// `ln Σ` over the pieces, combined in order.
    fn combine<'a>(pieces: impl Iterator<Item = &'a PieceStats> + Clone) -> f64 {
        let max = pieces.clone().map(|p| p.max).fold(f64::NEG_INFINITY, f64::max);
        if !max.is_finite() {
            return f64::NEG_INFINITY;
        }
        let sum: f64 = pieces.filter(|p| p.max.is_finite()).map(|p| p.sum * (p.max - max).exp()).sum();
        max + sum.ln()
    }
}

/// `ln prior + ln likelihood`, with invalid likelihoods (NaN, +∞) counted and taken as −∞.
#[inline]
fn log_weight(prior: f64, ll: f64, invalid: &mut usize) -> f64 {
    if ll.is_nan() || ll == f64::INFINITY {
        *invalid += 1;
        return f64::NEG_INFINITY;
    }
    if prior > 0.0 { prior.ln() + ll } else { f64::NEG_INFINITY }
}

/// The active cells of one heading bin for a selective correction.
#[derive(Clone, Debug, Default)]
struct ActiveBin {
    /// Indices into the free cells.
    cells: Vec<u32>,
    /// Their log weights.
    values: Vec<f64>,
    stats: Vec<PieceStats>,
    passive_mass: f64,
}

/// The fixed probe cells over which `p̃(o)` is averaged.
#[derive(Clone, Debug, Default)]
struct Probe {
    x: Vec<f64>,
    y: Vec<f64>,
    theta: Vec<f64>,
    ll: Vec<f64>,
}

impl Probe {
    /// `ln p̃(o)`: the log of the mean likelihood over the probe cells (−∞ if none is finite).
    fn log_prior_likelihood<S: SensorModel>(&mut self, sensor: &S, prepared: &S::Prepared) -> f64 {
        let p = self;
        let (x, y, t) = (&p.x, &p.y, &p.theta);
        p.ll.par_chunks_mut(CHUNK).enumerate().for_each(|(i, out)| {
            let r = i * CHUNK..i * CHUNK + out.len();
            sensor.log_likelihoods(prepared, Poses::new(&x[r.clone()], &y[r.clone()], &t[r]), out);
        });
        p.ll.iter_mut().filter(|v| **v == f64::INFINITY).for_each(|v| *v = f64::NAN);
        let lp = log_sum_exp(&p.ll) - (p.ll.len() as f64).ln();
        if lp.is_finite() { lp } else { f64::NEG_INFINITY }
    }
}

/// A histogram filter over (x, y, θ) cells: grid-based Markov localisation (module documentation).
#[derive(Clone, Debug)]
pub struct MarkovGrid {
    config: MarkovConfig,
    layout: CellLayout,
    bel: Vec<f64>,
    scratch: Vec<f64>,
    kernel: MotionKernel,
    /// Each heading bin's centre repeated [`CHUNK`] times: the heading slice of a batch of poses.
    theta_fill: Vec<f64>,
    probe: Probe,
    stats: Vec<PieceStats>,
    bin_sums: Vec<f64>,
    active_counts: Vec<usize>,
    active: Vec<ActiveBin>,
    histogram: Vec<f64>,
}

impl MarkovGrid {
    /// A grid over `region` with uniform belief over its free cells.
    pub fn new(region: Region<'_>, config: &MarkovConfig) -> Result<Self, LayoutError> {
        let layout = CellLayout::new(
            region,
            config.resolution(),
            config.angular_resolution(),
            config.params().memory_limit_bytes,
        )?;
        let n_cells = layout.n_cells();
        let n_theta = layout.n_theta();
        let theta_fill = layout.headings().centres().iter().flat_map(|&t| std::iter::repeat_n(t, CHUNK)).collect();
        let n_free_cells = layout.n_free_cells();
        let n_probe = config.params().likelihood_probe_cells.min(n_free_cells);
        let mut probe = Probe::default();
        for i in 0..n_probe {
            let j = ((i as f64 + 0.5) * n_free_cells as f64 / n_probe as f64) as usize;
            let (bin, k) = (j / layout.n_free_xy(), j % layout.n_free_xy());
            probe.x.push(layout.free_centres_x()[k]);
            probe.y.push(layout.free_centres_y()[k]);
            probe.theta.push(layout.headings().centres()[bin]);
        }
        probe.ll = vec![0.0; n_probe];
        let pieces_per_bin = layout.n_free_xy().div_ceil(CHUNK);
        let mut grid = Self {
            config: *config,
            kernel: MotionKernel::new(n_theta, layout.headings().is_periodic()),
            bel: vec![0.0; n_cells],
            scratch: vec![0.0; n_cells],
            theta_fill,
            probe,
            stats: vec![PieceStats::default(); pieces_per_bin * n_theta],
            bin_sums: vec![0.0; n_theta],
            active_counts: vec![0; n_theta],
            active: if matches!(config.selective(), SelectiveUpdate::Off) {
                Vec::new()
            } else {
                vec![ActiveBin::default(); n_theta]
            },
            histogram: if matches!(config.selective(), SelectiveUpdate::Mass { .. }) {
                vec![0.0; MASS_HISTOGRAM_BINS]
            } else {
                Vec::new()
            },
            layout,
        };
        grid.init_uniform();
        Ok(grid)
    }

    /// A grid over the extent of an occupancy grid, restricted to its free cells, all headings.
    pub fn over_map(map: &OccupancyGrid, config: &MarkovConfig) -> Result<Self, LayoutError> {
        Self::new(Region::Map(map), config)
    }

    /// A grid over a box of poses (every cell free).
    pub fn over_box(region: &PoseBox, config: &MarkovConfig) -> Result<Self, LayoutError> {
        Self::new(Region::Box(*region), config)
    }

    /// The configuration.
    pub fn config(&self) -> &MarkovConfig {
        &self.config
    }

    /// The cells.
    pub fn layout(&self) -> &CellLayout {
        &self.layout
    }

    /// The probability of every cell, indexed as [`crate::layout`] describes; zero on cells that are not free. They
    /// sum to one.
    pub fn probabilities(&self) -> &[f64] {
        &self.bel
    }

    /// The probability of the cell containing `pose` (0 outside the region).
    pub fn probability_at(&self, pose: &Pose2) -> f64 {
        self.layout.cell_index(pose).map_or(0.0, |i| self.bel[i])
    }

    /// The motion kernel of the last prediction.
    pub fn kernel(&self) -> &MotionKernel {
        &self.kernel
    }

    /// Heap memory in use, by part.
    pub fn memory(&self) -> MemoryUse {
        let f = std::mem::size_of::<f64>();
        MemoryUse {
            belief: self.bel.capacity() * f,
            scratch: self.scratch.capacity() * f,
            layout: self.layout.memory_bytes(),
            kernel: self.kernel.memory_bytes(),
            workspace: f
                * (self.theta_fill.capacity()
                    + self.probe.x.capacity()
                    + self.probe.y.capacity()
                    + self.probe.theta.capacity()
                    + self.probe.ll.capacity()
                    + self.histogram.capacity())
                + std::mem::size_of::<PieceStats>() * self.stats.capacity()
                + self
                    .active
                    .iter()
                    .map(|a| {
                        4 * a.cells.capacity()
                            + f * a.values.capacity()
                            + std::mem::size_of::<PieceStats>() * a.stats.capacity()
                    })
                    .sum::<usize>(),
        }
    }

    /// Total heap memory in use, bytes.
    pub fn memory_bytes(&self) -> usize {
        self.memory().total()
    }

    /// Bytes per cell of the belief and its scratch (the part that grows with resolution³).
    pub const BYTES_PER_CELL: usize = BYTES_PER_CELL;

    /// Uniform belief over the free cells (global localisation).
    pub fn init_uniform(&mut self) {
        let p = 1.0 / self.layout.n_free_cells() as f64;
        let (n_xy, free) = (self.layout.n_xy(), self.layout.free_xy());
        self.bel.par_chunks_mut(n_xy).for_each(|slab| {
            slab.fill(0.0);
            for &xy in free {
                slab[xy as usize] = p;
            }
        });
    }

    /// Belief proportional to `exp(log_density(x(c)))` over the free cells' centres, normalised by log-sum-exp.
    /// Fails when no free cell gets a finite value.
    pub fn init_from_log_density(&mut self, log_density: impl Fn(&Pose2) -> f64 + Sync) -> Result<(), InitError> {
        let layout = &self.layout;
        let n_free = layout.n_free_xy();
        let compact = &mut self.scratch[..layout.n_free_cells()];
        let ppb = n_free.div_ceil(CHUNK);
        compact.par_chunks_mut(n_free).zip(self.stats.par_chunks_mut(ppb)).enumerate().for_each(|(j, (lv, st))| {
            let theta = layout.headings().centres()[j];
            lv.par_chunks_mut(CHUNK).zip(st.par_iter_mut()).enumerate().for_each(|(p, (out, s))| {
                for (i, o) in out.iter_mut().enumerate() {
                    let k = p * CHUNK + i;
                    let pose = Pose2 { x: layout.free_centres_x()[k], y: layout.free_centres_y()[k], theta };
                    let v = log_density(&pose);
                    *o = if v.is_nan() || v == f64::INFINITY { f64::NEG_INFINITY } else { v };
                }
                *s = PieceStats::of(out);
            });
        });
        let lse = PieceStats::combine(self.stats.iter());
        if !lse.is_finite() {
            return Err(InitError::NoMass);
        }
        self.write_normalised(lse);
        Ok(())
    }

    /// Writes `exp(scratch − lse)` from the compact log weights in the scratch into the belief's free cells.
    fn write_normalised(&mut self, lse: f64) {
        let (n_xy, n_free) = (self.layout.n_xy(), self.layout.n_free_xy());
        let free = self.layout.free_xy();
        let compact = &self.scratch[..self.layout.n_free_cells()];
        self.bel.par_chunks_mut(n_xy).zip(compact.par_chunks(n_free)).for_each(|(slab, lv)| {
            slab.fill(0.0);
            for (&xy, &v) in free.iter().zip(lv) {
                slab[xy as usize] = (v - lse).exp();
            }
        });
    }

    /// A Gaussian belief around `mean` with standard deviations `std = [σx, σy, σθ]` (metres, metres, radians),
    /// evaluated at the free cells' centres (heading deviation wrapped) and normalised over them (position
    /// tracking from a known start).
    pub fn init_gaussian(&mut self, mean: &Pose2, std: [f64; 3]) -> Result<(), InitError> {
        for (field, value) in [("mean.x", mean.x), ("mean.y", mean.y), ("mean.theta", mean.theta)] {
            if !value.is_finite() {
                return Err(InitError::BadField { field, value, reason: "finite" });
            }
        }
        for (field, value) in [("std.x", std[0]), ("std.y", std[1]), ("std.theta", std[2])] {
            if !(value.is_finite() && value > 0.0) {
                return Err(InitError::BadField { field, value, reason: "positive and finite" });
            }
        }
        let inv = [1.0 / std[0], 1.0 / std[1], 1.0 / std[2]];
        let m = *mean;
        self.init_from_log_density(|p| {
            let d = [(p.x - m.x) * inv[0], (p.y - m.y) * inv[1], wrap_angle(p.theta - m.theta) * inv[2]];
            -0.5 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        })
    }

    /// Sets the belief to `values` (one per cell, indexed as [`crate::layout`] describes), zeroing cells that are
    /// not free and normalising.
    pub fn set_probabilities(&mut self, values: &[f64]) -> Result<(), InitError> {
        if values.len() != self.bel.len() {
            return Err(InitError::WrongLength { expected: self.bel.len(), got: values.len() });
        }
        if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v >= 0.0)) {
            return Err(InitError::BadProbability { index, value });
        }
        let n_xy = self.layout.n_xy();
        let total: f64 =
            values.iter().enumerate().filter(|(i, _)| self.layout.is_free_xy(i % n_xy)).map(|(_, v)| v).sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(InitError::NoMass);
        }
        for (i, (b, &v)) in self.bel.iter_mut().zip(values).enumerate() {
            *b = if self.layout.is_free_xy(i % n_xy) { v / total } else { 0.0 };
        }
        Ok(())
    }

    /// The threshold τ of the selective update for the current belief (0 without it).
    fn threshold(&mut self) -> f64 {
        match self.config.selective() {
            SelectiveUpdate::Off => 0.0,
            SelectiveUpdate::Threshold { probability } => probability,
            SelectiveUpdate::Mass { epsilon: 0.0 } => 0.0,
            SelectiveUpdate::Mass { epsilon } => self.mass_threshold(epsilon),
        }
    }

    /// The τ such that the cells above it hold at least `1 − epsilon` of the mass, as few as the histogram of
    /// probabilities (bins 2^(1/16) wide) allows.
    fn mass_threshold(&mut self, epsilon: f64) -> f64 {
        let h = &mut self.histogram;
        h.fill(0.0);
        for &v in &self.bel {
            if v > 0.0 {
                h[(v.to_bits() >> MASS_HISTOGRAM_SHIFT) as usize] += v;
            }
        }
        let total: f64 = h.iter().rev().sum();
        let target = (1.0 - epsilon) * total;
        let mut cum = 0.0;
        for key in (1..MASS_HISTOGRAM_BINS).rev() {
            cum += h[key];
            if cum >= target {
                // The largest double below the bin's lower edge: `v > τ` exactly when `v` falls in this bin or above.
                return f64::from_bits(((key as u64) << MASS_HISTOGRAM_SHIFT) - 1);
            }
        }
        0.0
    }

    /// Prediction: convolves the belief with the motion kernel of `action` (module documentation).
    pub fn predict<M: MotionDensity>(&mut self, motion: &M, action: &M::Action) -> Result<PredictReport, StepError> {
        let start = Instant::now();
        self.kernel.build(motion, action, &self.layout, self.config.kernel())?;
        let kernel_us = start.elapsed().as_secs_f64() * 1e6;
        let tau = self.threshold();
        let (layout, kernel, src) = (&self.layout, &self.kernel, &self.bel);
        let n_xy = layout.n_xy();
        src.par_chunks(n_xy)
            .zip(self.active_counts.par_iter_mut())
            .for_each(|(slab, count)| *count = slab.iter().filter(|&&v| v > tau).count());
        let counts = &self.active_counts;
        self.scratch.par_chunks_mut(n_xy).zip(self.bin_sums.par_iter_mut()).enumerate().for_each(
            |(bin, (dest, sum))| {
                convolve_into(dest, bin, src, counts, kernel, layout, tau);
                *sum = dest.iter().sum();
            },
        );
        let retained: f64 = self.bin_sums.iter().sum();
        let active_cells = self.active_counts.iter().sum();
        let reset = !(retained > 0.0 && retained.is_finite());
        if reset {
            self.init_uniform();
        } else {
            std::mem::swap(&mut self.bel, &mut self.scratch);
            let inv = 1.0 / retained;
            self.bel.par_chunks_mut(n_xy).for_each(|slab| slab.iter_mut().for_each(|v| *v *= inv));
        }
        Ok(PredictReport {
            kernel_us,
            predict_us: start.elapsed().as_secs_f64() * 1e6,
            kernel_entries: self.kernel.n_entries(),
            retained_mass: if retained.is_finite() { retained } else { 0.0 },
            reset_to_uniform: reset,
            active_cells,
            threshold: tau,
        })
    }

    /// Correction: multiplies every cell by `p(o | x(c))` at its centre and normalises (module documentation).
    pub fn correct<S: SensorModel>(&mut self, sensor: &S, reading: &S::Reading) -> CorrectReport {
        let start = Instant::now();
        let prepared = sensor.prepare(reading);
        let tau = self.threshold();
        let mut report = if matches!(self.config.selective(), SelectiveUpdate::Off) {
            self.correct_full(sensor, &prepared)
        } else {
            self.correct_selective(sensor, &prepared, tau)
        };
        report.threshold = tau;
        report.correct_us = start.elapsed().as_secs_f64() * 1e6;
        report
    }

    fn correct_full<S: SensorModel>(&mut self, sensor: &S, prepared: &S::Prepared) -> CorrectReport {
        let layout = &self.layout;
        let (n_xy, n_free) = (layout.n_xy(), layout.n_free_xy());
        let ppb = n_free.div_ceil(CHUNK);
        let (bel, theta_fill) = (&self.bel, &self.theta_fill);
        let (xs, ys, free) = (layout.free_centres_x(), layout.free_centres_y(), layout.free_xy());
        let compact = &mut self.scratch[..layout.n_free_cells()];
        compact.par_chunks_mut(n_free).zip(self.stats.par_chunks_mut(ppb)).enumerate().for_each(|(j, (lv, st))| {
            let slab = &bel[j * n_xy..(j + 1) * n_xy];
            let thetas = &theta_fill[j * CHUNK..(j + 1) * CHUNK];
            lv.par_chunks_mut(CHUNK).zip(st.par_iter_mut()).enumerate().for_each(|(p, (out, s))| {
                let (k0, len) = (p * CHUNK, out.len());
                let poses = Poses::new(&xs[k0..k0 + len], &ys[k0..k0 + len], &thetas[..len]);
                sensor.log_likelihoods(prepared, poses, out);
                let (mut invalid, mut positive) = (0, 0);
                for (o, &xy) in out.iter_mut().zip(&free[k0..k0 + len]) {
                    let prior = slab[xy as usize];
                    positive += usize::from(prior > 0.0);
                    *o = log_weight(prior, *o, &mut invalid);
                }
                *s = PieceStats { invalid, positive, ..PieceStats::of(out) };
            });
        });
        let lse = PieceStats::combine(self.stats.iter());
        let invalid_likelihoods = self.stats.iter().map(|s| s.invalid).sum();
        let active_cells = self.stats.iter().map(|s| s.positive).sum();
        let applied = lse.is_finite();
        if applied {
            self.write_normalised(lse);
        }
        CorrectReport {
            log_evidence: if applied { lse } else { f64::NEG_INFINITY },
            applied,
            invalid_likelihoods,
            active_cells,
            ..Default::default()
        }
    }

    fn correct_selective<S: SensorModel>(&mut self, sensor: &S, prepared: &S::Prepared, tau: f64) -> CorrectReport {
        let layout = &self.layout;
        let n_xy = layout.n_xy();
        let (bel, theta_fill) = (&self.bel, &self.theta_fill);
        let (xs, ys, free) = (layout.free_centres_x(), layout.free_centres_y(), layout.free_xy());
        self.active.par_iter_mut().enumerate().for_each(|(j, ab)| {
            let slab = &bel[j * n_xy..(j + 1) * n_xy];
            let thetas = &theta_fill[j * CHUNK..(j + 1) * CHUNK];
            ab.cells.clear();
            let mut passive = 0.0;
            for (k, &xy) in free.iter().enumerate() {
                let v = slab[xy as usize];
                if v > tau {
                    ab.cells.push(k as u32);
                } else if v > 0.0 {
                    passive += v;
                }
            }
            ab.passive_mass = passive;
            ab.values.clear();
            ab.values.resize(ab.cells.len(), 0.0);
            ab.stats.clear();
            ab.stats.resize(ab.cells.len().div_ceil(CHUNK), PieceStats::default());
            let ActiveBin { cells, values, stats, .. } = ab;
            values.par_chunks_mut(CHUNK).zip(cells.par_chunks(CHUNK)).zip(stats.par_iter_mut()).for_each(
                |((out, ks), s)| {
                    let mut px = [0.0f64; CHUNK];
                    let mut py = [0.0f64; CHUNK];
                    let len = ks.len();
                    for (i, &k) in ks.iter().enumerate() {
                        px[i] = xs[k as usize];
                        py[i] = ys[k as usize];
                    }
                    sensor.log_likelihoods(prepared, Poses::new(&px[..len], &py[..len], &thetas[..len]), out);
                    let mut invalid = 0;
                    for (o, &k) in out.iter_mut().zip(ks) {
                        *o = log_weight(slab[free[k as usize] as usize], *o, &mut invalid);
                    }
                    *s = PieceStats { invalid, positive: len, ..PieceStats::of(out) };
                },
            );
        });
        let passive_mass: f64 = self.active.iter().map(|a| a.passive_mass).sum();
        let probe = &mut self.probe;
        let log_prior_likelihood = (passive_mass > 0.0).then(|| probe.log_prior_likelihood(sensor, prepared));
        let passive_term = match log_prior_likelihood {
            Some(lp) if lp.is_finite() => PieceStats { max: passive_mass.ln() + lp, sum: 1.0, invalid: 0, positive: 0 },
            _ => PieceStats::default(),
        };
        let all = self.active.iter().flat_map(|a| a.stats.iter());
        let lse = PieceStats::combine(all.clone().chain(std::iter::once(&passive_term)));
        let invalid_likelihoods = all.clone().map(|s| s.invalid).sum();
        let active_cells = all.map(|s| s.positive).sum();
        let applied = lse.is_finite();
        if applied {
            let factor = log_prior_likelihood.map_or(0.0, |lp| if lp.is_finite() { (lp - lse).exp() } else { 0.0 });
            self.bel.par_chunks_mut(n_xy).zip(self.active.par_iter()).for_each(|(slab, ab)| {
                // Passive cells first, while the active ones still hold their old (above-threshold) values.
                for &xy in free {
                    let v = &mut slab[xy as usize];
                    if *v > 0.0 && *v <= tau {
                        *v *= factor;
                    }
                }
                for (&k, &v) in ab.cells.iter().zip(&ab.values) {
                    slab[free[k as usize] as usize] = (v - lse).exp();
                }
            });
        }
        CorrectReport {
            log_evidence: if applied { lse } else { f64::NEG_INFINITY },
            applied,
            invalid_likelihoods,
            active_cells,
            log_prior_likelihood,
            ..Default::default()
        }
    }

    /// One step of grid Markov localisation: [`MarkovGrid::predict`] with `action`, then [`MarkovGrid::correct`]
    /// with `reading`.
    pub fn step<M: MotionDensity, S: SensorModel>(
        &mut self,
        motion: &M,
        sensor: &S,
        action: &M::Action,
        reading: &S::Reading,
    ) -> Result<StepReport, StepError> {
        let predict = self.predict(motion, action)?;
        let correct = self.correct(sensor, reading);
        Ok(StepReport { predict_us: predict.predict_us, correct_us: correct.correct_us, predict, correct })
    }

    /// The mean (circular in heading) with its covariance, and the most probable cell.
    pub fn estimate(&self) -> GridEstimate {
        let layout = &self.layout;
        let n_xy = layout.n_xy();
        let (xs, ys, free) = (layout.free_centres_x(), layout.free_centres_y(), layout.free_xy());
        let centres = layout.headings().centres();
        // Per heading bin: mass, Σ p x, Σ p y, and the bin's most probable cell.
        let first: Vec<(f64, f64, f64, f64, usize)> = self
            .bel
            .par_chunks(n_xy)
            .map(|slab| {
                let (mut w, mut sx, mut sy, mut best, mut best_xy) = (0.0, 0.0, 0.0, -1.0, 0);
                for (k, &xy) in free.iter().enumerate() {
                    let p = slab[xy as usize];
                    w += p;
                    sx += p * xs[k];
                    sy += p * ys[k];
                    if p > best {
                        best = p;
                        best_xy = xy as usize;
                    }
                }
                (w, sx, sy, best, best_xy)
            })
            .collect();
        let (mut w, mut sx, mut sy, mut ss, mut sc) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut best, mut max_index) = (-1.0, 0);
        for (j, &(wb, sxb, syb, bb, bxy)) in first.iter().enumerate() {
            w += wb;
            sx += sxb;
            sy += syb;
            ss += wb * centres[j].sin();
            sc += wb * centres[j].cos();
            if bb > best {
                best = bb;
                max_index = j * n_xy + bxy;
            }
        }
        let w = if w > 0.0 { w } else { 1.0 };
        let mean = Pose2::new(sx / w, sy / w, ss.atan2(sc));
        let second: Vec<[f64; 6]> = self
            .bel
            .par_chunks(n_xy)
            .enumerate()
            .map(|(j, slab)| {
                let dt = wrap_angle(centres[j] - mean.theta);
                let mut c = [0.0; 6];
                for (k, &xy) in free.iter().enumerate() {
                    let p = slab[xy as usize];
                    let (dx, dy) = (xs[k] - mean.x, ys[k] - mean.y);
                    c[0] += p * dx * dx;
                    c[1] += p * dx * dy;
                    c[2] += p * dx * dt;
                    c[3] += p * dy * dy;
                    c[4] += p * dy * dt;
                    c[5] += p * dt * dt;
                }
                c
            })
            .collect();
        let mut c = [0.0; 6];
        for s in &second {
            for (a, b) in c.iter_mut().zip(s) {
                *a += b / w;
            }
        }
        let covariance = [[c[0], c[1], c[2]], [c[1], c[3], c[4]], [c[2], c[4], c[5]]];
        let max_cell = layout.cell_pose(max_index).unwrap_or(mean);
        GridEstimate { mean, covariance, max_cell, max_index, max_probability: best.max(0.0) }
    }
}

/// Accumulates destination heading bin `bin` of the prediction into `dest` (one slab of `n_xy` cells): every
/// source cell above `tau` spreads its probability through the kernel of its heading bin; passive cells of this
/// bin (0 < p ≤ τ) stay in place; cells that are not free are zeroed.
///
/// Two loop orders compute the same sums. A source slab in which more than a quarter of the cells are active, with
/// no passive cells to leave out (τ = 0), is added one kernel entry at a time as whole-row `axpy`s (long,
/// vectorised loops, zero cells included); sparser slabs are added one active source cell at a time (skipping the
/// rest). The order of additions into each destination cell is fixed either way.
fn convolve_into(
    dest: &mut [f64],
    bin: usize,
    src: &[f64],
    active_counts: &[usize],
    kernel: &MotionKernel,
    layout: &CellLayout,
    tau: f64,
) {
    dest.fill(0.0);
    let n_xy = layout.n_xy();
    let (w, h) = (layout.geometry().width() as i64, layout.geometry().height() as i64);
    for src_bin in 0..layout.n_theta() {
        if active_counts[src_bin] == 0 {
            continue;
        }
        let Some((rows, weights)) = kernel.group(src_bin, bin as i64 - src_bin as i64) else { continue };
        let slab = &src[src_bin * n_xy..(src_bin + 1) * n_xy];
        if tau == 0.0 && active_counts[src_bin] * 4 > n_xy {
            for r in rows {
                let dy = r.dy as i64;
                for iy in (-dy).max(0)..(h - dy).min(h) {
                    let src_row = &slab[(iy * w) as usize..((iy + 1) * w) as usize];
                    let y = iy + dy;
                    let dest_row = &mut dest[(y * w) as usize..((y + 1) * w) as usize];
                    for (i, &k) in weights[r.w0 as usize..(r.w0 + r.len) as usize].iter().enumerate() {
                        let dx = r.dx0 as i64 + i as i64;
                        let (x0, x1) = ((-dx).max(0), (w - dx).min(w));
                        if x0 >= x1 {
                            continue;
                        }
                        let s = &src_row[x0 as usize..x1 as usize];
                        let d = &mut dest_row[(x0 + dx) as usize..(x1 + dx) as usize];
                        for (d, &v) in d.iter_mut().zip(s) {
                            *d += v * k;
                        }
                    }
                }
            }
            continue;
        }
        for iy in 0..h {
            let src_row = &slab[(iy * w) as usize..((iy + 1) * w) as usize];
            for (ix, &v) in src_row.iter().enumerate() {
                // Probabilities are never NaN, so `v <= tau` is the negation of `v > tau`.
                if v <= tau {
                    continue;
                }
                let ix = ix as i64;
                for r in rows {
                    let y = iy + r.dy as i64;
                    if y < 0 || y >= h {
                        continue;
                    }
                    let x0 = ix + r.dx0 as i64;
                    let (cx0, cx1) = (x0.max(0), (x0 + r.len as i64).min(w));
                    if cx0 >= cx1 {
                        continue;
                    }
                    let wk = r.w0 as usize + (cx0 - x0) as usize;
                    let n = (cx1 - cx0) as usize;
                    let d = &mut dest[(y * w + cx0) as usize..(y * w + cx0) as usize + n];
                    for (d, &k) in d.iter_mut().zip(&weights[wk..wk + n]) {
                        *d += v * k;
                    }
                }
            }
        }
    }
    if tau > 0.0 {
        let own = &src[bin * n_xy..(bin + 1) * n_xy];
        for (d, &v) in dest.iter_mut().zip(own) {
            if v > 0.0 && v <= tau {
                *d += v;
            }
        }
    }
    for &xy in layout.blocked_xy() {
        dest[xy as usize] = 0.0;
    }
}
