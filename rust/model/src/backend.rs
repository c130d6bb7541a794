//! Backend selection. Burn 0.22 dispatches on the [`Device`]: the model code has no backend
//! type parameter, and every backend enabled by a cargo feature is available at run time.

use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

/// A compute backend this build may offer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CpuBackend {
    /// Burn's pure-Rust `flex` CPU backend (feature `flex`, the default).
    Flex,
    /// `burn-ndarray` (feature `ndarray`; deprecated in Burn 0.22).
    Ndarray,
    /// WebGPU / Vulkan through wgpu (feature `wgpu`).
    Wgpu,
}

impl CpuBackend {
    /// Every backend compiled into this build, the default first.
    pub fn available() -> Vec<CpuBackend> {
        let mut v = Vec::new();
        if cfg!(feature = "flex") {
            v.push(CpuBackend::Flex);
        }
        if cfg!(feature = "ndarray") {
            v.push(CpuBackend::Ndarray);
        }
        if cfg!(feature = "wgpu") {
            v.push(CpuBackend::Wgpu);
        }
        v
    }

    /// The names of [`Self::available`], for messages: only what this build can run.
    pub fn available_names() -> String {
        let names: Vec<&str> = Self::available().into_iter().map(Self::as_str).collect();
        names.join(", ")
    }

    /// The default backend of this build.
    pub fn default_backend() -> Result<CpuBackend> {
        Self::available().into_iter().next().ok_or_else(|| {
            ModelError::Config("no backend compiled in: enable `flex` or `ndarray`".into())
        })
    }

    /// The lowercase name.
    pub fn as_str(self) -> &'static str {
        match self {
            CpuBackend::Flex => "flex",
            CpuBackend::Ndarray => "ndarray",
            CpuBackend::Wgpu => "wgpu",
        }
    }

    /// Parses a name.
    pub fn parse(name: &str) -> Result<CpuBackend> {
        let b = match name {
            "flex" => CpuBackend::Flex,
            "ndarray" => CpuBackend::Ndarray,
            "wgpu" => CpuBackend::Wgpu,
            other => {
                return Err(ModelError::Config(format!(
                    "unknown backend {other:?} (this build has {})",
                    Self::available_names()
                )))
            }
        };
        if Self::available().contains(&b) {
            Ok(b)
        } else {
            Err(ModelError::Config(format!(
                "backend {name} is not compiled into this build (cargo feature `{name}`; this \
                 build has {})",
                Self::available_names()
            )))
        }
    }

    /// The inference device of this backend.
    pub fn device(self) -> Result<Device> {
        match self {
            #[cfg(feature = "flex")]
            CpuBackend::Flex => Ok(Device::flex()),
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            CpuBackend::Ndarray => Ok(Device::ndarray()),
            #[cfg(feature = "wgpu")]
            CpuBackend::Wgpu => Ok(Device::wgpu(Default::default())),
            #[allow(unreachable_patterns)]
            other => Err(ModelError::Config(format!(
                "backend {} is not compiled into this build",
                other.as_str()
            ))),
        }
    }
}

/// Runs `work` on a thread of the CPU backends' rayon pool and returns its result.
///
/// The CPU backends split large operations across rayon's pool. Called from a thread outside
/// the pool, every such operation hands its work to a pool thread and puts the caller to
/// sleep until it is done — thousands of cross-thread wake-ups per forward pass, about a third
/// of the parallel inference time on this project's 2-core machine (docs/benchmarks.md).
/// From a pool thread the same operations run in place and only split when another thread is
/// idle. Wrap whole forward passes, training steps or loops in it.
///
/// The pool is this process's own ([`topoformer_core::parallel::process_pool`], shared with
/// the core's long GLI sums), not rayon's global one: a process forked after the global
/// pool started (a Python `multiprocessing` worker under the default `fork` start method,
/// after its parent predicted) inherits a pool whose threads did not survive the fork, and
/// every operation handed to it would wait for ever. A forked child gets a new pool
/// instead; rayon's operations inside `work` run on the pool they are called from.
pub fn on_compute_thread<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    match topoformer_core::parallel::process_pool() {
        Some(pool) => pool.install(work),
        // No thread could be started for a pool of its own: rayon's global one, as before.
        None => rayon::scope(|_| work()),
    }
}
