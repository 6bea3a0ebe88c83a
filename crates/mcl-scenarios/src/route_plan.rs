//! Routes through any map's free space, planned automatically, so the experiments run on a user's own building.
//!
//! 1. Cells whose distance to the nearest occupied or unknown cell is at least the clearance are *safe*; only the
//!    largest 4-connected region of safe cells is used.
//! 2. Waypoints are chosen by farthest-point sampling over the safe cells (the first from the seed), so they spread
//!    over the whole region, rooms included.
//! 3. They are ordered by a nearest-neighbour tour improved by 2-opt (Euclidean lengths).
//! 4. Consecutive waypoints are joined by A* over the safe cells (8-connected), with a step cost that grows near
//!    walls so paths keep to the middle of corridors and doors.
//! 5. Each leg is shortened by line-of-sight shortcuts that stay in safe cells; the result is a closed polyline.

use crate::robot::Route;
use mcl_filter::seeded;
use mcl_geometry::{DistanceTransformConfig, OccupancyGrid, Point2, distance_transform_with};
use rand::RngExt;
use serde::Serialize;
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use thiserror::Error;

/// How a route is planned.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RoutePlanConfig {
    /// Minimum distance from the route to any occupied or unknown cell, metres.
    pub clearance: f64,
    /// Number of waypoints the route visits.
    pub waypoints: usize,
    /// Seed of the first waypoint.
    pub seed: u64,
}

impl Default for RoutePlanConfig {
    fn default() -> Self {
        Self { clearance: 0.4, waypoints: 12, seed: 1 }
    }
}

/// Why no route could be planned.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RoutePlanError {
    /// No free cell is far enough from obstacles.
    #[error("the map has no free space at least {clearance} m from obstacles and unknown cells; a route needs it")]
    NoSafeSpace {
        /// The clearance asked for.
        clearance: f64,
    },
    /// The configuration is out of range.
    #[error("route planning: {0}")]
    Config(&'static str),
}

