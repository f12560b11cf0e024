//! Pictures of a battle: one SVG per step (units as circles by team and type, hp and shield
//! bars, this step's attacks and heals, dead units faded) and a self-contained HTML replay.

use std::fmt::Write;

use iie_framework::env::ResettableMultiAgentEnv;
use iie_framework::replay_html::html_player;
use iie_framework::runner::Policy;

use crate::config::CombatConfig;
use crate::env::CombatEnv;
use crate::error::CombatError;
use crate::terrain::Cell;
use crate::units::UnitKind;

const PX: f32 = 20.0;

fn letter(kind: UnitKind) -> &'static str {
    match kind {
        UnitKind::Marine => "m",
        UnitKind::Marauder => "M",
        UnitKind::Medivac => "+",
        UnitKind::Stalker => "s",
        UnitKind::Zealot => "z",
        UnitKind::Colossus => "C",
        UnitKind::Zergling => "g",
        UnitKind::Baneling => "b",
        UnitKind::Hydralisk => "h",
        UnitKind::SpineCrawler => "S",
    }
}

/// The env's current frame.
pub fn svg(env: &CombatEnv) -> String {
    let w = env.world();
    let (mw, mh) = (w.terrain.width, w.terrain.height);
    let (pw, ph) = (mw * PX, mh * PX);
    let sy = |y: f32| ph - y * PX;
    let mut s = String::with_capacity(8192);
    let _ = write!(
        s,
        "<svg xmlns='http://www.w3.org/2000/svg' width='{pw}' height='{ph}' viewBox='0 0 {pw} {ph}'>\
         <rect width='{pw}' height='{ph}' fill='#eef0e6'/>"
    );
    let (cw, ch) = w.terrain.cell_size();
    for (col, row, cell) in w.terrain.features() {
        let fill = if cell == Cell::Cliff {
            "#b9a27a"
        } else {
            "#5a5a5a"
        };
        let _ = write!(
            s,
            "<rect x='{}' y='{}' width='{}' height='{}' fill='{fill}'/>",
            col as f32 * cw * PX,
            sy((row + 1) as f32 * ch),
            cw * PX,
            ch * PX
        );
    }
    for &(from, to, heal) in &w.strikes {
        let (a, b) = (&w.units[from as usize], &w.units[to as usize]);
        let colour = if heal {
            "#2ecc71"
        } else if a.enemy {
            "#c0392b"
        } else {
            "#2f6fdf"
        };
        let _ = write!(
            s,
            "<line x1='{}' y1='{}' x2='{}' y2='{}' stroke='{colour}' stroke-width='1.5' stroke-opacity='0.7'/>",
            a.x * PX,
            sy(a.y),
            b.x * PX,
            sy(b.y)
        );
    }
    for u in &w.units {
        let st = u.stats();
        let (cx, cy, r) = (u.x * PX, sy(u.y), st.radius * PX);
        let fill = if u.enemy { "#d9432f" } else { "#2f6fdf" };
        let opacity = if u.alive { 0.9 } else { 0.15 };
        let _ = write!(
            s,
            "<circle cx='{cx}' cy='{cy}' r='{r}' fill='{fill}' fill-opacity='{opacity}' stroke='#222' stroke-opacity='{opacity}'/>\
             <text x='{cx}' y='{}' font-size='{}' text-anchor='middle' fill='#fff' fill-opacity='{opacity}'>{}</text>",
            cy + r * 0.4,
            (r * 1.2).max(8.0),
            letter(u.kind)
        );
        if !u.alive {
            continue;
        }
        let bar = |s: &mut String, y: f32, frac: f32, colour: &str| {
            let _ = write!(
                s,
                "<rect x='{}' y='{y}' width='{}' height='3' fill='#333'/><rect x='{}' y='{y}' width='{}' height='3' fill='{colour}'/>",
                cx - r,
                2.0 * r,
                cx - r,
                2.0 * r * frac.clamp(0.0, 1.0)
            );
        };
        bar(&mut s, cy - r - 5.0, u.hp / st.hp, "#27ae60");
        if st.shield > 0.0 {
            bar(&mut s, cy - r - 9.0, u.shield / st.shield, "#3fa9f5");
        }
    }
    let _ = write!(
        s,
        "<text x='6' y='16' font-size='14' fill='#222'>{} step {}</text></svg>",
        env.spec().name,
        env.timestep()
    );
    s
}

/// Plays one episode of `config` with `policy` from `seed` and returns an HTML page that
/// replays it (open it in any browser).
pub fn replay_html(
    config: &CombatConfig,
    policy: &mut dyn Policy,
    seed: u64,
) -> Result<String, CombatError> {
    let mut env = config.build_env()?;
    env.reset(seed)?;
    policy.begin_episode(env.spec().n_agents);
    let mut frames = vec![svg(&env)];
    let mut captions = vec![String::from("start")];
    let mut actions = vec![0; env.spec().n_agents];
    let mut total = 0.0;
    loop {
        policy.act(env.obs(), env.avail_actions(), false, &mut actions);
        let r = env.step(&actions)?;
        total += r.reward;
        frames.push(svg(&env));
        let dead = |k| r.metrics.get(k).unwrap_or(0.0);
        let mut caption = format!(
            "return {total:.2}, dead allies {}, dead enemies {}",
            dead("dead_allies"),
            dead("dead_enemies")
        );
        if r.done() {
            caption.push_str(if r.won { "  WON" } else { "  lost" });
            captions.push(caption);
            break;
        }
        captions.push(caption);
    }
    Ok(html_player(
        &format!("combat/{} seed {seed}", config.map),
        &frames,
        &captions,
    ))
}
