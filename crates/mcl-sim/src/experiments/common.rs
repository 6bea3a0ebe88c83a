//! Flags shared by every experiment, the output folder, and the configuration guard that keeps a resumed run from
//! mixing in results of another configuration.

use anyhow::{Context, Result, bail};
use mcl_filter::{Algorithm, FilterParams};
use mcl_harness::runner::Shard;
use mcl_localizer::limits::{self, Limit};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Flags of `mcl experiment NAME`.
#[derive(clap::Args, Clone, Debug, Default, Serialize)]
pub struct ExperimentArgs {
    /// Runs per experiment point [default: the article's 1000 where that fits in about 10 minutes on 2 cores,
    /// otherwise the largest number that does; the command says which]
    #[arg(long)]
    pub runs: Option<usize>,
    /// Particle counts, comma-separated (replaces the experiment's defaults)
    #[arg(long, value_delimiter = ',')]
    pub particles: Option<Vec<usize>>,
    /// Master seed; run r of point k is seeded by (seed, k, r)
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder [default: target/experiments/NAME]
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// A small version that finishes in well under a minute (what the tests run)
    #[arg(long)]
    pub quick: bool,
    /// Worker threads [default: all cores]
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run only the runs r with r mod N = K (K/N), to split an experiment across processes; merge by copying the
    /// runs/ folders together and running again without --shard
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Noise levels as fractions, comma-separated (0.01 = 1%) (replaces the experiment's defaults)
    #[arg(long, value_delimiter = ',')]
    pub noise: Option<Vec<f64>>,
    /// Algorithms, comma-separated (mcl, dual, dual1, dual2, mixture, mixture2, mcl-random, augmented,
    /// sensor-resetting, kld) (replaces the experiment's defaults)
    #[arg(long, value_delimiter = ',', value_parser = parse_algorithm)]
    #[serde(serialize_with = "serialize_algorithms")]
    pub algorithms: Option<Vec<Algorithm>>,
    /// Map of the laser, sonar and ceiling scenarios: `office`, `museum`, or a ROS map (YAML + PGM/PNG) of your own;
    /// a route through its free space is planned automatically
    #[arg(long)]
    pub map: Option<String>,
    /// How the filters of the laser, sonar and ceiling scenarios start: `uniform` (global localisation, the
    /// default) or `known` (tracking from the true start pose)
    #[arg(long, value_parser = parse_start)]
    pub start: Option<mcl_scenarios::map_world::StartKind>,
    /// How laser-kidnap and sonar-kidnap kidnap the robot: `failures` (odometry failures at 0.01 per metre over
    /// 1000 steps from the true pose, scored by the time more than 2 m off; the default) or `teleport` (one teleport
    /// to a random point of the route after step 100 of 200, from a global start)
    #[arg(long, value_enum)]
    pub kidnap: Option<super::kidnap::Protocol>,
    /// Discard the results of an earlier run in the output folder instead of resuming from them
    #[arg(long)]
    pub fresh: bool,
    /// Override a filter parameter, KEY=VALUE, repeatable; keys are the fields of the filter parameters
    /// (nav2_amcl names where they exist), dotted for nested ones: e.g. `mixing_ratio=0.05`,
    /// `tree.min_leaf_count=3`, `dual_weighting={"constant":{"log_c":0.0}}`, `resample_method=stratified`
    #[arg(long = "filter", value_name = "KEY=VALUE")]
    pub filter_overrides: Vec<String>,
}

fn parse_algorithm(s: &str) -> Result<Algorithm, String> {
    s.parse::<Algorithm>().map_err(|e| e.to_string())
}

fn parse_start(s: &str) -> Result<mcl_scenarios::map_world::StartKind, String> {
    s.parse()
}

fn serialize_algorithms<S: serde::Serializer>(a: &Option<Vec<Algorithm>>, s: S) -> Result<S::Ok, S::Error> {
    match a {
        None => s.serialize_none(),
        Some(v) => s.collect_seq(v.iter().map(|a| a.name())),
    }
}

impl ExperimentArgs {
    /// `base` with the `--filter KEY=VALUE` overrides applied; unknown keys and ill-typed values are errors.
    pub fn filter_params(&self, base: &FilterParams) -> Result<FilterParams> {
        apply_overrides(base, &self.filter_overrides)
    }

