//! Correctness against an exact posterior: on the linear-Gaussian toy system the Kalman filter gives the posterior
//! exactly, and every filter's weighted mean and variance must approach it as the particle count m grows.
//!
//! Errors are normalised by the exact posterior (`(m̂ − μ)/σ` for the mean, `(v̂ − σ²)/σ²` for the variance) and
//! their root mean square is taken over the three components, 5 steps and several runs. A consistent importance
//! sampler has Monte Carlo errors `≈ c/√m`, where `c² = m / ESS` measures its inefficiency (times the growth of the
//! error over the steps); the tolerance is `c/√m` with `c` set to twice the value measured with other seeds, so
//! the checks are sensitive to any bias that does not shrink with m. The sensor is informative (R = Q/9), so a dual
//! weight that forgets the prior factor biases the posterior visibly: that check must fail.
//!
//! Dual MCL alone with approaches 2 and 3 relies on belief trees; with R ≪ Q the tree cannot resolve the
//! predictive density at the scale of the likelihood (approach 2) and backward samples land in the prior's tails
//! (approach 3, whose set degenerates), so those two, and the balance-heuristic weighting that evaluates the
//! predictive tree at every sample, are checked with R = Q, where trees resolve the densities.

mod common;
use common::*;
use mcl_filter::toy::ToyDual;
use mcl_filter::{Algorithm, DualApproach, DualShare, DualWeighting};

/// The particle counts and runs per count.
const SIZES: &[(usize, u64)] = &[(100, 16), (1000, 8), (10_000, 4), (100_000, 2)];
/// Belief trees resolve the densities only from about a thousand samples on.
const TREE_SIZES: &[(usize, u64)] = &[(1000, 8), (10_000, 4), (100_000, 2)];
const STEPS: usize = 5;
const SEED: u64 = 20_260_101;

struct Case {
    name: &'static str,
    algorithm: Algorithm,
    approach: Option<DualApproach>,
    weighting: DualWeighting,
    share: DualShare,
    /// Efficiency constants of the mean and variance errors.
    c_mean: f64,
    c_var: f64,
}

fn case(name: &'static str, algorithm: Algorithm, approach: Option<DualApproach>, c_mean: f64, c_var: f64) -> Case {
    Case { name, algorithm, approach, weighting: DualWeighting::default(), share: DualShare::default(), c_mean, c_var }
}

/// Runs one case at every size; returns the errors per size.
fn run<M: mcl_filter::MotionDensity<Action = [f64; 3]> + mcl_filter::BackwardMotion>(
    c: &Case,
    motion: &M,
    toy: &Toy,
    sizes: &[(usize, u64)],
) -> Vec<(usize, Errors)> {
    sizes
        .iter()
        .map(|&(m, runs)| {
            let mut p = params(c.algorithm, c.approach, m);
            p.dual_weighting = c.weighting;
            p.dual_share = c.share;
            (m, compare(&p, motion, toy, STEPS, runs, SEED))
        })
        .collect()
}

/// The check: at every m the errors are within `c/√m`, and from the smallest m to the largest they shrink at
/// least a third as fast as `1/√m`.
fn within_tolerance(c: &Case, errors: &[(usize, Errors)]) -> Result<(), String> {
    for (m, e) in errors {
        let scale = (*m as f64).sqrt();
        if e.rms_mean() > c.c_mean / scale || e.rms_var() > c.c_var / scale {
            return Err(format!(
                "{} at m = {m}: rms mean error {:.4} (tolerance {:.4}), rms variance error {:.4} (tolerance {:.4})",
                c.name,
                e.rms_mean(),
                c.c_mean / scale,
                e.rms_var(),
                c.c_var / scale
            ));
        }
    }
    let ((m0, first), (m1, last)) = (errors[0], errors[errors.len() - 1]);
    if last.rms_mean() > 3.0 * first.rms_mean() * (m0 as f64 / m1 as f64).sqrt() {
        return Err(format!("{}: error did not shrink: {:.4} -> {:.4}", c.name, first.rms_mean(), last.rms_mean()));
    }
    Ok(())
}

