//! A sweep as a SLURM array job: `OUT/sweep.sbatch` (task K runs shard K/N with one job)
//! and `OUT/collect.sbatch` (rebuilds `results.csv` once the array has finished), and their
//! submission with `sbatch`.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::results::write_atomic;
use crate::backend::BackendChoice;
use crate::error::{Error, Result};

/// The cluster settings of the scripts.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// `--time`, in any form sbatch takes (`30`, `1:00:00`, `1-0`).
    pub time: Option<String>,
    pub cpus_per_task: Option<u32>,
    pub gpus: Option<u32>,
    /// The most array tasks running at once (`%M`).
    pub max_parallel: Option<u32>,
}

/// The scripts written.
#[derive(Debug, Clone)]
pub struct Scripts {
    pub sweep: PathBuf,
    pub collect: PathBuf,
    pub tasks: usize,
}

/// `text` quoted for a POSIX shell.
fn shell_quote(text: &str) -> String {
    if !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        text.to_string()
    } else {
        format!("'{}'", text.replace('\'', "'\\''"))
    }
}

fn absolute(path: &Path) -> Result<PathBuf> {
    std::path::absolute(path).map_err(|source| Error::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn backend_name(b: BackendChoice) -> &'static str {
    match b {
        BackendChoice::Auto => "auto",
        BackendChoice::Cpu => "cpu",
        BackendChoice::Gpu => "gpu",
    }
}

/// Writes the two scripts for the sweep file `sweep` of `tasks` runs into `out`. The paths
/// in them (the covgrid binary, the sweep file, `out`) are absolute, so they run from any
/// folder.
pub fn write_scripts(
    sweep: &Path,
    out: &Path,
    tasks: usize,
    backend: BackendChoice,
    o: &SlurmOptions,
) -> Result<Scripts> {
    let exe = std::env::current_exe().map_err(|source| Error::Read {
        path: PathBuf::from("covgrid"),
        source,
    })?;
    let (sweep_abs, out_abs) = (absolute(sweep)?, absolute(out)?);
    let logs = out_abs.join("slurm");
    std::fs::create_dir_all(&logs).map_err(|source| Error::Write {
        path: logs.clone(),
        source,
    })?;
    let q = |p: &Path| shell_quote(&p.to_string_lossy());
    let mut head = String::new();
    if let Some(p) = &o.partition {
        head.push_str(&format!("#SBATCH --partition={}\n", shell_quote(p)));
    }
    if let Some(t) = &o.time {
        head.push_str(&format!("#SBATCH --time={}\n", shell_quote(t)));
    }
    let cpus = o.cpus_per_task.unwrap_or(1);
    head.push_str(&format!("#SBATCH --cpus-per-task={cpus}\n"));
    let array = match o.max_parallel {
        Some(m) => format!("0-{}%{m}", tasks.saturating_sub(1)),
        None => format!("0-{}", tasks.saturating_sub(1)),
    };
    let mut sweep_script = format!(
        "#!/bin/bash\n\
         # covgrid sweep as a SLURM array: task K runs the runs i with i % {tasks} == K, one at\n\
         # a time, into OUT/runs/<id>/ (finished runs are skipped, so a task can be rerun).\n\
         # Edit the #SBATCH lines for your cluster; collect.sbatch builds results.csv after.\n\
         #SBATCH --job-name=covgrid-sweep\n\
         #SBATCH --array={array}\n\
         #SBATCH --output={logs}/sweep-%A_%a.out\n",
        logs = q(&logs),
    );
    sweep_script.push_str(&head);
    if let Some(g) = o.gpus {
        sweep_script.push_str(&format!("#SBATCH --gpus={g}\n"));
    }
    sweep_script.push_str(&format!(
        "set -euo pipefail\n\
         exec {exe} sweep {sweep} --out {out} --backend {backend} --jobs 1 --threads \"${{SLURM_CPUS_PER_TASK:-{cpus}}}\" \\\n    \
         --shard \"$SLURM_ARRAY_TASK_ID/{tasks}\"\n",
        exe = q(&exe),
        sweep = q(&sweep_abs),
        out = q(&out_abs),
        backend = backend_name(backend),
    ));
    let mut collect_script = format!(
        "#!/bin/bash\n\
         # covgrid sweep: results.csv and sweep.png from the run folders, after the array job.\n\
         #SBATCH --job-name=covgrid-collect\n\
         #SBATCH --output={logs}/collect-%j.out\n",
        logs = q(&logs),
    );
    if let Some(p) = &o.partition {
        collect_script.push_str(&format!("#SBATCH --partition={}\n", shell_quote(p)));
    }
    collect_script.push_str(&format!(
        "#SBATCH --cpus-per-task=1\n\
         set -euo pipefail\n\
         exec {exe} collect {out}\n",
        exe = q(&exe),
        out = q(&out_abs),
    ));
    let scripts = Scripts {
        sweep: out.join("sweep.sbatch"),
        collect: out.join("collect.sbatch"),
        tasks,
    };
    write_atomic(&scripts.sweep, sweep_script.as_bytes())?;
    write_atomic(&scripts.collect, collect_script.as_bytes())?;
    Ok(scripts)
}

/// Submits the array and then the collect job with `--dependency=afterok:<array id>`;
/// their job ids.
pub fn submit(scripts: &Scripts) -> Result<(String, String)> {
    let array = sbatch(&[], &scripts.sweep)?;
    let collect = sbatch(&[format!("--dependency=afterok:{array}")], &scripts.collect)?;
    Ok((array, collect))
}

fn sbatch(args: &[String], script: &Path) -> Result<String> {
    let failed = |message: String| Error::Write {
        path: script.to_path_buf(),
        source: std::io::Error::other(message),
    };
    let output = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| failed(format!("cannot start sbatch: {e}")))?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    if !output.status.success() {
        return Err(failed(format!(
            "sbatch failed ({}): {}",
            output.status,
            String::from_utf8_lossy(&output.stderr).trim()
        )));
    }
    // `--parsable` prints `id` or `id;cluster`.
    let id = stdout.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(failed(format!("sbatch printed no job id: {stdout:?}")));
    }
    Ok(id)
}

#[cfg(test)]
mod tests {
    use super::shell_quote;

    #[test]
    fn quoting() {
        assert_eq!(shell_quote("/a/b.toml"), "/a/b.toml");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
        assert_eq!(shell_quote(""), "''");
    }
}
