//! The model family built from an artifact, and the stepping engine of a control loop.

pub mod hierarchical;
pub mod lstm_core;
pub mod vision;

use std::path::Path;

use crate::artifact::Artifact;
use crate::config::{CoreKind, Decode, JointHeadKind, ModelConfig};
use crate::error::{ArtifactError, StepError};
use crate::ops::activation::leaky_relu;
use crate::ops::linear::Linear;
use crate::ops::lstm::LstmCell;
use crate::ops::softmax_transform::Bins;
use crate::ops::spatial_softmax::{heatmap, spatial_softmax};
use crate::scalar::Scalar;
use hierarchical::HierarchicalCore;
use lstm_core::LstmCore;
use vision::{Decoder, Encoder, StackBuffers};

#[derive(Debug, Clone)]
pub enum Core<T> {
    Lstm(LstmCore<T>),
    Hierarchical(HierarchicalCore<T>),
}

/// Working memory of a core step; the hidden vectors the heads read live here.
#[derive(Debug, Clone)]
pub struct CoreBuffers<T> {
    input: Vec<T>,
    gates: Vec<T>,
    points_hidden: Vec<T>,
    joints_hidden: Vec<T>,
    union_hidden: Vec<T>,
}

impl<T: Scalar> Core<T> {
    pub fn state_sizes(&self) -> Vec<usize> {
        match self {
            Core::Lstm(core) => core.state_sizes(),
            Core::Hierarchical(core) => core.state_sizes(),
        }
    }

    fn buffers(&self, points_dim: usize, joint_dim: usize) -> CoreBuffers<T> {
        let zeros = |n| vec![T::ZERO; n];
        match self {
            Core::Lstm(core) => {
                let h = core.cell.hidden_size;
                CoreBuffers {
                    input: zeros(points_dim + joint_dim),
                    gates: zeros(core.cell.scratch_len()),
                    points_hidden: zeros(h),
                    joints_hidden: zeros(h),
                    union_hidden: zeros(0),
                }
            }
            Core::Hierarchical(core) => {
                let (m, u) = (core.points_lstm.hidden_size, core.union_lstm.hidden_size);
                CoreBuffers {
                    input: zeros(2 * m),
                    gates: zeros(core.points_lstm.scratch_len().max(core.union_lstm.scratch_len())),
                    points_hidden: zeros(m),
                    joints_hidden: zeros(m),
                    union_hidden: zeros(u),
                }
            }
        }
    }

    fn step(&self, points: &[T], joints: &[T], state: &mut [Vec<T>], buf: &mut CoreBuffers<T>) {
        match self {
            Core::Lstm(core) => core.step(points, joints, state, buf),
            Core::Hierarchical(core) => core.step(points, joints, state, buf),
        }
    }
}

/// SARNN, HSARNN, SARNNST or HSARNNST, as the artifact's config says.
#[derive(Debug, Clone)]
pub struct Model<T> {
    pub config: ModelConfig,
    pub joint_bounds: [Vec<T>; 2],
    pub pos_encoder: Encoder<T>,
    pub im_encoder: Encoder<T>,
    pub core: Core<T>,
    pub joint_head: Linear<T>,
    pub point_head: Linear<T>,
    pub decoder: Decoder<T>,
    /// The Softmax Transformation's bins; None for the linear joint head.
    pub bins: Option<Bins<T>>,
}

fn linear<T: Scalar>(a: &mut Artifact<T>, name: &str, inputs: usize, outputs: usize) -> Result<Linear<T>, ArtifactError> {
    Ok(Linear {
        weight: a.take(&format!("{name}.weight"))?,
        bias: a.take(&format!("{name}.bias"))?,
        in_features: inputs,
        out_features: outputs,
    })
}

fn lstm<T: Scalar>(a: &mut Artifact<T>, name: &str, inputs: usize, hidden: usize) -> Result<LstmCell<T>, ArtifactError> {
    let mut part = |kind: &str, n_in: usize| -> Result<Linear<T>, ArtifactError> {
        Ok(Linear {
            weight: a.take(&format!("{name}.weight_{kind}"))?,
            bias: a.take(&format!("{name}.bias_{kind}"))?,
            in_features: n_in,
            out_features: 4 * hidden,
        })
    };
    Ok(LstmCell { input: part("ih", inputs)?, hidden: part("hh", hidden)?, hidden_size: hidden })
}