fn check_all(cases: &[Case], toy: &Toy, sizes: &[(usize, u64)]) {
    let mut failures = Vec::new();
    for c in cases {
        let errors = run(c, &toy.motion, toy, sizes);
        for (m, e) in &errors {
            println!("{:24} m={m:6} mean {:.4} var {:.4} min ess {:.1}", c.name, e.rms_mean(), e.rms_var(), e.min_ess);
        }
        if let Err(msg) = within_tolerance(c, &errors) {
            failures.push(msg);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn mcl_and_mixture_mcl_approach_the_kalman_posterior() {
    let toy = Toy::new(Q, R);
    let mut cases = vec![
        case("mcl", Algorithm::Mcl, None, 20.0, 30.0),
        case("mixture (approach 1)", Algorithm::Mixture, Some(DualApproach::One), 20.0, 30.0),
        case("mixture2 (approach 2)", Algorithm::Mixture2, None, 20.0, 30.0),
        case("mixture (approach 3)", Algorithm::Mixture, None, 20.0, 30.0),
        case("dual1", Algorithm::Dual1, None, 4.0, 6.0),
    ];
    // The toy sensor has π(o) = 1, so the article's constant factor with c = 1 is exact too.
    cases.push(Case {
        weighting: DualWeighting::Constant { log_c: 0.0 },
        ..case("mixture, constant c = 1", Algorithm::Mixture, None, 20.0, 30.0)
    });
    // The article's weighting: per-sample dual weights, every sample normalised together.
    for (name, algorithm, approach) in [
        ("mixture (approach 1), per-sample joint", Algorithm::Mixture, Some(DualApproach::One)),
        ("mixture2 (approach 2), per-sample joint", Algorithm::Mixture2, None),
        ("mixture (approach 3), per-sample joint", Algorithm::Mixture, None),
    ] {
        cases.push(article(case(name, algorithm, approach, 20.0, 30.0)));
    }
    check_all(&cases, &toy, SIZES);
}

/// A case with the article's weighting: per-sample dual weights, joint normalisation.
fn article(c: Case) -> Case {
    Case { weighting: DualWeighting::PerSample, share: DualShare::Joint, ..c }
}

#[test]
fn mixture_mcl_with_a_broad_dual_sampler_approaches_the_kalman_posterior() {
    // An approximate sampler three times broader than the likelihood, which knows its density: the dual weights
    // stay exact importance weights with either weighting.
    let mut toy = Toy::new(Q, R);
    toy.dual = ToyDual::new(R.map(|r| 3.0 * r)).unwrap();
    let cases = [
        case("mixture (approach 3), broad", Algorithm::Mixture, None, 20.0, 30.0),
        case("mixture2 (approach 2), broad", Algorithm::Mixture2, None, 20.0, 30.0),
        article(case("mixture (approach 3), broad, article", Algorithm::Mixture, None, 20.0, 30.0)),
        article(case("mixture2 (approach 2), broad, article", Algorithm::Mixture2, None, 20.0, 30.0)),
    ];
    check_all(&cases, &toy, SIZES);
}

#[test]
fn dual_mcl_with_belief_trees_approaches_the_kalman_posterior() {
    let toy = Toy::new(R, R);
    let cases = [
        case("dual2", Algorithm::Dual2, None, 25.0, 30.0),
        case("dual (approach 3)", Algorithm::Dual, None, 25.0, 30.0),
        // Beyond the article: the balance heuristic weights every sample through the predictive tree, so it is
        // checked where the tree resolves the likelihood's scale.
        Case {
            weighting: DualWeighting::Balance,
            share: DualShare::Joint,
            ..case("mixture2, balance heuristic", Algorithm::Mixture2, None, 25.0, 30.0)
        },
    ];
    check_all(&cases, &toy, TREE_SIZES);
}

#[test]
fn a_dual_weight_without_its_prior_factor_fails_the_check() {
    let toy = Toy::new(Q, R);
    let c = case("dual1 with p(x'|x,a) dropped", Algorithm::Dual1, None, 4.0, 6.0);
    let wrong = run(&c, &ForgetfulMotion(toy.motion), &toy, SIZES);
    for (m, e) in &wrong {
        println!("{:24} m={m:6} mean {:.4} var {:.4}", c.name, e.rms_mean(), e.rms_var());
    }
    let err = within_tolerance(&c, &wrong).expect_err("a wrong dual weighting must not pass the posterior check");
    println!("{err}");
    // The bias does not shrink with m: at the largest m the error is still several tolerances.
    let (m, last) = wrong[wrong.len() - 1];
    assert!(last.rms_mean() > 3.0 * c.c_mean / (m as f64).sqrt(), "{}", last.rms_mean());
}
