//! Model hyper-parameters as data: one `Config` per module, serialised into every checkpoint.
//!
//! [`TopoFormerConfig::paper`] is the configuration of the paper (section 4.2) and the default.

use serde::{Deserialize, Serialize};
use topoformer_core::features::{self, Normalisation};

/// Largest model width N_d [`TopoFormerConfig::validate`] accepts (the paper's: 256).
pub const MAX_D_MODEL: usize = 4096;
/// Most encoder blocks, decoder layers or TST hidden layers (the paper's: 6, 6 and 7).
pub const MAX_LAYERS: usize = 64;
/// Widest feed-forward or MLP layer (the paper's: 1024).
pub const MAX_WIDTH: usize = 65_536;
/// Longest `max_frames` (the paper's: 128). A take up to this long is predicted as one
/// window, whose attention holds `max_frames²` scores per head: at 10 000 frames (11 minutes
/// at 15 fps) one map of 4 heads is already 1.6 GB.
pub const MAX_FRAMES: usize = 10_000;
/// Most joints per person (the layouts have 15 and 18).
pub const MAX_JOINTS: usize = 1024;
/// Most interaction classes (the shipped model has 7).
pub const MAX_CLASSES: usize = 10_000;
/// Most NeRF frequencies L (the paper's: 7); `2^L π` must stay far below f32's 2^24
/// integer range for the sines to mean anything.
pub const MAX_PE_FREQUENCIES: usize = 16;
/// Largest srRPE bucket range β (the paper's: 90).
pub const MAX_SRRPE_BETA: u32 = 10_000;

/// The srRPE piecewise index function parameters (eq. 2), with distances in millimetres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SrRpeParams {
    /// Piecewise point (mm): distances up to `alpha` map to themselves.
    pub alpha: f32,
    /// Output range: buckets `0..=beta`.
    pub beta: u32,
    /// Curvature of the logarithmic part (mm).
    pub gamma: f32,
}

impl Default for SrRpeParams {
    fn default() -> Self {
        // Section 4.2: alpha = 0.001, beta = 90, gamma = 16000.
        Self {
            alpha: 0.001,
            beta: 90,
            gamma: 16000.0,
        }
    }
}

impl SrRpeParams {
    /// Number of lookup-table rows (`beta + 1`).
    pub fn buckets(&self) -> usize {
        self.beta as usize + 1
    }

    /// The piecewise index function g(x) of eq. (2) for a non-negative distance `x` (mm),
    /// rounded to the nearest integer bucket in `0..=beta`: the core's
    /// [`features::piecewise_index`], so that the formula lives in one place.
    pub fn index(&self, x: f32) -> usize {
        let params = features::SrRpeParams {
            alpha: f64::from(self.alpha),
            beta: f64::from(self.beta),
            gamma: f64::from(self.gamma),
        };
        let v = features::piecewise_index(f64::from(x.abs()), &params);
        if v.is_finite() {
            v.round().clamp(0.0, params.beta) as usize
        } else {
            self.beta as usize
        }
    }
}

/// How the proximal bias of SR-MSA is built (the paper's Table 6 ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RelativeEncoding {
    /// srRPE buckets through learnable query / key / value lookup tables (contextual iRPE).
    SrRpe {
        /// Query table: bias `q_i · r^q_{b(i,j)}`.
        query: bool,
        /// Key table: bias `k_j · r^k_{b(i,j)}`.
        key: bool,
        /// Value table: output term `Σ_j a_ij r^v_{b(i,j)}`.
        value: bool,
    },
    /// "MLP positional encoding": an MLP of the leader's pose gives `e_i`; bias
    /// `q_i · e_j + k_j · e_i`.
    MlpPe,
    /// Plain multi-head self-attention.
    None,
}

impl RelativeEncoding {
    /// The full srRPE (all three tables).
    pub const FULL: RelativeEncoding = RelativeEncoding::SrRpe {
        query: true,
        key: true,
        value: true,
    };
}

/// The Topology-aware Spatio-Temporal block (section 3.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TstConfig {
    /// `false`: the "no TST" ablation, a linear embedding of the pose instead of the MLP.
    pub enabled: bool,
    /// NeRF frequency count L for both TPE and FPE.
    pub pe_frequencies: usize,
    /// Hidden layers of width `hidden` (7 in the paper).
    pub hidden_layers: usize,
    /// Width of the hidden layers (256).
    pub hidden: usize,
    /// Width of the last MLP layer (50).
    pub output: usize,
}

