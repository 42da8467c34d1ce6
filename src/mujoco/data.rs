use super::{ffi, guard, MjError, Model, ObjType, State};
use std::ptr::NonNull;

/// A detected contact (from `mjData.contact`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    pub geom1: usize,
    pub geom2: usize,
    /// Signed distance; negative means penetration.
    pub dist: f64,
    pub pos: [f64; 3],
    /// Contact frame; the normal (from geom1 to geom2) is the first row.
    pub frame: [f64; 9],
    /// Whether the contact is active in the solver.
    pub active: bool,
}

/// Mutable simulation state for one [`Model`]. Owns its `mjData`.
pub struct Data {
    ptr: NonNull<ffi::mjData>,
    model: Model,
}

// SAFETY: mjData is plain memory owned by this value; MuJoCo keeps no thread-local state for it,
// and &mut access keeps it to one thread at a time.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_makeData/mj_copyData, is owned by this value and freed
        // only here.
        unsafe { ffi::mj_deleteData(self.ptr.as_ptr()) }
    }
}

impl Clone for Data {
    fn clone(&self) -> Self {
        // SAFETY: a null destination asks MuJoCo to allocate; the source is a valid mjData of this
        // model.
        let p = unsafe { ffi::mj_copyData(std::ptr::null_mut(), self.model.ptr(), self.raw()) };
        Data {
            ptr: NonNull::new(p).expect("mj_copyData: out of memory"),
            model: self.model.clone(),
        }
    }
}

macro_rules! slices {
    ($( $name:ident, $name_mut:ident, $field:ident, $len:expr; )*) => {
        $(
            pub fn $name(&self) -> &[f64] {
                let n = $len(&self.model);
                // SAFETY: MuJoCo allocates this array with exactly n entries for this model; the
                // borrow of self keeps it alive and unaliased by writers.
                unsafe { std::slice::from_raw_parts(self.raw().$field, n) }
            }
            pub fn $name_mut(&mut self) -> &mut [f64] {
                let n = $len(&self.model);
                // SAFETY: as above, and &mut self makes this the only reference.
                unsafe { std::slice::from_raw_parts_mut(self.raw_mut().$field, n) }
            }
        )*
    };
}

macro_rules! read_slices {
    ($( $name:ident, $field:ident, $len:expr; )*) => {
        $(
            pub fn $name(&self) -> &[f64] {
                let n = $len(&self.model);
                // SAFETY: MuJoCo allocates this array with exactly n entries for this model; the
                // borrow of self keeps it alive and unaliased by writers.
                unsafe { std::slice::from_raw_parts(self.raw().$field, n) }
            }
        )*
    };
}

