//! The real-data subcommands of `mcl`: `localize`, `evaluate`, `map`, `tree` and `render`. Each takes its flags
//! as a `clap::Args` struct and runs with one function; errors come back as `anyhow` errors naming the file, line
//! or parameter, which `mcl` prints before exiting with a non-zero status.

use anyhow::{Context, Result, anyhow, bail};
use mcl_filter::Algorithm;
use mcl_geometry::{Point2, Pose2};
use mcl_harness::journal::atomic_write;
use mcl_harness::progress::Progress;
use mcl_harness::render::{GifWriter, Renderer, Scene, save_png};
use mcl_localizer::dual::{DualTraining, RealDual};
use mcl_localizer::evaluate::{EvalReport, EvalSettings, evaluate_trajectory};
use mcl_localizer::inputs::{FrameSpec, InitSpec, LogFormat, check_output, read_map, read_reference};
use mcl_localizer::laser::ScanConversion;
use mcl_localizer::limits::{self, Limit};
use mcl_localizer::localize::{Init, Localizer, Observers, RunOptions, UpdateView};
use mcl_localizer::mapping::{MappingConfig, build_map};
use mcl_localizer::params::{DualSamplerKind, LocalizationParams, ParamsFile};
use mcl_logs::{RpeDelta, Trajectory, read_relations_file};
use mcl_sensors::ScanGeometry;
use std::path::{Path, PathBuf};

/// Prints a line to standard output like `println!`, but a closed pipe (`mcl ... | head`) is not an error.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

fn parse_algorithm(s: &str) -> Result<Algorithm, String> {
    s.parse::<Algorithm>().map_err(|e| e.to_string())
}

fn parse_format(s: &str) -> Result<LogFormat, String> {
    s.parse()
}

/// Flags of `mcl localize`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Run a localisation filter over a recorded robot log and a map",
    long_about = "Run a localisation filter over a recorded robot log (CARMEN, CMU, or a ROS 1 or ROS 2 bag) and a \
                  map (ROS map_server YAML, or a CMU .dat map), and write the estimated trajectory (TUM for a .tum \
                  name, else one line per scan: timestamp x y theta n_particles ess and the covariance). A nav2 \
                  parameter file runs as nav2 runs it (docs/nav2.md); runs that should not be trusted say so on \
                  stderr.\n\n\
                  Example (a bag, with nav2's parameter file):\n  \
                  mcl localize --bag run.mcap --map map.yaml --params nav2_params.yaml --init known:1.0,2.0,0.5 \\\n    \
                  --out run.tum\n\n\
                  Example (tracking on MIT CSAIL from the first reference pose):\n  \
                  mcl localize --log mit-csail.clf --map csail.yaml \\\n    \
                  --init first-reference:mit-csail-406scans-raw-vs-corrected.txt \\\n    \
                  --reference-frame map-alignment:ALIGNMENT_derived.txt:csail --out csail.traj\n\n\
                  The filter is updated only after the robot moved update_min_d metres or turned update_min_a \
                  radians (nav2_amcl's rule; set both to 0 to update at every scan)."
)]
pub struct LocalizeArgs {
    /// The log: CARMEN (.clf, .log, optionally .gz), CMU (O/L records) or a ROS bag (ROS 1 .bag, rosbag2 .mcap,
    /// .db3 or its folder; --scan-topic, --odom-topic); the format is sniffed
    #[arg(long, visible_alias = "bag")]
    pub log: PathBuf,
    #[command(flatten)]
    pub(crate) bag: BagTopics,
    /// The map: ROS map_server YAML (with its PGM/PNG), or a CMU map (.dat, .dat.gz)
    #[arg(long)]
    pub map: PathBuf,
    /// Parameter file (YAML, nav2_amcl names, flat or nested `amcl: ros__parameters:`); see docs/parameters.md
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Algorithm (mcl, dual, dual1, dual2, mixture, mixture2, mcl-random, augmented, sensor-resetting, kld);
    /// replaces the parameter file's
    #[arg(long, value_parser = parse_algorithm)]
    pub algorithm: Option<Algorithm>,
    /// Number of particles; replaces the parameter file's
    #[arg(long)]
    pub particles: Option<usize>,
    /// Start: known:X,Y,THETA (metres, radians, map frame), uniform (global localisation), or
    /// first-reference:FILE (the earliest pose of a reference trajectory, mapped by --reference-frame; the replay
    /// starts at that pose's time) [default: the parameter file's initial_pose, else uniform]
    #[arg(long)]
    pub init: Option<InitSpec>,
    /// Frame of the reference used by --init first-reference: none, transform:PHI_DEG,TX,TY (maps the reference
    /// into the map frame) or map-alignment:FILE:NAME (a line of ALIGNMENT_derived.txt)
    #[arg(long, default_value = "none")]
    pub reference_frame: FrameSpec,
    /// Write the estimated trajectory here: TUM (timestamp tx ty tz qx qy qz qw, for evo) when the name ends in .tum,
    /// else timestamp x y theta n_particles ess and the covariance [default: print a summary only]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write PNG snapshots of map, particles, scan and estimate into this folder
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Write an animated GIF of the run
    #[arg(long)]
    pub gif: Option<PathBuf>,
    /// Draw every N-th filter update [default: about 100 pictures per run]
    #[arg(long)]
    pub render_every: Option<usize>,
    /// Larger side of the pictures, pixels
    #[arg(long, default_value_t = 800)]
    pub render_size: u32,
    /// Learned dual sampler file (from `mcl tree`) for dual, mixture and sensor-resetting; without it one is
    /// trained for the map and the log's laser (dual_sampler, dual_features, dual_training_scans and dual_beams of
    /// the parameters; by default the neighbour sampler on quantile features)
    #[arg(long)]
    pub tree: Option<PathBuf>,
    /// Seed of the filter's random stream [default: the parameter file's random_seed, else 1]
    #[arg(long)]
    pub seed: Option<u64>,
    /// Log format (carmen, cmu or bag), when sniffing is not wanted
    #[arg(long, value_parser = parse_format)]
    pub format: Option<LogFormat>,
    /// Refuse a map YAML with keys map_server does not define [default: warn and ignore them, as map_server does]
    #[arg(long)]
    pub strict: bool,
    /// No progress bar
    #[arg(long)]
    pub quiet: bool,
}

