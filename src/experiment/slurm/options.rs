//! The `--backend slurm` knobs and their checks, including the extra `#SBATCH` lines.

use anyhow::{bail, Result};
use std::path::PathBuf;

/// Seconds before the time limit at which a task is warned (SIGUSR1) by default.
pub const DEFAULT_WARN_SECONDS: u64 = 300;
/// Slurm's largest `--signal` lead time.
const MAX_WARN_SECONDS: u64 = 65535;

/// The `--backend slurm` knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct SlurmOptions {
    pub partition: Option<String>,
    /// Time limit per task in a Slurm format (`MM`, `HH:MM:SS`, `D-HH:MM`, ...).
    pub time: Option<String>,
    pub cpus_per_task: usize,
    /// Memory per node, e.g. `4G`.
    pub mem: Option<String>,
    /// At most this many tasks of the array at once (`%K`).
    pub array_limit: Option<usize>,
    /// Seconds before the time limit at which the task is told to checkpoint and requeue.
    pub warn_seconds: u64,
    /// Extra `#SBATCH` lines (`--account=x` or `#SBATCH --account=x`).
    pub sbatch_lines: Vec<String>,
    /// Job name (default: the sweep's name).
    pub job_name: Option<String>,
    /// The `runner` binary the tasks run (absolute; must be reachable from the nodes).
    pub runner: PathBuf,
}

impl SlurmOptions {
    pub fn new(runner: PathBuf) -> Self {
        SlurmOptions {
            partition: None,
            time: None,
            cpus_per_task: 1,
            mem: None,
            array_limit: None,
            warn_seconds: DEFAULT_WARN_SECONDS,
            sbatch_lines: Vec::new(),
            job_name: None,
            runner,
        }
    }

    /// Checks every knob; errors name the option and what was expected.
    pub fn validate(&self) -> Result<()> {
        if let Some(p) = &self.partition {
            if p.is_empty()
                || !p
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | ','))
            {
                bail!("--partition: '{p}' is not a partition name (letters, digits, '_', '-', '.', ',' between several)");
            }
        }
        let limit = match &self.time {
            Some(t) => parse_time(t).map_err(|e| anyhow::anyhow!("--time: {e}"))?,
            None => None,
        };
        if self.cpus_per_task == 0 {
            bail!("--cpus-per-task: must be at least 1");
        }
        if let Some(m) = &self.mem {
            parse_mem(m).map_err(|e| anyhow::anyhow!("--mem: {e}"))?;
        }
        if self.array_limit == Some(0) {
            bail!("--array-limit: must be at least 1");
        }
        if self.warn_seconds == 0 || self.warn_seconds > MAX_WARN_SECONDS {
            bail!(
                "--warn-seconds: must be between 1 and {MAX_WARN_SECONDS}, got {}",
                self.warn_seconds
            );
        }
        if let Some(limit) = limit {
            if self.warn_seconds >= limit {
                bail!(
                    "--warn-seconds: the warning {} s before the time limit must come after the \
                     task starts, but --time {} is only {limit} s",
                    self.warn_seconds,
                    self.time.as_deref().unwrap_or_default()
                );
            }
        }
        for line in &self.sbatch_lines {
            sbatch_line(line)?;
        }
        if let Some(n) = &self.job_name {
            if n.is_empty() || !n.chars().all(is_plain_char) {
                bail!("--job-name: '{n}' must be letters, digits, '_', '-' or '.'");
            }
        }
        if !self.runner.is_absolute() {
            bail!(
                "the runner binary {} must be an absolute path",
                self.runner.display()
            );
        }
        Ok(())
    }
}

pub(super) fn is_plain_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.')
}

/// Seconds in a Slurm time limit; `None` for `infinite`/`unlimited`.
/// Formats: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`, `D-H:M:S`.
pub fn parse_time(text: &str) -> Result<Option<u64>, String> {
    let t = text.trim();
    if t.eq_ignore_ascii_case("infinite") || t.eq_ignore_ascii_case("unlimited") {
        return Ok(None);
    }
    let bad = || {
        format!(
            "'{text}' is not a Slurm time limit (minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS)"
        )
    };
    let num = |s: &str| -> Result<u64, String> {
        if s.is_empty() || !s.chars().all(|c| c.is_ascii_digit()) {
            return Err(bad());
        }
        s.parse::<u64>().map_err(|_| bad())
    };
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(num(d)?), r),
        None => (None, t),
    };
    let parts: Vec<u64> = rest.split(':').map(num).collect::<Result<_, _>>()?;
    let seconds = match (days, parts.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) | (Some(_), [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(_), [h]) => h * 3600,
        (Some(_), [h, m]) => h * 3600 + m * 60,
        _ => return Err(bad()),
    } + days.unwrap_or(0) * 86400;
    if seconds == 0 {
        return Err(format!("'{text}' is zero; give a positive time limit"));
    }
    Ok(Some(seconds))
}