    /// Checks `filter` (the parameters after `--filter`) with each algorithm an experiment will run, so bad
    /// overrides fail before any run starts.
    pub fn check_filter(filter: &FilterParams, algorithms: &[Algorithm]) -> Result<()> {
        limits::check_filter(filter, "--filter ")?;
        for &algorithm in algorithms {
            FilterParams { algorithm, ..filter.clone() }
                .validate()
                .with_context(|| format!("filter parameters (--filter) for {}", algorithm.name()))?;
        }
        Ok(())
    }

    /// The output folder of experiment `name`.
    pub fn out_dir(&self, name: &str) -> PathBuf {
        self.out.clone().unwrap_or_else(|| Path::new("target").join("experiments").join(name))
    }

    /// How the harness runs experiment `name` with these flags.
    pub fn settings(&self, name: &str) -> mcl_harness::Settings {
        mcl_harness::Settings {
            out: self.out_dir(name),
            fresh: self.fresh,
            shard: self.shard,
            threads: self.threads,
            seed: self.seed,
            revision: crate::GIT_REVISION,
        }
    }

    /// Where trained samplers are cached: `cache/` beside the output folders.
    pub fn cache_dir(&self, name: &str) -> PathBuf {
        mcl_harness::experiment::cache_dir_of(&self.out_dir(name))
    }

    /// Checks the flags every experiment shares.
    pub fn validate(&self) -> Result<()> {
        limits::check(Limit::Runs, "--runs", self.runs.unwrap_or(1))?;
        for &m in self.particles.iter().flatten() {
            limits::check(Limit::Particles, "--particles", m)?;
        }
        if let Some(n) = &self.noise
            && let Some(bad) = n.iter().find(|&&p| !(p > 0.0 && p < 1.0))
        {
            bail!("--noise: noise levels are fractions in (0, 1), got {bad}");
        }
        limits::check(Limit::Threads, "--threads", self.threads.unwrap_or(1))?;
        Ok(())
    }
}

/// Builds a laser or sonar world, saying on standard error whether its learned dual sampler was trained or read
/// from the cache.
pub fn range_world(
    cfg: &mcl_scenarios::range::RangeScenarioConfig,
    cache: &Path,
) -> Result<mcl_scenarios::range::RangeWorld> {
    let (world, report) = mcl_scenarios::range::build(cfg, cache)?;
    if let Some(why) = &report.ignored_cache {
        eprintln!("ignoring cached sampler {}: {why}", report.path.display());
    }
    if !report.from_cache {
        eprintln!(
            "trained the learned dual sampler for {} ({} synthetic scans) in {:.1} s: {} leaves, {:.1} MB, saved to {}",
            cfg.map,
            cfg.training_scans,
            report.training_s,
            report.leaves,
            report.memory_bytes as f64 / 1e6,
            report.path.display()
        );
    }
    Ok(world)
}

/// Applies `KEY=VALUE` overrides to serialisable parameters: the value is read as JSON when it parses as JSON (a
/// number, `true`, an object, a quoted string), otherwise as a bare string; dotted keys reach nested fields.
pub fn apply_overrides<T>(base: &T, overrides: &[String]) -> Result<T>
where
    T: Serialize + serde::de::DeserializeOwned,
{
    let mut value = serde_json::to_value(base)?;
    for o in overrides {
        let (key, raw) = o.split_once('=').with_context(|| format!("--filter `{o}`: expected KEY=VALUE"))?;
        let v: serde_json::Value =
            serde_json::from_str(raw).unwrap_or_else(|_| serde_json::Value::String(raw.to_string()));
        let mut slot = &mut value;
        for part in key.split('.') {
            slot = slot
                .as_object_mut()
                .and_then(|m| m.get_mut(part))
                .with_context(|| format!("--filter `{o}`: no parameter `{key}`"))?;
        }
        *slot = v;
        // Checked one override at a time, so the error names the key whose value does not fit.
        serde_json::from_value::<T>(value.clone()).with_context(|| format!("--filter `{o}`: not a valid `{key}`"))?;
    }
    serde_json::from_value(value).map_err(|e| anyhow::anyhow!("--filter: {e}"))
}
