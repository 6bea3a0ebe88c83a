//! Limits on the sizes and counts the `mcl` program and the parameter files are given, checked before anything is
//! allocated or computed, so that a mistyped or hostile count (`--particles 1000000000`, `dual_training_scans:
//! 1e12`, `--size 4294967295`) is a clear error instead of an allocation failure that aborts the process, a panic
//! or hours of work; and limits on the sizes of the input files, which the readers of `mcl-logs` and `mcl-maps`
//! apply while they read ([`input_limits`] and [`read_limits`] hand them down), so that a hostile file (a line of
//! gigabytes, a gzip bomb, a PNG header claiming 20000 × 20000 pixels) is refused after reading at most the limit.
//!
//! Each [`Limit`] has a name, a default ([`Limit::default_max`]) far above every real use, and can be set with the
//! environment variable `MCL_LIMITS`: comma-separated `NAME=N` pairs, e.g. `MCL_LIMITS=particles=1e8,steps=5000000`
//! (`N` a whole number, plain or in scientific notation, at least 1; names not given keep their default; a limit
//! may be lowered as well as raised). A malformed `MCL_LIMITS` is an error of the first check that reads it.
//!
//! | name | default | applies to |
//! | --- | --- | --- |
//! | `particles` | 10⁷ | `particles` and `max_particles` of a parameter file, `--particles` (localize, snapshot, experiment), `--filter particles=` and `--filter max_particles=` |
//! | `training_scans` | 10⁷ | `dual_training_scans`, `mcl tree --scans` |
//! | `beams` | 10⁴ | `dual_beams` |
//! | `runs` | 10⁶ | `mcl experiment --runs` |
//! | `steps` | 10⁶ | `mcl snapshot --length` |
//! | `picture_side` | 16384 | `mcl render --size`, `mcl localize --render-size`, `mcl snapshot --size` |
//! | `threads` | 1024 | `mcl experiment --threads` |
//! | `line_bytes` | 16 MiB | the longest line of a log, reference trajectory, join or alignment file |
//! | `input_bytes` | 1 GiB | the bytes read from one log or reference (after decompression), map image or CMU map |
//! | `image_pixels` | 2.5·10⁸ | the pixels of a map image, from its header before decoding |
//! | `text_bytes` | 16 MiB | the size of a parameter file or a map's YAML file |
//!
//! Every check also refuses 0 (`--size 0` is an error, not a picture of the smallest size). Input files must also be
//! regular files: a FIFO, a socket or a device is refused before it is opened (opening a FIFO blocks until a writer
//! appears; `/dev/zero` never ends).

use mcl_filter::FilterParams;
use std::fmt;
use std::sync::OnceLock;
use thiserror::Error;

/// The environment variable that sets the limits.
pub const ENV: &str = "MCL_LIMITS";

