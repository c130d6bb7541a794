//! Checkpoints: one `.safetensors` file holding the weights (f32 or f16) and, as metadata,
//! everything needed to use them — model config, skeleton layout, class labels, fps,
//! normalisation, data and protocol, the training command and evaluation figures.
//!
//! Files are written atomically (temporary file in the same folder, fsync, rename). Loading
//! refuses truncated or corrupt files (safetensors framing + an FNV-1a checksum of the tensor
//! bytes, and one of the metadata where the file has it), foreign files (missing `format`),
//! and weights that do not fit the stored config.
//!
//! A checkpoint may hold an ensemble: several networks of one config whose predictions are
//! averaged ([`crate::soup::ensemble`], docs/model.md, "Ensemble"). Its metadata then has
//! `networks` (their number, 2 or more) and network `k`'s tensors are named
//! `network{k}.<path>`; a single network's tensors carry no prefix, as before.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Device, Tensor, TensorData};
use safetensors::tensor::{Dtype, TensorView};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};
use topoformer_core::features::Normalisation;
use topoformer_core::LayoutId;

use crate::config::TopoFormerConfig;
use crate::error::{ModelError, Result};
use crate::network::{Decoding, TopoFormer};

/// The `format` metadata value of this crate's checkpoints.
pub const FORMAT: &str = "topoformer-checkpoint/1";

/// Storage precision of the weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// 32-bit floats.
    F32,
    /// 16-bit floats (half the size; weights are widened to f32 on load).
    F16,
}

/// Everything but the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// The network configuration.
    pub config: TopoFormerConfig,
    /// Skeleton layout of leader and follower.
    pub layout: LayoutId,
    /// Class labels, in one-hot order.
    pub labels: Vec<String>,
    /// Frame rate of the training data.
    pub fps: f32,
    /// How inputs are normalised: [`normalisation_description`] of `config.normalisation`
    /// (older checkpoints: of the first-frame mode, their only one).
    pub normalisation: String,
    /// Default decoding mode at inference.
    pub decoding: Decoding,
    /// Data the model was trained on: dataset, root, protocol.
    pub data: serde_json::Value,
    /// Training: command line, epochs, seed, time, final losses.
    pub training: serde_json::Value,
    /// Evaluation figures (empty after training; `topoformer eval --export` fills them).
    pub eval: serde_json::Value,
}

/// The human-readable description stored in a checkpoint's `normalisation` field for its
/// configuration's mode (the mode itself is `config.normalisation`, which the code uses).
pub fn normalisation_description(mode: Normalisation) -> &'static str {
    match mode {
        Normalisation::FirstPersonFacing => {
            "leader-first-frame: subtract the leader's hip midpoint at frame 0 on the ground \
             plane, rotate about +Z so the leader faces +Y at frame 0; metres, Z up; the \
             follower shares the transform"
        }
        Normalisation::LeaderMeanFacing => {
            "leader-mean: subtract the leader's mean hip midpoint over the window on the \
             ground plane, rotate about +Z so its mean hip axis lies along +X (the leader \
             faces +Y on average); metres, Z up; the follower shares the transform"
        }
        Normalisation::ExpiPerFrame => {
            "expi-per-frame: the leader's hips and back define a full frame per frame"
        }
        Normalisation::None => "none: world coordinates",
    }
}

fn fnv1a(hash: &mut u64, bytes: &[u8]) {
    for b in bytes {
        *hash ^= *b as u64;
        *hash = hash.wrapping_mul(0x100000001b3);
    }
}

/// Collects `(path, shape, values)` of every float parameter.
struct Collect {
    path: Vec<String>,
    out: Vec<(String, Vec<usize>, Vec<f32>)>,
}

impl ModuleVisitor for Collect {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let shape = t.dims().to_vec();
        let values = t
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap_or_default();
        self.out.push((self.path.join("."), shape, values));
    }
}

/// Replaces every float parameter by the stored tensor of the same path.
struct Load<'a> {
    path: Vec<String>,
    tensors: &'a HashMap<String, (Vec<usize>, Vec<f32>)>,
    device: Device,
    used: usize,
    errors: Vec<String>,
}

