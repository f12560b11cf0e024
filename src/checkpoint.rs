//! Checkpoints under `<run>/checkpoints/<t_env>/`: networks, targets, optimizer state
//! (`*.ot`), counters and rng states (`state.json`), the replay buffer (`replay.bin`), and for
//! IIE runs the prompt generator and imagination model with their optimiser state
//! (`iie_*.ot`) and the demonstration store, rng and counters (`iie_state.bin`). Each is
//! written into a temporary directory that is renamed into place, then `latest` is replaced
//! the same way, so a crash never leaves a half-written checkpoint as the latest.

use std::path::{Path, PathBuf};

use iie_framework::replay::ReplayBuffer;
use iie_models::episode_source::EpisodeSource;
use iie_models::learner::Learner;

use crate::error::{IieError, Result};
use crate::manifest;
use crate::train::RunState;

/// The resolved recipe the checkpoint was trained with, to refuse a resume under another.
pub const RECIPE_FILE: &str = "recipe.toml";

/// Checkpoints kept per run (older ones are deleted after a new one is in place).
const KEEP: usize = 2;

fn io(path: &Path) -> impl Fn(std::io::Error) -> IieError + '_ {
    move |source| IieError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// An error `"<context>: parameter `x` is not finite<advice>"` if any parameter is NaN or inf.
fn finite_or(learner: &Learner, context: &str, advice: &str) -> Result<()> {
    match learner.first_non_finite_parameter() {
        Some(name) => Err(IieError::Run(format!(
            "{context}: parameter `{name}` is not finite{advice}"
        ))),
        None => Ok(()),
    }
}

pub fn write(
    run_dir: &Path,
    recipe: &str,
    state: &RunState,
    learner: &Learner,
    replay: Option<&ReplayBuffer>,
    source: &mut dyn EpisodeSource,
) -> Result<()> {
    // Never let a non-finite network replace a good checkpoint (only KEEP are kept).
    finite_or(
        learner,
        &format!(
            "{}: not checkpointing at t_env {}",
            run_dir.display(),
            state.t_env
        ),
        "",
    )?;
    let root = run_dir.join("checkpoints");
    let name = format!("{:012}", state.t_env);
    let tmp = root.join(format!(".tmp-{name}"));
    let written = write_into(&root, &tmp, &name, recipe, state, learner, replay, source);
    if written.is_err() {
        // A full disk or a failed save leaves no partial directory behind.
        let _ = std::fs::remove_dir_all(&tmp);
    }
    written
}

fn write_into(
    root: &Path,
    tmp: &Path,
    name: &str,
    recipe: &str,
    state: &RunState,
    learner: &Learner,
    replay: Option<&ReplayBuffer>,
    source: &mut dyn EpisodeSource,
) -> Result<()> {
    std::fs::create_dir_all(root).map_err(io(root))?;
    if tmp.exists() {
        std::fs::remove_dir_all(tmp).map_err(io(tmp))?;
    }
    std::fs::create_dir_all(tmp).map_err(io(tmp))?;
    learner.save(tmp)?;
    source.save(tmp)?;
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
    let recipe_path = tmp.join(RECIPE_FILE);
    std::fs::write(&recipe_path, recipe).map_err(io(&recipe_path))?;
    manifest::seal(tmp)?;
    let dest = root.join(name);
    if dest.exists() {
        std::fs::remove_dir_all(&dest).map_err(io(&dest))?;
    }
    std::fs::rename(tmp, &dest).map_err(io(&dest))?;
    manifest::sync(root)?;
    let latest_tmp = root.join(".latest.tmp");
    std::fs::write(&latest_tmp, name).map_err(io(&latest_tmp))?;
    manifest::sync(&latest_tmp)?;
    let latest = root.join("latest");
    std::fs::rename(&latest_tmp, &latest).map_err(io(&latest))?;
    manifest::sync(root)?;
    prune(root, name)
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

/// The newest checkpoint whose files match its manifest, with a warning for each newer one
/// that did not (damaged, or from before manifests: those load unverified, with a warning).
pub fn latest_verified(run_dir: &Path) -> Result<Option<(PathBuf, Vec<String>)>> {
    let root = run_dir.join("checkpoints");
    let Some(pointed) = latest(run_dir)? else {
        return Ok(None);
    };
    let mut candidates: Vec<PathBuf> = std::fs::read_dir(&root)
        .map_err(io(&root))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().is_some_and(|n| {
                let n = n.to_string_lossy();
                n.len() == 12 && n.bytes().all(|b| b.is_ascii_digit())
            }) && *p <= pointed
        })
        .collect();
    candidates.sort();
    candidates.reverse();
    let mut warnings = Vec::new();
    for dir in candidates {
        if !dir.join(manifest::MANIFEST_FILE).exists() {
            warnings.push(format!(
                "{}: written before checkpoints had manifests, so loaded unverified",
                dir.display()
            ));
            return Ok(Some((dir, warnings)));
        }
        match manifest::verify(&dir) {
            None => return Ok(Some((dir, warnings))),
            Some(why) => warnings.push(format!("skipping a damaged checkpoint: {why}")),
        }
    }
    Err(IieError::Run(format!(
        "{}: no checkpoint passes its manifest check: {}",
        root.display(),
        warnings.join("; ")
    )))
}

