//! Python bindings, built by maturin as the native module `hsarnn`: every op
//! on numpy arrays (float32 or float64, chosen by the input's dtype) and the
//! stepping engine. Errors surface as Python exceptions with the Rust message.

use pyo3::prelude::*;

#[pymodule]
mod hsarnn {
    use std::path::PathBuf;

    use numpy::ndarray::{ArrayD, IxDyn};
    use numpy::{Element, IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
    use pyo3::exceptions::{PyTypeError, PyValueError};
    use pyo3::prelude::*;
    use pyo3::types::PyDict;

    use crate::ops::activation;
    use crate::ops::conv::{Conv2d, ConvTranspose2d, Convolution};
    use crate::ops::linear::Linear;
    use crate::ops::lstm::LstmCell;
    use crate::ops::softmax_transform::Bins;
    use crate::ops::spatial_softmax as attention;
    use crate::kinematics::KinematicTree;
    use crate::{Engine, Image, Mode, Model, Scalar, StepOutput};

    #[pymodule_export]
    const ARTIFACT_FORMAT_VERSION: u32 = crate::ARTIFACT_FORMAT_VERSION;

    // Python's convention for a package version, hence the lower-case name.
    #[allow(non_upper_case_globals)]
    #[pymodule_export]
    const __version__: &str = env!("CARGO_PKG_VERSION");

    /// A float array argument: its values in row-major order and its shape.
    struct Tensor<T> {
        data: Vec<T>,
        shape: Vec<usize>,
    }

    fn tensor<T: Element + Copy>(obj: &Bound<'_, PyAny>, name: &str, ndim: usize) -> PyResult<Tensor<T>> {
        let array: PyReadonlyArrayDyn<'_, T> = obj.extract().map_err(|_| {
            PyTypeError::new_err(format!("{name}: expected a numpy array of {}", std::any::type_name::<T>()))
        })?;
        if array.ndim() != ndim {
            return Err(PyValueError::new_err(format!("{name}: expected {ndim} dimensions, got shape {:?}", array.shape())));
        }
        Ok(Tensor { shape: array.shape().to_vec(), data: array.as_array().iter().copied().collect() })
    }

    fn output<'py, T: Element>(py: Python<'py>, data: Vec<T>, shape: &[usize]) -> Bound<'py, PyArrayDyn<T>> {
        ArrayD::from_shape_vec(IxDyn(shape), data).expect("output shape matches its length").into_pyarray(py)
    }

    fn expect(name: &str, found: &[usize], expected: &[usize]) -> PyResult<()> {
        if found == expected {
            Ok(())
        } else {
            Err(PyValueError::new_err(format!("{name}: shape {found:?}, expected {expected:?}")))
        }
    }

    fn is_f64(obj: &Bound<'_, PyAny>) -> bool {
        obj.extract::<PyReadonlyArrayDyn<'_, f64>>().is_ok()
    }

    /// Calls `$f::<f64>` when the first array is float64, else `$f::<f32>`.
    macro_rules! by_dtype {
        ($first:expr, $f:ident($($arg:expr),*)) => {
            if is_f64($first) { $f::<f64>($($arg),*) } else { $f::<f32>($($arg),*) }
        };
    }

    fn conv<'py, C: Convolution>(py: Python<'py>, x: &Bound<'py, PyAny>, weight: &Bound<'py, PyAny>, bias: &Bound<'py, PyAny>,
                                 transposed: bool) -> PyResult<Bound<'py, PyAny>>
    where
        C::Elem: Element,
    {
        let x = tensor::<C::Elem>(x, "x", 4)?;
        let w = tensor::<C::Elem>(weight, "weight", 4)?;
        let b = tensor::<C::Elem>(bias, "bias", 1)?;
        let (n, c, h, wd) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
        let (cin, cout, k) = if transposed { (w.shape[0], w.shape[1], w.shape[2]) } else { (w.shape[1], w.shape[0], w.shape[2]) };
        expect("weight", &w.shape, &if transposed { [c, cout, k, k] } else { [cout, c, k, k] })?;
        expect("bias", &b.shape, &[cout])?;
        if !transposed && (h < k || wd < k) {
            return Err(PyValueError::new_err(format!("x: {h}x{wd} maps are smaller than the {k}x{k} kernel")));
        }
        let layer = C::new(w.data, b.data, cin, cout, k);
        let (ho, wo) = layer.output_size(h, wd);
        let mut scratch = vec![C::Elem::ZERO; layer.scratch_len(h, wd)];
        let mut out = vec![C::Elem::ZERO; n * cout * ho * wo];
        for (xi, oi) in x.data.chunks_exact(c * h * wd).zip(out.chunks_exact_mut(cout * ho * wo)) {
            layer.forward(xi, h, wd, &mut scratch, oi);
        }
        Ok(output(py, out, &[n, cout, ho, wo]).into_any())
    }

    /// PyTorch's conv2d with stride 1 and no padding: x (N, C, H, W), weight (O, C, k, k), bias (O).
    #[pyfunction]
    fn conv2d<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, weight: &Bound<'py, PyAny>, bias: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        if is_f64(x) {
            conv::<Conv2d<f64>>(py, x, weight, bias, false)
        } else {
            conv::<Conv2d<f32>>(py, x, weight, bias, false)
        }
    }

    /// PyTorch's conv_transpose2d with stride 1 and no padding: x (N, C, H, W), weight (C, O, k, k), bias (O).
    #[pyfunction]
    fn conv_transpose2d<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, weight: &Bound<'py, PyAny>, bias: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        if is_f64(x) {
            conv::<ConvTranspose2d<f64>>(py, x, weight, bias, true)
        } else {
            conv::<ConvTranspose2d<f32>>(py, x, weight, bias, true)
        }
    }

    fn leaky_relu_t<'py, T: Scalar + Element>(py: Python<'py>, x: &Bound<'py, PyAny>, slope: f64) -> PyResult<Bound<'py, PyAny>> {
        let array: PyReadonlyArrayDyn<'_, T> = x.extract()?;
        let shape = array.shape().to_vec();
        let mut data: Vec<T> = array.as_array().iter().copied().collect();
        activation::leaky_relu(&mut data, T::from_f64(slope));
        Ok(output(py, data, &shape).into_any())
    }

    /// LeakyReLU of an array of any shape.
    #[pyfunction]
    #[pyo3(signature = (x, slope = 0.3))]
    fn leaky_relu<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, slope: f64) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(x, leaky_relu_t(py, x, slope))
    }

    fn linear_layer<T: Scalar + Element>(weight: &Bound<'_, PyAny>, bias: &Bound<'_, PyAny>, name: &str) -> PyResult<Linear<T>> {
        let w = tensor::<T>(weight, &format!("{name}weight"), 2)?;
        let b = tensor::<T>(bias, &format!("{name}bias"), 1)?;
        expect(&format!("{name}bias"), &b.shape, &[w.shape[0]])?;
        Ok(Linear { weight: w.data, bias: b.data, in_features: w.shape[1], out_features: w.shape[0] })
    }

    fn linear_t<'py, T: Scalar + Element>(py: Python<'py>, x: &Bound<'py, PyAny>, weight: &Bound<'py, PyAny>,
                                           bias: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let x = tensor::<T>(x, "x", 2)?;
        let layer = linear_layer::<T>(weight, bias, "")?;
        expect("x", &x.shape, &[x.shape[0], layer.in_features])?;
        let mut out = vec![T::ZERO; x.shape[0] * layer.out_features];
        layer.forward(&x.data, &mut out);
        Ok(output(py, out, &[x.shape[0], layer.out_features]).into_any())
    }

    /// PyTorch's linear: x (N, in), weight (out, in), bias (out).
    #[pyfunction]
    fn linear<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, weight: &Bound<'py, PyAny>, bias: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(x, linear_t(py, x, weight, bias))
    }

    #[allow(clippy::too_many_arguments)]
    fn lstm_cell_t<'py, T: Scalar + Element>(py: Python<'py>, x: &Bound<'py, PyAny>, h: &Bound<'py, PyAny>, c: &Bound<'py, PyAny>,
                                              w_ih: &Bound<'py, PyAny>, w_hh: &Bound<'py, PyAny>, b_ih: &Bound<'py, PyAny>,
                                              b_hh: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        let x = tensor::<T>(x, "x", 2)?;
        let h = tensor::<T>(h, "h", 2)?;
        let mut c = tensor::<T>(c, "c", 2)?;
        let input = linear_layer::<T>(w_ih, b_ih, "ih ")?;
        let hidden = linear_layer::<T>(w_hh, b_hh, "hh ")?;
        let (n, units) = (x.shape[0], hidden.in_features);
        expect("weight_ih", &[input.out_features, input.in_features], &[4 * units, x.shape[1]])?;
        expect("weight_hh", &[hidden.out_features, hidden.in_features], &[4 * units, units])?;
        expect("h", &h.shape, &[n, units])?;
        expect("c", &c.shape, &[n, units])?;
        let cell = LstmCell { input, hidden, hidden_size: units };
        let mut scratch = vec![T::ZERO; cell.scratch_len()];
        let mut h_out = vec![T::ZERO; n * units];
        let inputs = x.shape[1];
        for i in 0..n {
            let (h_prev, c_i) = (&h.data[i * units..(i + 1) * units], &mut c.data[i * units..(i + 1) * units]);
            cell.forward(&x.data[i * inputs..(i + 1) * inputs], h_prev, c_i, &mut h_out[i * units..(i + 1) * units], &mut scratch);
        }
        Ok((output(py, h_out, &[n, units]), output(py, c.data, &[n, units])).into_pyobject(py)?.into_any())
    }

    /// PyTorch's LSTMCell: (h', c') from x (N, in), h, c (N, H) and the cell's four tensors.
    #[pyfunction]
    #[allow(clippy::too_many_arguments)]
    fn lstm_cell<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, h: &Bound<'py, PyAny>, c: &Bound<'py, PyAny>, weight_ih: &Bound<'py, PyAny>,
                      weight_hh: &Bound<'py, PyAny>, bias_ih: &Bound<'py, PyAny>, bias_hh: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(x, lstm_cell_t(py, x, h, c, weight_ih, weight_hh, bias_ih, bias_hh))
    }

    fn spatial_softmax_t<'py, T: Scalar + Element>(py: Python<'py>, x: &Bound<'py, PyAny>, temperature: f64) -> PyResult<Bound<'py, PyAny>> {
        let x = tensor::<T>(x, "x", 4)?;
        let (n, c, h, w) = (x.shape[0], x.shape[1], x.shape[2], x.shape[3]);
        let mut scratch = vec![T::ZERO; h * w];
        let mut out = vec![T::ZERO; n * c * 2];
        for (xi, oi) in x.data.chunks_exact(c * h * w).zip(out.chunks_exact_mut(2 * c)) {
            attention::spatial_softmax(xi, c, h, w, T::from_f64(temperature), &mut scratch, oi);
        }
        Ok(output(py, out, &[n, c, 2]).into_any())
    }

    /// Feature maps (N, C, H, W) -> expected coordinates (N, C, 2) as [x, y].
    #[pyfunction]
    #[pyo3(signature = (x, temperature = 1e-4))]
    fn spatial_softmax<'py>(py: Python<'py>, x: &Bound<'py, PyAny>, temperature: f64) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(x, spatial_softmax_t(py, x, temperature))
    }

    fn heatmap_t<'py, T: Scalar + Element>(py: Python<'py>, points: &Bound<'py, PyAny>, height: usize, width: usize,
                                            size: f64) -> PyResult<Bound<'py, PyAny>> {
        let p = tensor::<T>(points, "points", 3)?;
        let (n, c) = (p.shape[0], p.shape[1]);
        expect("points", &p.shape, &[n, c, 2])?;
        let mut out = vec![T::ZERO; n * c * height * width];
        for (pi, oi) in p.data.chunks_exact(2 * c).zip(out.chunks_exact_mut(c * height * width)) {
            attention::heatmap(pi, c, height, width, T::from_f64(size), oi);
        }
        Ok(output(py, out, &[n, c, height, width]).into_any())
    }

    /// Points (N, C, 2) -> heatmaps (N, C, H, W) exp(-|g - p|^2 / size) (the inverse spatial softmax).
    #[pyfunction]
    #[pyo3(signature = (points, height, width, size = 0.1))]
    fn heatmap<'py>(py: Python<'py>, points: &Bound<'py, PyAny>, height: usize, width: usize, size: f64) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(points, heatmap_t(py, points, height, width, size))
    }

    fn st_decode_t<'py, T: Scalar + Element>(py: Python<'py>, logits: &Bound<'py, PyAny>, margin: f64, mode: &str) -> PyResult<Bound<'py, PyAny>> {
        let l = tensor::<T>(logits, "logits", 3)?;
        let (n, d, count) = (l.shape[0], l.shape[1], l.shape[2]);
        let width = (1.0 + 2.0 * margin) / count as f64;
        let bins = Bins { count, low: T::from_f64(-margin), width: T::from_f64(width) };
        let mut out = vec![T::ZERO; n * d];
        match mode {
            "argmax" => bins.decode_argmax(&l.data, &mut out),
            "expectation" => bins.decode_expectation(&l.data, &mut out),
            _ => return Err(PyValueError::new_err(format!("mode: unknown decode {mode:?}; use 'argmax' or 'expectation'"))),
        }
        Ok(output(py, out, &[n, d]).into_any())
    }

    /// Softmax Transformation decode: logits (N, D, bins) over [-margin, 1 + margin] -> values (N, D).
    #[pyfunction]
    #[pyo3(signature = (logits, margin = 0.05, mode = "argmax"))]
    fn st_decode<'py>(py: Python<'py>, logits: &Bound<'py, PyAny>, margin: f64, mode: &str) -> PyResult<Bound<'py, PyAny>> {
        by_dtype!(logits, st_decode_t(py, logits, margin, mode))
    }

    enum AnyEngine {
        F32(Engine<f32>),
        F64(Engine<f64>),
    }

    /// The engine for one artifact: `Model(path, dtype="float32")`.
    #[pyclass(name = "Model", unsendable)]
    struct PyModel {
        engine: AnyEngine,
    }

    fn parse_mode(mode: &str) -> PyResult<Mode> {
        match mode {
            "full" => Ok(Mode::Full),
            "control" => Ok(Mode::Control),
            _ => Err(PyValueError::new_err(format!("mode: {mode:?} is neither 'full' nor 'control'"))),
        }
    }

    fn step_dict<'py, T: Scalar + Element>(py: Python<'py>, out: StepOutput<'_, T>, (h, w): (usize, usize), d: usize)
                                            -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        dict.set_item("joints", output(py, out.joints.to_vec(), &[d]))?;
        dict.set_item("joints_normalized", output(py, out.joints_normalized.to_vec(), &[d]))?;
        dict.set_item("points", output(py, out.points.to_vec(), &[out.points.len()]))?;
        dict.set_item("enc_points", output(py, out.enc_points.to_vec(), &[out.enc_points.len()]))?;
        dict.set_item("image", out.image.map(|img| output(py, img.to_vec(), &[3, h, w])))?;
        dict.set_item("logits", out.logits.map(|l| output(py, l.to_vec(), &[d, l.len() / d])))?;
        Ok(dict)
    }

    fn step_t<'py, T: Scalar + Element>(py: Python<'py>, engine: &mut Engine<T>, image: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>,
                                         mode: Mode, normalized: bool) -> PyResult<Bound<'py, PyDict>> {
        let joints = tensor::<T>(joints, "joints", 1)?;
        let (h, w) = engine.model().config.image_size;
        let pixels = match image.extract::<PyReadonlyArrayDyn<'_, u8>>() {
            Ok(a) => {
                expect("image (uint8)", a.shape(), &[h, w, 3])?;
                Some(a.as_array().iter().copied().collect::<Vec<u8>>())
            }
            Err(_) => None,
        };
        let floats = match pixels {
            Some(_) => Vec::new(),
            None => {
                let t = tensor::<T>(image, "image", 3)?;
                expect("image (float)", &t.shape, &[3, h, w])?;
                t.data
            }
        };
        let frame = match &pixels {
            Some(p) => Image::U8Hwc(p),
            None => Image::Chw(&floats),
        };
        let (size, d) = (engine.model().config.image_size, engine.model().config.joint_dim);
        let result = if normalized { engine.step_normalized(frame, &joints.data, mode) } else { engine.step(frame, &joints.data, mode) };
        step_dict(py, result.map_err(|e| PyValueError::new_err(e.to_string()))?, size, d)
    }

    /// Steps through recorded frames, feeding back the engine's own joints, as `reference.rollout.rollout`.
    fn rollout_t<'py, T: Scalar + Element>(py: Python<'py>, engine: &mut Engine<T>, images: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>,
                                            feedback: f64, mode: Mode) -> PyResult<Bound<'py, PyDict>> {
        let c = &engine.model().config;
        let ((h, w), d, k) = (c.image_size, c.joint_dim, c.k_points);
        let images = tensor::<T>(images, "images", 4)?;
        let joints = tensor::<T>(joints, "joints", 2)?;
        let steps = joints.shape[0];
        expect("images", &images.shape, &[steps, 3, h, w])?;
        expect("joints", &joints.shape, &[steps, d])?;
        let (mut out_joints, mut out_points, mut out_enc) = (Vec::new(), Vec::new(), Vec::new());
        let mut out_images = Vec::new();
        let mut x = joints.data[..d].to_vec();
        let (a, b) = (T::from_f64(feedback), T::from_f64(1.0 - feedback));
        for t in 0..steps {
            if t > 0 {
                let recorded = &joints.data[t * d..(t + 1) * d];
                let previous = &out_joints[(t - 1) * d..t * d];
                for j in 0..d {
                    x[j] = a * previous[j] + b * recorded[j];
                }
            }
            let frame = Image::Chw(&images.data[t * 3 * h * w..(t + 1) * 3 * h * w]);
            let out = engine.step_normalized(frame, &x, mode).map_err(|e| PyValueError::new_err(e.to_string()))?;
            out_joints.extend_from_slice(out.joints_normalized);
            out_points.extend_from_slice(out.points);
            out_enc.extend_from_slice(out.enc_points);
            if let Some(img) = out.image {
                out_images.extend_from_slice(img);
            }
        }
        let dict = PyDict::new(py);
        dict.set_item("joints", output(py, out_joints, &[steps, d]))?;
        dict.set_item("points", output(py, out_points, &[steps, 2 * k]))?;
        dict.set_item("enc_points", output(py, out_enc, &[steps, 2 * k]))?;
        dict.set_item("images", (mode == Mode::Full).then(|| output(py, out_images, &[steps, 3, h, w])))?;
        Ok(dict)
    }

    fn time_t<'py, T: Scalar + Element>(py: Python<'py>, engine: &mut Engine<T>, image: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>,
                                         steps: usize, mode: Mode, warmup: usize) -> PyResult<Bound<'py, PyAny>> {
        let (h, w) = engine.model().config.image_size;
        let image = tensor::<T>(image, "image", 3)?;
        expect("image", &image.shape, &[3, h, w])?;
        let joints = tensor::<T>(joints, "joints", 1)?;
        let mut seconds = Vec::with_capacity(steps);
        for i in 0..warmup + steps {
            let tic = std::time::Instant::now();
            engine.step_normalized(Image::Chw(&image.data), &joints.data, mode).map_err(|e| PyValueError::new_err(e.to_string()))?;
            if i >= warmup {
                seconds.push(tic.elapsed().as_secs_f64());
            }
        }
        Ok(output(py, seconds, &[steps]).into_any())
    }

    #[pymethods]
    impl PyModel {
        #[new]
        #[pyo3(signature = (path, dtype = "float32"))]
        fn new(path: PathBuf, dtype: &str) -> PyResult<Self> {
            let err = |e: crate::ArtifactError| PyValueError::new_err(e.to_string());
            let engine = match dtype {
                "float32" => AnyEngine::F32(Engine::new(Model::load(&path).map_err(err)?)),
                "float64" => AnyEngine::F64(Engine::new(Model::load(&path).map_err(err)?)),
                _ => return Err(PyValueError::new_err(format!("dtype: {dtype:?} is neither 'float32' nor 'float64'"))),
            };
            Ok(Self { engine })
        }

        /// One step: image uint8 (H, W, 3) or float (3, H, W) in [0, 1]; joints (D,) raw, or normalised if `normalized`.
        #[pyo3(signature = (image, joints, mode = "full", normalized = false))]
        fn step<'py>(&mut self, py: Python<'py>, image: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>, mode: &str,
                     normalized: bool) -> PyResult<Bound<'py, PyDict>> {
            let mode = parse_mode(mode)?;
            match &mut self.engine {
                AnyEngine::F32(e) => step_t(py, e, image, joints, mode, normalized),
                AnyEngine::F64(e) => step_t(py, e, image, joints, mode, normalized),
            }
        }

        /// Resets, then steps through images (T, 3, H, W) in [0, 1] from normalised joints (T, D):
        /// the input at step t > 0 is feedback * previous prediction + (1 - feedback) * joints[t].
        /// Returns normalised joints, points and enc_points over T (and images in full mode).
        #[pyo3(signature = (images, joints, feedback = 1.0, mode = "control"))]
        fn rollout<'py>(&mut self, py: Python<'py>, images: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>, feedback: f64,
                        mode: &str) -> PyResult<Bound<'py, PyDict>> {
            let mode = parse_mode(mode)?;
            self.reset();
            match &mut self.engine {
                AnyEngine::F32(e) => rollout_t(py, e, images, joints, feedback, mode),
                AnyEngine::F64(e) => rollout_t(py, e, images, joints, feedback, mode),
            }
        }

        /// Times `steps` engine steps inside Rust (no Python in the loop) on one frame (3, H, W) and
        /// normalised joints, after `warmup` untimed ones; returns the seconds of each step.
        #[pyo3(signature = (image, joints, steps, mode = "full", warmup = 10))]
        fn time_steps<'py>(&mut self, py: Python<'py>, image: &Bound<'py, PyAny>, joints: &Bound<'py, PyAny>, steps: usize,
                           mode: &str, warmup: usize) -> PyResult<Bound<'py, PyAny>> {
            let mode = parse_mode(mode)?;
            match &mut self.engine {
                AnyEngine::F32(e) => time_t(py, e, image, joints, steps, mode, warmup),
                AnyEngine::F64(e) => time_t(py, e, image, joints, steps, mode, warmup),
            }
        }

        /// Zero recurrent state, as at the start of an episode.
        fn reset(&mut self) {
            match &mut self.engine {
                AnyEngine::F32(e) => e.reset(),
                AnyEngine::F64(e) => e.reset(),
            }
        }

        /// The recurrent state tensors, in the reference's tuple order.
        #[getter]
        fn state<'py>(&self, py: Python<'py>) -> Vec<Bound<'py, PyAny>> {
            match &self.engine {
                AnyEngine::F32(e) => e.state().iter().map(|s| output(py, s.clone(), &[s.len()]).into_any()).collect(),
                AnyEngine::F64(e) => e.state().iter().map(|s| output(py, s.clone(), &[s.len()]).into_any()).collect(),
            }
        }

        /// What the live-input rule did since loading: refused_steps (non-finite input or output,
        /// the step raised and the state stayed as before) and clamped_joints (commands clamped into
        /// the joint bounds, one per joint and step).
        #[getter]
        fn counts(&self) -> std::collections::HashMap<&'static str, u64> {
            let c = match &self.engine {
                AnyEngine::F32(e) => e.counts(),
                AnyEngine::F64(e) => e.counts(),
            };
            [("refused_steps", c.refused_steps), ("clamped_joints", c.clamped_joints)].into_iter().collect()
        }

        #[getter]
        fn name(&self) -> String {
            match &self.engine {
                AnyEngine::F32(e) => e.model().config.name.clone(),
                AnyEngine::F64(e) => e.model().config.name.clone(),
            }
        }

        #[getter]
        fn dtype(&self) -> &'static str {
            match &self.engine {
                AnyEngine::F32(_) => "float32",
                AnyEngine::F64(_) => "float64",
            }
        }
    }

    /// Forward kinematics of a URDF: `Kinematics(path)`.
    #[pyclass(name = "Kinematics", frozen)]
    struct PyKinematics {
        tree: KinematicTree,
    }

    #[pymethods]
    impl PyKinematics {
        #[new]
        fn new(path: PathBuf) -> PyResult<Self> {
            let tree = KinematicTree::from_file(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
            Ok(Self { tree })
        }

        /// Independent movable joints, the default column order of `q`.
        #[getter]
        fn joint_names(&self) -> Vec<String> {
            self.tree.joint_names().to_vec()
        }

        #[getter]
        fn links(&self) -> Vec<String> {
            self.tree.links().to_vec()
        }

        /// Pose of `frame` for each row of `q` (T, n) float64, whose columns are
        /// `joint_names` (default: this URDF's order): positions (T, 3) and rotations (T, 3, 3).
        #[pyo3(signature = (q, frame, joint_names = None))]
        fn fk<'py>(&self, py: Python<'py>, q: &Bound<'py, PyAny>, frame: &str, joint_names: Option<Vec<String>>)
                   -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>)> {
            let q = tensor::<f64>(q, "q", 2)?;
            let (rows, cols) = (q.shape[0], q.shape[1]);
            let err = |e: crate::KinematicsError| PyValueError::new_err(e.to_string());
            let ordered = match joint_names {
                None => q.data,
                Some(names) => {
                    if names.len() != cols {
                        return Err(PyValueError::new_err(format!("joint_names: {} names for {cols} columns of q", names.len())));
                    }
                    let names: Vec<&str> = names.iter().map(String::as_str).collect();
                    let columns = self.tree.columns(&names).map_err(err)?;
                    (0..rows).flat_map(|r| columns.iter().map(move |&c| (r, c))).map(|(r, c)| q.data[r * cols + c]).collect()
                }
            };
            let poses = py.detach(|| self.tree.forward(frame, &ordered)).map_err(err)?;
            let positions = poses.iter().flat_map(|p| p.translation.vector.iter().copied()).collect();
            let rotations = poses
                .iter()
                .flat_map(|p| (0..3).flat_map(move |r| (0..3).map(move |c| p.rotation.matrix()[(r, c)])))
                .collect();
            Ok((output(py, positions, &[rows, 3]).into_any(), output(py, rotations, &[rows, 3, 3]).into_any()))
        }
    }
}
