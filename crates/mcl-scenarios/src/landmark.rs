//! The landmark scenario: the article's object-localisation simulation (§2.5, Figs. 4, 5, 10–16) as this project
//! reconstructs it (the reconstruction and its reasons are in docs/experiments.md).
//!
//! A 10 m × 10 m arena with three landmarks of known identity at (2, 8), (8, 8.5) and (5, 1.5). The robot drives a
//! circle of radius 2.5 m centred at (5, 5), 0.25 m per step, counter-clockwise, starting at a uniformly random
//! point of the circle (heading along it), with odometry noise α1…α4 = 0.05, 0.01, 0.05, 0.01. A camera with a
//! ±30° field of view and 8 m range reports landmark bearings ([`mcl_sensors::bearing`]) at noise level `p`:
//! detection probability 1 − p, bearing noise p · 50°, phantom probability p. Global localisation starts uniform
//! over the arena × [−π, π). Kidnapping teleports the robot to a uniformly random point of its circle, heading
//! along it. The error is the distance between the weighted-mean position of the particles and the true position,
//! in centimetres.

use crate::error::{Context, Result};
use crate::robot::{Robot, Route};
use mcl_filter::{FilterParams, ParticleFilter, ParticleSet, Rng, StepContext, StepReport, UniformBox};
use mcl_geometry::PoseBox;
use mcl_geometry::{Point2, Pose2};
use mcl_motion::{Odometry, OdometryModel, OdometryParams};
use mcl_sensors::{BearingCamera, BearingCameraParams, BearingDualSampler, BearingReading, Rect};
use rand::RngExt;
use serde::Serialize;
use std::f64::consts::TAU;

/// Every parameter of the landmark scenario (the defaults are the reconstruction of docs/experiments.md).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LandmarkConfig {
    /// Arena `[x0, y0, x1, y1]` in metres.
    pub arena: [f64; 4],
    /// Landmark positions in metres.
    pub landmarks: Vec<[f64; 2]>,
    /// Centre of the circular route, metres.
    pub circle_center: [f64; 2],
    /// Radius of the circular route, metres.
    pub circle_radius: f64,
    /// Distance driven per step, metres.
    pub step_length: f64,
    /// Number of steps of a run.
    pub steps: usize,
    /// Odometry noise α1…α4 (nav2_amcl meaning), used by the simulated odometry and by the filter.
    pub odometry_alphas: [f64; 4],
    /// Control error α1…α4 of the true motion around the commanded one.
    pub control_alphas: [f64; 4],
    /// Camera half field of view, degrees.
    pub half_fov_deg: f64,
    /// Camera range, metres.
    pub max_range: f64,
    /// Noise level p of the simulated camera (a fraction).
    pub noise: f64,
    /// Noise level the filter's sensor model assumes (`None`: the same as `noise`).
    pub filter_noise: Option<f64>,
    /// Step after which the robot is kidnapped (`None`: never).
    pub kidnap_after: Option<usize>,
}

impl Default for LandmarkConfig {
    fn default() -> Self {
        Self {
            arena: [0.0, 0.0, 10.0, 10.0],
            landmarks: vec![[2.0, 8.0], [8.0, 8.5], [5.0, 1.5]],
            circle_center: [5.0, 5.0],
            circle_radius: 2.5,
            step_length: 0.25,
            steps: 100,
            odometry_alphas: [0.05, 0.01, 0.05, 0.01],
            control_alphas: [0.05, 0.01, 0.05, 0.01],
            half_fov_deg: 30.0,
            max_range: 8.0,
            noise: 0.2,
            filter_noise: None,
            kidnap_after: None,
        }
    }
}

/// One simulated run of the world: the true poses, the odometry readings and the camera readings.
#[derive(Clone, Debug)]
pub struct World {
    /// True pose after each step (index 0 is the start).
    pub truth: Vec<Pose2>,
    /// Odometry reading of each step (`odometry[t]` leads from `truth[t]` to `truth[t + 1]`).
    pub odometry: Vec<Odometry>,
    /// Camera reading after each step.
    pub readings: Vec<BearingReading>,
}