/// Reads a map (unknown keys of a map YAML refused with `strict`, else warnings) and prints its warnings.
fn load_map(path: &Path, strict: bool) -> Result<mcl_localizer::inputs::LoadedMap> {
    let map = if strict { mcl_localizer::inputs::read_map_strict(path)? } else { read_map(path)? };
    for w in &map.warnings {
        eprintln!("{w}");
    }
    Ok(map)
}

/// The topics of a ROS bag given as a log.
#[derive(clap::Args, Debug, Clone)]
pub struct BagTopics {
    /// Laser topic (sensor_msgs/LaserScan) of a ROS bag given as the log
    #[arg(long, default_value = "/scan")]
    pub scan_topic: String,
    /// Odometry topic (nav_msgs/Odometry) of a ROS bag given as the log; without it, odometry comes from /tf
    #[arg(long, default_value = "/odom")]
    pub odom_topic: String,
}

/// Reads a log and prints a warning when its timestamps go back in time.
fn read_log_noting(path: &Path, format: Option<LogFormat>, bag: &BagTopics) -> Result<(mcl_logs::Log, LogFormat)> {
    let (scan_topic, odom_topic) = (bag.scan_topic.clone(), bag.odom_topic.clone());
    let config = mcl_bags::BagConfig { scan_topic, odom_topic, ..mcl_bags::BagConfig::default() };
    let (log, format) = mcl_localizer::inputs::read_log_with(path, format, &config)?;
    for w in
        [mcl_localizer::inputs::time_order_warning(path, &log), mcl_localizer::inputs::no_return_warning(path, &log)]
            .into_iter()
            .flatten()
    {
        eprintln!("{w}");
    }
    Ok((log, format))
}

/// Reads the parameter file (or the defaults) and prints its notes.
fn load_params(path: Option<&Path>, quiet: bool) -> Result<ParamsFile> {
    let file = match path {
        Some(p) => LocalizationParams::read_file(p).map_err(|e| anyhow!("{e}"))?,
        None => ParamsFile::default(),
    };
    if !quiet {
        for n in &file.notes {
            eprintln!("note: {n}");
        }
    }
    Ok(file)
}

