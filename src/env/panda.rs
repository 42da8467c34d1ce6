//! The Franka Panda of `mjcf/panda.xml`: the 8-dim action interface, the robot part of every
//! observation, gravity compensation, and a small IK solver for deterministic pre-grasps.
//!
//! Action (RLBench "joint velocity"): 8 numbers in [-1, 1].
//! - `a[0..7]`: joint velocity targets, `a[i] * VELOCITY_FRACTION * VELOCITY_LIMITS[i]` rad/s,
//!   tracked by MuJoCo velocity servos whose force is limited by the published torques. Near a
//!   limit the target is capped at (distance to the limit) / [`LIMIT_HORIZON`], so a joint slows
//!   down and stops at its limit (the MuJoCo limit constraint is only the backstop).
//! - `a[7]`: the gripper, read as RLBench's gripper value `(a[7] + 1) / 2` in [0, 1]:
//!   [`Gripper::Continuous`] makes it the opening of each finger, `value * 0.04` m;
//!   [`Gripper::Discrete`] (RLBench's, the paper's) opens fully at or above 0.5 and closes below.
//!   A position servo limited to 70 N tracks the target.
//!
//! One action lasts [`CONTROL_PERIOD`] = 0.05 s = [`SUBSTEPS`] physics steps of 2 ms (20 Hz).
//! Once per action, `qfrc_applied` of the robot's dofs is set to the gravity torques of the robot's
//! own links (MuJoCo 2.2 has no gravcomp attribute); it is part of the saved `State`, so
//! determinism and snapshots hold. A task whose hand holds an object adds the object's weight
//! ([`Panda::compensate_payload`]), so that a held block does not make the arm sag (velocity
//! servos alone drift at about torque / kv under a load).

use crate::env::{EnvError, Gripper};
use crate::mujoco::{Data, Model, ObjType};
use nalgebra::{Matrix3, Matrix6, Rotation3, SMatrix, SVector, UnitQuaternion, Vector3, Vector6};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

pub const ACTION_DIM: usize = 8;
/// Seconds of simulation per action (20 Hz, as RLBench).
pub const CONTROL_PERIOD: f64 = 0.05;
/// Physics steps per action; the scene timestep must be `CONTROL_PERIOD / SUBSTEPS` = 2 ms.
pub const SUBSTEPS: usize = 25;
/// Published joint velocity limits (rad/s).
pub const VELOCITY_LIMITS: [f64; 7] = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61];
/// |a| = 1 commands this fraction of a joint's velocity limit (about 1.1-1.3 rad/s, close to
/// RLBench's 1 rad/s at |a| = 1).
pub const VELOCITY_FRACTION: f64 = 0.5;
/// Near a joint limit the velocity target is capped at (distance to the limit) / this horizon,
/// so that a joint approaching its limit slows down and stops at it (s).
pub const LIMIT_HORIZON: f64 = 2.0 * CONTROL_PERIOD;
/// Maximum opening of each finger (m).
pub const FINGER_MAX: f64 = 0.04;
/// The "ready" pose every task starts from: TCP at (0.3069, 0, 0.4869), gripper pointing down.
pub const HOME: [f64; 7] = [
    0.0,
    -FRAC_PI_4,
    0.0,
    -3.0 * FRAC_PI_4,
    0.0,
    FRAC_PI_2,
    FRAC_PI_4,
];

/// The robot part of every observation, in order.
pub const ROBOT_OBS_LAYOUT: [(&str, usize); 5] = [
    ("joint_pos", 7),
    ("joint_vel", 7),
    ("finger_opening", 1),
    ("tcp_pos", 3),
    ("tcp_quat_wxyz", 4),
];
pub const ROBOT_OBS_DIM: usize = 22;

/// Row-major 3x3 orientation of a gripper pointing straight down (hand z = world -z), turned by
/// `yaw` about world z from the home orientation (hand x = world x, closing axis y = world -y).
pub fn down_orientation(yaw: f64) -> [f64; 9] {
    tilted_orientation(yaw, 0.0)
}