impl<T: Scalar> Model<T> {
    pub fn load(path: impl AsRef<Path>) -> Result<Self, ArtifactError> {
        Self::from_artifact(Artifact::load(path)?)
    }

    pub fn from_artifact(mut a: Artifact<T>) -> Result<Self, ArtifactError> {
        let config = a.config.clone();
        let (k, d) = (config.k_points, config.joint_dim);
        let pos_encoder = Encoder::from_artifact(&mut a, "pos_encoder", [3, 16, 32, k])?;
        let im_encoder = Encoder::from_artifact(&mut a, "im_encoder", [3, 16, 32, k])?;
        let (core, features) = match config.core {
            CoreKind::Lstm => {
                let cell = lstm(&mut a, "core.lstm", 2 * k + d, config.hidden_dim)?;
                (Core::Lstm(LstmCore { cell }), config.hidden_dim)
            }
            CoreKind::Hierarchical => {
                let (m, u) = (config.modality_dim, config.union_dim);
                let core = HierarchicalCore {
                    points_lstm: lstm(&mut a, "core.points_lstm", 2 * k, m)?,
                    joints_lstm: lstm(&mut a, "core.joints_lstm", d, m)?,
                    union_lstm: lstm(&mut a, "core.union_lstm", 2 * m, u)?,
                    to_points_state: linear(&mut a, "core.to_points_state", u, m)?,
                    to_joints_state: linear(&mut a, "core.to_joints_state", u, m)?,
                };
                (Core::Hierarchical(core), m)
            }
        };
        let bins = match config.joint_head {
            JointHeadKind::Linear => None,
            JointHeadKind::Softmax => {
                // as reference.softmax_transform: width computed in f64, then used in the working type
                let (low, high) = (-config.st_margin, 1.0 + config.st_margin);
                let width = (high - low) / config.st_bins as f64;
                Some(Bins { count: config.st_bins, low: T::from_f64(low), width: T::from_f64(width) })
            }
        };
        let joint_out = bins.map_or(d, |b| d * b.count);
        let joint_head = linear(&mut a, "joint_head.0", features, joint_out)?;
        let point_head = linear(&mut a, "point_head.0", features, 2 * k)?;
        let decoder = Decoder::from_artifact(&mut a, "decoder_image", [k, 32, 16, 3])?;
        Ok(Self { joint_bounds: a.joint_bounds, config, pos_encoder, im_encoder, core, joint_head, point_head, decoder, bins })
    }
}

/// Which parts a step runs. The image encoder and decoder do not affect the
/// joint command, so a controller can skip them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Joints, points and the predicted next image.
    Full,
    /// Joints and points only.
    Control,
}

/// A camera frame: 8-bit (H, W, 3) as cameras deliver, or float (3, H, W) in [0, 1].
#[derive(Debug, Clone, Copy)]
pub enum Image<'a, T> {
    U8Hwc(&'a [u8]),
    Chw(&'a [T]),
}

/// What one step produced; every slice borrows the engine's buffers.
#[derive(Debug)]
pub struct StepOutput<'a, T> {
    /// Next joint command in raw units (de-normalised with the artifact's bounds).
    pub joints: &'a [T],
    /// The same, normalised to [0, 1].
    pub joints_normalized: &'a [T],
    /// Predicted attention points of the next frame, [x1, y1, ...].
    pub points: &'a [T],
    /// Attention points of the input frame.
    pub enc_points: &'a [T],
    /// Predicted next image (3, H, W) in full mode.
    pub image: Option<&'a [T]>,
    /// Joint-head logits (D, bins) of Softmax Transformation models.
    pub logits: Option<&'a [T]>,
}

/// What the engine did to keep a live loop safe, since `new` (not reset by `reset`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounts {
    /// Steps refused for a non-finite input or output; the state was left as before.
    pub refused_steps: u64,
    /// Joint commands clamped into the artifact's joint bounds (one per joint and step).
    pub clamped_joints: u64,
}

