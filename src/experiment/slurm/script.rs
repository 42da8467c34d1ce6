//! The sbatch array script: the `--array` value, the `#SBATCH` lines and the task's shell.

use super::ledger::SlurmDir;
use super::options::{is_plain_char, sbatch_line, SlurmOptions};
use crate::experiment::status::index_ranges;
use anyhow::{bail, Result};
use std::path::Path;

/// Array indices as Slurm's `--array` value: `0,3,5-7`, then `%K` for a concurrency limit.
pub fn array_spec(indices: &[usize], limit: Option<usize>) -> String {
    let mut s = index_ranges(indices);
    if let Some(k) = limit {
        s.push_str(&format!("%{k}"));
    }
    s
}

/// Paths in `#SBATCH` lines cannot be quoted, and `%` is a filename pattern there.
pub(super) fn check_sbatch_path(p: &Path) -> Result<()> {
    let s = p.to_string_lossy();
    if let Some(c) = s
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || matches!(c, '%' | '"' | '\'' | '\\'))
    {
        bail!(
            "the sweep folder {s} contains {c:?}, which an #SBATCH line cannot carry; \
             choose an `out` folder without spaces, quotes, backslashes or '%'"
        );
    }
    Ok(())
}

fn sh_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// What goes into one array script.
pub struct ScriptPlan<'a> {
    pub sweep_name: &'a str,
    /// The sweep folder, absolute.
    pub out: &'a Path,
    pub indices: &'a [usize],
    /// Grid index of array task 0 (see [`split_arrays`]).
    pub offset: usize,
    pub digest: &'a str,
    pub opts: &'a SlurmOptions,
}

