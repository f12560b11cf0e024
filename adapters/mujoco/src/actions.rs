//! Discrete actions for continuous actuators.
//!
//! Each actuator of an agent gets `bins` evenly spaced controls over its `ctrlrange`
//! (3 bins: low, middle, high). An agent's action is the joint product of its actuators' bins,
//! read as a number in base `bins` with the agent's first actuator as the most significant
//! digit: with 3 actuators and 3 bins there are 27 actions, action 13 = (1, 1, 1) = all
//! middles (zero torque for a symmetric range), action 0 = all lows.

use mujoco_rs::prelude::{MjModel, MjtObjBase};

#[derive(Debug, Clone, PartialEq)]
pub struct ActionPlan {
    /// Actuator ids, in the agent's order.
    pub actuators: Vec<usize>,
    pub bins: usize,
    /// `levels[k][b]`: control of actuator k in bin b.
    pub levels: Vec<Vec<f64>>,
}

/// More than this many actions per agent is almost certainly a mistake in the description.
const MAX_ACTIONS: usize = 4096;

impl ActionPlan {
    pub fn new(model: &MjModel, names: &[String], bins: usize) -> Result<Self, String> {
        if names.is_empty() {
            return Err("an agent needs at least one actuator".into());
        }
        if bins < 2 {
            return Err(format!("bins must be at least 2 (got {bins})"));
        }
        let n_actions = (0..names.len()).try_fold(1usize, |acc, _| acc.checked_mul(bins));
        if n_actions.is_none_or(|n| n > MAX_ACTIONS) {
            return Err(format!(
                "{bins} bins over {} actuators give more than {MAX_ACTIONS} actions",
                names.len()
            ));
        }
        let (limited, range) = (model.actuator_ctrllimited(), model.actuator_ctrlrange());
        let mut actuators = Vec::with_capacity(names.len());
        let mut levels = Vec::with_capacity(names.len());
        for name in names {
            let id = model
                .name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name)
                .ok_or_else(|| format!("the model has no actuator named `{name}`"))?;
            if actuators.contains(&id) {
                return Err(format!("actuator `{name}` is listed twice"));
            }
            if !limited[id] {
                return Err(format!(
                    "actuator `{name}` has no ctrlrange; discretisation needs ctrllimited=\"true\" ctrlrange=\"lo hi\""
                ));
            }
            let [lo, hi] = range[id];
            levels.push(
                (0..bins)
                    .map(|b| lo + (hi - lo) * b as f64 / (bins - 1) as f64)
                    .collect(),
            );
            actuators.push(id);
        }
        Ok(Self {
            actuators,
            bins,
            levels,
        })
    }

    pub fn n_actions(&self) -> usize {
        self.bins.pow(self.actuators.len() as u32)
    }

    /// Writes the controls of `action` into `ctrl` (indexed by actuator id).
    pub fn apply(&self, action: usize, ctrl: &mut [f64]) {
        let mut rest = action;
        for k in (0..self.actuators.len()).rev() {
            ctrl[self.actuators[k]] = self.levels[k][rest % self.bins];
            rest /= self.bins;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<mujoco><worldbody><body>
        <joint name="a" type="hinge"/><joint name="b" type="hinge" axis="1 0 0"/><joint name="c" type="slide"/>
        <geom size=".1" mass="1"/></body></worldbody>
        <actuator><motor name="ma" joint="a" ctrlrange="-1 1"/><motor name="mb" joint="b" ctrlrange="0 2"/>
        <motor name="mc" joint="c" ctrlrange="-3 3"/><motor name="free" joint="c" ctrllimited="false"/></actuator></mujoco>"#;

    #[test]
    fn joint_product_is_base_bins_with_the_first_actuator_most_significant() {
        let model = MjModel::from_xml_string(XML).unwrap();
        let names = ["ma", "mb", "mc"].map(String::from);
        let plan = ActionPlan::new(&model, &names, 3).unwrap();
        assert_eq!(plan.n_actions(), 27);
        let mut ctrl = [9.0; 4];
        plan.apply(0, &mut ctrl);
        assert_eq!(ctrl, [-1.0, 0.0, -3.0, 9.0]);
        plan.apply(13, &mut ctrl);
        assert_eq!(ctrl, [0.0, 1.0, 0.0, 9.0]);
        plan.apply(26, &mut ctrl);
        assert_eq!(ctrl, [1.0, 2.0, 3.0, 9.0]);
        plan.apply(9 + 2, &mut ctrl); // bins (1, 0, 2)
        assert_eq!(ctrl, [0.0, 0.0, 3.0, 9.0]);
    }

    #[test]
    fn bad_actuators_are_named_in_the_error() {
        let model = MjModel::from_xml_string(XML).unwrap();
        let err = ActionPlan::new(&model, &["nope".to_string()], 3).unwrap_err();
        assert!(err.contains("`nope`"), "{err}");
        let err = ActionPlan::new(&model, &["free".to_string()], 3).unwrap_err();
        assert!(err.contains("ctrlrange"), "{err}");
        let err = ActionPlan::new(&model, &["ma".to_string()], 1).unwrap_err();
        assert!(err.contains("bins"), "{err}");
    }
}
