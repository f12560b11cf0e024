//! Checkpoints under `<run>/checkpoints/<t_env>/`: networks, targets, optimizer state
//! (`*.ot`), counters and rng states (`state.json`), the replay buffer (`replay.bin`), and for
//! IIE runs the prompt generator and imagination model with their optimiser state
//! (`iie_*.ot`) and the demonstration store, rng and counters (`iie_state.bin`). Each is
//! written into a temporary directory that is renamed into place, then `latest` is replaced
//! the same way, so a crash never leaves a half-written checkpoint as the latest.

use std::path::{Path, PathBuf};

use iie_framework::replay::ReplayBuffer;
use iie_models::learner::Learner;

use crate::error::{IieError, Result};
use crate::iie_train::IieState;
use crate::train::RunState;

/// Checkpoints kept per run (older ones are deleted after a new one is in place).
const KEEP: usize = 2;

fn io(path: &Path) -> impl Fn(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

pub fn write(
    run_dir: &Path,
    state: &RunState,
    learner: &Learner,
    replay: Option<&ReplayBuffer>,
    iie: Option<&mut IieState>,
) -> Result<()> {
    let root = run_dir.join("checkpoints");
    std::fs::create_dir_all(&root).map_err(io(&root))?;
    let name = format!("{:012}", state.t_env);
    let tmp = root.join(format!(".tmp-{name}"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    learner.save(&tmp)?;
    if let Some(iie) = iie {
        iie.save(&tmp)?;
    }
    let state_path = tmp.join("state.json");
    let json = serde_json::to_vec_pretty(state)
        .map_err(|e| IieError::Run(format!("{}: {e}", state_path.display())))?;
    std::fs::write(&state_path, json).map_err(io(&state_path))?;
    if let Some(buffer) = replay {
        let path = tmp.join("replay.bin");
        let file = std::fs::File::create(&path).map_err(io(&path))?;
        bincode::serialize_into(std::io::BufWriter::new(file), buffer)
            .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    }
    let dest = root.join(&name);
    if dest.exists() {
        std::fs::remove_dir_all(&dest).map_err(io(&dest))?;
    }
    std::fs::rename(&tmp, &dest).map_err(io(&dest))?;
    let latest_tmp = root.join(".latest.tmp");
    std::fs::write(&latest_tmp, &name).map_err(io(&latest_tmp))?;
    let latest = root.join("latest");
    std::fs::rename(&latest_tmp, &latest).map_err(io(&latest))?;
    prune(&root, &name)
}

fn prune(root: &Path, newest: &str) -> Result<()> {
    let mut names: Vec<String> = std::fs::read_dir(root)
        .map_err(io(root))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.len() == 12 && n.bytes().all(|b| b.is_ascii_digit()) && n.as_str() <= newest)
        .collect();
    names.sort();
    let excess = names.len().saturating_sub(KEEP);
    for n in &names[..excess] {
        let p = root.join(n);
        std::fs::remove_dir_all(&p).map_err(io(&p))?;
    }
    Ok(())
}

/// The directory of the latest complete checkpoint, if any.
pub fn latest(run_dir: &Path) -> Result<Option<PathBuf>> {
    let pointer = run_dir.join("checkpoints").join("latest");
    if !pointer.exists() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&pointer).map_err(io(&pointer))?;
    let dir = run_dir.join("checkpoints").join(name.trim());
    if !dir.is_dir() {
        return Err(IieError::Run(format!(
            "{}: points at {}, which does not exist",
            pointer.display(),
            dir.display()
        )));
    }
    Ok(Some(dir))
}

pub fn read_state(ckpt: &Path) -> Result<RunState> {
    let path = ckpt.join("state.json");
    let text = std::fs::read(&path).map_err(io(&path))?;
    serde_json::from_slice(&text).map_err(|e| IieError::Run(format!("{}: {e}", path.display())))
}

/// Loads networks and optimizer, the IIE state for an IIE run, and the replay buffer if the
/// checkpoint has one.
pub fn restore(
    ckpt: &Path,
    learner: &mut Learner,
    buffer: &mut ReplayBuffer,
    iie: Option<&mut IieState>,
) -> Result<()> {
    learner.load(ckpt)?;
    if let Some(iie) = iie {
        iie.load(ckpt)?;
    }
    let path = ckpt.join("replay.bin");
    if path.exists() {
        let file = std::fs::File::open(&path).map_err(io(&path))?;
        *buffer = bincode::deserialize_from(std::io::BufReader::new(file))
            .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    }
    Ok(())
}