impl ModuleMapper for Load<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let name = self.path.join(".");
        let expected = param.lazy_shape().dims::<D>().to_vec();
        match self.tensors.get(&name) {
            Some((shape, values)) if *shape == expected => {
                self.used += 1;
                let id = param.id;
                let tensor = Tensor::<D>::from_data(
                    TensorData::new(values.clone(), shape.clone()),
                    &self.device,
                );
                param.transform_for_load(tensor, id)
            }
            Some((shape, _)) => {
                self.errors.push(format!(
                    "{name}: stored shape {shape:?}, the config needs {expected:?}"
                ));
                param
            }
            None => {
                self.errors.push(format!("{name}: missing"));
                param
            }
        }
    }
}

/// Every float parameter of `model` as `(path, shape, values)`, in visiting order (what a
/// checkpoint stores).
pub fn weights(model: &TopoFormer) -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let mut c = Collect {
        path: Vec::new(),
        out: Vec::new(),
    };
    model.visit(&mut c);
    c.out
}

/// `model` with every float parameter replaced by the one of `tensors` of the same path.
pub(crate) fn with_weights(
    model: TopoFormer,
    tensors: &HashMap<String, (Vec<usize>, Vec<f32>)>,
    device: &Device,
) -> Result<TopoFormer> {
    let mut loader = Load {
        path: Vec::new(),
        tensors,
        device: device.clone(),
        used: 0,
        errors: Vec::new(),
    };
    let model = model.map(&mut loader);
    if !loader.errors.is_empty() || loader.used != tensors.len() {
        return Err(ModelError::Config(format!(
            "weights do not fit the model: {} ({} of {} used)",
            loader.errors.join("; "),
            loader.used,
            tensors.len()
        )));
    }
    Ok(model)
}

/// Writes `bytes` to `path` atomically, creating missing parent folders (the core's one
/// writer).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(topoformer_core::files::write_atomic(path, bytes)?)
}

/// Serialises a model and its metadata to safetensors bytes.
pub fn to_bytes(
    model: &TopoFormer,
    meta: &CheckpointMeta,
    precision: Precision,
) -> Result<Vec<u8>> {
    ensemble_to_bytes(&[model], meta, precision)
}

/// The tensor-name prefix of network `k` of `count` (none for a single network).
fn prefix(k: usize, count: usize) -> String {
    if count == 1 {
        String::new()
    } else {
        format!("network{k}.")
    }
}

