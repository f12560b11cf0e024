//! Lets the extension find `libmujoco.so.3.17.0` at import time.
//!
//! iie-mujoco links `-lmujoco` but a dependency's link args do not reach this cdylib, so it adds
//! its own rpaths: `$ORIGIN/../mujoco` is the mujoco wheel beside the installed package in the
//! same site-packages (what `pip install ./python` gives), and `MUJOCO_DYNAMIC_LINK_DIR` (the
//! clone's `.mujoco/`, set by `.cargo/config.toml`) covers builds run from the tree.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    println!("cargo::rustc-link-arg-cdylib=-Wl,-rpath,$ORIGIN/../mujoco");
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) if std::path::Path::new(&dir).join("libmujoco.so").exists() => {
            println!("cargo::rustc-link-arg-cdylib=-Wl,-rpath,{dir}");
        }
        _ => println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR holds no libmujoco.so; run ./scripts/setup.sh in the repository root"
        ),
    }
}
