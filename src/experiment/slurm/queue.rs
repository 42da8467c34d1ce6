//! What `runner sweep status` shows of a sweep's Slurm jobs: the ledger's latest task of each
//! run joined with squeue's view of it, handed to the backend-neutral status table.

use super::ledger::{latest_jobs, read_submissions, sweep_digest, unique_jobs, SlurmDir};
use super::squeue::{query_scheduler, SchedulerView, TaskView};
use crate::experiment::status::{Queue, QueuedTask};
use crate::experiment::sweep::Sweep;
use std::collections::BTreeMap;

/// The Slurm side of `sweep status`: `None` when the sweep was never submitted (no ledger, so
/// squeue is not asked); else the scheduler's view of the runs (none when the ledger cannot
/// be read or holds no submission of this sweep file) and a note for under the table.
pub fn sweep_queue(sweep: &Sweep) -> Option<(Option<Queue>, String)> {
    if matches!(
        SlurmDir::new(&sweep.out).submissions().try_exists(),
        Ok(false)
    ) {
        return None;
    }
    let subs = match read_submissions(&sweep.out) {
        Ok(s) => s,
        Err(e) => return Some((None, format!("note: {e:#}: showing the run folders only\n"))),
    };
    // Indices of submissions made for another version of the sweep file name other runs.
    let digest = Some(sweep_digest(sweep.text.as_bytes()));
    let all = subs.len();
    let subs: Vec<_> = subs
        .into_iter()
        .filter(|s| Some(&s.sweep_digest) == digest.as_ref())
        .collect();
    let older = if subs.len() < all {
        format!(
            "note: {} earlier submission(s) were made for another version of {} and are not shown\n",
            all - subs.len(),
            sweep.source.display()
        )
    } else {
        String::new()
    };
    if subs.is_empty() {
        return Some((None, older));
    }
    let latest = latest_jobs(&subs);
    let view = query_scheduler(&unique_jobs(&subs));
    Some((
        Some(queue(&latest, view.as_ref().map_err(|e| format!("{e:#}")))),
        older,
    ))
}

/// The scheduler's word on each run's latest task, `latest` giving (array job id, array task
/// id) per grid index; `view` is squeue's answer, or why there is none.
pub fn queue(
    latest: &BTreeMap<usize, (String, usize)>,
    view: std::result::Result<&SchedulerView, String>,
) -> Queue {
    let mut tasks = BTreeMap::new();
    for (&index, (j, t)) in latest {
        let id = format!("{j}_{t}");
        let task = match &view {
            Err(_) => QueuedTask {
                id,
                state: "?".into(),
                bucket: "?".into(),
                active: true,
                note: None,
            },
            Ok(v) => {
                let task = v.get(&(j.clone(), *t));
                let note = task.filter(|x| x.is_held()).map(|view| {
                    format!(
                        "#{index} held: task {j}_{t} is {}: `scontrol release {j}_{t}` lets it run \
                         (or `scancel {j}_{t}`, then submit again)",
                        view.describe()
                    )
                });
                let state = task.map_or_else(|| "gone".to_string(), TaskView::describe);
                let bucket = if state.starts_with("HELD") {
                    "held".to_string()
                } else {
                    state.split(' ').next().unwrap_or_default().to_lowercase()
                };
                QueuedTask {
                    id,
                    state,
                    bucket,
                    active: task.is_some_and(TaskView::is_active),
                    note,
                }
            }
        };
        tasks.insert(index, task);
    }
    Queue {
        tasks,
        unreachable: view.err(),
        resubmit: "`runner sweep <file> --backend slurm`".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::super::squeue::parse_squeue;
    use super::*;
    use crate::experiment::status::status_table;
    use std::path::Path;

    #[test]
    fn status_joins_run_folders_with_the_scheduler() {
        let text = "name: s\nout: /nonexistent/panda-rl-status\ntasks: [point_reach]\n\
                    variants: {r: {algorithm: random}}\nseeds: 3\nepisodes: 5\n";
        let sweep = Sweep::parse(text, "s.yaml", Path::new("s.yaml"), None).unwrap();
        let latest: BTreeMap<usize, (String, usize)> =
            [(0, ("5".to_string(), 0)), (1, ("5".to_string(), 1))].into();
        let view = parse_squeue("5|0|PENDING|Priority\n");
        let table = status_table(&sweep, Some(&queue(&latest, Ok(&view))));
        let rows: Vec<&str> = table.lines().collect();
        assert!(
            rows[1].contains("new")
                && rows[1].contains("5_0")
                && rows[1].ends_with("PENDING (Priority)")
        );
        // A task the controller no longer knows has ended: it is gone.
        assert!(
            rows[2].contains("5_1") && rows[2].ends_with(" gone"),
            "{}",
            rows[2]
        );
        assert!(
            rows[3].split_whitespace().rev().take(2).all(|c| c == "-"),
            "{}",
            rows[3]
        );
        assert_eq!(rows[4], "3 runs: 3 new");
        assert_eq!(rows[5], "scheduler: 1 gone, 1 pending");
        assert!(
            rows[6].starts_with("2 unfinished run(s) without a queued or running task (1-2)"),
            "{}",
            rows[6]
        );
        // Nothing has trained: no estimate of the time left.
        assert_eq!(
            rows[7],
            "remaining: no estimate yet; 3 run(s) not estimated (no finished run of their \
             variant, no episode of their own yet)"
        );

        let table = status_table(
            &sweep,
            Some(&queue(&latest, Err("squeue not found".into()))),
        );
        assert!(
            table.lines().nth(1).unwrap().ends_with("5_0          ?"),
            "{table}"
        );
        assert!(table.contains("scheduler not reachable (squeue not found)"));
        assert!(!table.contains("without a queued"));
    }

    #[test]
    fn held_tasks_are_shown_with_the_release_command_and_count_as_queued() {
        let v = parse_squeue(
            "5|0|PENDING|JobHeldAdmin\n5|1|REQUEUE_HOLD|None\n5|2|SPECIAL_EXIT|None\n5|3|PENDING|Priority\n",
        );
        for i in 0..3 {
            let t = &v[&("5".to_string(), i)];
            assert!(t.is_held() && t.is_active(), "{t:?}");
        }
        assert!(!v[&("5".to_string(), 3)].is_held());
        assert_eq!(v[&("5".to_string(), 0)].describe(), "HELD (JobHeldAdmin)");
        assert_eq!(v[&("5".to_string(), 2)].describe(), "HELD (SPECIAL_EXIT)");
        let text = "name: s\nout: /nonexistent/panda-rl-held\ntasks: [point_reach]\n\
                    variants: {r: {algorithm: random}}\nseeds: 4\nepisodes: 5\n";
        let sweep = Sweep::parse(text, "s.yaml", Path::new("s.yaml"), None).unwrap();
        let latest: BTreeMap<usize, (String, usize)> =
            (0..4).map(|i| (i, ("5".to_string(), i))).collect();
        let table = status_table(&sweep, Some(&queue(&latest, Ok(&v))));
        assert!(table.contains("scheduler: 3 held, 1 pending"), "{table}");
        assert!(
            table.contains(
                "#1 held: task 5_1 is HELD (REQUEUE_HOLD): `scontrol release 5_1` lets it run"
            ),
            "{table}"
        );
        assert!(!table.contains("without a queued"), "{table}");
    }
}
