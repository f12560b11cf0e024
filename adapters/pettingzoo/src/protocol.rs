//! The wire format shared with `python/iie_worker.py`: `<u32 length><u8 tag><body>`, length
//! counting tag and body, little-endian. See the worker's docstring for the requests.

use crate::error::PettingZooError;

/// Replies larger than this are garbage, not data.
pub const MAX_FRAME: usize = 64 << 20;

pub mod tag {
    pub const INIT: u8 = b'I';
    pub const RESET: u8 = b'R';
    pub const STEP: u8 = b'S';
    pub const RESET_TO: u8 = b'T';
    pub const PING: u8 = b'P';
    pub const CPU: u8 = b'C';
    pub const API_TEST: u8 = b'A';
    pub const BENCH: u8 = b'B';
    pub const QUIT: u8 = b'Q';
    pub const JSON: u8 = b'J';
    pub const OBS: u8 = b'O';
    pub const ERROR: u8 = b'E';
}

/// Starts a request frame in `out` (cleared); finish it with [`finish`].
pub fn begin(out: &mut Vec<u8>, tag: u8) {
    out.clear();
    out.extend_from_slice(&[0, 0, 0, 0, tag]);
}

/// Writes the length prefix once the body is in place.
pub fn finish(out: &mut [u8]) {
    let len = u32::try_from(out.len() - 4).expect("request frames are far below 4 GiB");
    out[..4].copy_from_slice(&len.to_le_bytes());
}

/// Validates a reply's length prefix.
pub fn frame_len(header: [u8; 4], op: &'static str) -> Result<usize, PettingZooError> {
    let len = u32::from_le_bytes(header) as usize;
    if len == 0 || len > MAX_FRAME {
        return Err(PettingZooError::Protocol {
            op,
            reason: format!(
                "frame length {len} (bytes {header:02x?}) is outside 1..={MAX_FRAME}; the worker's stdout is not speaking the protocol"
            ),
        });
    }
    Ok(len)
}

/// One step's outcome as the worker reports it, before the views.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsHeader {
    pub terminated: bool,
    pub truncated: bool,
    pub won: bool,
    pub reward: f32,
    pub timestep: usize,
}

/// Sizes of an `O` frame's arrays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsLayout {
    pub n_agents: usize,
    pub obs_dim: usize,
    pub state_dim: usize,
    pub n_actions: usize,
}

const OBS_HEADER: usize = 12;

impl ObsLayout {
    pub fn body_len(&self) -> usize {
        OBS_HEADER
            + 4 * (self.n_agents * self.obs_dim + self.state_dim)
            + self.n_agents
            + self.n_agents * self.n_actions
    }

    /// Decodes an `O` body into the env's views.
    pub fn decode(
        &self,
        body: &[u8],
        obs: &mut [f32],
        state: &mut [f32],
        alive: &mut [bool],
        avail: &mut [bool],
        op: &'static str,
    ) -> Result<ObsHeader, PettingZooError> {
        if body.len() != self.body_len() {
            return Err(PettingZooError::Protocol {
                op,
                reason: format!(
                    "observation frame of {} bytes, the spec needs {}",
                    body.len(),
                    self.body_len()
                ),
            });
        }
        let flags = body[0];
        if flags & !0b111 != 0 {
            return Err(PettingZooError::Protocol {
                op,
                reason: format!("unknown flag bits {flags:#010b}"),
            });
        }
        let word = |i: usize| [body[i], body[i + 1], body[i + 2], body[i + 3]];
        let header = ObsHeader {
            terminated: flags & 1 != 0,
            truncated: flags & 2 != 0,
            won: flags & 4 != 0,
            reward: f32::from_le_bytes(word(4)),
            timestep: u32::from_le_bytes(word(8)) as usize,
        };
        let mut at = OBS_HEADER;
        for dst in [obs, state] {
            let len = dst.len();
            let bytes = &body[at..at + 4 * len];
            for (v, b) in dst.iter_mut().zip(bytes.chunks_exact(4)) {
                *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            }
            at += bytes.len();
        }
        for dst in [alive, avail] {
            let len = dst.len();
            for (v, &b) in dst.iter_mut().zip(&body[at..at + len]) {
                *v = b != 0;
            }
            at += len;
        }
        Ok(header)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn request_frames_carry_their_length_and_tag() {
        let mut out = vec![9; 3];
        begin(&mut out, tag::STEP);
        out.extend_from_slice(&7u32.to_le_bytes());
        finish(&mut out);
        assert_eq!(out, [5, 0, 0, 0, b'S', 7, 0, 0, 0]);
    }

    #[test]
    fn absurd_lengths_are_protocol_errors() {
        assert!(frame_len([0; 4], "step").is_err());
        let err = frame_len(*b"Trac", "step").unwrap_err();
        assert!(
            err.to_string().contains("not speaking the protocol"),
            "{err}"
        );
        assert_eq!(frame_len([3, 0, 0, 0], "step").unwrap(), 3);
    }

    #[test]
    fn obs_frames_decode_and_wrong_sizes_are_rejected() {
        let layout = ObsLayout {
            n_agents: 2,
            obs_dim: 1,
            state_dim: 1,
            n_actions: 2,
        };
        let mut body = vec![0b011, 0, 0, 0];
        body.extend_from_slice(&(-1.5f32).to_le_bytes());
        body.extend_from_slice(&4u32.to_le_bytes());
        for v in [1.0f32, 2.0, 3.0] {
            body.extend_from_slice(&v.to_le_bytes());
        }
        body.extend_from_slice(&[1, 0, 1, 1, 1, 0]);
        let (mut obs, mut state) = (vec![0.0; 2], vec![0.0; 1]);
        let (mut alive, mut avail) = (vec![false; 2], vec![false; 4]);
        let h = layout
            .decode(&body, &mut obs, &mut state, &mut alive, &mut avail, "step")
            .unwrap();
        assert!(h.terminated && h.truncated && !h.won);
        assert_eq!((h.reward, h.timestep), (-1.5, 4));
        assert_eq!((obs, state), (vec![1.0, 2.0], vec![3.0]));
        assert_eq!(alive, [true, false]);
        assert_eq!(avail, [true, true, true, false]);
        let short = &body[..body.len() - 1];
        let mut a = vec![false; 4];
        assert!(layout
            .decode(
                short,
                &mut [0.0; 2],
                &mut [0.0],
                &mut [false; 2],
                &mut a,
                "step"
            )
            .is_err());
    }
}
