//! The exact Euclidean distance transform of an occupancy grid, in linear time.
//!
//! The algorithm is Felzenszwalb & Huttenlocher, "Distance transforms of sampled functions", Theory of Computing 8
//! (2012): the squared distance transform is separable, so a 1-D transform along every column (here the distance to
//! the nearest obstacle in the column, two sweeps) is followed by a 1-D transform along every row that computes the
//! lower envelope of the parabolas `(y − q)² + f(q)`. All arithmetic is exact integer arithmetic (the parabola
//! intersections are fractions compared by cross-multiplication), so the result equals the brute-force minimum.
//!
//! The likelihood-field sensor model (Probabilistic Robotics §6.4, nav2_amcl's `laser_likelihood_max_dist`) looks up
//! this table at every beam end point. Both passes read and write memory contiguously: the column pass sweeps whole
//! rows forward and backward, the row pass runs in place and in parallel with rayon; the result does not depend on
//! the number of threads.

use crate::grid::{Grid, Occupancy, OccupancyGrid};
use rayon::prelude::*;

/// Which cells count as obstacles for [`distance_transform_with`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DistanceTransformConfig {
    /// Whether unknown cells count as obstacles (default `false`: only occupied cells do, as nav2_amcl's likelihood
    /// field).
    pub unknown_is_obstacle: bool,
}

/// Squared distances in cells, stored in the narrowest integer that holds every squared distance of the grid
/// (`u32` for grids up to 46,340 cells a side, `u64` beyond), with the maximum value meaning "no obstacle".
trait SquaredDistance: Copy + Send + Sync + Eq {
    const NONE: Self;
    /// `v`, which the caller guarantees is below `NONE`.
    fn from_u64(v: u64) -> Self;
    fn to_u64(self) -> u64;
}

impl SquaredDistance for u32 {
    const NONE: Self = u32::MAX;
    #[inline]
    fn from_u64(v: u64) -> Self {
        v as u32
    }
    #[inline]
    fn to_u64(self) -> u64 {
        u64::from(self)
    }
}

impl SquaredDistance for u64 {
    const NONE: Self = u64::MAX;
    #[inline]
    fn from_u64(v: u64) -> Self {
        v
    }
    #[inline]
    fn to_u64(self) -> u64 {
        self
    }
}

/// Distance in metres from each cell centre to the nearest occupied cell centre; 0 in occupied cells, and
/// `f32::INFINITY` everywhere when the grid has no occupied cell. Unknown cells are not obstacles.
pub fn distance_transform(grid: &OccupancyGrid) -> Grid<f32> {
    distance_transform_with(grid, &DistanceTransformConfig::default())
}

/// [`distance_transform`] with a choice of which cells are obstacles.
pub fn distance_transform_with(grid: &OccupancyGrid, cfg: &DistanceTransformConfig) -> Grid<f32> {
    let unknown = cfg.unknown_is_obstacle;
    let is_obstacle = move |c: &Occupancy| match c {
        Occupancy::Occupied => true,
        Occupancy::Unknown => unknown,
        Occupancy::Free => false,
    };
    let (w, h) = (grid.width() as u64, grid.height() as u64);
    if (w - 1).saturating_mul(w - 1).saturating_add((h - 1).saturating_mul(h - 1)) < u64::from(u32::MAX) {
        metric_transform::<u32, _>(grid, is_obstacle)
    } else {
        metric_transform::<u64, _>(grid, is_obstacle)
    }
}

fn metric_transform<S: SquaredDistance, T: Sync>(grid: &Grid<T>, is_obstacle: impl Fn(&T) -> bool + Sync) -> Grid<f32> {
    let (w, h) = (grid.width(), grid.height());
    let d2 = squared_transform::<S, T>(w, h, grid.data(), is_obstacle);
    let res = grid.resolution();
    let data = d2
        .par_iter()
        .map(|&s| if s == S::NONE { f32::INFINITY } else { ((s.to_u64() as f64).sqrt() * res) as f32 })
        .collect();
    Grid::from_vec_unchecked(*grid.geometry(), data)
}

