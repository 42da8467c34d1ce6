use super::{ffi, guard, init, log_warning, MjError};
use std::ffi::{CStr, CString};
use std::os::raw::c_char;
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Arc;

/// Kinds of named model elements (a subset of `mjtObj`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjType {
    Body,
    Joint,
    Geom,
    Site,
    Camera,
    Actuator,
    Sensor,
    Key,
    Equality,
    Tendon,
}

impl ObjType {
    fn raw(self) -> i32 {
        (match self {
            ObjType::Body => ffi::mjtObj__mjOBJ_BODY,
            ObjType::Joint => ffi::mjtObj__mjOBJ_JOINT,
            ObjType::Geom => ffi::mjtObj__mjOBJ_GEOM,
            ObjType::Site => ffi::mjtObj__mjOBJ_SITE,
            ObjType::Camera => ffi::mjtObj__mjOBJ_CAMERA,
            ObjType::Actuator => ffi::mjtObj__mjOBJ_ACTUATOR,
            ObjType::Sensor => ffi::mjtObj__mjOBJ_SENSOR,
            ObjType::Key => ffi::mjtObj__mjOBJ_KEY,
            ObjType::Equality => ffi::mjtObj__mjOBJ_EQUALITY,
            ObjType::Tendon => ffi::mjtObj__mjOBJ_TENDON,
        }) as i32
    }

    pub fn label(self) -> &'static str {
        match self {
            ObjType::Body => "body",
            ObjType::Joint => "joint",
            ObjType::Geom => "geom",
            ObjType::Site => "site",
            ObjType::Camera => "camera",
            ObjType::Actuator => "actuator",
            ObjType::Sensor => "sensor",
            ObjType::Key => "keyframe",
            ObjType::Equality => "equality",
            ObjType::Tendon => "tendon",
        }
    }
}

/// Joint kinds (`mjtJoint`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointType {
    Free,
    Ball,
    Slide,
    Hinge,
}

pub(super) struct RawModel {
    pub(super) ptr: NonNull<ffi::mjModel>,
    pub(super) source: String,
}

// SAFETY: the model is never mutated after loading; MuJoCo only reads it, also from several mjData
// at once.
unsafe impl Send for RawModel {}
// SAFETY: as for Send: shared access is read-only.
unsafe impl Sync for RawModel {}