/// Serialises networks of one config (an ensemble when more than one) and their metadata to
/// safetensors bytes.
pub fn ensemble_to_bytes(
    networks: &[&TopoFormer],
    meta: &CheckpointMeta,
    precision: Precision,
) -> Result<Vec<u8>> {
    if networks.is_empty() {
        return Err(ModelError::Input(
            "a checkpoint needs at least one network".into(),
        ));
    }
    let mut buffers: BTreeMap<String, (Vec<usize>, Vec<u8>)> = BTreeMap::new();
    let mut hash = 0xcbf29ce484222325u64;
    for (k, model) in networks.iter().enumerate() {
        let prefix = prefix(k, networks.len());
        for (name, shape, values) in weights(model) {
            let name = format!("{prefix}{name}");
            // `parse` refuses non-finite weights on load; refusing them here too means a
            // diverged run never leaves a checkpoint that cannot be used (f16 also overflows
            // above 65504).
            let finite = match precision {
                Precision::F32 => values.iter().all(|v| v.is_finite()),
                Precision::F16 => values.iter().all(|v| half::f16::from_f32(*v).is_finite()),
            };
            if !finite {
                return Err(ModelError::Input(format!(
                    "tensor {name} holds non-finite values{}; not writing a checkpoint that \
                     cannot be loaded",
                    match precision {
                        Precision::F32 => "",
                        Precision::F16 => " as f16",
                    }
                )));
            }
            let bytes: Vec<u8> = match precision {
                Precision::F32 => values.iter().flat_map(|v| v.to_le_bytes()).collect(),
                Precision::F16 => values
                    .iter()
                    .flat_map(|v| half::f16::from_f32(*v).to_le_bytes())
                    .collect(),
            };
            if buffers.contains_key(&name) {
                return Err(ModelError::Config(format!(
                    "duplicate parameter path {name}"
                )));
            }
            buffers.insert(name, (shape, bytes));
        }
    }
    for (name, (_, bytes)) in &buffers {
        fnv1a(&mut hash, name.as_bytes());
        fnv1a(&mut hash, bytes);
    }
    let dtype = match precision {
        Precision::F32 => Dtype::F32,
        Precision::F16 => Dtype::F16,
    };
    let views: Vec<(String, TensorView<'_>)> = buffers
        .iter()
        .map(|(n, (s, b))| {
            TensorView::new(dtype, s.clone(), b)
                .map(|v| (n.clone(), v))
                .map_err(|e| ModelError::Config(format!("{n}: {e}")))
        })
        .collect::<Result<_>>()?;
    let mut md = HashMap::new();
    md.insert("format".to_string(), FORMAT.to_string());
    md.insert(
        "meta".to_string(),
        serde_json::to_string(meta).map_err(|e| ModelError::Config(e.to_string()))?,
    );
    md.insert("checksum".to_string(), format!("{hash:016x}"));
    if networks.len() > 1 {
        md.insert("networks".to_string(), networks.len().to_string());
    }
    md.insert("meta_checksum".to_string(), metadata_checksum(&md));
    safetensors::serialize(views, &Some(md)).map_err(|e| ModelError::Config(e.to_string()))
}

/// Saves a checkpoint atomically.
pub fn save(
    path: &Path,
    model: &TopoFormer,
    meta: &CheckpointMeta,
    precision: Precision,
) -> Result<()> {
    let bytes = to_bytes(model, meta, precision)?;
    write_atomic(path, &bytes)
}

/// Saves an ensemble (or, given one network, a plain checkpoint) atomically.
pub fn save_ensemble(
    path: &Path,
    networks: &[&TopoFormer],
    meta: &CheckpointMeta,
    precision: Precision,
) -> Result<()> {
    let bytes = ensemble_to_bytes(networks, meta, precision)?;
    write_atomic(path, &bytes)
}

/// The FNV-1a checksum of every metadata entry but itself (key and value, in key order):
/// the weights' `checksum` does not cover the metadata, whose labels, normalisation and
/// config change every prediction.
fn metadata_checksum(md: &HashMap<String, String>) -> String {
    let mut entries: Vec<_> = md.iter().filter(|(k, _)| *k != "meta_checksum").collect();
    entries.sort();
    let mut hash = 0xcbf29ce484222325u64;
    for (key, value) in entries {
        for part in [key.as_bytes(), &[0], value.as_bytes(), &[0]] {
            fnv1a(&mut hash, part);
        }
    }
    format!("{hash:016x}")
}

/// Reads only the metadata of a checkpoint (validating the framing and checksum).
pub fn read_meta(path: &Path) -> Result<CheckpointMeta> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    Ok(parse(path, &bytes)?.0)
}

/// The metadata of a checkpoint and how many networks it holds (1, or an ensemble's count),
/// validating the file.
pub fn read_meta_and_networks(path: &Path) -> Result<(CheckpointMeta, usize)> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let (meta, _, networks) = parse(path, &bytes)?;
    Ok((meta, networks))
}

/// The precision the weights of a checkpoint file are stored in ([`Precision::F32`] or
/// [`Precision::F16`]: what `--f16` chose; the metadata does not record it, the tensors'
/// dtype does), `None` for a file whose tensors mix both, which this crate never writes.
/// Reads only the safetensors framing; [`load`] and [`read_meta`] validate the rest.
pub fn stored_precision(path: &Path) -> Result<Option<Precision>> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| {
        ModelError::checkpoint(
            path,
            format!("not a valid safetensors file (truncated or corrupt?): {e}"),
        )
    })?;
    let mut precisions = st
        .tensors()
        .into_iter()
        .map(|(_, view)| match view.dtype() {
            Dtype::F16 => Some(Precision::F16),
            Dtype::F32 => Some(Precision::F32),
            _ => None,
        });
    let first = precisions.next().flatten();
    Ok(precisions.all(|p| p == first).then_some(first).flatten())
}

