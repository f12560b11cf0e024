//! The `iie` command line; everything is in [`iie::cli`].

fn main() -> std::process::ExitCode {
    iie::cli::main()
}
