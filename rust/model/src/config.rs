//! Model hyper-parameters as data: one `Config` per module, serialised into every checkpoint.
//!
//! [`TopoFormerConfig::paper`] is the configuration of the paper (section 4.2) and the default.

use serde::{Deserialize, Serialize};
use topoformer_core::features::{self, Normalisation};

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

    /// Checks the internal consistency of the configuration.
    pub fn validate(&self) -> Result<(), String> {
        let mut problems = Vec::new();
        if self.joints == 0 {
            problems.push("joints must be > 0".to_string());
        }
        if self.classes == 0 {
            problems.push("classes must be > 0".to_string());
        }
        if self.d_model == 0 || self.d_model % 2 != 0 {
            problems.push(format!(
                "d_model must be even and > 0, got {}",
                self.d_model
            ));
        }
        if self.encoder.heads == 0 || self.d_model % self.encoder.heads != 0 {
            problems.push(format!(
                "d_model {} must be a multiple of encoder.heads {}",
                self.d_model, self.encoder.heads
            ));
        }
        if self.decoder.heads == 0 || self.d_model % self.decoder.heads != 0 {
            problems.push(format!(
                "d_model {} must be a multiple of decoder.heads {}",
                self.d_model, self.decoder.heads
            ));
        }
        if self.max_frames < 2 {
            problems.push("max_frames must be >= 2".to_string());
        }
        if !(0.0..1.0).contains(&self.dropout) {
            problems.push(format!("dropout must be in [0, 1), got {}", self.dropout));
        }
        if self.tst.enabled && (self.tst.hidden_layers == 0 || self.tst.hidden == 0) {
            problems.push("tst.hidden_layers and tst.hidden must be > 0".to_string());
        }
        if self.tst.output == 0 {
            problems.push("tst.output must be > 0".to_string());
        }
        if self.encoder.srrpe.alpha <= 0.0 || self.encoder.srrpe.gamma <= self.encoder.srrpe.alpha {
            problems.push("srrpe needs 0 < alpha < gamma".to_string());
        }
        if problems.is_empty() {
            Ok(())
        } else {
            Err(problems.join("; "))
        }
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