/// Runs `mcl localize`.
pub fn localize(args: &LocalizeArgs) -> Result<()> {
    let inputs = [Some(args.log.as_path()), Some(&args.map), args.params.as_deref(), args.tree.as_deref()];
    for out in [args.out.as_deref(), args.gif.as_deref()].into_iter().flatten() {
        check_output(out, &inputs)?;
    }
    let pfile = load_params(args.params.as_deref(), args.quiet)?;
    let mut params = pfile.params.clone();
    if let Some(a) = args.algorithm {
        params.algorithm = Some(a);
    }
    if let Some(m) = args.particles {
        limits::check(Limit::Particles, "--particles", m)?;
        params.particles = m;
        if params.kld_sampling() && args.algorithm.is_none() && !args.quiet {
            eprintln!(
                "note: --particles {m} sets a fixed particle count; KLD-sampling between min_particles and \
                 max_particles needs --algorithm kld"
            );
        }
        // A count given on the command line is a fixed count: nav2's adaptive one is left for `kld`.
        params.nav2_algorithm = false;
    }
    if let Some(n) = pfile.unused_bounds_note(&params).filter(|_| !args.quiet) {
        eprintln!("note: {n}");
    }
    limits::check(Limit::PictureSide, "--render-size", args.render_size as usize)?;
    if args.render_every == Some(0) {
        bail!("--render-every must be at least 1");
    }
    let map = load_map(&args.map, args.strict)?;
    let (log, _) = read_log_noting(&args.log, args.format, &args.bag)?;
    let first_scan = log.scans().next().ok_or_else(|| anyhow!("{}: no scans", args.log.display()))?;
    let max_range = first_scan.max_range;
    let localizer = Localizer::new(&params, &map.grid, max_range).map_err(|e| anyhow!("{}", pfile.locate(e)))?;
    let (init, start_time) = InitSpec::resolve(args.init.as_ref(), &args.reference_frame, params.initial_pose)?;
    if let Init::Known(p) = init
        && let Some(w) = mcl_localizer::inputs::start_pose_warning(&map.grid, p)
    {
        eprintln!("{w}");
    }
    let dual = if localizer.needs_dual() {
        let laser = localizer.conversion().geometry(first_scan);
        let training = DualTraining::of(&params, laser, max_range, 0);
        Some(RealDual::for_run(args.tree.as_deref(), &map.grid, &training, |n| {
            if !args.quiet {
                eprintln!("training a learned dual sampler on {n} synthetic scans (use --tree to reuse one)");
            }
        })?)
    } else {
        None
    };
    let seed = args.seed.or(params.random_seed).unwrap_or(1);
    let options = RunOptions { init, seed, start_time, odometry_errors: None };
    let mut pictures = Pictures::new(args, &map.grid, log.summary.n_laser)?;
    let progress =
        Progress::new("localize", log.summary.n_laser as u64, "scans", args.quiet || log.summary.n_laser <= 50);
    let update = |v: &UpdateView<'_>| pictures.update(v);
    let mut observer = Observers { update, progress: |done: usize, _| progress.set(done as u64) };
    let out = localizer
        .run(&log, dual.as_ref(), &options, &mut observer)
        .with_context(|| format!("replaying {}", args.log.display()))?;
    progress.finish();
    pictures.finish()?;
    if let Some(p) = &args.out {
        let buf = mcl_localizer::inputs::encode_trajectory(p, &out.trajectory)?;
        atomic_write(p, &buf).with_context(|| format!("writing {}", p.display()))?;
    }
    for line in out.summary(&params, &map.grid, &log) {
        say!("{line}");
    }
    if let Some(p) = &args.out {
        say!("trajectory written to {}", p.display());
    }
    for w in out.warnings(&map.grid, &log) {
        eprintln!("{w}");
    }
    Ok(())
}

