//! The motion model discretised into a convolution kernel over cell offsets, one per source heading bin.
//!
//! # The discretisation
//!
//! Prediction computes `Bel⁻(c′) = Σ_c Bel(c) · k(c′ | c)` over cells `c, c′` (the article's eq. 6 with the integral
//! over poses replaced by a sum over cells, Fox et al. 1999 §3.3). The transition weight is the motion density at
//! the destination cell's centre, normalised over the destination lattice:
//!
//! ```text
//! k(c′ | c) = p(x(c′) | x(c), a) / Σ_{c″ ∈ Λ} p(x(c″) | x(c), a)
//! ```
//!
//! where `x(c)` is the pose at the centre of cell `c` and `Λ` is the infinite lattice of cell centres (all
//! integer cell offsets, all heading bins), i.e. the cells of the region *and beyond it*. Normalising per source
//! cell makes the kernel a probability distribution over destinations whatever the cell size: a motion density
//! much narrower than a cell puts all the mass on the nearest centre instead of being under- or over-counted by
//! a Riemann sum. With [`KernelParams::source_subdivisions`] `s` > 1, `x(c)` is replaced by `s³` points spread
//! evenly in the source cell and `k` is the average of their normalised kernels.
//!
//! The odometry model moves a pose by `x′ = x ⊕ m̂`, which commutes with translations of the plane, so
//! `k(c′ | c)` depends only on the offset `c′ − c` and on the heading bin of `c`. The kernel is therefore built
//! once per action and source heading bin, from the centre of spatial cell (0, 0), and used for every cell of
//! that bin. A motion model used here must have this translation invariance (any model of the form
//! `x′ = x ⊕ noise(a, θ)` does, for instance [`mcl_filter::toy::ToyMotion`] and the odometry models of
//! `mcl-motion`).
//!
//! # Exploring the kernel
//!
//! The sum over `Λ` runs over the offsets where the density is not negligible, found by a flood fill: it starts
//! from the offsets nearest to [`KernelParams::seed_samples`] motions drawn from the source (a fixed seed per
//! heading bin, so the kernel is deterministic) and visits the six lattice neighbours of every offset whose
//! density, for some source point, exceeds `tolerance / 100` of that point's peak (e⁻⁷⁴⁵, the underflow of
//! `exp`, when the tolerance is 0). The fill follows the shape of the density (elongated, correlated, curved)
//! instead of a bounding box, and is limited to twice the region's extent per axis around the seeds' mean, the
//! whole circle of headings and [`KernelParams::max_entries_per_bin`] offsets. Then the lightest entries that together hold at most
//! `tolerance` are dropped and the rest renormalised; each row of a heading offset is stored as runs of
//! consecutive offsets, which the convolution adds with a tight loop.

use crate::layout::{CellLayout, HeadingBins};
use crate::params::KernelParams;
use mcl_filter::{MotionDensity, PosesMut, seeded};
use mcl_geometry::{GridGeometry, Point2, Pose2, wrap_angle};
use rayon::prelude::*;
use std::collections::HashMap;
use thiserror::Error;

/// Seed of the samples that seed the kernel of heading bin `j` (the seed is this plus `j`).
const SEED: u64 = 0x6D61_726B_6F76_0001;
/// `ln` of the smallest positive ratio `exp` represents (the flood's threshold when the tolerance is 0).
const LN_UNDERFLOW: f64 = -745.0;

/// Why a motion kernel could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum KernelError {
    /// The motion model drew a non-finite pose (a non-finite action).
    #[error("motion kernel of heading bin {heading_bin}: the motion model sampled a non-finite pose")]
    NonFiniteSample {
        /// The source heading bin.
        heading_bin: usize,
    },
    /// The motion density was zero or NaN at every explored offset, or +∞ at one.
    #[error(
        "motion kernel of heading bin {heading_bin}: the motion density is not finite and positive near the \
         sampled displacements"
    )]
    NoDensity {
        /// The source heading bin.
        heading_bin: usize,
    },
}

/// One run of destination offsets of a kernel: `dy`, and `dx` from `dx0` to `dx0 + len − 1`, whose weights start
/// at `w0` in the kernel's weight array.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Row {
    pub dy: i32,
    pub dx0: i32,
    pub len: u32,
    pub w0: u32,
}

