//! The VAE weights file: safetensors with a versioned metadata header.
//!
//! # Format, version 1
//! A [safetensors](https://github.com/huggingface/safetensors) file whose metadata has
//! - `format` = `"trav-vae"`, `version` = `"1"`;
//! - `arch` = JSON of [`VaeArch`] (`{"channels":[32,64,128],"latent":32}`);
//! - `bn_eps` = the batch-norm epsilon (decimal);
//! - optionally `training` = free-form JSON about how the weights were made.
//!
//! Tensors (f32, PyTorch layouts, so the file loads into PyTorch by name):
//! `enc.conv{i}.weight` `[c_i, c_{i-1}, 4, 4]` (no bias: batch norm follows),
//! `enc.bn{i}.{weight,bias,running_mean,running_var}` `[c_i]`, `enc.mu.weight`
//! `[latent, c_2·4]` (input flattened channel-major, as `torch.flatten` does), `enc.mu.bias`
//! `[latent]`. Training files also hold `enc.logvar.*` and the decoder `dec.*`; inference
//! ignores them.

use std::collections::HashMap;
use std::path::Path;

use safetensors::{Dtype, SafeTensors};

use crate::{VaeArch, WeightsError};

/// The `format` metadata value of a trav VAE file.
pub const WEIGHTS_FORMAT: &str = "trav-vae";
/// The version this build reads and writes.
pub const WEIGHTS_VERSION: u32 = 1;

/// A parsed, validated weights file.
#[derive(Clone, Debug)]
pub struct VaeWeights {
    arch: VaeArch,
    bn_eps: f32,
    metadata: HashMap<String, String>,
    tensors: HashMap<String, (Vec<usize>, Vec<f32>)>,
    what: String,
}

