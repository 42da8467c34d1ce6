//! Safe MuJoCo 2.2 bindings: with `agent::simd`, the only `unsafe` code in the crate.
//!
//! MuJoCo reports fatal errors through `mju_error`, which by default prints, waits for Enter and
//! exits. [`init`] installs handlers: warnings go to stderr and to a buffer ([`take_warnings`]),
//! errors unwind as a Rust panic carrying MuJoCo's message. Calls that can fail inside MuJoCo are
//! wrapped by [`guard`], which turns that panic into [`MjError::Engine`].

#![allow(unsafe_code)]

mod data;
mod ffi;
mod model;
pub mod render;
mod state;

pub use data::{Contact, Data};
pub use model::{JointType, Model, ObjType};
pub use state::State;

use std::cell::Cell;
use std::ffi::CStr;
use std::os::raw::c_char;
use std::sync::{Mutex, Once};

/// What can go wrong talking to MuJoCo.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum MjError {
    #[error("cannot load MJCF {path}: {message}")]
    Load { path: String, message: String },
    #[error("no {kind} named '{name}' in model {model}")]
    UnknownName {
        kind: &'static str,
        name: String,
        model: String,
    },
    #[error("{what}: index {index} out of range (model has {count})")]
    OutOfRange {
        what: &'static str,
        index: usize,
        count: usize,
    },
    #[error("state does not fit this model: {0}")]
    StateMismatch(String),
    #[error("MuJoCo error: {0}")]
    Engine(String),
    #[error("offscreen rendering: {0}")]
    Render(String),
    #[error(
        "panda-rl needs MuJoCo 2.2.x, but the loaded libmujoco is version {0} \
         (install Debian's libmujoco-dev 2.2.2)"
    )]
    Version(String),
}

const PANIC_PREFIX: &str = "MuJoCo error: ";

static INIT: Once = Once::new();
static WARNINGS: Mutex<Vec<String>> = Mutex::new(Vec::new());

thread_local! {
    static GUARD_DEPTH: Cell<u32> = const { Cell::new(0) };
}

extern "C-unwind" fn on_error(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message (or null, which cstr_lossy handles).
    let text = unsafe { cstr_lossy(msg) };
    panic!("{PANIC_PREFIX}{text}");
}

extern "C-unwind" fn on_warning(msg: *const c_char) {
    // SAFETY: as in `on_error`.
    let text = unsafe { cstr_lossy(msg) };
    log_warning(text);
}

pub(crate) fn log_warning(text: String) {
    eprintln!("warning: MuJoCo: {text}");
    let mut w = WARNINGS.lock().unwrap_or_else(|e| e.into_inner());
    if w.len() >= 1000 {
        w.remove(0);
    }
    w.push(text);
}

unsafe fn cstr_lossy(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

/// Installs the error and warning handlers (once) and checks the library version.
pub fn init() -> Result<(), MjError> {
    // SAFETY: the handler globals are written once, before any other MuJoCo call of this process
    // (Once), and the handlers match MuJoCo's signature.
    INIT.call_once(|| unsafe {
        // The handlers unwind, so they are installed under the unwinding ABI that the bindings use.
        ffi::mju_user_error = Some(on_error);
        ffi::mju_user_warning = Some(on_warning);
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let guarded = GUARD_DEPTH.with(|d| d.get() > 0);
            let from_mujoco = info
                .payload()
                .downcast_ref::<String>()
                .is_some_and(|s| s.starts_with(PANIC_PREFIX));
            if !(guarded && from_mujoco) {
                default_hook(info);
            }
        }));
    });
    let v = version();
    if v / 10 != 22 {
        return Err(MjError::Version(version_string()));
    }
    Ok(())
}

/// `mj_version()`, e.g. 222 for 2.2.2.
pub fn version() -> i32 {
    // SAFETY: no arguments, no preconditions.
    unsafe { ffi::mj_version() }
}

/// "2.2.2".
pub fn version_string() -> String {
    let v = version();
    format!("{}.{}.{}", v / 100, (v / 10) % 10, v % 10)
}

/// Warnings MuJoCo reported since the last call (oldest first).
pub fn take_warnings() -> Vec<String> {
    std::mem::take(&mut *WARNINGS.lock().unwrap_or_else(|e| e.into_inner()))
}

/// Runs `f`, turning a MuJoCo error raised inside it into [`MjError::Engine`].
pub fn guard<T>(f: impl FnOnce() -> T) -> Result<T, MjError> {
    GUARD_DEPTH.with(|d| d.set(d.get() + 1));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    GUARD_DEPTH.with(|d| d.set(d.get() - 1));
    match result {
        Ok(v) => Ok(v),
        Err(payload) => {
            let text = payload
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()));
            match text {
                Some(t) if t.starts_with(PANIC_PREFIX) => {
                    Err(MjError::Engine(t[PANIC_PREFIX.len()..].to_string()))
                }
                _ => std::panic::resume_unwind(payload),
            }
        }
    }
}

/// Provokes a MuJoCo error through `mju_error` (for tests of the handler).
pub fn raise_error_for_test(message: &str) {
    init().ok();
    let c = std::ffi::CString::new(message.replace('\0', " ")).unwrap();
    // SAFETY: both strings are NUL-terminated; the format consumes exactly one string; init()
    // installed the unwinding handler.
    unsafe { ffi::mju_error_s(c"%s".as_ptr(), c.as_ptr()) }
}