/// One limit on a size or a count.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Limit {
    /// Particles of a filter. Each costs its pose and log weight (32 B) twice over while resampling, plus its share
    /// of the density tree of the dual and mixture algorithms and of per-update scratch: of the order of 100–200 B,
    /// so 1–2 GB at the default of 10⁷. The largest set any experiment uses is the timing experiment's 10⁶, ten
    /// times below; nav2's default upper bound is 2000.
    Particles,
    /// Synthetic training scans of a learned dual sampler. The pose and the features of every scan are kept while
    /// the sampler is built (about 100–200 B per scan with the default features), so 1–2 GB at the default of
    /// 10⁷, and each scan is cast beam by beam. The default training uses 3·10⁵ scans and the article about 10⁶.
    TrainingScans,
    /// Beams of the features and of each simulated training scan (`dual_beams`). Each beam of a scan in flight costs
    /// its range (8 B) and a ray cast, for every training scan; the default is 60, and real 2-D laser scanners give
    /// at most a few thousand beams per scan (1081 for a Hokuyo UTM-30LX), so 10⁴ leaves a wide margin while keeping
    /// a scan's buffers small.
    Beams,
    /// Runs per experiment point (`mcl experiment --runs`; in `timing`, the timed updates). The runner keeps a
    /// record and a journal line of every run (tens to hundreds of bytes each); the article's experiments use 10³
    /// runs, and the default of 10⁶ is a thousand times more.
    Runs,
    /// Steps of one simulated run (`mcl snapshot --length`). The whole run is simulated before it is filtered: the
    /// true pose, the odometry and the reading of every step are kept (about 1 KB per step with the 60-beam laser),
    /// so about 1 GB at the default of 10⁶; the experiments' runs are a few hundred steps.
    Steps,
    /// The larger side of a picture, in pixels (`--size`, `--render-size`). An RGB picture takes 3 B per pixel and
    /// a GIF frame 4 B, so a square picture at the default of 16384 px is 768 MiB (1 GiB as a GIF frame), and
    /// drawing holds the map's picture and one copy; the default size is 800 px, and a map of 4000 cells on a side
    /// drawn one pixel per cell needs 4000.
    PictureSide,
    /// Worker threads of an experiment (`--threads`). Each reserves a stack (2 MiB of address space by default) and
    /// is started before the first run; 1024 is more than the hardware threads of all but the largest machines.
    Threads,
    /// The longest line of a log, reference trajectory, join or alignment file, in bytes (its terminator excluded).
    /// A line is held whole while it is parsed, and a reader without a bound reads a one-line file of gigabytes
    /// into memory. A CARMEN scan of 10⁴ beams (the `beams` limit) is about 100 kB and the longest line of the data
    /// folder's logs about 2 kB; the default of 16 MiB is 160 times the first.
    LineBytes,
    /// The bytes read from one log or reference trajectory, counted after decompression, and the size of a map image
    /// or a CMU map file. A parsed log takes up to about 5 bytes of memory per byte of text (a range written `0 ` in
    /// 2 bytes becomes an 8-byte number, and the list of events grows by doubling), so the default of 1 GiB keeps a
    /// log within about 5 GB; the logs of the data folder decompress to at most 4 MB, and the largest published
    /// CARMEN logs to tens of MB.
    InputBytes,
    /// The pixels (width × height) of a map image, read from its header before it is decoded. Decoding takes the
    /// decoder's buffer (1 to 8 bytes per pixel), the 16-bit raster (2 bytes per sample) and the map's two grids (2
    /// bytes per cell): at the default of 2.5·10⁸ (a square of 15811 pixels, 790 m on a side at 5 cm per cell),
    /// 1.25 GB for an 8-bit grey image and about 4.5 GB for 16-bit RGBA. The maps of the data folder have below
    /// 2·10⁶ pixels.
    ImagePixels,
    /// The size of a parameter file or a map's YAML file, in bytes; these files are read whole and are a few hundred
    /// bytes to a few kB, so the default of 16 MiB is thousands of times more.
    TextBytes,
}

impl Limit {
    /// Every limit, in the order of the documentation.
    pub const ALL: [Limit; 11] = [
        Limit::Particles,
        Limit::TrainingScans,
        Limit::Beams,
        Limit::Runs,
        Limit::Steps,
        Limit::PictureSide,
        Limit::Threads,
        Limit::LineBytes,
        Limit::InputBytes,
        Limit::ImagePixels,
        Limit::TextBytes,
    ];

    /// The name used in `MCL_LIMITS`.
    pub fn name(self) -> &'static str {
        match self {
            Limit::Particles => "particles",
            Limit::TrainingScans => "training_scans",
            Limit::Beams => "beams",
            Limit::Runs => "runs",
            Limit::Steps => "steps",
            Limit::PictureSide => "picture_side",
            Limit::Threads => "threads",
            Limit::LineBytes => "line_bytes",
            Limit::InputBytes => "input_bytes",
            Limit::ImagePixels => "image_pixels",
            Limit::TextBytes => "text_bytes",
        }
    }

    /// What the limit counts, for messages (`... the limit of 10000000 particles`).
    pub fn unit(self) -> &'static str {
        match self {
            Limit::Particles => "particles",
            Limit::TrainingScans => "training scans",
            Limit::Beams => "beams per scan",
            Limit::Runs => "runs",
            Limit::Steps => "steps",
            Limit::PictureSide => "pixels per side",
            Limit::Threads => "threads",
            Limit::LineBytes => "bytes per line",
            Limit::InputBytes | Limit::TextBytes => "bytes",
            Limit::ImagePixels => "pixels",
        }
    }

    /// The default upper bound (the variants' documentation says why).
    pub fn default_max(self) -> u64 {
        match self {
            Limit::Particles => 10_000_000,
            Limit::TrainingScans => 10_000_000,
            Limit::Beams => 10_000,
            Limit::Runs => 1_000_000,
            Limit::Steps => 1_000_000,
            Limit::PictureSide => 16_384,
            Limit::Threads => 1024,
            Limit::LineBytes => mcl_logs::InputLimits::DEFAULT_LINE_BYTES,
            Limit::InputBytes => mcl_logs::InputLimits::DEFAULT_INPUT_BYTES,
            Limit::ImagePixels => mcl_maps::ReadLimits::DEFAULT_IMAGE_PIXELS,
            Limit::TextBytes => mcl_maps::ReadLimits::DEFAULT_TEXT_BYTES,
        }
    }

    fn index(self) -> usize {
        Limit::ALL.iter().position(|&l| l == self).unwrap_or(0)
    }

    /// The limit of this name (as in `MCL_LIMITS`), if there is one.
    pub fn from_name(name: &str) -> Option<Limit> {
        Limit::ALL.into_iter().find(|l| l.name() == name)
    }
}

