//! Replays one tracking run of `mcl experiment noisy-odometry` and prints the filter updates around its first
//! error above 1 m, to see what took the estimate away.
//!
//! ```text
//! cargo run --release -p mcl-sim --example excursion -- [dataset] [algorithm] [run] [seed]
//! ```
//!
//! Defaults: `csail-dense mixture 5 1` (run 5 of the experiment's default seed). The run is the experiment's own:
//! the same simulated odometry, filter seed, parameters and cached dual sampler (trained on first use, as the
//! experiment does; the map is written to `target/experiments/excursion/maps/`). For each update from 8 before the
//! first error above 1 m to 6 after it, it prints the scan, the error, the estimate and the truth, the truth's
//! turn since the previous scan (the simulated odometry follows the truth, so a truth that stands still while the
//! scans turn is an odometry stall), the effective sample size, the dual samples' share of the weight (normalised
//! with the regular samples, and before the floor rule), the part of it owed to the belief's uniform floor, the
//! largest weight and its kind, and the heaviest dual sample's factors `ln b`, `ln p(o | x′)`, `ln q̄(x′)`.

use mcl_filter::Algorithm;
use mcl_geometry::{Pose2, wrap_angle};
use mcl_harness::experiment::Experiment;
use mcl_localizer::localize::UpdateView;
use mcl_sim::experiments::ExperimentArgs;
use mcl_sim::experiments::noisy_odometry::{NoisyOdometry, NoisyPoint};
use mcl_sim::experiments::real_data::RealPoint;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dataset = args.first().map_or("csail-dense", String::as_str).to_string();
    let algorithm: Algorithm = args.get(1).map_or("mixture", String::as_str).parse()?;
    let run: u64 = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(1), |s| s.parse())?;
    let exp_args = ExperimentArgs {
        algorithms: Some(vec![algorithm]),
        seed,
        out: Some("target/experiments/excursion".into()),
        ..Default::default()
    };
    let exp = NoisyOdometry::plan(&exp_args)?;
    let point = NoisyPoint { kidnap: false, real: RealPoint { dataset: dataset.clone(), algorithm, particles: 1000 } };
    let (truth, times) = exp.truth(&dataset).ok_or("unknown dataset")?;
    let mut rows: Vec<(usize, String)> = Vec::new();
    let mut errors: Vec<(usize, f64)> = Vec::new();
    let mut observe = |v: &UpdateView<'_>| {
        let t: Pose2 = truth[v.scan_idx];
        let e = v.estimate.distance(&t);
        errors.push((v.scan_idx, e));
        let turn = v.scan_idx.checked_sub(1).map_or(0.0, |k| wrap_angle(t.theta - truth[k].theta).to_degrees());
        let w = &v.report.weights;
        let dual = w.heaviest_dual.map_or(String::from("-"), |d| {
            format!("{:.1} {:.1} {:.1}", d.log_prior, d.log_likelihood, d.log_proposal.unwrap_or(f64::NAN))
        });
        rows.push((
            v.scan_idx,
            format!(
                "{:>5} {:>7.2} {:>6.2} {:>6.0} ({:6.2}, {:6.2}, {:4.0}) ({:6.2}, {:6.2}, {:4.0}) {:>5.0} {:>7.1} {:>6.3} {:>6.3} {:>6.3} {:>6.3} {:<10} {}",
                v.scan_idx,
                v.timestamp - times[0],
                e,
                wrap_angle(v.estimate.theta - t.theta).to_degrees(),
                v.estimate.x,
                v.estimate.y,
                v.estimate.theta.to_degrees(),
                t.x,
                t.y,
                t.theta.to_degrees(),
                turn,
                v.report.ess,
                w.dual_weight,
                w.dual_weight_joint,
                w.floor_weight_joint,
                w.max_weight,
                format!("{:?}", w.max_weight_kind),
                dual
            ),
        ));
    };
    let record = exp.replay(&point, run, &mut observe)?;
    println!(
        "{dataset}, {}, run {run}, seed {seed}: ATE {:.3} m, largest error {:.2} m, {} updates with a dual-dominated weight",
        algorithm.name(),
        record.ate_rmse_m,
        record.max_error_m,
        record.dual_dominated
    );
    let Some(&(first, _)) = errors.iter().find(|(_, e)| *e > 1.0) else {
        println!("the error never exceeds 1 m");
        return Ok(());
    };
    println!(
        "{:>5} {:>7} {:>6} {:>6} {:^26} {:^26} {:>5} {:>7} {:>6} {:>6} {:>6} {:>6} {:<10} heaviest dual: ln b, ln p, ln q",
        "scan",
        "t [s]",
        "err",
        "dθ [°]",
        "estimate (x, y, θ°)",
        "truth (x, y, θ°)",
        "turn",
        "ESS",
        "dual",
        "joint",
        "floor",
        "max w",
        "max kind"
    );
    for (_, row) in rows.iter().filter(|(k, _)| *k + 8 >= first && *k <= first + 6) {
        println!("{row}");
    }
    Ok(())
}