/// The pictures of a replay (`--render`, `--gif`): every N-th update drawn; the first failure to write one is kept
/// and reported at the end.
struct Pictures<'a> {
    args: &'a LocalizeArgs,
    renderer: Option<Renderer>,
    gif: Option<GifWriter>,
    every: usize,
    updates: usize,
    path: Vec<Point2>,
    particles: Vec<Pose2>,
    /// The first update's time, for the stamps.
    first_time: Option<f64>,
    error: Option<anyhow::Error>,
}

impl<'a> Pictures<'a> {
    fn new(args: &'a LocalizeArgs, map: &mcl_geometry::OccupancyGrid, n_scans: usize) -> Result<Self> {
        let renderer = (args.render.is_some() || args.gif.is_some()).then(|| Renderer::new(map, args.render_size));
        let gif = match &args.gif {
            Some(p) => Some(GifWriter::create(p, 100)?),
            None => None,
        };
        if let Some(dir) = &args.render {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let every = args.render_every.unwrap_or((n_scans / 100).max(1));
        Ok(Self {
            args,
            renderer,
            gif,
            every,
            updates: 0,
            path: Vec::new(),
            particles: Vec::new(),
            first_time: None,
            error: None,
        })
    }

    fn update(&mut self, v: &UpdateView<'_>) {
        self.path.push(v.estimate.position());
        let k = self.updates;
        self.updates += 1;
        let Some(r) = &self.renderer else { return };
        if !k.is_multiple_of(self.every) || self.error.is_some() {
            return;
        }
        self.particles.clear();
        self.particles.extend(v.particles.poses().iter());
        let t0 = *self.first_time.get_or_insert(v.timestamp);
        let ends = v.scan.end_points(&v.estimate);
        let scene = Scene {
            particles: &self.particles,
            scan: Some(&ends),
            estimate: Some(v.estimate),
            path: &self.path,
            stamp: format!("update {k}, scan {}, t = {:.1} s", v.scan_idx, v.timestamp - t0),
            ..Default::default()
        };
        let result = (|| -> Result<()> {
            let img = r.draw(&scene)?;
            if let Some(dir) = &self.args.render {
                save_png(&img, &dir.join(format!("update-{k:05}-scan-{:05}.png", v.scan_idx)))?;
            }
            if let Some(g) = self.gif.as_mut() {
                g.push(&img)?;
            }
            Ok(())
        })();
        if let Err(e) = result {
            self.error = Some(e);
        }
    }

    fn finish(self) -> Result<()> {
        if let Some(e) = self.error {
            return Err(e);
        }
        if let Some(g) = self.gif {
            let frames = g.frames();
            let p = g.finish()?;
            eprintln!("wrote {} ({frames} frames)", p.display());
        }
        Ok(())
    }
}

/// Flags of `mcl evaluate`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Score an estimated trajectory against a reference (ATE, RPE, relations, time within, convergence)",
    long_about = "Score an estimated trajectory (from `mcl localize --out`) against a reference: absolute \
                  trajectory error (position RMSE and maximum, rotation RMSE), relative pose error, the relations \
                  metric of Kümmerle et al. 2009, the share of time within 0.25 m and within 2 m of the reference, \
                  and the time to converge of global localisation. Poses are paired by timestamp.\n\n\
                  The reference may be a join file of the data folder (its corrected poses), a trajectory file, a \
                  TUM file or a corrected CARMEN log.\n\n\
                  Example (CSAIL, estimate in the map frame, reference in the corrected log's frame):\n  \
                  mcl evaluate --estimate csail.traj --reference mit-csail-406scans-raw-vs-corrected.txt \\\n    \
                  --align map-alignment:ALIGNMENT_derived.txt:csail"
)]
pub struct EvaluateArgs {
    /// The estimated trajectory: `mcl localize --out`'s format, TUM (8 columns), a join file or a CARMEN log's poses
    #[arg(long)]
    pub estimate: PathBuf,
    /// The reference trajectory
    #[arg(long)]
    pub reference: PathBuf,
    /// Frames: none (both in one frame), best-fit (least-squares rigid alignment), transform:PHI_DEG,TX,TY (maps
    /// the estimate into the reference's frame) or map-alignment:FILE:NAME (maps the reference from the corrected
    /// log's frame into map NAME's frame)
    #[arg(long, default_value = "none")]
    pub align: FrameSpec,
    /// Relations file (t1 t2 x y z roll pitch yaw) for the metric of Kümmerle et al. 2009
    #[arg(long)]
    pub relations: Option<PathBuf>,
    /// Seconds added to the estimate's timestamps when matching relations
    #[arg(long, default_value_t = 0.0, value_parser = mcl_localizer::inputs::parse_finite)]
    pub relations_time_offset: f64,
    /// Largest time difference when pairing poses, seconds
    #[arg(long, default_value_t = 0.05, value_parser = mcl_localizer::inputs::parse_non_negative)]
    pub tolerance: f64,
    /// Relative pose error over this many seconds (0 to skip)
    #[arg(long, default_value_t = 1.0, value_parser = mcl_localizer::inputs::parse_non_negative)]
    pub rpe_seconds: f64,
    /// Error below which global localisation counts as converged, metres
    #[arg(long, default_value_t = 0.5, value_parser = mcl_localizer::inputs::parse_non_negative)]
    pub converge_threshold: f64,
    /// Also write the report as JSON here
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs `mcl evaluate`.
pub fn evaluate(args: &EvaluateArgs) -> Result<EvalReport> {
    if let Some(json) = &args.json {
        check_output(json, &[Some(&args.estimate), Some(&args.reference), args.relations.as_deref()])?;
    }
    let estimate = read_reference(&args.estimate)?;
    let reference = read_reference(&args.reference)?;
    let relations = match &args.relations {
        Some(p) => Some(read_relations_file(p).map_err(|e| anyhow!("{e}"))?),
        None => None,
    };
    let frames = args.align.frames()?;
    if args.rpe_seconds < 0.0 || !args.rpe_seconds.is_finite() {
        bail!("--rpe-seconds must be >= 0");
    }
    let settings = EvalSettings {
        frames,
        tolerance: args.tolerance,
        rpe: (args.rpe_seconds > 0.0).then_some(RpeDelta::Time(args.rpe_seconds)),
        converge_threshold: args.converge_threshold,
        relations_time_offset: args.relations_time_offset,
        ..EvalSettings::default()
    };
    let report = evaluate_trajectory(&estimate, &reference, relations.as_deref(), &settings)
        .map_err(|e| anyhow!("evaluating {} against {}: {e}", args.estimate.display(), args.reference.display()))?;
    {
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), "{}", report.table());
    }
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(p) = &args.json {
        let json = serde_json::to_vec_pretty(&report)?;
        atomic_write(p, &json).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(report)
}