impl Default for TstConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            pe_frequencies: 7,
            hidden_layers: 7,
            hidden: 256,
            output: 50,
        }
    }
}

/// The TopoFormer encoder: SR-MSA blocks (section 3.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EncoderConfig {
    /// Number of TopoFormer blocks (6).
    pub blocks: usize,
    /// Attention heads m (4).
    pub heads: usize,
    /// Feed-forward width.
    pub d_ff: usize,
    /// The proximal bias.
    pub relative: RelativeEncoding,
    /// srRPE index function parameters.
    pub srrpe: SrRpeParams,
    /// Hidden width of the MLP positional encoding (only for [`RelativeEncoding::MlpPe`]).
    pub mlp_pe_hidden: usize,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            blocks: 6,
            heads: 4,
            d_ff: 1024,
            relative: RelativeEncoding::FULL,
            srrpe: SrRpeParams::default(),
            mlp_pe_hidden: 64,
        }
    }
}

/// The standard Transformer decoder (section 3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DecoderConfig {
    /// Decoder layers.
    pub layers: usize,
    /// Attention heads.
    pub heads: usize,
    /// Feed-forward width.
    pub d_ff: usize,
    /// Hidden width of the query MLP (follower pose → query token).
    pub query_hidden: usize,
}

impl Default for DecoderConfig {
    fn default() -> Self {
        Self {
            layers: 6,
            heads: 4,
            d_ff: 1024,
            query_hidden: 256,
        }
    }
}

/// How the MLPs' Linear layers (the TST's eight, the query MLP, the MLP PE) start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MlpInit {
    /// Burn's and PyTorch's Linear default: weights and biases uniform in ±1/√fan_in. Through
    /// the TST's eight Linear + ReLU layers the input's part of the activations shrinks
    /// about 2.5× a layer while the biases' constant part stays: the leader's pose reaches
    /// the embedding at 1e-4 of the rest (docs/model.md, "Initialisation"). What every
    /// checkpoint written before this field used.
    #[default]
    Uniform,
    /// He: weights normal with variance 2/fan_in, biases zero — what a ReLU stack needs to
    /// pass its input through.
    He,
}

/// The whole network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopoFormerConfig {
    /// Joints per person J (the input pose has J × 3 values).
    pub joints: usize,
    /// Number of interaction classes (one-hot width).
    pub classes: usize,
    /// Model width N_d (256).
    pub d_model: usize,
    /// Longest window (frames) the positional encodings are laid out for.
    pub max_frames: usize,
    /// Dropout in the encoder and decoder during training.
    pub dropout: f64,
    /// TST block.
    pub tst: TstConfig,
    /// Encoder.
    pub encoder: EncoderConfig,
    /// Decoder.
    pub decoder: DecoderConfig,
    /// Add a learnable per-class pose to the output, initialised with the class's Procrustes
    /// mean follower pose of the training data, the output layer starting at zero: the
    /// network then predicts a correction to what the class alone predicts. Not in the
    /// paper (docs/model.md, "Class prior"); absent from older checkpoints (off).
    #[serde(default)]
    pub class_prior: bool,
    /// How each window is brought into the leader's frame before the network sees it (and
    /// the prediction mapped back). The paper's is the leader's first frame
    /// (`firstpersonfacing`, also what checkpoints written before this field read as);
    /// `topoformer train` uses the leader's mean over the window (docs/model.md,
    /// "Normalisation").
    #[serde(default)]
    pub normalisation: Normalisation,
    /// How the MLPs start (training only; absent from older checkpoints: `uniform`).
    #[serde(default)]
    pub mlp_init: MlpInit,
}

impl TopoFormerConfig {
    /// The paper's configuration (section 4.2) for `joints` joints and `classes` classes.
    pub fn paper(joints: usize, classes: usize) -> Self {
        Self {
            joints,
            classes,
            d_model: 256,
            max_frames: 128,
            dropout: 0.1,
            tst: TstConfig::default(),
            encoder: EncoderConfig::default(),
            decoder: DecoderConfig::default(),
            class_prior: false,
            normalisation: Normalisation::FirstPersonFacing,
            mlp_init: MlpInit::He,
        }
    }

