pub fn run(_quick: bool, _table: bool, _p: crate::progress::Progress) -> anyhow::Result<()> { Ok(()) }
