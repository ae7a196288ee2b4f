//! The corpus of broken artifacts (`tests/corpus/`, written by its `generate.py`, plus what the
//! fuzzer found): each is refused with a typed error that names the file, never a panic.

use std::path::PathBuf;

use hsarnn::{Engine, Image, Mode, Model};

fn corpus() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/corpus")
}

#[test]
fn every_broken_artifact_is_refused_naming_the_file_and_problem() {
    let cases: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(corpus().join("cases.json")).unwrap()).unwrap();
    let cases = cases.as_object().unwrap();
    assert!(cases.len() >= 16, "the corpus lost cases: {}", cases.len());
    for (name, case) in cases {
        let path = corpus().join("artifacts").join(format!("{name}.safetensors"));
        let expected = case["rust_message"].as_str().unwrap();
        for err in [Model::<f32>::load(&path).map(|_| ()).unwrap_err().to_string(),
                    Model::<f64>::load(&path).map(|_| ()).unwrap_err().to_string()] {
            assert!(err.starts_with(&path.display().to_string()), "{name}: message does not name the file: {err}");
            assert!(err.contains(expected), "{name}: got {err:?}, wanted it to contain {expected:?}");
        }
    }
}

#[test]
fn the_corpus_valid_artifact_loads_and_steps() {
    let model = Model::<f32>::load(corpus().join("artifacts/valid_tiny_hsarnnst.safetensors")).unwrap();
    assert_eq!((model.config.image_size, model.config.joint_dim), ((8, 8), 2));
    let mut engine = Engine::new(model);
    let out = engine.step(Image::U8Hwc(&[128; 8 * 8 * 3]), &[0.0, 1.0], Mode::Full).unwrap();
    assert!(out.joints.iter().chain(out.image.unwrap()).all(|v| v.is_finite()));
}
