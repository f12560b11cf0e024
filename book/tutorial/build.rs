// Only inside this repository's workspace: `cargo test --workspace` builds the `iie` crate once
// for every member, with every adapter (its own tests ask for `full`), so this crate's test
// binary links MuJoCo too and needs the .mujoco rpath. An outside crate (see the book's "Your env
// in its own crate") links no MuJoCo and needs no build script.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        println!(
            "cargo:rustc-link-arg=-Wl,-rpath,{}",
            std::path::Path::new(&dir).display()
        );
    }
}
