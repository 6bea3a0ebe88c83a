//! The compressed range table on the CSAIL map (1597 × 1208 cells of 5 cm) at 360 bins, the nav2 set-up where the
//! full table takes a quarter of a gigabyte: its memory against the full table's, and its look-ups against exact
//! casts (the property of `mcl_geometry::compressed_table`, from many free points and headings of a real map, and
//! the share of cell-centre look-ups within one cell of the full table's, which are the exact casts there).
//! Run with `--nocapture` to see the figures.

mod range_common;

use mcl_geometry::{CompressedRangeTable, OccupancyGrid, Point2, RangeTable, RangeTableConfig};
use rand::RngExt;
use std::f64::consts::PI;
use std::path::PathBuf;

fn csail() -> OccupancyGrid {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    mcl_maps::load_ros_map(repo.join("fixtures/maps/csail.yaml")).unwrap().grid
}

#[test]
fn csail_compressed_table_is_a_fifth_of_the_full_table_and_reproduces_exact_casts() {
    let map = csail();
    let max_range = mcl_logs::DEFAULT_MAX_RANGE;
    let cfg = RangeTableConfig { angle_bins: 360, max_range, raycast: Default::default() };
    let t0 = std::time::Instant::now();
    let table = CompressedRangeTable::build(&map, &cfg).unwrap();
    let build_s = t0.elapsed().as_secs_f64();
    let full_bytes = RangeTable::memory_bytes_for(map.geometry().len(), map.free_count(), 360);
    let bytes = table.memory_bytes();
    println!(
        "CSAIL, 360 bins: compressed table {:.1} MB ({} intervals) against {:.1} MB for the full table: 1/{:.1}; \
         built in {build_s:.2} s on {} threads",
        bytes as f64 / 1e6,
        table.n_intervals(),
        full_bytes as f64 / 1e6,
        full_bytes as f64 / bytes as f64,
        rayon::current_num_threads()
    );
    assert!(bytes * 5 <= full_bytes, "{bytes} bytes against {full_bytes}");

    let geo = *map.geometry();
    let mask = map.block_mask(&cfg.raycast);
    let free = map.free_cell_indices();
    let mut rng = range_common::rng(11);
    let tol = 1.01 * table.quantum_cells() * geo.resolution() + 1e-9;
    let nudge = 0.51 * table.quantum_cells();
    let (n, mut centre_within, mut point_within, mut full_within) = (100_000, 0, 0, 0);
    for _ in 0..n {
        let (ix, iy) = geo.cell_of_index(free[rng.random_range(0..free.len())] as usize);
        let g = Point2::new(ix as f64 + rng.random::<f64>(), iy as f64 + rng.random::<f64>());
        let p = geo.grid_to_world(g);
        let heading = rng.random_range(-PI..PI);
        let b = table.bin_of(heading);
        let r = table.range(p, heading);
        // The oracle: the exact cast from the lane's foot along the bin centre.
        let foot = table.lane_foot(g, b);
        let (s, c) = geo.world_to_grid_angle(table.bin_center(b)).sin_cos();
        let exact = [0.0, -nudge, nudge]
            .map(|e| mask.cast_grid(Point2::new(foot.x + e * c, foot.y + e * s), Point2::new(c, s), max_range));
        assert!(exact.iter().any(|x| (r - x).abs() <= tol), "{r} against {exact:?} from {p:?} at {heading}");
        // Against the exact cast from the point itself along the bin centre.
        let from_point = mask.cast_grid(g, Point2::new(c, s), max_range);
        point_within += usize::from((r - from_point).abs() <= geo.resolution());
        // At the cell's centre, against the full table's value there (the exact cast from the centre), and the
        // full table's own value at the point against the cast from the point.
        let centre = geo.cell_center(ix, iy);
        let exact_centre = mask.cast(centre, table.bin_center(b), max_range);
        full_within += usize::from((exact_centre - from_point).abs() <= geo.resolution());
        centre_within += usize::from((table.range(centre, heading) - exact_centre).abs() <= geo.resolution());
    }
    let share = |k: usize| 100.0 * k as f64 / n as f64;
    println!(
        "of {n} look-ups from free points along bin centres, within a cell of the exact cast from the point: \
         compressed {:.2}%, full table {:.2}%; at cell centres, compressed within a cell of the full table {:.2}%",
        share(point_within),
        share(full_within),
        share(centre_within)
    );
    // Both tables move the ray's origin (the full table to the cell's centre, up to 0.71 cells; the compressed
    // table across the ray onto its lane, up to half a cell), so near walls seen at a grazing angle both differ
    // from the exact cast by more than a cell; measured 85.9% and 86.5% (seed 11).
    assert!(point_within as f64 >= 0.8 * n as f64);
    assert!(centre_within as f64 >= 0.8 * n as f64);
}
