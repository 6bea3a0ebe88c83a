//! Per-phase times of a filter update with the toy models, for profiling (`perf record`) and for the thread
//! scaling of each phase: `cargo bench -p mcl-filter --bench phases -- [m] [threads] [updates] [algorithms]`,
//! e.g. `-- 10000 1,2 200 mcl,mixture`. It steps the filters of every thread count in turn (interleaved) and prints
//! the mean of each [`mcl_filter::StepTiming`] field and the 1-thread / n-thread ratio of the update.

use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
use mcl_filter::{Algorithm, FilterParams, ParticleFilter, StepContext, StepTiming, UniformBox, seeded};
use mcl_geometry::Pose2;
use mcl_geometry::PoseBox;

/// Times the pieces of the resampling phase alone on one thread: linearising the weights, systematic counts,
/// applying them in place, resetting the weights.
fn pieces(m: usize, reps: usize) {
    use mcl_filter::pipeline::{Workspace, linearize};
    use mcl_filter::{ParticleSet, ResampleMethod, ResampleScratch, resample_in_place_with};
    use std::time::Instant;
    let mut rng = seeded(3);
    let mut set = ParticleSet::with_len(m);
    let w0: Vec<f64> = (0..m).map(|i| -0.5 * ((i * 7919 % 977) as f64 / 100.0).powi(2)).collect();
    let (mut ws, mut scratch, mut counts) = (Workspace::new(), ResampleScratch::default(), Vec::new());
    let mut t = [0.0f64; 4];
    for _ in 0..reps {
        set.resize(m);
        set.log_weights_mut().copy_from_slice(&w0);
        let t0 = Instant::now();
        linearize(set.log_weights_mut(), &mut ws);
        let t1 = Instant::now();
        ResampleMethod::Systematic.counts_with(set.log_weights(), m, &mut rng, &mut counts, &mut scratch);
        let t2 = Instant::now();
        resample_in_place_with(&mut set, &mut counts, &mut scratch).unwrap();
        let t3 = Instant::now();
        set.set_uniform_weights();
        let t4 = Instant::now();
        for (a, (x, y)) in t.iter_mut().zip([(t0, t1), (t1, t2), (t2, t3), (t3, t4)]) {
            *a += (y - x).as_secs_f64() * 1e6;
        }
    }
    let k = reps as f64;
    println!(
        "m = {m}: linearize {:.1} µs, systematic counts {:.1} µs, apply in place {:.1} µs, uniform weights {:.1} µs",
        t[0] / k,
        t[1] / k,
        t[2] / k,
        t[3] / k
    );
}