impl Drop for RawModel {
    fn drop(&mut self) {
        // SAFETY: the pointer came from mj_loadXML, is owned here and freed only here.
        unsafe { ffi::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// An immutable compiled MuJoCo model; cloning shares it.
#[derive(Clone)]
pub struct Model {
    pub(super) inner: Arc<RawModel>,
}

const ERR_LEN: usize = 1000;

impl Model {
    /// Loads and compiles an MJCF file. Warnings are logged; errors name the file.
    pub fn from_xml_file(path: impl AsRef<Path>) -> Result<Model, MjError> {
        init()?;
        let path = path.as_ref();
        let shown = path.display().to_string();
        if !path.is_file() {
            return Err(MjError::Load {
                path: shown,
                message: "no such file".into(),
            });
        }
        let c_path =
            CString::new(path.to_string_lossy().as_bytes()).map_err(|_| MjError::Load {
                path: shown.clone(),
                message: "path contains a NUL byte".into(),
            })?;
        Self::load(&c_path, std::ptr::null(), shown)
    }

    /// Compiles MJCF text. Relative includes and assets resolve against `dir` (default: the
    /// current directory); `name` is used in messages.
    pub fn from_xml_str(xml: &str, dir: Option<&Path>, name: &str) -> Result<Model, MjError> {
        init()?;
        let dir = dir.unwrap_or_else(|| Path::new("."));
        let file_name = ".panda_rl_inline_model.xml";
        let full = dir.join(file_name);
        let c_full =
            CString::new(full.to_string_lossy().as_bytes()).map_err(|_| MjError::Load {
                path: name.into(),
                message: "path contains a NUL byte".into(),
            })?;
        let c_file = CString::new(file_name).unwrap();
        let bytes = xml.as_bytes();
        // mjVFS holds ~2 MB of fixed arrays: keep it on the heap.
        // SAFETY: mjVFS is plain C data for which all-zero bytes are valid; the allocation has its
        // layout and is handed to Box once.
        let mut vfs: Box<ffi::mjVFS> = unsafe {
            let layout = std::alloc::Layout::new::<ffi::mjVFS>();
            let p = std::alloc::alloc_zeroed(layout) as *mut ffi::mjVFS;
            if p.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            Box::from_raw(p)
        };
        // SAFETY: the VFS is valid; the file index comes from mj_findFileVFS right after creating
        // a file of bytes.len() bytes, so the copy stays inside it.
        unsafe {
            ffi::mj_defaultVFS(vfs.as_mut());
            let rc = ffi::mj_makeEmptyFileVFS(vfs.as_mut(), c_file.as_ptr(), bytes.len() as i32);
            if rc != 0 {
                return Err(MjError::Load {
                    path: name.into(),
                    message: format!("cannot create in-memory file (code {rc})"),
                });
            }
            let idx = ffi::mj_findFileVFS(vfs.as_ref(), c_file.as_ptr());
            let dst = vfs.filedata[idx as usize] as *mut u8;
            std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len());
        }
        let result = Self::load(&c_full, vfs.as_ref(), name.to_string());
        // SAFETY: the VFS was initialised by mj_defaultVFS above and is not used afterwards.
        unsafe { ffi::mj_deleteVFS(vfs.as_mut()) };
        result
    }

    fn load(c_path: &CStr, vfs: *const ffi::mjVFS, shown: String) -> Result<Model, MjError> {
        let mut err = vec![0 as c_char; ERR_LEN];
        // SAFETY: the path is NUL-terminated, the VFS valid, and `err` holds ERR_LEN bytes as
        // passed.
        let ptr = guard(|| unsafe {
            ffi::mj_loadXML(c_path.as_ptr(), vfs, err.as_mut_ptr(), ERR_LEN as i32)
        })
        .map_err(|e| MjError::Load {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        // SAFETY: MuJoCo NUL-terminates the error buffer it was given (zeroed beforehand).
        let message = unsafe { CStr::from_ptr(err.as_ptr()) }
            .to_string_lossy()
            .trim()
            .to_string();
        match NonNull::new(ptr) {
            None => Err(MjError::Load {
                path: shown,
                message: if message.is_empty() {
                    "unknown error".into()
                } else {
                    message
                },
            }),
            Some(ptr) => {
                if !message.is_empty() {
                    log_warning(format!("{shown}: {message}"));
                }
                Ok(Model {
                    inner: Arc::new(RawModel { ptr, source: shown }),
                })
            }
        }
    }

    pub(super) fn raw(&self) -> &ffi::mjModel {
        // SAFETY: non-null, owned by the shared RawModel, valid while this handle lives.
        unsafe { self.inner.ptr.as_ref() }
    }

    pub(super) fn ptr(&self) -> *const ffi::mjModel {
        self.inner.ptr.as_ptr()
    }

    /// Where the model came from (a path or a name), for messages.
    pub fn source(&self) -> &str {
        &self.inner.source
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    pub fn na(&self) -> usize {
        self.raw().na as usize
    }
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    pub fn njnt(&self) -> usize {
        self.raw().njnt as usize
    }
    pub fn ngeom(&self) -> usize {
        self.raw().ngeom as usize
    }
    pub fn nsite(&self) -> usize {
        self.raw().nsite as usize
    }
    pub fn ncam(&self) -> usize {
        self.raw().ncam as usize
    }
    pub fn nmocap(&self) -> usize {
        self.raw().nmocap as usize
    }
    pub fn nkey(&self) -> usize {
        self.raw().nkey as usize
    }
    pub fn nsensor(&self) -> usize {
        self.raw().nsensor as usize
    }
    pub fn nsensordata(&self) -> usize {
        self.raw().nsensordata as usize
    }
    pub fn nuserdata(&self) -> usize {
        self.raw().nuserdata as usize
    }
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }

    fn count(&self, kind: ObjType) -> usize {
        match kind {
            ObjType::Body => self.nbody(),
            ObjType::Joint => self.njnt(),
            ObjType::Geom => self.ngeom(),
            ObjType::Site => self.nsite(),
            ObjType::Camera => self.ncam(),
            ObjType::Actuator => self.nu(),
            ObjType::Sensor => self.nsensor(),
            ObjType::Key => self.nkey(),
            ObjType::Equality => self.raw().neq as usize,
            ObjType::Tendon => self.raw().ntendon as usize,
        }
    }

    /// The id of a named element, or an error naming the kind, the name and the model.
    pub fn id(&self, kind: ObjType, name: &str) -> Result<usize, MjError> {
        let unknown = || MjError::UnknownName {
            kind: kind.label(),
            name: name.to_string(),
            model: self.source().to_string(),
        };
        let c = CString::new(name).map_err(|_| unknown())?;
        // SAFETY: valid model, NUL-terminated name.
        let id = unsafe { ffi::mj_name2id(self.ptr(), kind.raw(), c.as_ptr()) };
        if id < 0 {
            Err(unknown())
        } else {
            Ok(id as usize)
        }
    }

    /// The name of an element, if it has one.
    pub fn name(&self, kind: ObjType, id: usize) -> Option<String> {
        if id >= self.count(kind) {
            return None;
        }
        // SAFETY: valid model; id was checked against the object count above.
        let p = unsafe { ffi::mj_id2name(self.ptr(), kind.raw(), id as i32) };
        if p.is_null() {
            None
        } else {
            // SAFETY: non-null names from MuJoCo are NUL-terminated and live as long as the model.
            Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
        }
    }

    pub(super) fn check(&self, kind: ObjType, id: usize) -> Result<(), MjError> {
        let count = self.count(kind);
        if id < count {
            Ok(())
        } else {
            Err(MjError::OutOfRange {
                what: kind.label(),
                index: id,
                count,
            })
        }
    }

    fn int_at(p: *const i32, i: usize) -> i32 {
        // SAFETY: callers pass a model array and an index they checked against its length.
        unsafe { *p.add(i) }
    }

    fn num_at(p: *const f64, i: usize) -> f64 {
        // SAFETY: callers pass a model array and an index they checked against its length.
        unsafe { *p.add(i) }
    }

    /// Panics on an invalid id (ids come from [`Model::id`]).
    fn expect(&self, kind: ObjType, id: usize) {
        if let Err(e) = self.check(kind, id) {
            panic!("{e}");
        }
    }

    pub fn jnt_type(&self, j: usize) -> JointType {
        self.expect(ObjType::Joint, j);
        match Self::int_at(self.raw().jnt_type, j) as u32 {
            ffi::mjtJoint__mjJNT_FREE => JointType::Free,
            ffi::mjtJoint__mjJNT_BALL => JointType::Ball,
            ffi::mjtJoint__mjJNT_SLIDE => JointType::Slide,
            _ => JointType::Hinge,
        }
    }
    pub fn jnt_qposadr(&self, j: usize) -> usize {
        self.expect(ObjType::Joint, j);
        Self::int_at(self.raw().jnt_qposadr, j) as usize
    }
    pub fn jnt_dofadr(&self, j: usize) -> usize {
        self.expect(ObjType::Joint, j);
        Self::int_at(self.raw().jnt_dofadr, j) as usize
    }
    /// The joint's range when it is limited.
    pub fn jnt_range(&self, j: usize) -> Option<[f64; 2]> {
        self.expect(ObjType::Joint, j);
        // SAFETY: j was checked against njnt by `expect` above.
        let limited = unsafe { *self.raw().jnt_limited.add(j) } != 0;
        limited.then(|| {
            [
                Self::num_at(self.raw().jnt_range, 2 * j),
                Self::num_at(self.raw().jnt_range, 2 * j + 1),
            ]
        })
    }
    /// The actuator's control range when it is limited.
    pub fn actuator_ctrlrange(&self, a: usize) -> Option<[f64; 2]> {
        self.expect(ObjType::Actuator, a);
        // SAFETY: a was checked against nu by `expect` above.
        let limited = unsafe { *self.raw().actuator_ctrllimited.add(a) } != 0;
        limited.then(|| {
            [
                Self::num_at(self.raw().actuator_ctrlrange, 2 * a),
                Self::num_at(self.raw().actuator_ctrlrange, 2 * a + 1),
            ]
        })
    }
    pub fn sensor_adr(&self, s: usize) -> usize {
        self.expect(ObjType::Sensor, s);
        Self::int_at(self.raw().sensor_adr, s) as usize
    }
    pub fn sensor_dim(&self, s: usize) -> usize {
        self.expect(ObjType::Sensor, s);
        Self::int_at(self.raw().sensor_dim, s) as usize
    }
    pub fn body_mocapid(&self, b: usize) -> Option<usize> {
        self.expect(ObjType::Body, b);
        let id = Self::int_at(self.raw().body_mocapid, b);
        (id >= 0).then_some(id as usize)
    }
    pub fn body_parentid(&self, b: usize) -> usize {
        self.expect(ObjType::Body, b);
        Self::int_at(self.raw().body_parentid, b) as usize
    }
    pub fn geom_bodyid(&self, g: usize) -> usize {
        self.expect(ObjType::Geom, g);
        Self::int_at(self.raw().geom_bodyid, g) as usize
    }
    pub fn geom_size(&self, g: usize) -> [f64; 3] {
        self.expect(ObjType::Geom, g);
        let p = self.raw().geom_size;
        [
            Self::num_at(p, 3 * g),
            Self::num_at(p, 3 * g + 1),
            Self::num_at(p, 3 * g + 2),
        ]
    }
    /// Total mass of a body (not its subtree).
    pub fn body_mass(&self, b: usize) -> f64 {
        self.expect(ObjType::Body, b);
        Self::num_at(self.raw().body_mass, b)
    }
    /// Body position relative to its parent, as compiled.
    pub fn body_pos(&self, b: usize) -> [f64; 3] {
        self.expect(ObjType::Body, b);
        let p = self.raw().body_pos;
        [
            Self::num_at(p, 3 * b),
            Self::num_at(p, 3 * b + 1),
            Self::num_at(p, 3 * b + 2),
        ]
    }
    pub fn key_qpos(&self, k: usize) -> Result<&[f64], MjError> {
        self.check(ObjType::Key, k)?;
        let nq = self.nq();
        // SAFETY: k was checked against nkey; key_qpos holds nkey x nq entries owned by the model.
        Ok(unsafe { std::slice::from_raw_parts(self.raw().key_qpos.add(k * nq), nq) })
    }
    /// Offscreen framebuffer size from `<visual><global offwidth offheight>`.
    pub fn offscreen_size(&self) -> (usize, usize) {
        let g = &self.raw().vis.global;
        (g.offwidth as usize, g.offheight as usize)
    }
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Model({}, nq={}, nv={}, nu={})",
            self.source(),
            self.nq(),
            self.nv(),
            self.nu()
        )
    }
}
