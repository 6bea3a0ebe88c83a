//! Rigid transforms in 3-D and the transform tree of a bag's `/tf` and `/tf_static` messages: chains between two
//! frames, their projection to the plane, and the odometry pose over time from a chain with moving links.

use mcl_geometry::Pose2;
use std::collections::{BTreeMap, BTreeSet, VecDeque};

/// A rigid transform `parent_from_child`: rotation (unit quaternion `x, y, z, w`) then translation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Transform3 {
    pub translation: [f64; 3],
    pub rotation: [f64; 4],
}

fn quat_mul(a: [f64; 4], b: [f64; 4]) -> [f64; 4] {
    let [ax, ay, az, aw] = a;
    let [bx, by, bz, bw] = b;
    [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ]
}

impl Transform3 {
    pub const IDENTITY: Transform3 = Transform3 { translation: [0.0; 3], rotation: [0.0, 0.0, 0.0, 1.0] };

    /// A transform from a message's translation and rotation; the rotation is normalized. `None` when a value is
    /// not finite or the quaternion is (nearly) zero.
    pub fn new(translation: [f64; 3], rotation: [f64; 4]) -> Option<Self> {
        let norm = rotation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(translation.iter().all(|v| v.is_finite()) && norm.is_finite() && norm > 1e-9) {
            return None;
        }
        Some(Self { translation, rotation: rotation.map(|v| v / norm) })
    }

