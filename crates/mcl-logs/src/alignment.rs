//! Rigid alignment of trajectories in the plane: the closed-form least-squares SE(2) fit, and the reader of the data
//! folder's `ALIGNMENT_derived.txt` (the transform from a corrected log's frame into a map's frame).
//!
//! The fit is the planar, scale-free case of Horn (1987, "Closed-form solution of absolute orientation using unit
//! quaternions", JOSA A 4(4)) and Umeyama (1991, "Least-squares estimation of transformation parameters between two
//! point patterns", IEEE PAMI 13(4)): with centred points aᵢ = pᵢ − p̄ (to be moved) and bᵢ = qᵢ − q̄ (the target),
//! the rotation minimising Σ‖bᵢ − R(φ) aᵢ‖² is φ = atan2(Σ aᵢ × bᵢ, Σ aᵢ · bᵢ), and the translation t = q̄ − R(φ) p̄.

use crate::error::{LogError, LogErrorKind};
use crate::text::{At, InputLimits, data_tokens, for_each_line, open_input};
use mcl_geometry::{Point2, Pose2};
use serde::{Deserialize, Serialize};
use std::io::BufRead;
use std::path::Path;

/// The rigid transform `T` (as a pose: translation and rotation φ) minimising Σ‖qᵢ − T(pᵢ)‖² over the pairs
/// `(pᵢ, qᵢ)`, or `None` for no pairs or non-finite input. With one pair, or all `pᵢ` (or all `qᵢ`) equal, the
/// rotation is not determined and φ = 0 is returned with the translation that matches the centroids.
///
/// `T(p) = R(φ) p + t`, which is `Pose2::new(t.x, t.y, φ).transform_point(p)`; a pose x is mapped to `T ⊕ x`.
pub fn fit_rigid_2d(pairs: impl IntoIterator<Item = (Point2, Point2)>) -> Option<Pose2> {
    let pairs: Vec<(Point2, Point2)> = pairs.into_iter().collect();
    if pairs.is_empty()
        || pairs.iter().any(|(p, q)| !(p.x.is_finite() && p.y.is_finite() && q.x.is_finite() && q.y.is_finite()))
    {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut px, mut py, mut qx, mut qy) = (0.0, 0.0, 0.0, 0.0);
    for (p, q) in &pairs {
        px += p.x;
        py += p.y;
        qx += q.x;
        qy += q.y;
    }
    let (px, py, qx, qy) = (px / n, py / n, qx / n, qy / n);
    let (mut dot, mut cross) = (0.0, 0.0);
    for (p, q) in &pairs {
        let (ax, ay, bx, by) = (p.x - px, p.y - py, q.x - qx, q.y - qy);
        dot += ax * bx + ay * by;
        cross += ax * by - ay * bx;
    }
    // atan2(0, 0) = 0: the undetermined case gives φ = 0.
    let phi = cross.atan2(dot);
    let (s, c) = phi.sin_cos();
    Some(Pose2::new(qx - (c * px - s * py), qy - (s * px + c * py), phi))
}

/// One line of `ALIGNMENT_derived.txt`: the rigid transform from a corrected log's frame L into a map's frame M,
/// `x_M = cos φ·x_L − sin φ·y_L + tx`, `y_M = sin φ·x_L + cos φ·y_L + ty`, `θ_M = θ_L + φ`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapAlignment {
    /// The map image's file name (`csail.pgm`).
    pub map: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Rotation φ, radians (the file gives degrees).
    pub phi: f64,
    /// Translation x, metres.
    pub tx: f64,
    /// Translation y, metres.
    pub ty: f64,
    /// Any further numeric columns (the file's fit scores), in order.
    pub extra: Vec<f64>,
}

impl MapAlignment {
    /// The transform as a pose, `map_from_log`: a pose x_L of the log's frame is `map_from_log ⊕ x_L` in the map.
    pub fn map_from_log(&self) -> Pose2 {
        Pose2::new(self.tx, self.ty, self.phi)
    }

    /// Whether this line is for the map `name`, given with or without the file extension (`csail` or `csail.pgm`).
    pub fn is_for(&self, name: &str) -> bool {
        self.map == name || self.map.rsplit_once('.').is_some_and(|(stem, _)| stem == name)
    }
}

/// Parses `ALIGNMENT_derived.txt`: `#` comments, then lines `map WxH phi_deg tx_m ty_m [more numbers]`.
pub fn parse_map_alignments(input: impl BufRead, name: &str) -> Result<Vec<MapAlignment>, LogError> {
    parse_map_alignments_with(input, name, &InputLimits::default())
}