/// The kernel of one source heading bin, with the scratch its construction reuses.
#[derive(Clone, Debug, Default)]
struct BinKernel {
    /// Heading offset of `groups[0]`.
    t_lo: i64,
    /// Per heading offset `t_lo + g`, the range of `rows`.
    groups: Vec<(u32, u32)>,
    rows: Vec<Row>,
    weights: Vec<f64>,
    /// Explored offsets `(dx, dy, dθ)`, in the order they were found.
    offsets: Vec<[i32; 3]>,
    /// `ln p` of each explored offset from each source point (`offsets.len() × n_sources`).
    logs: Vec<f64>,
    /// Normalised weight of each explored offset.
    dense: Vec<f64>,
    index: HashMap<[i32; 3], u32>,
    order: Vec<u32>,
    sorted: Vec<f64>,
    sources: Vec<Pose2>,
    peaks: Vec<f64>,
    sample_x: Vec<f64>,
    sample_y: Vec<f64>,
    sample_t: Vec<f64>,
}

/// What a kernel build needs to know about the grid.
struct Frame<'a> {
    geometry: &'a GridGeometry,
    headings: &'a HeadingBins,
    params: &'a KernelParams,
    /// Largest distance from the seeds' mean offset explored along x and y (cells) and, for non-periodic headings,
    /// θ (bins).
    caps: [i64; 3],
}

/// The motion kernel of one action: `k(c′ | c)` as a function of the offset `c′ − c` for each source heading bin
/// (module documentation). Rebuilt by every prediction, reusing its buffers.
#[derive(Clone, Debug, Default)]
pub struct MotionKernel {
    bins: Vec<BinKernel>,
    n_theta: usize,
    periodic: bool,
}

impl MotionKernel {
    /// An empty kernel for a grid with `n_theta` heading bins.
    pub(crate) fn new(n_theta: usize, periodic: bool) -> Self {
        Self { bins: vec![BinKernel::default(); n_theta], n_theta, periodic }
    }

    /// Builds the kernel of `action` for every source heading bin of `layout`, in parallel over bins.
    pub(crate) fn build<M: MotionDensity>(
        &mut self,
        motion: &M,
        action: &M::Action,
        layout: &CellLayout,
        params: &KernelParams,
    ) -> Result<(), KernelError> {
        let g = layout.geometry();
        let frame = Frame {
            geometry: g,
            headings: layout.headings(),
            params,
            caps: [2 * g.width().max(4) as i64, 2 * g.height().max(4) as i64, 2 * layout.n_theta().max(4) as i64],
        };
        let results: Vec<Result<(), KernelError>> =
            self.bins.par_iter_mut().enumerate().map(|(j, bin)| bin.build(j, motion, action, &frame)).collect();
        results.into_iter().collect()
    }

    /// Number of heading bins.
    #[inline]
    pub fn n_theta(&self) -> usize {
        self.n_theta
    }

    /// Number of weights over all source heading bins.
    pub fn n_entries(&self) -> usize {
        self.bins.iter().map(|b| b.weights.len()).sum()
    }

    /// Number of weights of source heading bin `bin` (0 past the end).
    pub fn bin_entries(&self, bin: usize) -> usize {
        self.bins.get(bin).map_or(0, |b| b.weights.len())
    }

    /// Number of offsets at which the motion density was evaluated for source heading bin `bin` (the kernel's
    /// construction cost is this times the number of source points).
    pub fn bin_explored(&self, bin: usize) -> usize {
        self.bins.get(bin).map_or(0, |b| b.offsets.len())
    }

    /// `k(c′ | c)` for a source in heading bin `bin` and the destination offset `(dx, dy)` cells, `dtheta` bins
    /// (taken modulo the number of bins when the headings cover the circle); 0 outside the kernel.
    pub fn weight(&self, bin: usize, dx: i64, dy: i64, dtheta: i64) -> f64 {
        let Some(b) = self.bins.get(bin) else { return 0.0 };
        let Some((rows, w)) = self.group_of(b, dtheta) else { return 0.0 };
        for r in rows {
            if r.dy as i64 == dy && dx >= r.dx0 as i64 && dx < r.dx0 as i64 + r.len as i64 {
                return w[r.w0 as usize + (dx - r.dx0 as i64) as usize];
            }
        }
        0.0
    }

    /// The rows and weights of source heading bin `bin` for heading offset `dtheta` (wrapped when periodic).
    #[inline]
    pub(crate) fn group(&self, bin: usize, dtheta: i64) -> Option<(&[Row], &[f64])> {
        self.group_of(&self.bins[bin], dtheta)
    }

