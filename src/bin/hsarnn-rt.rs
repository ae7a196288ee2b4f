//! `hsarnn-rt`: runs model artifacts without Python.
//!
//!     hsarnn-rt replay --model M.safetensors --data DIR [--mode full|control]
//!     hsarnn-rt run --model M.safetensors [--rate HZ]
//!
//! `replay` steps recorded sequences (EIPL layout) through the engine: at each step the recorded
//! frame and joints go in, as a robot's camera and encoders would; the predicted next joints (raw
//! units) are printed, then the step latency.
//!
//! `run` is the control process of a robot: it reads observations (joint readings and a camera
//! frame) from stdin and writes joint commands to stdout, in the frames of `hsarnn::control`, one
//! command per observation, in control mode. With `--rate HZ` it keeps that period itself: it waits
//! for each tick before it reads the next observation, and reports deadline misses (a command
//! written after its period ended) and wake-up jitter at the end; with `--rate 0` it runs as fast
//! as the other side. Non-finite readings hold the last command (status 1). The summary goes to
//! stderr and, as an `S` frame, to stdout.

use std::io::{BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use hsarnn::control::{read_request, write_frame, Controller, Request, PROTOCOL_VERSION};
use hsarnn::dataset::Recording;
use hsarnn::{Engine, Image, Mode, Model};

const USAGE: &str = "usage: hsarnn-rt replay --model M.safetensors --data DIR [--mode full|control]\n       \
                     hsarnn-rt run --model M.safetensors [--rate HZ]";

enum Command {
    Replay { model: PathBuf, data: PathBuf, mode: Mode },
    Run { model: PathBuf, rate: f64 },
}

fn parse(mut args: impl Iterator<Item = String>) -> Result<Command> {
    let command = match args.next().as_deref() {
        Some(c @ ("replay" | "run")) => c.to_string(),
        Some("-h" | "--help") | None => bail!("{USAGE}"),
        Some(other) => bail!("unknown command {other:?}\n{USAGE}"),
    };
    let (mut model, mut data, mut mode, mut rate) = (None, None, Mode::Full, 0.0);
    while let Some(flag) = args.next() {
        let mut value = || args.next().with_context(|| format!("{flag} needs a value"));
        match (command.as_str(), flag.as_str()) {
            (_, "--model") => model = Some(PathBuf::from(value()?)),
            ("replay", "--data") => data = Some(PathBuf::from(value()?)),
            ("replay", "--mode") => {
                mode = match value()?.as_str() {
                    "full" => Mode::Full,
                    "control" => Mode::Control,
                    other => bail!("--mode: {other:?} is neither full nor control"),
                }
            }
            ("run", "--rate") => {
                let text = value()?;
                rate = text.parse().ok().filter(|r: &f64| r.is_finite() && *r >= 0.0)
                    .with_context(|| format!("--rate: {text:?} is not a rate in Hz (0: as fast as the other side)"))?;
            }
            (_, other) => bail!("unknown flag {other:?} for {command}\n{USAGE}"),
        }
    }
    let model = model.context(USAGE)?;
    Ok(if command == "replay" { Command::Replay { model, data: data.context(USAGE)?, mode } } else { Command::Run { model, rate } })
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() -> std::process::ExitCode {
    let result = match parse(std::env::args().skip(1)) {
        Ok(Command::Replay { model, data, mode }) => replay(&model, &data, mode),
        Ok(Command::Run { model, rate }) => run(&model, rate),
        Err(err) => Err(err),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            // the messages already name the file and carry their cause
            eprintln!("hsarnn-rt: {err:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn replay(model_path: &PathBuf, data: &PathBuf, mode: Mode) -> Result<()> {
    let model = Model::<f32>::load(model_path)?;
    let recording = Recording::load(data)?;
    let (n, t, d, h, w) = recording.dims();
    let config = &model.config;
    if (h, w) != config.image_size || d != config.joint_dim {
        bail!("{}: {h}x{w} images and {d} joints do not fit {} ({:?}, {} joints)", data.display(), config.name,
              config.image_size, config.joint_dim);
    }
    println!("# {} on {} ({n} sequences x {t} steps), mode {:?}", config.name, data.display(), mode);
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
            let out = engine.step(Image::U8Hwc(frame), joints, mode)?;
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

/// Per-step timings of the loop, in ms; reserved up front so that steps do not allocate.
struct Timing {
    lateness: Vec<f64>,
    cycle: Vec<f64>,
    compute: Vec<f64>,
    misses: u64,
}

impl Timing {
    fn summary(&mut self) -> serde_json::Value {
        let stats = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            serde_json::json!({"p50": percentile(v, 0.5), "p99": percentile(v, 0.99), "max": v.last().copied().unwrap_or(0.0)})
        };
        serde_json::json!({"deadline_misses": self.misses, "jitter_ms": stats(&mut self.lateness),
                           "cycle_ms": stats(&mut self.cycle), "compute_ms": stats(&mut self.compute)})
    }
}

fn run(model_path: &PathBuf, rate: f64) -> Result<()> {
    let model = Model::<f32>::load(model_path)?;
    let c = model.config.clone();
    let (h, w) = c.image_size;
    let image_len = h * w * 3;
    let mut controller = Controller::new(Engine::new(model));
    let mut input = BufReader::with_capacity(1 << 16, std::io::stdin().lock());
    let mut output = BufWriter::new(std::io::stdout().lock());
    let bounds = controller.engine().model().joint_bounds.clone();
    let hello = serde_json::json!({"protocol": PROTOCOL_VERSION, "model": c.name, "joint_dim": c.joint_dim,
                                   "k_points": c.k_points, "image_size": [h, w], "rate_hz": rate, "joint_bounds": bounds});
    write_frame(&mut output, b'H', hello.to_string().as_bytes())?;
    output.flush()?;

    let period = (rate > 0.0).then(|| Duration::from_secs_f64(1.0 / rate));
    let reserve = 1 << 16;
    let mut timing = Timing { lateness: Vec::with_capacity(reserve), cycle: Vec::with_capacity(reserve),
                              compute: Vec::with_capacity(reserve), misses: 0 };
    let mut buf = Vec::with_capacity(1 + 4 * c.joint_dim + image_len);
    let (mut start, mut tick) = (Instant::now(), 0u32);
    loop {
        let due = period.map(|p| start + p * tick);
        if let Some(due) = due {
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        let woke = Instant::now();
        let request = read_request(&mut input, &mut buf, c.joint_dim, image_len).context("stdin")?;
        match request {
            None | Some(Request::Quit) => break,
            Some(Request::Reset) => {
                controller.reset();
                (start, tick) = (Instant::now(), 0);
            }
            Some(Request::Observation { joints, image }) => {
                let read = Instant::now();
                let body = controller.step(joints, image);
                let computed = Instant::now();
                write_frame(&mut output, b'C', body)?;
                output.flush()?;
                let done = Instant::now();
                let ms = |d: Duration| d.as_secs_f64() * 1e3;
                timing.cycle.push(ms(done - woke));
                timing.compute.push(ms(computed - read));
                if let (Some(due), Some(p)) = (due, period) {
                    timing.lateness.push(ms(woke.saturating_duration_since(due)));
                    timing.misses += (done > due + p) as u64;
                }
                tick += 1;
            }
        }
    }
    let counts = controller.engine().counts();
    let mut summary = timing.summary();
    summary["steps"] = controller.steps.into();
    summary["held_steps"] = counts.refused_steps.into(); // every refused step held (or had nothing to hold)
    summary["clamped_joints"] = counts.clamped_joints.into();
    summary["rate_hz"] = rate.into();
    write_frame(&mut output, b'S', summary.to_string().as_bytes())?;
    output.flush()?;
    eprintln!("hsarnn-rt run: {summary}");
    Ok(())
}
