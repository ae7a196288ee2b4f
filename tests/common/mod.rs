//! Artifacts for integration tests, written with the safetensors crate from a
//! config, so the tests need no Python.

// each test crate compiles this module and uses only part of it
#![allow(dead_code)]

use std::collections::HashMap;

use hsarnn::artifact::expected_tensors;
use hsarnn::ModelConfig;
use safetensors::tensor::{Dtype, TensorView};

pub fn config_json(core: &str, head: &str, image: usize) -> String {
    format!(
        r#"{{"name": "test", "joint_dim": 8, "k_points": 5, "image_size": [{image}, {image}], "core": "{core}",
            "hidden_dim": 50, "modality_dim": 50, "union_dim": 20, "joint_head": "{head}", "st_bins": 2000,
            "st_margin": 0.05, "st_sigma": 0.01, "st_decode": "argmax", "temperature": 0.0001,
            "heatmap_size": 0.1, "leaky_slope": 0.3}}"#
    )
}

/// The tensors (name, shape, dtype) a config implies.
pub fn tensor_list(config: &str) -> Vec<(String, Vec<usize>, Dtype)> {
    let parsed: ModelConfig = serde_json::from_str(config).expect("test config parses");
    expected_tensors(&parsed).into_iter().map(|(name, shape)| (name, shape, Dtype::F32)).collect()
}

/// An artifact of these tensors with small pseudo-random values (a fixed linear congruential sequence).
pub fn build(config: &str, tensors: &[(String, Vec<usize>, Dtype)], seed: u64) -> Vec<u8> {
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.4
    };
    let data: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, shape, _)| (0..shape.iter().product::<usize>()).flat_map(|_| next().to_le_bytes()).collect())
        .collect();
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .zip(&data)
        .map(|((name, shape, dtype), bytes)| (name.clone(), TensorView::new(*dtype, shape.clone(), bytes).expect("sizes match")))
        .collect();
    let bounds = format!("[{:?}, {:?}]", vec![-1.0f32; 8], vec![1.0f32; 8]);
    let metadata = HashMap::from([
        ("format_version".to_string(), "1".to_string()),
        ("config".to_string(), config.to_string()),
        ("joint_bounds".to_string(), bounds),
    ]);
    safetensors::serialize(views, Some(metadata)).expect("serialises")
}

pub fn random_artifact(core: &str, head: &str, image: usize, seed: u64) -> Vec<u8> {
    let config = config_json(core, head, image);
    build(&config, &tensor_list(&config), seed)
}
