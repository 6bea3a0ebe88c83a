//! Pose estimates: circular means, covariances and the heaviest cluster.

use mcl_filter::{ClusterConfig, Estimator, GaussianProposal, ParticleSet, Proposal, mean_and_covariance, seeded};
use mcl_geometry::Pose2;
use std::f64::consts::PI;

#[test]
fn the_mean_heading_is_circular_across_plus_minus_pi() {
    let poses = [
        Pose2::new(0.0, 0.0, PI - 0.1),
        Pose2::new(0.0, 0.0, -PI + 0.1),
        Pose2::new(0.0, 0.0, PI - 0.05),
        Pose2::new(0.0, 0.0, -PI + 0.05),
    ];
    let set = ParticleSet::from_poses(&poses);
    let (mean, cov) = mean_and_covariance(&set).unwrap();
    // The arithmetic mean of the headings would be 0; the circular mean is ±π.
    assert!((mean.theta.abs() - PI).abs() < 1e-12, "{}", mean.theta);
    // Deviations are wrapped: 0.1, 0.1, 0.05, 0.05 rad from π.
    let var = (2.0 * 0.01 + 2.0 * 0.0025) / 4.0;
    assert!((cov[2][2] - var).abs() < 1e-12, "{}", cov[2][2]);
}

#[test]
fn covariance_of_a_gaussian_sample() {
    let mean = Pose2::new(1.0, -2.0, 3.0);
    let std = [0.5, 0.2, 0.1];
    let g = GaussianProposal::new(mean, std).unwrap();
    let mut rng = seeded(1);
    let n = 200_000;
    let poses: Vec<Pose2> = (0..n).map(|_| g.sample(&mut rng)).collect();
    let set = ParticleSet::from_poses(&poses);
    let (m, cov) = mean_and_covariance(&set).unwrap();
    for (k, (got, want)) in [(m.x, mean.x), (m.y, mean.y), (m.theta, mean.theta)].into_iter().enumerate() {
        let se = std[k] / (n as f64).sqrt();
        let d = if k == 2 { mcl_geometry::angle_diff(got, want) } else { got - want };
        assert!(d.abs() < 5.0 * se, "mean {k}: {got} vs {want}");
    }
    for r in 0..3 {
        for c in 0..3 {
            let want = if r == c { std[r] * std[r] } else { 0.0 };
            // Standard error of a sample (co)variance: σᵣσ𝒸·sqrt((1 + δ)/n).
            let se = std[r] * std[c] * (2.0 / n as f64).sqrt();
            assert!((cov[r][c] - want).abs() < 5.0 * se, "cov[{r}][{c}] = {} vs {want}", cov[r][c]);
            assert_eq!(cov[r][c], cov[c][r]);
        }
    }
}

#[test]
fn weights_are_respected() {
    let mut set = ParticleSet::from_poses(&[Pose2::new(0.0, 0.0, 0.0), Pose2::new(4.0, 0.0, 0.0)]);
    set.log_weights_mut().copy_from_slice(&[(0.25f64).ln() - 700.0, (0.75f64).ln() - 700.0]);
    let (m, cov) = mean_and_covariance(&set).unwrap();
    assert!((m.x - 3.0).abs() < 1e-12);
    assert!((cov[0][0] - 3.0).abs() < 1e-12); // 0.25·9 + 0.75·1
}

#[test]
fn the_heaviest_cluster_is_found_while_the_mean_lies_between_modes() {
    // Two separated modes, 60% and 40% of the weight; the heavier one has fewer but heavier particles.
    let mut rng = seeded(2);
    let a = GaussianProposal::new(Pose2::new(2.0, 2.0, 0.5), [0.1, 0.1, 0.05]).unwrap();
    let b = GaussianProposal::new(Pose2::new(8.0, 6.0, -2.5), [0.1, 0.1, 0.05]).unwrap();
    let mut set = ParticleSet::new();
    for _ in 0..300 {
        set.push(a.sample(&mut rng), (0.6f64 / 300.0).ln());
    }
    for _ in 0..700 {
        set.push(b.sample(&mut rng), (0.4f64 / 700.0).ln());
    }
    let mut est = Estimator::new(ClusterConfig::default()).unwrap();
    let e = est.estimate(&set).unwrap();
    assert_eq!(e.n_clusters, 2);
    assert!(e.cluster_mean.distance(&Pose2::new(2.0, 2.0, 0.5)) < 0.05, "{:?}", e.cluster_mean);
    assert!((mcl_geometry::angle_diff(e.cluster_mean.theta, 0.5)).abs() < 0.02);
    assert!((e.cluster_weight - 0.6).abs() < 1e-9);
    // The plain mean is between the modes, far from both.
    let mean = e.mean;
    assert!(mean.distance(&Pose2::new(2.0, 2.0, 0.0)) > 2.0 && mean.distance(&Pose2::new(8.0, 6.0, 0.0)) > 2.0);
    assert!((mean.x - (0.6 * 2.0 + 0.4 * 8.0)).abs() < 0.05);
    // With equal weights per particle the mode with more particles (70% of the weight) is the heavier one.
    set.set_uniform_weights();
    let e = est.estimate(&set).unwrap();
    assert!(e.cluster_mean.distance(&Pose2::new(8.0, 6.0, -2.5)) < 0.05);
    assert!((e.cluster_weight - 0.7).abs() < 1e-9);
}

#[test]
fn a_cluster_wraps_around_the_heading_seam() {
    // Poses just either side of ±π are one cluster (adjacent heading bins across the seam).
    let poses: Vec<Pose2> =
        (0..20).map(|i| Pose2::new(1.0, 1.0, if i % 2 == 0 { PI - 0.02 } else { -PI + 0.02 })).collect();
    let e = Estimator::default().estimate(&ParticleSet::from_poses(&poses)).unwrap();
    assert_eq!(e.n_clusters, 1);
    assert!((e.cluster_mean.theta.abs() - PI).abs() < 1e-9);
    assert!((e.cluster_weight - 1.0).abs() < 1e-12);
    assert!(Estimator::new(ClusterConfig { bin_xy: 0.0, ..Default::default() }).is_err());
    assert!(Estimator::default().estimate(&ParticleSet::new()).is_none());
}

#[test]
fn poses_far_beyond_any_map_are_clustered_without_overflow() {
    // Bin keys saturate at ±2⁶³ for such poses; their neighbours past the end do not exist.
    let poses = [
        Pose2::new(1e308, 0.0, 0.0),
        Pose2::new(1e308, 1e308, 0.1),
        Pose2::new(-1e308, -1e308, 0.0),
        Pose2::new(1e308, 0.0, 0.0),
    ];
    let set = ParticleSet::from_poses(&poses);
    let est = Estimator::new(ClusterConfig::default()).unwrap().estimate(&set).unwrap();
    assert_eq!(est.n_clusters, 3, "the two poses at (1e308, 0) share a bin; the others are apart");
    assert_eq!(est.cluster_mean.x, 1e308);
    assert_eq!(est.cluster_mean.y, 0.0);
    assert!((est.cluster_weight - 0.5).abs() < 1e-12);
}