    #[inline]
    fn group_of<'a>(&self, b: &'a BinKernel, dtheta: i64) -> Option<(&'a [Row], &'a [f64])> {
        let g = if self.periodic { (dtheta - b.t_lo).rem_euclid(self.n_theta as i64) } else { dtheta - b.t_lo };
        let &(start, end) = b.groups.get(usize::try_from(g).ok()?)?;
        (end > start).then(|| (&b.rows[start as usize..end as usize], &b.weights[..]))
    }

    /// Heap bytes held by the kernel and its construction scratch.
    pub fn memory_bytes(&self) -> usize {
        self.bins
            .iter()
            .map(|b| {
                8 * (b.weights.capacity()
                    + b.logs.capacity()
                    + b.dense.capacity()
                    + b.sorted.capacity()
                    + b.peaks.capacity()
                    + b.sample_x.capacity()
                    + b.sample_y.capacity()
                    + b.sample_t.capacity()
                    + b.groups.capacity())
                    + 12 * b.offsets.capacity()
                    + 4 * b.order.capacity()
                    + 24 * b.sources.capacity()
                    + 20 * b.index.capacity()
                    + std::mem::size_of::<Row>() * b.rows.capacity()
            })
            .sum::<usize>()
            + std::mem::size_of::<BinKernel>() * self.bins.capacity()
    }
}

impl BinKernel {
    fn build<M: MotionDensity>(
        &mut self,
        bin: usize,
        motion: &M,
        action: &M::Action,
        f: &Frame<'_>,
    ) -> Result<(), KernelError> {
        let geometry = f.geometry;
        let theta = f.headings.centres()[bin];
        let dtheta = f.headings.width();
        let n_theta = f.headings.len() as i64;
        let periodic = f.headings.is_periodic();

        // The source points: a midpoint rule over the source cell (module documentation).
        let (s, st) = (f.params.source_subdivisions, f.params.source_heading_subdivisions);
        let sub = |i: usize, n: usize| (i as f64 + 0.5) / n as f64 - 0.5;
        self.sources.clear();
        for ux in 0..s {
            for uy in 0..s {
                for ut in 0..st {
                    let p = geometry.grid_to_world(Point2::new(0.5 + sub(ux, s), 0.5 + sub(uy, s)));
                    self.sources.push(Pose2::new(p.x, p.y, theta + sub(ut, st) * dtheta));
                }
            }
        }
        let n_src = self.sources.len();

        // Seeds: the offsets nearest to a few motions drawn from the cell centre.
        let n = f.params.seed_samples;
        let reference = geometry.cell_center(0, 0);
        let ref_grid = geometry.world_to_grid(reference);
        for v in [&mut self.sample_x, &mut self.sample_y, &mut self.sample_t] {
            v.clear();
        }
        self.sample_x.resize(n, reference.x);
        self.sample_y.resize(n, reference.y);
        self.sample_t.resize(n, theta);
        let mut rng = seeded(SEED.wrapping_add(bin as u64));
        motion.sample(action, PosesMut::new(&mut self.sample_x, &mut self.sample_y, &mut self.sample_t), &mut rng);
        let mut mean = [0.0; 3];
        for i in 0..n {
            let p = Pose2 { x: self.sample_x[i], y: self.sample_y[i], theta: self.sample_t[i] };
            if !p.is_finite() {
                return Err(KernelError::NonFiniteSample { heading_bin: bin });
            }
            let g = geometry.world_to_grid(p.position());
            self.sample_x[i] = g.x - ref_grid.x;
            self.sample_y[i] = g.y - ref_grid.y;
            self.sample_t[i] = wrap_angle(p.theta - theta) / dtheta;
            for (m, v) in mean.iter_mut().zip([self.sample_x[i], self.sample_y[i], self.sample_t[i]]) {
                *m += v / n as f64;
            }
        }
        let centre = mean.map(|m| m.round() as i64);
        // Heading offsets are kept in one turn [t_base, t_base + n) when periodic, so each bin appears once.
        let t_base = centre[2] - n_theta / 2;
        let canon = |t: i64| if periodic { t_base + (t - t_base).rem_euclid(n_theta) } else { t };
        let inside = |o: [i64; 3]| {
            (o[0] - centre[0]).abs() <= f.caps[0]
                && (o[1] - centre[1]).abs() <= f.caps[1]
                && (periodic || (o[2] - centre[2]).abs() <= f.caps[2])
        };

        self.offsets.clear();
        self.logs.clear();
        self.index.clear();
        self.peaks.clear();
        self.peaks.resize(n_src, f64::NEG_INFINITY);
        let visit = |k: &mut Self, o: [i64; 3]| -> Result<(), KernelError> {
            let o = [o[0], o[1], canon(o[2])];
            if !inside(o) || k.offsets.len() >= f.params.max_entries_per_bin {
                return Ok(());
            }
            let key = [o[0] as i32, o[1] as i32, o[2] as i32];
            if k.index.contains_key(&key) {
                return Ok(());
            }
            k.index.insert(key, k.offsets.len() as u32);
            k.offsets.push(key);
            let to_p = geometry.grid_to_world(Point2::new(0.5 + o[0] as f64, 0.5 + o[1] as f64));
            let to = Pose2::new(to_p.x, to_p.y, theta + o[2] as f64 * dtheta);
            for u in 0..n_src {
                let l = motion.log_density(&to, &k.sources[u], action);
                if l == f64::INFINITY {
                    return Err(KernelError::NoDensity { heading_bin: bin });
                }
                let l = if l.is_nan() { f64::NEG_INFINITY } else { l };
                k.peaks[u] = k.peaks[u].max(l);
                k.logs.push(l);
            }
            Ok(())
        };
        for i in 0..n {
            let o = [self.sample_x[i].round() as i64, self.sample_y[i].round() as i64, self.sample_t[i].round() as i64];
            visit(self, o)?;
        }
        // Breadth-first flood fill over the six lattice neighbours of every significant offset.
        let ln_rho =
            if f.params.tolerance > 0.0 { (f.params.tolerance / 100.0).ln().max(LN_UNDERFLOW) } else { LN_UNDERFLOW };
        let mut cursor = 0;
        while cursor < self.offsets.len() {
            let e = cursor;
            cursor += 1;
            let logs = &self.logs[e * n_src..(e + 1) * n_src];
            if !logs.iter().zip(&self.peaks).any(|(&l, &p)| l - p > ln_rho) {
                continue;
            }
            let [x, y, t] = self.offsets[e].map(i64::from);
            for o in [[x - 1, y, t], [x + 1, y, t], [x, y - 1, t], [x, y + 1, t], [x, y, t - 1], [x, y, t + 1]] {
                visit(self, o)?;
            }
        }
        if !self.peaks.iter().all(|p| p.is_finite()) {
            return Err(KernelError::NoDensity { heading_bin: bin });
        }

        // Normalise each source point's kernel over the explored offsets and average them.
        let m = self.offsets.len();
        self.dense.clear();
        self.dense.resize(m, 0.0);
        let share = 1.0 / n_src as f64;
        for u in 0..n_src {
            let peak = self.peaks[u];
            let sum: f64 = (0..m).map(|e| (self.logs[e * n_src + u] - peak).exp()).sum();
            let scale = share / sum;
            for e in 0..m {
                self.dense[e] += (self.logs[e * n_src + u] - peak).exp() * scale;
            }
        }
        self.compress(f.params.tolerance);
        Ok(())
    }