type Tensors = HashMap<String, (Vec<usize>, Vec<f32>)>;

/// The name and shape of every tensor a network of `config` stores, in the order
/// [`weights`] visits them, worked out from the config alone: a checkpoint's shapes are
/// checked against these before a network is built, because building one allocates the
/// buffers and the parameters that start from values (srRPE tables, start token, class
/// prior, zero biases) at the config's sizes, which a forged config can make absurd. `config`
/// must have passed [`TopoFormerConfig::validate`].
///
/// This repeats the module layout of `network.rs` (and of Burn's `TransformerDecoder`); the
/// test `stored_shapes_are_the_networks` keeps the two equal.
pub fn stored_shapes(config: &TopoFormerConfig) -> Vec<(String, Vec<usize>)> {
    use crate::config::RelativeEncoding;
    let mut out: Vec<(String, Vec<usize>)> = Vec::new();
    let linear = |out: &mut Vec<(String, Vec<usize>)>, name: &str, from: usize, to: usize| {
        out.push((format!("{name}.weight"), vec![from, to]));
        out.push((format!("{name}.bias"), vec![to]));
    };
    let norm = |out: &mut Vec<(String, Vec<usize>)>, name: &str, width: usize| {
        out.push((format!("{name}.gamma"), vec![width]));
        out.push((format!("{name}.beta"), vec![width]));
    };
    let d = config.d_model;
    let pose = config.joints * 3;
    // The embedding: the TST's MLP (or the "no TST" linear layer), then the projection.
    let tst = &config.tst;
    let mlp_widths = if tst.enabled {
        let l = tst.pe_frequencies;
        let mut widths = vec![(1 + 2 * l) + config.frame_features() * (1 + 2 * l)];
        widths.extend(std::iter::repeat_n(tst.hidden, tst.hidden_layers));
        widths.push(tst.output);
        widths
    } else {
        vec![pose, tst.output]
    };
    for (i, w) in mlp_widths.windows(2).enumerate() {
        linear(&mut out, &format!("embedding.mlp.layers.{i}"), w[0], w[1]);
    }
    linear(
        &mut out,
        "embedding.project",
        tst.output + config.classes + d,
        d,
    );
    let encoder = &config.encoder;
    let head_width = d / encoder.heads;
    for b in 0..encoder.blocks {
        let block = format!("blocks.{b}");
        for part in ["query", "key", "value", "output"] {
            linear(&mut out, &format!("{block}.attention.{part}"), d, d);
        }
        match encoder.relative {
            RelativeEncoding::SrRpe { query, key, value } => {
                for (on, table) in [(query, "table_q"), (key, "table_k"), (value, "table_v")] {
                    if on {
                        out.push((
                            format!("{block}.attention.{table}"),
                            vec![encoder.srrpe.buckets(), head_width],
                        ));
                    }
                }
            }
            RelativeEncoding::MlpPe => {
                let widths = [pose, encoder.mlp_pe_hidden, head_width];
                for (i, w) in widths.windows(2).enumerate() {
                    linear(
                        &mut out,
                        &format!("{block}.attention.mlp_pe.layers.{i}"),
                        w[0],
                        w[1],
                    );
                }
            }
            RelativeEncoding::None => {}
        }
        norm(&mut out, &format!("{block}.norm_attention"), d);
        linear(&mut out, &format!("{block}.ff_in"), d, encoder.d_ff);
        linear(&mut out, &format!("{block}.ff_out"), encoder.d_ff, d);
        norm(&mut out, &format!("{block}.norm_ff"), d);
    }
    let decoder = &config.decoder;
    for (i, w) in [pose, decoder.query_hidden, d].windows(2).enumerate() {
        linear(&mut out, &format!("query_mlp.layers.{i}"), w[0], w[1]);
    }
    out.push(("start".to_string(), vec![d]));
    // Burn's TransformerDecoder layers.
    for l in 0..decoder.layers {
        let layer = format!("decoder.layers.{l}");
        for attention in ["cross_attn", "self_attn"] {
            for part in ["query", "key", "value", "output"] {
                linear(&mut out, &format!("{layer}.{attention}.{part}"), d, d);
            }
        }
        linear(
            &mut out,
            &format!("{layer}.pwff.linear_inner"),
            d,
            decoder.d_ff,
        );
        linear(
            &mut out,
            &format!("{layer}.pwff.linear_outer"),
            decoder.d_ff,
            d,
        );
        for n in ["norm_1", "norm_2", "norm_3"] {
            norm(&mut out, &format!("{layer}.{n}"), d);
        }
    }
    linear(&mut out, "head", d, pose);
    if config.class_prior {
        out.push(("class_prior".to_string(), vec![config.classes, pose]));
    }
    out
}

