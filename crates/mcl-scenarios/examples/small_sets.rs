//! Per-step diagnostics of Mixture-MCL (and MCL) in the landmark scenario at small and large sample sets: where
//! the error of the weighted mean comes from.
//!
//! ```text
//! cargo run --release -p mcl-scenarios --example small_sets -- [noise] [runs] [algorithm] [m ...] [KEY=VALUE ...]
//! ```
//!
//! Defaults: noise 0.01, 200 runs, `mixture`, m = 50 and 1000. `KEY=VALUE` sets a filter parameter as `mcl
//! experiment --filter` does for the fields used here (`dual_weighting=truncated|balance|per-sample`,
//! `min_leaf_count=N`, `mixing_ratio=F`). For each m and each of steps 10, 25, 50 and 100 it prints, over the runs:
//! the mean and median error of the weighted mean of all particles (what the noise-sweep experiment scores), the
//! median error of the weighted mean of the regular samples alone, the dual samples' mean share of the weight, the
//! share of runs with a particle within 0.5 m and 30° of the truth, the share of runs whose heaviest particle is
//! there, the median effective sample size, the share of dual samples drawn there (at that step, and over all steps
//! so far) and the share of runs that had one there so far. Worlds are seeded by (2, run), apart from the experiments' seeds.

use mcl_filter::{Algorithm, DualWeighting, FilterParams, ParticleSet, seeded_for, wrap_angle};
use mcl_geometry::Pose2;
use mcl_scenarios::landmark::{LandmarkConfig, mean_position};

const STEPS: [usize; 4] = [10, 25, 50, 100];

#[derive(Default, Clone)]
struct Sample {
    error_cm: f64,
    regular_error_cm: f64,
    dual_share: f64,
    covered: bool,
    heaviest_near: bool,
    ess: f64,
    /// Dual samples near the truth at this step, and in all steps so far.
    dual_hits: usize,
    hits_so_far: usize,
    duals_so_far: usize,
}

fn near(p: &Pose2, truth: &Pose2) -> bool {
    p.position().distance(truth.position()) < 0.5 && wrap_angle(p.theta - truth.theta).abs() < 30f64.to_radians()
}

