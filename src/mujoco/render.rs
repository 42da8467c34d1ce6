//! Offscreen rendering: a headless EGL OpenGL context (Mesa's surfaceless platform, libEGL loaded
//! at run time) and MuJoCo's renderer. The offscreen size comes from the model's
//! `<visual><global offwidth offheight>`.

use super::{ffi, guard, Data, MjError, Model, ObjType};
use libloading::Library;
use std::os::raw::{c_int, c_uint, c_void};

type EglDisplay = *mut c_void;
type EglConfig = *mut c_void;
type EglContext = *mut c_void;

const EGL_PLATFORM_SURFACELESS_MESA: c_uint = 0x31DD;
const EGL_NONE: c_int = 0x3038;
const EGL_RED_SIZE: c_int = 0x3024;
const EGL_GREEN_SIZE: c_int = 0x3023;
const EGL_BLUE_SIZE: c_int = 0x3022;
const EGL_ALPHA_SIZE: c_int = 0x3021;
const EGL_DEPTH_SIZE: c_int = 0x3025;
const EGL_STENCIL_SIZE: c_int = 0x3026;
const EGL_SURFACE_TYPE: c_int = 0x3033;
const EGL_PBUFFER_BIT: c_int = 0x0001;
const EGL_RENDERABLE_TYPE: c_int = 0x3040;
const EGL_OPENGL_BIT: c_int = 0x0008;
const EGL_OPENGL_API: c_uint = 0x30A2;

struct Egl {
    _lib: Library,
    display: EglDisplay,
    context: EglContext,
    terminate: unsafe extern "C" fn(EglDisplay) -> c_uint,
    destroy_context: unsafe extern "C" fn(EglDisplay, EglContext) -> c_uint,
    make_current: MakeCurrentFn,
}

fn render_error(msg: impl Into<String>) -> MjError {
    MjError::Render(msg.into())
}

type MakeCurrentFn =
    unsafe extern "C" fn(EglDisplay, *mut c_void, *mut c_void, EglContext) -> c_uint;
type ChooseConfigFn =
    unsafe extern "C" fn(EglDisplay, *const c_int, *mut EglConfig, c_int, *mut c_int) -> c_uint;
type CreateContextFn =
    unsafe extern "C" fn(EglDisplay, EglConfig, EglContext, *const c_int) -> EglContext;

/// The EGL entry points the renderer calls.
struct EglFns {
    get_platform_display: unsafe extern "C" fn(c_uint, *mut c_void, *const isize) -> EglDisplay,
    initialize: unsafe extern "C" fn(EglDisplay, *mut c_int, *mut c_int) -> c_uint,
    choose_config: ChooseConfigFn,
    bind_api: unsafe extern "C" fn(c_uint) -> c_uint,
    create_context: CreateContextFn,
    make_current: MakeCurrentFn,
    terminate: unsafe extern "C" fn(EglDisplay) -> c_uint,
    destroy_context: unsafe extern "C" fn(EglDisplay, EglContext) -> c_uint,
    get_error: unsafe extern "C" fn() -> c_int,
}

impl EglFns {
    /// Looks each symbol up by its EGL name.
    ///
    /// # Safety
    /// The pointers are valid while `lib` stays loaded.
    unsafe fn load(lib: &Library) -> Result<EglFns, MjError> {
        macro_rules! sym {
            ($name:literal) => {
                *lib.get($name).map_err(|e| {
                    render_error(format!(
                        "libEGL lacks {}: {e}",
                        String::from_utf8_lossy($name)
                    ))
                })?
            };
        }
        Ok(EglFns {
            get_platform_display: sym!(b"eglGetPlatformDisplay"),
            initialize: sym!(b"eglInitialize"),
            choose_config: sym!(b"eglChooseConfig"),
            bind_api: sym!(b"eglBindAPI"),
            create_context: sym!(b"eglCreateContext"),
            make_current: sym!(b"eglMakeCurrent"),
            terminate: sym!(b"eglTerminate"),
            destroy_context: sym!(b"eglDestroyContext"),
            get_error: sym!(b"eglGetError"),
        })
    }

