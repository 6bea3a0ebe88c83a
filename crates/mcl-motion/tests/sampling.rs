//! Forward samples have the moments of the model's Gaussians, backward samples are consistent with forward ones,
//! and batched sampling is deterministic.

mod common;

use common::{assert_gaussian_moments, forward, ks_critical, ks_statistic, mean_var, model};
use mcl_filter::{BackwardMotion, MotionModel, ParticleSet, seeded};
use mcl_geometry::{Pose2, wrap_angle};
use mcl_motion::{Drive, Odometry, OdometryParams, PreparedOdometry};
use std::f64::consts::PI;

const N: usize = 100_000;
/// Standard errors allowed for a sample moment (a false alarm has probability below 1e−6 per check).
const K: f64 = 5.0;

/// The sampled (rot1, trans, rot2) recovered from the poses are Gaussian with the means of the exact decomposition
/// and nav2's variances, computed here independently of the crate.
#[test]
fn differential_parameters_have_the_model_gaussians() {
    let [a1, a2, a3, a4] = [0.05, 0.02, 0.02, 0.02];
    let model = model(Drive::Differential, [a1, a2, a3, a4, 0.0]);
    let (rot1, trans, rot2) = (0.3f64, 0.8f64, -0.2f64);
    let motion = Pose2::new(trans * rot1.cos(), trans * rot1.sin(), rot1 + rot2);
    // The reading is given in an odometry frame unrelated to the particle's frame.
    let odom_from = Pose2::new(10.0, -4.0, 2.0);
    let action = Odometry::new(odom_from, odom_from.compose(&motion));
    let from = Pose2::new(1.0, -2.0, 0.7);
    let samples = forward(&model, &action, from, N, &mut seeded(1));

    let floor2 = OdometryParams::default().min_rot_stddev.powi(2);
    let tfloor2 = OdometryParams::default().min_trans_stddev.powi(2);
    let sd_rot1 = (a1 * rot1 * rot1 + a2 * trans * trans + floor2).sqrt();
    let sd_trans = (a3 * trans * trans + a4 * (rot1 * rot1 + rot2 * rot2) + tfloor2).sqrt();
    let sd_rot2 = (a1 * rot2 * rot2 + a2 * trans * trans + floor2).sqrt();
    // trans / sd_trans > 6: no sample has a negative translation, so the recovery below is unambiguous.
    assert!(trans / sd_trans > 6.0);

    let mut r1 = Vec::with_capacity(N);
    let mut t = Vec::with_capacity(N);
    let mut r2 = Vec::with_capacity(N);
    for p in &samples {
        let (dx, dy) = (p.x - from.x, p.y - from.y);
        let phi = wrap_angle(dy.atan2(dx) - from.theta);
        r1.push(phi);
        t.push(dx.hypot(dy));
        r2.push(wrap_angle(p.theta - from.theta - phi));
    }
    assert_gaussian_moments("rot1", &r1, rot1, sd_rot1, K);
    assert_gaussian_moments("trans", &t, trans, sd_trans, K);
    assert_gaussian_moments("rot2", &r2, rot2, sd_rot2, K);
}

/// A pure translation with nav2's defaults: the position along the heading has mean t · E[cos r̂1] =
/// t · exp(−σ1²/2) and the lateral one mean 0, with the variances of t̂ cos r̂1 and t̂ sin r̂1.
#[test]
fn pure_translation_has_the_analytic_positional_moments() {
    let model = OdometryParams::default().validate().unwrap();
    let t = 1.0;
    let action = Odometry::from_relative(Pose2::new(t, 0.0, 0.0));
    let from = Pose2::new(3.0, 4.0, -1.0);
    let samples = forward(&model, &action, from, N, &mut seeded(2));
    let p = OdometryParams::default();
    let var_r1 = p.alpha2 * t * t + p.min_rot_stddev.powi(2);
    let var_t = p.alpha3 * t * t + p.min_trans_stddev.powi(2);
    let second_t = t * t + var_t;
    let mean_along = t * (-var_r1 / 2.0).exp();
    let var_along = second_t * (1.0 + (-2.0 * var_r1).exp()) / 2.0 - mean_along * mean_along;
    let var_lateral = second_t * (1.0 - (-2.0 * var_r1).exp()) / 2.0;

    let (s, c) = from.theta.sin_cos();
    let along: Vec<f64> = samples.iter().map(|q| c * (q.x - from.x) + s * (q.y - from.y)).collect();
    let lateral: Vec<f64> = samples.iter().map(|q| -s * (q.x - from.x) + c * (q.y - from.y)).collect();
    let (m_along, v_along) = mean_var(&along);
    let (m_lat, v_lat) = mean_var(&lateral);
    let n = N as f64;
    assert!((m_along - mean_along).abs() < K * (var_along / n).sqrt(), "along mean {m_along} vs {mean_along}");
    assert!(m_lat.abs() < K * (var_lateral / n).sqrt(), "lateral mean {m_lat}");
    // Sample variances of non-Gaussian variables: a generous 5 % (the standard error here is below 1 %).
    assert!((v_along / var_along - 1.0).abs() < 0.05, "along variance {v_along} vs {var_along}");
    assert!((v_lat / var_lateral - 1.0).abs() < 0.05, "lateral variance {v_lat} vs {var_lateral}");
    // The mean is visibly short of t: the model's curvature, not a bias of the sampler.
    assert!(mean_along < 0.93 * t);
}

