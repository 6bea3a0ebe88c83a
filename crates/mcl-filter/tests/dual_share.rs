//! How much of the posterior Mixture-MCL's dual samples may carry (the filter's module documentation, "How one dual
//! sample can carry the whole set").
//!
//! Two cases built from the toy models, each run with the article's weighting (per-sample dual weights, all samples
//! normalised together) and with the default (the balance heuristic, the floor-supported weight capped at the dual
//! samples' share), and case 1 also with dual weights truncated at the balance heuristic's bound, with the same
//! seeds, so all see the same samples and only the weights differ:
//!
//! - a tight belief and a broad approximate dual sampler that knows its density: the rare dual sample whose
//!   backward sample lands in the belief gets `b / q̄` times the weight of a regular sample at the same place, and
//!   with the article's weighting it carries almost the whole set; the balance heuristic and the truncation give it
//!   about the weight of a regular sample there;
//! - an outlier reading far from a tight belief: the dual samples, whose prior factor is the belief tree's uniform
//!   floor alone, take the whole posterior in one step with the article's weighting; with the cap they carry a tenth
//!   of it, and the next readings decide (a real kidnapping is followed, an outlier forgotten).

mod common;
use common::*;
use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
use mcl_filter::{
    Algorithm, DualApproach, DualShare, DualWeighting, Estimator, FilterParams, ParticleFilter, SampleKind,
    StepContext, StepReport, UniformBox, UsedWeighting, seeded_for,
};
use mcl_geometry::Pose2;

const SEED: u64 = 20_260_311;

/// The two weightings compared.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Rule {
    /// Per-sample dual weights `b · p(o | x′) / q̄(x′)`, all samples normalised together (Table 3).
    Article,
    /// The defaults: the balance heuristic, the floor-supported weight capped.
    Default,
    /// Per-sample dual weights truncated at the balance heuristic's bound, the floor-supported weight capped.
    Truncated,
}

fn mixture(rule: Rule, approach: DualApproach, m: usize) -> FilterParams {
    let p = FilterParams {
        algorithm: Algorithm::Mixture,
        dual_approach: Some(approach),
        particles: m,
        ..Default::default()
    };
    match rule {
        Rule::Article => FilterParams { dual_weighting: DualWeighting::PerSample, dual_share: DualShare::Joint, ..p },
        Rule::Default => p,
        Rule::Truncated => FilterParams { dual_weighting: DualWeighting::Truncated, ..p },
    }
}

/// The diagnostics of a report agree with the particle set: the largest weight is the set's largest, and the dual
/// samples (the last `n_dual` slots of the set, where the filter puts them) carry the reported share.
fn check_diagnostics(filter: &ParticleFilter, r: &StepReport) {
    let w = filter.particles().log_weights();
    let max = w.iter().copied().fold(f64::NEG_INFINITY, f64::max).exp();
    assert!((r.weights.max_weight - max).abs() <= 1e-12, "{} vs {max}", r.weights.max_weight);
    let dual: f64 = w[w.len() - r.n_dual..].iter().map(|v| v.exp()).sum();
    assert!((r.weights.dual_weight - dual).abs() <= 1e-9, "{} vs {dual}", r.weights.dual_weight);
    if let Some(h) = r.weights.heaviest_dual {
        let heaviest = w[w.len() - r.n_dual..].iter().copied().fold(f64::NEG_INFINITY, f64::max).exp();
        assert!((h.weight - heaviest).abs() <= 1e-12);
    }
}

/// One step from a tight belief with a broad dual sampler, for `trials` seeds: the reports under `share`.
fn lucky_dual_trials(rule: Rule, approach: DualApproach, trials: u64) -> Vec<StepReport> {
    let motion = ToyMotion::new([0.02, 0.02, 0.01]).unwrap();
    let sensor = ToySensor::new([0.1, 0.1, 0.05]).unwrap();
    // An approximate sampler, much broader than the likelihood, that knows its density.
    let dual = ToyDual::new([2.0, 2.0, 0.5]).unwrap();
    let uniform = UniformBox::new(arena()).unwrap();
    let ctx = StepContext::new(&motion, &sensor, &uniform, arena()).with_dual(&dual);
    // φ = 0.2 rather than the default 0.1, so that the rare event shows a few times in a thousand steps.
    let config = FilterParams { mixing_ratio: 0.2, ..mixture(rule, approach, 1000) }.validate().unwrap();
    let u = [0.1, 0.05, 0.01];
    (0..trials)
        .map(|t| {
            let mut world = seeded_for(SEED, 0, t);
            let mut filter = ParticleFilter::with_rng(config.clone(), seeded_for(SEED, 1, t));
            let start = Pose2::new(5.0, 5.0, 0.3);
            filter.init_gaussian(start, 0.03, 0.012).unwrap();
            let truth = Pose2::new(start.x + u[0], start.y + u[1], start.theta + u[2]);
            let o = sensor.simulate(&truth, &mut world);
            let r = filter.step(&ctx, &u, &o).unwrap();
            check_diagnostics(&filter, &r);
            r
        })
        .collect()
}