/// The sbatch array script.
pub fn render_script(plan: &ScriptPlan) -> String {
    let o = plan.opts;
    let name = o.job_name.clone().unwrap_or_else(|| {
        plan.sweep_name
            .chars()
            .map(|c| if is_plain_char(c) { c } else { '_' })
            .collect()
    });
    let out = plan.out.display().to_string();
    let sd = SlurmDir::new(plan.out);
    let mut s = String::new();
    s.push_str("#!/bin/bash\n");
    s.push_str(&format!(
        "# Written by `runner sweep --backend slurm` for sweep {:?} in {out}.\n\
         # One array task per unfinished run; the array index is the run's index in the sweep\n\
         # grid (`runner sweep status {out}` lists them). Resubmitting the sweep submits only\n\
         # unfinished runs; partial runs resume from their checkpoints.\n",
        plan.sweep_name
    ));
    let mut line = |l: String| s.push_str(&format!("#SBATCH {l}\n"));
    line(format!("--job-name={name}"));
    let tasks: Vec<usize> = plan.indices.iter().map(|i| i - plan.offset).collect();
    line(format!("--array={}", array_spec(&tasks, o.array_limit)));
    line(format!("--output={}/%x_%A_%a.out", sd.logs().display()));
    line("--open-mode=append".into());
    line("--ntasks=1".into());
    line(format!("--cpus-per-task={}", o.cpus_per_task));
    if let Some(t) = &o.time {
        line(format!("--time={}", t.trim()));
    }
    if let Some(p) = &o.partition {
        line(format!("--partition={p}"));
    }
    if let Some(m) = &o.mem {
        line(format!("--mem={}", m.trim()));
    }
    line(format!("--signal=B:USR1@{}", o.warn_seconds));
    line("--requeue".into());
    line(format!("--chdir={out}"));
    for l in &o.sbatch_lines {
        // Validated before rendering.
        if let Ok(l) = sbatch_line(l) {
            s.push_str(&l);
            s.push('\n');
        }
    }
    s.push_str(&format!(
        r#"
set -u
# One LibTorch thread per run, as with the local backend: same seed, same bytes.
export PANDA_RL_TORCH_THREADS=1
runner={runner}
sweep={sweep}
task="${{SLURM_ARRAY_JOB_ID}}_${{SLURM_ARRAY_TASK_ID}}"
echo "[$(date '+%F %T')] array task $task (job $SLURM_JOB_ID, restart ${{SLURM_RESTART_COUNT:-0}}) on $(hostname)"

# The warning before the time limit (USR1) and Slurm's SIGTERM (scancel, requeue, time limit)
# both make the run checkpoint at the end of its current episode and exit 3. SIGTERM is passed
# on as USR1: the run gets Slurm's SIGTERM itself too, and a second SIGTERM would mean "now".
pid=""
warned=0
trap 'warned=1; [ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' USR1
trap '[ -n "$pid" ] && kill -USR1 "$pid" 2>/dev/null' TERM
"$runner" sweep-task "$sweep" --index {index} --digest {digest} &
pid=$!
while :; do
  wait "$pid"
  rc=$?
  kill -0 "$pid" 2>/dev/null || break
done
echo "[$(date '+%F %T')] array task $task: exit code $rc"
if [ "$rc" -eq 3 ] && [ "$warned" -eq 1 ]; then
  echo "[$(date '+%F %T')] checkpointed before the time limit: requeueing $task"
  scontrol requeue "$task" ||
    echo "[$(date '+%F %T')] could not requeue $task: submit the sweep again to resume it"
fi
exit "$rc"
"#,
        runner = sh_quote(&o.runner.display().to_string()),
        sweep = sh_quote(&plan.out.join("sweep.yaml").display().to_string()),
        digest = plan.digest,
        index = if plan.offset == 0 {
            "\"$SLURM_ARRAY_TASK_ID\"".to_string()
        } else {
            format!("\"$((SLURM_ARRAY_TASK_ID + {}))\"", plan.offset)
        },
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn opts() -> SlurmOptions {
        SlurmOptions::new(PathBuf::from("/opt/panda rl/runner"))
    }

    #[test]
    fn array_spec_compresses_ranges_and_adds_the_limit() {
        assert_eq!(array_spec(&[0, 3, 5, 6, 7], Some(4)), "0,3,5-7%4");
        assert_eq!(array_spec(&[7, 5, 6, 5], None), "5-7");
        assert_eq!(array_spec(&[2], None), "2");
        assert_eq!(array_spec(&[0, 1, 3, 4, 9], Some(1)), "0-1,3-4,9%1");
    }

    #[test]
    fn script_holds_the_array_logs_signal_and_requeue() {
        let mut o = opts();
        o.time = Some("02:00:00".into());
        o.partition = Some("short".into());
        o.mem = Some("2G".into());
        o.cpus_per_task = 2;
        o.array_limit = Some(3);
        o.sbatch_lines = vec!["--account=rl".into()];
        let out = PathBuf::from("/data/runs/abl");
        let s = render_script(&ScriptPlan {
            sweep_name: "ablation v2",
            out: &out,
            indices: &[0, 3, 5, 6, 7],
            offset: 0,
            digest: "00ff00ff00ff00ff",
            opts: &o,
        });
        let sbatch: Vec<&str> = s.lines().filter(|l| l.starts_with("#SBATCH")).collect();
        assert_eq!(
            sbatch,
            [
                "#SBATCH --job-name=ablation_v2",
                "#SBATCH --array=0,3,5-7%3",
                "#SBATCH --output=/data/runs/abl/slurm/logs/%x_%A_%a.out",
                "#SBATCH --open-mode=append",
                "#SBATCH --ntasks=1",
                "#SBATCH --cpus-per-task=2",
                "#SBATCH --time=02:00:00",
                "#SBATCH --partition=short",
                "#SBATCH --mem=2G",
                "#SBATCH --signal=B:USR1@300",
                "#SBATCH --requeue",
                "#SBATCH --chdir=/data/runs/abl",
                "#SBATCH --account=rl",
            ]
        );
        assert!(s.contains("runner='/opt/panda rl/runner'\n"));
        assert!(s.contains(
            "\"$runner\" sweep-task \"$sweep\" --index \"$SLURM_ARRAY_TASK_ID\" --digest 00ff00ff00ff00ff &"
        ));
        assert!(s.contains("sweep='/data/runs/abl/sweep.yaml'\n"));
        assert!(s.contains("scontrol requeue \"$task\""));
        assert!(s.contains("for sweep \"ablation v2\" in /data/runs/abl.\n"));

        // A sweep name cannot add lines to the script.
        let s = render_script(&ScriptPlan {
            sweep_name: "x\nrm -rf /",
            out: &out,
            indices: &[0],
            offset: 0,
            digest: "00ff00ff00ff00ff",
            opts: &opts(),
        });
        let head: Vec<&str> = s.lines().take_while(|l| *l != "set -u").collect();
        assert!(
            head.iter().all(|l| l.is_empty() || l.starts_with('#')),
            "{s}"
        );
        assert!(s.contains("#SBATCH --job-name=x_rm_-rf__\n"));
    }

    #[test]
    fn sbatch_paths_refuse_unquotable_characters() {
        check_sbatch_path(Path::new("/data/runs/a-b_c.1")).unwrap();
        for p in ["/data/my runs", "/data/100%", "/data/it's"] {
            assert!(check_sbatch_path(Path::new(p))
                .unwrap_err()
                .to_string()
                .contains("an #SBATCH line cannot carry"));
        }
    }
}
