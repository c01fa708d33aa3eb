pub fn run(_c: &crate::config::RunConfig, _a: &str, _s: u64, _o: &std::path::Path, _p: crate::progress::Progress) -> anyhow::Result<()> { Ok(()) }
