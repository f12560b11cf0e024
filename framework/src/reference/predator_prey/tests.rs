use super::*;

fn env() -> PredatorPrey {
    PredatorPrey::new(PredatorPreyConfig::default()).unwrap()
}

fn place(env: &mut PredatorPrey, preds: &[(i32, i32)], prey: &[(i32, i32)]) {
    let scale = (env.config.grid - 1) as f32;
    let mut values = Vec::new();
    for &(x, y) in preds.iter().chain(prey) {
        values.extend([x as f32 / scale, y as f32 / scale, 1.0]);
    }
    env.reset_to(&ResetTarget {
        timestep: 0,
        values,
    })
    .unwrap();
}

#[test]
fn two_adjacent_catchers_catch_and_retire() {
    let mut e = env();
    place(&mut e, &[(2, 3), (4, 3), (0, 0), (6, 6)], &[(3, 3), (0, 6)]);
    assert!(e.agent_avail(0)[CATCH] && e.agent_avail(1)[CATCH] && !e.agent_avail(2)[CATCH]);
    let r = e.step(&[CATCH, CATCH, 0, 0]).unwrap();
    assert_eq!(r.reward, 10.0);
    assert!(!e.agent_alive(0) && !e.agent_alive(1) && e.agent_alive(2));
    assert_eq!(e.agent_avail(0), &[true, false, false, false, false, false]);
    // two hunters remain for one prey: the episode goes on
    assert!(!r.terminated);
}

#[test]
fn a_lone_catcher_catches_nothing() {
    let mut e = env();
    place(&mut e, &[(2, 3), (5, 5), (0, 0), (6, 0)], &[(3, 3), (0, 6)]);
    let r = e.step(&[CATCH, 0, 0, 0]).unwrap();
    assert_eq!(r.reward, 0.0);
    assert!(e.agent_alive(0));
}

#[test]
fn moves_onto_prey_or_off_grid_are_masked_and_rejected() {
    let mut e = env();
    place(&mut e, &[(0, 0), (2, 3), (6, 6), (6, 0)], &[(3, 3), (0, 6)]);
    assert!(!e.agent_avail(0)[3] && !e.agent_avail(0)[2]); // left, down off-grid
    assert!(!e.agent_avail(1)[4]); // right onto prey
    assert!(matches!(
        e.step(&[3, 0, 0, 0]),
        Err(Error::IllegalAction {
            agent: 0,
            action: 3,
            ..
        })
    ));
}

#[test]
fn prey_flee_on_odd_steps() {
    let mut e = env();
    place(&mut e, &[(3, 1), (0, 0), (6, 0), (0, 2)], &[(3, 3), (6, 6)]);
    e.step(&[0, 0, 0, 0]).unwrap();
    let p = e.prey[0];
    assert_eq!(
        (p.x, p.y),
        (3, 4),
        "prey should step away from the predator below it"
    );
    e.step(&[0, 0, 0, 0]).unwrap();
    assert_eq!(
        (e.prey[0].x, e.prey[0].y),
        (3, 4),
        "prey rest on even steps"
    );
}

#[test]
fn state_summary_counts_prey_and_measures_the_hunt() {
    let mut e = env();
    // grid 7: one cell is 1/6 in the state
    place(&mut e, &[(0, 0), (6, 6), (2, 3), (4, 3)], &[(3, 0), (6, 2)]);
    assert_eq!(e.state_summary_names(), &["prey_left", "prey_distance"]);
    let s = e.state_summary(e.state());
    assert_eq!(s.get("prey_left"), Some(2.0));
    // each predator's nearest prey, in cells: 3 (prey 0), 4 (prey 1), sqrt(10) (prey 0),
    // sqrt(5) (prey 1)
    let want = (3.0 + 4.0 + 10f64.sqrt() + 5f64.sqrt()) / 4.0 / 6.0;
    let got = s.get("prey_distance").unwrap();
    assert!((got - want).abs() < 1e-6, "{got} vs {want}");

    // predators 2 and 3 retired and prey 1 caught: 3 and sqrt(45) cells to prey 0
    let mut state = e.state().to_vec();
    for i in [2, 3, 5] {
        state[3 * i + 2] = 0.0;
    }
    let s = e.state_summary(&state);
    assert_eq!(s.get("prey_left"), Some(1.0));
    let want = (3.0 + (9.0f64 + 36.0).sqrt()) / 2.0 / 6.0;
    let got = s.get("prey_distance").unwrap();
    assert!((got - want).abs() < 1e-6, "{got} vs {want}");

    // no prey left: the distance is not defined
    state[3 * 4 + 2] = 0.0;
    let s = e.state_summary(&state);
    assert_eq!(s.get("prey_left"), Some(0.0));
    assert_eq!(s.get("prey_distance"), None);
}

#[test]
fn state_summary_survives_imagined_states() {
    let e = env();
    let n = e.spec().state_dim;
    assert_eq!(e.state_summary(&[0.5; 5]).iter().count(), 0, "wrong length");
    let s = e.state_summary(&vec![f32::NAN; n]);
    assert_eq!(
        (s.get("prey_left"), s.get("prey_distance")),
        (Some(0.0), None)
    );
    // out-of-range coordinates are clamped to the grid: a predator at x = 5 stands at 1
    let mut state = vec![0.0; n];
    for i in 0..6 {
        state[3 * i + 2] = 1.0;
    }
    state[0] = 5.0;
    state[3] = f32::INFINITY; // predator 1 has no position: left out
    state[3 * 4] = 1.0; // prey 0 at (1, 0)
    state[3 * 5 + 2] = 0.0; // prey 1 caught
    let s = e.state_summary(&state);
    assert_eq!(s.get("prey_left"), Some(1.0));
    let got = s.get("prey_distance").unwrap();
    assert!((got - 2.0 / 3.0).abs() < 1e-6, "(0 + 1 + 1) / 3: {got}");
}

#[test]
fn bad_configs_name_the_field() {
    let err = PredatorPrey::new(PredatorPreyConfig {
        predators: 1,
        ..Default::default()
    })
    .unwrap_err();
    assert!(err.to_string().contains("`predators`"), "{err}");
}

#[test]
fn sizes_past_the_limits_are_refused_by_name() {
    let grid = PredatorPreyConfig {
        grid: 257,
        ..Default::default()
    };
    let predators = PredatorPreyConfig {
        predators: 65,
        ..Default::default()
    };
    let prey = PredatorPreyConfig {
        prey: 65,
        ..Default::default()
    };
    for (config, want) in [
        (grid, "`grid`: must be in 3..=256"),
        (predators, "at most 64"),
        (prey, "at most 64"),
    ] {
        let err = PredatorPrey::new(config).unwrap_err().to_string();
        assert!(err.contains(want), "{err}");
    }
    let largest = PredatorPreyConfig {
        grid: 256,
        ..Default::default()
    };
    assert!(PredatorPrey::new(largest).is_ok());
}
