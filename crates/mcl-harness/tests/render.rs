//! Pictures of localisation runs: where each part of a scene is drawn, its legend, scale bar and stamp; crops in
//! the world frame; animated GIFs.

use image::Rgb;
use mcl_geometry::{GridGeometry, Occupancy, OccupancyGrid, Point2, Pose2};
use mcl_harness::render::{ESTIMATE, GifWriter, PARTICLE, Renderer, SCAN, Scene, crop};
fn room() -> OccupancyGrid {
    let geo = GridGeometry::new(100, 60, 0.1, Pose2::IDENTITY).unwrap();
    let mut g = OccupancyGrid::filled(geo, Occupancy::Free);
    for i in 0..100 {
        g[(i, 0)] = Occupancy::Occupied;
        g[(i, 59)] = Occupancy::Occupied;
    }
    g
}

#[test]
fn scenes_draw_their_parts_where_they_belong() {
    let r = Renderer::new(&room(), 500);
    assert_eq!(r.size(), (500, 300));
    let particles = [Pose2::new(2.0, 3.0, 0.0); 5];
    let ends = [Point2::new(6.0, 4.0)];
    let scene = Scene {
        particles: &particles,
        scan: Some(&ends),
        estimate: Some(Pose2::new(8.0, 3.0, 0.0)),
        stamp: "step 7".into(),
        ..Default::default()
    };
    let img = r.draw(&scene).unwrap();
    // World (2, 3) is pixel (100, 150); the estimate at (8, 3) is pixel (400, 150).
    assert_eq!(*img.get_pixel(100, 150), PARTICLE);
    assert_eq!(*img.get_pixel(400, 150), ESTIMATE);
    // The scan end point at (6, 4) is pixel (300, 100).
    assert_eq!(*img.get_pixel(300, 100), SCAN);
    // The bottom wall is dark, the free space white.
    assert!(img.get_pixel(250, 298).0[0] < 100);
    assert_eq!(*img.get_pixel(250, 100), Rgb([255, 255, 255]));
    // The legend (top left) has a particle dot and an estimate disc; the picture has 50 pixels per metre, so
    // the scale bar (bottom left, at most a quarter of the width) is 2 m = 100 pixels of black above the wall; the stamp's
    // text (top right) is dark on its white box.
    let count = |x0: u32, x1: u32, y0: u32, y1: u32, c: Rgb<u8>| {
        (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).filter(|&(x, y)| *img.get_pixel(x, y) == c).count()
    };
    assert_eq!(r.pixels_per_metre(), 50.0);
    assert!(count(0, 150, 0, 60, PARTICLE) > 0 && count(0, 150, 0, 60, ESTIMATE) > 10);
    let black = Rgb([0, 0, 0]);
    let bar_rows: Vec<usize> = (250..290).map(|y| count(0, 200, y, y + 1, black)).collect();
    assert_eq!(*bar_rows.iter().max().unwrap(), 100, "{bar_rows:?}");
    assert!((0..30).flat_map(|y| (420..500).map(move |x| (x, y))).any(|(x, y)| img.get_pixel(x, y).0[0] < 100));
}

#[test]
fn crops_keep_the_world_frame() {
    let map = room();
    let c = crop(&map, Point2::new(5.0, 0.5), 1.0).unwrap();
    assert_eq!((c.width(), c.height()), (20, 15));
    assert_eq!(c.at_world(Point2::new(5.05, 0.05)), Some(&Occupancy::Occupied));
    assert_eq!(c.at_world(Point2::new(5.05, 0.55)), Some(&Occupancy::Free));
    assert!(crop(&map, Point2::new(50.0, 50.0), 1.0).is_none());
}

#[test]
fn gif_frames_are_written_and_decodable() {
    let dir = tempfile::Builder::new().prefix("mcl-render-").tempdir().unwrap();
    let path = dir.path().join("a.gif");
    let r = Renderer::new(&room(), 200);
    let mut gif = GifWriter::create(&path, 100).unwrap();
    for k in 0..3 {
        let p = [Pose2::new(1.0 + k as f64, 3.0, 0.0)];
        gif.push(&r.draw(&Scene { particles: &p, ..Default::default() }).unwrap()).unwrap();
    }
    assert_eq!(gif.frames(), 3);
    gif.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert!(bytes.starts_with(b"GIF89a"));
    let first = image::load_from_memory(&bytes).unwrap();
    assert_eq!((first.width(), first.height()), (200, 120));
}

#[test]
fn a_grey_image_paints_the_free_space_and_leaves_the_walls() {
    // A ramp of brightness along x over the room (1 at the left, 0 at the right), registered to the same frame but
    // half as fine, and covering only the room's left 8 m.
    let geo = GridGeometry::new(40, 30, 0.2, Pose2::IDENTITY).unwrap();
    let ramp = mcl_geometry::Grid::from_vec(geo, (0..30 * 40).map(|i| 1.0 - (i % 40) as f32 / 39.0).collect()).unwrap();
    let r = Renderer::new(&room(), 500).over_brightness(&ramp);
    let img = r.draw(&Scene::default()).unwrap();
    // Pixel (395, 150) is world (7.9, 3.0): mosaic column 39, brightness 0 → 60; pixel (200, 150) is world (4.0,
    // 3.0), column 20 → 60 + 195 · 19/39.
    assert_eq!(*img.get_pixel(395, 150), Rgb([60, 60, 60]));
    let mid = (60.0 + 195.0 * (1.0 - 20.0 / 39.0f64)).round() as u8;
    let got = img.get_pixel(200, 150).0[0];
    assert!(got.abs_diff(mid) <= 1, "{got} vs {mid}");
    // Beyond the image the map's white stays; the walls stay dark.
    assert_eq!(*img.get_pixel(450, 150), Rgb([255, 255, 255]));
    assert!(img.get_pixel(200, 298).0[0] < 60);
}
