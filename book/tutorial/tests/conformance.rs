// ANCHOR: conformance
use iie_book_tutorial::{Rendezvous, RendezvousConfig};
use iie_framework::prelude::*;

iie_framework::conformance_tests!(
    rendezvous,
    || -> Result<Box<dyn ResettableMultiAgentEnv>> {
        Ok(Box::new(Rendezvous::new(RendezvousConfig::default())?))
    }
);
// ANCHOR_END: conformance

#[test]
fn meeting_wins_and_ends() {
    let mut env = Rendezvous::new(RendezvousConfig {
        agents: 2,
        cells: 3,
        episode_limit: 5,
    })
    .unwrap();
    let decoded = env.encoder().decode(&[0.0, 1.0]).unwrap();
    env.reset_to(&decoded.target).unwrap();
    let r = env.step(&[2, 1]).unwrap();
    assert!(r.won && r.terminated && r.reward == 20.0);
    assert!(matches!(env.step(&[0, 0]), Err(Error::EpisodeFinished)));
}