#[derive(Copy, Clone, PartialEq)]
struct Open {
    f: f64,
    cell: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, ties by cell index so the search is deterministic.
        other.f.total_cmp(&self.f).then_with(|| other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Plans a closed route through the map's free space (module documentation).
pub fn plan_route(map: &OccupancyGrid, config: &RoutePlanConfig) -> Result<Route, RoutePlanError> {
    if !(config.clearance.is_finite() && config.clearance >= 0.0) {
        return Err(RoutePlanError::Config("clearance must be a non-negative number of metres"));
    }
    if config.waypoints < 2 {
        return Err(RoutePlanError::Config("a route needs at least two waypoints"));
    }
    let g = map.geometry();
    let (w, h) = (g.width(), g.height());
    let dist = distance_transform_with(map, &DistanceTransformConfig { unknown_is_obstacle: true });
    let free = |i: usize| map.data()[i] == mcl_geometry::Occupancy::Free;
    let safe: Vec<bool> = (0..w * h).map(|i| free(i) && f64::from(dist.data()[i]) >= config.clearance).collect();

    // The largest 4-connected safe region.
    let mut label = vec![u32::MAX; w * h];
    let mut best: (usize, u32) = (0, u32::MAX);
    let mut stack = Vec::new();
    let mut n_labels = 0u32;
    for start in 0..w * h {
        if !safe[start] || label[start] != u32::MAX {
            continue;
        }
        let mut size = 0usize;
        label[start] = n_labels;
        stack.push(start);
        while let Some(c) = stack.pop() {
            size += 1;
            let (x, y) = (c % w, c / w);
            let mut visit = |n: usize| {
                if safe[n] && label[n] == u32::MAX {
                    label[n] = n_labels;
                    stack.push(n);
                }
            };
            if x > 0 {
                visit(c - 1);
            }
            if x + 1 < w {
                visit(c + 1);
            }
            if y > 0 {
                visit(c - w);
            }
            if y + 1 < h {
                visit(c + w);
            }
        }
        if size > best.0 {
            best = (size, n_labels);
        }
        n_labels += 1;
    }
    if best.0 == 0 {
        return Err(RoutePlanError::NoSafeSpace { clearance: config.clearance });
    }
    let region: Vec<usize> = (0..w * h).filter(|&c| label[c] == best.1).collect();
    let in_region = |c: usize| label[c] == best.1;
    let center = |c: usize| g.cell_center(c % w, c / w);

    // Farthest-point sampling of waypoints.
    let mut rng = seeded(config.seed);
    let mut chosen = vec![region[rng.random_range(0..region.len())]];
    let mut nearest: Vec<f64> = region.iter().map(|&c| center(c).distance_squared(center(chosen[0]))).collect();
    while chosen.len() < config.waypoints.min(region.len()) {
        let (k, _) = nearest.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).unwrap_or((0, &0.0));
        let c = region[k];
        chosen.push(c);
        for (d, &r) in nearest.iter_mut().zip(&region) {
            *d = d.min(center(r).distance_squared(center(c)));
        }
    }
    let pts: Vec<Point2> = chosen.iter().map(|&c| center(c)).collect();
    let order = tour(&pts);

    // Join consecutive waypoints by A*, then shorten each leg by line-of-sight shortcuts.
    let res = g.resolution();
    let step_cost = |c: usize| {
        let d = f64::from(dist.data()[c]).max(res);
        1.0 + 2.0 * (config.clearance.max(res) / d)
    };
    let mut route_pts: Vec<Point2> = Vec::new();
    for k in 0..order.len() {
        let a = chosen[order[k]];
        let b = chosen[order[(k + 1) % order.len()]];
        let path = astar(a, b, w, h, &in_region, &step_cost, res);
        let leg = shortcut(&path, &center, &|p: Point2, q: Point2| visible(p, q, map, &in_region));
        let leg_pts: Vec<Point2> = leg.iter().map(|&c| center(c)).collect();
        // The leg's last point is the next leg's first.
        route_pts.extend_from_slice(&leg_pts[..leg_pts.len().saturating_sub(1)]);
    }
    route_pts.dedup_by(|a, b| a.distance(*b) < 1e-9);
    Route::polyline(route_pts).ok_or(RoutePlanError::Config("the waypoints collapsed to a single point"))
}

/// A nearest-neighbour tour of the points improved by 2-opt; returns the visiting order.
fn tour(pts: &[Point2]) -> Vec<usize> {
    let n = pts.len();
    let mut order = vec![0usize];
    let mut used = vec![false; n];
    used[0] = true;
    for _ in 1..n {
        let last = pts[*order.last().unwrap_or(&0)];
        let next = (0..n)
            .filter(|&i| !used[i])
            .min_by(|&i, &j| last.distance(pts[i]).total_cmp(&last.distance(pts[j])))
            .unwrap_or(0);
        used[next] = true;
        order.push(next);
    }
    let d = |order: &[usize], i: usize, j: usize| pts[order[i]].distance(pts[order[j % n]]);
    let mut improved = true;
    while improved && n > 3 {
        improved = false;
        for i in 0..n - 1 {
            for j in i + 2..n {
                if i == 0 && j == n - 1 {
                    continue;
                }
                let o = &order;
                if d(o, i, i + 1) + d(o, j, j + 1) > d(o, i, j) + d(o, i + 1, j + 1) + 1e-12 {
                    order[i + 1..=j].reverse();
                    improved = true;
                }
            }
        }
    }
    order
}

/// A* over cells (8-connected) from `a` to `b` within the region; returns the cell path including both ends.
fn astar(
    a: usize,
    b: usize,
    w: usize,
    h: usize,
    in_region: &dyn Fn(usize) -> bool,
    step_cost: &dyn Fn(usize) -> f64,
    res: f64,
) -> Vec<usize> {
    let mut g_cost = vec![f64::INFINITY; w * h];
    let mut parent = vec![u32::MAX; w * h];
    let (bx, by) = ((b % w) as f64, (b / w) as f64);
    let heuristic = |c: usize| ((c % w) as f64 - bx).hypot((c / w) as f64 - by) * res;
    let mut open = BinaryHeap::new();
    g_cost[a] = 0.0;
    open.push(Open { f: heuristic(a), cell: a as u32 });
    while let Some(Open { cell, f }) = open.pop() {
        let c = cell as usize;
        if c == b {
            break;
        }
        if f > g_cost[c] + heuristic(c) + 1e-9 {
            continue; // a stale entry
        }
        let (x, y) = ((c % w) as i64, (c / w) as i64);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            let n = ny as usize * w + nx as usize;
            if !in_region(n) {
                continue;
            }
            // Diagonal moves need both side cells, so paths do not cut corners.
            if dx != 0
                && dy != 0
                && !(in_region(y as usize * w + nx as usize) && in_region(ny as usize * w + x as usize))
            {
                continue;
            }
            let len = if dx != 0 && dy != 0 { std::f64::consts::SQRT_2 } else { 1.0 } * res;
            let cand = g_cost[c] + len * step_cost(n);
            if cand < g_cost[n] {
                g_cost[n] = cand;
                parent[n] = c as u32;
                open.push(Open { f: cand + heuristic(n), cell: n as u32 });
            }
        }
    }
    let mut path = vec![b];
    let mut c = b;
    while c != a {
        let p = parent[c];
        if p == u32::MAX {
            // Unreachable cannot happen inside one connected region; keep the straight pair.
            return vec![a, b];
        }
        c = p as usize;
        path.push(c);
    }
    path.reverse();
    path
}

