//! A mutation fuzzer on stable Rust: real artifacts (the four model kinds, tiny) and the corpus,
//! mutated (flipped bits, cut or extended files, a rewritten header length, edited header JSON:
//! offsets, shapes, dtypes, config fields, bounds; special floats written into the weights), then
//! loaded in f32 and f64 and stepped with good and bad live values. Nothing may panic, and a step
//! that returns must return finite values.
//!
//! `make test` runs `HSARNN_FUZZ_CASES` cases (default 20000, seed `HSARNN_FUZZ_SEED`, default 1);
//! `make fuzz` runs for `FUZZ_SECONDS`. A case that panics is written to `target/fuzz-found/` and
//! the test fails naming it: add it to `tests/corpus/` (see its `generate.py`). An abort (which
//! cannot be caught) fails the run too; rerun with the printed seed and fewer cases to find it.

mod common;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use hsarnn::{Artifact, Engine, Image, Mode, Model, Scalar};
use serde_json::{json, Value};

/// xorshift64*: deterministic, so a seed and a case index reproduce a failure.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn pick<'a, T>(&mut self, items: &'a [T]) -> &'a T {
        &items[self.below(items.len())]
    }
}

fn tiny_config(core: &str, head: &str) -> String {
    format!(
        r#"{{"name": "tiny", "joint_dim": 8, "k_points": 2, "image_size": [8, 8], "core": "{core}", "hidden_dim": 6,
            "modality_dim": 4, "union_dim": 3, "joint_head": "{head}", "st_bins": 16, "st_margin": 0.05, "st_sigma": 0.01,
            "st_decode": "argmax", "temperature": 0.0001, "heatmap_size": 0.1, "leaky_slope": 0.3}}"#
    )
}

/// The valid artifacts first (`VALID` of them), then the corpus's broken ones.
const VALID: usize = 5;

fn seeds() -> Vec<Vec<u8>> {
    let mut out: Vec<Vec<u8>> = [("lstm", "linear"), ("hierarchical", "linear"), ("lstm", "softmax"), ("hierarchical", "softmax")]
        .iter()
        .enumerate()
        .map(|(i, (core, head))| {
            let config = tiny_config(core, head);
            common::build(&config, &common::tensor_list(&config), i as u64 + 1)
        })
        .collect();
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/corpus/artifacts");
    let mut files: Vec<_> = std::fs::read_dir(&corpus).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort_by_key(|f| (!f.ends_with("valid_tiny_hsarnnst.safetensors"), f.clone()));
    out.extend(files.iter().map(|f| std::fs::read(f).unwrap()));
    out
}

fn header_split(bytes: &[u8]) -> Option<(Value, usize)> {
    let n = u64::from_le_bytes(bytes.get(..8)?.try_into().ok()?) as usize;
    let text = bytes.get(8..8usize.checked_add(n)?)?;
    Some((serde_json::from_slice(text).ok()?, n))
}

fn header_join(header: &Value, body: &[u8]) -> Vec<u8> {
    let text = serde_json::to_vec(header).unwrap();
    let mut out = (text.len() as u64).to_le_bytes().to_vec();
    out.extend_from_slice(&text);
    out.extend_from_slice(body);
    out
}

fn any_number(rng: &mut Rng) -> Value {
    let choices = [json!(0), json!(-1), json!(1), json!(7), json!(1u64 << 32), json!(u64::MAX), json!(i64::MIN), json!(1e300),
                   json!(-0.0), json!(0.5), json!(100000), json!(4096), json!(513), json!(1u64 << 62)];
    rng.pick(&choices).clone()
}

fn any_value(rng: &mut Rng) -> Value {
    match rng.below(6) {
        0 => any_number(rng),
        1 => json!(["x", 1]),
        2 => Value::Null,
        3 => json!("lstm"),
        4 => json!([any_number(rng), any_number(rng)]),
        _ => json!({"a": any_number(rng)}),
    }
}

