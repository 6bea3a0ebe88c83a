//! Filter benchmarks with the toy models: a full MCL and Mixture-MCL update at m = 10², 10³, 10⁴, 10⁵, 10⁶ on 1 and
//! 2 threads, with the toy sensor (the filter's own overhead) and with a sensor that costs about as much as a 60-beam
//! likelihood field; resampling alone at m = 10⁵. Before the measurements it prints the share of an update spent
//! building belief trees and in prediction and correction, from the step reports.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use mcl_filter::toy::{ToyDual, ToyMotion, ToySensor};
use mcl_filter::{
    Algorithm, FilterParams, ParticleFilter, ParticleSet, Poses, ResampleMethod, SensorModel, StepContext, UniformBox,
    resample, seeded,
};
use mcl_geometry::Pose2;
use mcl_geometry::PoseBox;
use std::hint::black_box;

/// The toy sensor evaluated `beams` times per pose (the sum divided back), to cost like a real beam model.
struct Beams {
    toy: ToySensor,
    beams: usize,
}

impl SensorModel for Beams {
    type Reading = [f64; 3];
    type Prepared = [f64; 3];
    fn prepare(&self, o: &[f64; 3]) -> [f64; 3] {
        *o
    }
    fn log_likelihoods(&self, o: &[f64; 3], poses: Poses<'_>, out: &mut [f64]) {
        out.fill(0.0);
        let mut one = [0.0f64; mcl_filter::CHUNK];
        for b in 0..self.beams {
            let shifted = [o[0] + 1e-3 * b as f64, o[1], o[2]];
            self.toy.log_likelihoods(&shifted, poses, &mut one[..out.len()]);
            for (acc, l) in out.iter_mut().zip(&one) {
                *acc += l;
            }
        }
        let inv = 1.0 / self.beams as f64;
        out.iter_mut().for_each(|l| *l *= inv);
    }
}

struct Setup {
    motion: ToyMotion,
    sensor: ToySensor,
    beams: Beams,
    dual: ToyDual,
    uniform: UniformBox,
    root: PoseBox,
    readings: Vec<[f64; 3]>,
}

fn setup() -> Setup {
    let r = [0.2, 0.2, 0.05];
    let sensor = ToySensor::new(r).unwrap();
    let mut rng = seeded(1);
    let truth = Pose2::new(5.0, 5.0, 0.3);
    let readings = (0..64).map(|_| sensor.simulate(&truth, &mut rng)).collect();
    let root = PoseBox::planar(0.0, 10.0, 0.0, 10.0);
    Setup {
        motion: ToyMotion::new([0.05, 0.05, 0.02]).unwrap(),
        sensor,
        beams: Beams { toy: sensor, beams: 60 },
        dual: ToyDual::new(r).unwrap(),
        uniform: UniformBox::new(root).unwrap(),
        root,
        readings,
    }
}

fn filter(algorithm: Algorithm, m: usize) -> ParticleFilter {
    let params = FilterParams { algorithm, particles: m, ..Default::default() };
    let mut f = ParticleFilter::new(params.validate().unwrap(), 2);
    f.init_gaussian(Pose2::new(5.0, 5.0, 0.3), 0.3, 0.1).unwrap();
    f
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap()
}

/// Mean timing shares over 200 updates, printed as a table.
fn shares(_c: &mut Criterion) {
    let s = setup();
    println!("\nalgorithm sensor threads m: update_us tree_share predict_us correct_us (mean of 200 updates)");
    for threads in [1, 2] {
        let pool = pool(threads);
        for (sensor_name, beams) in [("toy", false), ("60-beam", true)] {
            for m in [1000usize, 10_000, 100_000] {
                for algorithm in [Algorithm::Mcl, Algorithm::Mixture, Algorithm::Mixture2] {
                    let mut f = filter(algorithm, m);
                    let (mut total, mut tree, mut predict, mut correct) = (0.0, 0.0, 0.0, 0.0);
                    let n = if m == 100_000 { 40 } else { 200 };
                    pool.install(|| {
                        for i in 0..n {
                            let o = &s.readings[i % s.readings.len()];
                            let r = if beams {
                                let ctx = StepContext::new(&s.motion, &s.beams, &s.uniform, s.root).with_dual(&s.dual);
                                f.step(&ctx, &[0.0; 3], o).unwrap()
                            } else {
                                let ctx = StepContext::new(&s.motion, &s.sensor, &s.uniform, s.root).with_dual(&s.dual);
                                f.step(&ctx, &[0.0; 3], o).unwrap()
                            };
                            total += r.timing.total_us;
                            tree += r.timing.tree_us;
                            predict += r.timing.predict_us;
                            correct += r.timing.correct_us;
                        }
                    });
                    let k = n as f64;
                    println!(
                        "{algorithm:9} {sensor_name:7} {threads} {m:6}: {:10.1} {:6.1}% {:10.1} {:10.1}",
                        total / k,
                        100.0 * tree / total,
                        predict / k,
                        correct / k
                    );
                }
            }
        }
    }
}

fn updates(c: &mut Criterion) {
    let s = setup();
    for (sensor_name, beams) in [("toy", false), ("60-beam", true)] {
        let mut group = c.benchmark_group(format!("update/{sensor_name}"));
        group.sample_size(10);
        for threads in [1, 2] {
            let pool = pool(threads);
            for m in [100usize, 1000, 10_000, 100_000, 1_000_000] {
                group.throughput(Throughput::Elements(m as u64));
                for algorithm in [Algorithm::Mcl, Algorithm::Mixture] {
                    let mut f = filter(algorithm, m);
                    let mut i = 0usize;
                    group.bench_with_input(BenchmarkId::new(format!("{algorithm}/{threads}t"), m), &m, |b, _| {
                        pool.install(|| {
                            b.iter(|| {
                                i += 1;
                                let o = &s.readings[i % s.readings.len()];
                                if beams {
                                    let ctx =
                                        StepContext::new(&s.motion, &s.beams, &s.uniform, s.root).with_dual(&s.dual);
                                    black_box(f.step(&ctx, &[0.0; 3], o).unwrap())
                                } else {
                                    let ctx =
                                        StepContext::new(&s.motion, &s.sensor, &s.uniform, s.root).with_dual(&s.dual);
                                    black_box(f.step(&ctx, &[0.0; 3], o).unwrap())
                                }
                            })
                        })
                    });
                }
            }
        }
        group.finish();
    }
}

/// Resampling a set of `m` particles, for the sizes users run (10³) and large ones (10⁵), called from outside the
/// thread pool as a program that resamples its own set would.
fn resampling(c: &mut Criterion) {
    let mut group = c.benchmark_group("resample");
    for m in [1000usize, 100_000] {
        let mut rng = seeded(3);
        let mut set = ParticleSet::with_len(m);
        let weights: Vec<f64> = (0..m).map(|i| -0.5 * ((i % 977) as f64 / 100.0).powi(2)).collect();
        let mut counts = Vec::new();
        group.throughput(Throughput::Elements(m as u64));
        for method in ResampleMethod::ALL {
            group.bench_function(BenchmarkId::new(method.name(), m), |b| {
                b.iter(|| {
                    set.log_weights_mut().copy_from_slice(&weights);
                    resample(&mut set, method, m, &mut rng, &mut counts).unwrap();
                    black_box(set.len())
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, shares, updates, resampling);
criterion_main!(benches);