/// Flags of `mcl map`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Build an occupancy-grid map from a log with correct poses (a SLAM-corrected log)",
    long_about = "Build an occupancy-grid map from a log whose poses are correct (for example a SLAM-corrected \
                  CARMEN log), by log-odds occupancy mapping with an inverse sensor model along each beam \
                  (exact cell traversal), thresholded to free / occupied / unknown, and write it as ROS map_server \
                  YAML + PGM.\n\n\
                  Example:\n  mcl map --log intel-corrected.log.gz --out intel-built.yaml --resolution 0.05"
)]
pub struct MapArgs {
    /// The log with correct poses (CARMEN, CMU or a ROS bag)
    #[arg(long, visible_alias = "bag")]
    pub log: PathBuf,
    #[command(flatten)]
    pub(crate) bag: BagTopics,
    /// The map's YAML file; the PGM is written beside it with the same stem
    #[arg(long)]
    pub out: PathBuf,
    /// Cell size, metres
    #[arg(long, default_value_t = 0.05)]
    pub resolution: f64,
    /// Readings beyond this range only clear free space, metres
    #[arg(long, default_value_t = 30.0)]
    pub max_range: f64,
    /// Log format (carmen, cmu or bag), when sniffing is not wanted
    #[arg(long, value_parser = parse_format)]
    pub format: Option<LogFormat>,
}