/// Checks that `tensors` are exactly what `count` networks of `config` store, by name and
/// shape, without building one: the problem as a message otherwise.
fn check_shapes(
    config: &TopoFormerConfig,
    tensors: &Tensors,
    count: usize,
) -> std::result::Result<(), String> {
    let expected = stored_shapes(config);
    let mut known = std::collections::HashSet::with_capacity(expected.len() * count);
    for k in 0..count {
        let prefix = prefix(k, count);
        let mut errors = Vec::new();
        for (name, shape) in &expected {
            let stored_name = format!("{prefix}{name}");
            match tensors.get(&stored_name) {
                Some((stored, _)) if stored == shape => {}
                Some((stored, _)) => errors.push(format!(
                    "{name}: stored shape {stored:?}, the config needs {shape:?}"
                )),
                None => errors.push(format!("{name}: missing")),
            }
            known.insert(stored_name);
        }
        if !errors.is_empty() {
            let which = if count == 1 {
                String::new()
            } else {
                format!("network {k} of {count}: ")
            };
            return Err(format!(
                "{which}weights do not match the stored config: {}",
                first_of(&errors, SHOWN_MISMATCHES)
            ));
        }
    }
    let mut unused: Vec<&String> = tensors.keys().filter(|n| !known.contains(*n)).collect();
    unused.sort();
    match unused.first() {
        None => Ok(()),
        Some(first) => Err(format!(
            "{} stored tensors, the config uses {}: weights and config disagree (first \
             unused: {first})",
            tensors.len(),
            known.len()
        )),
    }
}