#[test]
fn a_lucky_dual_sample_carries_the_set_only_with_the_articles_weighting() {
    for approach in [DualApproach::Three, DualApproach::Two] {
        let article = lucky_dual_trials(Rule::Article, approach, 1000);
        let default = lucky_dual_trials(Rule::Default, approach, 1000);
        let dominated: Vec<&StepReport> = article
            .iter()
            .filter(|r| r.weights.max_weight > 0.9 && r.weights.max_weight_kind == SampleKind::Dual)
            .collect();
        println!("{approach:?}: {} of {} steps with one dual sample above 0.9", dominated.len(), article.len());
        assert!(dominated.len() >= 2, "{approach:?}: the case does not make a dual sample dominate");
        for r in &dominated {
            // The mechanism: the dual sample's weight exceeds a regular sample's at the same place by b / q̄, which
            // here is larger than the whole regular set's count.
            let h = r.weights.heaviest_dual.unwrap();
            let log_ratio = h.log_prior - h.log_proposal.unwrap();
            println!(
                "  ln b = {:.2}, ln q̄ = {:.2}, ln p = {:.2}",
                h.log_prior,
                h.log_proposal.unwrap(),
                h.log_likelihood
            );
            assert!(log_ratio > (r.n_regular as f64).ln(), "ln b − ln q̄ = {log_ratio}");
        }
        for (name, reports) in
            [("default", &default), ("truncated", &lucky_dual_trials(Rule::Truncated, approach, 1000))]
        {
            let worst = reports.iter().filter_map(|r| r.weights.heaviest_dual).map(|h| h.weight).fold(0.0, f64::max);
            let worst_any = reports.iter().map(|r| r.weights.max_weight).fold(0.0, f64::max);
            println!("{approach:?}: {name} weighting, heaviest dual sample {worst:.3}, heaviest sample {worst_any:.3}");
            assert!(worst < 0.1 && worst_any < 0.5, "{approach:?}, {name}: {worst}, {worst_any}");
        }
    }
}

/// Tracks for 10 steps, then feeds `bad` readings displaced by `offset` (the truth does not move with them when
/// `kidnap` is false; with `kidnap` the truth jumps by `offset` and stays), then `after` good readings. Returns the
/// error of the heaviest cluster's mean after each step from the first bad reading on, and the reports.
fn displaced_readings(
    rule: Rule,
    approach: DualApproach,
    offset: [f64; 2],
    kidnap: bool,
    run: u64,
) -> (Vec<f64>, Vec<StepReport>) {
    let toy = Toy::new([0.05, 0.05, 0.02], [0.1, 0.1, 0.05]);
    let ctx = StepContext::new(&toy.motion, &toy.sensor, &toy.uniform, arena()).with_dual(&toy.dual);
    let mut filter =
        ParticleFilter::with_rng(mixture(rule, approach, 1000).validate().unwrap(), seeded_for(SEED, 3, run));
    let mut world = seeded_for(SEED, 2, run);
    let mut truth = Pose2::new(2.0, 2.0, 0.5);
    filter.init_gaussian(truth, 0.1, 0.05).unwrap();
    let u = [0.1, 0.05, 0.01];
    let mut estimator = Estimator::default();
    let (mut errors, mut reports) = (Vec::new(), Vec::new());
    for step in 0..14 {
        truth = Pose2::new(truth.x + u[0], truth.y + u[1], truth.theta + u[2]);
        if kidnap && step == 10 {
            truth = Pose2::new(truth.x + offset[0], truth.y + offset[1], truth.theta);
        }
        let mut o = toy.sensor.simulate(&truth, &mut world);
        if !kidnap && step == 10 {
            o[0] += offset[0];
            o[1] += offset[1];
        }
        let r = filter.step(&ctx, &u, &o).unwrap();
        check_diagnostics(&filter, &r);
        if step >= 10 {
            errors.push(estimator.estimate(filter.particles()).unwrap().cluster_mean.distance(&truth));
            reports.push(r);
        }
    }
    (errors, reports)
}