impl VaeWeights {
    /// Reads and validates a weights file.
    pub fn load(path: &Path) -> Result<Self, WeightsError> {
        let bytes = std::fs::read(path).map_err(|source| WeightsError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_bytes(&bytes, &path.display().to_string())
    }

    /// Parses weights from memory; `what` names the source in errors.
    pub fn from_bytes(bytes: &[u8], what: &str) -> Result<Self, WeightsError> {
        let what = what.to_owned();
        let not_st = |e: safetensors::SafeTensorError| WeightsError::NotSafetensors {
            what: what.clone(),
            reason: e.to_string(),
        };
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(not_st)?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let format = metadata.get("format").cloned();
        if format.as_deref() != Some(WEIGHTS_FORMAT) {
            return Err(WeightsError::WrongFormat {
                what,
                found: format,
                expected: WEIGHTS_FORMAT,
            });
        }
        let version = metadata.get("version").cloned().unwrap_or_default();
        if version != WEIGHTS_VERSION.to_string() {
            return Err(WeightsError::UnsupportedVersion {
                what,
                found: version,
                supported: WEIGHTS_VERSION,
            });
        }
        let bad_arch = |reason: String| WeightsError::BadArchitecture {
            what: what.clone(),
            reason,
        };
        let arch: VaeArch = serde_json::from_str(metadata.get("arch").map_or("", |s| s))
            .map_err(|e| bad_arch(format!("`arch` is not a VaeArch JSON: {e}")))?;
        arch.validate().map_err(bad_arch)?;
        let bn_eps: f32 = metadata
            .get("bn_eps")
            .and_then(|s| s.parse().ok())
            .filter(|e: &f32| e.is_finite() && *e >= 0.0)
            .ok_or_else(|| bad_arch("`bn_eps` must be a non-negative number".into()))?;

        let st = SafeTensors::deserialize(bytes).map_err(not_st)?;
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                // Kept out of the table; a required tensor then reports its type below.
                tensors.insert(name, (view.shape().to_vec(), Vec::new()));
                continue;
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        let weights = VaeWeights {
            arch,
            bn_eps,
            metadata,
            tensors,
            what,
        };
        weights.check_encoder()?;
        Ok(weights)
    }

    fn check_encoder(&self) -> Result<(), WeightsError> {
        let a = self.arch;
        for i in 0..3 {
            self.get(
                &format!("enc.conv{i}.weight"),
                &[a.channels[i], a.conv_in(i), 4, 4],
            )?;
            for part in ["weight", "bias", "running_mean", "running_var"] {
                self.get(&format!("enc.bn{i}.{part}"), &[a.channels[i]])?;
            }
            let var = self.get(&format!("enc.bn{i}.running_var"), &[a.channels[i]])?;
            if var.iter().any(|&v| v + self.bn_eps <= 0.0) {
                return Err(WeightsError::BadVariance {
                    what: self.what.clone(),
                    name: format!("enc.bn{i}"),
                });
            }
        }
        self.get("enc.mu.weight", &[a.latent, a.flat()])?;
        self.get("enc.mu.bias", &[a.latent])?;
        Ok(())
    }

    /// A required f32 tensor of the given shape, finite everywhere.
    pub(crate) fn get(&self, name: &str, shape: &[usize]) -> Result<&[f32], WeightsError> {
        let (found, data) = self
            .tensors
            .get(name)
            .ok_or_else(|| WeightsError::MissingTensor {
                what: self.what.clone(),
                name: name.to_owned(),
            })?;
        if found != shape || data.len() != shape.iter().product::<usize>() {
            return Err(WeightsError::WrongShape {
                what: self.what.clone(),
                name: name.to_owned(),
                expected: shape.to_vec(),
                found: found.clone(),
                dtype: if data.is_empty() && !found.is_empty() {
                    "not f32".into()
                } else {
                    "f32".into()
                },
            });
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(WeightsError::NonFinite {
                what: self.what.clone(),
                name: name.to_owned(),
            });
        }
        Ok(data)
    }

    pub fn arch(&self) -> VaeArch {
        self.arch
    }

    pub fn bn_eps(&self) -> f32 {
        self.bn_eps
    }

    /// What the file is, as errors name it (its path, or "the built-in VAE weights").
    pub fn what(&self) -> &str {
        &self.what
    }

    /// All metadata entries (format, version, arch, bn_eps, training, …).
    pub fn metadata(&self) -> &HashMap<String, String> {
        &self.metadata
    }

    /// Names of all tensors in the file, sorted.
    pub fn tensor_names(&self) -> Vec<&str> {
        let mut names: Vec<&str> = self.tensors.keys().map(String::as_str).collect();
        names.sort_unstable();
        names
    }

    /// A tensor's shape and values, if present and f32.
    pub fn tensor(&self, name: &str) -> Option<(&[usize], &[f32])> {
        self.tensors
            .get(name)
            .filter(|(s, d)| d.len() == s.iter().product::<usize>())
            .map(|(s, d)| (s.as_slice(), d.as_slice()))
    }
}

/// One tensor to write: name, shape, row-major values.
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// Writes a version-1 weights file atomically (temporary file, then rename), so a
/// crash mid-write never leaves a truncated model behind.
///
/// The file's bytes are a function of its content: the header's entries are written in
/// sorted order (safetensors takes the metadata as a `HashMap`, whose order changes
/// from one process to the next), so a training run re-creates a shipped file byte for
/// byte.
pub fn write_weights(
    path: &Path,
    arch: VaeArch,
    bn_eps: f32,
    tensors: &[NamedTensor],
    extra_metadata: &[(String, String)],
) -> Result<(), WeightsError> {
    let err = |reason: String| WeightsError::Write {
        path: path.to_owned(),
        reason,
    };
    let mut metadata: HashMap<String, String> = extra_metadata.iter().cloned().collect();
    metadata.insert("format".into(), WEIGHTS_FORMAT.into());
    metadata.insert("version".into(), WEIGHTS_VERSION.to_string());
    metadata.insert(
        "arch".into(),
        serde_json::to_string(&arch).map_err(|e| err(e.to_string()))?,
    );
    metadata.insert("bn_eps".into(), bn_eps.to_string());
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, shape, _), data) in tensors.iter().zip(&bytes) {
        let view = safetensors::tensor::TensorView::new(Dtype::F32, shape.clone(), data)
            .map_err(|e| err(format!("tensor `{name}`: {e}")))?;
        views.push((name.clone(), view));
    }
    let mut out = safetensors::serialize(views, Some(metadata)).map_err(|e| err(e.to_string()))?;
    sort_header(&mut out).map_err(err)?;
    let tmp = path.with_extension("safetensors.tmp");
    std::fs::write(&tmp, &out).map_err(|e| err(e.to_string()))?;
    std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
}

/// Rewrites a serialised safetensors file's JSON header with its keys sorted, at every
/// level, in the same length (the same entries in another order serialise to the same
/// number of bytes). `serde_json::Value` keeps objects in key order (the workspace does
/// not enable serde_json's `preserve_order`; a test checks the written order).
fn sort_header(file: &mut [u8]) -> Result<(), String> {
    let len = file
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .ok_or("a serialised file without a header length")? as usize;
    let header = file
        .get(8..8 + len)
        .ok_or("a header longer than the file")?;
    let value: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| format!("the header: {e}"))?;
    if !value.is_object() {
        return Err("the header is not a JSON object".into());
    }
    let text = serde_json::to_string(&value).map_err(|e| e.to_string())?;
    if text.len() > len {
        return Err("the sorted header is longer than the written one".into());
    }
    let slot = &mut file[8..8 + len];
    slot.fill(b' ');
    slot[..text.len()].copy_from_slice(text.as_bytes());
    Ok(())
}