/// The metadata, the tensors (by stored name) and the number of networks.
fn parse(path: &Path, bytes: &[u8]) -> Result<(CheckpointMeta, Tensors, usize)> {
    let bad = |m: String| ModelError::checkpoint(path, m);
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| {
        bad(format!(
            "not a valid safetensors file (truncated or corrupt?): {e}"
        ))
    })?;
    let st = SafeTensors::deserialize(bytes).map_err(|e| {
        bad(format!(
            "not a valid safetensors file (truncated or corrupt?): {e}"
        ))
    })?;
    let md = header
        .metadata()
        .clone()
        .ok_or_else(|| bad("no metadata: not a TopoFormer checkpoint".into()))?;
    match md.get("format") {
        Some(f) if f == FORMAT => {}
        Some(f) => return Err(bad(format!("format {f:?}, this build reads {FORMAT:?}"))),
        None => {
            return Err(bad(
                "no `format` metadata: not a TopoFormer checkpoint".into()
            ))
        }
    }
    // Absent from checkpoints written before it was kept (session 20): those are read as
    // before, on the weights' checksum alone.
    if let Some(stored) = md.get("meta_checksum") {
        let computed = metadata_checksum(&md);
        if *stored != computed {
            return Err(bad(format!(
                "metadata checksum mismatch (stored {stored}, computed {computed}): the \
                 metadata (config, labels, normalisation, …) was edited or is corrupt; write \
                 checkpoints with topoformer (train, eval --export, average, ensemble), not by \
                 hand"
            )));
        }
    }
    let meta: CheckpointMeta = serde_json::from_str(
        md.get("meta")
            .ok_or_else(|| bad("no `meta` metadata".into()))?,
    )
    .map_err(|e| bad(format!("metadata `meta` does not parse: {e}")))?;
    meta.config
        .validate()
        .map_err(|e| bad(format!("stored model config is invalid: {e}")))?;
    if meta.labels.len() != meta.config.classes {
        return Err(bad(format!(
            "{} labels but the config has {} classes",
            meta.labels.len(),
            meta.config.classes
        )));
    }
    if meta.layout.layout().joint_count() != meta.config.joints {
        return Err(bad(format!(
            "layout {} has {} joints but the config expects {}",
            meta.layout,
            meta.layout.layout().joint_count(),
            meta.config.joints
        )));
    }
    let mut names: Vec<String> = st.names().into_iter().cloned().collect();
    names.sort();
    let mut hash = 0xcbf29ce484222325u64;
    let mut tensors = HashMap::new();
    for name in names {
        let view = st
            .tensor(&name)
            .map_err(|e| bad(format!("tensor {name}: {e}")))?;
        fnv1a(&mut hash, name.as_bytes());
        fnv1a(&mut hash, view.data());
        let values: Vec<f32> = match view.dtype() {
            Dtype::F32 => view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F16 => view
                .data()
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
            other => return Err(bad(format!("tensor {name}: unsupported dtype {other:?}"))),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(bad(format!("tensor {name} holds non-finite values")));
        }
        tensors.insert(name, (view.shape().to_vec(), values));
    }
    let stored = md
        .get("checksum")
        .ok_or_else(|| bad("no `checksum` metadata".into()))?;
    if *stored != format!("{hash:016x}") {
        return Err(bad(format!(
            "checksum mismatch (stored {stored}, computed {hash:016x}): the file is corrupt"
        )));
    }
    let networks = match md.get("networks") {
        None => 1,
        Some(n) => match n.parse::<usize>() {
            Ok(n) if n >= 2 => n,
            _ => {
                return Err(bad(format!(
                    "metadata `networks` is {n:?}: an ensemble holds 2 or more networks"
                )))
            }
        },
    };
    check_shapes(&meta.config, &tensors, networks).map_err(bad)?;
    Ok((meta, tensors, networks))
}

/// Loads a single-network checkpoint from bytes onto `device` (an ensemble is refused:
/// [`ensemble_from_bytes`] loads both).
pub fn from_bytes(
    path: &Path,
    bytes: &[u8],
    device: &Device,
) -> Result<(TopoFormer, CheckpointMeta)> {
    let (mut networks, meta) = ensemble_from_bytes(path, bytes, device)?;
    if networks.len() > 1 {
        return Err(ModelError::checkpoint(
            path,
            format!(
                "an ensemble of {} networks (`topoformer ensemble`): only predicting and \
                 evaluating use it whole; averaging and --init-from take one network's \
                 checkpoint (one of those it was made of)",
                networks.len()
            ),
        ));
    }
    let model = networks
        .pop()
        .ok_or_else(|| ModelError::checkpoint(path, "the checkpoint holds no network"))?;
    Ok((model, meta))
}

