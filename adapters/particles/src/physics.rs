//! The rapier2d side: movable discs (agents, prey), fixed discs (obstacles) and four walls,
//! stepped once per env step with MPE's timestep and damping.
//!
//! The env keeps the canonical state (positions and velocities as `f32` pairs); this module
//! writes it into rapier before each step and reads it back after. Rapier's contact solver is
//! history dependent (warm-start impulses, contact recycling, the order in which pairs were
//! found), so by default the world is rebuilt from the canonical state before every step in
//! which a contact is possible, and a step in which none is possible (every gap above
//! `SAFE_GAP`) is integrated in closed form, exactly what rapier does without contacts: the
//! next state is then a pure function of the current state and the actions, which is what
//! makes `reset_to` exact (and skips rapier's fixed per-step cost in free flight). On a step
//! where a contact is possible, the rebuilt world holds only the shapes that may touch (the
//! discs within `SAFE_GAP` of something they collide with, and what they are near); the other
//! discs are in free flight and move in closed form. That is the same step: rapier gives a body
//! with no contact pure integration whatever else the world holds, and rapier's cost grows with
//! the shapes in the world (its broad phase, islands and solver are built afresh each rebuild).
//! `PhysicsMode::Persistent` keeps one world and steps rapier every step (slower: see
//! `iie bench particles`), and is not exact once contacts happen.

use std::cell::RefCell;
use std::collections::HashMap;

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

/// MPE's timestep (s).
pub const DT: f32 = 0.1;
/// MPE's damping: velocity is multiplied by `1 - MPE_DAMPING` each step.
pub const MPE_DAMPING: f32 = 0.25;
/// Rapier's damping coefficient `c` with `1 / (1 + DT * c) = 1 - MPE_DAMPING`.
pub const RAPIER_DAMPING: f32 = (1.0 / (1.0 - MPE_DAMPING) - 1.0) / DT;
/// Wall thickness beyond the arena edge; thick enough that nothing tunnels through.
const WALL_HALF_THICKNESS: f32 = 1.0;
/// Above rapier's default prediction distance (0.02): rapier makes no contact for such gaps.
const SAFE_GAP: f32 = 0.03;

fn gap(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// How actions become motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// MPE's order: the step moves positions with the current velocity (rapier solves
    /// contacts and damps), then the action's `accel * dt` is added and the speed capped.
    /// Without contacts this is MPE's explicit integrator exactly (up to f32 rounding).
    #[default]
    Mpe,
    /// The action is a rapier force (scaled by `1 / (1 - damping)` so the velocity recursion
    /// matches MPE's); rapier's semi-implicit Euler moves positions with the new velocity, so
    /// trajectories lead MPE's by one step of acceleration. The speed cap applies after the step.
    Rapier,
}

/// Whether the rapier world is rebuilt from the canonical state before every step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PhysicsMode {
    /// Rapier steps every step in which a contact is possible, in a world rebuilt from the
    /// state; a contact-free step is pure integration, computed in closed form (with the `mpe`
    /// integrator; the `rapier` integrator steps rapier's world), and with the `mpe`
    /// integrator a contact step's world holds only the shapes that may touch. Transitions
    /// depend only on the state (exact `reset_to`).
    #[default]
    Rebuild,
    /// One world for the whole episode, stepped by rapier every step (slower than `Rebuild`
    /// here: `iie bench particles`). Contact warm-starting and pair order carry hidden state,
    /// so `reset_to` is only approximate once contacts happen.
    Persistent,
}

/// A movable disc.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub radius: f32,
    /// Speed cap applied after each step (MPE's `max_speed`).
    pub max_speed: f32,
    /// Whether it collides with other discs (walls always apply).
    pub collide: bool,
}

/// The shapes a rapier world holds: all of them, or those a contact step involves.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
struct Shapes {
    /// Left, right, bottom, top.
    walls: [bool; 4],
    obstacles: Vec<bool>,
    discs: Vec<bool>,
}

