//! Reading recorded sequences in EIPL's layout (`images.npy` uint8 (N, T, H, W, 3),
//! `joints.npy` float32 (N, T, D)), for replaying them without Python.

use std::path::Path;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum DatasetError {
    #[error("{path}: cannot read file: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("{path}: {problem}")]
    Format { path: String, problem: String },
}

/// A C-ordered array from a `.npy` file.
#[derive(Debug, Clone)]
pub struct NpyArray<T> {
    pub shape: Vec<usize>,
    pub data: Vec<T>,
}

/// Parses the `.npy` header: (dtype descr, shape, offset of the data).
fn header(bytes: &[u8], path: &str) -> Result<(String, Vec<usize>, usize), DatasetError> {
    let bad = |problem: &str| DatasetError::Format { path: path.to_string(), problem: problem.to_string() };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad("not a .npy file"));
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        _ => return Err(bad("unsupported .npy version")),
    };
    let text = bytes.get(start..start + len).and_then(|h| std::str::from_utf8(h).ok()).ok_or_else(|| bad("truncated header"))?;
    let field = |key: &str| -> Option<&str> {
        let rest = text.get(text.find(&format!("'{key}':"))? + key.len() + 3..)?;
        Some(rest.trim_start())
    };
    let descr = field("descr").and_then(|r| r.strip_prefix('\'')).and_then(|r| r.split('\'').next()).ok_or_else(|| bad("no descr"))?;
    if !field("fortran_order").is_some_and(|r| r.starts_with("False")) {
        return Err(bad("Fortran-ordered arrays are not supported"));
    }
    let dims = field("shape").and_then(|r| r.strip_prefix('(')).and_then(|r| r.split(')').next()).ok_or_else(|| bad("no shape"))?;
    let shape = dims
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().map_err(|_| bad("bad shape")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok((descr.to_string(), shape, start + len))
}

fn read(path: &Path, descr: &str, item: usize) -> Result<(Vec<usize>, Vec<u8>), DatasetError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io { path: name.clone(), source })?;
    let (found, shape, offset) = header(&bytes, &name)?;
    if found != descr {
        return Err(DatasetError::Format { path: name, problem: format!("dtype {found}, expected {descr}") });
    }
    // checked: a header may claim any shape, the data must then be in the file
    let n = shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
    let end = n.and_then(|n| n.checked_mul(item)).and_then(|len| len.checked_add(offset));
    let data = end.and_then(|end| bytes.get(offset..end)).ok_or_else(|| DatasetError::Format {
        path: name.clone(),
        problem: format!("holds fewer values than its shape {shape:?}"),
    })?;
    Ok((shape, data.to_vec()))
}

pub fn read_u8(path: &Path) -> Result<NpyArray<u8>, DatasetError> {
    let (shape, data) = read(path, "|u1", 1)?;
    Ok(NpyArray { shape, data })
}

pub fn read_f32(path: &Path) -> Result<NpyArray<f32>, DatasetError> {
    let (shape, bytes) = read(path, "<f4", 4)?;
    let data = bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    Ok(NpyArray { shape, data })
}

/// The images and joints of a dataset directory, with their shapes checked against each other.
#[derive(Debug, Clone)]
pub struct Recording {
    pub images: NpyArray<u8>,  // (N, T, H, W, 3)
    pub joints: NpyArray<f32>, // (N, T, D)
}

impl Recording {
    pub fn load(dir: &Path) -> Result<Self, DatasetError> {
        let images = read_u8(&dir.join("images.npy"))?;
        let joints = read_f32(&dir.join("joints.npy"))?;
        let problem = |p: String| DatasetError::Format { path: dir.join("joints.npy").display().to_string(), problem: p };
        if images.shape.len() != 5 || images.shape[4] != 3 {
            return Err(DatasetError::Format {
                path: dir.join("images.npy").display().to_string(),
                problem: format!("shape {:?}, expected (N, T, H, W, 3)", images.shape),
            });
        }
        if joints.shape.len() != 3 || joints.shape[..2] != images.shape[..2] {
            return Err(problem(format!("shape {:?} does not match images.npy's (N, T) {:?}", joints.shape, &images.shape[..2])));
        }
        Ok(Self { images, joints })
    }

    /// (sequences, steps, joints, height, width)
    pub fn dims(&self) -> (usize, usize, usize, usize, usize) {
        let s = &self.images.shape;
        (s[0], s[1], self.joints.shape[2], s[2], s[3])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(header: &str, data: &[u8]) -> Vec<u8> {
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(data);
        out
    }

    fn read_bytes(name: &str, bytes: &[u8]) -> Result<NpyArray<u8>, DatasetError> {
        let path = std::env::temp_dir().join(format!("hsarnn-npy-{}-{name}.npy", std::process::id()));
        std::fs::write(&path, bytes).unwrap();
        let out = read_u8(&path);
        std::fs::remove_file(&path).unwrap();
        out
    }

    #[test]
    fn hostile_npy_headers_are_errors_not_panics() {
        let good = npy("{'descr': '|u1', 'fortran_order': False, 'shape': (2, 3), }", &[1, 2, 3, 4, 5, 6]);
        assert_eq!(read_bytes("good", &good).unwrap().shape, vec![2, 3]);
        let cases = [
            ("overflow", npy("{'descr': '|u1', 'fortran_order': False, 'shape': (18446744073709551615, 3), }", &[0; 6]),
             "holds fewer values than its shape"),
            ("short", npy("{'descr': '|u1', 'fortran_order': False, 'shape': (2, 4), }", &[0; 6]), "holds fewer values"),
            ("ends_at_key", npy("{'descr':", &[]), "no descr"),
            ("multibyte", npy("{'descr':\u{e9}\u{e9}\u{e9}", &[]), "no descr"),
        ];
        for (name, bytes, expected) in cases {
            let err = read_bytes(name, &bytes).unwrap_err().to_string();
            assert!(err.contains(expected), "{name}: {err}");
        }
    }
}
