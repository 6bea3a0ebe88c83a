//! Checks the beam angles of the CMU Wean Hall logs against the data, since `instruct.txt` says only that the 180
//! beams span 180° from right to left.
//!
//! Two measurements, both on straight walls fitted (total least squares) to the rightmost and leftmost 45 beams:
//!
//! 1. **Increment.** In a corridor both walls are parallel. A wrong increment scales all beam angles and so turns the
//!    left wall against the right one; the mean angle between the two fitted walls is printed for candidate
//!    increments, and the one where it crosses zero.
//! 2. **First beam angle.** When the robot drives straight, a wall's distance d from the laser changes by
//!    −L·cos α (L the distance travelled, α the wall normal's true angle in the laser's frame). Comparing that with
//!    the normal angle measured from the scan gives the constant c to add to the assumed angles; it is printed as
//!    the median over many scan pairs, separately for right and left walls: with the right increment both sides
//!    need the same correction.
//!
//! Run: `cargo run -p mcl-logs --release --example cmu_beam_angles [DATA_DIR [MIN_TRAVEL_M]]` (defaults
//! the repository's `data/` and 1.5 m).

use mcl_logs::{CmuConfig, LaserScan, read_cmu_file};
use std::f64::consts::PI;
use std::path::PathBuf;

/// A line fitted to scan points: unit normal angle `alpha` (pointing away from the laser), distance `d`, and the RMS
/// of the perpendicular residuals.
#[derive(Clone, Copy, Debug)]
struct Wall {
    alpha: f64,
    d: f64,
    rms: f64,
}

fn fit_wall(scan: &LaserScan, beams: std::ops::RangeInclusive<usize>, angle_min: f64, inc: f64) -> Option<Wall> {
    let mut pts = Vec::new();
    for i in beams {
        let r = scan.ranges[i];
        if !(r.is_finite() && r < 8.0) {
            return None;
        }
        let a = angle_min + i as f64 * inc;
        pts.push((r * a.cos(), r * a.sin()));
    }
    let n = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |(x, y), p| (x + p.0 / n, y + p.1 / n));
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in &pts {
        sxx += (x - mx) * (x - mx) / n;
        sxy += (x - mx) * (y - my) / n;
        syy += (y - my) * (y - my) / n;
    }
    // Direction of largest spread; the normal is perpendicular to it.
    let dir = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    let mut alpha = dir + PI / 2.0;
    let mut d = mx * alpha.cos() + my * alpha.sin();
    if d < 0.0 {
        alpha += PI;
        d = -d;
    }
    let alpha = (alpha + PI).rem_euclid(2.0 * PI) - PI;
    let minor = 0.5 * (sxx + syy) - (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
    Some(Wall { alpha, d, rms: minor.max(0.0).sqrt() })
}

const RIGHT: std::ops::RangeInclusive<usize> = 0..=44;
const LEFT: std::ops::RangeInclusive<usize> = 135..=179;
const MAX_RMS: f64 = 0.015;

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() { f64::NAN } else { v[v.len() / 2] }
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../data")));
    let min_travel: f64 = std::env::args().nth(2).and_then(|v| v.parse().ok()).unwrap_or(1.5);
    let mut scans = Vec::new();
    for i in 1..=4 {
        let path = dir.join(format!("cmu_wean_hall/robotdata{i}.log.gz"));
        let config = CmuConfig { angle_min: -PI / 2.0, angle_increment: PI / 180.0, ..CmuConfig::default() };
        let log = match read_cmu_file(&path, &config) {
            Ok(log) => log,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        scans.push(log.scans().cloned().collect::<Vec<_>>());
    }

    println!("1. Increment: mean angle between the right and left walls (parallel walls give 0)");
    let mut curve = Vec::new();
    for inc_deg in [0.99, 0.995, 1.0, 180.0 / 179.0, 1.01] {
        let inc = f64::to_radians(inc_deg);
        let angle_min = -89.5 * inc; // symmetric: the first beam's angle does not change the angle between walls
        let mut between = Vec::new();
        for scan in scans.iter().flatten() {
            let (Some(r), Some(l)) = (fit_wall(scan, RIGHT, angle_min, inc), fit_wall(scan, LEFT, angle_min, inc))
            else {
                continue;
            };
            // Parallel walls on both sides have opposite normals.
            let dev = wrap(l.alpha - r.alpha - PI);
            if r.rms < MAX_RMS && l.rms < MAX_RMS && dev.abs() < 3f64.to_radians() {
                between.push(dev.to_degrees());
            }
        }
        let mean = between.iter().sum::<f64>() / between.len() as f64;
        let sd = (between.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / between.len() as f64).sqrt();
        let se = sd / (between.len() as f64).sqrt();
        println!(
            "   increment {inc_deg:.5}°: {} corridor scans, mean {mean:+.3}° ± {se:.3}° (s.e.), median {:+.3}°",
            between.len(),
            median(between.clone())
        );
        curve.push((inc_deg, mean));
    }
    for w in curve.windows(2) {
        let ((a, fa), (b, fb)) = (w[0], w[1]);
        if fa.signum() != fb.signum() {
            println!("   zero crossing at increment ≈ {:.4}°", a + (b - a) * fa / (fa - fb));
        }
    }

    println!("2. First beam angle, from walls seen while driving straight");
    for (label, inc) in [("1°", PI / 180.0), ("180°/179", PI / 179.0)] {
        let angle_min = -PI / 2.0;
        let mut by_side = [Vec::new(), Vec::new()];
        for log in &scans {
            for k in 0..log.len() {
                // The first later scan at least `min_travel` further along a straight drive (heading within 0.25°).
                let start = &log[k];
                let mut end = None;
                for later in &log[k + 1..] {
                    if wrap(later.odom_pose.theta - start.odom_pose.theta).abs() > 0.25f64.to_radians() {
                        break;
                    }
                    if later.odom_pose.distance(&start.odom_pose) >= min_travel {
                        end = Some(later);
                        break;
                    }
                }
                let Some(end) = end else { continue };
                let moved = start.odom_pose.between(&end.odom_pose);
                let l = moved.x;
                if moved.y.abs() > 0.05 * l {
                    continue;
                }
                for (side_idx, side) in [RIGHT, LEFT].into_iter().enumerate() {
                    let (Some(a), Some(b)) =
                        (fit_wall(start, side.clone(), angle_min, inc), fit_wall(end, side, angle_min, inc))
                    else {
                        continue;
                    };
                    let same_wall = wrap(a.alpha - b.alpha).abs() < 1f64.to_radians() && (a.d - b.d).abs() < 0.3;
                    if !(same_wall && a.rms < MAX_RMS && b.rms < MAX_RMS && (a.alpha.abs() - PI / 2.0).abs() < 0.2) {
                        continue;
                    }
                    // Δd = −L cos(α_measured + c): solve for c on the branch of the measured normal's sign.
                    let cos_true = (-(b.d - a.d) / l).clamp(-1.0, 1.0);
                    let alpha_true = a.alpha.signum() * cos_true.acos();
                    by_side[side_idx].push(wrap(alpha_true - a.alpha).to_degrees());
                }
            }
        }
        let [right, left] = by_side;
        let (nr, nl) = (right.len(), left.len());
        let spread = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let (sr, sl) = (spread(&right), spread(&left));
        let (mr, ml) = (median(right), median(left));
        println!(
            "   first beam −90°, increment {label}: correction c, median over {nr} right-wall pairs {mr:+.3}° \
             (sd {sr:.2}°), over {nl} left-wall pairs {ml:+.3}° (sd {sl:.2}°)"
        );
    }
}