impl Shapes {
    fn all(n_discs: usize, n_obstacles: usize) -> Self {
        Self {
            walls: [true; 4],
            obstacles: vec![true; n_obstacles],
            discs: vec![true; n_discs],
        }
    }
}

/// Bodies and colliders as inserted (never stepped), with the handles of their discs.
type Template = (RigidBodySet, ColliderSet, Vec<(usize, RigidBodyHandle)>);

/// The most templates one thread keeps (spread n=3 meets a few dozen shape sets). The cache is
/// emptied when full, which changes no result.
const MAX_TEMPLATES: usize = 256;

/// What a template is built from, as bits: the scene (`Physics::key` up to `scene_len`), the
/// obstacles' positions and the shapes it holds.
type TemplateKey = Vec<u32>;

thread_local! {
    /// The world subset steps run in, one per thread. Each such step rebuilds it from a
    /// template, so nothing in it outlives the step, and sharing it across a thread's envs
    /// keeps rapier's workspaces warm in cache when a batch of envs steps on one thread.
    static SUBSET_WORLD: RefCell<PhysicsWorld> = RefCell::new(PhysicsWorld::new());
    /// Templates by what they are built from, shared by the thread's envs: a rebuild clones
    /// one, which costs less than inserting the shapes again, and a batch of envs of one
    /// scene keeps one set of them warm in cache.
    static TEMPLATES: RefCell<HashMap<TemplateKey, Template>> = RefCell::new(HashMap::new());
}

/// The rapier world and what is needed to rebuild it.
pub struct Physics {
    discs: Vec<Disc>,
    obstacle_radii: Vec<f32>,
    arena: f32,
    integrator: Integrator,
    mode: PhysicsMode,
    world: PhysicsWorld,
    /// (disc index, body) for every disc the world holds.
    handles: Vec<(usize, RigidBodyHandle)>,
    params: IntegrationParameters,
    stats: PhysicsStats,
    /// The key of the template a rebuild needs: the scene's bits (arena, integrator, the
    /// discs, the obstacles' radii) and after them, rewritten by each rebuild, the obstacles'
    /// positions and the shapes.
    key: TemplateKey,
    /// Where the scene's bits end in `key`.
    scene_len: usize,
    /// Every shape.
    all_shapes: Shapes,
    /// What the current contact step involves (reused to keep steps allocation-free).
    involved: Shapes,
    /// When set, contact steps rebuild every shape (the reference the subset world is tested
    /// against).
    full_worlds: bool,
}

/// How steps were computed since the env was built.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PhysicsStats {
    /// Steps rapier solved (a contact was possible, or the mode always uses rapier).
    pub rapier_steps: u64,
    /// Contact-free steps integrated in closed form.
    pub free_steps: u64,
}

impl std::fmt::Debug for Physics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Physics")
            .field("discs", &self.discs)
            .field("obstacle_radii", &self.obstacle_radii)
            .field("arena", &self.arena)
            .field("integrator", &self.integrator)
            .field("mode", &self.mode)
            .finish_non_exhaustive()
    }
}

/// A collider without friction or bounce, in group `membership`, touching `filter`.
fn frictionless(collider: ColliderBuilder, membership: Group, filter: Group) -> ColliderBuilder {
    collider
        .friction(0.0)
        .restitution(0.0)
        .collision_groups(InteractionGroups::new(
            membership,
            filter,
            InteractionTestMode::And,
        ))
}

const GROUP_DISC: Group = Group::GROUP_1;
const GROUP_GHOST: Group = Group::GROUP_2;
const GROUP_STATIC: Group = Group::GROUP_3;

