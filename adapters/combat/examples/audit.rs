//! Behaviour audit of every fixed map: win rate, episode length, dense return, enemies killed
//! and allies lost of random play, standing still and focus fire over 40 seeds.
//!
//! `cargo run --release -p iie-combat --example audit -- [maps...] [--seeds N] [--write DIR]`
//! prints a markdown table, then JSON lines; `--write DIR` also writes `DIR/audit.md` (the
//! table) and `DIR/audit.jsonl`.

use std::fmt::Write as _;

use anyhow::Context;
use iie_combat::audit::{audit, AuditRow, AUDIT_TACTICS};
use iie_combat::map::MapSpec;

fn main() -> anyhow::Result<()> {
    let mut seeds = 40u64;
    let mut write = None;
    let mut maps = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--seeds" => {
                let v = args.next().context("--seeds needs a number")?;
                seeds = v.parse().with_context(|| format!("--seeds {v}"))?;
            }
            "--write" => write = Some(args.next().context("--write needs a directory")?),
            _ => maps.push(a),
        }
    }
    if maps.is_empty() {
        for name in iie_combat::map_names() {
            if !MapSpec::load(&name, None)?.is_procedural() {
                maps.push(name);
            }
        }
    }
    let mut rows: Vec<AuditRow> = Vec::new();
    println!("{}", AuditRow::HEADER);
    for map in &maps {
        for (name, tactic) in AUDIT_TACTICS {
            let row = audit(map, name, tactic, seeds)?;
            println!("{}", row.markdown());
            rows.push(row);
        }
    }
    println!();
    let mut jsonl = String::new();
    for row in &rows {
        writeln!(jsonl, "{}", row.json())?;
    }
    print!("{jsonl}");
    if let Some(dir) = write {
        let mut md = format!("{}\n", AuditRow::HEADER);
        for row in &rows {
            writeln!(md, "{}", row.markdown())?;
        }
        let dir = std::path::Path::new(&dir);
        std::fs::write(dir.join("audit.md"), md).context("writing audit.md")?;
        std::fs::write(dir.join("audit.jsonl"), jsonl).context("writing audit.jsonl")?;
    }
    Ok(())
}