    /// The rotation matrix, row-major.
    pub fn matrix(&self) -> [[f64; 3]; 3] {
        let [x, y, z, w] = self.rotation;
        [
            [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
            [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
            [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
        ]
    }

    fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let m = self.matrix();
        [0, 1, 2].map(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
    }

    /// `self ∘ other`: applies `other` first (`a_from_b ∘ b_from_c = a_from_c`).
    pub fn compose(&self, other: &Transform3) -> Transform3 {
        let r = self.rotate(other.translation);
        Transform3 {
            translation: [0, 1, 2].map(|i| self.translation[i] + r[i]),
            rotation: quat_mul(self.rotation, other.rotation),
        }
    }

    pub fn inverse(&self) -> Transform3 {
        let [x, y, z, w] = self.rotation;
        let conj = Transform3 { translation: [0.0; 3], rotation: [-x, -y, -z, w] };
        let t = conj.rotate(self.translation);
        Transform3 { translation: t.map(|v| -v), rotation: conj.rotation }
    }

    /// Linear interpolation of the translation and normalized linear interpolation of the rotation (shortest
    /// way), `f` in `[0, 1]`.
    pub fn interpolate(&self, other: &Transform3, f: f64) -> Transform3 {
        let dot: f64 = (0..4).map(|i| self.rotation[i] * other.rotation[i]).sum();
        let sign = if dot < 0.0 { -1.0 } else { 1.0 };
        let q: [f64; 4] = [0, 1, 2, 3].map(|i| self.rotation[i] + f * (sign * other.rotation[i] - self.rotation[i]));
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        Transform3 {
            translation: [0, 1, 2].map(|i| self.translation[i] + f * (other.translation[i] - self.translation[i])),
            rotation: if norm > 0.0 { q.map(|v| v / norm) } else { self.rotation },
        }
    }

    /// The projection to the plane: `x`, `y` and the heading of the child's x axis.
    pub fn to_pose2(self) -> Pose2 {
        let m = self.matrix();
        Pose2::new(self.translation[0], self.translation[1], m[1][0].atan2(m[0][0]))
    }
}

/// A frame name as compared: without the leading `/` that ROS 1 names sometimes carry.
pub(crate) fn frame_name(name: &str) -> &str {
    name.trim_start_matches('/')
}

/// One step of a chain: the edge `(parent, child)`, walked from parent to child (`forward`) or back.
#[derive(Clone, Debug)]
pub(crate) struct Step {
    pub edge: (String, String),
    pub forward: bool,
    pub dynamic: bool,
}

/// The samples of a moving link: `(stamp, storage position, value)`.
type Series = Vec<(f64, u64, Transform3)>;

/// The transforms of a bag: the latest value of each static edge (`/tf_static`) and the time series of each
/// dynamic edge (`/tf`), in time order.
#[derive(Clone, Debug, Default)]
pub(crate) struct TfTree {
    statics: BTreeMap<(String, String), Transform3>,
    dynamics: BTreeMap<(String, String), Series>,
}

impl TfTree {
    /// Adds a transform `parent_from_child`; `seq` orders equal stamps by storage order.
    pub fn add(&mut self, parent: &str, child: &str, stamp: f64, seq: u64, t: Transform3, is_static: bool) {
        let key = (frame_name(parent).to_owned(), frame_name(child).to_owned());
        if is_static {
            self.statics.insert(key, t);
        } else {
            self.dynamics.entry(key).or_default().push((stamp, seq, t));
        }
    }

    /// Puts every dynamic edge's samples in time order; call once after the last [`TfTree::add`].
    pub fn finish(&mut self) {
        for series in self.dynamics.values_mut() {
            series.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
    }

    /// Every frame named, sorted.
    pub fn frames(&self) -> Vec<String> {
        let mut set = BTreeSet::new();
        for (p, c) in self.statics.keys().chain(self.dynamics.keys()) {
            set.insert(p.clone());
            set.insert(c.clone());
        }
        set.into_iter().collect()
    }

    pub fn has_frame(&self, frame: &str) -> bool {
        let f = frame_name(frame);
        self.statics.keys().chain(self.dynamics.keys()).any(|(p, c)| p == f || c == f)
    }

    /// The shortest chain from `from` to `to` (breadth first), through static edges alone when such a chain
    /// exists, else through any edges. An empty chain when the two are the same frame.
    pub fn chain(&self, from: &str, to: &str) -> Option<Vec<Step>> {
        let (from, to) = (frame_name(from), frame_name(to));
        if from == to {
            return Some(Vec::new());
        }
        self.search(from, to, false).or_else(|| self.search(from, to, true))
    }

    fn search(&self, from: &str, to: &str, with_dynamic: bool) -> Option<Vec<Step>> {
        let mut edges: Vec<(&(String, String), bool)> = self.statics.keys().map(|k| (k, false)).collect();
        if with_dynamic {
            edges.extend(self.dynamics.keys().filter(|k| !self.statics.contains_key(*k)).map(|k| (k, true)));
        }
        let mut came_from: BTreeMap<&str, Option<Step>> = BTreeMap::new();
        came_from.insert(from, None);
        let mut queue = VecDeque::from([from]);
        while let Some(frame) = queue.pop_front() {
            if frame == to {
                let mut steps = Vec::new();
                let mut at = to;
                while let Some(Some(step)) = came_from.get(at) {
                    at = if step.forward { step.edge.0.as_str() } else { step.edge.1.as_str() };
                    steps.push(step.clone());
                }
                steps.reverse();
                return Some(steps);
            }
            for &(edge, dynamic) in &edges {
                let (next, forward) = if edge.0 == frame {
                    (edge.1.as_str(), true)
                } else if edge.1 == frame {
                    (edge.0.as_str(), false)
                } else {
                    continue;
                };
                if !came_from.contains_key(next) {
                    came_from.insert(next, Some(Step { edge: edge.clone(), forward, dynamic }));
                    queue.push_back(next);
                }
            }
        }
        None
    }

    /// The value of a step's edge at `t` (dynamic edges interpolated between the samples around `t`; `None`
    /// outside them), walked in the step's direction. With `t = None`, a dynamic edge's first sample.
    fn step_value(&self, step: &Step, t: Option<f64>) -> Option<Transform3> {
        let value = if step.dynamic {
            let series = self.dynamics.get(&step.edge)?;
            match t {
                None => series.first()?.2,
                Some(t) => interpolate_series(series, t)?,
            }
        } else {
            *self.statics.get(&step.edge)?
        };
        Some(if step.forward { value } else { value.inverse() })
    }

    /// The transform `from_frame ← to_frame` of a chain at `t` (see [`TfTree::step_value`]).
    pub fn chain_value(&self, steps: &[Step], t: Option<f64>) -> Option<Transform3> {
        steps.iter().try_fold(Transform3::IDENTITY, |acc, s| Some(acc.compose(&self.step_value(s, t)?)))
    }

    /// The chain's value at the stamps of its moving link with the most samples, where every moving link of the
    /// chain is known: `(stamp, storage position of the sample, value)` in time order. Empty when the chain has no moving link.
    pub fn chain_series(&self, steps: &[Step]) -> Vec<(f64, u64, Transform3)> {
        let Some(primary) = steps
            .iter()
            .filter(|s| s.dynamic)
            .filter_map(|s| self.dynamics.get(&s.edge))
            .max_by_key(|series| series.len())
        else {
            return Vec::new();
        };
        primary.iter().filter_map(|&(t, seq, _)| Some((t, seq, self.chain_value(steps, Some(t))?))).collect()
    }
}

/// The series' value at `t`, linearly interpolated between the last sample at or before `t` and the next one;
/// `None` outside the samples.
fn interpolate_series(series: &[(f64, u64, Transform3)], t: f64) -> Option<Transform3> {
    let after = series.partition_point(|s| s.0 <= t);
    let before = after.checked_sub(1)?;
    let (t0, _, a) = series[before];
    if t0 == t {
        return Some(a);
    }
    let (t1, _, b) = *series.get(after)?;
    Some(a.interpolate(&b, (t - t0) / (t1 - t0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn yaw(theta: f64) -> [f64; 4] {
        [0.0, 0.0, (theta / 2.0).sin(), (theta / 2.0).cos()]
    }

    fn close(a: Pose2, b: Pose2) -> bool {
        (a.x - b.x).abs() < 1e-12
            && (a.y - b.y).abs() < 1e-12
            && mcl_geometry::pose::angle_diff(a.theta, b.theta).abs() < 1e-12
    }

    #[test]
    fn planar_transforms_compose_as_poses() {
        let a = Transform3::new([1.0, 2.0, 0.5], yaw(0.3)).unwrap();
        let b = Transform3::new([-0.5, 0.25, 0.0], yaw(-1.2)).unwrap();
        let pa = a.to_pose2();
        let pb = b.to_pose2();
        assert!(close(a.compose(&b).to_pose2(), pa.compose(&pb)));
        assert!(close(a.inverse().to_pose2(), pa.inverse()));
        assert!(close(a.compose(&a.inverse()).to_pose2(), Pose2::IDENTITY));
    }

    #[test]
    fn unnormalized_and_degenerate_quaternions() {
        let t = Transform3::new([0.0; 3], yaw(1.0).map(|v| v * 3.0)).unwrap();
        assert!((t.to_pose2().theta - 1.0).abs() < 1e-12);
        assert!(Transform3::new([0.0; 3], [0.0; 4]).is_none());
        assert!(Transform3::new([f64::NAN, 0.0, 0.0], yaw(0.0)).is_none());
    }

    #[test]
    fn chains_prefer_static_edges_and_walk_edges_backwards() {
        let mut tf = TfTree::default();
        let t = |x: f64, th: f64| Transform3::new([x, 0.0, 0.0], yaw(th)).unwrap();
        tf.add("/base_link", "laser_mount", 0.0, 0, t(0.2, FRAC_PI_2), true);
        tf.add("laser_mount", "laser", 0.0, 1, t(0.1, 0.0), true);
        tf.add("odom", "base_link", 0.0, 2, t(1.0, 0.0), false);
        tf.add("odom", "base_link", 1.0, 3, t(3.0, 0.0), false);
        tf.finish();
        let chain = tf.chain("base_link", "laser").unwrap();
        assert_eq!(chain.len(), 2);
        let p = tf.chain_value(&chain, None).unwrap().to_pose2();
        assert!(close(p, Pose2::new(0.2, 0.1, FRAC_PI_2)), "{p:?}");
        // Backwards: the laser's frame to the robot's.
        let back = tf.chain_value(&tf.chain("laser", "base_link").unwrap(), None).unwrap().to_pose2();
        assert!(close(back, Pose2::new(0.2, 0.1, FRAC_PI_2).inverse()));
        // Through the moving link, interpolated.
        let chain = tf.chain("odom", "laser").unwrap();
        let mid = tf.chain_value(&chain, Some(0.5)).unwrap().to_pose2();
        assert!(close(mid, Pose2::new(2.2, 0.1, FRAC_PI_2)), "{mid:?}");
        assert!(tf.chain_value(&chain, Some(1.5)).is_none());
        assert_eq!(tf.chain_series(&chain).len(), 2);
        assert_eq!(tf.frames(), vec!["base_link", "laser", "laser_mount", "odom"]);
        assert!(tf.chain("base_link", "camera").is_none());
    }

    #[test]
    fn rotation_interpolates_the_shortest_way() {
        let a = Transform3::new([0.0; 3], yaw(PI - 0.1)).unwrap();
        let b = Transform3::new([0.0; 3], yaw(-PI + 0.1)).unwrap();
        let mid = a.interpolate(&b, 0.5).to_pose2().theta;
        assert!((mid.abs() - PI).abs() < 1e-9, "{mid}");
    }
}