/// Omni: the displacement along and across the direction of travel and the rotation are the nav2 Gaussians.
#[test]
fn omni_parameters_have_the_model_gaussians() {
    let [a1, a2, a3, a4, a5] = [0.2, 0.1, 0.15, 0.05, 0.3];
    let model = model(Drive::Omni, [a1, a2, a3, a4, a5]);
    let motion = Pose2::new(0.3, 0.4, 0.5);
    let (trans, rot, bearing) = (0.5, 0.5, 0.4f64.atan2(0.3));
    let action = Odometry::from_relative(motion);
    let from = Pose2::new(-2.0, 0.5, 2.8);
    let samples = forward(&model, &action, from, N, &mut seeded(3));
    let p = OdometryParams::default();
    let (tf, rf) = (p.min_trans_stddev.powi(2), p.min_rot_stddev.powi(2));
    let sd_trans = (a3 * trans * trans + a4 * rot * rot + tf).sqrt();
    let sd_strafe = (a4 * rot * rot + a5 * trans * trans + tf).sqrt();
    let sd_rot = (a1 * rot * rot + a2 * trans * trans + rf).sqrt();

    let (s, c) = (from.theta + bearing).sin_cos();
    let along: Vec<f64> = samples.iter().map(|q| c * (q.x - from.x) + s * (q.y - from.y)).collect();
    let right: Vec<f64> = samples.iter().map(|q| s * (q.x - from.x) - c * (q.y - from.y)).collect();
    let turn: Vec<f64> = samples.iter().map(|q| wrap_angle(q.theta - from.theta)).collect();
    assert_gaussian_moments("omni trans", &along, trans, sd_trans, K);
    assert_gaussian_moments("omni strafe", &right, 0.0, sd_strafe, K);
    assert_gaussian_moments("omni rot", &turn, rot, sd_rot, K);
}

/// nav2's folded rotation: reversing is exactly as noisy as driving forward, and the samples go backwards.
#[test]
fn backward_motion_is_as_noisy_as_forward_motion() {
    let model = OdometryParams::default().validate().unwrap();
    let fwd = model.prepare(&Odometry::from_relative(Pose2::new(0.5, 0.0, 0.1)));
    let bwd = model.prepare(&Odometry::from_relative(Pose2::new(-0.5, 0.0, 0.1)));
    let (PreparedOdometry::Differential(f), PreparedOdometry::Differential(b)) = (fwd, bwd) else {
        panic!("differential model expected")
    };
    assert!((b.rot1.mean.abs() - PI).abs() < 1e-12);
    for (x, y) in [(f.rot1, b.rot1), (f.trans, b.trans), (f.rot2, b.rot2)] {
        assert!((x.stddev - y.stddev).abs() < 1e-12, "{} vs {}", x.stddev, y.stddev);
    }
    let samples =
        forward(&model, &Odometry::from_relative(Pose2::new(-0.5, 0.0, 0.1)), Pose2::IDENTITY, N, &mut seeded(4));
    let (mx, _) = mean_var(&samples.iter().map(|p| p.x).collect::<Vec<_>>());
    let (mt, _) = mean_var(&samples.iter().map(|p| p.theta).collect::<Vec<_>>());
    assert!(mx < -0.4 && mx > -0.5, "mean x {mx}");
    assert!((mt - 0.1).abs() < 0.01, "mean heading {mt}");
}