impl Data {
    pub fn new(model: &Model) -> Data {
        // SAFETY: the model pointer is valid for the lifetime of `model`, which Data keeps a
        // handle to.
        let p = unsafe { ffi::mj_makeData(model.ptr()) };
        Data {
            ptr: NonNull::new(p).expect("mj_makeData: out of memory"),
            model: model.clone(),
        }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// For rendering, which only touches mjData scratch memory.
    pub(super) fn raw_ptr(&self) -> *mut ffi::mjData {
        self.ptr.as_ptr()
    }

    fn raw(&self) -> &ffi::mjData {
        // SAFETY: the pointer is non-null, owned by this value and valid until drop.
        unsafe { self.ptr.as_ref() }
    }

    fn raw_mut(&mut self) -> &mut ffi::mjData {
        // SAFETY: as above; &mut self makes the reference unique.
        unsafe { self.ptr.as_mut() }
    }

    /// Runs a MuJoCo call; on an engine error the scratch stack is released so the data stays usable.
    fn call(
        &mut self,
        f: impl FnOnce(*const ffi::mjModel, *mut ffi::mjData),
    ) -> Result<(), MjError> {
        let (m, d) = (self.model.ptr(), self.ptr.as_ptr());
        let r = guard(|| f(m, d));
        if r.is_err() {
            self.raw_mut().pstack = 0;
        }
        r
    }

    /// One physics step (`mj_step`).
    pub fn step(&mut self) -> Result<(), MjError> {
        // SAFETY: `call` passes this value's model and data pointers, both valid and matching.
        self.call(|m, d| unsafe { ffi::mj_step(m, d) })
    }

    /// Computes everything derived from the state without integrating (`mj_forward`).
    pub fn forward(&mut self) -> Result<(), MjError> {
        // SAFETY: as for mj_step.
        self.call(|m, d| unsafe { ffi::mj_forward(m, d) })
    }

    /// Kinematics only (positions of bodies, geoms and sites).
    pub fn kinematics(&mut self) -> Result<(), MjError> {
        // SAFETY: as for mj_step.
        self.call(|m, d| unsafe { ffi::mj_kinematics(m, d) })
    }

    /// Resets to the model's default state (`qpos0`, zero velocity, zero controls).
    pub fn reset(&mut self) {
        // SAFETY: valid model and data pointers of the same model.
        unsafe { ffi::mj_resetData(self.model.ptr(), self.ptr.as_ptr()) }
    }

    /// Resets to a keyframe.
    pub fn reset_keyframe(&mut self, key: usize) -> Result<(), MjError> {
        self.model.check(ObjType::Key, key)?;
        // SAFETY: valid pointers; `key` was checked against the model's keyframe count above.
        unsafe { ffi::mj_resetDataKeyframe(self.model.ptr(), self.ptr.as_ptr(), key as i32) };
        Ok(())
    }

    pub fn time(&self) -> f64 {
        self.raw().time
    }

    pub fn set_time(&mut self, t: f64) {
        self.raw_mut().time = t;
    }

    slices! {
        qpos, qpos_mut, qpos, Model::nq;
        qvel, qvel_mut, qvel, Model::nv;
        act, act_mut, act, Model::na;
        qacc_warmstart, qacc_warmstart_mut, qacc_warmstart, Model::nv;
        ctrl, ctrl_mut, ctrl, Model::nu;
        qfrc_applied, qfrc_applied_mut, qfrc_applied, Model::nv;
        xfrc_applied, xfrc_applied_mut, xfrc_applied, |m: &Model| 6 * m.nbody();
        mocap_pos, mocap_pos_mut, mocap_pos, |m: &Model| 3 * m.nmocap();
        mocap_quat, mocap_quat_mut, mocap_quat, |m: &Model| 4 * m.nmocap();
        userdata, userdata_mut, userdata, Model::nuserdata;
    }

    read_slices! {
        qacc, qacc, Model::nv;
        sensordata, sensordata, Model::nsensordata;
        actuator_force, actuator_force, Model::nu;
        qfrc_actuator, qfrc_actuator, Model::nv;
        qfrc_constraint, qfrc_constraint, Model::nv;
        xpos, xpos, |m: &Model| 3 * m.nbody();
        xquat, xquat, |m: &Model| 4 * m.nbody();
        xmat, xmat, |m: &Model| 9 * m.nbody();
        site_xpos, site_xpos, |m: &Model| 3 * m.nsite();
        site_xmat, site_xmat, |m: &Model| 9 * m.nsite();
        geom_xpos, geom_xpos, |m: &Model| 3 * m.ngeom();
        cfrc_ext, cfrc_ext, |m: &Model| 6 * m.nbody();
    }

    fn triple(s: &[f64], i: usize) -> [f64; 3] {
        [s[3 * i], s[3 * i + 1], s[3 * i + 2]]
    }

    /// World position of a site.
    pub fn site_pos(&self, site: usize) -> [f64; 3] {
        Self::triple(self.site_xpos(), site)
    }

    /// World orientation of a site, row-major 3x3.
    pub fn site_mat(&self, site: usize) -> [f64; 9] {
        let s = &self.site_xmat()[9 * site..9 * site + 9];
        s.try_into().unwrap()
    }

    /// World position of a body frame.
    pub fn body_pos(&self, body: usize) -> [f64; 3] {
        Self::triple(self.xpos(), body)
    }

    /// World orientation of a body frame as a unit quaternion (w, x, y, z).
    pub fn body_quat(&self, body: usize) -> [f64; 4] {
        let q = &self.xquat()[4 * body..4 * body + 4];
        [q[0], q[1], q[2], q[3]]
    }

    /// A sensor's values.
    pub fn sensor(&self, sensor: usize) -> Result<&[f64], MjError> {
        self.model.check(ObjType::Sensor, sensor)?;
        let (a, n) = (self.model.sensor_adr(sensor), self.model.sensor_dim(sensor));
        Ok(&self.sensordata()[a..a + n])
    }

    pub fn ncon(&self) -> usize {
        self.raw().ncon as usize
    }

    /// The contacts found by the last forward pass.
    pub fn contacts(&self) -> impl Iterator<Item = Contact> + '_ {
        let raw = self.raw();
        (0..raw.ncon as usize).map(move |i| {
            // SAFETY: i < ncon, and MuJoCo keeps ncon initialised contacts in `contact`.
            let c = unsafe { &*raw.contact.add(i) };
            Contact {
                geom1: c.geom1 as usize,
                geom2: c.geom2 as usize,
                dist: c.dist,
                pos: c.pos,
                frame: c.frame,
                active: c.exclude == 0 && c.efc_address >= 0,
            }
        })
    }

    /// Contact force and torque of contact `i` in its contact frame (`mj_contactForce`).
    pub fn contact_force(&self, i: usize) -> Result<[f64; 6], MjError> {
        if i >= self.ncon() {
            return Err(MjError::OutOfRange {
                what: "contact",
                index: i,
                count: self.ncon(),
            });
        }
        let mut f = [0.0; 6];
        // SAFETY: i was checked against ncon above; `f` has the 6 entries MuJoCo writes.
        unsafe { ffi::mj_contactForce(self.model.ptr(), self.raw(), i as i32, f.as_mut_ptr()) };
        Ok(f)
    }

