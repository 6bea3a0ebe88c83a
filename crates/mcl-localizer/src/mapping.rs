//! Occupancy-grid mapping with known poses (Probabilistic Robotics §9.2, table 9.1): `mcl map` builds a map from a
//! SLAM-corrected log.
//!
//! Each cell keeps the log-odds `l = ln(p / (1 − p))` of being occupied, starting at 0 (p = 0.5). For every beam
//! of every scan, from the laser's pose (the log's pose of the scan composed with its laser mounting), the cells the
//! beam crosses are found by exact cell traversal (Amanatides and Woo 1987) and updated with the inverse sensor
//! model: cells before the end point get `l_free`, the end point's cell gets `l_occ` (table 9.2, with the obstacle
//! one cell thick). Beams longer than `max_range` clear free space up to `max_range` and mark nothing; "no return"
//! readings are skipped (they often pass through glass or open doors, and clearing along them would erase what is
//! behind). Log-odds are clamped to `±clamp` so that a cell can change its mind when the world does.
//!
//! The result is made trinary with ROS map_saver's thresholds: occupied when p > 0.65, free when p < 0.196,
//! unknown otherwise (including cells never seen).

use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2};
use mcl_logs::Log;
use serde::Serialize;
use thiserror::Error;

/// Settings of occupancy mapping.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct MappingConfig {
    /// Cell size, metres.
    pub resolution: f64,
    /// Readings beyond this range (metres) only clear free space up to it.
    pub max_range: f64,
    /// Log-odds added to the end point's cell (default ln(0.7 / 0.3)).
    pub l_occ: f64,
    /// Log-odds added to every cell a beam crosses before its end point (default ln(0.4 / 0.6)).
    pub l_free: f64,
    /// Log-odds are kept in `[−clamp, clamp]`.
    pub clamp: f64,
    /// Free space around the map's content, metres.
    pub margin: f64,
    /// Occupied above this probability (ROS map_saver: 0.65).
    pub occupied_thresh: f64,
    /// Free below this probability (ROS map_saver: 0.196).
    pub free_thresh: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        Self {
            resolution: 0.05,
            max_range: 30.0,
            l_occ: (0.7f64 / 0.3).ln(),
            l_free: (0.4f64 / 0.6).ln(),
            clamp: 10.0,
            margin: 1.0,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
        }
    }
}

/// Why a map could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MappingError {
    /// A setting is out of range.
    #[error("mapping: `{field}` = {value} is out of range ({expected})")]
    Config {
        /// The setting.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// The log has no usable scan.
    #[error("mapping: the log has no scan with a finite pose and a return")]
    NoData,
    /// The scans' poses place the map where no grid may lie (beyond ±10⁸ m).
    #[error("mapping: {0}")]
    Geometry(mcl_geometry::GridError),
    /// The map would be too large.
    #[error("mapping: the scans span {width} × {height} cells at this resolution (more than 20000 per side)")]
    TooLarge {
        /// Cells across.
        width: usize,
        /// Cells up.
        height: usize,
    },
}

/// What was mapped.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MappingReport {
    /// Scans used.
    pub scans: usize,
    /// Beams that marked an end point.
    pub endpoints: usize,
    /// Map size in cells.
    pub width: usize,
    /// Map size in cells.
    pub height: usize,
    /// Occupied cells.
    pub occupied: usize,
    /// Free cells.
    pub free: usize,
    /// Share of the end points that lie in or next to (8-neighbourhood) an occupied cell of the result: how
    /// consistent the poses and the map are (the data README reports 58% for the Intel map of another SLAM run).
    pub endpoint_hit_fraction: f64,
}

impl MappingReport {
    /// What `mcl map` prints about a map built at `resolution` and written to `out`.
    pub fn summary(&self, resolution: f64, out: &std::path::Path) -> String {
        format!(
            "{} scans, {} end points -> {} × {} cells at {resolution} m ({} occupied, {} free); {:.1}% of end points \
             on or next to an occupied cell; wrote {}",
            self.scans,
            self.endpoints,
            self.width,
            self.height,
            self.occupied,
            self.free,
            100.0 * self.endpoint_hit_fraction,
            out.display()
        )
    }
}