/// Greedy line-of-sight shortening of a cell path: from each kept cell, jump to the farthest later cell (within
/// `SHORTCUT_WINDOW` cells) that is visible from it.
fn shortcut(path: &[usize], center: &dyn Fn(usize) -> Point2, visible: &dyn Fn(Point2, Point2) -> bool) -> Vec<usize> {
    const SHORTCUT_WINDOW: usize = 400;
    let mut out = vec![path[0]];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut j = (i + SHORTCUT_WINDOW).min(path.len() - 1);
        while j > i + 1 && !visible(center(path[i]), center(path[j])) {
            j -= 1;
        }
        out.push(path[j]);
        i = j;
    }
    out
}

/// Whether the segment between two points stays in the safe region (checked every quarter cell).
fn visible(p: Point2, q: Point2, map: &OccupancyGrid, in_region: &dyn Fn(usize) -> bool) -> bool {
    let g = map.geometry();
    let n = ((p.distance(q) / (0.25 * g.resolution())).ceil() as usize).max(1);
    (0..=n).all(|k| {
        let t = k as f64 / n as f64;
        let s = Point2::new(p.x + t * (q.x - p.x), p.y + t * (q.y - p.y));
        g.world_to_cell(s).is_some_and(|(ix, iy)| in_region(g.index(ix, iy)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clearance_along(route: &Route, map: &OccupancyGrid) -> f64 {
        let dist = distance_transform_with(map, &DistanceTransformConfig { unknown_is_obstacle: true });
        let mut worst = f64::INFINITY;
        let n = (route.length() / 0.02) as usize;
        for k in 0..n {
            let p = route.pose_at(k as f64 * 0.02).position();
            let d = dist.at_world(p).map_or(0.0, |d| f64::from(*d));
            worst = worst.min(d);
        }
        worst
    }

    #[test]
    fn routes_through_the_office_keep_their_clearance_and_visit_the_map() {
        let map = mcl_maps::builtin::office();
        let cfg = RoutePlanConfig::default();
        let route = plan_route(&map, &cfg).unwrap();
        // The shortcuts are checked at quarter-cell steps, so the clearance holds to within a cell.
        assert!(clearance_along(&route, &map) >= cfg.clearance - map.resolution(), "route too close to a wall");
        assert!(route.length() > 30.0, "a tour of 12 spread waypoints is long: {}", route.length());
        // Deterministic for a seed, different for another.
        assert_eq!(plan_route(&map, &cfg).unwrap(), route);
        assert_ne!(plan_route(&map, &RoutePlanConfig { seed: 2, ..cfg }).unwrap(), route);
    }

    #[test]
    fn a_map_without_room_for_the_robot_is_an_error() {
        let map = mcl_maps::ascii::parse_ascii_map("resolution: 0.1\n#####\n#...#\n#####\n").unwrap();
        assert!(matches!(plan_route(&map, &RoutePlanConfig::default()), Err(RoutePlanError::NoSafeSpace { .. })));
        let cfg = RoutePlanConfig { waypoints: 1, ..Default::default() };
        assert!(matches!(plan_route(&map, &cfg), Err(RoutePlanError::Config(_))));
    }
}
