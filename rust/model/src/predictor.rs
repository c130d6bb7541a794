//! The public inference API: load a checkpoint, predict the follower for a leader motion.

use std::path::Path;

use burn::tensor::Device;
use ndarray::{s, Array3, ArrayView3, Axis};
use topoformer_core::features::resample;
use topoformer_core::floor::on_floor_of;
use topoformer_core::interaction::needs_resampling;
use topoformer_core::LayoutId;

use crate::backend::{on_compute_thread, CpuBackend};
use crate::batch::collate;
use crate::checkpoint::{self, CheckpointMeta};
use crate::data::class_index;
use crate::error::{ModelError, Result};
use crate::fused::FusedParallel;
use crate::network::{Decoding, TopoFormer};
use crate::prep::{prepare, Prepared};

/// Told after each window of a prediction (`done` of `total`, every network of an ensemble
/// counted: long takes and autoregressive decoding take seconds to minutes, which a user
/// should see move); returning `false` stops the prediction with [`ModelError::Stopped`].
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize) -> bool;

/// A loaded model, ready to predict: one network, or an ensemble whose prediction is the
/// mean of its networks' (docs/model.md, "Ensemble").
///
/// By default the predicted follower is put on the leader's floor after the network
/// ([`Predictor::set_floor_contact`], core `floor::on_floor_of`: one vertical shift per
/// prediction, docs/model.md, "The leader's floor").
pub struct Predictor {
    networks: Vec<Network>,
    meta: CheckpointMeta,
    device: Device,
    /// Whether predictions are shifted onto the leader's floor (default true).
    floor_contact: bool,
}

/// One network of a predictor.
struct Network {
    model: TopoFormer,
    /// The weights laid out for the fused parallel-decoding path, where it covers the model;
    /// copied out on the first parallel prediction, so a model only ever decoded
    /// autoregressively does not hold its weights twice.
    fused: std::sync::OnceLock<Option<FusedParallel>>,
}

impl Network {
    fn new(model: TopoFormer) -> Network {
        Network {
            model,
            fused: std::sync::OnceLock::new(),
        }
    }
}

impl std::fmt::Debug for Predictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fused: Vec<Option<bool>> = self
            .networks
            .iter()
            .map(|n| n.fused.get().map(Option::is_some))
            .collect();
        f.debug_struct("Predictor")
            .field("meta", &self.meta)
            .field("networks", &self.networks.len())
            .field("fused_parallel", &fused)
            .field("floor_contact", &self.floor_contact)
            .finish_non_exhaustive()
    }
}

impl Predictor {
    /// Loads a checkpoint on the default CPU backend of this build.
    pub fn load(path: impl AsRef<Path>) -> Result<Predictor> {
        Self::load_on(path, CpuBackend::default_backend()?)
    }

    /// Loads a checkpoint (one network or an ensemble) on a given backend.
    pub fn load_on(path: impl AsRef<Path>, backend: CpuBackend) -> Result<Predictor> {
        let device = backend.device()?;
        let (networks, meta) = checkpoint::load_ensemble(path.as_ref(), &device)?;
        Self::from_ensemble(networks, meta, device)
    }

    /// Wraps an in-memory model (e.g. straight after training).
    pub fn from_parts(model: TopoFormer, meta: CheckpointMeta, device: Device) -> Predictor {
        Predictor {
            networks: vec![Network::new(model)],
            meta,
            device,
            floor_contact: true,
        }
    }

    /// Wraps in-memory networks of one config (`meta.config`) as an ensemble: its
    /// prediction is the mean of theirs.
    pub fn from_ensemble(
        networks: Vec<TopoFormer>,
        meta: CheckpointMeta,
        device: Device,
    ) -> Result<Predictor> {
        if networks.is_empty() {
            return Err(ModelError::Input("an ensemble needs a network".into()));
        }
        Ok(Predictor {
            networks: networks.into_iter().map(Network::new).collect(),
            meta,
            device,
            floor_contact: true,
        })
    }