/// Megabytes in a Slurm memory size (`4096`, `4096M`, `4G`, ...).
pub(super) fn parse_mem(text: &str) -> Result<u64, String> {
    let bad = || {
        format!("'{text}' is not a memory size (a number with an optional K, M, G or T, e.g. 4G)")
    };
    let t = text.trim();
    let (digits, factor_kb) = match t.chars().last() {
        Some('K' | 'k') => (&t[..t.len() - 1], 1),
        Some('M' | 'm') => (&t[..t.len() - 1], 1 << 10),
        Some('G' | 'g') => (&t[..t.len() - 1], 1 << 20),
        Some('T' | 't') => (&t[..t.len() - 1], 1 << 30),
        _ => (t, 1 << 10),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
        return Err(bad());
    }
    let n: u64 = digits.parse().map_err(|_| bad())?;
    if n == 0 {
        return Err(format!("'{text}' is zero"));
    }
    Ok((n * factor_kb).div_ceil(1 << 10))
}

/// Options the script sets itself, with the knob to use instead (if any).
const MANAGED: &[(&str, &str, &str)] = &[
    (
        "array",
        "a",
        "the array holds the unfinished runs; use --array-limit for %K",
    ),
    (
        "output",
        "o",
        "task logs go to <out>/slurm/logs/%x_%A_%a.out",
    ),
    (
        "error",
        "e",
        "task logs go to <out>/slurm/logs/%x_%A_%a.out",
    ),
    ("open-mode", "", "logs are appended across requeues"),
    ("signal", "", "use --warn-seconds"),
    ("requeue", "", "tasks are always requeueable"),
    ("no-requeue", "", "tasks must be requeueable to resume"),
    ("chdir", "D", "tasks run in the sweep folder"),
    ("job-name", "J", "use --job-name"),
    ("ntasks", "n", "each array task is one process"),
    ("cpus-per-task", "c", "use --cpus-per-task"),
    ("time", "t", "use --time"),
    ("partition", "p", "use --partition"),
    ("mem", "", "use --mem"),
    ("parsable", "", "runner reads the job id itself"),
    (
        "comment",
        "",
        "runner tags the job with its submission token",
    ),
    ("wrap", "", "the script is the job"),
];

/// sbatch's short options that take no argument (they may be bundled: `-vt60` is `-v -t60`).
const SHORT_FLAGS: &str = "HhkOQsuvVW";

/// Why `token` (`--name[=v]`, `-x[v]`) names an option the script sets, if it does. A long
/// name counts if it is a managed name or an abbreviation of one (sbatch takes unambiguous
/// prefixes); short ones are read as getopt does, bundled flags first.
fn managed_option(token: &str) -> Option<&'static str> {
    if let Some(long) = token.strip_prefix("--") {
        let name = long.split('=').next().unwrap_or_default();
        if name.is_empty() {
            return None;
        }
        return MANAGED
            .iter()
            .find(|(l, _, _)| l.starts_with(name))
            .map(|(_, _, why)| *why);
    }
    let bundle = token.strip_prefix('-')?;
    for c in bundle.chars() {
        if let Some((_, _, why)) = MANAGED
            .iter()
            .find(|(_, s, _)| s.len() == 1 && s.starts_with(c))
        {
            return Some(why);
        }
        if !SHORT_FLAGS.contains(c) {
            // The rest of the token is this option's argument.
            return None;
        }
    }
    None
}

