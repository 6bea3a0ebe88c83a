//! Scoring an estimated trajectory against a reference (what `mcl evaluate` prints): ATE after an alignment,
//! rotation error, RPE, the relations metric of Kümmerle et al. 2009, the share of time within 0.25 m and 2 m, and
//! the time to converge of global localisation. The metrics are those of [`mcl_logs::metrics`]; this module chooses
//! the frames, pairs the inputs and formats the result.

use mcl_geometry::Pose2;
use mcl_logs::{
    Alignment, Association, Evaluation, EvaluationConfig, Relation, RelationsConfig, RelationsReport, RpeDelta,
    Trajectory, evaluate, relations_error,
};
use serde::Serialize;
use std::fmt::Write as _;

/// How the estimate and the reference are put into one frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub enum Frames {
    /// Both are in one frame.
    Same,
    /// Best-fit rigid alignment of the estimate onto the reference (as ATE tools do).
    BestFit,
    /// The estimate is mapped by this transform into the reference's frame.
    EstimateToReference(Pose2),
    /// The reference is mapped by this transform into the estimate's frame (a map alignment: the reference in a
    /// corrected log's frame, the estimate in the map's).
    ReferenceToEstimate(Pose2),
}

/// Settings of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalSettings {
    /// Frames.
    pub frames: Frames,
    /// Largest time difference between a reference pose and the estimate paired with it, seconds.
    pub tolerance: f64,
    /// Delta of the relative pose error.
    pub rpe: Option<RpeDelta>,
    /// Convergence threshold, metres.
    pub converge_threshold: f64,
    /// Relations time tolerance, seconds.
    pub relations_tolerance: f64,
    /// Added to the estimate's timestamps before matching relations.
    pub relations_time_offset: f64,
}

impl Default for EvalSettings {
    fn default() -> Self {
        Self {
            frames: Frames::Same,
            tolerance: 0.05,
            rpe: Some(RpeDelta::Time(1.0)),
            converge_threshold: 0.5,
            relations_tolerance: 1e-3,
            relations_time_offset: 0.0,
        }
    }
}

/// The result of an evaluation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EvalReport {
    /// ATE, RPE, time within, convergence.
    pub evaluation: Evaluation,
    /// The relations metric, when relations were given and some could be used.
    pub relations: Option<RelationsReport>,
    /// Why the relations metric is missing, if it is.
    pub relations_note: Option<String>,
    /// Seconds from the first reference pose to convergence, when the estimate converged.
    pub time_to_converge_s: Option<f64>,
}

/// Evaluates `estimate` against `reference` (and optional relations).
pub fn evaluate_trajectory(
    estimate: &Trajectory,
    reference: &Trajectory,
    relations: Option<&[Relation]>,
    settings: &EvalSettings,
) -> Result<EvalReport, mcl_logs::MetricsError> {
    let (reference, alignment) = match settings.frames {
        Frames::Same => (reference.clone(), Alignment::None),
        Frames::BestFit => (reference.clone(), Alignment::BestFit),
        Frames::EstimateToReference(t) => (reference.clone(), Alignment::Given(t)),
        Frames::ReferenceToEstimate(t) => (reference.transformed(&t), Alignment::None),
    };
    let config = EvaluationConfig {
        association: Association::ByTimestamp { tolerance: settings.tolerance },
        alignment,
        within: vec![0.25, 2.0],
        convergence_threshold: settings.converge_threshold,
        rpe: settings.rpe,
    };
    let evaluation = evaluate(&reference, estimate, &config)?;
    let (relations, relations_note) = match relations {
        None => (None, None),
        Some(rel) => match relations_error(
            estimate,
            rel,
            &RelationsConfig {
                tolerance: settings.relations_tolerance,
                estimate_time_offset: settings.relations_time_offset,
            },
        ) {
            Ok(r) => (Some(r), None),
            Err(e) => (None, Some(format!("no relation could be used: {e}"))),
        },
    };
    let time_to_converge_s = evaluation.convergence.time_to_converge;
    Ok(EvalReport { evaluation, relations, relations_note, time_to_converge_s })
}

impl EvalReport {
    /// Share of time (0–1) within `d` metres, if computed.
    pub fn within(&self, d: f64) -> Option<f64> {
        self.evaluation.within.iter().find(|(x, _)| (*x - d).abs() < 1e-12).map(|(_, f)| *f)
    }

