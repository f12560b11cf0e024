// With the `mujoco` feature the `iie` binary and tests link iie-mujoco, whose libmujoco.so.3.17.0
// lives in .mujoco/ (made by scripts/setup.sh); iie-mujoco's own build.rs rpath only reaches its
// own targets. Default builds link no MuJoCo and need nothing here.
fn main() {
    println!("cargo:rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    if let Some(dir) = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR") {
        println!(
            "cargo:rustc-link-arg=-Wl,-rpath,{}",
            std::path::Path::new(&dir).display()
        );
    }
}