/// Squared distances in cells (`S::NONE` where no obstacle exists) for a `width × height` grid stored row by row,
/// obstacles where `is_obstacle` holds.
///
/// Pass 1 runs along the columns, but row by row: a forward and a backward sweep over whole rows, so every access
/// is contiguous (and vectorisable). Pass 2 computes the lower envelope along each row, in place, in parallel.
fn squared_transform<S: SquaredDistance, T: Sync>(
    width: usize,
    height: usize,
    cells: &[T],
    is_obstacle: impl Fn(&T) -> bool + Sync,
) -> Vec<S> {
    debug_assert_eq!(cells.len(), width * height);
    let zero = S::from_u64(0);
    let step = |d: S| if d == S::NONE { S::NONE } else { S::from_u64(d.to_u64() + 1) };
    // Pass 1a: distance in cells to the nearest obstacle at or below in the same column.
    let mut buf = vec![S::NONE; width * height];
    for (d, c) in buf[..width].iter_mut().zip(&cells[..width]) {
        if is_obstacle(c) {
            *d = zero;
        }
    }
    for y in 1..height {
        let (done, rest) = buf.split_at_mut(y * width);
        let below = &done[(y - 1) * width..];
        let row = &cells[y * width..(y + 1) * width];
        for ((d, &b), c) in rest[..width].iter_mut().zip(below).zip(row) {
            *d = if is_obstacle(c) { zero } else { step(b) };
        }
    }
    // Pass 1b: or above; then squared.
    for y in (0..height.saturating_sub(1)).rev() {
        let (head, above) = buf.split_at_mut((y + 1) * width);
        let row = &mut head[y * width..];
        for (d, &a) in row.iter_mut().zip(&above[..width]) {
            let up = step(a);
            if up != S::NONE && (*d == S::NONE || up.to_u64() < d.to_u64()) {
                *d = up;
            }
        }
    }
    buf.par_iter_mut().for_each(|d| {
        if *d != S::NONE {
            let v = d.to_u64();
            *d = S::from_u64(v * v);
        }
    });
    // Pass 2, along rows.
    buf.par_chunks_mut(width).for_each_init(|| Envelope::with_capacity(width), |env, row| env.transform(row));
    buf
}

/// Scratch space for the lower envelope of parabolas (Felzenszwalb & Huttenlocher 2012, Algorithm 1).
///
/// The boundaries between parabolas are rationals kept as integer fractions `num / den` (`den > 0`) and compared by
/// cross-multiplication in `i128`, so the envelope is exact and needs no division.
struct Envelope {
    /// Locations of the parabolas in the envelope, and their values there (so the row can be overwritten).
    v: Vec<usize>,
    fv: Vec<u64>,
    /// Where parabola `v[k]` starts being the lowest, as `z_num[k] / z_den[k]`; entry 0 stands for −∞ and is never
    /// read.
    z_num: Vec<i64>,
    z_den: Vec<i64>,
}

impl Envelope {
    fn with_capacity(n: usize) -> Self {
        Self {
            v: Vec::with_capacity(n),
            fv: Vec::with_capacity(n),
            z_num: Vec::with_capacity(n),
            z_den: Vec::with_capacity(n),
        }
    }