/// [`down_orientation`] tilted by `pitch` about the closing axis, the hand axis leaning towards
/// the hand's x direction (pitch pi/2: horizontal, pointing along (cos yaw, sin yaw, 0)).
pub fn tilted_orientation(yaw: f64, pitch: f64) -> [f64; 9] {
    let (s, c) = yaw.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    // Columns: hand x = (cp c, cp s, sp), hand y = (s, -c, 0), hand z = (sp c, sp s, -cp).
    [cp * c, s, sp * c, cp * s, -c, sp * s, sp, 0.0, -cp]
}

/// Names, ids and scratch space for the robot in a loaded scene.
pub struct Panda {
    nv: usize,
    qpos_adr: [usize; 7],
    dof_adr: [usize; 7],
    ranges: [[f64; 2]; 7],
    finger_qpos: [usize; 2],
    finger_dof: [usize; 2],
    arm_actuators: [usize; 7],
    gripper_actuator: usize,
    tcp: usize,
    hand: usize,
    pads: [usize; 2],
    finger_bodies: [usize; 2],
    /// (COM site, link mass) for gravity compensation.
    com_sites: Vec<(usize, f64)>,
    gravity: [f64; 3],
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    gripper_mode: Gripper,
}

const LINKS: [&str; 10] = [
    "link1",
    "link2",
    "link3",
    "link4",
    "link5",
    "link6",
    "link7",
    "hand",
    "finger_left",
    "finger_right",
];

impl Panda {
    /// Finds the robot in `model`; checks that the timestep matches [`SUBSTEPS`].
    pub fn new(model: &Model) -> Result<Panda, EnvError> {
        let expected = CONTROL_PERIOD / SUBSTEPS as f64;
        if (model.timestep() - expected).abs() > 1e-12 {
            return Err(EnvError::Invalid(format!(
                "{}: timestep is {} s, the Panda's action interface needs {expected} s \
                 ({SUBSTEPS} substeps per {CONTROL_PERIOD} s action)",
                model.source(),
                model.timestep()
            )));
        }
        let joint = |name: &str| model.id(ObjType::Joint, name);
        let mut qpos_adr = [0; 7];
        let mut dof_adr = [0; 7];
        let mut ranges = [[0.0; 2]; 7];
        let mut arm_actuators = [0; 7];
        for i in 0..7 {
            let name = format!("joint{}", i + 1);
            let j = joint(&name)?;
            qpos_adr[i] = model.jnt_qposadr(j);
            dof_adr[i] = model.jnt_dofadr(j);
            ranges[i] = model.jnt_range(j).ok_or_else(|| {
                EnvError::Invalid(format!("{}: joint {name} has no range", model.source()))
            })?;
            arm_actuators[i] = model.id(ObjType::Actuator, &name)?;
        }
        let (fl, fr) = (joint("finger_left")?, joint("finger_right")?);
        let mut com_sites = Vec::with_capacity(LINKS.len());
        for link in LINKS {
            let body = model.id(ObjType::Body, link)?;
            let site = model.id(ObjType::Site, &format!("{link}_com"))?;
            com_sites.push((site, model.body_mass(body)));
        }
        let nv = model.nv();
        Ok(Panda {
            nv,
            qpos_adr,
            dof_adr,
            ranges,
            finger_qpos: [model.jnt_qposadr(fl), model.jnt_qposadr(fr)],
            finger_dof: [model.jnt_dofadr(fl), model.jnt_dofadr(fr)],
            arm_actuators,
            gripper_actuator: model.id(ObjType::Actuator, "gripper")?,
            tcp: model.id(ObjType::Site, "tcp")?,
            hand: model.id(ObjType::Body, "hand")?,
            pads: [
                model.id(ObjType::Geom, "pad_left")?,
                model.id(ObjType::Geom, "pad_right")?,
            ],
            finger_bodies: [
                model.id(ObjType::Body, "finger_left")?,
                model.id(ObjType::Body, "finger_right")?,
            ],
            com_sites,
            gravity: model.gravity(),
            jacp: vec![0.0; 3 * nv],
            jacr: vec![0.0; 3 * nv],
            gripper_mode: Gripper::Continuous,
        })
    }

