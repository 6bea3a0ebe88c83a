//! The largest weight of a dual sample after a step, read from the filter's set: on the toy system with the
//! particles far from where the reading puts the robot, the dual samples are exactly the last `n_dual` slots (they
//! lie at the reading, the regular samples at the prediction) and carry their capped share of the weight.

use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
use mcl_filter::{Algorithm, FilterParams, ParticleFilter, PoseBox, Recovery, StepContext, UniformBox};
use mcl_geometry::Pose2;
use mcl_localizer::localize::largest_dual_weight;

fn step(algorithm: Algorithm) -> (ParticleFilter, mcl_filter::StepReport) {
    let motion = ToyMotion::new([0.05, 0.05, 0.02]).unwrap();
    let sensor = ToySensor::new([0.1, 0.1, 0.05]).unwrap();
    let dual = ToyDual::new([0.1, 0.1, 0.05]).unwrap();
    let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
    let uniform = UniformBox::new(root).unwrap();
    let ctx = StepContext::new(&motion, &sensor, &uniform, root).with_dual(&dual);
    let config = FilterParams { algorithm, particles: 2000, ..Default::default() }.validate().unwrap();
    let mut filter = ParticleFilter::new(config, 7);
    filter.init_gaussian(Pose2::new(3.0, 3.0, 0.0), 0.05, 0.02).unwrap();
    // The reading says (7, 7): 4 m from every predicted sample.
    let report = filter.step(&ctx, &[0.1, 0.0, 0.0], &[7.0, 7.0, 0.0]).unwrap();
    (filter, report)
}

#[test]
fn the_dual_samples_are_the_last_slots_and_their_weight_is_read() {
    let (filter, report) = step(Algorithm::Mixture);
    let set = filter.particles();
    let n = set.len();
    assert!(report.n_dual > 100 && report.n_dual < 400, "{} dual samples of {n}", report.n_dual);
    let poses = set.poses();
    for i in 0..n {
        let p = poses.get(i);
        let (near_reading, near_prediction) =
            (p.distance(&Pose2::new(7.0, 7.0, 0.0)) < 1.0, p.distance(&Pose2::new(3.1, 3.0, 0.0)) < 1.0);
        if i >= n - report.n_dual {
            assert!(near_reading, "slot {i} of the dual tail is at {p:?}");
        } else {
            assert!(near_prediction, "regular slot {i} is at {p:?}");
        }
    }
    // The dual samples would carry all the weight (the regular ones are 4 m, 40 standard deviations, off), but their
    // prior is the belief tree's floor alone, so the filter's floor rule (`dual_share: cap-floor`) leaves them
    // exactly their share of the slots.
    let w: Vec<f64> = set.log_weights().iter().map(|l| l.exp()).collect();
    let tail: f64 = w[n - report.n_dual..].iter().sum();
    let share = report.n_dual as f64 / n as f64;
    assert!((tail - share).abs() < 1e-9, "dual share {tail}, slots {share}");
    let largest = largest_dual_weight(set, &report).unwrap();
    assert_eq!(largest, w[n - report.n_dual..].iter().copied().fold(0.0, f64::max));
    // Many dual samples share it: none alone has half.
    assert!(largest < 0.5, "{largest}");
}

#[test]
fn no_dual_samples_or_a_replaced_set_give_none() {
    let (filter, report) = step(Algorithm::Mcl);
    assert_eq!(report.n_dual, 0);
    assert_eq!(largest_dual_weight(filter.particles(), &report), None);
    let (filter, report) = step(Algorithm::SensorResetting);
    assert!(matches!(report.recovery, Recovery::SensorReset(_)), "{:?}", report.recovery);
    assert_eq!(largest_dual_weight(filter.particles(), &report), None);
}
