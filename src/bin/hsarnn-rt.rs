//! `hsarnn-rt`: runs model artifacts without Python.
//!
//!     hsarnn-rt replay --model M.safetensors --data DIR [--mode full|control]
//!
//! Replays recorded sequences (EIPL layout) through the engine: at each step the
//! recorded frame and joints go in, as a robot's camera and encoders would; the
//! predicted next joints (raw units) are printed, then the step latency.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use hsarnn::dataset::Recording;
use hsarnn::{Engine, Image, Mode, Model};

struct Args {
    model: PathBuf,
    data: PathBuf,
    mode: Mode,
}

fn parse(mut args: impl Iterator<Item = String>) -> Result<Args> {
    let usage = "usage: hsarnn-rt replay --model M.safetensors --data DIR [--mode full|control]";
    match args.next().as_deref() {
        Some("replay") => {}
        Some("-h" | "--help") | None => bail!("{usage}"),
        Some(other) => bail!("unknown command {other:?}\n{usage}"),
    }
    let (mut model, mut data, mut mode) = (None, None, Mode::Full);
    while let Some(flag) = args.next() {
        let mut value = || args.next().with_context(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--model" => model = Some(PathBuf::from(value()?)),
            "--data" => data = Some(PathBuf::from(value()?)),
            "--mode" => {
                mode = match value()?.as_str() {
                    "full" => Mode::Full,
                    "control" => Mode::Control,
                    other => bail!("--mode: {other:?} is neither full nor control"),
                }
            }
            other => bail!("unknown flag {other:?}\n{usage}"),
        }
    }
    Ok(Args { model: model.context(usage)?, data: data.context(usage)?, mode })
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() -> std::process::ExitCode {
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            // the messages already name the file and carry their cause
            eprintln!("hsarnn-rt: {err}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run() -> Result<()> {
    let args = parse(std::env::args().skip(1))?;
    let model = Model::<f32>::load(&args.model)?;
    let recording = Recording::load(&args.data)?;
    let (n, t, d, h, w) = recording.dims();
    let config = &model.config;
    if (h, w) != config.image_size || d != config.joint_dim {
        bail!("{}: {h}x{w} images and {d} joints do not fit {} ({:?}, {} joints)", args.data.display(), config.name,
              config.image_size, config.joint_dim);
    }
    println!("# {} on {} ({n} sequences x {t} steps), mode {:?}", config.name, args.data.display(), args.mode);
    println!("# sequence step predicted joints (raw units) for step + 1");
    let mut engine = Engine::new(model);
    let mut latencies = Vec::with_capacity(n * t);
    let frame_len = h * w * 3;
    for s in 0..n {
        engine.reset();
        for step in 0..t {
            let index = s * t + step;
            let frame = &recording.images.data[index * frame_len..(index + 1) * frame_len];
            let joints = &recording.joints.data[index * d..(index + 1) * d];
            let tic = Instant::now();
            let out = engine.step(Image::U8Hwc(frame), joints, args.mode)?;
            latencies.push(tic.elapsed().as_secs_f64() * 1e3);
            let values: Vec<String> = out.joints.iter().map(|v| format!("{v:.6}")).collect();
            println!("{s} {step} {}", values.join(" "));
        }
    }
    latencies.sort_by(f64::total_cmp);
    println!(
        "# step latency over {} steps: p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        latencies.len(),
        percentile(&latencies, 0.5),
        percentile(&latencies, 0.99),
        latencies[latencies.len() - 1]
    );
    Ok(())
}
