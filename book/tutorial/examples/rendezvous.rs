//! `cargo run --release -p iie-book-tutorial --example rendezvous -- train <recipe.toml>`
//!
//! The `iie` binary only knows the env kinds linked into it. A new env crate gets the whole
//! command line (train, resume, eval, plot, list, check, conformance, bench) for its own kind
//! in one call: link the crate (so typetag knows `kind = "rendezvous"`) and register it.

// ANCHOR: train_main
use iie::registry::Adapter;

const RENDEZVOUS: Adapter = Adapter {
    kind: "rendezvous",
    about: "the book tutorial's 1-D rendezvous (exact reset_to)",
    example: "agents = 3\ncells = 8",
    bench: None,
};

fn main() -> std::process::ExitCode {
    // Referencing the crate keeps its object code, and with it the `rendezvous` registration.
    std::hint::black_box(iie_book_tutorial::RendezvousConfig::default());
    iie::cli::main_with(&[RENDEZVOUS])
}
// ANCHOR_END: train_main
