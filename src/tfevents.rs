//! TensorBoard event files written directly: TFRecord framing (length, masked CRC32C, data,
//! masked CRC32C) around a hand-encoded `Event { wall_time, step, summary { value { tag,
//! simple_value } } }` protobuf. No crate needed, nothing but scalars.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

/// CRC-32C (Castagnoli), bitwise-reflected, table driven.
pub fn crc32c(data: &[u8]) -> u32 {
    const fn table() -> [u32; 256] {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    (c >> 1) ^ 0x82F6_3B78
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    }
    static TABLE: [u32; 256] = table();
    let mut crc = !0u32;
    for &b in data {
        crc = TABLE[((crc ^ u32::from(b)) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

fn masked_crc(data: &[u8]) -> u32 {
    let c = crc32c(data);
    (c.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

fn varint(mut v: u64, out: &mut Vec<u8>) {
    while v >= 0x80 {
        out.push((v as u8) | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

fn bytes_field(field: u32, data: &[u8], out: &mut Vec<u8>) {
    varint(u64::from(field << 3 | 2), out);
    varint(data.len() as u64, out);
    out.extend_from_slice(data);
}

/// An encoded `Event`; `scalars` become one `Summary.Value` each.
pub fn encode_event(
    wall_time: f64,
    step: i64,
    file_version: Option<&str>,
    scalars: &[(&str, f32)],
) -> Vec<u8> {
    let mut ev = Vec::new();
    ev.push(1 << 3 | 1); // wall_time: double
    ev.extend_from_slice(&wall_time.to_le_bytes());
    varint(2 << 3, &mut ev); // step: int64
    varint(step as u64, &mut ev);
    if let Some(v) = file_version {
        bytes_field(3, v.as_bytes(), &mut ev);
    }
    if !scalars.is_empty() {
        let mut summary = Vec::new();
        for (tag, value) in scalars {
            let mut val = Vec::new();
            bytes_field(1, tag.as_bytes(), &mut val);
            val.push(2 << 3 | 5); // simple_value: float
            val.extend_from_slice(&value.to_le_bytes());
            bytes_field(1, &val, &mut summary);
        }
        bytes_field(5, &summary, &mut ev);
    }
    ev
}

/// An `Event { wall_time, step, session_log { status: START } }`: TensorBoard drops every
/// event of earlier files at or after `step` when it reads one, which is how a resumed run's
/// curve replaces the steps logged after its checkpoint instead of doubling them.
pub fn encode_session_start(wall_time: f64, step: i64) -> Vec<u8> {
    let mut ev = encode_event(wall_time, step, None, &[]);
    bytes_field(6, &[1 << 3, 1], &mut ev); // session_log (field 6) { status (1): START (1) }
    ev
}

/// One TFRecord: `u64 len | u32 masked_crc(len) | data | u32 masked_crc(data)`.
pub fn record(data: &[u8]) -> Vec<u8> {
    let len = (data.len() as u64).to_le_bytes();
    let mut out = Vec::with_capacity(data.len() + 16);
    out.extend_from_slice(&len);
    out.extend_from_slice(&masked_crc(&len).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
    out
}

#[derive(Debug)]
pub struct EventWriter {
    out: BufWriter<File>,
}

impl EventWriter {
    /// Creates `events.out.tfevents.<secs>.iie` in `dir`.
    pub fn create(dir: &Path) -> std::io::Result<Self> {
        let now = wall_time();
        let path = dir.join(format!(
            "events.out.tfevents.{}.iie.{}",
            now as u64,
            std::process::id()
        ));
        let mut w = Self {
            out: BufWriter::new(File::create(path)?),
        };
        w.out
            .write_all(&record(&encode_event(now, 0, Some("brain.Event:2"), &[])))?;
        Ok(w)
    }

    /// Marks a restart at `step` (see [`encode_session_start`]).
    pub fn session_start(&mut self, step: i64) -> std::io::Result<()> {
        self.out
            .write_all(&record(&encode_session_start(wall_time(), step)))?;
        self.out.flush()
    }

    pub fn scalars(&mut self, step: i64, scalars: &[(&str, f32)]) -> std::io::Result<()> {
        self.out
            .write_all(&record(&encode_event(wall_time(), step, None, scalars)))?;
        self.out.flush()
    }
}

fn wall_time() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn record_framing_and_event_encoding() {
        let ev = encode_event(1.5, 300, None, &[("loss", 0.25)]);
        // wall_time tag + 8 bytes, step tag + varint(300) = 0xAC 0x02
        assert_eq!(ev[0], 0x09);
        assert_eq!(&ev[1..9], &1.5f64.to_le_bytes());
        assert_eq!(&ev[9..12], &[0x10, 0xAC, 0x02]);
        // summary (field 5) > value (field 1) > tag "loss", simple_value 0.25
        let tail = [0x2A, 13, 0x0A, 11, 0x0A, 4, b'l', b'o', b's', b's', 0x15];
        assert_eq!(&ev[12..23], &tail);
        assert_eq!(&ev[23..27], &0.25f32.to_le_bytes());
        let r = record(&ev);
        assert_eq!(
            u64::from_le_bytes(r[0..8].try_into().unwrap()),
            ev.len() as u64
        );
        assert_eq!(&r[12..12 + ev.len()], &ev[..]);
        assert_eq!(r.len(), ev.len() + 16);
    }

    #[test]
    fn a_session_start_event_carries_its_step_and_the_start_status() {
        let ev = encode_session_start(2.0, 300);
        assert_eq!(&ev[9..12], &[0x10, 0xAC, 0x02]);
        assert_eq!(&ev[12..], &[0x32, 2, 0x08, 1]);
    }
}