    /// The report as a text table.
    pub fn table(&self) -> String {
        let e = &self.evaluation;
        let mut s = String::new();
        let mut row = |k: &str, v: String| {
            let _ = writeln!(s, "{k:<32} {v}");
        };
        row("pose pairs", format!("{} of {} reference poses", e.n_pairs, e.n_reference));
        let p = &e.ate.position;
        row(
            "ATE position RMSE",
            format!("{:.3} m (mean {:.3}, median {:.3}, max {:.3})", p.rmse, p.mean, p.median, p.max),
        );
        let h = &e.ate.heading_deg;
        row("ATE rotation RMSE", format!("{:.2}° (mean {:.2}, max {:.2})", h.rmse, h.mean, h.max));
        let t = e.ate.transform;
        row(
            "alignment (estimate → reference)",
            format!("φ {:.3}°, t ({:.3}, {:.3}) m", t.theta.to_degrees(), t.x, t.y),
        );
        if let Some(r) = &e.rpe {
            let delta = match r.delta {
                RpeDelta::Time(d) => format!("{d} s"),
                RpeDelta::Distance(d) => format!("{d} m"),
            };
            row(
                &format!("RPE over {delta}"),
                format!(
                    "translation RMSE {:.3} m (max {:.3}), rotation RMSE {:.2}° (max {:.2})",
                    r.translation.rmse, r.translation.max, r.rotation_deg.rmse, r.rotation_deg.max
                ),
            );
        }
        for (d, f) in &e.within {
            row(&format!("time within {d} m"), format!("{:.1}%", 100.0 * f));
        }
        let c = &e.convergence;
        row(
            "converged (error stays ≤ threshold)",
            match (c.converged_at, c.time_to_converge) {
                (Some(at), Some(dt)) => format!("at t = {at:.3} s, {dt:.1} s after the first reference pose"),
                _ => format!("no (final error {:.3} m)", c.final_error),
            },
        );
        if let Some(r) = &self.relations {
            row(
                "relations (Kümmerle et al. 2009)",
                format!(
                    "{} of {} used: translation {:.4} ± {:.4} m, rotation {:.3} ± {:.3}°",
                    r.n_used,
                    r.n_relations,
                    r.translation.mean,
                    r.translation.std,
                    r.rotation_deg.mean,
                    r.rotation_deg.std
                ),
            );
        } else if let Some(n) = &self.relations_note {
            row("relations (Kümmerle et al. 2009)", n.clone());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shifted_estimate_has_the_shift_as_error_unless_aligned() {
        let reference = Trajectory::from_poses(
            (0..20).map(|i| (i as f64, Pose2::new(i as f64 * 0.5, (i as f64 * 0.3).sin(), 0.1 * i as f64))),
        );
        let shift = Pose2::new(0.3, -0.4, 0.0);
        let estimate = reference.transformed(&shift);
        let r = evaluate_trajectory(&estimate, &reference, None, &EvalSettings::default()).unwrap();
        assert!((r.evaluation.ate.position.rmse - 0.5).abs() < 1e-9);
        assert_eq!(r.within(0.25), Some(0.0));
        assert_eq!(r.within(2.0), Some(1.0));
        assert!(r.evaluation.convergence.converged_at.is_none());
        let aligned = evaluate_trajectory(
            &estimate,
            &reference,
            None,
            &EvalSettings { frames: Frames::BestFit, ..Default::default() },
        )
        .unwrap();
        assert!(aligned.evaluation.ate.position.rmse < 1e-9);
        let given = EvalSettings { frames: Frames::EstimateToReference(shift.inverse()), ..Default::default() };
        assert!(evaluate_trajectory(&estimate, &reference, None, &given).unwrap().evaluation.ate.position.max < 1e-9);
        let other_way = EvalSettings { frames: Frames::ReferenceToEstimate(shift), ..Default::default() };
        let r = evaluate_trajectory(&estimate, &reference, Some(&[]), &other_way).unwrap();
        assert!(r.evaluation.ate.position.max < 1e-9);
        assert!(r.relations.is_none() && r.relations_note.is_some());
        assert!(r.table().contains("ATE position RMSE"));
    }
}
