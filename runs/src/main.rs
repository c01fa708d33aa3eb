//! The `hypodagger` binary: see `hypodagger --help`.

fn main() {
    std::process::exit(hypodagger_runs::run(std::env::args_os()));
}
