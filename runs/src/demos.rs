#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum Format { Libsvm, Csv }
pub fn run(_c: &crate::config::RunConfig, _o: &std::path::Path, _f: Format, _p: crate::progress::Progress) -> anyhow::Result<()> { Ok(()) }