    /// A tiny configuration for tests (trains in seconds).
    pub fn tiny(joints: usize, classes: usize) -> Self {
        Self {
            joints,
            classes,
            d_model: 32,
            max_frames: 64,
            dropout: 0.0,
            tst: TstConfig {
                enabled: true,
                pe_frequencies: 3,
                hidden_layers: 2,
                hidden: 32,
                output: 16,
            },
            encoder: EncoderConfig {
                blocks: 2,
                heads: 2,
                d_ff: 64,
                mlp_pe_hidden: 16,
                ..EncoderConfig::default()
            },
            decoder: DecoderConfig {
                layers: 2,
                heads: 2,
                d_ff: 64,
                query_hidden: 32,
            },
            class_prior: false,
            normalisation: Normalisation::FirstPersonFacing,
            mlp_init: MlpInit::He,
        }
    }

    /// Values per frame fed to the TST block: pose (J × 3) and the 15 intra-person GLIs.
    pub fn frame_features(&self) -> usize {
        self.joints * 3 + topoformer_core::skeleton::INTRA_PAIRS
    }

    /// Checks the internal consistency of the configuration, and that every size is within
    /// the `MAX_*` bounds: a checkpoint's config is read from a file, and a network is built
    /// from it before its weights are read, so an absurd size must be refused here rather
    /// than fail a memory allocation (which aborts the process: the CLI, Python, Blender).
    ///
    /// The messages name the option of `topoformer train` that sets a field where there is
    /// one, since a run's config is made from those options.
    pub fn validate(&self) -> Result<(), String> {
        let mut problems = Vec::new();
        if !(1..=MAX_JOINTS).contains(&self.joints) {
            problems.push(format!(
                "joints must be from 1 to {MAX_JOINTS}, got {}",
                self.joints
            ));
        }
        if !(1..=MAX_CLASSES).contains(&self.classes) {
            problems.push(format!(
                "classes must be from 1 to {MAX_CLASSES}, got {}",
                self.classes
            ));
        }
        if !(2..=MAX_D_MODEL).contains(&self.d_model) || self.d_model % 2 != 0 {
            problems.push(format!(
                "d_model (train --d-model) must be even, from 2 to {MAX_D_MODEL}, got {}",
                self.d_model
            ));
        }
        problems.extend(self.heads_problem());
        if !(2..=MAX_FRAMES).contains(&self.max_frames) {
            problems.push(format!(
                "max_frames must be from 2 to {MAX_FRAMES}, got {}",
                self.max_frames
            ));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            problems.push(format!(
                "dropout (train --dropout) must be in [0, 1), got {}",
                self.dropout
            ));
        }
        if self.tst.enabled && (self.tst.hidden_layers == 0 || self.tst.hidden == 0) {
            problems.push("tst.hidden_layers and tst.hidden must be > 0".to_string());
        }
        if self.tst.output == 0 {
            problems.push("tst.output must be > 0".to_string());
        }
        if self.tst.pe_frequencies > MAX_PE_FREQUENCIES {
            problems.push(format!(
                "tst.pe_frequencies must be at most {MAX_PE_FREQUENCIES}, got {}",
                self.tst.pe_frequencies
            ));
        }
        for (what, value, most) in [
            (
                "encoder.blocks (train --blocks)",
                self.encoder.blocks,
                MAX_LAYERS,
            ),
            (
                "decoder.layers (train --decoder-layers)",
                self.decoder.layers,
                MAX_LAYERS,
            ),
            ("tst.hidden_layers", self.tst.hidden_layers, MAX_LAYERS),
            ("encoder.d_ff (train --d-ff)", self.encoder.d_ff, MAX_WIDTH),
            ("decoder.d_ff (train --d-ff)", self.decoder.d_ff, MAX_WIDTH),
            ("tst.hidden", self.tst.hidden, MAX_WIDTH),
            ("tst.output", self.tst.output, MAX_WIDTH),
            (
                "encoder.mlp_pe_hidden",
                self.encoder.mlp_pe_hidden,
                MAX_WIDTH,
            ),
            ("decoder.query_hidden", self.decoder.query_hidden, MAX_WIDTH),
        ] {
            if value > most {
                problems.push(format!("{what} must be at most {most}, got {value}"));
            }
        }
        let srrpe = &self.encoder.srrpe;
        // Written so that NaN fails too.
        if !(srrpe.alpha > 0.0 && srrpe.gamma > srrpe.alpha && srrpe.gamma.is_finite()) {
            problems.push(format!(
                "srrpe needs 0 < alpha < gamma, finite, got alpha {} and gamma {}",
                srrpe.alpha, srrpe.gamma
            ));
        }
        if srrpe.beta > MAX_SRRPE_BETA {
            problems.push(format!(
                "srrpe.beta must be at most {MAX_SRRPE_BETA}, got {}",
                srrpe.beta
            ));
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(problems.join("; "))
        }
    }

