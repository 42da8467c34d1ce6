//! Resolved-rate control of the TCP through the agents' 8-dim action interface, and the
//! [`Script`] a task's oracle is written as (`env::oracle` runs them).
//!
//! [`TcpController::move_tcp`] turns a TCP waypoint into an action: resolved-rate control on
//! the TCP Jacobian (damped least squares, posture kept near home in the null space, joints at
//! a limit frozen), converted to normalised joint-velocity actions.

use super::panda::{self, Panda, HOME, VELOCITY_FRACTION, VELOCITY_LIMITS};
use super::scene;
use super::{Env, EnvError};
use crate::mujoco::{Data, Model};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, SVector, Vector6};

/// One task's scripted policy, bound to the env's model (its ids looked up once). `Send`, so
/// that an oracle moves between threads.
pub trait Script: Send {
    /// Called at the first step of every episode, before [`Script::act`].
    fn begin(&mut self, _ctl: &TcpController, _data: &Data) {}
    /// The next action for the env's current state.
    fn act(&mut self, ctl: &mut TcpController, env: &Env) -> Result<Vec<f32>, EnvError>;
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
        scene::distance(&self.panda.tcp_pos(data), p)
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