    /// Replaces `f` by `q ↦ min_p (q − p)² + f[p]` over the finite `f[p]` (all `NONE` when every `f` is `NONE`).
    fn transform<S: SquaredDistance>(&mut self, f: &mut [S]) {
        self.v.clear();
        self.fv.clear();
        self.z_num.clear();
        self.z_den.clear();
        // The parabolas p < q intersect at s = (key(q) − key(p)) / (2 (q − p)), key(p) = f(p) + p²; the keys fit
        // `i64` because they are at most twice the largest squared distance of any grid that fits in memory.
        let key = |p: usize, fp: u64| (fp + (p as u64) * (p as u64)) as i64;
        for (q, &fq) in f.iter().enumerate() {
            if fq == S::NONE {
                continue;
            }
            let fq = fq.to_u64();
            let kq = key(q, fq);
            let (mut num, mut den) = (0i64, 1i64);
            while let (Some(&p), Some(&fp)) = (self.v.last(), self.fv.last()) {
                num = kq - key(p, fp);
                den = 2 * (q - p) as i64;
                let last = self.v.len() - 1;
                // s ≤ z[last]? (z[0] = −∞: never.)
                if last > 0
                    && i128::from(num) * i128::from(self.z_den[last]) <= i128::from(self.z_num[last]) * i128::from(den)
                {
                    self.v.pop();
                    self.fv.pop();
                    self.z_num.pop();
                    self.z_den.pop();
                } else {
                    break;
                }
            }
            self.v.push(q);
            self.fv.push(fq);
            self.z_num.push(num);
            self.z_den.push(den);
        }
        if self.v.is_empty() {
            return; // every value is already NONE
        }
        let mut k = 0;
        for (q, o) in f.iter_mut().enumerate() {
            // Advance while z[k + 1] < q.
            while k + 1 < self.v.len()
                && i128::from(self.z_num[k + 1]) < i128::from(q as i64) * i128::from(self.z_den[k + 1])
            {
                k += 1;
            }
            let dq = q.abs_diff(self.v[k]) as u64;
            // Below NONE: at most the largest squared distance of the grid, which fits `S` by its choice.
            *o = S::from_u64(dq * dq + self.fv[k]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridGeometry;
    use crate::pose::Pose2;

    const NONE: u64 = u64::MAX;

    /// Squared distances of the `S` path.
    fn squared<S: SquaredDistance>(w: usize, h: usize, cells: &[bool]) -> Vec<u64> {
        let d = squared_transform::<S, bool>(w, h, cells, |c| *c);
        d.into_iter().map(|s| if s == S::NONE { NONE } else { s.to_u64() }).collect()
    }

    fn brute(w: usize, h: usize, obstacles: &[(usize, usize)]) -> Vec<u64> {
        let mut out = vec![NONE; w * h];
        for y in 0..h {
            for x in 0..w {
                for &(ox, oy) in obstacles {
                    let d = (x.abs_diff(ox) as u64).pow(2) + (y.abs_diff(oy) as u64).pow(2);
                    out[y * w + x] = out[y * w + x].min(d);
                }
            }
        }
        out
    }

    #[test]
    fn matches_brute_force_on_a_fixed_pattern() {
        let (w, h) = (37, 23);
        let obstacles = [(0, 0), (36, 22), (10, 5), (11, 5), (20, 17), (3, 20)];
        let mut cells = vec![false; w * h];
        for &(x, y) in &obstacles {
            cells[y * w + x] = true;
        }
        let expected = brute(w, h, &obstacles);
        assert_eq!(squared::<u32>(w, h, &cells), expected);
        assert_eq!(squared::<u64>(w, h, &cells), expected);
        // No obstacle at all.
        assert!(squared::<u32>(w, h, &vec![false; w * h]).iter().all(|&v| v == NONE));
    }

    #[test]
    fn matches_brute_force_on_a_larger_sparse_grid() {
        // Long rows and columns exercise deep envelopes; a fixed linear congruential sequence places the obstacles.
        let (w, h) = (211, 157);
        let mut state = 12345u64;
        let mut next = |m: usize| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as usize % m
        };
        let obstacles: Vec<(usize, usize)> = (0..40).map(|_| (next(w), next(h))).collect();
        let mut cells = vec![false; w * h];
        for &(x, y) in &obstacles {
            cells[y * w + x] = true;
        }
        assert_eq!(squared::<u32>(w, h, &cells), brute(w, h, &obstacles));
    }

    #[test]
    fn identical_for_any_number_of_threads() {
        let geo = GridGeometry::new(300, 200, 0.05, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        for i in 0..200 {
            g[((i * 37) % 300, (i * 53) % 200)] = Occupancy::Occupied;
        }
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| distance_transform(&g))
        };
        assert_eq!(run(1).fingerprint(), run(2).fingerprint());
    }

    #[test]
    fn no_obstacles_gives_infinity() {
        let geo = GridGeometry::new(5, 4, 0.1, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        g[(2, 2)] = Occupancy::Unknown;
        let d = distance_transform(&g);
        assert!(d.data().iter().all(|v| *v == f32::INFINITY));
        // Counting unknown cells as obstacles gives finite distances.
        let d = distance_transform_with(&g, &DistanceTransformConfig { unknown_is_obstacle: true });
        assert_eq!(d[(2, 2)], 0.0);
        assert!((d[(0, 0)] - (8f32).sqrt() * 0.1).abs() < 1e-6);
    }

    #[test]
    fn single_row_and_column_grids() {
        let geo = GridGeometry::new(6, 1, 0.5, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        g[(4, 0)] = Occupancy::Occupied;
        let d = distance_transform(&g);
        assert_eq!(d.data(), &[2.0, 1.5, 1.0, 0.5, 0.0, 0.5]);
        let geo = GridGeometry::new(1, 3, 1.0, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        g[(0, 0)] = Occupancy::Occupied;
        assert_eq!(distance_transform(&g).data(), &[0.0, 1.0, 2.0]);
    }
}
