//! The data built into `mcl`: every dataset, full and quick, unpacks and checks; missing data names the flag.

use mcl_sim::datasets::{dataset, materialize};
use std::path::Path;

#[test]
fn the_embedded_data_holds_every_dataset_full_and_quick() {
    let dir = tempfile::Builder::new().prefix("mcl-sim-embedded-").tempdir().unwrap();
    let data = materialize(dir.path()).unwrap();
    for name in ["csail", "intel", "wean1", "wean2", "wean3", "wean4"] {
        dataset(name, &data, false).unwrap().check().unwrap();
    }
    for name in ["csail", "intel", "wean1"] {
        dataset(name, &data, true).unwrap().check().unwrap();
    }
    // Files the repository keeps compressed stay compressed; the others are written as they were.
    assert!(data.join("mit_csail/mit-csail.clf.gz").exists() && data.join("maps/csail.pgm").exists());
    let yaml = std::fs::read_to_string(data.join("maps/csail.yaml")).unwrap();
    assert!(yaml.contains("image: csail.pgm"), "{yaml}");
    // A second call reuses the folder.
    assert_eq!(materialize(dir.path()).unwrap(), data);
    assert!(dataset("wean2", &data, true).is_err());
    assert!(dataset("mars", &data, false).is_err());
    let missing = dataset("csail", Path::new("/nonexistent"), false).unwrap();
    assert!(missing.check().unwrap_err().to_string().contains("--data"));
    dir.close().unwrap();
}
