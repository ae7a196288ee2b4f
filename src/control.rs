//! The deployment loop's wire format and its hold-last-command rule (`hsarnn-rt run`).
//!
//! Messages are frames: a little-endian u32 body length, then the body, whose first byte is its kind.
//! The controller writes `H` once, one `C` per `O` it reads, and `S` when it reads `Q` (or the input ends):
//!
//! | kind | direction | body after the kind byte |
//! |---|---|---|
//! | `H` hello | controller -> robot | UTF-8 JSON: protocol, model, joint_dim, k_points, image_size [H, W], rate_hz, joint_bounds |
//! | `O` observation | robot -> controller | D f32 joint readings (raw units), then H*W*3 u8 camera bytes (row-major, RGB) |
//! | `C` command | controller -> robot | u32 step, u8 status, u8 joints clamped this step, then (status 0 or 1) D f32 joint command (raw) and 2k f32 attention points |
//! | `R` reset | robot -> controller | nothing: a new episode (zero state, no command to hold) |
//! | `Q` quit | robot -> controller | nothing |
//! | `S` summary | controller -> robot | UTF-8 JSON: the loop's counts and timing |
//!
//! Status 0 is a fresh command; 1 means the observation had a non-finite joint or the model's output
//! was not finite, so the last valid command is held (and counted); 2 means the same with no valid
//! command yet this episode: no values follow and the robot keeps its current setpoint.

use std::io::{self, Read, Write};

use thiserror::Error;

use crate::model::{Engine, Image, Mode};
use crate::scalar::Scalar;

pub const PROTOCOL_VERSION: u32 = 1;

#[derive(Debug, Error)]
pub enum ProtocolError {
    #[error("the link failed: {0}")]
    Io(#[from] io::Error),
    #[error("frame of {found} bytes, above the largest valid one ({limit})")]
    TooLong { found: usize, limit: usize },
    #[error("empty frame")]
    Empty,
    #[error("unknown message kind {0:?}")]
    UnknownKind(char),
    #[error("observation of {found} bytes, expected {expected} (D f32 joints then H*W*3 image bytes)")]
    ObservationSize { found: usize, expected: usize },
}

/// What the robot sent.
#[derive(Debug, PartialEq)]
pub enum Request<'a> {
    Observation { joints: &'a [u8], image: &'a [u8] },
    Reset,
    Quit,
}

/// Reads one frame into `buf` (kept between calls, so a steady loop does not allocate); None at a clean end of input.
pub fn read_request<'a>(input: &mut impl Read, buf: &'a mut Vec<u8>, joint_dim: usize, image_len: usize)
                        -> Result<Option<Request<'a>>, ProtocolError> {
    let mut len = [0u8; 4];
    match input.read_exact(&mut len) {
        Ok(()) => {}
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Ok(None),
        Err(e) => return Err(e.into()),
    }
    let n = u32::from_le_bytes(len) as usize;
    let observation = 1 + 4 * joint_dim + image_len;
    if n > observation {
        return Err(ProtocolError::TooLong { found: n, limit: observation });
    }
    buf.resize(n, 0);
    input.read_exact(buf)?;
    match buf.first().copied() {
        None => Err(ProtocolError::Empty),
        Some(b'O') if n == observation => {
            let (joints, image) = buf[1..].split_at(4 * joint_dim);
            Ok(Some(Request::Observation { joints, image }))
        }
        Some(b'O') => Err(ProtocolError::ObservationSize { found: n - 1, expected: observation - 1 }),
        Some(b'R') => Ok(Some(Request::Reset)),
        Some(b'Q') => Ok(Some(Request::Quit)),
        Some(kind) => Err(ProtocolError::UnknownKind(kind as char)),
    }
}

