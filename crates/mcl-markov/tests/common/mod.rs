//! Shared pieces of the integration tests: a bearing sensor, small maps, and the Bayes update computed directly
//! from its definition over the same cells.

#![allow(dead_code)]

use mcl_filter::{MotionDensity, Poses, Rng, SensorModel};
use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2, wrap_angle};
use mcl_markov::MarkovGrid;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::TAU;

/// Bearings (relative to the robot's heading) of known landmarks with Gaussian noise σ:
/// `p(o | x) = Πᵢ N(wrap(oᵢ − bearingᵢ(x)); 0, σ²)`.
pub struct Bearings {
    pub landmarks: Vec<Point2>,
    pub sigma: f64,
}

impl Bearings {
    pub fn expected(&self, pose: &Pose2, i: usize) -> f64 {
        let l = self.landmarks[i];
        wrap_angle((l.y - pose.y).atan2(l.x - pose.x) - pose.theta)
    }

    pub fn log_likelihood(&self, o: &[f64], pose: &Pose2) -> f64 {
        let norm = -(self.sigma * TAU.sqrt()).ln();
        (0..self.landmarks.len())
            .map(|i| {
                let d = wrap_angle(o[i] - self.expected(pose, i)) / self.sigma;
                norm - 0.5 * d * d
            })
            .sum()
    }

    pub fn simulate(&self, pose: &Pose2, rng: &mut Rng) -> Vec<f64> {
        (0..self.landmarks.len())
            .map(|i| {
                let e: f64 = StandardNormal.sample(rng);
                wrap_angle(self.expected(pose, i) + self.sigma * e)
            })
            .collect()
    }
}

impl SensorModel for Bearings {
    type Reading = Vec<f64>;
    type Prepared = Vec<f64>;

    fn prepare(&self, o: &Vec<f64>) -> Vec<f64> {
        o.clone()
    }

    fn log_likelihoods(&self, o: &Vec<f64>, poses: Poses<'_>, out: &mut [f64]) {
        for (i, l) in out.iter_mut().enumerate() {
            *l = self.log_likelihood(o, &poses.get(i));
        }
    }
}

/// A sensor whose every likelihood is the same value (NaN, −∞, ...): a reading that carries nothing or is broken.
pub struct Constant(pub f64);

impl SensorModel for Constant {
    type Reading = ();
    type Prepared = ();
    fn prepare(&self, _: &()) {}
    fn log_likelihoods(&self, _: &(), _: Poses<'_>, out: &mut [f64]) {
        out.fill(self.0);
    }
}

/// A `width_m × height_m` room (walls one map cell thick) with a block in it, on a map whose origin is `origin`.
pub fn room(width: usize, height: usize, resolution: f64, origin: Pose2) -> OccupancyGrid {
    let g = GridGeometry::new(width, height, resolution, origin).unwrap();
    let mut map = OccupancyGrid::filled(g, Occupancy::Free);
    for ix in 0..width {
        map[(ix, 0)] = Occupancy::Occupied;
        map[(ix, height - 1)] = Occupancy::Occupied;
    }
    for iy in 0..height {
        map[(0, iy)] = Occupancy::Occupied;
        map[(width - 1, iy)] = Occupancy::Occupied;
    }
    for iy in height / 3..height / 2 {
        for ix in width / 2..width / 2 + width / 6 {
            map[(ix, iy)] = Occupancy::Occupied;
        }
    }
    map
}

/// A deterministic, uneven prior over the cells (for brute-force comparisons), zero on some cells.
pub fn uneven_prior(n: usize) -> Vec<f64> {
    (0..n).map(|i| if i % 7 == 3 { 0.0 } else { 1.0 + ((i * 2654435761) % 1000) as f64 / 250.0 }).collect()
}

/// Like [`uneven_prior`], but non-zero on every `every`-th cell only (short brute-force sums; sparse beliefs take
/// the convolution's cell-by-cell loop, dense ones its row-by-row loop).
pub fn sparse_prior(n: usize, every: usize) -> Vec<f64> {
    uneven_prior(n).into_iter().enumerate().map(|(i, p)| if i % every == 0 { p } else { 0.0 }).collect()
}

