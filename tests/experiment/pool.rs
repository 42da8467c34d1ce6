//! The local pool and the sweep file: hung children are killed after the grace period, the
//! sweep file is read once per submission.

use crate::common;

use common::*;
use panda_rl::experiment::pool::{run_local, PoolOptions, RunOutcome};
use panda_rl::experiment::sweep::Sweep;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn sweep_text(out: &std::path::Path) -> String {
    format!(
        "name: p\nout: {}\ntasks: [point_reach]\nvariants: {{r: {{algorithm: random}}}}\n\
         seeds: [0]\nepisodes: 5\nmax_steps: 20\n",
        out.display()
    )
}

#[test]
fn a_child_that_ignores_sigterm_is_killed_after_the_grace_period() {
    let d = scratch("pool_hung");
    // A stand-in for a run stuck in an episode: ignores SIGTERM, never exits by itself.
    let script = d.join("hung.sh");
    write(
        &script,
        "#!/bin/sh\ntrap '' TERM\necho $$ > \"$3/pid\"\nwhile :; do sleep 0.05; done\n",
    );
    std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755)).unwrap();
    let f = d.join("s.yaml");
    write(&f, &sweep_text(&d.join("out")));
    let sweep = Sweep::load(&f, None).unwrap();
    sweep.materialise().unwrap();
    let run = sweep.runs[0].dir.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let opts = PoolOptions {
        jobs: 1,
        progress: false,
        stop: Arc::clone(&stop),
        runner: script,
        grace: Duration::from_millis(500),
        hangup: Arc::new(AtomicBool::new(false)),
        log: d.join("out/sweep.log"),
        unattended: false,
    };
    let pid_file = run.join("pid");
    let stopper = std::thread::spawn(move || {
        let end = std::time::Instant::now() + Duration::from_secs(60);
        while !pid_file.exists() {
            assert!(std::time::Instant::now() < end, "the child never started");
            std::thread::sleep(Duration::from_millis(5));
        }
        stop.store(true, Ordering::SeqCst);
    });
    let reports = run_local(&sweep, &opts).unwrap();
    stopper.join().unwrap();
    assert_eq!(
        reports[0].outcome,
        RunOutcome::Killed {
            grace: Duration::from_millis(500)
        }
    );
    let pid = std::fs::read_to_string(run.join("pid")).unwrap();
    assert!(
        !std::path::Path::new(&format!("/proc/{}", pid.trim())).exists(),
        "the hung child still runs"
    );
    let table = panda_rl::experiment::pool::summary_table(&reports);
    assert!(
        table.contains("killed") && table.contains("did not stop within 0.5 s of SIGTERM"),
        "{table}"
    );
}

#[test]
fn the_sweep_file_is_read_once_grid_copy_and_digest_agree() {
    let d = scratch("sweep_read_once");
    let f = d.join("s.yaml");
    let original = sweep_text(&d.join("out"));
    write(&f, &original);
    let sweep = Sweep::load(&f, None).unwrap();
    // The file changes after it was read (an editor, a second user): what is written and
    // submitted still comes from the bytes the grid was built from.
    write(&f, &original.replace("seeds: [0]", "seeds: [0, 1, 2]"));
    sweep.materialise().unwrap();
    assert_eq!(
        std::fs::read_to_string(d.join("out/sweep.yaml")).unwrap(),
        original
    );
    let opts =
        panda_rl::experiment::slurm::SlurmOptions::new(std::path::PathBuf::from("/bin/true"));
    panda_rl::experiment::slurm::submit(&sweep, &opts, true).unwrap();
    let script = std::fs::read_to_string(d.join("out/slurm/array.sbatch")).unwrap();
    let digest = panda_rl::experiment::slurm::sweep_digest(original.as_bytes());
    assert!(script.contains(&format!("--digest {digest}")), "{script}");
    assert!(script.contains("#SBATCH --array=0\n"), "{script}");
}
