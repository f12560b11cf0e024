//! The recurrent critic: Linear -> ReLU -> GRU -> Linear(1), one value per agent and step.
//! MAPPO's sees the global state with the agent's one-hot id (the reference's SMAC setup gives
//! each agent its own value of the shared state); IPPO's sees the agent's own observation with
//! its id. Its parameters live in their own VarStore with their own optimiser, as the
//! reference keeps separate actor and critic optimisers and clips their gradients apart.

use tch::nn::{self, Module, RNN};
use tch::{Device, Kind, Tensor};

use iie_framework::episode::{EpisodeBatch, EpisodeShape};

use crate::config::{AlgorithmKind, LearnerConfig};

#[derive(Debug)]
pub struct RnnCritic {
    fc1: nn::Linear,
    gru: nn::GRU,
    fc2: nn::Linear,
    /// True: the global state (MAPPO); false: the agent's observation (IPPO).
    central: bool,
    shape: EpisodeShape,
    hidden: i64,
    device: Device,
}

/// What the critic reads per agent and step, without the id.
fn feature_dim(kind: AlgorithmKind, shape: &EpisodeShape) -> usize {
    if kind == AlgorithmKind::Mappo {
        shape.state_dim
    } else {
        shape.obs_dim
    }
}

/// The critic's parameters for `config` (its width is `model.rnn_hidden`, as the actor's).
pub fn parameter_count(config: &LearnerConfig, shape: &EpisodeShape) -> u64 {
    let input = (feature_dim(config.algorithm.kind, shape) + shape.n_agents) as u64;
    let h = config.model.rnn_hidden as u64;
    input * h + h + 6 * h * h + 6 * h + h + 1
}

impl RnnCritic {
    pub fn new(path: nn::Path, kind: AlgorithmKind, shape: EpisodeShape, hidden: i64) -> Self {
        let input = (feature_dim(kind, &shape) + shape.n_agents) as i64;
        Self {
            fc1: crate::init::linear(&path / "fc1", input, hidden),
            gru: crate::init::gru(&path / "gru", hidden, hidden),
            fc2: crate::init::linear(&path / "fc2", hidden, 1),
            central: kind == AlgorithmKind::Mappo,
            shape,
            hidden,
            device: path.device(),
        }
    }

    /// `[B, T, N, features + N]`: each agent's features at every slot, then its one-hot id.
    pub fn inputs(&self, batch: &EpisodeBatch) -> Tensor {
        let s = &self.shape;
        let (b, t, n) = (
            batch.batch_size as i64,
            batch.max_t as i64,
            s.n_agents as i64,
        );
        let features = if self.central {
            Tensor::from_slice(&batch.state)
                .view([b, t, 1, s.state_dim as i64])
                .expand([b, t, n, s.state_dim as i64], false)
        } else {
            Tensor::from_slice(&batch.obs).view([b, t, n, s.obs_dim as i64])
        }
        .to_device(self.device);
        let ids = Tensor::eye(n, (Kind::Float, self.device))
            .view([1, 1, n, n])
            .expand([b, t, n, n], false);
        Tensor::cat(&[features, ids], 3)
    }

    /// Values `[B, T, N]` from inputs `[B, T, N, in]`: the GRU runs over each agent's whole
    /// episode from a zero state, as it did while the episode was played.
    pub fn forward(&self, inputs: &Tensor) -> Tensor {
        let (b, t, n, d) = inputs.size4().expect("critic inputs are [B, T, N, in]");
        let x = inputs.permute([0, 2, 1, 3]).reshape([b * n, t, d]);
        let x = self.fc1.forward(&x).relu();
        let h0 = nn::GRUState(Tensor::zeros(
            [1, b * n, self.hidden],
            (Kind::Float, self.device),
        ));
        let (out, _) = self.gru.seq_init(&x, &h0);
        self.fc2.forward(&out).view([b, n, t]).permute([0, 2, 1])
    }
}