impl MappingConfig {
    fn validate(&self) -> Result<(), MappingError> {
        let bad = |field, value, expected| Err(MappingError::Config { field, value, expected });
        if !(self.resolution.is_finite() && self.resolution >= mcl_geometry::grid::MIN_RESOLUTION) {
            return bad("resolution", self.resolution, "≥ 1e-4 m, the finest cells a map may have");
        }
        if !(self.max_range.is_finite() && self.max_range > 0.0) {
            return bad("max_range", self.max_range, "> 0");
        }
        if !(self.l_occ.is_finite() && self.l_occ > 0.0) {
            return bad("l_occ", self.l_occ, "> 0");
        }
        if !(self.l_free.is_finite() && self.l_free < 0.0) {
            return bad("l_free", self.l_free, "< 0");
        }
        if !(self.clamp.is_finite() && self.clamp > 0.0) {
            return bad("clamp", self.clamp, "> 0");
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return bad("margin", self.margin, ">= 0");
        }
        if !(0.0 < self.free_thresh && self.free_thresh <= self.occupied_thresh && self.occupied_thresh < 1.0) {
            return bad("free_thresh", self.free_thresh, "0 < free_thresh <= occupied_thresh < 1");
        }
        Ok(())
    }
}

/// One beam in world coordinates: from the laser to the end of what it saw (or to `max_range`), and whether its end
/// is an obstacle.
struct Beam {
    from: Point2,
    to: Point2,
    hit: bool,
}

fn beams_of(log: &Log, config: &MappingConfig) -> (Vec<Beam>, usize) {
    let mut out = Vec::new();
    let mut scans = 0;
    for scan in log.scans() {
        let laser = scan.laser_pose_in_odom();
        if !laser.is_finite() {
            continue;
        }
        let before = out.len();
        for (i, &r) in scan.ranges.iter().enumerate() {
            if !(r.is_finite() && r >= 0.0 && r < scan.max_range) {
                continue;
            }
            let a = laser.theta + scan.beam_angle(i);
            if !a.is_finite() {
                continue;
            }
            let (hit, len) = if r <= config.max_range { (true, r) } else { (false, config.max_range) };
            out.push(Beam {
                from: laser.position(),
                to: Point2::new(laser.x + len * a.cos(), laser.y + len * a.sin()),
                hit,
            });
        }
        scans += usize::from(out.len() > before);
    }
    (out, scans)
}

/// Calls `f(ix, iy, is_last)` for every cell the segment from `a` to `b` (in grid coordinates, cells of size 1)
/// crosses, in order, by exact traversal; `is_last` marks the cell containing `b`.
fn traverse(a: Point2, b: Point2, mut f: impl FnMut(i64, i64, bool)) {
    let (mut ix, mut iy) = (a.x.floor() as i64, a.y.floor() as i64);
    let (ex, ey) = (b.x.floor() as i64, b.y.floor() as i64);
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let step_x = if dx > 0.0 { 1 } else { -1 };
    let step_y = if dy > 0.0 { 1 } else { -1 };
    let t_delta_x = if dx != 0.0 { 1.0 / dx.abs() } else { f64::INFINITY };
    let t_delta_y = if dy != 0.0 { 1.0 / dy.abs() } else { f64::INFINITY };
    let mut t_max_x = if dx > 0.0 {
        (ix as f64 + 1.0 - a.x) * t_delta_x
    } else if dx < 0.0 {
        (a.x - ix as f64) * t_delta_x
    } else {
        f64::INFINITY
    };
    let mut t_max_y = if dy > 0.0 {
        (iy as f64 + 1.0 - a.y) * t_delta_y
    } else if dy < 0.0 {
        (a.y - iy as f64) * t_delta_y
    } else {
        f64::INFINITY
    };
    // One step per cell boundary crossed: |ex − ix| + |ey − iy| of them. Once a coordinate has reached the end
    // cell's, only the other one moves, so rounding in the crossing times cannot overshoot the end.
    let n = (ex - ix).unsigned_abs() + (ey - iy).unsigned_abs();
    for _ in 0..n {
        f(ix, iy, false);
        let in_x = if ix == ex {
            false
        } else if iy == ey {
            true
        } else {
            t_max_x < t_max_y
        };
        if in_x {
            ix += step_x;
            t_max_x += t_delta_x;
        } else {
            iy += step_y;
            t_max_y += t_delta_y;
        }
    }
    f(ex, ey, true);
}