impl Physics {
    pub fn new(
        discs: Vec<Disc>,
        obstacle_radii: Vec<f32>,
        arena: f32,
        integrator: Integrator,
        mode: PhysicsMode,
    ) -> Self {
        let mut params = IntegrationParameters {
            dt: DT,
            // Warm starting and contact recycling carry impulses and contact points from one
            // step to the next: hidden state that would break exact reset.
            warmstart_coefficient: 0.0,
            contact_recycling: false,
            ..IntegrationParameters::default()
        };
        // CCD is not needed at these speeds (at most 0.2 per step against discs of 0.05+).
        params.max_ccd_substeps = 0;
        let mut scene = vec![arena.to_bits(), integrator as u32];
        for d in &discs {
            scene.extend([d.radius.to_bits(), u32::from(d.collide)]);
        }
        scene.extend(obstacle_radii.iter().map(|r| r.to_bits()));
        Self {
            scene_len: scene.len(),
            key: scene,
            all_shapes: Shapes::all(discs.len(), obstacle_radii.len()),
            discs,
            obstacle_radii,
            arena,
            integrator,
            mode,
            world: PhysicsWorld::new(),
            handles: Vec::new(),
            params,
            stats: PhysicsStats::default(),
            involved: Shapes::default(),
            full_worlds: false,
        }
    }

    pub fn stats(&self) -> PhysicsStats {
        self.stats
    }

    pub fn discs(&self) -> &[Disc] {
        &self.discs
    }

    /// Whether a contact step hands rapier only the shapes that may touch (the default mode
    /// with MPE's integrator); the other modes step a world of every shape.
    fn subset_worlds(&self) -> bool {
        self.mode == PhysicsMode::Rebuild && self.integrator == Integrator::Mpe && !self.full_worlds
    }

    /// A fresh world of `shapes` holding the given state: their template's bodies and
    /// colliders, moved to `pos` and `vel`, with empty collision and island state.
    fn rebuild(
        &mut self,
        pos: &[[f32; 2]],
        vel: &[[f32; 2]],
        obstacles: &[[f32; 2]],
        shapes: &Shapes,
    ) {
        self.key.truncate(self.scene_len);
        self.key.extend(
            obstacles
                .iter()
                .flat_map(|p| [p[0].to_bits(), p[1].to_bits()]),
        );
        let flags = shapes
            .walls
            .iter()
            .chain(&shapes.obstacles)
            .chain(&shapes.discs);
        self.key.extend(flags.map(|&included| u32::from(included)));
        TEMPLATES.with_borrow_mut(|templates| {
            if !templates.contains_key(&self.key[..]) {
                if templates.len() >= MAX_TEMPLATES {
                    templates.clear();
                }
                templates.insert(self.key.clone(), self.template(obstacles, shapes));
            }
            let Some((bodies, colliders, handles)) = templates.get(&self.key[..]) else {
                return;
            };
            // Fresh collision and body state; the pipeline (workspaces only) is kept.
            let world = &mut self.world;
            world.gravity = Vector::ZERO;
            world.integration_parameters = self.params;
            world.islands = IslandManager::new();
            world.broad_phase = DefaultBroadPhase::default();
            world.narrow_phase = NarrowPhase::new();
            world.bodies = bodies.clone();
            world.colliders = colliders.clone();
            world.ccd_solver = CCDSolver::new();
            self.handles.clone_from(handles);
            for &(i, h) in &self.handles {
                let rb = &mut world.bodies[h];
                rb.set_translation(Vector::new(pos[i][0], pos[i][1]), true);
                rb.set_linvel(Vector::new(vel[i][0], vel[i][1]), true);
            }
        });
    }