    /// The problem with the attention heads, if d_model is not a multiple of them: one
    /// message for both parts when they have the same count (as in the paper), naming
    /// `--d-model` as what to change when the heads are the paper's, which `train` has no
    /// option for.
    fn heads_problem(&self) -> Option<String> {
        let fits = |heads: usize| heads > 0 && self.d_model % heads == 0;
        let (encoder, decoder) = (self.encoder.heads, self.decoder.heads);
        let parts = match (fits(encoder), fits(decoder)) {
            (true, true) => return None,
            (false, false) if encoder == decoder => "encoder.heads and decoder.heads",
            (false, true) => "encoder.heads",
            (true, false) => "decoder.heads",
            (false, false) => {
                return Some(format!(
                    "d_model {} must be a multiple of encoder.heads {encoder} and of \
                     decoder.heads {decoder}",
                    self.d_model
                ))
            }
        };
        let heads = if fits(encoder) { decoder } else { encoder };
        if heads == 0 {
            return Some(format!("{parts} must be > 0"));
        }
        let paper = EncoderConfig::default().heads;
        let why = if heads == paper {
            format!(
                ": train keeps the paper's {paper} attention heads (no option sets them), so \
                 --d-model must be a multiple of {paper}"
            )
        } else {
            String::new()
        };
        Some(format!(
            "d_model {} must be a multiple of {parts} {heads}{why}",
            self.d_model
        ))
    }
}

/// Named ablations of the paper's Tables 4–6, as configuration edits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Ablation {
    /// The full model.
    Full,
    /// No TST embedding (a linear embedding of the pose).
    NoTst,
    /// No srRPE (plain self-attention).
    NoSrRpe,
    /// srRPE without its query table.
    NoSrRpeQuery,
    /// srRPE without its key table.
    NoSrRpeKey,
    /// srRPE without its value table.
    NoSrRpeValue,
    /// An MLP positional encoding of the pose instead of srRPE.
    MlpPe,
}

impl Ablation {
    /// Every ablation, the full model first.
    pub const ALL: [Ablation; 7] = [
        Ablation::Full,
        Ablation::NoTst,
        Ablation::NoSrRpe,
        Ablation::NoSrRpeQuery,
        Ablation::NoSrRpeKey,
        Ablation::NoSrRpeValue,
        Ablation::MlpPe,
    ];

