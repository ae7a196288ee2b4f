//! Forward kinematics over a URDF, in f64, on nalgebra transforms.
//!
//! [`KinematicTree::from_file`] (or [`KinematicTree::parse`]) reads the URDF (urdf-rs) into joints with
//! fixed origins and a motion (revolute/continuous about an axis, prismatic
//! along it, or fixed). Joint values are given for the independent movable
//! joints (not fixed, not mimic) in URDF document order, the order of
//! [`KinematicTree::joint_names`]; mimic joints follow their leader as
//! `multiplier * q + offset`. Any link is a frame; its pose is in the root
//! link's frame.

mod fk;
mod tree;

pub use fk::Pose;
pub use tree::KinematicTree;
