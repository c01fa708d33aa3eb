//! The `hypodagger` binary: see `hypodagger --help`.

fn main() {
    // Candle's matrix products would use every core; small nets train faster
    // on one, and the DAgger runs are parallelised over learners and seeds.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    std::process::exit(hypodagger_runs::run(std::env::args_os()));
}
