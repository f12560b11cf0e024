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

/// Loads `path` into `vs`, naming the file in the error. A weight holding a NaN or an
/// infinity is refused here, with its name, rather than surfacing later as a diverged update
/// or a non-finite action value.
pub fn load_var_store(vs: &mut nn::VarStore, path: &Path) -> Result<()> {
    let refuse = |reason: String| ModelError::Checkpoint {
        path: path.display().to_string(),
        reason,
    };
    vs.load(path)
        .map_err(|e| refuse(crate::error::torch_message(&e)))?;
    match first_non_finite(vs.variables()) {
        Some(name) => Err(refuse(format!(
            "weight `{name}` holds a NaN or an infinity (saved from a diverged run, or the file \
             is damaged); resume from an earlier checkpoint"
        ))),
        None => Ok(()),
    }
}

/// The name (in name order) of the first tensor holding a NaN or an infinity, if any.
pub fn first_non_finite(named: impl IntoIterator<Item = (String, Tensor)>) -> Option<String> {
    let mut named: Vec<(String, Tensor)> = named.into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    named
        .into_iter()
        .find(|(_, t)| t.isfinite().all().int64_value(&[]) == 0)
        .map(|(name, _)| name)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use tch::{nn, Device, Tensor};

    #[test]
    fn weights_holding_a_nan_are_refused_at_load_with_their_name() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("net.ot");
        let build = || {
            let vs = nn::VarStore::new(Device::Cpu);
            let root = vs.root();
            let _a = root.zeros("a", &[3]);
            let _b = root.zeros("b", &[2, 2]);
            vs
        };
        let saved = build();
        saved.save(&path).unwrap();
        let mut clean = build();
        super::load_var_store(&mut clean, &path).unwrap();

        tch::no_grad(|| {
            let vars = saved.variables();
            let mut b = vars["b"].shallow_clone();
            b.copy_(&Tensor::from_slice(&[0.0f32, f32::NAN, 1.0, 2.0]).view([2, 2]));
        });
        saved.save(&path).unwrap();
        let mut loaded = build();
        let err = super::load_var_store(&mut loaded, &path)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("net.ot") && err.contains("`b`") && err.contains("NaN"),
            "{err}"
        );
    }
}