fn motion_model(alphas: [f64; 4]) -> Result<OdometryModel> {
    let [alpha1, alpha2, alpha3, alpha4] = alphas;
    OdometryParams { alpha1, alpha2, alpha3, alpha4, ..Default::default() }
        .validate()
        .context("landmark scenario: odometry parameters")
}

impl LandmarkConfig {
    /// The arena rectangle.
    pub fn arena_rect(&self) -> Rect {
        Rect::new(self.arena[0], self.arena[1], self.arena[2], self.arena[3])
    }

    /// The root box of the state space: the arena × [−π, π].
    pub fn root(&self) -> PoseBox {
        PoseBox::planar(self.arena[0], self.arena[2], self.arena[1], self.arena[3])
    }

    fn camera(&self, noise: f64) -> Result<BearingCamera> {
        let landmarks = self.landmarks.iter().map(|l| Point2::new(l[0], l[1])).collect();
        let mut p = BearingCameraParams::at_noise_level(landmarks, noise);
        p.half_fov_deg = self.half_fov_deg;
        p.max_range = self.max_range;
        p.validate().context("landmark scenario: camera parameters")
    }

    /// Simulates the world of one run from its own random stream.
    pub fn simulate(&self, rng: &mut Rng) -> Result<World> {
        let camera = self.camera(self.noise)?;
        let route = Route::Circle {
            center: Point2::new(self.circle_center[0], self.circle_center[1]),
            radius: self.circle_radius,
        };
        let lap = route.length();
        let s0 = rng.random::<f64>() * lap;
        let mut robot = Robot::new(
            route,
            s0,
            self.step_length,
            motion_model(self.control_alphas)?,
            motion_model(self.odometry_alphas)?,
        );
        let mut world = World { truth: vec![robot.truth()], odometry: Vec::new(), readings: Vec::new() };
        for t in 0..self.steps {
            if self.kidnap_after == Some(t) {
                robot.kidnap_to(rng.random::<f64>() * lap);
            }
            world.odometry.push(robot.step(rng));
            world.truth.push(robot.truth());
            world.readings.push(camera.simulate(&robot.truth(), rng));
        }
        Ok(world)
    }

    /// Runs a filter over a simulated world and returns the position error in cm after every step.
    pub fn run_filter(&self, params: &FilterParams, world: &World, filter_rng: Rng) -> Result<Vec<f64>> {
        self.run_filter_observed(params, world, filter_rng, &mut |_, _, _| Ok(()))
    }

    /// [`Self::run_filter`], calling `observe(step, particles, estimate)` after every step (steps count from 1), for
    /// pictures of the particle set; the observer cannot change the run.
    pub fn run_filter_observed(
        &self,
        params: &FilterParams,
        world: &World,
        filter_rng: Rng,
        observe: &mut dyn FnMut(usize, &ParticleSet, Point2) -> Result<()>,
    ) -> Result<Vec<f64>> {
        self.run_filter_reported(params, world, filter_rng, &mut |t, set, _, mean| observe(t, set, mean))
    }

    /// [`Self::run_filter`], calling `observe(step, particles, report, estimate)` after every step with the
    /// filter's [`StepReport`] (weights by kind of sample, effective sample size, timing), for diagnostics.
    pub fn run_filter_reported(
        &self,
        params: &FilterParams,
        world: &World,
        filter_rng: Rng,
        observe: &mut dyn FnMut(usize, &ParticleSet, &StepReport, Point2) -> Result<()>,
    ) -> Result<Vec<f64>> {
        let config = params.validate().context("filter parameters")?;
        let motion = motion_model(self.odometry_alphas)?;
        let sensor = self.camera(self.filter_noise.unwrap_or(self.noise))?;
        let dual = BearingDualSampler::new(sensor.clone(), self.arena_rect());
        let root = self.root();
        let uniform = UniformBox::new(root).context("arena")?;
        let ctx = StepContext::new(&motion, &sensor, &uniform, root).with_dual(&dual);
        let mut filter = ParticleFilter::with_rng(config, filter_rng);
        filter.init_from_proposal(&uniform);

        let mut errors = Vec::with_capacity(world.readings.len());
        for t in 0..world.readings.len() {
            let report =
                filter.step(&ctx, &world.odometry[t], &world.readings[t]).with_context(|| format!("step {}", t + 1))?;
            let mean = mean_position(filter.particles()).context("no particle has a finite weight")?;
            errors.push(100.0 * mean.distance(world.truth[t + 1].position()));
            observe(t + 1, filter.particles(), &report, mean)?;
        }
        Ok(errors)
    }
}