    /// How `a[7]` commands the gripper.
    pub fn with_gripper(mut self, mode: Gripper) -> Panda {
        self.gripper_mode = mode;
        self
    }

    /// The finger target (m) `a[7]` commands in the gripper mode.
    pub fn gripper_target(&self, a7: f64) -> f64 {
        let value = 0.5 * (a7 + 1.0);
        match self.gripper_mode {
            Gripper::Continuous => value * FINGER_MAX,
            Gripper::Discrete if value >= 0.5 => FINGER_MAX,
            Gripper::Discrete => 0.0,
        }
    }

    pub fn tcp_site(&self) -> usize {
        self.tcp
    }
    pub fn hand_body(&self) -> usize {
        self.hand
    }
    /// The two finger pad geoms (left, right).
    pub fn pads(&self) -> [usize; 2] {
        self.pads
    }
    pub fn finger_bodies(&self) -> [usize; 2] {
        self.finger_bodies
    }
    pub fn joint_ranges(&self) -> [[f64; 2]; 7] {
        self.ranges
    }
    pub fn qpos_adr(&self) -> [usize; 7] {
        self.qpos_adr
    }
    pub fn dof_adr(&self) -> [usize; 7] {
        self.dof_adr
    }

    pub fn joint_pos(&self, data: &Data) -> [f64; 7] {
        let q = data.qpos();
        self.qpos_adr.map(|a| q[a])
    }
    pub fn joint_vel(&self, data: &Data) -> [f64; 7] {
        let v = data.qvel();
        self.dof_adr.map(|a| v[a])
    }
    /// Mean finger position (0 closed .. 0.04 m open).
    pub fn finger_opening(&self, data: &Data) -> f64 {
        let q = data.qpos();
        0.5 * (q[self.finger_qpos[0]] + q[self.finger_qpos[1]])
    }
    pub fn tcp_pos(&self, data: &Data) -> [f64; 3] {
        data.site_pos(self.tcp)
    }
    /// TCP orientation as the hand body's quaternion (w, x, y, z), as MuJoCo composes it along
    /// the chain (continuous in q; no sign canonicalisation).
    pub fn tcp_quat(&self, data: &Data) -> [f64; 4] {
        data.body_quat(self.hand)
    }
    pub fn tcp_mat(&self, data: &Data) -> [f64; 9] {
        data.site_mat(self.tcp)
    }

    /// Appends the robot observation ([`ROBOT_OBS_LAYOUT`]).
    pub fn observe_into(&self, data: &Data, out: &mut Vec<f32>) {
        out.extend(self.joint_pos(data).iter().map(|&x| x as f32));
        out.extend(self.joint_vel(data).iter().map(|&x| x as f32));
        out.push(self.finger_opening(data) as f32);
        out.extend(self.tcp_pos(data).iter().map(|&x| x as f32));
        out.extend(self.tcp_quat(data).iter().map(|&x| x as f32));
    }

    /// Puts the arm at `q`, both fingers at `finger` (m), zero robot velocity, servos holding
    /// (zero velocity targets, gripper target `finger`). Does not run forward.
    pub fn set_configuration(&self, data: &mut Data, q: &[f64; 7], finger: f64) {
        let qpos = data.qpos_mut();
        for (i, &a) in self.qpos_adr.iter().enumerate() {
            qpos[a] = q[i];
        }
        for &a in &self.finger_qpos {
            qpos[a] = finger;
        }
        let qvel = data.qvel_mut();
        for &a in self.dof_adr.iter().chain(&self.finger_dof) {
            qvel[a] = 0.0;
        }
        let ctrl = data.ctrl_mut();
        for &a in &self.arm_actuators {
            ctrl[a] = 0.0;
        }
        ctrl[self.gripper_actuator] = finger.clamp(0.0, FINGER_MAX);
    }

    /// Sets the gripper's finger target (m, clamped to 0..0.04).
    pub fn set_gripper_target(&self, data: &mut Data, finger: f64) {
        data.ctrl_mut()[self.gripper_actuator] = finger.clamp(0.0, FINGER_MAX);
    }