/// Runs `mcl map`.
pub fn map(args: &MapArgs) -> Result<()> {
    check_output(&args.out, &[Some(&args.log)])?;
    check_output(&args.out.with_extension("pgm"), &[Some(&args.log)])?;
    let _lock = mcl_harness::lock::OutputLock::acquire(&args.out)?; // the YAML and its PGM are written as a pair
    let (log, _) = read_log_noting(&args.log, args.format, &args.bag)?;
    let config = MappingConfig { resolution: args.resolution, max_range: args.max_range, ..MappingConfig::default() };
    let (grid, report) = build_map(&log, &config)?;
    mcl_maps::save_ros_map(&grid, &args.out).map_err(|e| anyhow!("{e}"))?;
    say!("{}", report.summary(args.resolution, &args.out));
    Ok(())
}

/// Flags of `mcl convert`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Write a log (a ROS bag, or a CMU log) as a CARMEN log",
    long_about = "Write the laser scans and odometry of a log as a CARMEN log (FLASER with the odometry pose of each \
                  scan, ODOM, and the laser's mounting in each FLASER's first pose), which every command reads and \
                  other CARMEN tools read too. Beams without a return are written as 81.91 m.\n\n\
                  Example:\n  mcl convert --log run.mcap --scan-topic /base_scan --out run.clf"
)]
pub struct ConvertArgs {
    /// The log: a ROS bag (ROS 1 .bag, rosbag2 .mcap, .db3 or its folder), a CMU or a CARMEN log
    #[arg(long, visible_alias = "bag")]
    pub log: PathBuf,
    #[command(flatten)]
    pub(crate) bag: BagTopics,
    /// The CARMEN log to write
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `mcl convert`.
pub fn convert(args: &ConvertArgs) -> Result<()> {
    check_output(&args.out, &[Some(&args.log)])?;
    let (log, _) = read_log_noting(&args.log, None, &args.bag)?;
    let bytes = mcl_localizer::inputs::encode_carmen(&log, &args.out)?;
    atomic_write(&args.out, &bytes).with_context(|| format!("writing {}", args.out.display()))?;
    let (scans, odometry) = (log.summary.n_laser, log.odometry().count());
    say!("{scans} scans and {odometry} odometry readings written to {}", args.out.display());
    Ok(())
}

/// Flags of `mcl tree`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Train, save and inspect the learned dual sampler of a map and a laser",
    long_about = "Train the learned dual sampler of the article's §5 for a map and a laser: poses uniform over the \
                  free space, a scan simulated at each, and a sampler of poses given the scan's features; save it \
                  with the fingerprints of the map and of the configuration. With --inspect, print what a saved \
                  sampler file holds.\n\n\
                  Samplers (`dual_sampler` in --params): `neighbour` (the default) answers a scan with boxes around \
                  the poses of the training scans whose quantile features are nearest; its training scans have the \
                  beams of the log's laser, so --log is needed. `grid` and `pool` use the article's, the robust or \
                  the rich features (`dual_features: article|robust|rich`) on scans of the beam model.\n\n\
                  Examples:\n  mcl tree --map csail.yaml --params params.yaml --log mit-csail.clf --out csail.tree\n  \
                  mcl tree --inspect csail.tree --map csail.yaml"
)]
pub struct TreeArgs {
    /// The map
    #[arg(long, required_unless_present = "inspect")]
    pub map: Option<PathBuf>,
    /// Parameter file (dual_sampler: neighbour|grid|pool, dual_features: quantile|article|robust|rich,
    /// dual_training_scans, dual_beams, laser_max_range, laser_pose; for grid and pool also sigma_hit, lambda_short
    /// and z_* when they form a beam mixture)
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// A log of the robot, to take the laser's beams, mounting and maximum range from (needed by the neighbour
    /// sampler) [grid and pool without it: laser at the robot's centre, maximum range from the parameters or
    /// 81.83 m]; a ROS bag too
    #[arg(long, visible_alias = "bag")]
    pub log: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) bag: BagTopics,
    /// Where to write the sampler
    #[arg(long, required_unless_present = "inspect")]
    pub out: Option<PathBuf>,
    /// Training scans (replaces dual_training_scans)
    #[arg(long)]
    pub scans: Option<usize>,
    /// Print the contents of a sampler file instead of training
    #[arg(long)]
    pub inspect: Option<PathBuf>,
    /// Refuse a map YAML with keys map_server does not define [default: warn and ignore them, as map_server does]
    #[arg(long)]
    pub strict: bool,
}