/// The weighted mean position of the first `n` particles.
fn mean_of(set: &ParticleSet, n: usize) -> Option<mcl_geometry::Point2> {
    let mut first = ParticleSet::from_poses(&(0..n).map(|i| set.pose(i)).collect::<Vec<_>>());
    first.log_weights_mut().copy_from_slice(&set.log_weights()[..n]);
    mean_position(&first)
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (settings, plain): (Vec<&String>, Vec<&String>) = args.iter().partition(|a| a.contains('='));
    let noise: f64 = plain.first().map_or(Ok(0.01), |s| s.parse())?;
    let runs: u64 = plain.get(1).map_or(Ok(200), |s| s.parse())?;
    let algorithm: Algorithm = plain.get(2).map_or(Ok(Algorithm::Mixture), |s| s.parse())?;
    let ms: Vec<usize> =
        if plain.len() > 3 { plain[3..].iter().map(|s| s.parse()).collect::<Result<_, _>>()? } else { vec![50, 1000] };
    let mut base = FilterParams { algorithm, ..Default::default() };
    for s in settings {
        let (k, v) = s.split_once('=').ok_or("KEY=VALUE")?;
        match k {
            "dual_weighting" => {
                base.dual_weighting = match v {
                    "truncated" => DualWeighting::Truncated,
                    "balance" => DualWeighting::Balance,
                    "per-sample" => DualWeighting::PerSample,
                    _ => return Err(format!("dual_weighting {v}").into()),
                }
            }
            "min_leaf_count" => base.tree.min_leaf_count = v.parse()?,
            "mixing_ratio" => base.mixing_ratio = v.parse()?,
            _ => return Err(format!("unknown key {k}").into()),
        }
    }
    let cfg = LandmarkConfig { noise, ..Default::default() };
    println!("landmark scenario, noise {noise}, {runs} runs, {}", algorithm.name());
    for m in ms {
        let params = FilterParams { particles: m, ..base.clone() };
        let mut samples: Vec<Vec<Sample>> = vec![Vec::new(); STEPS.len()];
        let mut hit_weights: Vec<f64> = Vec::new();
        for r in 0..runs {
            let world = cfg.simulate(&mut seeded_for(2, 0x776f726c64, r))?;
            let (mut hits, mut duals) = (0usize, 0usize);
            cfg.run_filter_reported(&params, &world, seeded_for(2, 0x66696c746572, r), &mut |t, set, report, mean| {
                let truth = world.truth[t];
                let n_reg = set.len() - report.n_dual - report.n_random;
                let lw = set.log_weights();
                let hit: Vec<usize> = (n_reg..set.len()).filter(|&i| near(&set.pose(i), &truth)).collect();
                // The hit's share of the normalised weight (the set's log weights are normalised after a step).
                hit_weights.extend(hit.iter().map(|&i| lw[i].exp() * set.len() as f64));
                let dual_hits = hit.len();
                hits += dual_hits;
                duals += report.n_dual;
                if let Some(k) = STEPS.iter().position(|&s| s == t) {
                    let regular = mean_of(set, n_reg).unwrap_or(mean);
                    let heaviest = (0..set.len()).max_by(|&a, &b| lw[a].total_cmp(&lw[b])).unwrap_or(0);
                    samples[k].push(Sample {
                        error_cm: 100.0 * mean.distance(truth.position()),
                        regular_error_cm: 100.0 * regular.distance(truth.position()),
                        dual_share: report.weights.dual_weight,
                        covered: (0..set.len()).any(|i| near(&set.pose(i), &truth)),
                        heaviest_near: near(&set.pose(heaviest), &truth),
                        ess: report.ess,
                        dual_hits,
                        hits_so_far: hits,
                        duals_so_far: duals,
                    });
                }
                Ok(())
            })?;
        }
        println!("\nm = {m}");
        println!(
            "| step | mean error [cm] | median error [cm] | median error, regular samples only [cm] | dual weight share \
             | a particle near the truth | heaviest particle near the truth | median ESS | dual samples near the \
             truth, this step / so far | runs with a dual sample near the truth so far |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|");
        let nh = hit_weights.len().max(1) as f64;
        let median_hit = if hit_weights.is_empty() { f64::NAN } else { quantile(&mut hit_weights, 0.5) };
        let above = |x: f64| hit_weights.iter().filter(|&&w| w > x).count() as f64 / nh;
        println!(
            "dual samples near the truth: {}; their weight × m: median {:.3}, > 1 in {:.2}, > 5 in {:.2}",
            hit_weights.len(),
            median_hit,
            above(1.0),
            above(5.0)
        );
        for (k, step) in STEPS.iter().enumerate() {
            let s = &samples[k];
            let n = s.len() as f64;
            let mut e: Vec<f64> = s.iter().map(|x| x.error_cm).collect();
            let mean = e.iter().sum::<f64>() / n;
            let median = quantile(&mut e, 0.5);
            let mut re: Vec<f64> = s.iter().map(|x| x.regular_error_cm).collect();
            let mut ess: Vec<f64> = s.iter().map(|x| x.ess).collect();
            let (hits, duals) = s.iter().fold((0, 0), |(h, d), x| (h + x.hits_so_far, d + x.duals_so_far));
            let step_hits = s.iter().map(|x| x.dual_hits).sum::<usize>() as f64;
            println!(
                "| {step} | {mean:.1} | {median:.1} | {:.1} | {:.3} | {:.2} | {:.2} | {:.1} | {:.2}% / {:.2}% | {:.2} |",
                quantile(&mut re, 0.5),
                s.iter().map(|x| x.dual_share).sum::<f64>() / n,
                s.iter().filter(|x| x.covered).count() as f64 / n,
                s.iter().filter(|x| x.heaviest_near).count() as f64 / n,
                quantile(&mut ess, 0.5),
                100.0 * step_hits / (n * params.particles as f64 * params.mixing_ratio),
                100.0 * hits as f64 / duals.max(1) as f64,
                s.iter().filter(|x| x.hits_so_far > 0).count() as f64 / n,
            );
        }
    }
    Ok(())
}
