//! Batch forward kinematics of one frame over a trajectory.

use nalgebra::{IsometryMatrix3, Rotation3, Translation3};

use super::tree::{KinematicTree, Motion, Source};
use crate::error::KinematicsError;

/// A frame's pose in the root link's frame.
pub type Pose = IsometryMatrix3<f64>;

impl KinematicTree {
    /// Pose of `frame` for each row of `q` (rows of `joint_names().len()` values).
    pub fn forward(&self, frame: &str, q: &[f64]) -> Result<Vec<Pose>, KinematicsError> {
        let n = self.independent.len();
        let rows = match q.len().checked_div(n) {
            None if q.is_empty() => 1, // no movable joints: the one fixed pose
            Some(rows) if rows * n == q.len() => rows,
            _ => return Err(KinematicsError::JointCount { urdf: self.source.clone(), expected: n, found: q.len() }),
        };
        let path = self.path_to(self.link(frame)?)?;
        Ok((0..rows).map(|r| self.pose_along(&path, &q[r * n..(r + 1) * n])).collect())
    }

    /// Column of each independent joint in rows whose columns are `names`.
    pub fn columns(&self, names: &[&str]) -> Result<Vec<usize>, KinematicsError> {
        if let Some(unknown) = names.iter().find(|n| !self.independent.iter().any(|j| j == *n)) {
            return Err(KinematicsError::UnknownJoint { urdf: self.source.clone(), joint: unknown.to_string() });
        }
        self.independent
            .iter()
            .map(|j| {
                names.iter().position(|n| n == j).ok_or_else(|| KinematicsError::MissingJoint {
                    urdf: self.source.clone(),
                    joint: j.clone(),
                })
            })
            .collect()
    }

    fn pose_along(&self, path: &[usize], q: &[f64]) -> Pose {
        path.iter().fold(Pose::identity(), |pose, &j| {
            let joint = &self.joints[j];
            let value = match joint.source {
                Source::None => 0.0,
                Source::Independent(i) => q[i],
                Source::Mimic { leader, multiplier, offset } => multiplier * q[leader] + offset,
            };
            let motion = match &joint.motion {
                Motion::Fixed => Pose::identity(),
                Motion::Revolute(axis) => Pose::from_parts(Translation3::identity(), Rotation3::from_axis_angle(axis, value)),
                Motion::Prismatic(axis) => Pose::from_parts(Translation3::from(axis.into_inner() * value), Rotation3::identity()),
            };
            pose * joint.origin * motion
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWO_LINK: &str = r#"<robot name="two">
        <link name="base"/><link name="upper"/><link name="lower"/><link name="tip"/>
        <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
            <origin xyz="0 0 1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
        <joint name="elbow" type="continuous"><parent link="upper"/><child link="lower"/>
            <origin xyz="1 0 0"/><axis xyz="0 0 1"/></joint>
        <joint name="tool" type="fixed"><parent link="lower"/><child link="tip"/><origin xyz="0.5 0 0"/></joint>
    </robot>"#;

    #[test]
    fn planar_two_link_matches_hand_computation() {
        let tree = KinematicTree::parse(TWO_LINK, "two").unwrap();
        assert_eq!(tree.joint_names(), ["shoulder", "elbow"]);
        let (a, b) = (0.3_f64, -1.1_f64);
        let pose = &tree.forward("tip", &[a, b]).unwrap()[0];
        let expected = [a.cos() + 0.5 * (a + b).cos(), a.sin() + 0.5 * (a + b).sin(), 1.0];
        for (got, want) in pose.translation.vector.iter().zip(expected) {
            assert!((got - want).abs() < 1e-15, "{got} vs {want}");
        }
        let angle = pose.rotation.angle();
        assert!((angle - (a + b).abs()).abs() < 1e-14);
    }

    #[test]
    fn errors_name_the_item() {
        let tree = KinematicTree::parse(TWO_LINK, "two").unwrap();
        let err = tree.forward("hand", &[0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("hand"), "{err}");
        let err = tree.forward("tip", &[0.0, 0.0, 0.0]).unwrap_err().to_string();
        assert!(err.contains("expected a multiple of 2"), "{err}");
        let err = tree.columns(&["shoulder", "wrist"]).unwrap_err().to_string();
        assert!(err.contains("wrist"), "{err}");
        let err = tree.columns(&["shoulder"]).unwrap_err().to_string();
        assert!(err.contains("elbow"), "{err}");
        let broken = TWO_LINK.replace(r#"<parent link="upper"/>"#, r#"<parent link="forearm"/>"#);
        let err = KinematicTree::parse(&broken, "two").err().unwrap().to_string();
        assert!(err.contains("forearm") && err.contains("elbow"), "{err}");
        let err = KinematicTree::parse("<robot name=", "cut.urdf").err().unwrap().to_string();
        assert!(err.starts_with("cut.urdf"), "{err}");
    }
}
