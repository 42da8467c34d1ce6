//! The Slurm backend: a sweep as one job array.
//!
//! `submit` writes `<out>/slurm/array.sbatch` with one array task per unfinished run and
//! submits it. The array index is the run's grid index, so a task needs nothing but the sweep
//! file to find its run: it calls `runner sweep-task <out>/sweep.yaml --index <i>` ([`run_task`]),
//! which trains the run folder exactly as `runner train` does. Task logs are
//! `<out>/slurm/logs/%x_%A_%a.out` (appended across requeues); accepted submissions are
//! recorded in `<out>/slurm/submissions.jsonl`, which [`sweep_queue`] joins with `squeue` for
//! `runner sweep status`.
//!
//! Stopping: Slurm's SIGTERM (scancel, requeue, time limit) and the warning signal before the
//! time limit make the run checkpoint at the end of its current episode and exit 3; after the
//! warning the task requeues itself, and a requeued or resubmitted task resumes exactly.
//!
//! One file per job: [`options`] (the knobs), [`script`] (sbatch rendering), [`ledger`] (the
//! submission records), [`squeue`] (the scheduler's view), [`submit`], [`task`] (the array
//! task's entry point) and [`queue`] (what `sweep status` shows of the jobs).

pub mod ledger;
pub mod options;
pub mod queue;
pub mod script;
pub mod squeue;
pub mod submit;
pub mod task;

pub use ledger::{
    comment_tag, read_intents, read_submissions, reconcile, sweep_digest, Intent, SlurmDir,
    Submission,
};
pub use options::{parse_time, SlurmOptions, DEFAULT_WARN_SECONDS};
pub use queue::{queue, sweep_queue};
pub use script::{array_spec, render_script, ScriptPlan};
pub use squeue::{parse_squeue, query_scheduler, SchedulerView, TaskView};
pub use submit::{
    max_array_size, parse_max_array_size, split_arrays, submit, SubmitOutcome, SubmitReport,
    DEFAULT_MAX_ARRAY_SIZE,
};
pub use task::{run_task, TaskOutcome};
