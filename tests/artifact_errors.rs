//! Bad artifacts are typed errors that name the tensor or field, never panics.

mod common;

use hsarnn::{Artifact, ArtifactError};
use safetensors::tensor::Dtype;

fn load(bytes: &[u8]) -> Result<Artifact<f32>, ArtifactError> {
    Artifact::from_bytes(bytes, "test.safetensors")
}

#[test]
fn a_good_artifact_loads_every_tensor() {
    let artifact = load(&common::random_artifact("hierarchical", "softmax", 16, 1)).unwrap();
    assert_eq!(artifact.format_version, 1);
    assert_eq!(artifact.tensors["joint_head.0.weight"].len(), 16000 * 50);
    assert_eq!(artifact.joint_bounds[1], vec![1.0f32; 8]);
}

#[test]
fn truncations_at_every_region_are_errors() {
    let bytes = common::random_artifact("lstm", "linear", 16, 2);
    for cut in [0, 5, 8, 100, bytes.len() / 2, bytes.len() - 1] {
        let err = load(&bytes[..cut]).unwrap_err();
        assert!(matches!(err, ArtifactError::Corrupt { .. }), "cut at {cut}: {err}");
        assert!(err.to_string().starts_with("test.safetensors: not a readable safetensors file"), "{err}");
    }
}

/// Rewrites the JSON header of a valid artifact, keeping the data section.
fn with_header(bytes: &[u8], edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    edit(&mut header);
    let mut text = serde_json::to_vec(&header).unwrap();
    while text.len() % 8 != 0 {
        text.push(b' ');
    }
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(&bytes[8 + n..]);
    out
}

#[test]
fn header_problems_name_the_field_or_tensor() {
    let good = common::random_artifact("hierarchical", "linear", 16, 3);
    let cases: Vec<(Box<dyn Fn(&mut serde_json::Value)>, &str)> = vec![
        (Box::new(|h| h["__metadata__"]["format_version"] = "2".into()), "format_version 2 is newer than this reader's 1"),
        (Box::new(|h| h["__metadata__"]["format_version"] = "one".into()), "metadata field format_version is invalid"),
        (Box::new(|h| { h["__metadata__"].as_object_mut().unwrap().remove("config"); }), "metadata field config is missing"),
        (Box::new(|h| h["__metadata__"]["config"] = "{\"name\": 1}".into()), "metadata field config is invalid"),
        (Box::new(|h| h["__metadata__"]["joint_bounds"] = "[[0, 1]]".into()), "metadata field joint_bounds is invalid"),
    ];
    for (edit, expected) in cases {
        let err = load(&with_header(&good, edit)).unwrap_err().to_string();
        assert!(err.contains(expected) && err.starts_with("test.safetensors: "), "got {err:?}, wanted {expected:?}");
    }
}

#[test]
fn tensor_problems_name_the_tensor() {
    let config = common::config_json("hierarchical", "softmax", 16);
    let good = common::tensor_list(&config);
    type Edit = fn(&mut Vec<(String, Vec<usize>, Dtype)>);
    let cases: [(Edit, &str); 4] = [
        (|t| t.retain(|(n, _, _)| n != "core.union_lstm.bias_hh"), "tensor core.union_lstm.bias_hh is missing"),
        (|t| t.iter_mut().filter(|(n, _, _)| n == "point_head.0.bias").for_each(|x| x.2 = Dtype::I32),
         "tensor point_head.0.bias has dtype I32, expected F32"),
        (|t| t.iter_mut().filter(|(n, _, _)| n == "joint_head.0.weight").for_each(|x| x.1 = vec![100, 50]),
         "tensor joint_head.0.weight has shape [100, 50], config implies [16000, 50]"),
        (|t| t.push(("spatial_softmax.grid".into(), vec![3], Dtype::F32)), "tensor spatial_softmax.grid is not part of a test model"),
    ];
    for (edit, expected) in cases {
        let mut tensors = good.clone();
        edit(&mut tensors);
        let err = load(&common::build(&config, &tensors, 4)).unwrap_err().to_string();
        assert!(err.contains(expected) && err.starts_with("test.safetensors: "), "got {err:?}, wanted {expected:?}");
    }
}