    /// The home pose with the gripper open.
    pub fn set_home(&self, data: &mut Data) {
        self.set_configuration(data, &HOME, FINGER_MAX);
    }

    /// Writes the controls for a clipped action; `gripper` overrides `a[7]` when the task locks
    /// the gripper (a finger target in m). Also refreshes gravity compensation.
    pub fn apply_action(
        &mut self,
        data: &mut Data,
        action: &[f64],
        gripper: Option<f64>,
    ) -> Result<(), EnvError> {
        let q = self.joint_pos(data);
        let ctrl = data.ctrl_mut();
        for i in 0..7 {
            let [lo, hi] = self.ranges[i];
            let v = action[i] * VELOCITY_FRACTION * VELOCITY_LIMITS[i];
            ctrl[self.arm_actuators[i]] =
                v.clamp((lo - q[i]) / LIMIT_HORIZON, (hi - q[i]) / LIMIT_HORIZON);
        }
        let target = gripper.unwrap_or_else(|| self.gripper_target(action[7]));
        let ctrl = data.ctrl_mut();
        ctrl[self.gripper_actuator] = target;
        self.compensate_gravity(data)
    }

    /// Sets `qfrc_applied` on the robot's dofs to cancel gravity on the robot's links.
    pub fn compensate_gravity(&mut self, data: &mut Data) -> Result<(), EnvError> {
        let nv = self.nv;
        let mut torque = [0.0; 9];
        for &(site, mass) in &self.com_sites {
            data.jac_site_into(site, &mut self.jacp, &mut self.jacr)?;
            for (k, &dof) in self.dof_adr.iter().chain(&self.finger_dof).enumerate() {
                let jtg: f64 = (0..3)
                    .map(|r| self.jacp[r * nv + dof] * self.gravity[r])
                    .sum();
                torque[k] -= mass * jtg;
            }
        }
        let applied = data.qfrc_applied_mut();
        for (k, &dof) in self.dof_adr.iter().chain(&self.finger_dof).enumerate() {
            applied[dof] = torque[k];
        }
        Ok(())
    }

    /// Adds to `qfrc_applied` of the arm's dofs the torques that carry a payload of `mass` kg
    /// whose centre of mass is at `com` (world) and which the hand holds, as a robot told its
    /// load does (Franka's end-effector load setting): J(com)^T m g, with the Jacobian of the
    /// point moving with the hand. Call after [`Panda::compensate_gravity`], which it adds to.
    pub fn compensate_payload(
        &mut self,
        data: &mut Data,
        com: [f64; 3],
        mass: f64,
    ) -> Result<(), EnvError> {
        let nv = self.nv;
        data.jac_point_into(self.hand, com, &mut self.jacp, &mut self.jacr)?;
        let mut torque = [0.0; 7];
        for (k, &dof) in self.dof_adr.iter().enumerate() {
            let jtg: f64 = (0..3)
                .map(|r| self.jacp[r * nv + dof] * self.gravity[r])
                .sum();
            torque[k] = -mass * jtg;
        }
        let applied = data.qfrc_applied_mut();
        for (k, &dof) in self.dof_adr.iter().enumerate() {
            applied[dof] += torque[k];
        }
        Ok(())
    }

    /// Lets the robot hold its pose for `actions` control periods (zero velocity targets, the
    /// gripper target unchanged, gravity compensation refreshed each period), e.g. to let a
    /// pre-grasp settle during a reset. Leaves `data` forward-computed.
    pub fn settle(&mut self, data: &mut Data, actions: usize) -> Result<(), EnvError> {
        for _ in 0..actions {
            let ctrl = data.ctrl_mut();
            for &a in &self.arm_actuators {
                ctrl[a] = 0.0;
            }
            self.compensate_gravity(data)?;
            for _ in 0..SUBSTEPS {
                data.step()?;
            }
        }
        data.forward()?;
        Ok(())
    }