/// Times the belief-tree build from the filter's arrays, copying (`rebuild`) against in place
/// (`rebuild_in_place`), on the current rayon pool.
fn trees(m: usize, reps: usize) {
    use mcl_density_tree::{BeliefTree, BeliefTreeConfig};
    use std::time::Instant;
    let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
    let g = mcl_filter::GaussianProposal::new(Pose2::new(5.0, 5.0, 0.3), [0.3, 0.3, 0.1]).unwrap();
    let mut rng = seeded(4);
    let poses: Vec<Pose2> = (0..m).map(|_| mcl_filter::Proposal::sample(&g, &mut rng)).collect();
    let w0: Vec<f64> = (0..m).map(|i| (-0.5 * ((i * 7919 % 977) as f64 / 300.0).powi(2)).exp()).collect();
    let (x0, y0, t0): (Vec<f64>, Vec<f64>, Vec<f64>) = (
        poses.iter().map(|p| p.x).collect(),
        poses.iter().map(|p| p.y).collect(),
        poses.iter().map(|p| p.theta).collect(),
    );
    let mut tree = BeliefTree::new(BeliefTreeConfig::default(), root).unwrap();
    let (mut copy_us, mut inplace_us) = (0.0, 0.0);
    for _ in 0..reps {
        let (mut x, mut y, mut t, mut w) = (x0.clone(), y0.clone(), t0.clone(), w0.clone());
        let a = Instant::now();
        tree.rebuild(&x, &y, &t, &w).unwrap();
        let b = Instant::now();
        tree.rebuild_in_place(&mut x, &mut y, &mut t, &mut w).unwrap();
        let c = Instant::now();
        copy_us += (b - a).as_secs_f64() * 1e6;
        inplace_us += (c - b).as_secs_f64() * 1e6;
    }
    let k = reps as f64;
    println!("m = {m}: tree build copying {:.1} µs, in place {:.1} µs", copy_us / k, inplace_us / k);
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    if args.first().map(String::as_str) == Some("trees") {
        let m = args.get(1).map_or(10_000, |a| a.parse().expect("m"));
        let t = args.get(2).map_or(1, |a| a.parse().expect("threads"));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap();
        pool.install(|| trees(m, 200));
        return;
    }
    if args.first().map(String::as_str) == Some("pieces") {
        let m = args.get(1).map_or(10_000, |a| a.parse().expect("m"));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        pool.install(|| pieces(m, 500));
        return;
    }
    let m: usize = args.first().map_or(10_000, |a| a.parse().expect("m"));
    let threads: Vec<usize> =
        args.get(1).map_or(vec![1, 2], |a| a.split(',').map(|t| t.parse().expect("threads")).collect());
    let updates: usize = args.get(2).map_or(200, |a| a.parse().expect("updates"));
    let algorithms: Vec<Algorithm> = args.get(3).map_or(vec![Algorithm::Mcl, Algorithm::Mixture], |a| {
        a.split(',').map(|s| s.parse().expect("algorithm")).collect()
    });

    let r = [0.2, 0.2, 0.05];
    let motion = ToyMotion::new([0.05, 0.05, 0.02]).unwrap();
    let sensor = ToySensor::new(r).unwrap();
    let dual = ToyDual::new(r).unwrap();
    let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
    let uniform = UniformBox::new(root).unwrap();
    let ctx = StepContext::new(&motion, &sensor, &uniform, root).with_dual(&dual);
    let truth = Pose2::new(5.0, 5.0, 0.3);
    let mut rng = seeded(1);
    let readings: Vec<[f64; 3]> = (0..64).map(|_| sensor.simulate(&truth, &mut rng)).collect();

    let pools: Vec<rayon::ThreadPool> =
        threads.iter().map(|&t| rayon::ThreadPoolBuilder::new().num_threads(t).build().unwrap()).collect();
    let mut filters: Vec<(Algorithm, usize, ParticleFilter, StepTiming)> = Vec::new();
    for &a in &algorithms {
        for k in 0..threads.len() {
            let params = FilterParams { algorithm: a, particles: m, ..Default::default() };
            let mut f = ParticleFilter::new(params.validate().unwrap(), 2);
            f.init_gaussian(truth, 0.3, 0.1).unwrap();
            filters.push((a, k, f, StepTiming::default()));
        }
    }
    for i in 0..updates + 2 {
        for (_, k, f, t) in &mut filters {
            let o = &readings[i % readings.len()];
            let rep = pools[*k].install(|| f.step(&ctx, &[0.0; 3], o).unwrap());
            if i >= 2 {
                t.total_us += rep.timing.total_us;
                t.resample_us += rep.timing.resample_us;
                t.tree_us += rep.timing.tree_us;
                t.predict_us += rep.timing.predict_us;
                t.correct_us += rep.timing.correct_us;
            }
        }
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("m = {m}, {updates} updates, load average {}", load.trim());
    println!("algorithm  threads   update_us  resample_us  tree_us  predict_us  correct_us  bytes/particle  speed-up");
    let k = updates as f64;
    for (a, ti, f, t) in &filters {
        let base = filters.iter().find(|(b, j, _, _)| b == a && *j == 0).map(|x| x.3.total_us).unwrap_or(f64::NAN);
        println!(
            "{:10} {:7} {:11.1} {:12.1} {:8.1} {:11.1} {:11.1} {:15.1} {:9.2}",
            a.name(),
            threads[*ti],
            t.total_us / k,
            t.resample_us / k,
            t.tree_us / k,
            t.predict_us / k,
            t.correct_us / k,
            f.memory_bytes() as f64 / m as f64,
            base / t.total_us
        );
    }
}