impl fmt::Display for Limit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A value refused by a limit, or a malformed `MCL_LIMITS`.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum LimitError {
    /// A value above its limit.
    #[error(
        "{}{value} is above the limit of {max} {} (raise it with {ENV}={}=N)",
        prefix(given_by),
        limit.unit(),
        limit.name()
    )]
    Above {
        /// The limit.
        limit: Limit,
        /// The flag or key that gave the value (`--particles`; empty when the caller names it).
        given_by: String,
        /// The value given.
        value: u64,
        /// The limit in force.
        max: u64,
    },
    /// A size or count of 0.
    #[error("{} must be at least 1", if given_by.is_empty() { "the value" } else { given_by.as_str() })]
    Zero {
        /// The flag or key that gave the value (empty when the caller names it).
        given_by: String,
    },
    /// `MCL_LIMITS` does not parse.
    #[error("{ENV}=`{spec}`: {message} (expected NAME=N[,NAME=N...], e.g. {ENV}=particles=1e8; names: {})", names())]
    Override {
        /// The variable's value.
        spec: String,
        /// What is wrong.
        message: String,
    },
}

fn prefix(given_by: &str) -> String {
    if given_by.is_empty() { String::new() } else { format!("{given_by} ") }
}

fn names() -> String {
    Limit::ALL.map(Limit::name).join(", ")
}

/// The upper bound of every [`Limit`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Limits {
    max: [u64; Limit::ALL.len()],
}

impl Default for Limits {
    fn default() -> Self {
        Self { max: Limit::ALL.map(Limit::default_max) }
    }
}

impl Limits {
    /// The defaults with the `NAME=N[,NAME=N...]` settings of `spec` (the syntax of `MCL_LIMITS`; empty: the
    /// defaults). Unknown names, a name given twice, values that are not whole numbers of at least 1 are errors.
    pub fn parse(spec: &str) -> Result<Limits, LimitError> {
        let bad = |message: String| LimitError::Override { spec: spec.to_string(), message };
        let mut limits = Limits::default();
        let mut given = Vec::new();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, value) = item.split_once('=').ok_or_else(|| bad(format!("`{item}` is not NAME=N")))?;
            let (name, value) = (name.trim(), value.trim());
            let limit = Limit::from_name(name).ok_or_else(|| bad(format!("unknown limit `{name}`")))?;
            if given.contains(&limit) {
                return Err(bad(format!("`{name}` is given twice")));
            }
            given.push(limit);
            let n = parse_count(value)
                .ok_or_else(|| bad(format!("`{value}` is not a whole number from 1 to {}", u64::MAX)))?;
            limits.max[limit.index()] = n;
        }
        Ok(limits)
    }

    /// The limits `MCL_LIMITS` sets (the defaults when it is not set).
    pub fn from_env() -> Result<Limits, LimitError> {
        match std::env::var(ENV) {
            Ok(spec) => Limits::parse(&spec),
            Err(std::env::VarError::NotPresent) => Ok(Limits::default()),
            Err(std::env::VarError::NotUnicode(s)) => {
                Err(LimitError::Override { spec: s.to_string_lossy().into_owned(), message: "not valid UTF-8".into() })
            }
        }
    }

    /// The upper bound of `limit`.
    pub fn max(&self, limit: Limit) -> u64 {
        self.max[limit.index()]
    }

    /// Checks that `value`, given by `given_by` (a flag or key, named in the error; may be empty), is at least 1 and
    /// at most the bound of `limit`.
    pub fn check(&self, limit: Limit, given_by: &str, value: usize) -> Result<(), LimitError> {
        let value = u64::try_from(value).unwrap_or(u64::MAX);
        let max = self.max(limit);
        if value == 0 {
            Err(LimitError::Zero { given_by: given_by.to_string() })
        } else if value > max {
            Err(LimitError::Above { limit, given_by: given_by.to_string(), value, max })
        } else {
            Ok(())
        }
    }
}

