//! `topoformer.Model`: a loaded checkpoint and `predict(leader, action)` (feature `model`).

use std::path::PathBuf;
use std::sync::Mutex;

use pyo3::exceptions::PyOSError;
use pyo3::prelude::*;
use topoformer_model::{Decoding, ModelError, Predictor};

use crate::convert::{array3, np};
use crate::errors::{core_err, heavy, Fail, TopoformerError};

/// Model errors as Python exceptions: file-system failures `OSError`, the rest
/// `TopoformerError`, with the CLI's message.
fn model_fail(e: ModelError) -> Fail {
    match e {
        ModelError::Core(core) => Fail::Core(core),
        io @ ModelError::Io { .. } => Fail::Io(io.to_string()),
        other => Fail::Other(other.to_string()),
    }
}

/// A trained TopoFormer checkpoint, ready to predict followers.
#[pyclass(module = "topoformer", name = "Model")]
pub struct Model {
    inner: Mutex<Predictor>,
    path: String,
    layout: String,
    labels: Vec<String>,
    fps: f32,
    decoding: Decoding,
    networks: usize,
}

#[pymethods]
impl Model {
    /// Loads a checkpoint (`.safetensors` with its config and labels).
    #[new]
    fn new(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let (predictor, path) = heavy(py, move || {
            let predictor = Predictor::load(&path).map_err(model_fail)?;
            Ok((predictor, path))
        })?;
        // The path users see in reports and in the .blend (`topoformer_checkpoint`): absolute
        // and without `..`, whichever way it was given (e.g. `default_checkpoint()`).
        let shown = std::fs::canonicalize(&path)
            .map_err(|e| PyOSError::new_err(format!("{}: {e}", path.display())))?
            .display()
            .to_string();
        let layout = predictor.layout().as_str().to_string();
        let labels = predictor.labels().to_vec();
        let fps = predictor.fps();
        let decoding = predictor.decoding();
        let networks = predictor.networks().len();
        Ok(Model {
            inner: Mutex::new(predictor),
            path: shown,
            layout,
            labels,
            fps,
            decoding,
            networks,
        })
    }

    /// Name of the skeleton layout the model was trained on.
    #[getter]
    fn layout(&self) -> &str {
        &self.layout
    }

    /// Interaction class labels, in the model's class order.
    #[getter]
    fn labels(&self) -> Vec<String> {
        self.labels.clone()
    }

    /// Frame rate the model works at: a leader at another rate is given with `predict`'s
    /// `fps`, and resampled to it.
    #[getter]
    fn fps(&self) -> f64 {
        crate::convert::decimal(self.fps)
    }

    /// The checkpoint's default decoding mode: `autoregressive` or `parallel`.
    #[getter]
    fn decoding(&self) -> &'static str {
        self.decoding.as_str()
    }

    /// How many networks the checkpoint holds: 1, or an ensemble's count (its prediction is
    /// the mean of theirs).
    #[getter]
    fn networks(&self) -> usize {
        self.networks
    }

    /// The checkpoint path (absolute, symbolic links and `..` resolved).
    #[getter]
    fn path(&self) -> &str {
        &self.path
    }

    /// Predicts the follower `[T, J, 3]` (float32, metres) for a leader motion `[T, J, 3]`
    /// and an interaction class (one of `labels`), decoded `autoregressive` or `parallel`
    /// (default: the checkpoint's `decoding`). The leader is at the model's `fps`, or at
    /// `fps` when given: then it is resampled to the model's rate, predicted, and the
    /// follower resampled back, one pose per leader frame (the last frames, within one model
    /// frame of the end, hold the last predicted pose). With `floor_contact` (the default)
    /// the follower is shifted vertically so that its floor (the median over the frames of
    /// its lowest joint's height) is the leader's; `False` keeps the network's own height.
    /// `progress(done, total)`, when given, is called after each predicted window (a long
    /// take is predicted in overlapping windows; an ensemble's networks count one each);
    /// an exception it raises stops the prediction and is raised by `predict`.
    #[pyo3(signature = (leader, action, decoding=None, fps=None, floor_contact=true, progress=None))]
    // Python's keyword arguments, one per option of the call.
    #[allow(clippy::too_many_arguments)]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        leader: &Bound<'py, PyAny>,
        action: &str,
        decoding: Option<&str>,
        fps: Option<f32>,
        floor_contact: bool,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let leader = array3(leader, "leader")?;
        let action = action.to_string();
        let mode = match decoding {
            None => self.decoding,
            // An empty or misspelt name is an error, not the default: None asks for that.
            Some(name) => Decoding::parse(name).ok_or_else(|| {
                TopoformerError::new_err(format!(
                    "unknown decoding {name:?}: expected \"autoregressive\" or \"parallel\", \
                     or None for the checkpoint's default (\"{}\")",
                    self.decoding.as_str()
                ))
            })?,
        };
        let inner = &self.inner;
        let fps = fps.unwrap_or(self.fps);
        let out = heavy(py, move || {
            let mut guard = inner
                .lock()
                .map_err(|_| Fail::Other("model is unusable after an earlier failure".into()))?;
            // Set per call, under the lock: the setting belongs to this call only.
            guard.set_floor_contact(floor_contact);
            let mut raised = None;
            let mut tell = |done: usize, total: usize| {
                let Some(callback) = &progress else {
                    return true;
                };
                // The GIL only for the call: the prediction itself runs without it.
                Python::attach(|py| callback.call1(py, (done, total)))
                    .map_err(|e| raised = Some(e))
                    .is_ok()
            };
            let predicted =
                guard.predict_at_rate_reporting(leader.view(), fps, &action, mode, &mut tell);
            match (predicted, raised) {
                (_, Some(err)) => Err(Fail::Python(err)),
                (predicted, None) => predicted.map_err(model_fail),
            }
        })?;
        np(py, out)
    }

    /// Whether `predict(..., fps=fps)` resamples the leader to the model's rate: when `fps`
    /// and the model's `fps` are not one rate by the core's rule (a rounded frame time's
    /// 15.0001 is the model's 15; NTSC's 29.97 is not 30).
    ///
    /// Asked of the model's rate, without its lock: a query while another thread predicts
    /// (a UI callback in Blender) neither waits for the prediction nor holds the GIL meanwhile.
    fn resamples(&self, fps: f32) -> PyResult<bool> {
        topoformer_core::interaction::needs_resampling(fps, self.fps, "the leader's")
            .map_err(core_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(path={:?}, layout={:?}, labels={}, fps={})",
            self.path,
            self.layout,
            self.labels.len(),
            self.fps
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()
}