    /// Whether predictions stand on the leader's floor: shifted vertically, one shift per
    /// prediction, so that the follower's floor (the median over the frames of its lowest
    /// joint's height) is the leader's measured the same way. On by default; off gives the
    /// network's own height (what `topoformer eval` measures unless `--floor-contact`).
    pub fn set_floor_contact(&mut self, on: bool) {
        self.floor_contact = on;
    }

    /// [`Predictor::set_floor_contact`] as a builder.
    pub fn with_floor_contact(mut self, on: bool) -> Predictor {
        self.floor_contact = on;
        self
    }

    /// Whether predictions are put on the leader's floor ([`Predictor::set_floor_contact`]).
    pub fn floor_contact(&self) -> bool {
        self.floor_contact
    }

    /// Skeleton layout the model expects and produces.
    pub fn layout(&self) -> LayoutId {
        self.meta.layout
    }

    /// Class labels (actions) the model knows.
    pub fn labels(&self) -> &[String] {
        &self.meta.labels
    }

    /// Frame rate of the training data (resample inputs to it).
    pub fn fps(&self) -> f32 {
        self.meta.fps
    }

    /// Whether a leader at `fps` is resampled to the model's rate ([`Predictor::predict_at_rate`]):
    /// when the two are not one rate by the core's rule ([`needs_resampling`]: a rounded frame
    /// time's 15.0001 fps is the model's 15; NTSC's 29.97 is not 30). The CLI's note and the
    /// add-on's report ask this. A rate that is not one (not finite, not positive, above
    /// `MAX_FPS`) is an error.
    pub fn resamples(&self, fps: f32) -> Result<bool> {
        Ok(needs_resampling(fps, self.fps(), "the leader's")?)
    }

    /// All checkpoint metadata.
    pub fn meta(&self) -> &CheckpointMeta {
        &self.meta
    }

    /// The networks: one, or an ensemble's (whose predictions are averaged).
    pub fn networks(&self) -> impl ExactSizeIterator<Item = &TopoFormer> {
        self.networks.iter().map(|n| &n.model)
    }

    /// The default decoding mode stored in the checkpoint.
    pub fn decoding(&self) -> Decoding {
        self.meta.decoding
    }

    /// Predicts the follower `[T, J, 3]` (metres, Z-up world, the leader's frame) for a
    /// leader `[T, J, 3]` and an action label, with the checkpoint's default decoding; on the
    /// leader's floor unless [`Predictor::set_floor_contact`] turned that off.
    pub fn predict(&self, leader: ArrayView3<f32>, action: &str) -> Result<Array3<f32>> {
        self.predict_with(leader, action, self.meta.decoding)
    }

    /// [`Predictor::predict_with`] for a leader sampled at `fps` rather than the model's rate
    /// (a Blender scene at 24 or 30 fps): the leader is resampled to the model's rate,
    /// predicted there, and the follower resampled back to `fps`, one pose per leader frame.
    /// The model frames end up to one model frame period before the leader's last frame;
    /// the leader frames after them hold the last predicted pose. The floor step is taken
    /// last, against the leader as given: the follower's floor is exactly the leader's at
    /// `fps` (taken at the model's rate, the resampling back would move the floor, a median
    /// of per-frame minima, by up to a fraction of a millimetre).
    pub fn predict_at_rate(
        &self,
        leader: ArrayView3<f32>,
        fps: f32,
        action: &str,
        mode: Decoding,
    ) -> Result<Array3<f32>> {
        self.predict_at_rate_reporting(leader, fps, action, mode, &mut |_, _| true)
    }

