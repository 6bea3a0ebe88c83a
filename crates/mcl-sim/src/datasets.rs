//! Where the real-data experiments find their data: a data folder laid out like the repository's `data/` (see its
//! README), given with `--data DIR` or the environment variable `MCL_DATA_DIR`; without either, the copy of the
//! repository's `data/` embedded in the program when it was built, written once into the cache folder beside the
//! experiments' output folders. A file `NAME` of a dataset is found as `NAME` or `NAME.gz`.
//!
//! | dataset | log | map | reference |
//! | --- | --- | --- | --- |
//! | `csail` | `mit_csail/mit-csail.clf` (1988 scans, raw odometry) | `maps/csail.yaml` | the 406 corrected poses of `mit_csail/mit-csail-406scans-raw-vs-corrected.txt`, in the corrected log's frame, mapped into the map by `maps/ALIGNMENT_derived.txt` |
//! | `intel` | `intel_lab/intel-910scans-raw-odometry.flaser.log` (910 scans, raw odometry) | built by occupancy mapping from `corrected_logs/intel-corrected.log.gz` (same frame as the reference) | the 910 corrected poses of `intel_lab/intel-910scans-raw-vs-corrected.txt`; relations `relations/intel.relations` |
//! | `wean1`…`wean4` | `cmu_wean_hall/robotdata1.log` … `4` | `cmu_wean_hall/wean.dat.gz` | none |
//!
//! Quick versions (`--quick`) replace the logs by the short ones of `quick/`: CSAIL's first 200 scans, Intel's first
//! 300 scans with a map built from the first 300 corrected scans, and Wean log 1's first 300 records.

use anyhow::{Context, Result, bail};
use mcl_localizer::inputs::FrameSpec;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The environment variable naming the data folder.
pub const DATA_DIR_ENV: &str = "MCL_DATA_DIR";

mod embedded {
    include!(concat!(env!("OUT_DIR"), "/embedded_data.rs"));
}

/// The data folder given on the command line (`mcl experiment NAME --data DIR`), set once by the program.
static DATA_DIR_FLAG: OnceLock<PathBuf> = OnceLock::new();

/// Records the `--data DIR` flag for [`data_source`] (the first call wins).
pub fn set_data_dir(dir: PathBuf) {
    let _ = DATA_DIR_FLAG.set(dir);
}

/// Where the data comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum DataSource {
    /// A folder given with `--data` or `MCL_DATA_DIR`.
    Folder(PathBuf),
    /// The copy embedded in the program.
    Embedded,
}

impl DataSource {
    /// How the experiments' configurations name it (the same on every machine for the embedded copy).
    pub fn label(&self) -> String {
        match self {
            DataSource::Folder(p) => p.display().to_string(),
            DataSource::Embedded => format!("embedded data (fingerprint {:016x})", embedded_fingerprint()),
        }
    }
}

/// The data source: the `--data` flag, else `MCL_DATA_DIR`, else the embedded copy.
pub fn data_source() -> DataSource {
    match DATA_DIR_FLAG.get().cloned().or_else(|| std::env::var_os(DATA_DIR_ENV).map(PathBuf::from)) {
        Some(p) => DataSource::Folder(p),
        None => DataSource::Embedded,
    }
}

/// The data folder to read: the given one, or the embedded copy written into `cache` (once; a later call finds it
/// there).
pub fn data_dir(cache: &Path) -> Result<PathBuf> {
    match data_source() {
        DataSource::Folder(p) => Ok(p),
        DataSource::Embedded => materialize(&cache.join(format!("data-{:016x}", embedded_fingerprint()))),
    }
}

/// A fingerprint of the embedded files (names and bytes), so a folder written by another build is not reused.
fn embedded_fingerprint() -> u64 {
    let mut h = mcl_geometry::Fnv1a64::new();
    for (name, bytes) in embedded::FILES {
        h.write(name.as_bytes());
        h.write(bytes);
    }
    h.finish()
}

/// Writes the embedded data folder into `dir` (decompressing the files that were not gzip in the repository) and
/// returns it; a folder already complete is reused. Files are written atomically and the folder is marked complete
/// last, so an interrupted write is redone.
pub fn materialize(dir: &Path) -> Result<PathBuf> {
    if embedded::FILES.is_empty() {
        bail!(
            "this build of mcl carries no data (it was built without the repository's data/ folder): pass --data DIR \
             or set {DATA_DIR_ENV} to a folder laid out like the repository's data/ (see data/README.md)"
        );
    }
    let done = dir.join(".complete");
    if done.exists() {
        return Ok(dir.to_path_buf());
    }
    eprintln!("writing the embedded data into {}", dir.display());
    for (name, gz) in embedded::FILES {
        let path = dir.join(name);
        let bytes = if name.ends_with(".gz") {
            gz.to_vec()
        } else {
            gunzip(gz).with_context(|| format!("unpacking {name}"))?
        };
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        mcl_maps::atomic_write(&path, &bytes).with_context(|| format!("writing {}", path.display()))?;
    }
    mcl_maps::atomic_write(&done, b"").with_context(|| format!("writing {}", done.display()))?;
    Ok(dir.to_path_buf())
}