    /// Trims the lightest entries (at most `tolerance` of the mass) and stores the rest as rows of runs.
    fn compress(&mut self, tolerance: f64) {
        self.sorted.clear();
        self.sorted.extend(self.dense.iter().copied().filter(|&v| v > 0.0));
        self.sorted.sort_unstable_by(f64::total_cmp);
        let mut cutoff = 0.0;
        let mut dropped = 0.0;
        for &v in &self.sorted {
            if dropped + v > tolerance {
                cutoff = v;
                break;
            }
            dropped += v;
        }
        self.order.clear();
        self.order.extend((0..self.dense.len() as u32).filter(|&e| {
            let v = self.dense[e as usize];
            v > 0.0 && v >= cutoff
        }));
        let offsets = &self.offsets;
        self.order.sort_unstable_by_key(|&e| {
            let [x, y, t] = offsets[e as usize];
            (t, y, x)
        });
        self.rows.clear();
        self.weights.clear();
        self.groups.clear();
        // `build` found a finite peak for every source point, so some entry is positive and kept.
        let Some(&first) = self.order.first() else { return };
        self.t_lo = i64::from(self.offsets[first as usize][2]);
        let mut prev: Option<[i32; 3]> = None;
        for &e in &self.order {
            let o = self.offsets[e as usize];
            let g = (i64::from(o[2]) - self.t_lo) as usize;
            while self.groups.len() <= g {
                let at = self.rows.len() as u32;
                self.groups.push((at, at));
            }
            let continues = prev.is_some_and(|p| p[2] == o[2] && p[1] == o[1] && p[0] + 1 == o[0]);
            if continues {
                if let Some(r) = self.rows.last_mut() {
                    r.len += 1;
                }
            } else {
                self.rows.push(Row { dy: o[1], dx0: o[0], len: 1, w0: self.weights.len() as u32 });
            }
            self.weights.push(self.dense[e as usize]);
            self.groups[g].1 = self.rows.len() as u32;
            prev = Some(o);
        }
        let total: f64 = self.weights.iter().sum();
        let inv = 1.0 / total;
        self.weights.iter_mut().for_each(|v| *v *= inv);
    }
}
