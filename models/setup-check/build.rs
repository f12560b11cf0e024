// torch-sys fails ~30 s into a build with "torch/torch.h: No such file" when libtorch is
// missing; this fails first, saying what to run.
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let dir = std::env::var_os("LIBTORCH").map(PathBuf::from);
    let ok = dir.as_ref().is_some_and(|d| {
        d.join("lib").join("libtorch_cpu.so").exists() && d.join("include").exists()
    });
    if !ok {
        let shown = dir.map_or_else(|| "(unset)".to_string(), |d| d.display().to_string());
        panic!(
            "\n\nlibtorch not found at LIBTORCH={shown}.\n\
             Run `make setup` (or ./scripts/setup.sh) in the repository root first: it creates .venv \
             with torch 2.13.0 and the .libtorch link that .cargo/config.toml points at.\n\
             `make run` and `make test` run it for you.\n"
        );
    }
    if let Some(d) = std::env::var_os("LIBTORCH") {
        println!(
            "cargo:rerun-if-changed={}",
            PathBuf::from(d).join("lib").display()
        );
    }
}
