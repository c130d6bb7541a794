//! Options that take one of a fixed set of names (`--decoding`, `--backend`,
//! `--input-format`, `--protocol`, …), parsed by clap so that a bad value is a command line
//! clap refuses: exit code 2 and its message listing the possible values, which `--help`
//! lists too (docs/cli.md, "Exit codes"). Each set and each parse is the library's own
//! (`Format::parse`, `Protocol::parse`, …), so the aliases they accept keep working.

use std::ffi::OsStr;

use clap::builder::{PossibleValue, TypedValueParser};
use clap::error::{ContextKind, ContextValue, ErrorKind};
use topoformer_core::datasets::{Format, Protocol};
use topoformer_core::features::Normalisation;

/// A value parser accepting what `parse` accepts, with `names` (the canonical spellings) as
/// clap's possible values.
#[derive(Clone)]
pub struct OneOf<T> {
    names: Vec<String>,
    parse: fn(&str) -> Option<T>,
}

impl<T> OneOf<T> {
    pub fn new<S: Into<String>>(
        names: impl IntoIterator<Item = S>,
        parse: fn(&str) -> Option<T>,
    ) -> Self {
        OneOf {
            names: names.into_iter().map(Into::into).collect(),
            parse,
        }
    }
}

impl<T: Clone + Send + Sync + 'static> TypedValueParser for OneOf<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<T, clap::Error> {
        let text = value
            .to_str()
            .ok_or_else(|| clap::Error::new(ErrorKind::InvalidUtf8).with_cmd(cmd))?;
        if let Some(parsed) = (self.parse)(text) {
            return Ok(parsed);
        }
        // clap's own "invalid value … [possible values: …]" error, as for a ValueEnum.
        let mut err = clap::Error::new(ErrorKind::InvalidValue).with_cmd(cmd);
        let arg = arg.map_or_else(|| "...".to_string(), ToString::to_string);
        err.insert(ContextKind::InvalidArg, ContextValue::String(arg));
        err.insert(
            ContextKind::InvalidValue,
            ContextValue::String(text.to_string()),
        );
        err.insert(
            ContextKind::ValidValue,
            ContextValue::Strings(self.names.clone()),
        );
        Err(err)
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(
            self.names.iter().map(|n| PossibleValue::new(n.clone())),
        ))
    }
}

/// An input format (`--input-format`, `predict --format`).
pub fn format() -> OneOf<Format> {
    OneOf::new(["expi", "chi3d", "sbu", "bvh", "interchange"], |s| {
        Format::parse(s).ok()
    })
}

/// `--protocol` of `train` and `eval`.
pub fn protocol() -> OneOf<Protocol> {
    OneOf::new(Protocol::all().iter().map(ToString::to_string), |s| {
        Protocol::parse(s).ok()
    })
}

/// `train --normalisation`: the hyphenated spellings of the help text (the core ignores
/// hyphens and case).
pub fn normalisation() -> OneOf<Normalisation> {
    OneOf::new(
        [
            "leader-mean-facing",
            "first-person-facing",
            "expi-per-frame",
            "none",
        ],
        |s| Normalisation::parse(s).ok(),
    )
}

/// `--decoding` of `predict` and `train`, `eval --export-decoding`.
#[cfg(feature = "model")]
pub fn decoding() -> OneOf<topoformer_model::Decoding> {
    OneOf::new(
        ["parallel", "autoregressive"],
        topoformer_model::Decoding::parse,
    )
}

/// `eval --decoding`: the modes evaluated.
#[cfg(feature = "model")]
pub fn decodings() -> OneOf<Vec<topoformer_model::Decoding>> {
    use topoformer_model::Decoding;
    OneOf::new(["both", "parallel", "autoregressive"], |s| match s {
        "both" => Some(vec![Decoding::Parallel, Decoding::Autoregressive]),
        other => Decoding::parse(other).map(|d| vec![d]),
    })
}

/// `--backend`: only the backends compiled into this build.
#[cfg(feature = "model")]
pub fn backend() -> OneOf<topoformer_model::CpuBackend> {
    use topoformer_model::CpuBackend;
    OneOf::new(
        CpuBackend::available().into_iter().map(CpuBackend::as_str),
        |s| CpuBackend::parse(s).ok(),
    )
}

/// `train --ablation`.
#[cfg(feature = "model")]
pub fn ablation() -> OneOf<topoformer_model::Ablation> {
    use topoformer_model::Ablation;
    OneOf::new(
        Ablation::ALL.into_iter().map(Ablation::as_str),
        Ablation::parse,
    )
}

/// `train --class-prior-start`.
#[cfg(feature = "model")]
pub fn class_pose() -> OneOf<topoformer_model::evaluate::ClassPose> {
    use topoformer_model::evaluate::ClassPose;
    OneOf::new(["mean", "median"], |s| match s {
        "mean" => Some(ClassPose::Mean),
        "median" => Some(ClassPose::Median),
        _ => None,
    })
}