/// The weighted mean position of a particle set (the position part of `mcl_filter::mean_and_covariance`, without
/// the heading terms the error does not need); `None` when no weight is finite.
pub fn mean_position(set: &ParticleSet) -> Option<Point2> {
    let lw = set.log_weights();
    let max = lw.iter().copied().filter(|w| !w.is_nan()).fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return None;
    }
    let poses = set.poses();
    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for ((&l, &x), &y) in lw.iter().zip(poses.x).zip(poses.y) {
        let w = if l.is_nan() { 0.0 } else { (l - max).exp() };
        sw += w;
        sx += w * x;
        sy += w * y;
    }
    Some(Point2::new(sx / sw, sy / sw))
}

/// The area of the arena, for the uniform prior density `1 / (area · 2π)`.
pub fn uniform_log_density(config: &LandmarkConfig) -> f64 {
    -(config.arena_rect().area() * TAU).ln()
}

#[cfg(test)]
mod tests {
    use super::*;
    use mcl_filter::{Algorithm, seeded};

    #[test]
    fn world_follows_the_circle_and_sees_landmarks() {
        let cfg = LandmarkConfig::default();
        let world = cfg.simulate(&mut seeded(3)).unwrap();
        assert_eq!(world.truth.len(), 101);
        assert_eq!(world.readings.len(), 100);
        for p in &world.truth {
            assert!((p.position().distance(Point2::new(5.0, 5.0)) - 2.5).abs() < 0.3);
        }
        let detections: usize = world.readings.iter().map(|r| r.detections()).sum();
        assert!(detections > 20, "only {detections} detections in 100 steps");
    }

    #[test]
    fn kidnapping_moves_the_truth_along_the_circle() {
        let cfg = LandmarkConfig { kidnap_after: Some(50), ..Default::default() };
        let world = cfg.simulate(&mut seeded(4)).unwrap();
        let jump = world.truth[51].distance(&world.truth[50]);
        let normal = world.truth[50].distance(&world.truth[49]);
        assert!(normal < 0.4);
        assert!((world.truth[51].position().distance(Point2::new(5.0, 5.0)) - 2.5).abs() < 0.3);
        // For this seed the new point is far from the old one (a uniform point of the circle usually is).
        assert!(jump > 0.4, "kidnapping moved the robot by {jump} m");
    }

    #[test]
    fn mean_position_agrees_with_the_filter_estimate() {
        let mut set = ParticleSet::from_poses(&[Pose2::new(1.0, 2.0, 3.0), Pose2::new(3.0, 0.0, -3.0)]);
        set.log_weights_mut().copy_from_slice(&[0.25f64.ln(), 0.75f64.ln()]);
        let p = mean_position(&set).unwrap();
        let (full, _) = mcl_filter::mean_and_covariance(&set).unwrap();
        assert!((p.x - 2.5).abs() < 1e-12 && (p.y - 0.5).abs() < 1e-12);
        assert!(p.distance(full.position()) < 1e-12);
        set.log_weights_mut().fill(f64::NEG_INFINITY);
        assert!(mean_position(&set).is_none());
    }

    #[test]
    fn mixture_mcl_localises_at_moderate_noise() {
        let cfg = LandmarkConfig { noise: 0.1, ..Default::default() };
        let world = cfg.simulate(&mut seeded(9)).unwrap();
        let params = FilterParams { algorithm: Algorithm::Mixture, particles: 1000, ..Default::default() };
        let errors = cfg.run_filter(&params, &world, seeded(10)).unwrap();
        assert_eq!(errors.len(), 100);
        assert!(*errors.last().unwrap() < 100.0, "final error {} cm", errors.last().unwrap());
    }
}
