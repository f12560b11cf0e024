//! A flat SVG drawing of the scene (for the HTML episode player): every geom and site projected
//! onto the xy plane (`view = "top"`) or the xz plane (`"side"`), from the description's
//! `[render]` table.

use std::fmt::Write;

use mujoco_rs::prelude::MjtGeomBase as G;
use serde::{Deserialize, Serialize};

use crate::observe::Point;
use crate::Data;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum View {
    Top,
    Side,
}

/// `[render]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderDescription {
    pub view: View,
    /// World point at the picture's centre (x, y for top; x, z for side).
    pub center: [f64; 2],
    /// Metres shown across and down.
    pub width: f64,
    pub height: f64,
    /// Keep this point (`body:<n>` / `site:<n>`) horizontally centred (a running cheetah).
    pub follow: Option<String>,
}

impl Default for RenderDescription {
    fn default() -> Self {
        Self {
            view: View::Top,
            center: [0.0, 0.0],
            width: 4.0,
            height: 4.0,
            follow: None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Renderer {
    d: RenderDescription,
    follow: Option<Point>,
}

const PIXELS_WIDE: f64 = 480.0;

impl Renderer {
    pub fn new(model: &mujoco_rs::prelude::MjModel, d: &RenderDescription) -> Result<Self, String> {
        if !(d.width > 0.0 && d.height > 0.0) {
            return Err("width and height must be positive".into());
        }
        let follow = d
            .follow
            .as_deref()
            .map(|p| Point::parse(model, p))
            .transpose()?;
        Ok(Self {
            d: d.clone(),
            follow,
        })
    }

    pub fn svg(&self, data: &Data) -> String {
        let model = data.model();
        let scale = PIXELS_WIDE / self.d.width;
        let (w, h) = (PIXELS_WIDE, self.d.height * scale);
        let vertical = if self.d.view == View::Top { 1 } else { 2 };
        let mut center = self.d.center;
        if let Some(p) = self.follow {
            center[0] = p.position(data)[0];
        }
        let px = |p: [f64; 3]| {
            (
                w / 2.0 + (p[0] - center[0]) * scale,
                h / 2.0 - (p[vertical] - center[1]) * scale,
            )
        };
        let mut svg = format!(
            "<svg xmlns='http://www.w3.org/2000/svg' width='{w:.0}' height='{h:.0}'><rect width='{w:.0}' height='{h:.0}' fill='#f4f1ea'/>"
        );
        let shapes = model
            .geom_type()
            .iter()
            .zip(model.geom_size())
            .zip(model.geom_rgba())
            .zip(data.geom_xpos().iter().zip(data.geom_xmat()))
            .chain(
                model
                    .site_type()
                    .iter()
                    .zip(model.site_size())
                    .zip(model.site_rgba())
                    .zip(data.site_xpos().iter().zip(data.site_xmat())),
            );
        for (((&kind, size), rgba), (pos, mat)) in shapes {
            let fill = format!(
                "fill='rgb({:.0},{:.0},{:.0})' fill-opacity='{:.2}'",
                rgba[0] * 255.0,
                rgba[1] * 255.0,
                rgba[2] * 255.0,
                rgba[3]
            );
            // Columns of the row-major rotation matrix are the geom's axes in the world.
            let axis = |k: usize| [mat[k], mat[3 + k], mat[6 + k]];
            let along = |k: usize, s: f64| {
                let a = axis(k);
                [pos[0] + a[0] * s, pos[1] + a[1] * s, pos[2] + a[2] * s]
            };
            let (cx, cy) = px(*pos);
            match kind {
                G::mjGEOM_PLANE if self.d.view == View::Side => {
                    let _ = write!(
                        svg,
                        "<line x1='0' y1='{cy:.1}' x2='{w:.0}' y2='{cy:.1}' stroke='#777' stroke-width='2'/>"
                    );
                }
                G::mjGEOM_SPHERE | G::mjGEOM_ELLIPSOID => {
                    circle(&mut svg, cx, cy, size[0] * scale, &fill)
                }
                G::mjGEOM_CAPSULE | G::mjGEOM_CYLINDER => {
                    let (x1, y1) = px(along(2, size[1]));
                    let (x2, y2) = px(along(2, -size[1]));
                    if (x1 - x2).hypot(y1 - y2) < 1.0 {
                        // seen along its axis (a cylinder from above): a disc
                        circle(&mut svg, cx, cy, size[0] * scale, &fill);
                        continue;
                    }
                    let cap = if kind == G::mjGEOM_CAPSULE {
                        "round"
                    } else {
                        "butt"
                    };
                    let stroke = fill.replace("fill", "stroke");
                    let _ = write!(
                        svg,
                        "<line x1='{x1:.1}' y1='{y1:.1}' x2='{x2:.1}' y2='{y2:.1}' stroke-width='{:.1}' stroke-linecap='{cap}' {stroke}/>",
                        (2.0 * size[0] * scale).max(1.0)
                    );
                }
                G::mjGEOM_BOX => {
                    let mut corners = Vec::with_capacity(8);
                    for corner in 0..8 {
                        let sign = |bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
                        let mut p = *pos;
                        for k in 0..3 {
                            let a = axis(k);
                            for (pi, ai) in p.iter_mut().zip(a) {
                                *pi += ai * size[k] * sign(k);
                            }
                        }
                        corners.push(px(p));
                    }
                    let points: Vec<String> = convex_hull(corners)
                        .iter()
                        .map(|(x, y)| format!("{x:.1},{y:.1}"))
                        .collect();
                    let _ = write!(svg, "<polygon points='{}' {fill}/>", points.join(" "));
                }
                _ => {}
            }
        }
        svg.push_str("</svg>");
        svg
    }
}

fn circle(svg: &mut String, cx: f64, cy: f64, r: f64, fill: &str) {
    let _ = write!(svg, "<circle cx='{cx:.1}' cy='{cy:.1}' r='{r:.1}' {fill}/>");
}

/// Andrew's monotone chain; a handful of points.
fn convex_hull(mut points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<(f64, f64)> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &(f64, f64)>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_an_inner_point_is_the_square() {
        let hull = convex_hull(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (0.5, 0.5),
            (1.0, 1.0),
            (0.0, 1.0),
        ]);
        assert_eq!(hull.len(), 4);
        assert!(!hull.contains(&(0.5, 0.5)));
    }
}