fn gunzip(bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes).read_to_end(&mut out)?;
    Ok(out)
}

/// `rel` in `data`, or `rel.gz` when only the compressed file is there.
pub fn find(data: &Path, rel: &str) -> PathBuf {
    let plain = data.join(rel);
    let gz = data.join(format!("{rel}.gz"));
    if !plain.exists() && gz.exists() { gz } else { plain }
}

/// Where a dataset's map comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum MapSource {
    /// A map file (ROS YAML or CMU `.dat`).
    File(PathBuf),
    /// Built by occupancy mapping from a corrected log (in the reference's frame).
    Built {
        /// The corrected log.
        corrected_log: PathBuf,
    },
}

/// One dataset's files.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    /// The name used in the CSVs (`csail`, `intel`, `wean1` … `wean4`).
    pub name: String,
    /// The log with raw odometry.
    pub log: PathBuf,
    /// The map.
    pub map: MapSource,
    /// The reference trajectory, if there is one.
    pub reference: Option<PathBuf>,
    /// How the reference is mapped into the map's frame.
    pub reference_frame: FrameSpec,
    /// Relations of Kümmerle et al. 2009, if there are any.
    pub relations: Option<PathBuf>,
}

impl Dataset {
    /// Checks that every file exists, naming the first missing one and how to point at the data.
    pub fn check(&self) -> Result<()> {
        let mut files = vec![&self.log];
        match &self.map {
            MapSource::File(p) => files.push(p),
            MapSource::Built { corrected_log } => files.push(corrected_log),
        }
        files.extend(self.reference.iter());
        files.extend(self.relations.iter());
        if let FrameSpec::MapAlignment { file, .. } = &self.reference_frame {
            files.push(file);
        }
        for f in files {
            if !f.exists() {
                bail!(
                    "dataset `{}`: {} not found (point at a folder laid out like the repository's data/ with --data \
                     DIR or {DATA_DIR_ENV}, or leave both unset to use the data built into mcl)",
                    self.name,
                    f.display()
                );
            }
        }
        Ok(())
    }
}

/// A dataset by name, from the data folder `data`: the full logs, or the quick versions of `quick/`.
pub fn dataset(name: &str, data: &Path, quick: bool) -> Result<Dataset> {
    let d = |p: &str| find(data, p);
    let log = |full: &str, short: &str| if quick { d(&format!("quick/{short}")) } else { d(full) };
    Ok(match name {
        "csail" => Dataset {
            name: name.into(),
            log: log("mit_csail/mit-csail.clf", "mit-csail-head200.clf"),
            map: MapSource::File(d("maps/csail.yaml")),
            reference: Some(d("mit_csail/mit-csail-406scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::MapAlignment { file: d("maps/ALIGNMENT_derived.txt"), name: "csail".into() },
            relations: None,
        },
        "intel" => Dataset {
            name: name.into(),
            log: log(
                "intel_lab/intel-910scans-raw-odometry.flaser.log",
                "intel-910scans-raw-odometry-first300.flaser.log",
            ),
            map: MapSource::Built {
                corrected_log: if quick {
                    d("quick/intel-corrected-first300scans.log")
                } else {
                    d("corrected_logs/intel-corrected.log")
                },
            },
            reference: Some(d("intel_lab/intel-910scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::None,
            relations: Some(d("relations/intel.relations")),
        },
        w if w.starts_with("wean") => {
            let k: u8 = w[4..].parse().ok().filter(|k| (1..=4).contains(k)).ok_or_else(|| {
                anyhow::anyhow!("unknown dataset `{w}` (expected csail, intel, wean1, wean2, wean3 or wean4)")
            })?;
            if quick && k != 1 {
                bail!("dataset `{w}` has no quick version (only wean1 does)");
            }
            Dataset {
                name: name.into(),
                log: log(&format!("cmu_wean_hall/robotdata{k}.log"), "robotdata1-head300.log"),
                map: MapSource::File(d("cmu_wean_hall/wean.dat")),
                reference: None,
                reference_frame: FrameSpec::None,
                relations: None,
            }
        }
        other => bail!("unknown dataset `{other}` (expected csail, intel, wean1, wean2, wean3 or wean4)"),
    })
}