/// A whole number of at least 1: digits, or scientific notation with a whole value (`1e8`, `2.5e6`).
fn parse_count(s: &str) -> Option<u64> {
    if let Ok(n) = s.parse::<u64>() {
        return (n >= 1).then_some(n);
    }
    let x: f64 = s.parse().ok()?;
    // 2⁶⁴ is the first value that no u64 holds; below it the conversion is exact for whole numbers this large.
    (x.is_finite() && x >= 1.0 && x.fract() == 0.0 && x < 18_446_744_073_709_551_616.0).then_some(x as u64)
}

/// The limits of this process: `MCL_LIMITS` as it was when first read.
pub fn current() -> Result<&'static Limits, LimitError> {
    static CURRENT: OnceLock<Result<Limits, LimitError>> = OnceLock::new();
    CURRENT.get_or_init(Limits::from_env).as_ref().map_err(Clone::clone)
}

/// [`Limits::check`] with the limits of this process ([`current`]).
pub fn check(limit: Limit, given_by: &str, value: usize) -> Result<(), LimitError> {
    current()?.check(limit, given_by, value)
}

/// The bounds of the log readers (`line_bytes`, `input_bytes`) of this process.
pub fn input_limits() -> Result<mcl_logs::InputLimits, LimitError> {
    let l = current()?;
    Ok(mcl_logs::InputLimits { line_bytes: l.max(Limit::LineBytes), input_bytes: l.max(Limit::InputBytes) })
}

/// The bounds of the map readers (`text_bytes`, `input_bytes`, `image_pixels`) of this process.
pub fn read_limits() -> Result<mcl_maps::ReadLimits, LimitError> {
    let l = current()?;
    Ok(mcl_maps::ReadLimits {
        text_bytes: l.max(Limit::TextBytes),
        input_bytes: l.max(Limit::InputBytes),
        image_pixels: l.max(Limit::ImagePixels),
    })
}

/// How to raise `limit`, for the messages of the readers' refusals: `(raise it with MCL_LIMITS=NAME=N)`.
pub fn raise_hint(limit: Limit) -> String {
    format!("(raise it with {ENV}={}=N)", limit.name())
}