/// [`parse_map_alignments`] within `limits` (the longest line and the bytes read).
pub fn parse_map_alignments_with(
    input: impl BufRead,
    name: &str,
    limits: &InputLimits,
) -> Result<Vec<MapAlignment>, LogError> {
    let mut out = Vec::new();
    for_each_line(input, name, limits, |line, text| {
        let Some(t) = data_tokens(text) else { return Ok(()) };
        let at = At { name, line };
        if t.len() < 5 {
            return Err(at.line_err(LogErrorKind::Truncated { expected: 5, found: t.len() }));
        }
        let size_err = || at.err("size", LogErrorKind::Invalid(format!("`{}` is not WIDTHxHEIGHT", t[1])));
        let (w, h) = t[1].split_once(['x', 'X']).ok_or_else(size_err)?;
        let width = w.parse::<u32>().map_err(|_| size_err())?;
        let height = h.parse::<u32>().map_err(|_| size_err())?;
        let phi = at.finite(t[2], "phi_deg")?.to_radians();
        let tx = at.finite(t[3], "tx_m")?;
        let ty = at.finite(t[4], "ty_m")?;
        let extra = t[5..]
            .iter()
            .enumerate()
            .map(|(i, tok)| at.number(tok, &format!("column[{}]", i + 5)))
            .collect::<Result<_, _>>()?;
        out.push(MapAlignment { map: t[0].to_owned(), width, height, phi, tx, ty, extra });
        Ok(())
    })?;
    Ok(out)
}

/// Reads an alignment file (a regular file, see [`crate::open_input`]).
pub fn read_map_alignments_file(path: impl AsRef<Path>) -> Result<Vec<MapAlignment>, LogError> {
    read_map_alignments_file_with(path, &InputLimits::default())
}

/// [`read_map_alignments_file`] within `limits`.
pub fn read_map_alignments_file_with(
    path: impl AsRef<Path>,
    limits: &InputLimits,
) -> Result<Vec<MapAlignment>, LogError> {
    let path = path.as_ref();
    parse_map_alignments_with(open_input(path)?, &path.display().to_string(), limits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_recovers_a_known_transform() {
        let t = Pose2::new(3.0, -2.0, 0.7);
        let pts = [Point2::new(0.0, 0.0), Point2::new(1.0, 0.0), Point2::new(4.0, 2.0), Point2::new(-1.0, 5.0)];
        let fit = fit_rigid_2d(pts.iter().map(|&p| (p, t.transform_point(p)))).unwrap();
        assert!((fit.x - t.x).abs() < 1e-12 && (fit.y - t.y).abs() < 1e-12 && (fit.theta - t.theta).abs() < 1e-12);
    }

    #[test]
    fn fit_degenerate_cases() {
        assert_eq!(fit_rigid_2d(std::iter::empty()), None);
        assert_eq!(fit_rigid_2d([(Point2::new(f64::NAN, 0.0), Point2::new(0.0, 0.0))]), None);
        let one = fit_rigid_2d([(Point2::new(1.0, 2.0), Point2::new(4.0, 6.0))]).unwrap();
        assert_eq!(one, Pose2::new(3.0, 4.0, 0.0));
    }

    #[test]
    fn alignment_file_lines() {
        let text = "# comment\n\
                    intel.pgm 888x848    12.60     15.950   28.400   0.582  0.292\n\
                    csail.pgm 1597x1208 -130 49.8 43.05\n";
        let a = parse_map_alignments(text.as_bytes(), "ALIGNMENT").unwrap();
        assert_eq!(a.len(), 2);
        assert_eq!((a[0].width, a[0].height, a[0].extra.clone()), (888, 848, vec![0.582, 0.292]));
        assert!((a[1].phi - (-130f64).to_radians()).abs() < 1e-15);
        assert!(a[1].is_for("csail") && a[1].is_for("csail.pgm") && !a[1].is_for("intel"));
        let err = parse_map_alignments("x.pgm 12by3 1 2 3\n".as_bytes(), "A").unwrap_err();
        assert_eq!((err.line, err.field.as_deref()), (Some(1), Some("size")));
        let err = parse_map_alignments("x.pgm 1x3 1 2\n".as_bytes(), "A").unwrap_err();
        assert!(matches!(err.kind, LogErrorKind::Truncated { expected: 5, found: 4 }));
    }
}