/// Builds an occupancy grid from a log whose poses are correct (module documentation).
pub fn build_map(log: &Log, config: &MappingConfig) -> Result<(OccupancyGrid, MappingReport), MappingError> {
    config.validate()?;
    let (beams, scans) = beams_of(log, config);
    if beams.is_empty() {
        return Err(MappingError::NoData);
    }
    let (mut lo, mut hi) =
        (Point2::new(f64::INFINITY, f64::INFINITY), Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY));
    for b in &beams {
        for p in [b.from, b.to] {
            lo = Point2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Point2::new(hi.x.max(p.x), hi.y.max(p.y));
        }
    }
    let res = config.resolution;
    let ox = ((lo.x - config.margin) / res).floor() * res;
    let oy = ((lo.y - config.margin) / res).floor() * res;
    let width = ((hi.x + config.margin - ox) / res).ceil() as usize + 1;
    let height = ((hi.y + config.margin - oy) / res).ceil() as usize + 1;
    if width > 20_000 || height > 20_000 {
        return Err(MappingError::TooLarge { width, height });
    }
    let geometry = GridGeometry::new(width, height, res, Pose2::new(ox, oy, 0.0)).map_err(MappingError::Geometry)?;
    let mut l = vec![0.0f32; width * height];
    let (l_occ, l_free, clamp) = (config.l_occ as f32, config.l_free as f32, config.clamp as f32);
    let mut endpoints = 0;
    for b in &beams {
        let a = geometry.world_to_grid(b.from);
        let e = geometry.world_to_grid(b.to);
        endpoints += usize::from(b.hit);
        traverse(a, e, |ix, iy, last| {
            if ix < 0 || iy < 0 || ix as usize >= width || iy as usize >= height {
                return;
            }
            let k = iy as usize * width + ix as usize;
            let delta = if last && b.hit { l_occ } else { l_free };
            l[k] = (l[k] + delta).clamp(-clamp, clamp);
        });
    }
    let logit = |p: f64| (p / (1.0 - p)).ln() as f32;
    let (occ_l, free_l) = (logit(config.occupied_thresh), logit(config.free_thresh));
    let cells: Vec<Occupancy> = l
        .iter()
        .map(|&v| {
            if v > occ_l {
                Occupancy::Occupied
            } else if v < free_l {
                Occupancy::Free
            } else {
                Occupancy::Unknown
            }
        })
        .collect();
    let grid = OccupancyGrid::from_vec(geometry, cells).map_err(|_| MappingError::TooLarge { width, height })?;
    let mut near = 0usize;
    for b in beams.iter().filter(|b| b.hit) {
        if let Some((cx, cy)) = geometry.world_to_cell(b.to) {
            let hit = (-1i64..=1).any(|dy| {
                (-1i64..=1).any(|dx| {
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    x >= 0
                        && y >= 0
                        && (x as usize) < width
                        && (y as usize) < height
                        && grid[(x as usize, y as usize)] == Occupancy::Occupied
                })
            });
            near += usize::from(hit);
        }
    }
    let report = MappingReport {
        scans,
        endpoints,
        width,
        height,
        occupied: grid.occupied_count(),
        free: grid.free_count(),
        endpoint_hit_fraction: if endpoints > 0 { near as f64 / endpoints as f64 } else { 0.0 },
    };
    Ok((grid, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_logs::{LaserScan, LogEvent};

    /// Range from `p` along `a` to the walls of the square [0, 6] × [0, 4].
    fn room_range(p: Point2, a: f64) -> f64 {
        let (c, s) = (a.cos(), a.sin());
        let tx = if c > 1e-12 {
            (6.0 - p.x) / c
        } else if c < -1e-12 {
            -p.x / c
        } else {
            f64::INFINITY
        };
        let ty = if s > 1e-12 {
            (4.0 - p.y) / s
        } else if s < -1e-12 {
            -p.y / s
        } else {
            f64::INFINITY
        };
        tx.min(ty)
    }

    fn room_log() -> Log {
        let mut events = Vec::new();
        for (k, (x, y, th)) in [(1.5, 1.0, 0.0), (3.0, 2.0, 1.5), (4.5, 3.0, 3.0), (2.0, 3.0, -1.6), (5.0, 1.0, 2.4)]
            .into_iter()
            .enumerate()
        {
            let pose = Pose2::new(x, y, th);
            let n = 361;
            let inc = std::f64::consts::PI / 180.0;
            let ranges = (0..n)
                .map(|i| room_range(pose.position(), th - std::f64::consts::FRAC_PI_2 + i as f64 * inc))
                .collect();
            events.push(LogEvent::Laser(LaserScan {
                timestamp: k as f64,
                ranges,
                angle_min: -std::f64::consts::FRAC_PI_2,
                angle_increment: inc,
                max_range: 50.0,
                laser_pose_in_robot: Pose2::IDENTITY,
                odom_pose: pose,
            }));
        }
        Log { events, ..Log::default() }
    }

    #[test]
    fn traversal_visits_each_crossed_cell_once_and_ends_at_the_end() {
        let mut cells = Vec::new();
        traverse(Point2::new(0.5, 0.5), Point2::new(3.5, 1.5), |x, y, last| cells.push((x, y, last)));
        assert_eq!(cells.first(), Some(&(0, 0, false)));
        assert_eq!(cells.last(), Some(&(3, 1, true)));
        // Each step moves to a 4-neighbour.
        for w in cells.windows(2) {
            assert_eq!((w[0].0 - w[1].0).abs() + (w[0].1 - w[1].1).abs(), 1, "{cells:?}");
        }
        let mut one = Vec::new();
        traverse(Point2::new(2.2, 2.7), Point2::new(2.9, 2.1), |x, y, last| one.push((x, y, last)));
        assert_eq!(one, vec![(2, 2, true)]);
    }

    #[test]
    fn a_room_comes_out_with_walls_and_free_inside() {
        let (grid, report) = build_map(&room_log(), &MappingConfig { resolution: 0.1, ..Default::default() }).unwrap();
        assert_eq!(report.scans, 5);
        let at = |x: f64, y: f64| grid.at_world(Point2::new(x, y)).copied().unwrap();
        assert_eq!(at(3.0, 2.0), Occupancy::Free);
        assert_eq!(at(1.0, 3.0), Occupancy::Free);
        // The walls: end points fall on the square's sides, so one of the two cells beside each side is occupied.
        let wall =
            |a: (f64, f64), b: (f64, f64)| at(a.0, a.1) == Occupancy::Occupied || at(b.0, b.1) == Occupancy::Occupied;
        assert!(wall((5.95, 2.05), (6.05, 2.05)));
        assert!(wall((-0.05, 2.05), (0.05, 2.05)));
        assert!(wall((3.05, 3.95), (3.05, 4.05)));
        assert_eq!(at(5.85, 2.05), Occupancy::Free);
        // Outside the room nothing was seen.
        assert_eq!(at(6.5, 2.0), Occupancy::Unknown);
        assert!(report.endpoint_hit_fraction > 0.99, "{report:?}");
    }

    #[test]
    fn bad_settings_and_empty_logs_are_errors() {
        assert!(matches!(
            build_map(&room_log(), &MappingConfig { resolution: 0.0, ..Default::default() }),
            Err(MappingError::Config { field: "resolution", .. })
        ));
        assert_eq!(build_map(&Log::default(), &MappingConfig::default()).unwrap_err(), MappingError::NoData);
    }
}