/// Runs a model step by step with its recurrent state. All buffers are
/// allocated in `new`; `step` allocates nothing.
///
/// Live-input rule: a step whose joints or float image hold a NaN or an
/// infinity is refused with [`StepError::NonFiniteInput`], and one whose output
/// is not finite with [`StepError::NonFiniteOutput`]; either way the recurrent
/// state is restored, nothing NaN is returned and `refused_steps` counts it
/// (a control loop then holds its last command: `hsarnn-rt run`). Every joint
/// command is clamped into the artifact's joint bounds, counted in
/// `clamped_joints`; `joints_normalized` stays the model's own prediction, as
/// the reference computes it.
#[derive(Debug, Clone)]
pub struct Engine<T> {
    model: Model<T>,
    state: Vec<Vec<T>>,
    state_before: Vec<Vec<T>>,
    counts: SafetyCounts,
    core_buffers: CoreBuffers<T>,
    stack_buffers: StackBuffers<T>,
    image: Vec<T>,
    features: Vec<T>,
    softmax_scratch: Vec<T>,
    joints_in: Vec<T>,
    enc_points: Vec<T>,
    joint_out: Vec<T>,
    points: Vec<T>,
    joints_normalized: Vec<T>,
    joints_raw: Vec<T>,
    heat: Vec<T>,
    image_out: Vec<T>,
}

impl<T: Scalar> Engine<T> {
    pub fn new(model: Model<T>) -> Self {
        let c = &model.config;
        let (h, w) = c.image_size;
        let (fh, fw) = c.feature_size();
        let (k, d) = (c.k_points, c.joint_dim);
        let zeros = |n| vec![T::ZERO; n];
        let mut stack_buffers = StackBuffers::new();
        stack_buffers.fit(&model.pos_encoder, h, w);
        stack_buffers.fit(&model.decoder, fh, fw);
        let state: Vec<Vec<T>> = model.core.state_sizes().into_iter().map(zeros).collect();
        Self {
            state_before: state.clone(),
            state,
            counts: SafetyCounts::default(),
            core_buffers: model.core.buffers(2 * k, d),
            stack_buffers,
            image: zeros(3 * h * w),
            features: zeros(k * fh * fw),
            softmax_scratch: zeros(fh * fw),
            joints_in: zeros(d),
            enc_points: zeros(2 * k),
            joint_out: zeros(model.joint_head.out_features),
            points: zeros(2 * k),
            joints_normalized: zeros(d),
            joints_raw: zeros(d),
            heat: zeros(k * fh * fw),
            image_out: zeros(3 * h * w),
            model,
        }
    }

    pub fn model(&self) -> &Model<T> {
        &self.model
    }

    /// The recurrent state, in the reference's tuple order.
    pub fn state(&self) -> &[Vec<T>] {
        &self.state
    }

    pub fn counts(&self) -> SafetyCounts {
        self.counts
    }

    /// Back to the zero state of a new episode.
    pub fn reset(&mut self) {
        for s in &mut self.state {
            s.fill(T::ZERO);
        }
    }

