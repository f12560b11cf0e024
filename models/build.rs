// Compiles csrc/causal_attention.cpp, the autograd shim of `iie::causal_attention`, against
// the libtorch headers that torch-sys builds with (LIBTORCH, set by .cargo/config.toml; the
// iie-setup-check dependency has already said what to run when it is missing).
use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=csrc/causal_attention.cpp");
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    println!("cargo:rerun-if-env-changed=LIBTORCH_CXX11_ABI");
    let Some(libtorch) = std::env::var_os("LIBTORCH").map(PathBuf::from) else {
        panic!("LIBTORCH is not set: run scripts/setup.sh in the repository root first");
    };
    let include = libtorch.join("include");
    // torch-sys's default when LIBTORCH is set; PyPI wheels since torch 2.7 use the new ABI.
    let abi = std::env::var("LIBTORCH_CXX11_ABI").unwrap_or_else(|_| "1".to_owned());
    cc::Build::new()
        .cpp(true)
        .pic(true)
        .warnings(false)
        .include(&include)
        .include(include.join("torch/csrc/api/include"))
        .flag("-std=c++17")
        .flag(format!("-D_GLIBCXX_USE_CXX11_ABI={abi}"))
        .flag("-DGLOG_USE_GLOG_EXPORT")
        // at::parallel_for only splits the heads across threads when compiled with OpenMP
        .flag("-fopenmp")
        .opt_level(2)
        .file("csrc/causal_attention.cpp")
        .compile("iie_causal_attention");
    // ... and then needs the OpenMP runtime libtorch itself loads (torch/lib/libgomp.so.1),
    // found through torch-sys's link search path and the binaries' rpath.
    println!(
        "cargo:rustc-link-search=native={}",
        libtorch.join("lib").display()
    );
    println!("cargo:rustc-link-lib=dylib:+verbatim=libgomp.so.1");
}