/// Loads every network of a checkpoint (one, or an ensemble's) from bytes onto `device`.
pub fn ensemble_from_bytes(
    path: &Path,
    bytes: &[u8],
    device: &Device,
) -> Result<(Vec<TopoFormer>, CheckpointMeta)> {
    let (meta, tensors, count) = parse(path, bytes)?;
    // Each stored tensor goes to the network its name's prefix says, under its module path.
    let mut per_network: Vec<Tensors> = vec![HashMap::new(); count];
    let mut stray = Vec::new();
    for (name, value) in tensors {
        let owner = (0..count).find_map(|k| {
            let rest = name.strip_prefix(&prefix(k, count))?;
            Some((k, rest.to_string()))
        });
        match owner {
            Some((k, rest)) => {
                per_network[k].insert(rest, value);
            }
            None => stray.push(name),
        }
    }
    if let Some(first) = stray.iter().min() {
        return Err(ModelError::checkpoint(
            path,
            format!(
                "{} stored tensors belong to none of its {count} networks (first: {first})",
                stray.len()
            ),
        ));
    }
    let mut networks = Vec::with_capacity(count);
    for (k, mine) in per_network.iter().enumerate() {
        let which = if count == 1 {
            String::new()
        } else {
            format!("network {k} of {count}: ")
        };
        // `parse` has checked every tensor's shape against the config, so this build
        // allocates no more than the file holds; the loader's own checks below catch only a
        // `stored_shapes` that has drifted from the network.
        let model = TopoFormer::new(&meta.config, device);
        let mut loader = Load {
            path: Vec::new(),
            tensors: mine,
            device: device.clone(),
            used: 0,
            errors: Vec::new(),
        };
        let model = model.map(&mut loader);
        if !loader.errors.is_empty() {
            return Err(ModelError::checkpoint(
                path,
                format!(
                    "{which}weights do not match the stored config: {}",
                    first_of(&loader.errors, SHOWN_MISMATCHES)
                ),
            ));
        }
        if loader.used != mine.len() {
            return Err(ModelError::checkpoint(
                path,
                format!(
                    "{which}{} stored tensors, the config uses {}: weights and config disagree",
                    mine.len(),
                    loader.used
                ),
            ));
        }
        networks.push(model);
    }
    Ok((networks, meta))
}

/// How many tensor mismatches a load error lists: a checkpoint of another size mismatches
/// in every tensor (hundreds), and one line of all of them (~25 KB) hides the point.
const SHOWN_MISMATCHES: usize = 3;

/// The first `n` of `items` joined with "; ", then "and N more" for the rest.
fn first_of(items: &[String], n: usize) -> String {
    let shown = items[..items.len().min(n)].join("; ");
    match items.len().saturating_sub(n) {
        0 => shown,
        more => format!("{shown}; and {more} more"),
    }
}

/// Loads a single-network checkpoint file onto `device` (an ensemble is refused, naming
/// the file: [`load_ensemble`] loads both).
pub fn load(path: &Path, device: &Device) -> Result<(TopoFormer, CheckpointMeta)> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    from_bytes(path, &bytes, device)
}

/// Loads every network of a checkpoint file (one, or an ensemble's) onto `device`.
pub fn load_ensemble(path: &Path, device: &Device) -> Result<(Vec<TopoFormer>, CheckpointMeta)> {
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    ensemble_from_bytes(path, &bytes, device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Ablation, MlpInit};

    /// [`stored_shapes`] repeats the network's module layout: for the paper's and the tiny
    /// configuration, every ablation, the class prior and either initialisation, it must
    /// list what a built network holds, in the same order.
    #[test]
    fn stored_shapes_are_the_networks() {
        let device = crate::CpuBackend::default_backend()
            .and_then(|b| b.device())
            .expect("a CPU device");
        let mut configs = Vec::new();
        for base in [
            TopoFormerConfig::paper(15, 7),
            TopoFormerConfig::tiny(18, 3),
        ] {
            for ablation in Ablation::ALL {
                for (class_prior, mlp_init) in [(false, MlpInit::He), (true, MlpInit::Uniform)] {
                    let mut config = ablation.apply(base.clone());
                    config.class_prior = class_prior;
                    config.mlp_init = mlp_init;
                    configs.push(config);
                }
            }
        }
        for config in configs {
            let built: Vec<(String, Vec<usize>)> = weights(&TopoFormer::new(&config, &device))
                .into_iter()
                .map(|(name, shape, _)| (name, shape))
                .collect();
            let listed = stored_shapes(&config);
            // The first difference, not two lists of hundreds of tensors.
            let first = listed.iter().zip(&built).position(|(a, b)| a != b);
            assert!(
                first.is_none() && listed.len() == built.len(),
                "{config:?}: at {first:?} listed {:?}, built {:?} ({} listed, {} built)",
                first.map(|i| &listed[i]),
                first.map(|i| &built[i]),
                listed.len(),
                built.len()
            );
        }
    }
}
