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
    /// How the poses were paired: `timestamp`, or `scan order` when the reference's timestamps cannot pair them
    /// one to one ([`coarse_timestamps`]).
    pub pairing: String,
    /// The frames as given (what the table's alignment line reports).
    pub frames: Frames,
    /// Reasons not to trust the figures (each a sentence; `mcl evaluate` prints them as warnings).
    pub warnings: Vec<String>,
}

/// ATE above which, with an RPE [`ATE_OVER_RPE`] times smaller, the trajectories are taken to be in different
/// frames (or the estimate to follow the right path at the wrong place), metres.
pub const FRAME_WARNING_ATE: f64 = 1.0;

/// The ratio of ATE to translational RPE beyond which [`FRAME_WARNING_ATE`] applies. The errors of a filter's
/// consecutive poses are only partly correlated, so a filter that tracks has an ATE of a few times its RPE over
/// a second (about 2 on the data folder's logs); an ATE twenty times the RPE is an offset that every pose
/// shares: a frame (or an alignment) missing, or a converged filter at a wrong place.
pub const ATE_OVER_RPE: f64 = 20.0;

/// Why a trajectory's timestamps cannot pair it with another one to one, if they cannot: more than 1% of its
/// poses share their timestamp with an earlier pose (the corrected CSAIL log, for one, has 2 distinct timestamps
/// over 406 scans), so pairing by time would give many poses the same partner.
pub fn coarse_timestamps(t: &Trajectory) -> Option<String> {
    let mut times: Vec<f64> = t.timestamps().collect();
    times.sort_by(f64::total_cmp);
    let n = times.len();
    times.dedup();
    let repeated = n - times.len();
    (repeated * 100 > n)
        .then(|| format!("{} distinct timestamps over {n} poses ({repeated} repeat an earlier one)", times.len()))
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
    let mut warnings = Vec::new();
    let (association, pairing) = match coarse_timestamps(&reference) {
        None => (Association::ByTimestamp { tolerance: settings.tolerance }, "timestamp"),
        Some(why) if reference.len() == estimate.len() => {
            warnings.push(format!(
                "the reference's timestamps cannot pair poses one to one ({why}): poses paired by scan order \
                 instead (both have {} poses)",
                reference.len()
            ));
            (Association::ByIndex, "scan order")
        }
        Some(why) => {
            return Err(mcl_logs::MetricsError::Association(format!(
                "the reference's timestamps cannot pair poses one to one ({why}), and pairing by scan order needs \
                 as many estimated poses as reference poses ({} against {}); give a reference with finer \
                 timestamps (for a corrected CARMEN log, its join file)",
                estimate.len(),
                reference.len()
            )));
        }
    };
    let config = EvaluationConfig {
        association,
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
    if let Some(rpe) = &evaluation.rpe {
        let (ate, rpe) = (evaluation.ate.position.rmse, rpe.translation.rmse);
        if ate > FRAME_WARNING_ATE && ate > ATE_OVER_RPE * rpe {
            warnings.push(format!(
                "ATE {ate:.3} m is {:.0} times the RPE ({rpe:.3} m): the estimate moves like the reference but \
                 lies elsewhere; are the two in different frames (--align best-fit, transform:... or \
                 map-alignment:...)? Else the filter tracked a wrong place",
                ate / rpe.max(1e-12)
            ));
        }
    }
    Ok(EvalReport {
        evaluation,
        relations,
        relations_note,
        time_to_converge_s,
        pairing: pairing.to_string(),
        frames: settings.frames,
        warnings,
    })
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
        let shown = |t: Pose2| format!("φ {:.3}°, t ({:.3}, {:.3}) m", t.theta.to_degrees(), t.x, t.y);
        match self.frames {
            Frames::ReferenceToEstimate(t) => row("alignment (reference → map)", shown(t)),
            _ => row("alignment (estimate → reference)", shown(e.ate.transform)),
        }
        row("pairing", format!("by {}", self.pairing));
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
        match (c.converged_at, c.time_to_converge) {
            // Within the threshold from the first paired pose on: a tracking run, nothing converged.
            (Some(_), Some(dt)) if dt <= 0.0 => {
                row("tracking (error ≤ threshold)", "from the first pose to the last".to_string())
            }
            (Some(at), Some(dt)) => row(
                "converged (error stays ≤ threshold)",
                format!("at t = {at:.3} s, {dt:.1} s after the first reference pose"),
            ),
            _ => row("converged (error stays ≤ threshold)", format!("no (final error {:.3} m)", c.final_error)),
        }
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

/// A group of end poses of global localisation runs that agree (see [`best_fitting_cluster`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PoseCluster {
    /// The pose of the cluster's best-fitting member, which the others are within reach of.
    pub leader: Pose2,
    /// Mean scan fit of the members.
    pub mean_fit: f64,
    /// Indices of the members in the input.
    pub members: Vec<usize>,
}

/// Where runs without a reference should end: the end poses `(pose, scan fit)` of many runs are grouped, each pose
/// (best fit first) joining the first group whose leading pose is within `radius` metres and `max_heading` radians,
/// else leading a new group; the group where the most runs end with a fit of at least `good_fit` is returned (ties:
/// the higher mean fit). A scan-fit threshold alone passes runs that end at a wrong pose that happens to fit (a
/// cluttered room, a corridor's twin); many independent runs ending at one well-fitting place is stronger evidence of
/// the true pose, though not proof (runs that share a bias agree too). `None` when no run reaches `good_fit`.
pub fn best_fitting_cluster(
    ends: &[(Pose2, f64)],
    radius: f64,
    max_heading: f64,
    good_fit: f64,
) -> Option<PoseCluster> {
    let mut order: Vec<usize> = (0..ends.len()).filter(|&i| ends[i].1.is_finite()).collect();
    order.sort_by(|&a, &b| ends[b].1.total_cmp(&ends[a].1).then(a.cmp(&b)));
    let mut clusters: Vec<PoseCluster> = Vec::new();
    for i in order {
        let (pose, fit) = ends[i];
        let near = |c: &&mut PoseCluster| {
            c.leader.distance(&pose) <= radius
                && mcl_geometry::wrap_angle(c.leader.theta - pose.theta).abs() <= max_heading
        };
        match clusters.iter_mut().find(|c| near(c)) {
            Some(c) => {
                let n = c.members.len() as f64;
                c.mean_fit = (c.mean_fit * n + fit) / (n + 1.0);
                c.members.push(i);
            }
            None => clusters.push(PoseCluster { leader: pose, mean_fit: fit, members: vec![i] }),
        }
    }
    let good = |c: &PoseCluster| c.members.iter().filter(|&&i| ends[i].1 >= good_fit).count();
    clusters.into_iter().filter(|c| good(c) > 0).max_by(|a, b| {
        good(a).cmp(&good(b)).then(a.mean_fit.total_cmp(&b.mean_fit)).then(b.members[0].cmp(&a.members[0]))
    })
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

    #[test]
    fn the_best_fitting_cluster_is_where_most_runs_fit_well_with_one_heading() {
        let p = Pose2::new;
        let ends = [
            (p(10.0, 5.0, 0.0), 0.92),
            (p(10.3, 5.1, 0.1), 0.90),
            (p(10.0, 5.0, 3.1), 0.95), // the same place turned around: another cluster
            (p(30.0, 5.0, 0.0), 0.99), // the best fit, alone
            (p(20.0, 5.0, 0.0), 0.85),
            (p(20.2, 5.0, 0.0), 0.86),
            (p(20.1, 4.9, 0.0), 0.84),
            (p(20.1, 5.1, 0.0), 0.50),
            (p(9.8, 4.9, -0.1), 0.91),
            (p(0.0, 0.0, 0.0), f64::NAN),
        ];
        // Three good runs at (10, 5, 0°) and three at (20, 5, 0°): the higher mean fit decides.
        let c = best_fitting_cluster(&ends, 1.0, 0.5, 0.8).unwrap();
        assert_eq!(c.members, vec![0, 8, 1]);
        assert!((c.mean_fit - 0.91).abs() < 1e-12);
        assert_eq!(c.leader, ends[0].0);
        // With a stricter threshold only the lone best run and the (10, 5) group qualify; the group has more.
        assert_eq!(best_fitting_cluster(&ends, 1.0, 0.5, 0.905).unwrap().members, vec![0, 8, 1]);
        assert_eq!(best_fitting_cluster(&ends, 1.0, 0.5, 0.93).unwrap().members, vec![3]);
        assert_eq!(best_fitting_cluster(&ends, 1.0, 0.5, 0.999), None);
        // Without a heading limit the turned-around run joins (and leads) the group.
        assert_eq!(best_fitting_cluster(&ends, 1.0, 4.0, 0.8).unwrap().members, vec![2, 0, 8, 1]);
        // The (20, 5) group with a fourth good run wins on numbers although its mean fit is lower.
        let mut more = ends.to_vec();
        more[7].1 = 0.81;
        assert_eq!(best_fitting_cluster(&more, 1.0, 0.5, 0.8).unwrap().members, vec![5, 4, 6, 7]);
    }
}