    /// Whether both finger pads touch `geom` (active contacts of the last collision pass).
    pub fn pads_touch(&self, data: &Data, geom: usize) -> bool {
        let mut touching = [false; 2];
        for c in data.contacts().filter(|c| c.active) {
            for (k, &pad) in self.pads.iter().enumerate() {
                if (c.geom1 == pad && c.geom2 == geom) || (c.geom2 == pad && c.geom1 == geom) {
                    touching[k] = true;
                }
            }
        }
        touching[0] && touching[1]
    }

    /// The 6x7 TCP Jacobian (linear rows, then angular) over the arm joints. `data` must be
    /// forward-computed (or at least have current `cdof`).
    pub fn tcp_jacobian(&mut self, data: &mut Data) -> Result<SMatrix<f64, 6, 7>, EnvError> {
        data.jac_site_into(self.tcp, &mut self.jacp, &mut self.jacr)?;
        let nv = self.nv;
        let mut j = SMatrix::<f64, 6, 7>::zeros();
        for (c, &dof) in self.dof_adr.iter().enumerate() {
            for r in 0..3 {
                j[(r, c)] = self.jacp[r * nv + dof];
                j[(r + 3, c)] = self.jacr[r * nv + dof];
            }
        }
        Ok(j)
    }

    /// Damped least-squares IK for the TCP: moves the arm part of `data.qpos` from its current
    /// value to a configuration with the TCP at `pos` and orientation `rot` (row-major). Joint
    /// ranges are respected. Returns the final (position, angle) error; `data` is left
    /// forward-computed. Deterministic: same start, same result.
    pub fn solve_ik(
        &mut self,
        data: &mut Data,
        pos: [f64; 3],
        rot: [f64; 9],
        iterations: usize,
    ) -> Result<(f64, f64), EnvError> {
        let target_rot = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(&rot));
        let mut err = (f64::INFINITY, f64::INFINITY);
        for _ in 0..iterations {
            data.forward()?;
            let e = pose_error(&self.tcp_pos(data), &self.tcp_mat(data), &pos, &target_rot);
            err = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
            if err.0 < 1e-5 && err.1 < 1e-4 {
                break;
            }
            let j = self.tcp_jacobian(data)?;
            let damping = 1e-4;
            let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * damping;
            let Some(y) = jjt.lu().solve(&e) else {
                break;
            };
            let dq: SVector<f64, 7> = j.transpose() * y;
            let step = (dq.norm() / 0.3).max(1.0);
            if !dq.iter().all(|x| x.is_finite()) {
                break;
            }
            let qpos = data.qpos_mut();
            for i in 0..7 {
                let a = self.qpos_adr[i];
                let [lo, hi] = self.ranges[i];
                qpos[a] = (qpos[a] + dq[i] / step).clamp(lo, hi);
            }
        }
        data.forward()?;
        let e = pose_error(&self.tcp_pos(data), &self.tcp_mat(data), &pos, &target_rot);
        if e.fixed_rows::<3>(0).norm() < err.0 {
            err = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        }
        Ok(err)
    }
}

/// Twist error (linear, angular as a rotation vector) taking the TCP from its pose to the target.
pub fn pose_error(
    pos: &[f64; 3],
    mat: &[f64; 9],
    target_pos: &[f64; 3],
    target_rot: &Rotation3<f64>,
) -> Vector6<f64> {
    let current = Rotation3::from_matrix_unchecked(Matrix3::from_row_slice(mat));
    let delta = UnitQuaternion::from_rotation_matrix(&(target_rot * current.inverse()));
    let w = delta.scaled_axis();
    let p = Vector3::from(*target_pos) - Vector3::from(*pos);
    Vector6::new(p[0], p[1], p[2], w[0], w[1], w[2])
}

/// Row-major product `a * b` of two row-major 3x3 matrices.
pub fn mat_mul(a: &[f64; 9], b: &[f64; 9]) -> [f64; 9] {
    std::array::from_fn(|k| {
        let (i, j) = (k / 3, k % 3);
        (0..3).map(|m| a[3 * i + m] * b[3 * m + j]).sum()
    })
}

/// Row-major rotation by `angle` about the unit `axis`.
pub fn axis_rotation(axis: [f64; 3], angle: f64) -> [f64; 9] {
    let r = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle);
    std::array::from_fn(|k| r[(k / 3, k % 3)])
}