// Approach 1 is left out: its prior factor p(x′ | x, a), with x the slot's own particle, has no floor, so its dual
// samples far from the belief weigh nothing under either rule (and cannot follow a kidnapping either).
#[test]
fn an_outlier_reading_takes_over_only_with_the_articles_weighting() {
    for approach in [DualApproach::Three, DualApproach::Two] {
        for run in 0..3 {
            let (article, ar) = displaced_readings(Rule::Article, approach, [2.0, -1.0], false, run);
            let (default, dr) = displaced_readings(Rule::Default, approach, [2.0, -1.0], false, run);
            println!("{approach:?} run {run}: errors article {article:.2?}, default {default:.2?}");
            // The article's weighting: the dual samples at the outlier carry the posterior, the estimate jumps.
            assert!(ar[0].weights.dual_weight > 0.99 && article[0] > 1.5, "{approach:?}: {:?}", ar[0].weights);
            // The default: the floor-supported weight would have been the whole posterior and is capped at the
            // dual samples' share; the estimate stays with the belief.
            let share = dr[0].n_dual as f64 / dr[0].n_particles as f64;
            assert!(dr[0].weights.floor_weight_joint > 0.99, "{:?}", dr[0].weights);
            assert!(dr[0].weights.dual_weight <= share + 1e-9, "{:?}", dr[0].weights);
            assert!(default.iter().all(|&e| e < 0.5), "{approach:?}: {default:?}");
        }
    }
}

#[test]
fn a_kidnapping_is_followed_within_two_steps_with_the_default_weighting() {
    for approach in [DualApproach::Three, DualApproach::Two] {
        for run in 0..3 {
            let (default, _) = displaced_readings(Rule::Default, approach, [2.0, -1.0], true, run);
            println!("{approach:?} run {run}: errors after the kidnapping {default:.2?}");
            // The dual samples' descendants are confirmed by the second reading at the new place.
            assert!(default[1..].iter().all(|&e| e < 0.3), "{approach:?}: {default:?}");
        }
    }
}

#[test]
fn the_balance_heuristic_needs_a_resampled_set_with_approaches_2_and_3() {
    // A weak sensor keeps the effective sample size high, so selective resampling skips some steps.
    let toy = Toy::new([0.05, 0.05, 0.02], [0.5, 0.5, 0.2]);
    let ctx = StepContext::new(&toy.motion, &toy.sensor, &toy.uniform, arena()).with_dual(&toy.dual);
    for approach in [DualApproach::One, DualApproach::Two, DualApproach::Three] {
        let params = FilterParams { resample_threshold: 0.7, ..mixture(Rule::Default, approach, 1000) };
        let mut filter = ParticleFilter::with_rng(params.validate().unwrap(), seeded_for(SEED, 4, 0));
        let mut world = seeded_for(SEED, 5, 0);
        let mut truth = Pose2::new(4.0, 4.0, 0.0);
        filter.init_gaussian(truth, 0.3, 0.1).unwrap();
        let (mut kept, mut resampled) = (0, 0);
        for _ in 0..20 {
            truth = Pose2::new(truth.x + 0.1, truth.y, truth.theta);
            let o = toy.sensor.simulate(&truth, &mut world);
            let r = filter.step(&ctx, &[0.1, 0.0, 0.0], &o).unwrap();
            let expected = if r.resampled || approach == DualApproach::One {
                UsedWeighting::Balance
            } else {
                UsedWeighting::PerSample
            };
            assert_eq!(r.weighting, Some(expected), "{approach:?}, resampled: {}", r.resampled);
            if r.resampled { resampled += 1 } else { kept += 1 }
        }
        assert!(kept > 0 && resampled > 0, "{approach:?}: {kept} kept, {resampled} resampled");
    }
}
