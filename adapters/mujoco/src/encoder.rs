//! State vector -> reset target: reject NaN and wrong lengths, wrap unlimited hinges, clamp to
//! the layout (joint ranges, velocity limits, position bounds), normalise quaternions.

use iie_framework::encoder::{Decoded, ResetTarget, StateResetEncoder};
use iie_framework::DecodeError;

use crate::state_map::StateMap;

#[derive(Debug, Clone)]
pub struct MujocoEncoder {
    map: StateMap,
}

impl MujocoEncoder {
    pub fn new(map: StateMap) -> Self {
        Self { map }
    }

    pub fn map(&self) -> &StateMap {
        &self.map
    }
}

impl StateResetEncoder for MujocoEncoder {
    fn decode(&self, state: &[f32]) -> Result<Decoded, DecodeError> {
        if state.len() != self.map.len() {
            return Err(DecodeError::WrongLength {
                expected: self.map.len(),
                got: state.len(),
            });
        }
        if let Some(index) = state.iter().position(|v| v.is_nan()) {
            let group = self
                .map
                .layout
                .group_of(index)
                .map_or_else(String::new, |g| g.name.clone());
            return Err(DecodeError::NotANumber { index, group });
        }
        let (values, report) = self.map.project_report(state);
        Ok(Decoded {
            target: ResetTarget {
                timestep: 0,
                values,
            },
            report,
        })
    }

    fn encode(&self, target: &ResetTarget) -> Vec<f32> {
        target.values.clone()
    }
}
