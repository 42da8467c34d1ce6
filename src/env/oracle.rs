//! Scripted controllers that solve each task through the agents' 8-dim action interface: the
//! proof that every task is solvable and that every success detector fires.
//!
//! Each oracle is a short sequence of TCP waypoints followed by resolved-rate control on the TCP
//! Jacobian (damped least squares, posture kept near home in the null space, joints at a limit
//! frozen), converted to normalised joint-velocity actions. Oracles read privileged state from
//! `env.data()`:
//! - reach_target: straight to the target, gripper pointing down;
//! - push_button: close the gripper, go 5 cm above the cap, descend at 8 cm/s aiming 8 mm into it;
//! - toilet_seat_down: above and behind the raised lid, down, push forward at 15 cm/s until the lid
//!   is 0.3 rad past its balance point, then back off and let it fall;
//! - open_drawer: keep the grasp orientation and pull straight out of the cabinet at 12 cm/s;
//! - pick_and_lift: keep the grasp orientation and carry the block to the sphere at 20 cm/s.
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
use crate::mujoco::{Data, ObjType};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, SVector, Vector6};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Reach,
    Button,
    Toilet,
    Drawer,
    Pick,
}

/// A scripted controller for one task.
pub struct Oracle {
    kind: Kind,
    phase: usize,
    ctx: Option<Context>,
    /// The TCP pose at the start of the episode (kept by the grasping oracles).
    start_pos: [f64; 3],
    start_rot: [f64; 9],
    /// Block centre minus TCP at the start (pick_and_lift).
    grasp_offset: [f64; 3],
}

/// Ids and scratch state, bound to the env's model on first use.
struct Context {
    ctl: TcpController,
    ids: Vec<usize>,
}

/// Resolved-rate control of the TCP through the 8-dim action interface: the building block of
/// the oracles, public for tests and scripted probes.
pub struct TcpController {
    panda: Panda,
    scratch: Data,
}

/// Resolved-rate limits.
const MAX_SPEED: f64 = 0.3;
const MAX_ANGULAR_SPEED: f64 = 1.5;
/// Fraction of the remaining error removed per action.
const GAIN: f64 = 0.6;

impl Oracle {
    /// The oracle of a task (by name), or an error naming the tasks that have one.
    pub fn for_task(name: &str) -> Result<Oracle, EnvError> {
        let kind = match name {
            "reach_target" => Kind::Reach,
            "push_button" => Kind::Button,
            "toilet_seat_down" => Kind::Toilet,
            "open_drawer" => Kind::Drawer,
            "pick_and_lift" => Kind::Pick,
            _ => {
                return Err(EnvError::Invalid(format!(
                    "no oracle for task '{name}' (oracles: {})",
                    Self::TASKS.join(", ")
                )))
            }
        };
        Ok(Oracle {
            kind,
            phase: 0,
            ctx: None,
            start_pos: [0.0; 3],
            start_rot: [0.0; 9],
            grasp_offset: [0.0; 3],
        })
    }

