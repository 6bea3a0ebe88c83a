//! The laser side of log replay: converting a log's [`LaserScan`] into the sensor models' [`RangeScan`], the laser
//! model chosen by `laser_model_type` as one sensor model ([`LaserModel`]), and the scan-to-map fit used to judge a
//! pose without ground truth.

use crate::params::{LaserModelType, LocalizationParams, ParamsError, ParamsErrorKind};
use mcl_filter::Either;
use mcl_geometry::{Occupancy, OccupancyGrid, Point2, Pose2};
use mcl_logs::LaserScan;
use mcl_sensors::{BeamModel, LikelihoodField, RangeScan, ScanGeometry};

/// How a log's scans become [`RangeScan`]s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScanConversion {
    /// Replaces the log's laser mounting (`laser_pose`); `None` keeps the log's.
    pub laser_pose: Option<Pose2>,
    /// Readings at or below this range become "no return" (nav2's `laser_min_range`).
    pub min_range: Option<f64>,
}

impl ScanConversion {
    /// The conversion a parameter set asks for.
    pub fn of(params: &LocalizationParams) -> Self {
        Self { laser_pose: params.laser_pose, min_range: params.laser_min_range }
    }

    /// The scan as the sensor models read it: every beam kept (the models pick `max_beams` evenly spaced beams
    /// themselves), "no return" (`+∞` in the log) written as the scan's maximum range, readings at or below the
    /// minimum range also "no return", and the laser mounting of the log (from the poses of its laser lines) or the
    /// one configured.
    pub fn convert(&self, scan: &LaserScan) -> RangeScan {
        let max = scan.max_range;
        let ranges = scan
            .ranges
            .iter()
            .map(|&r| if !r.is_finite() || r >= max || self.min_range.is_some_and(|lo| r <= lo) { max } else { r })
            .collect();
        RangeScan {
            angle_min: scan.angle_min,
            angle_increment: scan.angle_increment,
            max_range: max,
            sensor_in_robot: self.laser_pose.unwrap_or(scan.laser_pose_in_robot),
            ranges,
        }
    }

    /// The laser of a log's scan as the sensor models see it: its beams and the mounting [`Self::convert`] gives.
    pub fn geometry(&self, scan: &LaserScan) -> ScanGeometry {
        ScanGeometry {
            angle_min: scan.angle_min,
            angle_increment: scan.angle_increment,
            n_beams: scan.ranges.len(),
            sensor_in_robot: self.laser_pose.unwrap_or(scan.laser_pose_in_robot),
        }
    }
}

/// The laser model of a run: the beam model or the likelihood field (nav2 `laser_model_type`).
pub type LaserModel = Either<BeamModel, LikelihoodField>;

/// Builds the laser model the parameters ask for on `map`, for a log whose scans report `log_max_range`. Errors
/// name the parameter.
pub fn laser_model(
    params: &LocalizationParams,
    map: &OccupancyGrid,
    log_max_range: f64,
) -> Result<LaserModel, ParamsError> {
    let wrap = |e: mcl_sensors::SensorParamsError| {
        let key = match &e {
            mcl_sensors::SensorParamsError::OutOfRange { field, .. } => Some(field.to_string()),
            mcl_sensors::SensorParamsError::ZeroCount { field } => Some(field.to_string()),
            mcl_sensors::SensorParamsError::WeightsDoNotSumToOne { .. } => Some("z_hit".to_string()),
            _ => None,
        };
        ParamsError {
            file: String::new(),
            line: None,
            key,
            kind: ParamsErrorKind::Range { value: String::new(), expected: e.to_string() },
        }
    };
    Ok(match params.laser_model_type {
        LaserModelType::Beam => Either::Left(params.beam(log_max_range).validate(map).map_err(wrap)?),
        LaserModelType::LikelihoodField => {
            Either::Right(params.likelihood_field(log_max_range).validate(map).map_err(wrap)?)
        }
    })
}