/// The pose of the centre of lattice cell `(ix, iy, j)` of the grid, for any integers (inside the region or not).
pub fn lattice_pose(grid: &MarkovGrid, ix: i64, iy: i64, j: i64) -> Pose2 {
    let l = grid.layout();
    let p = l.geometry().grid_to_world(Point2::new(ix as f64 + 0.5, iy as f64 + 0.5));
    let h = l.headings();
    Pose2::new(p.x, p.y, h.min() + (j as f64 + 0.5) * h.width())
}

/// The prediction computed from the definition of the crate's documentation, without translation invariance or
/// kernels: `Bel⁻(c′) = Σ_c Bel(c) · (1/s²) Σ_u p(x(c′) | x_u(c), a) / Z_u(c)`, where `x_u(c)` are the `s²` spatial
/// sub-points of cell `c` (at its heading bin's centre) and `Z_u(c)` sums the density over every lattice centre within `reach` cells (and `reach_theta` bins,
/// or all bins when periodic) of `c`; then restricted to the free cells. Returns the unnormalised prediction.
pub fn brute_force_predict<M: MotionDensity>(
    grid: &MarkovGrid,
    prior: &[f64],
    motion: &M,
    action: &M::Action,
    subdivisions: usize,
    reach: i64,
    reach_theta: i64,
) -> Vec<f64> {
    let l = grid.layout();
    let (w, n_xy, n_theta) = (l.geometry().width() as i64, l.n_xy(), l.n_theta() as i64);
    let periodic = l.headings().is_periodic();
    let mut out = vec![0.0; l.n_cells()];
    let s = subdivisions;
    let sub = |i: usize| (i as f64 + 0.5) / s as f64 - 0.5;
    for (src, &p) in prior.iter().enumerate() {
        if p == 0.0 {
            continue;
        }
        let j = (src / n_xy) as i64;
        let (ix, iy) = ((src % n_xy) as i64 % w, (src % n_xy) as i64 / w);
        let mut k = vec![0.0; l.n_cells()];
        for ux in 0..s {
            for uy in 0..s {
                {
                    let g = Point2::new(ix as f64 + 0.5 + sub(ux), iy as f64 + 0.5 + sub(uy));
                    let pw = l.geometry().grid_to_world(g);
                    let h = l.headings();
                    let from = Pose2::new(pw.x, pw.y, h.min() + (j as f64 + 0.5) * h.width());
                    let (t_lo, t_hi) = if periodic { (0, n_theta - 1) } else { (j - reach_theta, j + reach_theta) };
                    let mut z = 0.0;
                    for jj in t_lo..=t_hi {
                        for yy in iy - reach..=iy + reach {
                            for xx in ix - reach..=ix + reach {
                                z += motion.log_density(&lattice_pose(grid, xx, yy, jj), &from, action).exp();
                            }
                        }
                    }
                    for (dst, kv) in k.iter_mut().enumerate() {
                        if !l.is_free(dst) {
                            continue;
                        }
                        let to = l.cell_pose(dst).unwrap();
                        *kv += motion.log_density(&to, &from, action).exp() / z / (s * s) as f64;
                    }
                }
            }
        }
        for (o, kv) in out.iter_mut().zip(&k) {
            *o += p * kv;
        }
    }
    out
}

/// Normalises `v` to sum one and returns the sum before.
pub fn normalise(v: &mut [f64]) -> f64 {
    let s: f64 = v.iter().sum();
    v.iter_mut().for_each(|x| *x /= s);
    s
}

/// The correction from its definition: `Bel(c) ∝ Bel⁻(c) · p(o | x(c))`, with the largest log likelihood
/// subtracted first.
pub fn brute_force_correct(grid: &MarkovGrid, predicted: &[f64], log_lik: impl Fn(&Pose2) -> f64) -> Vec<f64> {
    let l = grid.layout();
    let ll: Vec<f64> = (0..l.n_cells()).map(|i| log_lik(&l.cell_pose(i).unwrap())).collect();
    let max = ll.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut out: Vec<f64> = predicted.iter().zip(&ll).map(|(p, l)| p * (l - max).exp()).collect();
    normalise(&mut out);
    out
}

/// The largest absolute difference between two arrays.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}
