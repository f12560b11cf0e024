//! Observation items from the description's `observe` lists.

use mujoco_rs::prelude::{MjModel, MjtJoint, MjtObjBase};

use crate::Data;

/// A point in the world: a body's frame origin or a site.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Point {
    Body(usize),
    Site(usize),
}

impl Point {
    /// `body:<name>` or `site:<name>`.
    pub fn parse(model: &MjModel, text: &str) -> Result<Self, String> {
        let (kind, name) = text
            .split_once(':')
            .ok_or_else(|| format!("`{text}`: write body:<name> or site:<name>"))?;
        match kind {
            "body" => model
                .name_to_id(MjtObjBase::mjOBJ_BODY, name)
                .map(Self::Body)
                .ok_or_else(|| format!("`{text}`: no body named `{name}`")),
            "site" => model
                .name_to_id(MjtObjBase::mjOBJ_SITE, name)
                .map(Self::Site)
                .ok_or_else(|| format!("`{text}`: no site named `{name}`")),
            _ => Err(format!("`{text}`: `{kind}` is not body or site")),
        }
    }

    pub fn position(&self, data: &Data) -> [f64; 3] {
        match *self {
            Self::Body(b) => data.xpos()[b],
            Self::Site(s) => data.site_xpos()[s],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObsItem {
    /// `qpos:<joint>`: the joint's qpos entries (7 for a free joint).
    Qpos { adr: usize, len: usize },
    /// `qvel:<joint>`: the joint's velocities.
    Qvel { adr: usize, len: usize },
    /// `pos:body:<n>` / `pos:site:<n>`: world xyz.
    Pos(Point),
    /// `rel:body:<n>` / `rel:site:<n>`: xyz minus the agent's anchor body.
    Rel(Point),
}

impl ObsItem {
    pub fn parse(model: &MjModel, text: &str) -> Result<Self, String> {
        let (kind, rest) = text.split_once(':').ok_or_else(|| {
            format!("`{text}`: items are qpos:<joint>, qvel:<joint>, pos:body|site:<name>, rel:body|site:<name>")
        })?;
        let joint = || {
            let j = model
                .name_to_id(MjtObjBase::mjOBJ_JOINT, rest)
                .ok_or_else(|| format!("`{text}`: no joint named `{rest}`"))?;
            let (nq, nv) = match model.jnt_type()[j] {
                MjtJoint::mjJNT_FREE => (7, 6),
                MjtJoint::mjJNT_BALL => (4, 3),
                _ => (1, 1),
            };
            Ok::<_, String>((
                model.jnt_qposadr()[j] as usize,
                model.jnt_dofadr()[j] as usize,
                nq,
                nv,
            ))
        };
        match kind {
            "qpos" => joint().map(|(adr, _, len, _)| Self::Qpos { adr, len }),
            "qvel" => joint().map(|(_, adr, _, len)| Self::Qvel { adr, len }),
            "pos" => Point::parse(model, rest).map(Self::Pos),
            "rel" => Point::parse(model, rest).map(Self::Rel),
            _ => Err(format!(
                "`{text}`: `{kind}` is not one of qpos, qvel, pos, rel"
            )),
        }
    }

    /// Number of values this item writes.
    pub fn width(&self) -> usize {
        match *self {
            Self::Qpos { len, .. } | Self::Qvel { len, .. } => len,
            Self::Pos(_) | Self::Rel(_) => 3,
        }
    }

    /// Appends this item's values; `anchor` is the agent's anchor position.
    pub fn write(&self, data: &Data, anchor: [f64; 3], out: &mut [f32]) {
        match *self {
            Self::Qpos { adr, len } => {
                for (o, v) in out.iter_mut().zip(&data.qpos()[adr..adr + len]) {
                    *o = *v as f32;
                }
            }
            Self::Qvel { adr, len } => {
                for (o, v) in out.iter_mut().zip(&data.qvel()[adr..adr + len]) {
                    *o = *v as f32;
                }
            }
            Self::Pos(p) => {
                for (o, v) in out.iter_mut().zip(p.position(data)) {
                    *o = v as f32;
                }
            }
            Self::Rel(p) => {
                for ((o, v), a) in out.iter_mut().zip(p.position(data)).zip(anchor) {
                    *o = (v - a) as f32;
                }
            }
        }
    }
}
