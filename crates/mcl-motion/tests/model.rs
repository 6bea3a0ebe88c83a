//! Parameter validation, readings, zero motion, where the log density is finite, and invariance laws.

mod common;

use common::{forward, model};
use mcl_filter::{BackwardMotion, MotionDensity, seeded};
use mcl_geometry::Pose2;
use mcl_motion::{Drive, Odometry, OdometryParams, ParamsError, PreparedOdometry};
use proptest::prelude::*;

#[test]
fn defaults_are_nav2s() {
    let p = OdometryParams::default();
    assert_eq!([p.alpha1, p.alpha2, p.alpha3, p.alpha4, p.alpha5], [0.2; 5]);
    assert_eq!(p.drive, Drive::Differential);
    assert!(p.validate().is_ok());
    assert!(OdometryParams::for_drive(Drive::Omni).validate().is_ok());
}

/// Parameter files use nav2_amcl's names; missing fields take the defaults, and nav2's plugin names select the drive.
#[test]
fn params_deserialise_from_nav2_names() {
    let p: OdometryParams = serde_json::from_str(r#"{"alpha1": 0.1, "alpha5": 0.3, "drive": "omni"}"#).unwrap();
    assert_eq!((p.alpha1, p.alpha2, p.alpha5, p.drive), (0.1, 0.2, 0.3, Drive::Omni));
    let p: OdometryParams = serde_json::from_str(r#"{"drive": "nav2_amcl::DifferentialMotionModel"}"#).unwrap();
    assert_eq!(p, OdometryParams::default());
    let p: OdometryParams = serde_json::from_str(r#"{"drive": "nav2_amcl::OmniMotionModel"}"#).unwrap();
    assert_eq!(p.drive, Drive::Omni);
    let back: OdometryParams = serde_json::from_str(&serde_json::to_string(&p).unwrap()).unwrap();
    assert_eq!(back, p);
    assert!(serde_json::from_str::<OdometryParams>(r#"{"drive": "tank"}"#).is_err());
}

#[test]
fn invalid_params_are_errors_naming_the_field() {
    let set = |p: &mut OdometryParams, field: &str, v: f64| match field {
        "alpha1" => p.alpha1 = v,
        "alpha2" => p.alpha2 = v,
        "alpha3" => p.alpha3 = v,
        "alpha4" => p.alpha4 = v,
        "alpha5" => p.alpha5 = v,
        "min_trans_stddev" => p.min_trans_stddev = v,
        "min_rot_stddev" => p.min_rot_stddev = v,
        _ => unreachable!("unknown field {field}"),
    };
    for field in ["alpha1", "alpha2", "alpha3", "alpha4", "alpha5"] {
        for bad in [-0.1, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut p = OdometryParams::default();
            set(&mut p, field, bad);
            let err = p.validate().unwrap_err();
            assert_eq!(err.field(), field);
            assert!(matches!(err, ParamsError::NegativeOrNonFinite { .. }));
            assert!(err.to_string().contains(field), "{err}");
        }
        // Zero noise coefficients are valid.
        let mut p = OdometryParams::default();
        set(&mut p, field, 0.0);
        assert!(p.validate().is_ok());
    }
    for field in ["min_trans_stddev", "min_rot_stddev"] {
        for bad in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            let mut p = OdometryParams::default();
            set(&mut p, field, bad);
            let err = p.validate().unwrap_err();
            assert_eq!(err.field(), field);
            assert!(matches!(err, ParamsError::NotPositive { .. }));
            assert!(err.to_string().contains(field), "{err}");
        }
    }
}

#[test]
fn non_finite_readings_are_errors_naming_the_component() {
    let ok = Pose2::new(1.0, 2.0, 0.5);
    assert!(Odometry::try_new(ok, ok).is_ok());
    let err = Odometry::try_new(ok, Pose2 { x: 1.0, y: f64::NAN, theta: 0.0 }).unwrap_err();
    assert_eq!(err.field, "to.y");
    assert!(err.to_string().contains("to.y"));
    let err = Odometry::try_new(Pose2 { x: 0.0, y: 0.0, theta: f64::INFINITY }, ok).unwrap_err();
    assert_eq!(err.field, "from.theta");
}

/// A zero motion with all alphas zero is a proper, finite density thanks to the noise floor: samples stay within
/// a few floor standard deviations and have finite log density, also the start pose itself.
#[test]
fn zero_motion_works() {
    for drive in [Drive::Differential, Drive::Omni] {
        for alphas in [[0.0; 5], [0.2; 5]] {
            let model = model(drive, alphas);
            let action = Odometry::from_relative(Pose2::IDENTITY);
            let from = Pose2::new(2.0, -1.0, 3.1);
            let samples = forward(&model, &action, from, 10_000, &mut seeded(21));
            let floor = OdometryParams::default().min_trans_stddev;
            for p in &samples {
                assert!(p.distance(&from) < 8.0 * floor, "{drive:?}: moved {}", p.distance(&from));
                assert!(model.log_density(p, &from, &action).is_finite());
                let back = model.sample_backward(p, &action, &mut seeded(22));
                assert!(back.distance(p) < 8.0 * floor);
            }
            let at_start = model.log_density(&from, &from, &action);
            assert!(at_start.is_finite(), "{drive:?}: log p(x | x) = {at_start}");
        }
    }
}

/// Where samples fall the log density is finite; far from them it is finite too (log space, no underflow), and it
/// decreases with the distance from the mean; non-finite poses give −∞.
#[test]
fn log_density_is_finite_wherever_the_density_is_positive() {
    for drive in [Drive::Differential, Drive::Omni] {
        let model = OdometryParams::for_drive(drive).validate().unwrap();
        let action = Odometry::from_relative(Pose2::new(0.4, 0.1, 0.6));
        let from = Pose2::new(0.0, 1.0, -0.3);
        for p in forward(&model, &action, from, 20_000, &mut seeded(31)) {
            assert!(model.log_density(&p, &from, &action).is_finite());
        }
        let mut rng = seeded(32);
        for _ in 0..20_000 {
            let to = Pose2::new(5.0, -2.0, 1.0);
            let x = model.sample_backward(&to, &action, &mut rng);
            assert!(model.log_density(&to, &x, &action).is_finite());
        }
        let mean = from.compose(&action.relative());
        let mut last = model.log_density(&mean, &from, &action);
        for dist in [1.0, 10.0, 100.0, 1000.0] {
            let far = Pose2::new(mean.x + dist, mean.y - dist, mean.theta + 2.0);
            let lp = model.log_density(&far, &from, &action);
            assert!(lp.is_finite() && lp < last, "{drive:?}: log p at {dist} m = {lp} (previous {last})");
            last = lp;
        }
        let nan = Pose2 { x: f64::NAN, y: 0.0, theta: 0.0 };
        assert_eq!(model.log_density(&nan, &from, &action), f64::NEG_INFINITY);
        assert_eq!(model.log_density(&from, &nan, &action), f64::NEG_INFINITY);
    }
}

/// The decomposition depends only on the relative motion, not on where the odometry frame is.
#[test]
fn reading_depends_only_on_the_relative_motion() {
    for drive in [Drive::Differential, Drive::Omni] {
        let model = OdometryParams::for_drive(drive).validate().unwrap();
        let motion = Pose2::new(0.3, -0.2, 0.9);
        let odom = Pose2::new(-7.0, 12.0, -2.2);
        let a = model.prepare(&Odometry::from_relative(motion));
        let b = model.prepare(&Odometry::new(odom, odom.compose(&motion)));
        let close = |u: f64, v: f64| (u - v).abs() < 1e-12;
        match (a, b) {
            (PreparedOdometry::Differential(a), PreparedOdometry::Differential(b)) => {
                for (u, v) in [(a.rot1, b.rot1), (a.trans, b.trans), (a.rot2, b.rot2)] {
                    assert!(close(u.mean, v.mean) && close(u.stddev, v.stddev));
                }
            }
            (PreparedOdometry::Omni(a), PreparedOdometry::Omni(b)) => {
                assert!(close(a.bearing, b.bearing));
                for (u, v) in [(a.trans, b.trans), (a.strafe, b.strafe), (a.rot, b.rot)] {
                    assert!(close(u.mean, v.mean) && close(u.stddev, v.stddev));
                }
            }
            _ => panic!("drives differ"),
        }
    }
}

fn pose() -> impl Strategy<Value = Pose2> {
    (-5.0..5.0f64, -5.0..5.0f64, -3.2..3.2f64).prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

proptest! {
    /// p(g ⊕ x′ | g ⊕ x, a) = p(x′ | x, a): the model is invariant under moving both poses by one rigid motion.
    #[test]
    fn density_is_left_invariant(g in pose(), x in pose(), m in pose(), motion in pose(), omni in any::<bool>()) {
        let drive = if omni { Drive::Omni } else { Drive::Differential };
        let model = OdometryParams::for_drive(drive).validate().unwrap();
        let action = Odometry::from_relative(Pose2::new(motion.x * 0.2, motion.y * 0.2, motion.theta));
        let x_next = x.compose(&Pose2::new(m.x * 0.3, m.y * 0.3, m.theta));
        let lp = model.log_density(&x_next, &x, &action);
        let lg = model.log_density(&g.compose(&x_next), &g.compose(&x), &action);
        prop_assert!(lp.is_finite());
        prop_assert!((lp - lg).abs() < 1e-6 * (1.0 + lp.abs()), "{} vs {}", lp, lg);
    }

    /// Every forward sample of every reading has a finite log density.
    #[test]
    fn forward_samples_have_finite_density(x in pose(), motion in pose(), seed in 0u64..1000, omni in any::<bool>()) {
        let drive = if omni { Drive::Omni } else { Drive::Differential };
        let model = OdometryParams::for_drive(drive).validate().unwrap();
        let action = Odometry::from_relative(Pose2::new(motion.x * 0.2, motion.y * 0.2, motion.theta));
        for p in forward(&model, &action, x, 64, &mut seeded(seed)) {
            prop_assert!(model.log_density(&p, &x, &action).is_finite());
        }
    }
}
