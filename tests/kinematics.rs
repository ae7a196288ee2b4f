//! The Rust FK on the project's arm against values computed by hand from
//! Franka's published kinematics.

use hsarnn::kinematics::KinematicTree;

const ARM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robot/urdf/hsarnn_arm.urdf");

#[test]
fn flange_and_tcp_at_zero() -> anyhow::Result<()> {
    let arm = KinematicTree::from_file(ARM)?;
    assert_eq!(arm.joint_names().len(), 8);
    // All joints at zero: the arm stands straight up with the 0.088 m wrist offset forward.
    // Flange height 0.333 + 0.316 + 0.384 - 0.107; the hand frame points its z axis down.
    let hand = &arm.forward("hand", &[0.0; 8])?[0];
    let tcp = &arm.forward("tcp", &[0.0; 8])?[0];
    let expected_hand = [0.088, 0.0, 0.926];
    let expected_tcp = [0.088, 0.0, 0.926 - 0.1034];
    for i in 0..3 {
        assert!((hand.translation.vector[i] - expected_hand[i]).abs() < 1e-12, "hand {:?}", hand.translation);
        assert!((tcp.translation.vector[i] - expected_tcp[i]).abs() < 1e-12, "tcp {:?}", tcp.translation);
    }
    assert!((tcp.rotation.matrix()[(2, 2)] + 1.0).abs() < 1e-12, "tcp z axis should point down");
    Ok(())
}

#[test]
fn mimic_finger_mirrors_its_leader() -> anyhow::Result<()> {
    let arm = KinematicTree::from_file(ARM)?;
    let mut q = [0.0; 8];
    q[7] = 0.025;
    let hand = &arm.forward("hand", &q)?[0];
    let left = &arm.forward("left_finger", &q)?[0];
    let right = &arm.forward("right_finger", &q)?[0];
    let in_hand = |p: &hsarnn::kinematics::Pose| hand.inverse_transform_point(&p.translation.vector.into());
    let (l, r) = (in_hand(left), in_hand(right));
    assert!((l.y - 0.025).abs() < 1e-12 && (r.y + 0.025).abs() < 1e-12, "{l:?} {r:?}");
    assert!((l.z - 0.0584).abs() < 1e-12 && (r.z - 0.0584).abs() < 1e-12);
    Ok(())
}
