//! Lets this crate's tests, examples and doctests find `libmujoco.so.3.17.0` at run time.
//!
//! mujoco-rs links `-lmujoco` from `MUJOCO_DYNAMIC_LINK_DIR` (set in `.cargo/config.toml` to the
//! `.mujoco/` folder that `scripts/setup.sh` creates), but the binaries get no rpath for it. The
//! workspace rustflags already carry libtorch's rpath, so this adds a second one through link
//! args instead of overriding them.

fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    match std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        Ok(dir) if std::path::Path::new(&dir).join("libmujoco.so").exists() => {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
        Ok(dir) => println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR={dir} holds no libmujoco.so; run ./scripts/setup.sh"
        ),
        Err(_) => println!(
            "cargo::warning=MUJOCO_DYNAMIC_LINK_DIR is not set; run ./scripts/setup.sh (it creates .mujoco/, which .cargo/config.toml points to)"
        ),
    }
}