    /// The kebab-case name used on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Ablation::Full => "full",
            Ablation::NoTst => "no-tst",
            Ablation::NoSrRpe => "no-srrpe",
            Ablation::NoSrRpeQuery => "no-srrpe-query",
            Ablation::NoSrRpeKey => "no-srrpe-key",
            Ablation::NoSrRpeValue => "no-srrpe-value",
            Ablation::MlpPe => "mlp-pe",
        }
    }

    /// Parses a name from [`Ablation::as_str`].
    pub fn parse(name: &str) -> Option<Ablation> {
        Ablation::ALL.into_iter().find(|a| a.as_str() == name)
    }

    /// Applies this ablation to a configuration.
    pub fn apply(self, mut config: TopoFormerConfig) -> TopoFormerConfig {
        let enc = &mut config.encoder.relative;
        match self {
            Ablation::Full => {}
            Ablation::NoTst => config.tst.enabled = false,
            Ablation::NoSrRpe => *enc = RelativeEncoding::None,
            Ablation::MlpPe => *enc = RelativeEncoding::MlpPe,
            Ablation::NoSrRpeQuery | Ablation::NoSrRpeKey | Ablation::NoSrRpeValue => {
                *enc = RelativeEncoding::SrRpe {
                    query: self != Ablation::NoSrRpeQuery,
                    key: self != Ablation::NoSrRpeKey,
                    value: self != Ablation::NoSrRpeValue,
                }
            }
        }
        config
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_index_matches_eq2() {
        let p = SrRpeParams::default();
        assert_eq!(p.index(0.0), 0);
        // ln(1 mm / 0.001) / ln(16000 / 0.001) * 90 ≈ 37.4
        assert_eq!(p.index(1.0), 37);
        assert_eq!(p.index(16000.0), 90);
        assert_eq!(p.index(1e9), 90);
        let mut last = 0;
        for mm in [0.5f32, 2.0, 10.0, 100.0, 1000.0, 5000.0] {
            let b = p.index(mm);
            assert!(b >= last, "g is monotone");
            last = b;
        }
    }

    #[test]
    fn configs_of_older_checkpoints_read_as_the_first_frame_normalisation() {
        let mut config = TopoFormerConfig::paper(15, 7);
        config.normalisation = Normalisation::LeaderMeanFacing;
        let json = serde_json::to_value(&config).unwrap();
        assert_eq!(json["normalisation"], "leadermeanfacing");
        let back: TopoFormerConfig = serde_json::from_value(json.clone()).unwrap();
        assert_eq!(back, config);
        // Written before the field existed: the first frame, the only mode then.
        let mut old = json;
        old.as_object_mut().unwrap().remove("normalisation");
        let back: TopoFormerConfig = serde_json::from_value(old).unwrap();
        assert_eq!(back.normalisation, Normalisation::FirstPersonFacing);
    }

    /// Sizes a forged or corrupt checkpoint could hold: each is refused by name instead of
    /// being built (an allocation failure aborts the process).
    #[test]
    fn sizes_beyond_the_bounds_are_refused_by_name() {
        let paper = TopoFormerConfig::paper(15, 7);
        assert_eq!(paper.validate(), Ok(()));
        type Edit = fn(&mut TopoFormerConfig);
        let edits: [(&str, Edit); 9] = [
            ("d_model (train --d-model)", |c| c.d_model = 1 << 31),
            ("encoder.blocks (train --blocks)", |c| {
                c.encoder.blocks = 1_000_000_000_000
            }),
            ("decoder.layers (train --decoder-layers)", |c| {
                c.decoder.layers = 65
            }),
            ("max_frames", |c| c.max_frames = 1 << 62),
            ("encoder.d_ff (train --d-ff)", |c| c.encoder.d_ff = 1 << 40),
            ("classes", |c| c.classes = usize::MAX),
            ("tst.pe_frequencies", |c| c.tst.pe_frequencies = 40),
            ("srrpe.beta", |c| c.encoder.srrpe.beta = u32::MAX),
            ("srrpe needs", |c| c.encoder.srrpe.gamma = f32::NAN),
        ];
        for (field, edit) in edits {
            let mut config = paper.clone();
            edit(&mut config);
            let e = config.validate().expect_err(field);
            assert!(e.contains(field), "{field}: {e}");
        }
        // The largest sizes themselves are accepted.
        let mut largest = paper.clone();
        largest.d_model = MAX_D_MODEL;
        largest.encoder.blocks = MAX_LAYERS;
        largest.decoder.layers = MAX_LAYERS;
        largest.max_frames = MAX_FRAMES;
        largest.encoder.d_ff = MAX_WIDTH;
        assert_eq!(largest.validate(), Ok(()));
    }

    /// `train --d-model 15`: the heads are not a train option, so the message says that the
    /// paper's 4 heads are fixed and what --d-model must be, once for both parts.
    #[test]
    fn a_width_the_heads_do_not_divide_names_the_option_to_change() {
        let mut config = TopoFormerConfig::paper(15, 7);
        config.d_model = 18;
        let e = config.validate().unwrap_err();
        assert!(e.contains("--d-model must be a multiple of 4"), "{e}");
        assert!(e.contains("paper's 4 attention heads"), "{e}");
        assert_eq!(e.matches("multiple of").count(), 2, "{e}");
        assert!(e.contains("encoder.heads and decoder.heads 4"), "{e}");
        // Heads that are not the paper's (a config not made by train) are named as they are.
        let mut config = TopoFormerConfig::tiny(15, 2);
        config.d_model = 30;
        config.decoder.heads = 4;
        let e = config.validate().unwrap_err();
        assert!(
            e.contains("d_model 30 must be a multiple of decoder.heads 4"),
            "{e}"
        );
    }

    #[test]
    fn ablations_edit_the_config() {
        let base = TopoFormerConfig::paper(15, 7);
        assert!(!Ablation::NoTst.apply(base.clone()).tst.enabled);
        assert_eq!(
            Ablation::NoSrRpeKey.apply(base.clone()).encoder.relative,
            RelativeEncoding::SrRpe {
                query: true,
                key: false,
                value: true
            }
        );
        for a in Ablation::ALL {
            assert_eq!(Ablation::parse(a.as_str()), Some(a));
            assert!(a.apply(base.clone()).validate().is_ok());
        }
    }
}