    /// [`Predictor::predict_at_rate`], telling `progress` after each window.
    pub fn predict_at_rate_reporting(
        &self,
        leader: ArrayView3<f32>,
        fps: f32,
        action: &str,
        mode: Decoding,
        progress: Progress,
    ) -> Result<Array3<f32>> {
        let model_fps = self.fps();
        if !self.resamples(fps)? {
            let network = self.predict_network_reporting(leader, action, mode, progress)?;
            return self.on_floor_if_asked(network, leader);
        }
        // Checked as given: after resampling, a wrong shape would be reported with the
        // resampled frame count, which is not the caller's.
        self.check_leader(leader)?;
        let frames = leader.shape()[0];
        let at_model_rate = resample(leader, fps, model_fps)?;
        let predicted =
            self.predict_network_reporting(at_model_rate.view(), action, mode, progress)?;
        let back = resample(predicted.view(), model_fps, fps)?;
        // `back` covers the model frames' span, so it never has more frames than the leader.
        let kept = back.shape()[0].min(frames);
        let mut out = Array3::zeros((frames, leader.shape()[1], 3));
        out.slice_mut(s![..kept, .., ..])
            .assign(&back.slice(s![..kept, .., ..]));
        for t in kept..frames {
            out.slice_mut(s![t, .., ..])
                .assign(&back.slice(s![kept - 1, .., ..]));
        }
        self.on_floor_if_asked(out, leader)
    }

    /// Checks a leader against the model's layout; a joint count of another layout says
    /// which, and that the motion is to be retargeted to the model's first.
    fn check_leader(&self, leader: ArrayView3<f32>) -> Result<()> {
        let id = self.meta.layout;
        let joints = id.layout().joint_count();
        let check = topoformer_core::interaction::check_motion(leader, joints, "leader");
        let shape = leader.shape();
        let other = LayoutId::ALL
            .into_iter()
            .find(|o| *o != id && o.layout().joint_count() == shape[1]);
        match (check, other) {
            (Err(e), Some(other)) if shape[2] == 3 => Err(ModelError::Input(format!(
                "{e}: {} joints is the {other} layout, the model's is {id}; retarget the \
                 motion to {id} first",
                shape[1]
            ))),
            (check, _) => Ok(check?),
        }
    }

    /// [`Predictor::predict`] with an explicit decoding mode.
    ///
    /// Sequences longer than the model's `max_frames` are predicted in windows of
    /// `max_frames` that overlap by half ([`window_starts`]), each normalised on its own and
    /// predicted independently, and cross-faded where they overlap ([`window_weight`]): cut
    /// back to back, the follower jumped at every window boundary. The follower is
    /// then put on the leader's floor, one shift for the whole sequence, unless
    /// [`Predictor::set_floor_contact`] turned that off.
    pub fn predict_with(
        &self,
        leader: ArrayView3<f32>,
        action: &str,
        mode: Decoding,
    ) -> Result<Array3<f32>> {
        let network = self.predict_network(leader, action, mode)?;
        self.on_floor_if_asked(network, leader)
    }

    fn on_floor_if_asked(
        &self,
        follower: Array3<f32>,
        leader: ArrayView3<f32>,
    ) -> Result<Array3<f32>> {
        if self.floor_contact {
            Ok(on_floor_of(follower.view(), leader)?)
        } else {
            Ok(follower)
        }
    }

    /// The network's prediction as it comes out, at its own height whatever
    /// [`Predictor::floor_contact`] says: [`Predictor::predict_with`] without the floor step.
    pub fn predict_network(
        &self,
        leader: ArrayView3<f32>,
        action: &str,
        mode: Decoding,
    ) -> Result<Array3<f32>> {
        self.predict_network_reporting(leader, action, mode, &mut |_, _| true)
    }