pub fn read_state(ckpt: &Path) -> Result<RunState> {
    let path = ckpt.join("state.json");
    let text = std::fs::read(&path).map_err(io(&path))?;
    serde_json::from_slice(&text).map_err(|e| IieError::Run(format!("{}: {e}", path.display())))
}

/// The learner and the episode source from `ckpt`, without the replay buffer: what a reader
/// of the run (`iie returned`) needs.
pub fn restore_networks(
    ckpt: &Path,
    learner: &mut Learner,
    source: &mut dyn EpisodeSource,
) -> Result<()> {
    learner.load(ckpt)?;
    finite_or(
        learner,
        &ckpt.display().to_string(),
        "; resume from an earlier checkpoint",
    )?;
    source.load(ckpt, &learner.shape)?;
    Ok(())
}

/// Loads networks and optimizer, the episode source's state (IIE's), and the replay buffer
/// (`expect_replay`: the run saved one, so it must be there). Everything decoded is checked
/// before use: a corrupt file is an error naming it, never a panic.
pub fn restore(
    ckpt: &Path,
    learner: &mut Learner,
    buffer: &mut ReplayBuffer,
    source: &mut dyn EpisodeSource,
    expect_replay: bool,
) -> Result<()> {
    restore_networks(ckpt, learner, source)?;
    let path = ckpt.join("replay.bin");
    if !path.exists() {
        if expect_replay {
            return Err(IieError::Run(format!(
                "{}: missing, though replay.save_replay = true wrote one; resuming with an empty \
                 buffer would not be the same run (restore the file, or resume from an earlier \
                 checkpoint)",
                path.display()
            )));
        }
        return Ok(());
    }
    let file = std::fs::File::open(&path).map_err(io(&path))?;
    let decoded: ReplayBuffer = bincode::deserialize_from(std::io::BufReader::new(file))
        .map_err(|e| IieError::Run(format!("{}: {e}", path.display())))?;
    decoded.check(&learner.shape).map_err(|m| {
        IieError::Run(format!(
            "{}: corrupt or from another env ({m}); resume from an earlier checkpoint",
            path.display()
        ))
    })?;
    let (was, now) = (decoded.config(), buffer.config());
    if was != now {
        return Err(IieError::Run(format!(
            "{}: the run was trained with replay.buffer_size {} and replay.batch_size {}, \
             the recipe now says {} and {}; put the old values back in recipe.toml to resume",
            path.display(),
            was.capacity,
            was.batch_size,
            now.capacity,
            now.batch_size
        )));
    }
    *buffer = decoded;
    Ok(())
}
