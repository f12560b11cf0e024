//! Glue between IIE and this crate's QMIX pieces: the mixer as a [`JointQ`] and the acting
//! policy as a [`WarmStartPolicy`] (GRU warmed over the imagined prefix).

use iie_framework::iie::WarmStartPolicy;
use tch::Tensor;

use crate::iie::influence::JointQ;
use crate::mixer::Mixer;
use crate::policy::QPolicy;

impl JointQ for Mixer {
    fn mix(&self, agent_qs: &Tensor, states: &Tensor) -> Tensor {
        self.forward(agent_qs, states)
    }
}

impl WarmStartPolicy for QPolicy {
    fn warm_step(&mut self, obs: &[f32], _avail: &[bool], actions: &[usize]) {
        let actions: Vec<u32> = actions.iter().map(|&a| a as u32).collect();
        self.warm(obs, &actions);
    }
}
