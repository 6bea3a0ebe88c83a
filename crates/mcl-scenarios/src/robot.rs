//! The simulated robot: a route to follow, control error, odometry readings, and kidnapping.
//!
//! Each step the robot aims at the route point one step further along (closed-loop, from its *true* pose, so it
//! stays on the route however noisy its motion), executes that motion with control error, and reports what its
//! odometry measured: the executed motion corrupted by odometry noise. Both noises use the odometry model of
//! `mcl-motion` (B21-like: rotation and translation noise growing with rotation and translation). The filter sees
//! only the odometry readings and the sensor readings; kidnapping teleports the true robot without a reading.

use mcl_filter::Rng;
use mcl_geometry::{Point2, Pose2};
use mcl_motion::{Odometry, OdometryModel};
use std::f64::consts::{FRAC_PI_2, TAU};

/// A closed route, parameterised by arc length.
#[derive(Clone, Debug, PartialEq)]
pub enum Route {
    /// A circle driven counter-clockwise, heading along the tangent.
    Circle {
        /// Centre in metres.
        center: Point2,
        /// Radius in metres.
        radius: f64,
    },
    /// A closed polyline through waypoints, heading along each segment.
    Polyline {
        /// Waypoints in metres; the route returns from the last to the first.
        points: Vec<Point2>,
        /// Cumulative arc length at each waypoint (`cumulative[0] = 0`), and the total length last.
        cumulative: Vec<f64>,
    },
}

impl Route {
    /// A closed polyline route through `points` (at least two distinct points).
    pub fn polyline(points: Vec<Point2>) -> Option<Self> {
        if points.len() < 2 {
            return None;
        }
        let mut cumulative = vec![0.0];
        for k in 0..points.len() {
            let next = points[(k + 1) % points.len()];
            cumulative.push(cumulative[k] + points[k].distance(next));
        }
        (cumulative[points.len()] > 0.0).then_some(Route::Polyline { points, cumulative })
    }

    /// Length of one lap in metres.
    pub fn length(&self) -> f64 {
        match self {
            Route::Circle { radius, .. } => TAU * radius,
            Route::Polyline { cumulative, .. } => *cumulative.last().unwrap_or(&0.0),
        }
    }

    /// The pose at arc length `s` (wrapping around the lap).
    pub fn pose_at(&self, s: f64) -> Pose2 {
        match self {
            Route::Circle { center, radius } => {
                let phi = s / radius;
                Pose2::new(center.x + radius * phi.cos(), center.y + radius * phi.sin(), phi + FRAC_PI_2)
            }
            Route::Polyline { points, cumulative } => {
                let total = self.length();
                let s = s.rem_euclid(total);
                let k = cumulative.partition_point(|&c| c <= s).saturating_sub(1).min(points.len() - 1);
                let a = points[k];
                let b = points[(k + 1) % points.len()];
                let seg = cumulative[k + 1] - cumulative[k];
                let t = if seg > 0.0 { (s - cumulative[k]) / seg } else { 0.0 };
                Pose2::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), (b.y - a.y).atan2(b.x - a.x))
            }
        }
    }
}

/// The true robot and its odometry.
#[derive(Clone, Debug)]
pub struct Robot {
    route: Route,
    step_length: f64,
    control: OdometryModel,
    odometry_noise: OdometryModel,
    /// Arc length along the route the robot is at.
    s: f64,
    truth: Pose2,
    odom: Pose2,
}

impl Robot {
    /// A robot at arc length `s0` of `route`, heading along it, advancing `step_length` metres per step.
    pub fn new(route: Route, s0: f64, step_length: f64, control: OdometryModel, odometry_noise: OdometryModel) -> Self {
        let truth = route.pose_at(s0);
        Self { route, step_length, control, odometry_noise, s: s0, truth, odom: truth }
    }

    /// The true pose.
    pub fn truth(&self) -> Pose2 {
        self.truth
    }

    /// The route.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// Moves one step along the route and returns the odometry reading of the motion.
    pub fn step(&mut self, rng: &mut Rng) -> Odometry {
        self.s += self.step_length;
        let target = self.route.pose_at(self.s);
        let commanded = self.truth.between(&target);
        let executed = self.control.prepare(&Odometry::from_relative(commanded)).sample_relative(rng);
        self.truth = self.truth.compose(&executed);
        let measured = self.odometry_noise.prepare(&Odometry::from_relative(executed)).sample_relative(rng);
        let from = self.odom;
        self.odom = self.odom.compose(&measured);
        Odometry::new(from, self.odom)
    }

    /// Replaces the robot's odometry pose: what its odometry reports from now on continues from `odom` (used to
    /// inject an odometry jump).
    pub fn set_odometry_pose(&mut self, odom: Pose2) {
        self.odom = odom;
    }

    /// Teleports the robot to arc length `s` of its route without telling anybody (kidnapping).
    pub fn kidnap_to(&mut self, s: f64) {
        self.s = s;
        self.truth = self.route.pose_at(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_filter::seeded;
    use mcl_motion::OdometryParams;

    fn noise(a: f64) -> OdometryModel {
        OdometryParams { alpha1: a, alpha2: a / 5.0, alpha3: a, alpha4: a / 5.0, ..Default::default() }
            .validate()
            .unwrap()
    }

    #[test]
    fn circle_route_poses_lie_on_the_circle_heading_along_it() {
        let r = Route::Circle { center: Point2::new(5.0, 5.0), radius: 2.5 };
        for s in [0.0, 1.0, 7.0, 30.0] {
            let p = r.pose_at(s);
            assert!((p.position().distance(Point2::new(5.0, 5.0)) - 2.5).abs() < 1e-12);
            let ahead = r.pose_at(s + 1e-6);
            let dir = (ahead.y - p.y).atan2(ahead.x - p.x);
            assert!(mcl_geometry::angle_diff(dir, p.theta).abs() < 1e-4);
        }
    }

    #[test]
    fn polyline_route_wraps_around() {
        let r = Route::polyline(vec![Point2::new(0.0, 0.0), Point2::new(4.0, 0.0), Point2::new(4.0, 3.0)]).unwrap();
        assert!((r.length() - 12.0).abs() < 1e-12);
        let p = r.pose_at(13.0);
        assert!((p.x - 1.0).abs() < 1e-12 && p.y.abs() < 1e-12);
        assert!(Route::polyline(vec![Point2::new(1.0, 1.0)]).is_none());
    }

    #[test]
    fn robot_stays_on_route_and_odometry_drifts() {
        let route = Route::Circle { center: Point2::new(5.0, 5.0), radius: 2.5 };
        let mut robot = Robot::new(route.clone(), 0.0, 0.25, noise(0.05), noise(0.05));
        let mut rng = seeded(1);
        let mut odom_end = Pose2::IDENTITY;
        for _ in 0..200 {
            odom_end = robot.step(&mut rng).to;
            let d = robot.truth().position().distance(Point2::new(5.0, 5.0));
            assert!((d - 2.5).abs() < 0.3, "robot left its route: {d}");
        }
        // Dead reckoning drifts away from the truth over 50 m.
        assert!(odom_end.distance(&robot.truth()) > 0.05);
    }
}
