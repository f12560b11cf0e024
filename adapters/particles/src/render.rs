//! A small SVG of the arena: agents blue, prey green, landmarks grey, obstacles dark, the goal
//! landmark ringed.

use crate::roster::Roster;
use crate::state::WorldState;

const PX: f32 = 120.0;

pub fn svg(roster: &Roster, w: &WorldState, arena: f32) -> String {
    let size = 2.0 * arena * PX;
    let x = |v: f32| (v + arena) * PX;
    let y = |v: f32| (arena - v) * PX;
    let mut out = format!(
        "<svg xmlns='http://www.w3.org/2000/svg' width='{size}' height='{size}'><rect width='{size}' height='{size}' fill='#f4f1ea' stroke='#333'/>"
    );
    for (j, l) in w.landmarks.iter().enumerate() {
        let fill = if roster.obstacles { "#444" } else { "#999" };
        let stroke = if w.goals.contains(&j) {
            " stroke='#c0392b' stroke-width='3'"
        } else {
            ""
        };
        out.push_str(&format!(
            "<circle cx='{:.1}' cy='{:.1}' r='{:.1}' fill='{fill}'{stroke}/>",
            x(l[0]),
            y(l[1]),
            roster.landmark_radius * PX
        ));
    }
    for (d, p) in w.pos.iter().enumerate() {
        let fill = if roster.prey_discs.contains(&d) {
            "#27ae60"
        } else {
            "#3867d6"
        };
        out.push_str(&format!(
            "<circle cx='{:.1}' cy='{:.1}' r='{:.1}' fill='{fill}' fill-opacity='0.8'/>",
            x(p[0]),
            y(p[1]),
            roster.discs[d].radius * PX
        ));
    }
    out.push_str("</svg>");
    out
}
