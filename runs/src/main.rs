//! The `hypodagger` binary: see `hypodagger --help`.

fn main() {
    // Candle's matrix products would use every core; small nets train faster
    // on one, and the DAgger runs are parallelised over learners and seeds.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    // Output piped into a reader that stops early (`| head`) ends the process
    // quietly, as for any Unix tool, instead of a panic in `println!`. Every
    // command writes its files atomically, so no output is left half-written.
    #[cfg(target_os = "linux")]
    // SAFETY: restoring the default disposition of one signal before any
    // thread starts; no handler runs Rust code.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(hypodagger_runs::run(std::env::args_os()));
}