/// Checks the particle counts of filter parameters (`particles`, and `max_particles`, the bound KLD-sampling grows
/// to), naming them as `{prefix}particles` and `{prefix}max_particles` in errors.
pub fn check_filter(filter: &FilterParams, prefix: &str) -> Result<(), LimitError> {
    check(Limit::Particles, &format!("{prefix}particles"), filter.particles)?;
    check(Limit::Particles, &format!("{prefix}max_particles"), filter.max_particles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_hold_without_settings() {
        for spec in ["", " ", ",", " , "] {
            assert_eq!(Limits::parse(spec).unwrap(), Limits::default());
        }
        let l = Limits::default();
        assert_eq!(l.max(Limit::Particles), 10_000_000);
        assert_eq!(l.max(Limit::PictureSide), 16_384);
        for limit in Limit::ALL {
            assert_eq!(l.max(limit), limit.default_max());
            assert!(limit.default_max() >= 1024, "{limit}");
        }
    }

    #[test]
    fn settings_raise_or_lower_the_limits_they_name() {
        let l = Limits::parse("particles=1e8, steps = 2000000,picture_side=2.5e4").unwrap();
        assert_eq!(l.max(Limit::Particles), 100_000_000);
        assert_eq!(l.max(Limit::Steps), 2_000_000);
        assert_eq!(l.max(Limit::PictureSide), 25_000);
        assert_eq!(l.max(Limit::Runs), Limit::Runs.default_max());
        assert!(l.check(Limit::Particles, "--particles", 100_000_000).is_ok());
        assert!(l.check(Limit::Particles, "--particles", 100_000_001).is_err());
        let low = Limits::parse("threads=4").unwrap();
        assert!(low.check(Limit::Threads, "--threads", 4).is_ok());
        assert!(low.check(Limit::Threads, "--threads", 5).is_err());
        let huge = Limits::parse("runs=18446744073709551615").unwrap();
        assert!(huge.check(Limit::Runs, "--runs", usize::MAX).is_ok());
    }

    #[test]
    fn bad_settings_say_what_is_wrong_and_how_to_write_them() {
        for (spec, what) in [
            ("particles", "`particles` is not NAME=N"),
            ("particle=10", "unknown limit `particle`"),
            ("particles=10,particles=20", "given twice"),
            ("particles=0", "`0` is not a whole number from 1 to 18446744073709551615"),
            ("particles=-5", "`-5` is not a whole number"),
            ("particles=1.5", "`1.5` is not a whole number"),
            ("particles=1e30", "`1e30` is not a whole number"),
            ("particles=inf", "`inf` is not a whole number"),
            ("particles=", "`` is not a whole number"),
            ("particles=lots", "`lots` is not a whole number"),
        ] {
            let e = Limits::parse(spec).unwrap_err();
            let msg = e.to_string();
            assert!(msg.starts_with(&format!("MCL_LIMITS=`{spec}`: ")), "{spec}: {msg}");
            assert!(msg.contains(what), "{spec}: expected `{what}` in {msg}");
            assert!(msg.contains("NAME=N") && msg.contains("training_scans"), "{msg}");
        }
    }

    #[test]
    fn refusals_name_the_flag_the_value_the_limit_and_the_way_to_raise_it() {
        let l = Limits::default();
        let e = l.check(Limit::Particles, "--particles", 1_000_000_000).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--particles 1000000000 is above the limit of 10000000 particles (raise it with \
             MCL_LIMITS=particles=N)"
        );
        let e = l.check(Limit::TrainingScans, "", 1_000_000_000_000).unwrap_err();
        assert_eq!(
            e.to_string(),
            "1000000000000 is above the limit of 10000000 training scans (raise it with MCL_LIMITS=training_scans=N)"
        );
        assert_eq!(l.check(Limit::PictureSide, "--size", 0).unwrap_err().to_string(), "--size must be at least 1");
        assert!(l.check(Limit::PictureSide, "--size", 16_384).is_ok());
        assert!(l.check(Limit::PictureSide, "--size", 16_385).is_err());
        assert!(l.check(Limit::Runs, "--runs", usize::MAX).is_err());
    }

    #[test]
    fn the_input_limits_are_set_by_their_names_and_agree_with_the_readers_defaults() {
        let l = Limits::parse("line_bytes=1048576,input_bytes=2e9,image_pixels=1e6,text_bytes=100").unwrap();
        assert_eq!(l.max(Limit::LineBytes), 1 << 20);
        assert_eq!(l.max(Limit::InputBytes), 2_000_000_000);
        assert_eq!(l.max(Limit::ImagePixels), 1_000_000);
        assert_eq!(l.max(Limit::TextBytes), 100);
        let d = Limits::default();
        let logs = mcl_logs::InputLimits::default();
        let maps = mcl_maps::ReadLimits::default();
        assert_eq!((d.max(Limit::LineBytes), d.max(Limit::InputBytes)), (logs.line_bytes, logs.input_bytes));
        assert_eq!(d.max(Limit::InputBytes), maps.input_bytes);
        assert_eq!((d.max(Limit::ImagePixels), d.max(Limit::TextBytes)), (maps.image_pixels, maps.text_bytes));
        // The map readers name their bounds by the names of these limits.
        for name in ["text_bytes", "input_bytes", "image_pixels", "line_bytes"] {
            assert_eq!(Limit::from_name(name).map(Limit::name), Some(name));
        }
        assert_eq!(raise_hint(Limit::ImagePixels), "(raise it with MCL_LIMITS=image_pixels=N)");
    }

    #[test]
    fn filter_parameters_are_checked_by_both_particle_counts() {
        let ok = FilterParams::default();
        assert!(check_filter(&ok, "--filter ").is_ok());
        let many = FilterParams { max_particles: 1 << 40, ..FilterParams::default() };
        let e = check_filter(&many, "--filter ").unwrap_err().to_string();
        assert!(e.starts_with("--filter max_particles 1099511627776 is above"), "{e}");
    }
}
