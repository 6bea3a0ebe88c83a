//! Where the real-data experiments find their data: the data folder (`--data DIR`, else the environment variable
//! `MCL_DATA_DIR`, else `/work/shared/data`) for full runs, and the small copies in the repository's `fixtures/`
//! for `--quick` runs, so that the tests run on a clean clone. See `fixtures/SOURCES.md` for what each fixture is.
//!
//! | dataset | log | map | reference |
//! | --- | --- | --- | --- |
//! | `csail` | `mit_csail/mit-csail.clf` (1988 scans, raw odometry) | `maps/csail.yaml` | the 406 corrected poses of `mit_csail/mit-csail-406scans-raw-vs-corrected.txt`, in the corrected log's frame, mapped into the map by `maps/ALIGNMENT_derived.txt` |
//! | `intel` | `intel_lab/intel-910scans-raw-odometry.flaser.log` (910 scans, raw odometry) | built by `mcl map` from `corrected_logs/intel-corrected.log.gz` (same frame as the reference) | the 910 corrected poses of `intel_lab/intel-910scans-raw-vs-corrected.txt`; relations `relations/intel.relations` |
//! | `wean1`…`wean4` | `cmu_wean_hall/robotdata1.log` … `4` | `cmu_wean_hall/wean.dat.gz` | none |
//!
//! Quick versions: CSAIL's first 200 scans (`fixtures/logs/mit-csail-head200.clf`) with the fixture map; Intel's
//! first 300 scans and a map built from the first 300 corrected scans (`fixtures/real/`); Wean log 1's first 300
//! records (`fixtures/logs/robotdata1-head300.log`).

use anyhow::{Result, bail};
use mcl_localizer::inputs::FrameSpec;
use std::path::{Path, PathBuf};

/// The default data folder.
pub const DEFAULT_DATA_DIR: &str = "/work/shared/data";

/// The environment variable naming the data folder.
pub const DATA_DIR_ENV: &str = "MCL_DATA_DIR";

/// The data folder given on the command line (`mcl experiment NAME --data DIR`), set once by the program.
static DATA_DIR_FLAG: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();

/// Records the `--data DIR` flag for [`data_dir`] (the first call wins).
pub fn set_data_dir(dir: PathBuf) {
    let _ = DATA_DIR_FLAG.set(dir);
}

/// The data folder: `flag`, else the recorded `--data` flag ([`set_data_dir`]), else `MCL_DATA_DIR`, else
/// [`DEFAULT_DATA_DIR`].
pub fn data_dir(flag: Option<&Path>) -> PathBuf {
    match flag.or(DATA_DIR_FLAG.get().map(PathBuf::as_path)) {
        Some(p) => p.to_path_buf(),
        None => std::env::var_os(DATA_DIR_ENV).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(DEFAULT_DATA_DIR)),
    }
}

/// The repository's `fixtures/` folder.
pub fn fixtures_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..").join("fixtures")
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
                    "dataset `{}`: {} not found (point at the data folder with --data DIR or {DATA_DIR_ENV}, or use \
                     --quick for the fixtures)",
                    self.name,
                    f.display()
                );
            }
        }
        Ok(())
    }
}

/// A dataset by name, from the data folder `data` (full) or from the fixtures (`quick`).
pub fn dataset(name: &str, data: &Path, quick: bool) -> Result<Dataset> {
    let fx = fixtures_dir();
    let d = |p: &str| data.join(p);
    Ok(match (name, quick) {
        ("csail", false) => Dataset {
            name: name.into(),
            log: d("mit_csail/mit-csail.clf"),
            map: MapSource::File(d("maps/csail.yaml")),
            reference: Some(d("mit_csail/mit-csail-406scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::MapAlignment { file: d("maps/ALIGNMENT_derived.txt"), name: "csail".into() },
            relations: None,
        },
        ("csail", true) => Dataset {
            name: name.into(),
            log: fx.join("logs/mit-csail-head200.clf"),
            map: MapSource::File(fx.join("maps/csail.yaml")),
            reference: Some(fx.join("logs/mit-csail-406scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::MapAlignment {
                file: fx.join("logs/ALIGNMENT_derived.txt"),
                name: "csail".into(),
            },
            relations: None,
        },
        ("intel", false) => Dataset {
            name: name.into(),
            log: d("intel_lab/intel-910scans-raw-odometry.flaser.log"),
            map: MapSource::Built { corrected_log: d("corrected_logs/intel-corrected.log.gz") },
            reference: Some(d("intel_lab/intel-910scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::None,
            relations: Some(d("relations/intel.relations")),
        },
        ("intel", true) => Dataset {
            name: name.into(),
            log: fx.join("real/intel-910scans-raw-odometry-first300.flaser.log.gz"),
            map: MapSource::Built { corrected_log: fx.join("real/intel-corrected-first300scans.log.gz") },
            reference: Some(fx.join("logs/intel-910scans-raw-vs-corrected.txt")),
            reference_frame: FrameSpec::None,
            relations: Some(fx.join("logs/intel.relations")),
        },
        (w, quick) if w.starts_with("wean") => {
            let k: u8 = w[4..].parse().ok().filter(|k| (1..=4).contains(k)).ok_or_else(|| {
                anyhow::anyhow!("unknown dataset `{w}` (expected csail, intel, wean1, wean2, wean3 or wean4)")
            })?;
            if quick {
                if k != 1 {
                    bail!("dataset `{w}` has no quick fixture (only wean1 does)");
                }
                Dataset {
                    name: name.into(),
                    log: fx.join("logs/robotdata1-head300.log"),
                    map: MapSource::File(fx.join("maps/wean.dat.gz")),
                    reference: None,
                    reference_frame: FrameSpec::None,
                    relations: None,
                }
            } else {
                Dataset {
                    name: name.into(),
                    log: d(&format!("cmu_wean_hall/robotdata{k}.log")),
                    map: MapSource::File(d("cmu_wean_hall/wean.dat.gz")),
                    reference: None,
                    reference_frame: FrameSpec::None,
                    relations: None,
                }
            }
        }
        (other, _) => bail!("unknown dataset `{other}` (expected csail, intel, wean1, wean2, wean3 or wean4)"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quick_datasets_exist_in_the_repository() {
        for name in ["csail", "intel", "wean1"] {
            let d = dataset(name, Path::new("/nonexistent"), true).unwrap();
            d.check().unwrap();
        }
        assert!(dataset("wean2", Path::new("/x"), true).is_err());
        assert!(dataset("mars", Path::new("/x"), false).is_err());
        let full = dataset("csail", Path::new("/nonexistent"), false).unwrap();
        assert!(full.check().unwrap_err().to_string().contains("--data"));
    }
}
