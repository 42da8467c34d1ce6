//! `runner`'s commands, one file per command: its clap arguments (a `...Command` struct whose
//! doc comment is the command's about text) and its body; `main.rs` lists the commands and
//! dispatches. Each body returns the command's exit code (or an error, which `main` prints,
//! exiting 1, or 4 when another process holds the run), so tests can call it in-process as
//! well as through the binary.

pub mod bench;
pub mod collapse_check;
pub mod replay;
pub mod report;
pub mod sweep;
pub mod sweep_status;
pub mod sweep_task;
pub mod tasks;
pub mod train;
pub mod versions;

/// Writes to stdout; a closed pipe (`runner tasks | head`) is not an error.
pub fn emit(text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// A line on stdout that never fails the sweep (the terminal may be gone).
pub fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stdout(), "{line}");
}

/// A line on stderr that never fails the sweep.
pub fn note(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{line}");
}