    /// Mesa's surfaceless display, initialised.
    ///
    /// # Safety
    /// `self` holds EGL's own entry points.
    unsafe fn open_display(&self) -> Result<EglDisplay, MjError> {
        let display = (self.get_platform_display)(
            EGL_PLATFORM_SURFACELESS_MESA,
            std::ptr::null_mut(),
            std::ptr::null(),
        );
        if display.is_null() {
            return Err(render_error(
                "no EGL display could be made (Mesa's surfaceless platform is unavailable: install libegl-mesa0 libgl1-mesa-dri)",
            ));
        }
        let (mut major, mut minor) = (0, 0);
        if (self.initialize)(display, &mut major, &mut minor) == 0 {
            return Err(render_error(format!(
                "eglInitialize failed (EGL error {:#x})",
                (self.get_error)()
            )));
        }
        Ok(display)
    }

    /// An 8-bit RGBA config with depth, stencil and OpenGL, preferring pbuffer support.
    ///
    /// # Safety
    /// `display` is an initialised display of these entry points.
    unsafe fn rgba_config(&self, display: EglDisplay) -> Option<EglConfig> {
        let mut config: EglConfig = std::ptr::null_mut();
        let mut n = 0;
        for surface in [EGL_PBUFFER_BIT, 0] {
            let attribs = [
                EGL_RED_SIZE,
                8,
                EGL_GREEN_SIZE,
                8,
                EGL_BLUE_SIZE,
                8,
                EGL_ALPHA_SIZE,
                8,
                EGL_DEPTH_SIZE,
                24,
                EGL_STENCIL_SIZE,
                8,
                EGL_SURFACE_TYPE,
                surface,
                EGL_RENDERABLE_TYPE,
                EGL_OPENGL_BIT,
                EGL_NONE,
            ];
            if (self.choose_config)(display, attribs.as_ptr(), &mut config, 1, &mut n) != 0 && n > 0
            {
                break;
            }
        }
        (n >= 1).then_some(config)
    }
}

impl Egl {
    fn new() -> Result<Egl, MjError> {
        // SAFETY: each symbol is looked up by its EGL name and given its EGL signature; the
        // library stays loaded inside the returned value.
        unsafe {
            let lib = Library::new("libEGL.so.1").map_err(|e| {
                render_error(format!(
                    "cannot load libEGL.so.1 ({e}): install libegl1 libegl-mesa0 libgl1-mesa-dri (scripts/setup.sh does it)"
                ))
            })?;
            let f = EglFns::load(&lib)?;
            let display = f.open_display()?;
            let Some(config) = f.rgba_config(display) else {
                (f.terminate)(display);
                return Err(render_error(
                    "no EGL config with 8-bit RGBA, depth and OpenGL",
                ));
            };
            if (f.bind_api)(EGL_OPENGL_API) == 0 {
                (f.terminate)(display);
                return Err(render_error("eglBindAPI(OpenGL) failed"));
            }
            let context =
                (f.create_context)(display, config, std::ptr::null_mut(), std::ptr::null());
            if context.is_null() {
                (f.terminate)(display);
                return Err(render_error(format!(
                    "eglCreateContext failed (EGL error {:#x})",
                    (f.get_error)()
                )));
            }
            let no_surface = std::ptr::null_mut();
            if (f.make_current)(display, no_surface, no_surface, context) == 0 {
                (f.destroy_context)(display, context);
                (f.terminate)(display);
                return Err(render_error(format!(
                    "eglMakeCurrent failed (EGL error {:#x})",
                    (f.get_error)()
                )));
            }
            Ok(Egl {
                _lib: lib,
                display,
                context,
                terminate: f.terminate,
                destroy_context: f.destroy_context,
                make_current: f.make_current,
            })
        }
    }
}

impl Drop for Egl {
    fn drop(&mut self) {
        // SAFETY: the display and context were created by this value and are released once.
        unsafe {
            (self.make_current)(
                self.display,
                std::ptr::null_mut(),
                std::ptr::null_mut(),
                std::ptr::null_mut(),
            );
            (self.destroy_context)(self.display, self.context);
            (self.terminate)(self.display);
        }
    }
}

