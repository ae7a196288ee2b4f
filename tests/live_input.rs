//! The live-input rule (see `Engine`): non-finite joints, pixels or outputs are refused with the
//! state left as before, commands are clamped into the joint bounds, and both are counted.

mod common;

use hsarnn::{Artifact, Engine, Image, Mode, Model, SafetyCounts, StepError};

fn engine(core: &str, head: &str) -> Engine<f64> {
    let bytes = common::random_artifact(core, head, 16, 7);
    Engine::new(Model::from_artifact(Artifact::from_bytes(&bytes, "live.safetensors").unwrap()).unwrap())
}

#[test]
fn non_finite_joints_and_pixels_are_refused_and_leave_the_state_alone() {
    for (core, head) in [("lstm", "linear"), ("hierarchical", "softmax")] {
        let mut e = engine(core, head);
        let frame = vec![0.5f64; 3 * 16 * 16];
        e.step(Image::Chw(&frame), &[0.1; 8], Mode::Control).unwrap();
        let state = e.state().to_vec();
        let mut joints = [0.1; 8];
        for (index, bad) in [(3, f64::NAN), (7, f64::INFINITY), (0, f64::NEG_INFINITY)] {
            joints[index] = bad;
            let err = e.step(Image::Chw(&frame), &joints, Mode::Control).unwrap_err();
            assert_eq!(err, StepError::NonFiniteInput { what: "joints", index });
            assert_eq!(e.step_normalized(Image::Chw(&frame), &joints, Mode::Full).unwrap_err(),
                       StepError::NonFiniteInput { what: "joints", index });
            joints[index] = 0.1;
        }
        let mut bad_frame = frame.clone();
        bad_frame[100] = f64::NAN;
        assert_eq!(e.step(Image::Chw(&bad_frame), &joints, Mode::Control).unwrap_err(),
                   StepError::NonFiniteInput { what: "image", index: 100 });
        assert_eq!(e.state(), &state[..], "{core}: a refused step changed the state");
        assert_eq!(e.counts(), SafetyCounts { refused_steps: 7, clamped_joints: e.counts().clamped_joints });
    }
}

#[test]
fn a_non_finite_output_is_refused_and_the_state_restored() {
    // weights at f32::MAX are finite, but the first conv's sums overflow to inf, the attention
    // points become NaN and so does the recurrent state
    let config = common::config_json("lstm", "linear", 16);
    let bytes = common::build(&config, &common::tensor_list(&config), 3);
    let mut artifact = Artifact::<f32>::from_bytes(&bytes, "big.safetensors").unwrap();
    artifact.tensors.get_mut("pos_encoder.0.weight").unwrap().fill(f32::MAX);
    let mut e = Engine::new(Model::from_artifact(artifact).unwrap());
    let before = e.state().to_vec();
    let err = e.step(Image::U8Hwc(&[200; 16 * 16 * 3]), &[0.0; 8], Mode::Control).unwrap_err();
    assert!(matches!(err, StepError::NonFiniteOutput { .. }), "{err}");
    assert_eq!(e.state(), &before[..]);
    assert_eq!(e.counts().refused_steps, 1);
}

#[test]
fn commands_are_clamped_into_the_joint_bounds_and_counted() {
    // bounds are [-1, 1]; the linear head's LeakyReLU output goes past 1 with this bias
    let config = common::config_json("lstm", "linear", 16);
    let mut artifact = Artifact::<f64>::from_bytes(&common::build(&config, &common::tensor_list(&config), 3), "c").unwrap();
    let bias = artifact.tensors.get_mut("joint_head.0.bias").unwrap();
    bias[..3].fill(5.0); // normalised 5 -> raw 9, clamped to 1
    bias[3..].fill(0.5);
    let mut e = Engine::new(Model::from_artifact(artifact).unwrap());
    for step in 1..=2u64 {
        let out = e.step(Image::U8Hwc(&[10; 16 * 16 * 3]), &[0.0; 8], Mode::Control).unwrap();
        assert!(out.joints_normalized[..3].iter().all(|v| *v > 1.0), "the model's own prediction stays unclamped");
        assert_eq!(&out.joints[..3], &[1.0; 3]);
        assert!(out.joints[3..].iter().all(|v| (-1.0..1.0).contains(v)));
        assert_eq!(e.counts(), SafetyCounts { refused_steps: 0, clamped_joints: 3 * step });
    }
}