/// The relative motion x⁻¹ ⊕ x′ has the same law whether x′ is drawn forward from x or x backward from x′
/// (two-sample Kolmogorov–Smirnov test per component at significance 1e−4).
#[test]
fn backward_and_forward_relative_motions_have_the_same_law() {
    let cases = [
        (Drive::Differential, Pose2::new(0.6, 0.3, -0.8)),
        (Drive::Differential, Pose2::new(-0.4, 0.05, 0.2)),
        (Drive::Differential, Pose2::new(0.0, 0.0, 1.2)),
        (Drive::Differential, Pose2::new(0.0, 0.0, 0.0)),
        (Drive::Omni, Pose2::new(0.3, 0.4, 0.5)),
        (Drive::Omni, Pose2::new(0.0, 0.0, -0.7)),
    ];
    let n = 20_000;
    for (k, (drive, motion)) in cases.into_iter().enumerate() {
        let model = model(drive, [0.2, 0.1, 0.2, 0.1, 0.2]);
        let action = Odometry::from_relative(motion);
        let x = Pose2::new(1.0, 2.0, 3.0);
        let x_next = Pose2::new(-4.0, 0.5, -1.0);
        let fwd: Vec<Pose2> =
            forward(&model, &action, x, n, &mut seeded(100 + k as u64)).iter().map(|q| x.between(q)).collect();
        let bwd: Vec<Pose2> =
            common::backward(&model, &action, x_next, n, 200 + k as u64).iter().map(|p| p.between(&x_next)).collect();
        let crit = ks_critical(n, n, 1e-4);
        for (name, get) in [("x", (|p: &Pose2| p.x) as fn(&Pose2) -> f64), ("y", |p| p.y), ("theta", |p| p.theta)] {
            let a: Vec<f64> = fwd.iter().map(get).collect();
            let b: Vec<f64> = bwd.iter().map(get).collect();
            let d = ks_statistic(&a, &b);
            assert!(d < crit, "{drive:?} {motion:?} component {name}: KS D = {d} ≥ {crit}");
        }
    }
}

/// The KS check has power: a backward sampler that forgot to invert the motion would fail it.
#[test]
fn ks_check_detects_a_wrong_backward_sampler() {
    let model = model(Drive::Differential, [0.2, 0.1, 0.2, 0.1, 0.2]);
    let action = Odometry::from_relative(Pose2::new(0.6, 0.3, -0.8));
    let n = 20_000;
    let x = Pose2::new(1.0, 2.0, 3.0);
    let fwd: Vec<f64> = forward(&model, &action, x, n, &mut seeded(5)).iter().map(|q| x.between(q).x).collect();
    let mut rng = seeded(6);
    let prepared = model.prepare(&action);
    // x = x′ ⊕ m̂ instead of x′ ⊕ m̂⁻¹: the relative motion is then m̂⁻¹.
    let wrong: Vec<f64> = (0..n).map(|_| prepared.sample_relative(&mut rng).inverse().x).collect();
    assert!(ks_statistic(&fwd, &wrong) > ks_critical(n, n, 1e-4));
}

/// Batched sampling consumes the stream particle by particle: one call over n poses equals two calls over the two
/// halves with the same generator, and the same seed gives the same poses.
#[test]
fn batched_sampling_is_sequential_and_deterministic() {
    for drive in [Drive::Differential, Drive::Omni] {
        let model = OdometryParams::for_drive(drive).validate().unwrap();
        let action = Odometry::from_relative(Pose2::new(0.2, -0.1, 0.3));
        let start: Vec<Pose2> =
            (0..1000).map(|i| Pose2::new(i as f64 * 0.01, 0.0, (i as f64 * 0.1).sin() * 3.0)).collect();
        let mut whole = ParticleSet::from_poses(&start);
        model.sample(&action, whole.poses_mut(), &mut seeded(9));
        let mut halves = ParticleSet::from_poses(&start);
        let mut rng = seeded(9);
        let (a, b) = halves.poses_mut().split_at_mut(400);
        model.sample(&action, a, &mut rng);
        model.sample(&action, b, &mut rng);
        assert_eq!(whole, halves);
        assert!((0..1000).any(|i| whole.pose(i) != start[i]));
        for i in 0..1000 {
            let th = whole.pose(i).theta;
            assert!(th > -PI && th <= PI, "heading {th} not wrapped");
        }
        // The batched backward sampler agrees with the single-pose one draw for draw.
        let mut back = whole.clone();
        model.sample_backward_poses(&action, back.poses_mut(), &mut seeded(10));
        let mut rng = seeded(10);
        for i in 0..1000 {
            let single = model.sample_backward(&whole.pose(i), &action, &mut rng);
            let batched = back.pose(i);
            assert!(single.distance(&batched) < 1e-12 && (single.theta - batched.theta).abs() < 1e-12);
        }
    }
}
