//! Sweeps on a Slurm cluster: the job array whose task `i` runs shard `i`
//! of the sweep (`SLURM_ARRAY_TASK_ID`), written beside the sweep and
//! submitted with `sbatch` where it is on `PATH`.

use super::Sweep;
use crate::UsageError;
use std::path::Path;

/// The sbatch script of a job array over `shards` shards.
pub fn sbatch_script(
    sweep: &Sweep,
    spec: &Path,
    out: &Path,
    exe: &Path,
    shards: usize,
    accept_other_builds: bool,
) -> String {
    let s = &sweep.spec.slurm;
    let mut t = String::from("#!/bin/bash\n");
    t.push_str(&format!("#SBATCH --job-name=hd-{}\n", sweep.spec.name));
    t.push_str(&format!("#SBATCH --array=0-{}%{}\n", shards - 1, s.max_parallel));
    t.push_str(&format!("#SBATCH --cpus-per-task={}\n", s.cpus));
    t.push_str(&format!("#SBATCH --mem={}\n", s.mem));
    t.push_str(&format!("#SBATCH --time={}\n", s.time));
    if let Some(p) = &s.partition {
        t.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    t.push_str(&format!("#SBATCH --output={}/slurm/%A_%a.out\n", out.display()));
    t.push_str("set -euo pipefail\n");
    t.push_str(&format!(
        "exec {} sweep {} --out {} --workers {} --shard \"$SLURM_ARRAY_TASK_ID\" --shards {}{} --quiet\n",
        shell_quote(&exe.display().to_string()),
        shell_quote(&spec.display().to_string()),
        shell_quote(&out.display().to_string()),
        s.cpus,
        shards,
        if accept_other_builds { " --accept-other-builds" } else { "" }
    ));
    t
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// Write the sbatch script of a sweep and submit it if sbatch is on PATH.
pub fn submit(sw: &Sweep, spec: &Path, dir: &Path, accept_other_builds: bool) -> anyhow::Result<()> {
    let abs = |p: &Path| std::path::absolute(p).map_err(|e| UsageError(format!("{}: {e}", p.display())));
    let (spec_abs, dir_abs) = (abs(spec)?, abs(dir)?);
    let exe = std::env::current_exe()?;
    let shards = sw.spec.slurm.tasks.unwrap_or(sw.jobs.len()).min(sw.jobs.len()).max(1);
    let script = sbatch_script(sw, &spec_abs, &dir_abs, &exe, shards, accept_other_builds);
    // The folder records the sweep before any array task starts.
    hypodagger::io::write_atomic(&dir.join("sweep.toml"), sw.spec_text.as_bytes())?;
    hypodagger::io::write_atomic(&dir.join("jobs.json"), sw.jobs_json().as_bytes())?;
    std::fs::create_dir_all(dir.join("slurm"))?;
    let path = dir.join("sweep.sbatch");
    hypodagger::io::write_atomic(&path, script.as_bytes())?;
    let has_sbatch = std::env::var_os("PATH")
        .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join("sbatch").is_file()));
    if !has_sbatch {
        println!(
            "wrote {} ({} array tasks); submit it with: sbatch {}",
            path.display(),
            shards,
            path.display()
        );
        return Ok(());
    }
    let o = std::process::Command::new("sbatch").arg("--parsable").arg(&path).output()?;
    if !o.status.success() {
        anyhow::bail!("sbatch {}: {}", path.display(), String::from_utf8_lossy(&o.stderr).trim());
    }
    let id = String::from_utf8_lossy(&o.stdout).trim().to_string();
    println!(
        "submitted job array {id} ({shards} tasks) from {}; when it is done: hypodagger report {}",
        path.display(),
        dir.display()
    );
    Ok(())
}
