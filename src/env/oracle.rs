//! Scripted controllers that solve each task through the agents' 8-dim action interface: the
//! proof that every task is solvable and that every success detector fires.
//!
//! Each oracle is a short sequence of TCP waypoints followed by resolved-rate control on the TCP
//! Jacobian (damped least squares, posture kept near home in the null space, joints at a limit
//! frozen), converted to normalised joint-velocity actions. Oracles read privileged state from
//! `env.data()`. Each task's script (a [`Script`]) lives in its task file and is named in the
//! task registry ([`tasks::REGISTRY`]); this file holds what they share.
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

use super::panda::{self, Panda, HOME, VELOCITY_FRACTION, VELOCITY_LIMITS};
use super::tasks;
use super::{Env, EnvError};
use crate::mujoco::{Data, Model};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, SVector, Vector6};

/// One task's scripted policy, bound to the env's model (its ids looked up once). `Send`, so
/// that an [`Oracle`] moves between threads as before.
pub trait Script: Send {
    /// Called at the first step of every episode, before [`Script::act`].
    fn begin(&mut self, _ctl: &TcpController, _data: &Data) {}
    /// The next action for the env's current state.
    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError>;
}

/// Binds a task's script to a model: the registry's oracle entry.
pub type Bind = fn(&Model) -> Result<Box<dyn Script>, EnvError>;

/// A scripted controller for one task.
pub struct Oracle {
    task: &'static str,
    bind: Bind,
    ctx: Option<(TcpController, Box<dyn Script>)>,
}

/// Resolved-rate control of the TCP through the 8-dim action interface: the building block of
/// the oracles, public for tests and scripted probes.
pub struct TcpController {
    panda: Panda,
    scratch: Data,
}

/// Resolved-rate limits.
pub(crate) const MAX_SPEED: f64 = 0.3;
const MAX_ANGULAR_SPEED: f64 = 1.5;
/// Fraction of the remaining error removed per action.
const GAIN: f64 = 0.6;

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

impl TcpController {
    pub fn new(model: &Model) -> Result<TcpController, EnvError> {
        Ok(TcpController {
            panda: Panda::new(model)?,
            scratch: Data::new(model),
        })
    }

    pub fn panda(&self) -> &Panda {
        &self.panda
    }

    pub fn tcp_distance(&self, data: &Data, p: &[f64; 3]) -> f64 {
        tasks::distance(&self.panda.tcp_pos(data), p)
    }

    /// A normalised action moving the TCP towards `pos` with orientation `rot` (row-major) at
    /// most at `speed` m/s, with gripper command `gripper` in [-1, 1].
    pub fn move_tcp(
        &mut self,
        data: &Data,
        pos: [f64; 3],
        rot: [f64; 9],
        speed: f64,
        gripper: f64,
    ) -> Result<Vec<f32>, EnvError> {
        let target_rot = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&rot));
        let mut e = panda::pose_error(
            &self.panda.tcp_pos(data),
            &self.panda.tcp_mat(data),
            &pos,
            &target_rot,
        );
        e *= GAIN / panda::CONTROL_PERIOD;
        let mut twist = e;
        let lin = twist.fixed_rows::<3>(0).norm();
        if lin > speed {
            twist.fixed_rows_mut::<3>(0).scale_mut(speed / lin);
        }
        let ang = twist.fixed_rows::<3>(3).norm();
        if ang > MAX_ANGULAR_SPEED {
            twist
                .fixed_rows_mut::<3>(3)
                .scale_mut(MAX_ANGULAR_SPEED / ang);
        }
        let q = self.panda.joint_pos(data);
        self.scratch.qpos_mut().copy_from_slice(data.qpos());
        self.scratch.forward()?;
        let j = self.panda.tcp_jacobian(&mut self.scratch)?;
        let qdot = resolved_rate(&j, &twist, &q, &self.panda.joint_ranges());
        let mut action: Vec<f64> = (0..7)
            .map(|i| qdot[i] / (VELOCITY_FRACTION * VELOCITY_LIMITS[i]))
            .collect();
        let peak = action.iter().fold(0.0f64, |m, a| m.max(a.abs()));
        if peak > 1.0 {
            action.iter_mut().for_each(|a| *a /= peak);
        }
        action.push(gripper);
        Ok(action.into_iter().map(|a| a as f32).collect())
    }
}

/// The yaw of a mocap body whose orientation is a rotation about z.
pub(crate) fn mocap_yaw(data: &Data, mocap: usize) -> f64 {
    let q = &data.mocap_quat()[4 * mocap..4 * mocap + 4];
    2.0 * q[3].atan2(q[0])
}

/// Damped least-squares joint velocities for a TCP twist, with a null-space pull towards home.
/// A joint at a limit whose solution pushes it further is frozen and the rest re-solved.
fn resolved_rate(
    j: &SMatrix<f64, 6, 7>,
    twist: &Vector6<f64>,
    q: &[f64; 7],
    ranges: &[[f64; 2]; 7],
) -> SVector<f64, 7> {
    let mut jm = *j;
    let mut frozen = [false; 7];
    loop {
        let qdot = dls_with_posture(&jm, twist, q, &frozen);
        let mut changed = false;
        for i in 0..7 {
            let [lo, hi] = ranges[i];
            let margin = 0.02;
            let pushing_out =
                (q[i] <= lo + margin && qdot[i] < 0.0) || (q[i] >= hi - margin && qdot[i] > 0.0);
            if !frozen[i] && pushing_out {
                frozen[i] = true;
                jm.column_mut(i).fill(0.0);
                changed = true;
            }
        }
        if !changed {
            return qdot;
        }
    }
}

fn dls_with_posture(
    j: &SMatrix<f64, 6, 7>,
    twist: &Vector6<f64>,
    q: &[f64; 7],
    frozen: &[bool; 7],
) -> SVector<f64, 7> {
    let damping = 1e-3;
    let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * damping;
    let lu = jjt.lu();
    let pinv = |v: &Vector6<f64>| -> SVector<f64, 7> {
        j.transpose() * lu.solve(v).unwrap_or_else(Vector6::zeros)
    };
    let main = pinv(twist);
    let posture = SVector::<f64, 7>::from_fn(|i, _| {
        if frozen[i] {
            0.0
        } else {
            0.5 * (HOME[i] - q[i])
        }
    });
    let projected = posture - pinv(&(j * posture));
    main + projected
}