    /// One step from a camera frame and the measured joints in raw units.
    pub fn step(&mut self, image: Image<'_, T>, joints: &[T], mode: Mode) -> Result<StepOutput<'_, T>, StepError> {
        let d = self.model.config.joint_dim;
        check("joints", d, joints.len())?;
        self.check_finite("joints", joints)?;
        let [low, high] = &self.model.joint_bounds;
        for j in 0..d {
            self.joints_in[j] = (joints[j] - low[j]) / (high[j] - low[j]);
        }
        self.run(image, mode)
    }

    /// One step from normalised joints, as the reference's `DPLModel.step`.
    pub fn step_normalized(&mut self, image: Image<'_, T>, joints: &[T], mode: Mode) -> Result<StepOutput<'_, T>, StepError> {
        check("joints", self.model.config.joint_dim, joints.len())?;
        self.check_finite("joints", joints)?;
        self.joints_in.copy_from_slice(joints);
        self.run(image, mode)
    }

    /// Refuses (and counts) a step over non-finite values before anything runs.
    fn check_finite(&mut self, what: &'static str, values: &[T]) -> Result<(), StepError> {
        match first_non_finite(values) {
            None => Ok(()),
            Some(index) => {
                self.counts.refused_steps += 1;
                Err(StepError::NonFiniteInput { what, index })
            }
        }
    }

    fn run(&mut self, image: Image<'_, T>, mode: Mode) -> Result<StepOutput<'_, T>, StepError> {
        if let Image::Chw(values) = image {
            self.check_finite("image", values)?;
        }
        for (before, now) in self.state_before.iter_mut().zip(&self.state) {
            before.copy_from_slice(now);
        }
        self.compute(image, mode)?;
        let outputs: [(&'static str, &[T]); 4] = [
            ("joints", &self.joints_normalized),
            ("points", &self.points),
            ("enc_points", &self.enc_points),
            ("image", if mode == Mode::Full { &self.image_out } else { &[] }),
        ];
        if let Some((what, index)) = outputs.iter().find_map(|(what, v)| first_non_finite(v).map(|i| (*what, i))) {
            for (now, before) in self.state.iter_mut().zip(&self.state_before) {
                now.copy_from_slice(before);
            }
            self.counts.refused_steps += 1;
            return Err(StepError::NonFiniteOutput { what, index });
        }
        let m = &self.model;
        let [low, high] = &m.joint_bounds;
        for (j, raw) in self.joints_raw.iter_mut().enumerate() {
            let value = self.joints_normalized[j] * (high[j] - low[j]) + low[j];
            *raw = if value < low[j] {
                low[j]
            } else if value > high[j] {
                high[j]
            } else {
                value
            };
            self.counts.clamped_joints += (*raw != value) as u64;
        }
        Ok(StepOutput {
            joints: &self.joints_raw,
            joints_normalized: &self.joints_normalized,
            points: &self.points,
            enc_points: &self.enc_points,
            image: (mode == Mode::Full).then_some(&self.image_out[..]),
            logits: m.bins.map(|_| &self.joint_out[..]),
        })
    }

    /// The model's step into the engine's buffers.
    fn compute(&mut self, image: Image<'_, T>, mode: Mode) -> Result<(), StepError> {
        let m = &self.model;
        let c = &m.config;
        let (h, w) = c.image_size;
        let (fh, fw) = c.feature_size();
        let k = c.k_points;
        let slope = T::from_f64(c.leaky_slope);
        match image {
            Image::U8Hwc(pixels) => {
                check("image (H, W, 3) bytes", 3 * h * w, pixels.len())?;
                let scale = T::from_f64(255.0);
                for (i, px) in pixels.chunks_exact(3).enumerate() {
                    for ch in 0..3 {
                        self.image[ch * h * w + i] = T::from_f64(px[ch] as f64) / scale;
                    }
                }
            }
            Image::Chw(values) => {
                check("image (3, H, W) values", 3 * h * w, values.len())?;
                self.image.copy_from_slice(values);
            }
        }
        m.pos_encoder.forward(&self.image, h, w, slope, &mut self.stack_buffers, &mut self.features);
        let temperature = T::from_f64(c.temperature);
        spatial_softmax(&self.features, k, fh, fw, temperature, &mut self.softmax_scratch, &mut self.enc_points);
        m.core.step(&self.enc_points, &self.joints_in, &mut self.state, &mut self.core_buffers);
        m.joint_head.forward(&self.core_buffers.joints_hidden, &mut self.joint_out);
        match (&m.bins, c.st_decode) {
            (None, _) => {
                leaky_relu(&mut self.joint_out, slope);
                self.joints_normalized.copy_from_slice(&self.joint_out);
            }
            (Some(bins), Decode::Argmax) => bins.decode_argmax(&self.joint_out, &mut self.joints_normalized),
            (Some(bins), Decode::Expectation) => bins.decode_expectation(&self.joint_out, &mut self.joints_normalized),
        }
        m.point_head.forward(&self.core_buffers.points_hidden, &mut self.points);
        leaky_relu(&mut self.points, slope);
        if mode == Mode::Full {
            m.im_encoder.forward(&self.image, h, w, slope, &mut self.stack_buffers, &mut self.features);
            heatmap(&self.points, k, fh, fw, T::from_f64(c.heatmap_size), &mut self.heat);
            for (hv, f) in self.heat.iter_mut().zip(&self.features) {
                *hv *= *f;
            }
            m.decoder.forward(&self.heat, fh, fw, slope, &mut self.stack_buffers, &mut self.image_out);
        }
        Ok(())
    }
}

fn first_non_finite<T: Scalar>(values: &[T]) -> Option<usize> {
    values.iter().position(|v| !v.to_f64().is_finite())
}

fn check(what: &'static str, expected: usize, found: usize) -> Result<(), StepError> {
    if expected == found {
        Ok(())
    } else {
        Err(StepError::Length { what, expected, found })
    }
}