    /// The template of `shapes`: walls, obstacles at `obstacles`, discs at rest at the origin.
    fn template(&self, obstacles: &[[f32; 2]], shapes: &Shapes) -> Template {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let a = self.arena;
        let t = WALL_HALF_THICKNESS;
        let walls = bodies.insert(RigidBodyBuilder::fixed());
        for ((x, y, hx, hy), _) in [
            (-a - t, 0.0, t, a + 2.0 * t),
            (a + t, 0.0, t, a + 2.0 * t),
            (0.0, -a - t, a + 2.0 * t, t),
            (0.0, a + t, a + 2.0 * t, t),
        ]
        .into_iter()
        .zip(shapes.walls)
        .filter(|&(_, included)| included)
        {
            let wall = ColliderBuilder::cuboid(hx, hy).translation(Vector::new(x, y));
            let wall = frictionless(wall, GROUP_STATIC, GROUP_DISC | GROUP_GHOST);
            colliders.insert_with_parent(wall, walls, &mut bodies);
        }
        for ((&r, p), _) in self
            .obstacle_radii
            .iter()
            .zip(obstacles)
            .zip(&shapes.obstacles)
            .filter(|(_, &included)| included)
        {
            let body =
                bodies.insert(RigidBodyBuilder::fixed().translation(Vector::new(p[0], p[1])));
            let ball = frictionless(ColliderBuilder::ball(r), GROUP_STATIC, GROUP_DISC);
            colliders.insert_with_parent(ball, body, &mut bodies);
        }
        let mut handles = Vec::new();
        for (i, disc) in self.discs.iter().enumerate() {
            if !shapes.discs[i] {
                continue;
            }
            let (membership, filter) = if disc.collide {
                (GROUP_DISC, GROUP_DISC | GROUP_STATIC)
            } else {
                (GROUP_GHOST, GROUP_STATIC)
            };
            let damping = match self.integrator {
                Integrator::Mpe | Integrator::Rapier => RAPIER_DAMPING,
            };
            let body = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .linear_damping(damping)
                    .lock_rotations()
                    .can_sleep(false)
                    .additional_mass(1.0),
            );
            let ball = frictionless(ColliderBuilder::ball(disc.radius), membership, filter);
            colliders.insert_with_parent(ball.density(0.0), body, &mut bodies);
            handles.push((i, body));
        }
        (bodies, colliders, handles)
    }

    /// Marks in `self.involved` the shapes a contact may involve this step: every pair of
    /// colliding shapes closer than `SAFE_GAP`, both sides. Rapier makes contacts only for gaps
    /// below its prediction distance at the start of a step, so the unmarked discs are in pure
    /// integration, whatever the world's history. Returns whether any shape is marked.
    fn mark_involved(&mut self, pos: &[[f32; 2]], obstacles: &[[f32; 2]]) -> bool {
        let a = self.arena;
        let marks = &mut self.involved;
        marks.walls = [false; 4];
        marks.obstacles.clear();
        marks.obstacles.resize(self.obstacle_radii.len(), false);
        marks.discs.clear();
        marks.discs.resize(self.discs.len(), false);
        let mut any = false;
        for (i, d) in self.discs.iter().enumerate() {
            let p = pos[i];
            // Gaps to the left, right, bottom and top walls' inner faces.
            let walls = [a + p[0], a - p[0], a + p[1], a - p[1]];
            for (near, wall_gap) in marks.walls.iter_mut().zip(walls) {
                if wall_gap - d.radius < SAFE_GAP {
                    (*near, marks.discs[i], any) = (true, true, true);
                }
            }
            for (k, (o, &r)) in obstacles.iter().zip(&self.obstacle_radii).enumerate() {
                if gap(p, *o) - d.radius - r < SAFE_GAP {
                    (marks.obstacles[k], marks.discs[i], any) = (true, true, true);
                }
            }
            if !d.collide {
                continue;
            }
            for (j, e) in self.discs.iter().enumerate().skip(i + 1) {
                if e.collide && gap(p, pos[j]) - d.radius - e.radius < SAFE_GAP {
                    (marks.discs[i], marks.discs[j], any) = (true, true, true);
                }
            }
        }
        any
    }

    /// Disc `i`'s contact-free step in closed form: what rapier computes without contacts
    /// (move with the current velocity, damp by 1 / (1 + dt c)), then the action's
    /// acceleration is added and the speed capped.
    fn fly(&self, i: usize, pos: &mut [[f32; 2]], vel: &mut [[f32; 2]], accel: &[[f32; 2]]) {
        let damp = 1.0 / (1.0 + DT * RAPIER_DAMPING);
        let mut v = Vector::new(vel[i][0], vel[i][1]);
        let p = Vector::new(pos[i][0], pos[i][1]) + v * DT;
        v = v * damp + Vector::new(accel[i][0], accel[i][1]) * DT;
        pos[i] = [p.x, p.y];
        vel[i] = self.capped(i, v);
    }

    /// Puts the world into a state (the start of an episode or a `reset_to`).
    pub fn load(&mut self, pos: &[[f32; 2]], vel: &[[f32; 2]], obstacles: &[[f32; 2]]) {
        // Subset worlds are built at each contact step; only the other modes step this one.
        if !self.subset_worlds() {
            let all = std::mem::take(&mut self.all_shapes);
            self.rebuild(pos, vel, obstacles, &all);
            self.all_shapes = all;
        }
    }

    /// One env step: `accel` per disc (MPE's `u * accel`, mass 1). Updates `pos` and `vel`.
    pub fn step(
        &mut self,
        pos: &mut [[f32; 2]],
        vel: &mut [[f32; 2]],
        accel: &[[f32; 2]],
        obstacles: &[[f32; 2]],
    ) {
        let rebuild = self.mode == PhysicsMode::Rebuild;
        let free = rebuild && !self.mark_involved(pos, obstacles);
        if free && self.integrator == Integrator::Mpe {
            for i in 0..pos.len() {
                self.fly(i, pos, vel, accel);
            }
            self.stats.free_steps += 1;
            return;
        }
        self.stats.rapier_steps += 1;
        let subset = self.subset_worlds();
        if subset {
            SUBSET_WORLD.with_borrow_mut(|world| std::mem::swap(world, &mut self.world));
        }
        if rebuild && !free {
            let field = if subset {
                &mut self.involved
            } else {
                &mut self.all_shapes
            };
            let shapes = std::mem::take(field);
            self.rebuild(pos, vel, obstacles, &shapes);
            if subset {
                self.involved = shapes;
            } else {
                self.all_shapes = shapes;
            }
        } else {
            for &(i, h) in &self.handles {
                let rb = &mut self.world.bodies[h];
                rb.set_translation(Vector::new(pos[i][0], pos[i][1]), true);
                rb.set_linvel(Vector::new(vel[i][0], vel[i][1]), true);
            }
        }
        if self.integrator == Integrator::Rapier {
            let scale = 1.0 / (1.0 - MPE_DAMPING);
            for &(i, h) in &self.handles {
                let rb = &mut self.world.bodies[h];
                rb.reset_forces(false);
                rb.add_force(Vector::new(accel[i][0], accel[i][1]) * scale, true);
            }
        }
        self.world.step();
        for &(i, h) in &self.handles {
            let rb = &self.world.bodies[h];
            let t = rb.translation();
            let mut v = rb.linvel();
            if self.integrator == Integrator::Mpe {
                v += Vector::new(accel[i][0], accel[i][1]) * DT;
            }
            pos[i] = [t.x, t.y];
            vel[i] = self.capped(i, v);
        }
        if subset {
            SUBSET_WORLD.with_borrow_mut(|world| std::mem::swap(world, &mut self.world));
            for i in 0..pos.len() {
                if !self.involved.discs[i] {
                    self.fly(i, pos, vel, accel);
                }
            }
        }
    }

    fn capped(&self, disc: usize, mut v: Vector) -> [f32; 2] {
        let speed = v.length();
        let cap = self.discs[disc].max_speed;
        if speed > cap {
            v *= cap / speed;
        }
        [v.x, v.y]
    }
}

#[cfg(test)]
#[path = "physics_tests.rs"]
mod tests;