/// The fraction of a scan's returns (beams with a finite reading below the maximum range) whose end point, from
/// the robot pose `pose`, lies within `tolerance` metres of an occupied cell of `map` (distance to the cell's
/// square, not its centre). End points off the map count as misses. `None` when the scan has no return.
///
/// This is the check of a global localisation without ground truth: at the right pose most end points lie on the
/// map's walls.
pub fn scan_fit(map: &OccupancyGrid, scan: &RangeScan, pose: &Pose2, tolerance: f64) -> Option<f64> {
    let g = map.geometry();
    let res = g.resolution();
    let sensor = pose.compose(&scan.sensor_in_robot);
    let reach = (tolerance / res).ceil() as isize + 1;
    let (mut hits, mut n) = (0usize, 0usize);
    for (i, &r) in scan.ranges.iter().enumerate() {
        if !(r.is_finite() && r < scan.max_range && r >= 0.0) {
            continue;
        }
        n += 1;
        let a = sensor.theta + scan.angle(i);
        let p = Point2::new(sensor.x + r * a.cos(), sensor.y + r * a.sin());
        let gp = g.world_to_grid(p);
        let (cx, cy) = (gp.x.floor() as isize, gp.y.floor() as isize);
        let tol_cells = tolerance / res;
        // The search square, clipped to the grid first: at a fine resolution the square is far larger than the map.
        let (x0, x1) = (cx.saturating_sub(reach).max(0), cx.saturating_add(reach).min(g.width() as isize - 1));
        let (y0, y1) = (cy.saturating_sub(reach).max(0), cy.saturating_add(reach).min(g.height() as isize - 1));
        let mut hit = false;
        'search: for iy in y0..=y1 {
            for ix in x0..=x1 {
                if map[(ix as usize, iy as usize)] != Occupancy::Occupied {
                    continue;
                }
                // Distance in cells from the point to the square [ix, ix+1] × [iy, iy+1].
                let ddx = (ix as f64 - gp.x).max(0.0).max(gp.x - (ix + 1) as f64);
                let ddy = (iy as f64 - gp.y).max(0.0).max(gp.y - (iy + 1) as f64);
                if ddx.hypot(ddy) <= tol_cells {
                    hit = true;
                    break 'search;
                }
            }
        }
        hits += usize::from(hit);
    }
    (n > 0).then(|| hits as f64 / n as f64)
}

