//! Scripted controllers that solve each task through the agents' 8-dim action interface: the
//! proof that every task is solvable and that every success detector fires.
//!
//! Each oracle is a short sequence of TCP waypoints followed by resolved-rate control on the TCP
//! Jacobian ([`TcpController`]), converted to normalised joint-velocity actions. Oracles read
//! privileged state from `env.data()`. Each task's script (a [`Script`]) lives in its task file
//! and is named in the task registry ([`tasks::REGISTRY`]); this file finds it there and runs it.
//!
//! ```no_run
//! # use panda_rl::env::{Env, EnvConfig, oracle::Oracle};
//! let mut env = Env::new(&EnvConfig::new("push_button")).unwrap();
//! let mut oracle = Oracle::for_task("push_button").unwrap();
//! env.reset(7).unwrap();
//! loop {
//!     let step = env.step(&oracle.act(&env)).unwrap();
//!     if step.terminated || step.truncated { break; }
//! }
//! ```

use super::control::{Script, TcpController};
use super::tasks::{self, Bind};
use super::{Env, EnvError};

/// A scripted controller for one task.
pub struct Oracle {
    task: &'static str,
    bind: Bind,
    ctx: Option<(TcpController, Box<dyn Script>)>,
}

impl Oracle {
    /// The oracle of a task (by name), or an error naming the tasks that have one.
    pub fn for_task(name: &str) -> Result<Oracle, EnvError> {
        let entry = tasks::REGISTRY.iter().find(|t| t.name == name);
        match entry.and_then(|t| t.oracle.map(|bind| (t.name, bind))) {
            Some((task, bind)) => Ok(Oracle {
                task,
                bind,
                ctx: None,
            }),
            None => Err(EnvError::Invalid(format!(
                "no oracle for task '{name}' (oracles: {})",
                Self::tasks().join(", ")
            ))),
        }
    }

    /// Tasks with an oracle, in registry order.
    pub fn tasks() -> Vec<&'static str> {
        tasks::REGISTRY
            .iter()
            .filter(|t| t.oracle.is_some())
            .map(|t| t.name)
            .collect()
    }

    /// The next action for the env's current state. Panics if the env runs another task than
    /// the one the oracle was made for (a programming error).
    pub fn act(&mut self, env: &Env) -> Vec<f32> {
        self.try_act(env)
            .unwrap_or_else(|e| panic!("oracle for {}: {e}", self.task))
    }

    pub fn try_act(&mut self, env: &Env) -> Result<Vec<f32>, EnvError> {
        if self.ctx.is_none() {
            let script = (self.bind)(env.model())?;
            self.ctx = Some((TcpController::new(env.model())?, script));
        }
        let (ctl, script) = self.ctx.as_mut().unwrap();
        if env.steps() == 0 {
            script.begin(ctl, env.data());
        }
        script.act(ctl, env)
    }
}