/// Runs `mcl tree`.
pub fn tree(args: &TreeArgs) -> Result<()> {
    if let Some(file) = &args.inspect {
        return inspect_tree(file, args.map.as_deref());
    }
    let (Some(map_path), Some(out)) = (&args.map, &args.out) else { bail!("--map and --out are required") };
    check_output(out, &[Some(map_path), args.log.as_deref(), args.params.as_deref()])?;
    let pfile = load_params(args.params.as_deref(), false)?;
    let mut params = pfile.params.clone();
    if let Some(n) = args.scans {
        limits::check(Limit::TrainingScans, "--scans", n)?;
        params.dual_training_scans = n;
    }
    params.validate().map_err(|e| anyhow!("{}", pfile.locate(e)))?;
    let map = load_map(map_path, args.strict)?;
    let (laser, log_max) = match &args.log {
        Some(p) => {
            let (log, _) = read_log_noting(p, None, &args.bag)?;
            let s = log.scans().next().ok_or_else(|| anyhow!("{}: no scans", p.display()))?;
            (ScanConversion::of(&params).geometry(s), s.max_range)
        }
        None if params.dual_sampler == DualSamplerKind::Neighbour => bail!(
            "--log is needed: `dual_sampler: neighbour` is trained for the beams of the log's laser (or choose \
             `dual_sampler: grid` or `pool` in --params)"
        ),
        None => (
            ScanGeometry::front_180(params.dual_beams).with_sensor(params.laser_pose.unwrap_or(Pose2::IDENTITY)),
            mcl_logs::DEFAULT_MAX_RANGE,
        ),
    };
    let training = DualTraining::of(&params, laser, log_max, 0);
    eprintln!("training on {} synthetic scans of {} beams ...", training.scans, training.beams);
    let t0 = std::time::Instant::now();
    let (dual, report) = RealDual::train(&map.grid, &training)?;
    let train_s = t0.elapsed().as_secs_f64();
    dual.save(out, &map.grid)?;
    let file_bytes = std::fs::metadata(out).map(|m| m.len()).ok();
    say!("{}", report.summary(&training, train_s, out, file_bytes));
    let fp = dual.fingerprints(&map.grid);
    say!("fingerprints: map {:016x}, training {:016x}", fp.map, fp.features);
    Ok(())
}

fn inspect_tree(file: &Path, map: Option<&Path>) -> Result<()> {
    let map = map.map(|m| load_map(m, false).map(|map| map.grid)).transpose()?;
    for (label, value) in mcl_localizer::dual::describe_file(file, map.as_ref())? {
        say!("{label:<20} {value}");
    }
    Ok(())
}

/// Flags of `mcl render`.
#[derive(clap::Args, Debug, Clone)]
#[command(
    about = "Draw a trajectory over its map, with the scans from a log (PNG, or an animated GIF)",
    long_about = "Draw a trajectory (from `mcl localize --out`) over its map: the path, the last pose and, with --log, \
                  the scan taken there (matched by timestamp); with --gif, an animation of the pose moving along the \
                  path with its scan. For pictures of the particles, use `mcl localize --render DIR` or `--gif`.\n\n\
                  Example:\n  mcl render --map csail.yaml --trajectory csail.traj --log mit-csail.clf --out csail.png"
)]
pub struct RenderArgs {
    /// The map
    #[arg(long)]
    pub map: PathBuf,
    /// The trajectory to draw (any format `mcl evaluate --estimate` reads)
    #[arg(long)]
    pub trajectory: PathBuf,
    /// The log (or ROS bag), to draw each pose's scan
    #[arg(long, visible_alias = "bag")]
    pub log: Option<PathBuf>,
    #[command(flatten)]
    pub(crate) bag: BagTopics,
    /// A reference trajectory to draw beside it
    #[arg(long)]
    pub reference: Option<PathBuf>,
    /// Frame of the reference: none, transform:PHI_DEG,TX,TY or map-alignment:FILE:NAME (into the map frame)
    #[arg(long, default_value = "none")]
    pub reference_frame: FrameSpec,
    /// PNG snapshot to write
    #[arg(long, required_unless_present = "gif")]
    pub out: Option<PathBuf>,
    /// Animated GIF to write
    #[arg(long)]
    pub gif: Option<PathBuf>,
    /// Number of GIF frames
    #[arg(long, default_value_t = 100)]
    pub frames: usize,
    /// Larger side of the pictures, pixels
    #[arg(long, default_value_t = 800)]
    pub size: u32,
    /// Show only a square of this many metres around the trajectory's last pose (a close-up)
    #[arg(long, value_parser = mcl_localizer::inputs::parse_positive)]
    pub window: Option<f64>,
    /// Refuse a map YAML with keys map_server does not define [default: warn and ignore them, as map_server does]
    #[arg(long)]
    pub strict: bool,
}