/// One edit of the header JSON: a tensor entry, or a metadata field (the config's fields one by one).
fn edit_header(header: &mut Value, rng: &mut Rng) {
    let Some(map) = header.as_object_mut() else { return };
    let keys: Vec<String> = map.keys().cloned().collect();
    let key = rng.pick(&keys).clone();
    if key == "__metadata__" {
        let Some(meta) = map.get_mut(&key).and_then(Value::as_object_mut) else { return };
        match rng.below(4) {
            0 => {
                if let Some(config) = meta.get("config").and_then(Value::as_str) {
                    if let Ok(Value::Object(mut fields)) = serde_json::from_str::<Value>(config) {
                        let names: Vec<String> = fields.keys().cloned().collect();
                        let name = rng.pick(&names).clone();
                        if rng.below(5) == 0 {
                            fields.remove(&name);
                        } else {
                            fields.insert(name, any_value(rng));
                        }
                        meta.insert("config".into(), Value::String(Value::Object(fields).to_string()));
                    }
                }
            }
            1 => {
                let bounds = format!("[[{}, {}], [{}, {}]]", any_number(rng), any_number(rng), any_number(rng), any_number(rng));
                meta.insert("joint_bounds".into(), Value::String(bounds));
            }
            2 => {
                meta.insert("format_version".into(), Value::String(any_number(rng).to_string()));
            }
            _ => {
                let names: Vec<String> = meta.keys().cloned().collect();
                meta.remove(rng.pick(&names).as_str());
            }
        }
        return;
    }
    let Some(entry) = map.get_mut(&key).and_then(Value::as_object_mut) else { return };
    match rng.below(5) {
        0 => {
            entry.insert("data_offsets".into(), json!([any_number(rng), any_number(rng)]));
        }
        1 => {
            let dims: Vec<Value> = (0..rng.below(5)).map(|_| any_number(rng)).collect();
            entry.insert("shape".into(), Value::Array(dims));
        }
        2 => {
            let dtypes = ["F32", "F64", "F16", "BF16", "I32", "U8", "BOOL", "F8_E4M3", "X"];
            entry.insert("dtype".into(), json!(rng.pick(&dtypes)));
        }
        3 => {
            map.remove(&key);
        }
        _ => {
            map.insert(format!("{key}.extra"), json!({"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}));
        }
    }
}

fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for _ in 0..1 + rng.below(3) {
        match rng.below(7) {
            0 if !bytes.is_empty() => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(bytes.len());
                    bytes[i] ^= 1 << rng.below(8);
                }
            }
            1 => bytes.truncate(rng.below(bytes.len() + 1)),
            2 => bytes.extend((0..rng.below(64)).map(|_| rng.next() as u8)),
            3 if bytes.len() >= 8 => {
                let n = u64::from_le_bytes(bytes[..8].try_into().unwrap());
                let new = match rng.below(3) {
                    0 => n.wrapping_add(rng.below(17) as u64).wrapping_sub(8),
                    1 => rng.next(),
                    _ => bytes.len() as u64,
                };
                bytes[..8].copy_from_slice(&new.to_le_bytes());
            }
            4 | 5 => {
                if let Some((mut header, n)) = header_split(&bytes) {
                    edit_header(&mut header, rng);
                    bytes = header_join(&header, &bytes[8 + n..]);
                }
            }
            _ => {
                if let Some((_, n)) = header_split(&bytes) {
                    let body = bytes.len() - 8 - n;
                    if body >= 4 {
                        let specials = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -f32::MAX, 1e30, f32::MIN_POSITIVE / 4.0];
                        let at = 8 + n + 4 * rng.below(body / 4);
                        bytes[at..at + 4].copy_from_slice(&rng.pick(&specials).to_le_bytes());
                    }
                }
            }
        }
    }
    bytes
}

/// Loads and steps one input; Err(message) if an engine returned a non-finite value.
fn exercise<T: Scalar>(bytes: &[u8], rng: &mut Rng) -> Result<(), String> {
    let Ok(artifact) = Artifact::<T>::from_bytes(bytes, "fuzz.safetensors") else { return Ok(()) };
    let Ok(model) = Model::from_artifact(artifact) else { return Ok(()) };
    let (d, (h, w)) = (model.config.joint_dim, model.config.image_size);
    let mut engine = Engine::new(model);
    let pixels: Vec<u8> = (0..h * w * 3).map(|_| rng.next() as u8).collect();
    let specials = [0.0, 0.5, -1e30, 1e30, f64::NAN, f64::INFINITY];
    for step in 0..3 {
        let joints: Vec<T> = (0..d).map(|_| T::from_f64(if step == 0 { 0.5 } else { *rng.pick(&specials) })).collect();
        let mode = if step == 2 { Mode::Full } else { Mode::Control };
        if let Ok(out) = engine.step(Image::U8Hwc(&pixels), &joints, mode) {
            let values = out.joints.iter().chain(out.joints_normalized).chain(out.points).chain(out.image.unwrap_or(&[]));
            if let Some(v) = values.map(|v| v.to_f64()).find(|v| !v.is_finite()) {
                return Err(format!("step {step} returned {v}"));
            }
        }
    }
    Ok(())
}

fn env_number(name: &str, default: u64) -> u64 {
    std::env::var(name).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

#[test]
fn mutated_artifacts_never_panic_or_return_non_finite_values() {
    let seed = env_number("HSARNN_FUZZ_SEED", 1);
    let cases = env_number("HSARNN_FUZZ_CASES", 20_000);
    let deadline = std::env::var("HSARNN_FUZZ_SECONDS").ok().and_then(|v| v.parse().ok()).map(|s| Instant::now() + Duration::from_secs(s));
    let seeds = seeds();
    let found_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/fuzz-found");
    let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut failures = Vec::new();
    let (mut case, mut loaded) = (0u64, 0u64);
    eprintln!("fuzzing artifacts: seed {seed}, {} seeds, {}", seeds.len(),
              deadline.map_or(format!("{cases} cases"), |_| "until the deadline".into()));
    while deadline.map_or(case < cases, |d| Instant::now() < d) {
        // mostly valid artifacts, whose mutations reach the engine's step
        let seed_input = if rng.below(4) == 0 { rng.pick(&seeds) } else { rng.pick(&seeds[..VALID]) };
        let input = mutate(seed_input, &mut rng);
        let mut step_rng = Rng(rng.next() | 1);
        loaded += Artifact::<f32>::from_bytes(&input, "fuzz").is_ok() as u64;
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            exercise::<f32>(&input, &mut step_rng).and_then(|_| exercise::<f64>(&input, &mut step_rng))
        }));
        let problem = match outcome {
            Ok(Ok(())) => None,
            Ok(Err(message)) => Some(message),
            Err(_) => Some("panicked".to_string()),
        };
        if let Some(problem) = problem {
            std::fs::create_dir_all(&found_dir).unwrap();
            let path = found_dir.join(format!("seed{seed}-case{case}.safetensors"));
            std::fs::write(&path, &input).unwrap();
            failures.push(format!("{}: {problem}", path.display()));
        }
        case += 1;
    }
    eprintln!("fuzzed {case} inputs ({loaded} of them loaded), {} failures", failures.len());
    assert!(failures.is_empty(), "{} inputs failed:\n{}", failures.len(), failures.join("\n"));
    assert!(loaded > 0 && loaded < case, "the mutations should leave some inputs loadable and break others");
}
