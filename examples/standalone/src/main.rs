//! A robot on a straight rail, localised by MCL from a range sensor to a wall at x = 10 m, using only the
//! `mcl-filter` crate: the motion and sensor models implement its traits here, as a user's own models would. Regular
//! MCL needs nothing from a motion model but forward sampling.

use mcl_filter::rand::RngExt;
use mcl_filter::{
    Algorithm, FilterParams, MotionModel, ParticleFilter, PoseBox, Poses, PosesMut, Rng, SensorModel, StepContext,
    UniformBox, mean_and_covariance, seeded,
};

/// Drives `distance` metres along x with 5% noise.
struct Rail;

impl MotionModel for Rail {
    type Action = f64;

    fn sample(&self, distance: &f64, poses: PosesMut<'_>, rng: &mut Rng) {
        for x in poses.x.iter_mut() {
            *x += distance + 0.05 * distance.abs() * gaussian(rng);
        }
    }
}

/// Measures the distance to the wall at x = 10 m with 0.1 m noise.
struct WallRange;

impl SensorModel for WallRange {
    type Reading = f64;
    type Prepared = f64;

    fn prepare(&self, range: &f64) -> f64 {
        *range
    }

    fn log_likelihoods(&self, range: &f64, poses: Poses<'_>, out: &mut [f64]) {
        for (o, x) in out.iter_mut().zip(poses.x) {
            let e = (10.0 - x - range) / 0.1;
            *o = -0.5 * e * e;
        }
    }
}

/// A standard normal draw (Box–Muller) from the filter's generator.
fn gaussian(rng: &mut Rng) -> f64 {
    let (u, v): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

fn main() {
    let rail = PoseBox { min: [0.0, -0.5, -0.1], max: [10.0, 0.5, 0.1] };
    let uniform = UniformBox::new(rail).expect("a valid box");
    let ctx = StepContext::new(&Rail, &WallRange, &uniform, rail);
    let config = FilterParams { algorithm: Algorithm::Mcl, particles: 2000, ..Default::default() }
        .validate()
        .expect("valid parameters");
    let mut filter = ParticleFilter::new(config, 7);
    filter.init_from_proposal(&uniform);
    let mut rng = seeded(11);
    let mut truth = 1.0;
    for _ in 0..20 {
        truth += 0.3;
        let range = 10.0 - truth + 0.1 * gaussian(&mut rng);
        filter.step(&ctx, &0.3, &range).expect("a step");
    }
    let (mean, _) = mean_and_covariance(filter.particles()).expect("particles");
    println!("true x = {truth:.2} m, estimate = {:.2} m", mean.x);
    assert!((mean.x - truth).abs() < 0.2, "the filter localised the robot");
}
