//! The crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum ModelError {
    /// libtorch's message, first line only (see [`torch_message`]).
    #[error("torch: {0}")]
    Torch(String),
    #[error("device `cuda` was requested but libtorch sees no CUDA device")]
    CudaUnavailable,
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Checkpoint { path: String, reason: String },
    /// `field` is the dotted recipe path (`algorithm.lr`), see [`crate::validate::Validate`].
    #[error("invalid setting `{field}`: {reason}")]
    Config { field: String, reason: String },
    /// A loss, gradient norm or parameter stopped being a finite number.
    #[error("update {update}: {what} is not finite, so training stopped (lower lr or grad_clip, or look for NaN/inf rewards or observations)")]
    NonFinite { update: u64, what: String },
    /// The IIE networks' loss stopped being finite.
    #[error("{0} is not finite, so training stopped (lower [iie.imagination] lr or [iie.prompt] lr, or look for NaN/inf rewards or states)")]
    NonFiniteIie(String),
    #[error("batch does not match the learner: {0}")]
    Shape(String),
    /// The env refused or failed a call while an episode was played.
    #[error(transparent)]
    Env(#[from] iie_framework::Error),
    /// An env that lacks a capability the recipe needs (e.g. `reset_to` for IIE).
    #[error("{0}")]
    Unsupported(String),
}

pub type Result<T, E = ModelError> = std::result::Result<T, E>;

impl From<tch::TchError> for ModelError {
    fn from(e: tch::TchError) -> Self {
        Self::Torch(torch_message(&e))
    }
}

/// The first line of a libtorch error: the rest is 24-50 lines of C++ frames
/// ("Exception raised from ... frame #0: ...") that say nothing to a user.
pub fn torch_message(e: &tch::TchError) -> String {
    let text = e.to_string();
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("");
    let first = first
        .split(" Exception raised from")
        .next()
        .unwrap_or(first);
    first.trim_end_matches(['(', ' ']).to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn libtorch_errors_keep_one_line_without_cpp_frames() {
        let raw = tch::TchError::Torch(
            "PytorchStreamReader failed reading zip archive: failed finding central directory\n\
             Exception raised from valid at ../caffe2/serialize/inline_container.cc:185 (most \
             recent call first):\nframe #0: c10::Error::Error(...) + 0x9c (0x7f in libc10.so)\n\
             frame #1: ..."
                .into(),
        );
        assert_eq!(
            torch_message(&raw),
            "Internal torch error: PytorchStreamReader failed reading zip archive: failed finding central directory"
        );
        let mut vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let err = vs.load("/nonexistent/dir/online.ot").unwrap_err();
        let msg = torch_message(&err);
        assert_eq!(msg.lines().count(), 1, "{msg}");
        assert!(!msg.contains("frame #") && !msg.is_empty(), "{msg}");
    }
}
