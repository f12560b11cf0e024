use super::*;

/// Predator-prey with the trait's default capabilities (no `reset_to`).
struct NoResetTo(Box<dyn ResettableMultiAgentEnv>);

impl ResettableMultiAgentEnv for NoResetTo {
    fn core(&self) -> &iie_framework::env_core::EnvCore {
        self.0.core()
    }
    fn reset(&mut self, seed: u64) -> iie_framework::Result<()> {
        self.0.reset(seed)
    }
    fn step(&mut self, actions: &[usize]) -> iie_framework::Result<iie_framework::env::StepResult> {
        self.0.step(actions)
    }
}

#[test]
fn envs_without_reset_to_are_refused_with_the_reason() {
    use iie_framework::config::EnvConfig;
    let mut pp = iie_framework::reference::PredatorPreyConfig::default()
        .build(0)
        .unwrap();
    assert_eq!(unsupported_reason(pp.as_mut()), None);
    let mut env = NoResetTo(pp);
    let why = unsupported_reason(&mut env).unwrap();
    assert!(
        why.contains("reset_to") && why.contains("reset_support"),
        "{why}"
    );
    let err = IieRunner::new(IieConfig::default(), &mut env, tch::Device::Cpu, 0).unwrap_err();
    assert_eq!(err.to_string(), why);
}

#[test]
fn row_names_match_the_columns() {
    let d = iie_framework::iie::IieDiagnostics::default().row();
    let names: Vec<&str> = d.iter().map(|(n, _)| *n).collect();
    assert_eq!(names, IIE_COLUMNS[..names.len()]);
}

#[test]
fn a_row_has_a_value_for_every_column_including_the_env_summary() {
    use iie_framework::config::EnvConfig;
    let mut env = iie_framework::reference::PredatorPreyConfig::default()
        .build(0)
        .unwrap();
    let mut c = IieConfig::default();
    c.imagination.layers = 1;
    c.imagination.embed = 16;
    c.imagination.heads = 2;
    c.background_training = false;
    let mut runner = IieRunner::new(c, env.as_mut(), tch::Device::Cpu, 0).unwrap();
    let summary = env.state_summary_names().len();
    assert_eq!(runner.columns().len(), IIE_COLUMNS.len() + 2 * summary);
    let named: Vec<&str> = runner.named_row(0).iter().map(|(n, _)| *n).collect();
    assert_eq!(named, IIE_COLUMNS);
    assert_eq!(
        EpisodeSource::take_row(&mut runner, 0).len(),
        runner.columns().len()
    );
}
