//! The subset world against the full one: a contact step that hands rapier only the shapes that
//! may touch gives the same next state as one that rebuilds every shape.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::*;

fn physics(full_worlds: bool) -> Physics {
    let mut discs = vec![
        Disc {
            radius: 0.15,
            max_speed: 1.3,
            collide: true,
        };
        6
    ];
    // A ghost (collides with walls only) and a small fast disc.
    discs[4].collide = false;
    discs[5].radius = 0.05;
    let mut p = Physics::new(
        discs,
        vec![0.1, 0.2],
        1.0,
        Integrator::Mpe,
        PhysicsMode::Rebuild,
    );
    p.full_worlds = full_worlds;
    p
}

#[test]
fn a_contact_step_in_the_subset_world_matches_the_full_world() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let (mut subset, mut full) = (physics(false), physics(true));
    let n = subset.discs().len();
    let (mut partial, mut contact) = (0, 0);
    for trial in 0..400 {
        // Crowd the discs into a corner box of random size, so some touch walls, obstacles
        // or each other and some fly free.
        let spread = rng.random_range(0.4..1.8);
        let mut draw = |scale: f32| {
            [
                rng.random_range(-1.0..1.0) * scale,
                rng.random_range(-1.0..1.0) * scale,
            ]
        };
        let pos: Vec<[f32; 2]> = (0..n)
            .map(|_| {
                let [x, y] = draw(spread / 2.0);
                [
                    (x + 0.95 - spread / 2.0).clamp(-0.84, 0.84),
                    y.clamp(-0.84, 0.84),
                ]
            })
            .collect();
        let vel: Vec<[f32; 2]> = (0..n).map(|_| draw(1.0)).collect();
        let accel: Vec<[f32; 2]> = (0..n).map(|_| draw(5.0)).collect();
        let obstacles = [draw(0.8), draw(0.8)];
        let (mut ps, mut vs) = (pos.clone(), vel.clone());
        let (mut pf, mut vf) = (pos.clone(), vel.clone());
        subset.load(&pos, &vel, &obstacles);
        full.load(&pos, &vel, &obstacles);
        subset.step(&mut ps, &mut vs, &accel, &obstacles);
        full.step(&mut pf, &mut vf, &accel, &obstacles);
        let marked = subset.involved.discs.iter().filter(|&&m| m).count();
        if marked > 0 {
            contact += 1;
        }
        if marked > 0 && marked < n {
            partial += 1;
        }
        for i in 0..n {
            for k in 0..2 {
                let (dp, dv) = ((ps[i][k] - pf[i][k]).abs(), (vs[i][k] - vf[i][k]).abs());
                assert!(
                    dp <= 1e-6 && dv <= 1e-6,
                    "trial {trial}, disc {i} (marked {}): pos {:?} vs {:?}, vel {:?} vs {:?}",
                    subset.involved.discs[i],
                    ps[i],
                    pf[i],
                    vs[i],
                    vf[i]
                );
            }
        }
    }
    // The comparison means something only if contact steps left some discs out.
    assert!(
        partial >= 100,
        "{partial} of {contact} contact steps were partial"
    );
}