    /// Both Jacobian buffers must hold 3 x nv entries.
    fn check_jacobian_buffers(&self, jacp: &[f64], jacr: &[f64]) -> Result<(), MjError> {
        let n = 3 * self.model.nv();
        if jacp.len() != n || jacr.len() != n {
            return Err(MjError::OutOfRange {
                what: "jacobian buffer length",
                index: jacp.len().min(jacr.len()),
                count: n,
            });
        }
        Ok(())
    }

    /// Translational and rotational Jacobians of a site, each 3 x nv row-major.
    pub fn jac_site_into(
        &mut self,
        site: usize,
        jacp: &mut [f64],
        jacr: &mut [f64],
    ) -> Result<(), MjError> {
        self.model.check(ObjType::Site, site)?;
        self.check_jacobian_buffers(jacp, jacr)?;
        let (jp, jr) = (jacp.as_mut_ptr(), jacr.as_mut_ptr());
        // SAFETY: `site` was checked above; jacp and jacr were checked to hold 3 x nv entries
        // each.
        self.call(|m, d| unsafe { ffi::mj_jacSite(m, d, jp, jr, site as i32) })
    }

    /// Translational and rotational Jacobians of the world point `point` moving with `body`,
    /// each 3 x nv row-major (`mj_jac`).
    pub fn jac_point_into(
        &mut self,
        body: usize,
        point: [f64; 3],
        jacp: &mut [f64],
        jacr: &mut [f64],
    ) -> Result<(), MjError> {
        self.model.check(ObjType::Body, body)?;
        self.check_jacobian_buffers(jacp, jacr)?;
        let (jp, jr, pt) = (jacp.as_mut_ptr(), jacr.as_mut_ptr(), point.as_ptr());
        // SAFETY: `body` was checked above; jacp and jacr were checked to hold 3 x nv entries
        // each; `point` is a local array of 3 that outlives the call.
        self.call(|m, d| unsafe { ffi::mj_jac(m, d, jp, jr, pt, body as i32) })
    }

    /// Like [`Data::jac_site_into`], allocating.
    pub fn jac_site(&mut self, site: usize) -> Result<(Vec<f64>, Vec<f64>), MjError> {
        let n = 3 * self.model.nv();
        let (mut p, mut r) = (vec![0.0; n], vec![0.0; n]);
        self.jac_site_into(site, &mut p, &mut r)?;
        Ok((p, r))
    }

    /// A full snapshot: restoring it continues the simulation bit for bit.
    pub fn state(&self) -> State {
        State {
            time: self.time(),
            qpos: self.qpos().to_vec(),
            qvel: self.qvel().to_vec(),
            act: self.act().to_vec(),
            qacc_warmstart: self.qacc_warmstart().to_vec(),
            ctrl: self.ctrl().to_vec(),
            qfrc_applied: self.qfrc_applied().to_vec(),
            xfrc_applied: self.xfrc_applied().to_vec(),
            mocap_pos: self.mocap_pos().to_vec(),
            mocap_quat: self.mocap_quat().to_vec(),
            userdata: self.userdata().to_vec(),
        }
    }

    /// Restores a snapshot taken from a `Data` of the same model and recomputes derived quantities.
    pub fn set_state(&mut self, s: &State) -> Result<(), MjError> {
        s.check_fits(&self.model)?;
        self.write_state(s);
        self.forward()?;
        // mj_forward normalises quaternions in qpos and overwrites the warm start: put the saved
        // values back so that the next step starts from exactly the snapshot.
        self.write_state(s);
        Ok(())
    }

    fn write_state(&mut self, s: &State) {
        self.set_time(s.time);
        self.qpos_mut().copy_from_slice(&s.qpos);
        self.qvel_mut().copy_from_slice(&s.qvel);
        self.act_mut().copy_from_slice(&s.act);
        self.qacc_warmstart_mut().copy_from_slice(&s.qacc_warmstart);
        self.ctrl_mut().copy_from_slice(&s.ctrl);
        self.qfrc_applied_mut().copy_from_slice(&s.qfrc_applied);
        self.xfrc_applied_mut().copy_from_slice(&s.xfrc_applied);
        self.mocap_pos_mut().copy_from_slice(&s.mocap_pos);
        self.mocap_quat_mut().copy_from_slice(&s.mocap_quat);
        self.userdata_mut().copy_from_slice(&s.userdata);
    }

    /// A 64-bit digest of the full state, computed without copying it.
    pub fn state_digest(&self) -> u64 {
        let mut h = super::state::Digest::new();
        h.add(&[self.time()]);
        for s in [
            self.qpos(),
            self.qvel(),
            self.act(),
            self.qacc_warmstart(),
            self.ctrl(),
            self.qfrc_applied(),
            self.xfrc_applied(),
            self.mocap_pos(),
            self.mocap_quat(),
            self.userdata(),
        ] {
            h.add(s);
        }
        h.finish()
    }
}