    /// Tasks with an oracle.
    pub const TASKS: &'static [&'static str] = &[
        "reach_target",
        "push_button",
        "toilet_seat_down",
        "open_drawer",
        "pick_and_lift",
    ];

    /// The next action for the env's current state. Panics if the env runs another task than
    /// the one the oracle was made for (a programming error).
    pub fn act(&mut self, env: &Env) -> Vec<f32> {
        self.try_act(env)
            .unwrap_or_else(|e| panic!("oracle for {:?}: {e}", self.kind))
    }

    pub fn try_act(&mut self, env: &Env) -> Result<Vec<f32>, EnvError> {
        if self.ctx.is_none() {
            self.ctx = Some(self.bind(env)?);
        }
        let ctx = self.ctx.as_mut().unwrap();
        let data = env.data();
        if env.steps() == 0 {
            self.phase = 0;
            self.start_pos = ctx.ctl.panda.tcp_pos(data);
            self.start_rot = ctx.ctl.panda.tcp_mat(data);
            if self.kind == Kind::Pick {
                let block = &data.qpos()[ctx.ids[1]..ctx.ids[1] + 3];
                self.grasp_offset = std::array::from_fn(|i| block[i] - self.start_pos[i]);
            }
        }
        let action = match self.kind {
            Kind::Reach => {
                let target = tasks::mocap_pos(data, ctx.ids[0]);
                ctx.ctl
                    .move_tcp(data, target, panda::down_orientation(0.0), MAX_SPEED, 1.0)?
            }
            Kind::Button => {
                let top = tasks::push_button::PushButton::cap_top(data, ctx.ids[0]);
                let reach = tasks::push_button::PAD_REACH;
                let above = [top[0], top[1], top[2] + reach + 0.05];
                let down = panda::down_orientation(0.0);
                if self.phase == 0 && ctx.ctl.tcp_distance(data, &above) < 0.004 {
                    self.phase = 1;
                }
                if self.phase == 0 {
                    ctx.ctl.move_tcp(data, above, down, MAX_SPEED, -1.0)?
                } else {
                    // Aim below the press point; the button's travel stops the fingers.
                    let press = [top[0], top[1], top[2] + reach - 0.008];
                    ctx.ctl.move_tcp(data, press, down, 0.08, -1.0)?
                }
            }
            Kind::Toilet => self.toilet(env)?,
            Kind::Drawer => {
                // Pull straight out of the cabinet, holding the grasp orientation; the slide's
                // end stops the drawer.
                let r = self.start_rot;
                let p = self.start_pos;
                let yaw = mocap_yaw(data, ctx.ids[0]);
                let pull = [-yaw.cos(), -yaw.sin(), 0.0];
                let target = std::array::from_fn(|i| p[i] + 0.22 * pull[i]);
                ctx.ctl.move_tcp(data, target, r, 0.12, -1.0)?
            }
            Kind::Pick => {
                let sphere = tasks::mocap_pos(data, ctx.ids[0]);
                let target = std::array::from_fn(|i| sphere[i] - self.grasp_offset[i]);
                ctx.ctl.move_tcp(data, target, self.start_rot, 0.2, -1.0)?
            }
        };
        Ok(action)
    }

    /// Behind the raised lid (seen from its hinge), push it forward past its balance point,
    /// then back off and let it fall.
    fn toilet(&mut self, env: &Env) -> Result<Vec<f32>, EnvError> {
        use tasks::toilet_seat_down::{BALANCE, HINGE, LID_THICKNESS, LID_UP};
        let ctx = self.ctx.as_mut().unwrap();
        let data = env.data();
        let m = ctx.ids[0];
        let base = tasks::mocap_pos(data, m);
        let yaw = mocap_yaw(data, m);
        let f = [yaw.cos(), yaw.sin()];
        let lid = data.qpos()[ctx.ids[1]];
        // Where the lid's back face is at the push height, in the toilet's forward coordinate.
        let push_height = 0.09;
        let (s_up, c_up) = LID_UP.sin_cos();
        let along = (push_height - LID_THICKNESS * c_up) / s_up;
        let face = HINGE[0] + along * c_up - LID_THICKNESS * s_up;
        let at = |forward: f64, up: f64| {
            [
                base[0] + forward * f[0],
                base[1] + forward * f[1],
                base[2] + HINGE[2] + up,
            ]
        };
        let behind = at(face - 0.07, push_height);
        let above_behind = at(face - 0.07, push_height + 0.15);
        let rot = panda::down_orientation(yaw);
        if self.phase == 0 && ctx.ctl.tcp_distance(data, &above_behind) < 0.01 {
            self.phase = 1;
        }
        if self.phase == 1 && ctx.ctl.tcp_distance(data, &behind) < 0.005 {
            self.phase = 2;
        }
        if self.phase == 2 && lid < BALANCE - 0.3 {
            self.phase = 3;
        }
        match self.phase {
            0 => ctx.ctl.move_tcp(data, above_behind, rot, MAX_SPEED, -1.0),
            1 => ctx.ctl.move_tcp(data, behind, rot, MAX_SPEED, -1.0),
            2 => ctx
                .ctl
                .move_tcp(data, at(face + 0.15, push_height), rot, 0.15, -1.0),
            _ => ctx.ctl.move_tcp(data, above_behind, rot, MAX_SPEED, -1.0),
        }
    }

    fn bind(&self, env: &Env) -> Result<Context, EnvError> {
        let model = env.model();
        let ids = match self.kind {
            Kind::Reach => vec![tasks::mocap_of(model, "target")?],
            Kind::Button => vec![tasks::mocap_of(model, "button_base")?],
            Kind::Toilet => {
                let lid = model.id(ObjType::Joint, "lid")?;
                vec![tasks::mocap_of(model, "toilet")?, model.jnt_qposadr(lid)]
            }
            Kind::Drawer => vec![tasks::mocap_of(model, "cabinet")?],
            Kind::Pick => {
                let block = model.id(ObjType::Joint, "block")?;
                vec![tasks::mocap_of(model, "success")?, model.jnt_qposadr(block)]
            }
        };
        Ok(Context {
            ctl: TcpController::new(model)?,
            ids,
        })
    }
}

impl TcpController {
    pub fn new(model: &crate::mujoco::Model) -> Result<TcpController, EnvError> {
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
fn mocap_yaw(data: &Data, mocap: usize) -> f64 {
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
