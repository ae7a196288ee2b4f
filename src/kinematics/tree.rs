//! The URDF read into a tree of joints.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Unit, Vector3};

use crate::error::KinematicsError;

pub(crate) enum Motion {
    Fixed,
    Revolute(Unit<Vector3<f64>>),
    Prismatic(Unit<Vector3<f64>>),
}

/// Where a joint's value comes from.
pub(crate) enum Source {
    None,
    Independent(usize),
    Mimic { leader: usize, multiplier: f64, offset: f64 },
}

pub(crate) struct TreeJoint {
    pub parent_link: usize,
    pub origin: IsometryMatrix3<f64>,
    pub motion: Motion,
    pub source: Source,
}

pub struct KinematicTree {
    pub(crate) source: String,
    pub(crate) links: Vec<String>,
    /// The joint whose child each link is; `None` for the root.
    pub(crate) parent_joint: Vec<Option<usize>>,
    pub(crate) joints: Vec<TreeJoint>,
    pub(crate) independent: Vec<String>,
}

fn pose(p: &urdf_rs::Pose) -> IsometryMatrix3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    // URDF: R = Rz(yaw) Ry(pitch) Rx(roll), as nalgebra's from_euler_angles.
    IsometryMatrix3::from_parts(Translation3::new(x, y, z), Rotation3::from_euler_angles(roll, pitch, yaw))
}

impl KinematicTree {
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, KinematicsError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|source| KinematicsError::Io { path: path.display().to_string(), source })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Reads URDF text; `source` names it in errors (a path, say).
    pub fn parse(text: &str, source: &str) -> Result<Self, KinematicsError> {
        let malformed = |reason: String| KinematicsError::Malformed { urdf: source.to_string(), reason };
        let robot = urdf_rs::read_from_string(text).map_err(|e| malformed(e.to_string()))?;
        let links: Vec<String> = robot.links.iter().map(|l| l.name.clone()).collect();
        let link_index: HashMap<&str, usize> = links.iter().enumerate().map(|(i, n)| (n.as_str(), i)).collect();
        if link_index.len() != links.len() {
            return Err(malformed("two links share a name".into()));
        }
        let find_link = |joint: &str, link: &str| {
            link_index.get(link).copied().ok_or_else(|| KinematicsError::UnknownLink {
                urdf: source.to_string(),
                joint: joint.to_string(),
                link: link.to_string(),
            })
        };
        let independent: Vec<String> = robot
            .joints
            .iter()
            .filter(|j| j.mimic.is_none() && !matches!(j.joint_type, urdf_rs::JointType::Fixed))
            .map(|j| j.name.clone())
            .collect();
        let mut parent_joint = vec![None; links.len()];
        let mut joints = Vec::with_capacity(robot.joints.len());
        for (index, j) in robot.joints.iter().enumerate() {
            let parent_link = find_link(&j.name, &j.parent.link)?;
            let child = find_link(&j.name, &j.child.link)?;
            if parent_joint[child].replace(index).is_some() {
                return Err(malformed(format!("link {} is the child of two joints", j.child.link)));
            }
            let axis = || {
                let a = Vector3::from(j.axis.xyz.0);
                Unit::try_new(a, 1e-12).ok_or_else(|| malformed(format!("joint {} has a zero axis", j.name)))
            };
            let motion = match j.joint_type {
                urdf_rs::JointType::Fixed => Motion::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Motion::Revolute(axis()?),
                urdf_rs::JointType::Prismatic => Motion::Prismatic(axis()?),
                ref other => {
                    return Err(KinematicsError::UnsupportedJoint {
                        urdf: source.to_string(),
                        joint: j.name.clone(),
                        kind: format!("{other:?}").to_lowercase(),
                    })
                }
            };
            let source_of_value = match (&motion, &j.mimic) {
                (Motion::Fixed, _) => Source::None,
                (_, None) => Source::Independent(independent.iter().position(|n| *n == j.name).expect("listed above")),
                (_, Some(m)) => {
                    let leader = independent.iter().position(|n| *n == m.joint).ok_or_else(|| {
                        malformed(format!("joint {} mimics {}, which is not an independent movable joint", j.name, m.joint))
                    })?;
                    Source::Mimic { leader, multiplier: m.multiplier.unwrap_or(1.0), offset: m.offset.unwrap_or(0.0) }
                }
            };
            joints.push(TreeJoint { parent_link, origin: pose(&j.origin), motion, source: source_of_value });
        }
        let roots = parent_joint.iter().filter(|p| p.is_none()).count();
        if roots != 1 {
            return Err(malformed(format!("{roots} links have no parent joint; a tree has exactly one root")));
        }
        let tree = KinematicTree { source: source.to_string(), links, parent_joint, joints, independent };
        for link in 0..tree.links.len() {
            tree.path_to(link)?; // refuses cycles once, here
        }
        Ok(tree)
    }

    /// Independent movable joints, in the order joint values are given.
    pub fn joint_names(&self) -> &[String] {
        &self.independent
    }

    pub fn links(&self) -> &[String] {
        &self.links
    }

    pub(crate) fn link(&self, frame: &str) -> Result<usize, KinematicsError> {
        self.links.iter().position(|l| l == frame).ok_or_else(|| KinematicsError::UnknownFrame {
            urdf: self.source.clone(),
            frame: frame.to_string(),
        })
    }

    /// Joints from the root to `link`, root first.
    pub(crate) fn path_to(&self, link: usize) -> Result<Vec<usize>, KinematicsError> {
        let mut path = Vec::new();
        let mut current = link;
        while let Some(j) = self.parent_joint[current] {
            if path.len() > self.joints.len() {
                return Err(KinematicsError::Malformed {
                    urdf: self.source.clone(),
                    reason: format!("the joints above link {} form a cycle", self.links[link]),
                });
            }
            path.push(j);
            current = self.joints[j].parent_link;
        }
        path.reverse();
        Ok(path)
    }
}