/// An extra line as it goes into the script (`#SBATCH --x=y`), or why it cannot.
pub(super) fn sbatch_line(line: &str) -> Result<String> {
    let bad = |why: &str| anyhow::anyhow!("--sbatch-line '{line}': {why}");
    if line.contains(['\n', '\r']) {
        return Err(bad("must be one line"));
    }
    let body = line.trim();
    let body = body.strip_prefix("#SBATCH").unwrap_or(body).trim();
    if !body.starts_with('-') || body.len() < 2 {
        return Err(bad("give an sbatch option such as --account=NAME"));
    }
    // sbatch reads every option of an #SBATCH line; check each one.
    for token in body.split_whitespace().filter(|t| t.starts_with('-')) {
        if let Some(why) = managed_option(token) {
            return Err(bad(&format!("runner sets this option itself ({why})")));
        }
    }
    Ok(format!("#SBATCH {body}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_time_formats() {
        assert_eq!(parse_time("30"), Ok(Some(1800)));
        assert_eq!(parse_time("10:30"), Ok(Some(630)));
        assert_eq!(parse_time("2:00:05"), Ok(Some(7205)));
        assert_eq!(parse_time("1-2"), Ok(Some(93600)));
        assert_eq!(parse_time("1-2:30"), Ok(Some(95400)));
        assert_eq!(parse_time("1-00:00:10"), Ok(Some(86410)));
        assert_eq!(parse_time("UNLIMITED"), Ok(None));
        for bad in ["", "1h", "1:2:3:4", "-5", "1-", "a:b", "0", "1-2:3:4:5"] {
            let e = parse_time(bad).unwrap_err();
            assert!(e.contains(&format!("'{bad}'")), "{bad}: {e}");
        }
    }

    #[test]
    fn memory_sizes() {
        assert_eq!(parse_mem("4G"), Ok(4096));
        assert_eq!(parse_mem("512"), Ok(512));
        assert_eq!(parse_mem("1536K"), Ok(2));
        assert!(parse_mem("4GB").unwrap_err().contains("'4GB'"));
        assert!(parse_mem("0").is_err());
    }

    fn opts() -> SlurmOptions {
        SlurmOptions::new(PathBuf::from("/opt/panda rl/runner"))
    }

    #[test]
    fn options_are_checked_and_errors_name_the_option() {
        opts().validate().unwrap();
        let err = |o: SlurmOptions| o.validate().unwrap_err().to_string();
        let mut o = opts();
        o.time = Some("4".into());
        assert!(
            err(o.clone()).starts_with("--warn-seconds: the warning 300 s"),
            "{}",
            err(o)
        );
        o.warn_seconds = 60;
        o.validate().unwrap();
        o.time = Some("4 hours".into());
        assert!(err(o).starts_with("--time: '4 hours' is not a Slurm time limit"));
        let mut o = opts();
        o.partition = Some("gpu; rm".into());
        assert!(err(o).starts_with("--partition: 'gpu; rm'"));
        let mut o = opts();
        o.cpus_per_task = 0;
        assert_eq!(err(o), "--cpus-per-task: must be at least 1");
        let mut o = opts();
        o.array_limit = Some(0);
        assert_eq!(err(o), "--array-limit: must be at least 1");
        let mut o = opts();
        o.warn_seconds = 70000;
        assert!(err(o).starts_with("--warn-seconds: must be between 1 and 65535"));
        let mut o = opts();
        o.mem = Some("lots".into());
        assert!(err(o).starts_with("--mem: 'lots'"));
        let mut o = opts();
        o.runner = PathBuf::from("runner");
        assert!(err(o).contains("must be an absolute path"));
        let mut o = opts();
        o.job_name = Some("my sweep".into());
        assert!(err(o).starts_with("--job-name: 'my sweep'"));
    }

    #[test]
    fn extra_lines_are_normalised_and_managed_options_refused() {
        assert_eq!(sbatch_line("--account=rl").unwrap(), "#SBATCH --account=rl");
        assert_eq!(
            sbatch_line("#SBATCH   --qos=short").unwrap(),
            "#SBATCH --qos=short"
        );
        assert_eq!(sbatch_line("-A rl").unwrap(), "#SBATCH -A rl");
        for (line, why) in [
            ("--array=0-3", "--array-limit"),
            ("-o x.out", "logs"),
            ("--time=10", "use --time"),
            ("#SBATCH -p gpu", "use --partition"),
            ("--no-requeue", "requeueable"),
            ("--signal=USR2@60", "--warn-seconds"),
        ] {
            let e = sbatch_line(line).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!(
                    "--sbatch-line '{line}': runner sets this option itself"
                )) && e.contains(why),
                "{line}: {e}"
            );
        }
        assert!(sbatch_line("account=rl").is_err());
        assert!(sbatch_line("--a=1\n--b=2").is_err());
    }

    #[test]
    fn short_bundled_and_abbreviated_managed_options_are_refused() {
        for line in [
            "-t60",
            "-o/x",
            "-a0-3",
            "-Jx",
            "-vt60",
            "-Hp gpu",
            "--tim=10",
            "--out=/x",
            "--account=rl --time=5",
            "#SBATCH -A rl -c4",
            "--comment=mine",
        ] {
            let e = sbatch_line(line).unwrap_err().to_string();
            assert!(e.contains("runner sets this option itself"), "{line}: {e}");
        }
        for line in [
            "-Arl",
            "-A rl",
            "--acc=rl",
            "--mem-per-cpu=2G",
            "--time-min=10",
            "-H",
            "--qos=x",
        ] {
            assert!(sbatch_line(line).is_ok(), "{line}");
        }
    }
}
