//! Moving tensors to plain host values, and loading saved weights with the file named in the
//! error: the helpers every network here uses.

use std::path::Path;

use tch::{nn, Device, Kind, Tensor};

use crate::error::{ModelError, Result};

/// A tensor's values, flattened row-major, as `f32` on the host.
pub fn to_vec(t: &Tensor) -> Vec<f32> {
    let t = t
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view([-1]);
    let n = t.numel();
    let mut out = vec![0.0f32; n];
    t.copy_data(&mut out, n);
    out
}

/// [`to_vec`] of a parameter (detached from the graph), `None` where libtorch refuses; for the
/// host copies of networks, whose builders return `Option`.
pub fn host_values(t: &Tensor) -> Option<Vec<f32>> {
    let t = t
        .detach()
        .to_device(Device::Cpu)
        .to_kind(Kind::Float)
        .contiguous()
        .view([-1]);
    Vec::<f32>::try_from(&t).ok()
}

/// Loads `path` into `vs`, naming the file in the error.
pub fn load_var_store(vs: &mut nn::VarStore, path: &Path) -> Result<()> {
    vs.load(path).map_err(|e| ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: crate::error::torch_message(&e),
    })
}