    fn predict_network_reporting(
        &self,
        leader: ArrayView3<f32>,
        action: &str,
        mode: Decoding,
        progress: Progress,
    ) -> Result<Array3<f32>> {
        let layout = self.meta.layout.layout();
        self.check_leader(leader)?;
        let t = leader.shape()[0];
        if t == 0 {
            return Err(ModelError::Input("the leader motion has no frames".into()));
        }
        let class = class_index(&self.meta.labels, action)?;
        let window = self.meta.config.max_frames;
        let j = layout.joint_count();
        let mut out = Array3::<f32>::zeros((t, j, 3));
        let mut weights = vec![0f32; t];
        let starts = window_starts(t, window);
        let total = starts.len() * self.networks.len();
        let mut done = 0;
        let mut tell = |done: usize| match progress(done, total) {
            true => Ok(()),
            false => Err(ModelError::Stopped { done, total }),
        };
        for start in starts {
            let len = window.min(t - start);
            let part = leader.slice(s![start..start + len, .., ..]);
            let prepared = prepare(layout, part, None, &self.meta.config)?;
            let mut values = self.predict_window(&self.networks[0], &prepared, len, class, mode)?;
            done += 1;
            tell(done)?;
            for network in &self.networks[1..] {
                let more = self.predict_window(network, &prepared, len, class, mode)?;
                for (v, m) in values.iter_mut().zip(more) {
                    *v += m;
                }
                done += 1;
                tell(done)?;
            }
            if self.networks.len() > 1 {
                let n = self.networks.len() as f32;
                values.iter_mut().for_each(|v| *v /= n);
            }
            let normalised = Array3::from_shape_vec((len, j, 3), values)
                .map_err(|e| ModelError::Input(e.to_string()))?;
            let world = prepared.transform.to_world(normalised.view())?;
            if world.iter().any(|v| !v.is_finite()) {
                return Err(ModelError::Input(
                    "the model produced non-finite coordinates".into(),
                ));
            }
            for (f, frame) in world.outer_iter().enumerate() {
                let w = window_weight(f, len);
                weights[start + f] += w;
                out.index_axis_mut(Axis(0), start + f).scaled_add(w, &frame);
            }
        }
        for (mut frame, w) in out.outer_iter_mut().zip(weights) {
            frame /= w;
        }
        Ok(out)
    }

    /// One network's prediction for one prepared window, flat `[len, J, 3]` in the
    /// normalised frame.
    fn predict_window(
        &self,
        network: &Network,
        prepared: &Prepared,
        len: usize,
        class: usize,
        mode: Decoding,
    ) -> Result<Vec<f32>> {
        let fused = match mode {
            Decoding::Parallel => network
                .fused
                .get_or_init(|| FusedParallel::new(&network.model))
                .as_ref(),
            Decoding::Autoregressive => None,
        };
        match (fused, mode) {
            (Some(fused), Decoding::Parallel) => {
                let features = prepared.features.as_standard_layout();
                let buckets = prepared.buckets.as_standard_layout();
                // Standard layout is contiguous, so both views are slices.
                let (Some(features), Some(buckets)) = (features.as_slice(), buckets.as_slice())
                else {
                    return Err(ModelError::Input("non-contiguous network inputs".into()));
                };
                Ok(on_compute_thread(|| {
                    fused.predict(features, len, buckets, class)
                }))
            }
            _ => {
                let batch = collate(
                    &[(prepared, class, (0, len))],
                    self.meta.config.classes,
                    &self.device,
                );
                let y = on_compute_thread(|| network.model.infer(&batch.input, mode).into_data());
                y.convert::<f32>()
                    .try_to_vec::<f32>()
                    .map_err(|e| ModelError::Input(format!("reading the prediction: {e:?}")))
            }
        }
    }
}

/// The first frames of the windows a sequence of `frames` frames is predicted in: one window
/// when it fits, else full windows of `window` frames every `window / 2` frames, the last
/// ending at the last frame (a short last window would be predicted from a few frames of
/// the leader alone).
pub fn window_starts(frames: usize, window: usize) -> Vec<usize> {
    let window = window.max(1);
    if frames <= window {
        return vec![0];
    }
    let hop = (window / 2).max(1);
    let mut starts: Vec<usize> = (0..)
        .map(|k| k * hop)
        .take_while(|start| start + window < frames)
        .collect();
    starts.push(frames - window);
    starts
}

/// The weight of frame `f` of a window of `len` frames where windows overlap: rising from
/// each end to the middle, so that the frames a window predicts with the least context on
/// one side count least, and the cross-fade between two windows is linear.
pub fn window_weight(f: usize, len: usize) -> f32 {
    (f + 1).min(len - f) as f32
}