/// Writes one frame of `kind` with `body`.
pub fn write_frame(out: &mut impl Write, kind: u8, body: &[u8]) -> io::Result<()> {
    out.write_all(&(body.len() as u32 + 1).to_le_bytes())?;
    out.write_all(&[kind])?;
    out.write_all(body)
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Fresh = 0,
    Held = 1,
    NoCommand = 2,
}

/// The engine in a live loop: a refused step (counted by the engine's `refused_steps`) holds the last valid
/// command of the episode.
pub struct Controller<T> {
    engine: Engine<T>,
    joints: Vec<T>,
    command: Vec<T>,
    points: Vec<T>,
    has_command: bool,
    pub steps: u64,
    body: Vec<u8>,
}

impl<T: Scalar> Controller<T> {
    pub fn new(engine: Engine<T>) -> Self {
        let (d, k) = (engine.model().config.joint_dim, engine.model().config.k_points);
        let body = Vec::with_capacity(6 + 4 * (d + 2 * k));
        Self { engine, joints: vec![T::ZERO; d], command: vec![T::ZERO; d], points: vec![T::ZERO; 2 * k], has_command: false,
               steps: 0, body }
    }

    pub fn engine(&self) -> &Engine<T> {
        &self.engine
    }

    pub fn reset(&mut self) {
        self.engine.reset();
        self.has_command = false;
    }

    /// One control step from raw observation bytes; returns the command frame's body (after the kind byte).
    pub fn step(&mut self, joints: &[u8], image: &[u8]) -> &[u8] {
        for (j, b) in self.joints.iter_mut().zip(joints.chunks_exact(4)) {
            *j = T::from_f32(f32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        }
        let clamped_before = self.engine.counts().clamped_joints;
        let status = match self.engine.step(Image::U8Hwc(image), &self.joints, Mode::Control) {
            Ok(out) => {
                self.command.copy_from_slice(out.joints);
                self.points.copy_from_slice(out.enc_points);
                self.has_command = true;
                Status::Fresh
            }
            Err(_) if self.has_command => Status::Held,
            Err(_) => Status::NoCommand,
        };
        let clamped = (self.engine.counts().clamped_joints - clamped_before) as u8;
        self.body.clear();
        self.body.extend_from_slice(&(self.steps as u32).to_le_bytes());
        self.body.extend_from_slice(&[status as u8, if status == Status::Fresh { clamped } else { 0 }]);
        if status != Status::NoCommand {
            for v in self.command.iter().chain(&self.points) {
                self.body.extend_from_slice(&(v.to_f64() as f32).to_le_bytes());
            }
        }
        self.steps += 1;
        &self.body
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_and_bad_frames_are_errors() {
        let mut wire = Vec::new();
        let mut body = vec![0u8; 8];
        body.extend_from_slice(&[7u8; 12]);
        write_frame(&mut wire, b'O', &body).unwrap();
        write_frame(&mut wire, b'R', &[]).unwrap();
        write_frame(&mut wire, b'X', &[]).unwrap();
        let mut input = &wire[..];
        let mut buf = Vec::new();
        let req = read_request(&mut input, &mut buf, 2, 12).unwrap().unwrap();
        assert_eq!(req, Request::Observation { joints: &[0; 8], image: &[7; 12] });
        assert_eq!(read_request(&mut input, &mut buf, 2, 12).unwrap(), Some(Request::Reset));
        assert!(matches!(read_request(&mut input, &mut buf, 2, 12), Err(ProtocolError::UnknownKind('X'))));
        assert!(read_request(&mut input, &mut buf, 2, 12).unwrap().is_none());
        let huge = [0xffu8, 0xff, 0xff, 0x7f];
        assert!(matches!(read_request(&mut &huge[..], &mut buf, 2, 12), Err(ProtocolError::TooLong { .. })));
        let mut short = Vec::new();
        write_frame(&mut short, b'O', &[0; 5]).unwrap();
        assert!(matches!(read_request(&mut &short[..], &mut buf, 2, 12), Err(ProtocolError::ObservationSize { found: 5, expected: 20 })));
    }
}