/// Runs `mcl render`.
pub fn render(args: &RenderArgs) -> Result<()> {
    let inputs = [Some(args.map.as_path()), Some(&args.trajectory), args.log.as_deref(), args.reference.as_deref()];
    for out in [args.out.as_deref(), args.gif.as_deref()].into_iter().flatten() {
        check_output(out, &inputs)?;
    }
    limits::check(Limit::PictureSide, "--size", args.size as usize)?;
    let map = load_map(&args.map, args.strict)?;
    let traj: Trajectory = read_reference(&args.trajectory)?;
    if traj.is_empty() {
        bail!("{}: no poses", args.trajectory.display());
    }
    let reference = match &args.reference {
        Some(p) => {
            let t = args.reference_frame.resolve()?.ok_or_else(|| anyhow!("--reference-frame cannot be best-fit"))?;
            Some(read_reference(p)?.transformed(&t))
        }
        None => None,
    };
    let scans: Vec<(f64, mcl_sensors::RangeScan)> = match &args.log {
        Some(p) => {
            let (log, _) = read_log_noting(p, None, &args.bag)?;
            let conv = mcl_localizer::laser::ScanConversion { laser_pose: None, min_range: None };
            log.scans().map(|s| (s.timestamp, conv.convert(s))).collect()
        }
        None => Vec::new(),
    };
    let scan_at = |t: f64| {
        scans
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .filter(|(s, _)| (s - t).abs() < 0.05)
            .map(|(_, s)| s)
    };
    let ref_at = |t: f64| reference.as_ref().and_then(|r| r.pose_near(t, 0.05));
    let grid = match args.window {
        Some(w) => {
            let last = traj.points[traj.len() - 1].pose.position();
            mcl_harness::render::crop(&map.grid, last, w / 2.0)
                .ok_or_else(|| anyhow!("--window: the last pose ({:.2}, {:.2}) is off the map", last.x, last.y))?
        }
        None => map.grid.clone(),
    };
    let renderer = Renderer::new(&grid, args.size);
    let path: Vec<Point2> = traj.poses().map(|p| p.position()).collect();
    let ref_path: Vec<Point2> =
        reference.as_ref().map(|r| r.poses().map(|p| p.position()).collect()).unwrap_or_default();
    let t0 = traj.points[0].timestamp;
    let scene_at = |i: usize| {
        let p = traj.points[i];
        let ends = scan_at(p.timestamp).map(|s| s.end_points(&p.pose));
        renderer.draw(&Scene {
            scan: ends.as_deref(),
            estimate: Some(p.pose),
            reference: ref_at(p.timestamp),
            path: &path[..=i],
            reference_path: &ref_path,
            stamp: format!("pose {} of {}, t = {:.1} s", i + 1, traj.len(), p.timestamp - t0),
            ..Default::default()
        })
    };
    if let Some(out) = &args.out {
        save_png(&scene_at(traj.len() - 1)?, out)?;
        say!("wrote {}", out.display());
    }
    if let Some(g) = &args.gif {
        if args.frames == 0 {
            bail!("--frames must be at least 1");
        }
        let mut w = GifWriter::create(g, 100)?;
        let n = args.frames.min(traj.len());
        for k in 0..n {
            let i = if n == 1 { traj.len() - 1 } else { k * (traj.len() - 1) / (n - 1) };
            w.push(&scene_at(i)?)?;
        }
        let frames = w.frames();
        say!("wrote {} ({frames} frames)", w.finish()?.display());
    }
    Ok(())
}