/// The mean [`scan_fit`] over the last `n` poses of `trajectory`, each with the log's scan nearest in time (within
/// 0.05 s); `None` when no such scan has a return.
pub fn final_fit(
    map: &OccupancyGrid,
    log: &mcl_logs::Log,
    trajectory: &mcl_logs::Trajectory,
    n: usize,
    tolerance: f64,
) -> Option<f64> {
    let conv = ScanConversion { laser_pose: None, min_range: None };
    let scans: Vec<&LaserScan> = log.scans().collect();
    let mut fits = Vec::new();
    for p in trajectory.points.iter().rev().take(n) {
        let nearest = scans
            .iter()
            .min_by(|a, b| (a.timestamp - p.timestamp).abs().total_cmp(&(b.timestamp - p.timestamp).abs()))
            .filter(|s| (s.timestamp - p.timestamp).abs() <= 0.05);
        if let Some(s) = nearest
            && let Some(f) = scan_fit(map, &conv.convert(s), &p.pose, tolerance)
        {
            fits.push(f);
        }
    }
    (!fits.is_empty()).then(|| fits.iter().sum::<f64>() / fits.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_geometry::GridGeometry;

    /// A 4 m × 4 m room at 0.1 m with one-cell walls.
    fn room() -> OccupancyGrid {
        let geo = GridGeometry::new(40, 40, 0.1, Pose2::IDENTITY).unwrap();
        let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
        for i in 0..40 {
            for (x, y) in [(i, 0), (i, 39), (0, i), (39, i)] {
                g[(x, y)] = Occupancy::Occupied;
            }
        }
        g
    }

    #[test]
    fn conversion_writes_no_return_as_max_range_and_applies_the_minimum() {
        let scan = LaserScan {
            timestamp: 1.0,
            ranges: vec![1.0, f64::INFINITY, 0.01, 81.83],
            angle_min: -0.5,
            angle_increment: 0.25,
            max_range: 81.83,
            laser_pose_in_robot: Pose2::new(0.25, 0.0, 0.0),
            odom_pose: Pose2::IDENTITY,
        };
        let c = ScanConversion { laser_pose: None, min_range: Some(0.05) };
        let r = c.convert(&scan);
        assert_eq!(r.ranges, vec![1.0, 81.83, 81.83, 81.83]);
        assert_eq!(r.sensor_in_robot, Pose2::new(0.25, 0.0, 0.0));
        assert!(r.validate().is_ok());
        let c = ScanConversion { laser_pose: Some(Pose2::IDENTITY), min_range: None };
        let r = c.convert(&scan);
        assert_eq!(r.ranges[2], 0.01);
        assert_eq!(r.sensor_in_robot, Pose2::IDENTITY);
    }

    #[test]
    fn scan_fit_is_high_at_the_true_pose_and_low_elsewhere() {
        let map = room();
        // From the centre, facing +x: beams over ±45° hit the wall at x = 3.9 (inner face) at range 1.9 / cos.
        let pose = Pose2::new(2.0, 2.0, 0.0);
        let n = 31;
        let inc = std::f64::consts::FRAC_PI_2 / (n - 1) as f64;
        let ranges: Vec<f64> = (0..n).map(|i| 1.9 / (-std::f64::consts::FRAC_PI_4 + i as f64 * inc).cos()).collect();
        let scan = RangeScan {
            angle_min: -std::f64::consts::FRAC_PI_4,
            angle_increment: inc,
            max_range: 10.0,
            sensor_in_robot: Pose2::IDENTITY,
            ranges,
        };
        assert_eq!(scan_fit(&map, &scan, &pose, 0.2), Some(1.0));
        // Half a metre back the end points are 0.5 m short of the far wall; only the outermost beams (beyond
        // ±41.8°, 4 of 31) end within 0.2 m of the side walls.
        let off = scan_fit(&map, &scan, &Pose2::new(1.5, 2.0, 0.0), 0.2).unwrap();
        assert!((off - 4.0 / 31.0).abs() < 1e-12, "{off}");
        let none = RangeScan { ranges: vec![10.0; 3], ..scan.clone() };
        assert_eq!(scan_fit(&map, &none, &pose, 0.2), None);
    }

    #[test]
    fn scan_fit_on_a_map_of_the_finest_cells_searches_only_the_grid() {
        // The same room scaled down 10³ times: 40 × 40 cells of 0.1 mm, the finest a map may have. A 0.2 m tolerance
        // is 2000 cells, a square of 1.6 × 10⁷ cells per beam unless the search is clipped to the grid; clipped, it
        // is the 1600 cells.
        let geo = GridGeometry::new(40, 40, 1e-4, Pose2::IDENTITY).unwrap();
        let mut map = OccupancyGrid::filled(geo, Occupancy::Free);
        map[(39, 20)] = Occupancy::Occupied;
        let scan = RangeScan {
            angle_min: 0.0,
            angle_increment: 0.1,
            max_range: 10.0,
            sensor_in_robot: Pose2::IDENTITY,
            ranges: vec![1.9e-3, 0.1, 5.0],
        };
        // The first end point is in the occupied cell, the second 0.1 m beyond the map (within 0.2 m of the cell,
        // not within 0.1 mm), the third 5 m away.
        let pose = Pose2::new(2e-3, 2e-3, 0.0);
        assert_eq!(scan_fit(&map, &scan, &pose, 0.2), Some(2.0 / 3.0));
        assert_eq!(scan_fit(&map, &scan, &pose, 1e-4), Some(1.0 / 3.0));
    }
}