/// Renders RGB frames of a model from its cameras. Not `Send`: the GL context is current on the
/// thread that made it.
pub struct Renderer {
    model: Model,
    scene: Box<ffi::mjvScene>,
    context: Box<ffi::mjrContext>,
    option: ffi::mjvOption,
    camera: ffi::mjvCamera,
    width: usize,
    height: usize,
    // Dropped last: the GL objects above need the context.
    _egl: Egl,
}

impl Renderer {
    pub fn new(model: &Model) -> Result<Renderer, MjError> {
        super::init()?;
        let (width, height) = model.offscreen_size();
        if width == 0 || height == 0 {
            return Err(render_error(format!(
                "{} sets no offscreen size (<visual><global offwidth offheight>)",
                model.source()
            )));
        }
        let egl = Egl::new()?;
        let mut scene: Box<ffi::mjvScene> = Box::default();
        let mut context: Box<ffi::mjrContext> = Box::default();
        let mut option = ffi::mjvOption::default();
        let mut camera = ffi::mjvCamera::default();
        // SAFETY: every pointer is to a live, exclusively borrowed struct; the model is valid and
        // the EGL context is current.
        guard(|| unsafe {
            ffi::mjv_defaultScene(scene.as_mut());
            ffi::mjv_defaultOption(&mut option);
            ffi::mjv_defaultCamera(&mut camera);
            ffi::mjr_defaultContext(context.as_mut());
            ffi::mjv_makeScene(model.ptr(), scene.as_mut(), 2000);
            ffi::mjr_makeContext(
                model.ptr(),
                context.as_mut(),
                ffi::mjtFontScale__mjFONTSCALE_150 as c_int,
            );
            ffi::mjr_setBuffer(
                ffi::mjtFramebuffer__mjFB_OFFSCREEN as c_int,
                context.as_mut(),
            );
        })?;
        if context.currentBuffer != ffi::mjtFramebuffer__mjFB_OFFSCREEN as c_int {
            return Err(render_error("the offscreen framebuffer is not supported"));
        }
        Ok(Renderer {
            model: model.clone(),
            scene,
            context,
            option,
            camera,
            width,
            height,
            _egl: egl,
        })
    }

    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// One RGB frame (row-major, top row first) from a named camera, or the free camera.
    pub fn render(&mut self, data: &Data, camera: Option<&str>) -> Result<Vec<u8>, MjError> {
        match camera {
            Some(name) => {
                let id = self.model.id(ObjType::Camera, name)?;
                self.camera.type_ = ffi::mjtCamera__mjCAMERA_FIXED as c_int;
                self.camera.fixedcamid = id as c_int;
            }
            None => {
                // SAFETY: valid model and camera.
                unsafe { ffi::mjv_defaultFreeCamera(self.model.ptr(), &mut self.camera) };
            }
        }
        let viewport = ffi::mjrRect {
            left: 0,
            bottom: 0,
            width: self.width as c_int,
            height: self.height as c_int,
        };
        let mut rgb = vec![0u8; 3 * self.width * self.height];
        let (m, d) = (self.model.ptr(), data.raw_ptr());
        let (scene, context) = (
            self.scene.as_mut() as *mut _,
            self.context.as_mut() as *mut _,
        );
        let (opt, cam) = (&self.option as *const _, &mut self.camera as *mut _);
        // SAFETY: model and data are valid and match; the scene, option, camera and context belong
        // to this renderer.
        guard(|| unsafe {
            ffi::mjv_updateScene(
                m,
                d,
                opt,
                std::ptr::null(),
                cam,
                ffi::mjtCatBit__mjCAT_ALL as c_int,
                scene,
            );
            ffi::mjr_render(viewport, scene, context);
            ffi::mjr_readPixels(rgb.as_mut_ptr(), std::ptr::null_mut(), viewport, context);
        })?;
        // OpenGL reads bottom-up.
        let row = 3 * self.width;
        let mut flipped = vec![0u8; rgb.len()];
        for (y, chunk) in rgb.chunks_exact(row).enumerate() {
            let dst = (self.height - 1 - y) * row;
            flipped[dst..dst + row].copy_from_slice(chunk);
        }
        Ok(flipped)
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // SAFETY: the context and scene were made in `new` and are freed once.
        unsafe {
            ffi::mjr_freeContext(self.context.as_mut());
            ffi::mjv_freeScene(self.scene.as_mut());
        }
    }
}
