//! Property tests: SE(2) laws, exact grid ray casts against a naive marcher, the distance transform against brute
//! force, vector-world casts against the grid casts of the rasterised world, and range-table look-ups against direct
//! casts.

use mcl_geometry::{
    DistanceTransformConfig, Grid, GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2, RangeTable, RangeTableConfig,
    RayCastConfig, angle_diff, distance_transform_with,
};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, SQRT_2};

/// Every property runs from this fixed seed, so a run is reproducible.
const SEED: u64 = 0x6d63_6c2d_6765_6f6d;

/// `cases` cases from the fixed seed (20 times as many with `MCL_HEAVY_TESTS=1`; another seed with
/// `MCL_PROPTEST_SEED=n`), without failure files.
fn config(cases: u32) -> ProptestConfig {
    let heavy = std::env::var("MCL_HEAVY_TESTS").is_ok_and(|v| v == "1");
    let seed = std::env::var("MCL_PROPTEST_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(SEED);
    ProptestConfig {
        cases: if heavy { cases * 20 } else { cases },
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Strategies

fn angle() -> impl Strategy<Value = f64> {
    -PI..=PI
}

fn pose2() -> impl Strategy<Value = Pose2> {
    (-100.0f64..100.0, -100.0f64..100.0, angle()).prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

fn point2() -> impl Strategy<Value = Point2> {
    (-100.0f64..100.0, -100.0f64..100.0).prop_map(|(x, y)| Point2::new(x, y))
}

/// Grid origins: axis-aligned, quarter turns (exact axis swaps) and arbitrary yaws.
fn grid_origin() -> impl Strategy<Value = Pose2> {
    let xy = || (-5.0f64..5.0, -5.0f64..5.0);
    prop_oneof![
        xy().prop_map(|(x, y)| Pose2::new(x, y, 0.0)),
        (xy(), prop::sample::select(vec![FRAC_PI_2, PI, -FRAC_PI_2])).prop_map(|((x, y), t)| Pose2::new(x, y, t)),
        (xy(), angle()).prop_map(|((x, y), t)| Pose2::new(x, y, t)),
    ]
}

/// Small random occupancy grids: up to 16 × 16 cells, a random share of occupied cells, 10% unknown.
fn occupancy_grid() -> impl Strategy<Value = OccupancyGrid> {
    (1usize..=16, 1usize..=16, 0.05f64..1.0, grid_origin(), 0.0f64..0.5).prop_flat_map(|(w, h, res, origin, p_occ)| {
        let cell = (0.0f64..1.0).prop_map(move |u| {
            if u < p_occ {
                Occupancy::Occupied
            } else if u < p_occ + 0.1 {
                Occupancy::Unknown
            } else {
                Occupancy::Free
            }
        });
        prop::collection::vec(cell, w * h).prop_map(move |cells| {
            let geo = GridGeometry::new(w, h, res, origin).expect("valid geometry");
            Grid::from_vec(geo, cells).expect("w × h cells")
        })
    })
}

fn raycast_config() -> impl Strategy<Value = RayCastConfig> {
    (any::<bool>(), any::<bool>())
        .prop_map(|(unknown_blocks, outside_blocks)| RayCastConfig { unknown_blocks, outside_blocks })
}

/// A ray given relative to a grid: origin in grid coordinates as fractions of the extents (some outside, some on
/// cell corners or centres), heading relative to the grid's x axis (some exactly axis-aligned or diagonal), and the
/// maximum range as a fraction of the grid's diagonal.
#[derive(Clone, Copy, Debug)]
struct RelRay {
    fx: f64,
    fy: f64,
    snap: u8,
    heading: f64,
    range_frac: f64,
}

fn rel_ray() -> impl Strategy<Value = RelRay> {
    let heading = prop_oneof![
        3 => angle(),
        1 => prop::sample::select(vec![0.0, FRAC_PI_2, PI, -FRAC_PI_2, FRAC_PI_4, -3.0 * FRAC_PI_4]),
    ];
    let range_frac = prop_oneof![8 => 0.0f64..1.5, 1 => Just(0.0), 1 => Just(f64::INFINITY)];
    (-0.3f64..1.3, -0.3f64..1.3, 0u8..3, heading, range_frac).prop_map(|(fx, fy, snap, heading, range_frac)| RelRay {
        fx,
        fy,
        snap,
        heading,
        range_frac,
    })
}

impl RelRay {
    /// The world origin, world heading and maximum range of this ray on `geo`.
    fn on(&self, geo: &GridGeometry) -> (Point2, f64, f64) {
        let (w, h) = (geo.width() as f64, geo.height() as f64);
        let (mut gx, mut gy) = (self.fx * w, self.fy * h);
        match self.snap {
            1 => (gx, gy) = (gx.round(), gy.round()),             // a cell corner
            2 => (gx, gy) = (gx.floor() + 0.5, gy.floor() + 0.5), // a cell centre
            _ => {}
        }
        let origin = geo.grid_to_world(Point2::new(gx, gy));
        let diag = w.hypot(h) * geo.resolution();
        (origin, self.heading + geo.origin().theta, self.range_frac * diag)
    }
}

// ---------------------------------------------------------------------------------------------------------------
// SE(2) laws

fn assert_pose_close(a: &Pose2, b: &Pose2, tol: f64) -> Result<(), TestCaseError> {
    prop_assert!(
        (a.x - b.x).abs() <= tol && (a.y - b.y).abs() <= tol && angle_diff(a.theta, b.theta).abs() <= tol,
        "{a:?} != {b:?}"
    );
    Ok(())
}

proptest! {
    #![proptest_config(config(512))]

    #[test]
    fn compose_is_associative(a in pose2(), b in pose2(), c in pose2()) {
        assert_pose_close(&a.compose(&b).compose(&c), &a.compose(&b.compose(&c)), 1e-9)?;
    }

    #[test]
    fn identity_is_neutral(a in pose2()) {
        assert_pose_close(&a.compose(&Pose2::IDENTITY), &a, 1e-12)?;
        assert_pose_close(&Pose2::IDENTITY.compose(&a), &a, 1e-12)?;
    }

    #[test]
    fn inverse_on_both_sides(a in pose2()) {
        assert_pose_close(&a.compose(&a.inverse()), &Pose2::IDENTITY, 1e-9)?;
        assert_pose_close(&a.inverse().compose(&a), &Pose2::IDENTITY, 1e-9)?;
        assert_pose_close(&a.inverse().inverse(), &a, 1e-9)?;
    }

    #[test]
    fn between_recovers_the_other_pose(a in pose2(), b in pose2()) {
        let rel = a.between(&b);
        assert_pose_close(&a.compose(&rel), &b, 1e-9)?;
        assert_pose_close(&b.between(&a), &rel.inverse(), 1e-9)?;
    }

    #[test]
    fn transform_point_agrees_with_compose(a in pose2(), b in pose2(), p in point2()) {
        let via_compose = a.compose(&b).transform_point(p);
        let nested = a.transform_point(b.transform_point(p));
        prop_assert!(via_compose.distance(nested) <= 1e-9, "{via_compose:?} vs {nested:?}");
        // Transforming a point is composing with a pose at that point.
        let as_pose = a.compose(&Pose2::new(p.x, p.y, 0.0));
        prop_assert!(as_pose.position().distance(a.transform_point(p)) <= 1e-9);
        let back = a.inverse_transform_point(a.transform_point(p));
        prop_assert!(back.distance(p) <= 1e-9);
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Grid ray casts against the naive marcher

/// Distance in metres from the point `t` metres along the ray to the nearest cell corner.
fn corner_distance(grid: &OccupancyGrid, origin: Point2, angle: f64, t: f64) -> f64 {
    let geo = grid.geometry();
    let res = geo.resolution();
    let g = geo.world_to_grid(origin);
    let (s, c) = geo.world_to_grid_angle(angle).sin_cos();
    let (qx, qy) = (g.x + c * t / res, g.y + s * t / res);
    (qx - qx.round()).hypot(qy - qy.round()) * res
}

/// Whether the ray runs along a grid line (within 1e-7 cells over its whole length inside the grid). Which side of
/// the line such a ray is on is decided by rounding, so the exact cast and the marcher may legitimately disagree; the
/// unit tests check these rays on grids where the coordinates are exact.
fn runs_along_cell_edge(grid: &OccupancyGrid, origin: Point2, angle: f64) -> bool {
    let geo = grid.geometry();
    let g = geo.world_to_grid(origin);
    let (s, c) = geo.world_to_grid_angle(angle).sin_cos();
    let reach = g.norm() + 2.0 * (geo.width() + geo.height()) as f64;
    let near = |coord: f64, perp: f64| (coord - coord.round()).abs() + perp.abs() * reach < 1e-7;
    near(g.y, s) || near(g.x, c)
}

fn blocks_at(grid: &OccupancyGrid, cfg: &RayCastConfig, p: Point2) -> bool {
    match grid.at_world(p) {
        Some(c) => cfg.blocks(*c),
        None => cfg.outside_blocks,
    }
}

proptest! {
    #![proptest_config(config(192))]

    /// Rule: the exact range never exceeds the marcher's (the marcher only reports points inside blocking cells);
    /// the point just past the exact range is in a blocking cell (so the exact range is not early) unless the ray
    /// passes through a cell corner there (a tie, which the traversal resolves by stepping along x first); and the
    /// marcher overshoots by less than its step unless the exact hit point lies within one step of a cell corner (a
    /// chord shorter than the step through a square cuts off one of its corners: the marcher can step over it). Rays
    /// running along a grid line are left to the unit tests. The block mask gives bit-identical results.
    #[test]
    fn grid_casts_agree_with_marcher(grid in occupancy_grid(), cfg in raycast_config(),
                                     rays in prop::collection::vec(rel_ray(), 8)) {
        let res = grid.resolution();
        let step = res * 1e-3;
        let mask = grid.block_mask(&cfg);
        for ray in &rays {
            let (origin, angle, max_range) = ray.on(grid.geometry());
            let exact = grid.cast_ray(origin, angle, max_range, &cfg);
            prop_assert_eq!(exact.to_bits(), mask.cast(origin, angle, max_range).to_bits());
            prop_assert!(exact >= 0.0 && exact <= max_range);
            if runs_along_cell_edge(&grid, origin, angle) {
                continue;
            }
            let march = grid.cast_ray_marching(origin, angle, max_range, &cfg, step);
            let eps = 1e-9 * (1.0 + origin.norm());
            prop_assert!(exact <= march + eps, "{ray:?}: exact {exact} > march {march}");
            if exact < max_range {
                let (s, c) = angle.sin_cos();
                let t = exact + 1e-9 * res;
                let p = Point2::new(origin.x + c * t, origin.y + s * t);
                let origin_blocks = exact == 0.0 && blocks_at(&grid, &cfg, origin);
                let corner_tie = corner_distance(&grid, origin, angle, exact) < 1e-9 * res;
                prop_assert!(
                    origin_blocks || corner_tie || blocks_at(&grid, &cfg, p),
                    "{ray:?}: nothing blocks just past the exact range {exact}"
                );
            }
            if march > exact + step + eps {
                let corner = corner_distance(&grid, origin, angle, exact);
                prop_assert!(corner < step + eps, "{ray:?}: exact {exact}, march {march}, corner {corner} away");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Distance transform against brute force

proptest! {
    #![proptest_config(config(256))]

    #[test]
    fn distance_transform_matches_brute_force(grid in occupancy_grid(), unknown_is_obstacle in any::<bool>()) {
        let cfg = DistanceTransformConfig { unknown_is_obstacle };
        let d = distance_transform_with(&grid, &cfg);
        let obstacle = |c: Occupancy| c == Occupancy::Occupied || (unknown_is_obstacle && c == Occupancy::Unknown);
        let (w, h) = (grid.width(), grid.height());
        let obstacles: Vec<(usize, usize)> =
            (0..h).flat_map(|y| (0..w).map(move |x| (x, y))).filter(|&(x, y)| obstacle(grid[(x, y)])).collect();
        for y in 0..h {
            for x in 0..w {
                let brute = obstacles
                    .iter()
                    .map(|&(ox, oy)| (x.abs_diff(ox) as f64).hypot(y.abs_diff(oy) as f64) * grid.resolution())
                    .fold(f64::INFINITY, f64::min);
                let got = f64::from(d[(x, y)]);
                if brute.is_infinite() {
                    prop_assert_eq!(got, f64::INFINITY);
                } else {
                    prop_assert!((got - brute).abs() <= 1e-6 * (1.0 + brute), "({x}, {y}): {got} vs {brute}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Vector worlds against their rasterisation

/// Needs the `vector` feature (enabled for the tests by the dev-dependency on this crate).
#[cfg(feature = "vector")]
mod vector_worlds {
    use super::*;
    use mcl_geometry::VectorWorld;
    use parry2d_f64::math::Vector;
    use parry2d_f64::query::{Ray, RayCast};
    use parry2d_f64::shape::Capsule;

    const WORLD_SIZE: f64 = 4.0;

    fn world_point() -> impl Strategy<Value = Point2> {
        (0.0..WORLD_SIZE, 0.0..WORLD_SIZE).prop_map(|(x, y)| Point2::new(x, y))
    }

    fn vector_world() -> impl Strategy<Value = Option<VectorWorld>> {
        let segments = prop::collection::vec((world_point(), world_point()), 1..6);
        let triangles = prop::collection::vec((world_point(), world_point(), world_point()), 0..3);
        let rects = prop::collection::vec((world_point(), world_point()), 0..3);
        (segments, triangles, rects).prop_map(|(segments, triangles, rects)| {
            let mut b = VectorWorld::builder();
            for (p, q) in segments {
                b = b.segment(p, q);
            }
            for (p, q, r) in triangles {
                b = b.polygon([p, q, r]);
            }
            for (p, q) in rects {
                b = b.rectangle(p, q);
            }
            b.build().ok()
        })
    }

    /// A grid of resolution `res` and yaw `yaw` covering the disc around the world square with a margin.
    fn covering_geometry(res: f64, yaw: f64) -> GridGeometry {
        let side_m = WORLD_SIZE * SQRT_2 + 4.0 * res;
        let n = (side_m / res).ceil() as usize;
        let half = n as f64 * res / 2.0;
        let centre = Point2::new(WORLD_SIZE / 2.0, WORLD_SIZE / 2.0);
        let (s, c) = yaw.sin_cos();
        let origin = Point2::new(centre.x - (c * half - s * half), centre.y - (s * half + c * half));
        GridGeometry::new(n, n, res, Pose2::new(origin.x, origin.y, yaw)).expect("valid geometry")
    }

    /// The first distance along the ray at which it comes within `radius` of a segment or polygon edge (a capsule cast);
    /// `max_range` if never.
    fn thick_ray_hit(world: &VectorWorld, origin: Point2, angle: f64, radius: f64, max_range: f64) -> f64 {
        let (s, c) = angle.sin_cos();
        let ray = Ray::new(Vector::new(origin.x, origin.y), Vector::new(c, s));
        let mut edges: Vec<(Point2, Point2)> = world.segments().to_vec();
        for poly in world.polygons() {
            edges.extend((0..poly.len()).map(|i| (poly[i], poly[(i + 1) % poly.len()])));
        }
        edges
            .iter()
            .filter_map(|&(a, b)| {
                Capsule::new(Vector::new(a.x, a.y), Vector::new(b.x, b.y), radius).cast_local_ray(&ray, max_range, true)
            })
            .fold(max_range, f64::min)
    }

    proptest! {
        #![proptest_config(config(128))]

        /// Rule, for rays from origins in free cells (diag = one cell diagonal): the grid ray stops no later than the
        /// vector ray (every cell the geometry passes through is occupied), and no earlier than the first point where the
        /// ray comes within one diagonal of the geometry (a blocking cell contains geometry). So when the geometry comes
        /// within a diagonal of the ray only near its hit (not a grazed corner, not a wall seen at a shallow angle or
        /// running alongside the ray: `vector − thick ≤ 2·diag`), grid and vector ranges agree within 2·diag.
        /// Origins in occupied cells lie within a diagonal of the geometry.
        #[test]
        fn vector_casts_agree_with_rasterised_grid(world in vector_world(), res in 0.05f64..0.25, yaw in angle(),
                                                   rays in prop::collection::vec((world_point(), angle()), 16)) {
            let Some(world) = world else { return Ok(()) };
            let geo = covering_geometry(res, yaw);
            let grid = world.rasterise(geo);
            let cfg = RayCastConfig::default();
            let diag = res * SQRT_2;
            let max_range = 2.0 * WORLD_SIZE;
            let eps = 1e-7;
            for &(origin, angle) in &rays {
                if !grid.is_free_at(origin) {
                    let d = world.distance_to_point(origin).unwrap_or(f64::INFINITY);
                    prop_assert!(d <= diag + eps, "origin {origin:?} in an occupied cell {d} m from the geometry");
                    continue;
                }
                let vector = world.cast_ray(origin, angle, max_range).unwrap_or(max_range);
                let on_grid = grid.cast_ray(origin, angle, max_range, &cfg);
                let thick = thick_ray_hit(&world, origin, angle, diag + eps, max_range);
                prop_assert!(on_grid <= vector + eps, "{origin:?} at {angle}: grid {on_grid} beyond vector {vector}");
                prop_assert!(on_grid >= thick - eps, "{origin:?} at {angle}: grid {on_grid} before thick ray {thick}");
                if vector - thick <= 2.0 * diag {
                    prop_assert!((on_grid - vector).abs() <= 2.0 * diag + eps);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------------------
// Range tables against direct casts

proptest! {
    #![proptest_config(config(96))]

    /// Every entry equals the direct cast from its cell centre along its bin centre within half a quantisation step;
    /// look-ups snap to the containing cell and the nearest bin; non-free cells and the outside read 0.
    #[test]
    fn range_table_matches_direct_casts(grid in occupancy_grid(), cfg in raycast_config(), bins in 1usize..48,
                                        max_range in 0.1f64..20.0,
                                        queries in prop::collection::vec((rel_ray(), angle()), 16)) {
        let table_cfg = RangeTableConfig { angle_bins: bins, max_range, raycast: cfg };
        let table = match RangeTable::build(&grid, &table_cfg) {
            Ok(t) => t,
            Err(e) => {
                prop_assert_eq!(grid.free_count(), 0, "unexpected error {}", e);
                return Ok(());
            }
        };
        prop_assert!((table.quantum() - max_range / 65535.0).abs() < 1e-15);
        let mask = grid.block_mask(&cfg);
        let geo = *grid.geometry();
        let tol = table.quantum() / 2.0 + 1e-12 * max_range;
        for iy in 0..grid.height() {
            for ix in 0..grid.width() {
                let centre = geo.cell_center(ix, iy);
                let row = table.cell_row(centre);
                prop_assert_eq!(row.is_some(), grid[(ix, iy)] == Occupancy::Free);
                let Some(row) = row else { continue };
                prop_assert_eq!(row.len(), bins);
                for (b, &code) in row.iter().enumerate() {
                    let direct = mask.cast(centre, table.bin_center(b), max_range);
                    prop_assert!((table.decode(code) - direct).abs() <= tol, "cell ({ix}, {iy}) bin {b}");
                }
            }
        }
        for (ray, heading) in &queries {
            let (p, _, _) = ray.on(&geo);
            let bin = table.bin_of(*heading);
            prop_assert!(angle_diff(table.bin_center(bin), *heading).abs() <= PI / bins as f64 + 1e-12);
            let expected = match (geo.world_to_cell(p), table.cell_row(p)) {
                (Some((ix, iy)), Some(row)) => {
                    prop_assert_eq!(grid[(ix, iy)], Occupancy::Free);
                    table.decode(row[bin])
                }
                _ => 0.0,
            };
            prop_assert_eq!(table.range(p, *heading), expected);
        }
    }
}
