//! Versions of everything a result depends on, and checks of the machine's libraries.

pub use crate::store::run_folder::Versions;

pub const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Clock ticks per second of `/proc/<pid>/stat`'s times (USER_HZ, 100 on Linux).
const USER_HZ: f64 = 100.0;

/// The CPU time (user + system, all threads) process `pid` has used so far, from
/// `/proc/<pid>/stat`, in 1/100 s steps; None where that cannot be read.
pub fn process_cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the command name (which may hold spaces), from field 3 (state) on:
    // utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 1..];
    let mut fields = rest.split_whitespace().skip(11);
    let user: f64 = fields.next()?.parse().ok()?;
    let system: f64 = fields.next()?.parse().ok()?;
    Some((user + system) / USER_HZ)
}

/// A run's CPU time, charged lap by lap: the CPU a process used since the last lap.
#[derive(Debug)]
pub struct CpuMeter {
    pid: u32,
    mark: Option<f64>,
}

impl CpuMeter {
    /// Counts from now.
    pub fn start(pid: u32) -> CpuMeter {
        CpuMeter {
            pid,
            mark: process_cpu_seconds(pid),
        }
    }

    /// Counts from the process's start (a child just spawned).
    pub fn from_process_start(pid: u32) -> CpuMeter {
        CpuMeter {
            pid,
            mark: Some(0.0),
        }
    }

    /// Adds the CPU seconds since the last lap to `total`. A clock that cannot be read now
    /// leaves the lap to the next charge; one never read makes the total unknown, and an
    /// unknown total (from a checkpoint older than the field) stays unknown.
    pub fn charge(&mut self, total: &mut Option<f64>) {
        let Some(now) = process_cpu_seconds(self.pid) else {
            return;
        };
        *total = match (*total, self.mark) {
            (Some(t), Some(m)) => Some(t + (now - m).max(0.0)),
            _ => None,
        };
        self.mark = Some(now);
    }
}
pub const GIT_COMMIT: &str = env!("PANDA_RL_GIT_COMMIT");

/// Shared libraries mapped into this process whose file name starts with `prefix`.
fn mapped_libraries(prefix: &str) -> Vec<String> {
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap_or_default();
    let mut found: Vec<String> = maps
        .lines()
        .filter_map(|l| l.split_whitespace().nth(5))
        .filter(|p| p.rsplit('/').next().is_some_and(|f| f.starts_with(prefix)))
        .map(str::to_string)
        .collect();
    found.dedup();
    found
}

/// The LibTorch library that is loaded: its own version (from the file name) and, when dpkg
/// owns the file, the Debian package's, e.g. "1.13.0 (Debian libtorch1.13 1.13.1+dfsg-4)".
/// Looked up once per process (two `dpkg-query` calls): a run records it, `--version` and
/// `versions` print it.
pub fn libtorch_version() -> String {
    static VERSION: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    VERSION.get_or_init(look_up_libtorch_version).clone()
}

/// Makes sure LibTorch is loaded and initialised.
fn touch_libtorch() {
    let _ = tch::Tensor::zeros(&[1], (tch::Kind::Float, tch::Device::Cpu));
}

fn look_up_libtorch_version() -> String {
    touch_libtorch();
    let Some(path) = mapped_libraries("libtorch_cpu.so").into_iter().next() else {
        return "unknown".into();
    };
    let own = path
        .rsplit_once("libtorch_cpu.so.")
        .map_or("unknown", |(_, v)| v)
        .to_string();
    match debian_package_of(&path) {
        Some((package, version)) => format!("{own} (Debian {package} {version})"),
        None => own,
    }
}

/// The Debian package that owns `path`, and its version.
fn debian_package_of(path: &str) -> Option<(String, String)> {
    let query = |args: &[&str]| {
        let out = std::process::Command::new("dpkg-query")
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()?;
        out.status
            .success()
            .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    let owner = query(&["-S", path])?;
    let package = owner.split(':').next()?.trim().to_string();
    let version = query(&["-W", "-f=${Version}", &package])?;
    (!version.is_empty()).then_some((package, version))
}

/// The BLAS library LibTorch resolved to (Debian's alternatives pick it).
pub fn blas_library() -> String {
    touch_libtorch();
    mapped_libraries("libblas.so")
        .into_iter()
        .chain(mapped_libraries("libopenblas"))
        .next()
        .unwrap_or_else(|| "none".into())
}

/// Whether the loaded BLAS is Debian's slow reference implementation.
pub fn is_reference_blas(path: &str) -> bool {
    path.contains("/blas/libblas.so")
}

/// A warning to print when the reference BLAS is loaded.
pub fn blas_warning() -> Option<String> {
    let blas = blas_library();
    is_reference_blas(&blas).then(|| {
        format!(
            "LibTorch is using the reference BLAS ({blas}), about 30x slower than OpenBLAS: \
             install libopenblas0-openmp (scripts/setup.sh does it)"
        )
    })
}

pub fn versions() -> Versions {
    Versions {
        panda_rl: CRATE_VERSION.to_string(),
        git_commit: GIT_COMMIT.to_string(),
        mujoco: crate::mujoco::version_string(),
        libtorch: libtorch_version(),
        blas: blas_library(),
        cpu: cpu_paths(),
        python: None,
    }
}

/// "rbf kernel <path>; bf16 <hardware>; blas threads <n>; blas core <core>": what a run's
/// arithmetic ran on.
pub fn cpu_paths() -> String {
    format!(
        "rbf kernel {}; bf16 {}; blas threads {}; blas core {}",
        crate::agent::nn::rbf_kernel::KernelPath::detect().name(),
        bf16_hardware(),
        blas_threads(),
        blas_core()
    )
}

/// The environment variable that makes OpenBLAS use one CPU's kernels instead of the widest
/// this CPU has; they round differently, so it changes a run's bytes.
pub const BLAS_CORE_VAR: &str = "OPENBLAS_CORETYPE";

/// "blas core NAME" as this process's environment forced it ("auto" when OpenBLAS picks), in
/// [`BLAS_CORES`]' spelling whatever the case it was given in.
pub fn blas_core() -> String {
    match std::env::var(BLAS_CORE_VAR) {
        Ok(v) if !v.is_empty() => known_blas_core(&v).map_or(v, |(name, _)| (*name).to_string()),
        _ => "auto".into(),
    }
}

/// The x86-64 cores Debian 12's OpenBLAS 0.3.21 runs when forced to them by name
/// (`OPENBLAS_CORETYPE`, any case), each with the CPU flags its kernels use beyond SSE3, as
/// `/proc/cpuinfo` names them. OpenBLAS switches to a forced core without checking the CPU;
/// on a name it does not know (Cooperlake and SapphireRapids among them) it picks a core
/// itself, and the 32-bit names Katmai, Coppermine, Northwood, Banias and Athlon run Prescott's
/// kernels, so those are left out: the run would record a core it did not run.
pub const BLAS_CORES: &[(&str, &[&str])] = &[
    ("Prescott", &[]),
    ("Atom", &["ssse3"]),
    ("Core2", &["ssse3"]),
    ("Penryn", &["sse4_1"]),
    ("Dunnington", &["sse4_1"]),
    ("Nehalem", &["sse4_2"]),
    ("Opteron", &[]),
    ("Opteron_SSE3", &[]),
    ("Barcelona", &["sse4a"]),
    ("Nano", &["ssse3"]),
    ("Sandybridge", &["avx"]),
    ("Bobcat", &["ssse3", "sse4a"]),
    ("Bulldozer", &["avx", "fma4"]),
    ("Piledriver", &["avx", "fma4", "fma"]),
    ("Steamroller", &["avx", "fma4", "fma"]),
    ("Excavator", &["avx2", "fma4", "fma"]),
    ("Haswell", &["avx2", "fma"]),
    ("Zen", &["avx2", "fma"]),
    (
        "SkylakeX",
        &[
            "avx2", "fma", "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl",
        ],
    ),
];

/// The [`BLAS_CORES`] entry OpenBLAS matches `core` to (its comparison ignores case).
fn known_blas_core(core: &str) -> Option<&'static (&'static str, &'static [&'static str])> {
    BLAS_CORES
        .iter()
        .find(|(name, _)| name.eq_ignore_ascii_case(core))
}

/// Whether OpenBLAS can run `core` (a value of `OPENBLAS_CORETYPE`) on a CPU with `flags`:
/// an error names what is wrong. Empty means unset.
pub fn check_blas_core_on(core: &str, flags: &[&str]) -> Result<(), String> {
    if core.is_empty() {
        return Ok(());
    }
    let Some((name, needs)) = known_blas_core(core) else {
        let known: Vec<&str> = BLAS_CORES.iter().map(|(n, _)| *n).collect();
        return Err(format!(
            "{BLAS_CORE_VAR}={core} is not a core OpenBLAS 0.3.21 runs under that name: it would \
             run another while the run recorded '{core}'. Known: {}; or unset it to let OpenBLAS \
             pick",
            known.join(", ")
        ));
    };
    if flags.is_empty() {
        // No flags line to judge by (an unreadable /proc/cpuinfo): OpenBLAS decides.
        return Ok(());
    }
    let missing: Vec<&str> = needs
        .iter()
        .copied()
        .filter(|f| !flags.contains(f))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    Err(format!(
        "{BLAS_CORE_VAR}={core}: OpenBLAS's {name} kernels need the CPU features {}, which this \
         CPU lacks (no {} in /proc/cpuinfo): they would stop at the first matrix product with \
         an illegal instruction. Force a core this CPU has (Haswell needs avx2 and fma) or unset \
         {BLAS_CORE_VAR}",
        needs.join(", "),
        missing.join(", ")
    ))
}

/// [`check_blas_core_on`] for this process's `OPENBLAS_CORETYPE` and this CPU (x86-64 only).
pub fn check_blas_core() -> Result<(), String> {
    let Ok(core) = std::env::var(BLAS_CORE_VAR) else {
        return Ok(());
    };
    if !cfg!(target_arch = "x86_64") {
        return Ok(());
    }
    let flags = cpu_flags();
    check_blas_core_on(&core, &flags.iter().map(String::as_str).collect::<Vec<_>>())
}

/// The first CPU's flags from `/proc/cpuinfo` (empty where it cannot be read).
pub fn cpu_flags() -> Vec<String> {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    cpuinfo
        .lines()
        .find(|l| l.starts_with("flags"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, f)| f.split_whitespace().map(str::to_string).collect())
        .unwrap_or_default()
}

/// The CPU's bf16 matrix support LibTorch's oneDNN can use: "AMX-BF16", "AVX512-BF16" or
/// "none (emulated)".
pub fn bf16_hardware() -> &'static str {
    if cfg!(target_arch = "x86_64") {
        let flags = cpu_flags();
        let has = |f: &str| flags.iter().any(|x| x == f);
        if has("amx_bf16") {
            return "AMX-BF16";
        }
        if has("avx512_bf16") {
            return "AVX512-BF16";
        }
    }
    "none (emulated)"
}

/// The environment variable OpenBLAS reads its thread count from, once, when it is loaded.
pub const BLAS_THREADS_VAR: &str = "OPENBLAS_NUM_THREADS";

/// Restarts this process with single-threaded OpenBLAS unless it already is. Debian's pthread
/// OpenBLAS (what `update-alternatives` picks when both variants are installed) ignores
/// LibTorch's thread setting and starts one thread per core: the layer products then split
/// differently with the core count (different bytes for the same seed) and its idle threads
/// spin against the sweep's other runs. The count is fixed at load time, so only a new
/// process can change it; `exec` keeps the pid. Returns only if the restart failed.
pub fn pin_blas_threads() {
    use std::os::unix::process::CommandExt;
    if std::env::var_os(BLAS_THREADS_VAR).is_some_and(|v| v == "1") {
        return;
    }
    let mut args = std::env::args_os();
    let argv0 = args.next().unwrap_or_default();
    let err = match std::env::current_exe() {
        Ok(exe) => std::process::Command::new(exe)
            .arg0(argv0)
            .args(args)
            .env(BLAS_THREADS_VAR, "1")
            .exec(),
        Err(e) => e,
    };
    eprintln!("warning: could not restart with {BLAS_THREADS_VAR}=1 ({err}); BLAS may use several threads");
}

/// "blas threads N" as this process's environment set it ("default" when unset).
pub fn blas_threads() -> String {
    std::env::var(BLAS_THREADS_VAR).unwrap_or_else(|_| "default".into())
}

/// One LibTorch thread per process unless `threads` or `PANDA_RL_TORCH_THREADS` says
/// otherwise. LibTorch accepts its inter-op setting once per process: later calls only change
/// the intra-op thread count.
pub fn configure_torch_threads(threads: Option<usize>) {
    static INTEROP: std::sync::Once = std::sync::Once::new();
    let n = threads
        .or_else(|| std::env::var("PANDA_RL_TORCH_THREADS").ok()?.parse().ok())
        .unwrap_or(1)
        .max(1);
    tch::set_num_threads(n as i32);
    INTEROP.call_once(|| tch::set_num_interop_threads(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_blas_is_told_apart_from_optimised_ones() {
        assert!(is_reference_blas(
            "/usr/lib/x86_64-linux-gnu/blas/libblas.so.3.11.0"
        ));
        assert!(!is_reference_blas(
            "/usr/lib/x86_64-linux-gnu/openblas-openmp/libblas.so.3"
        ));
        assert!(!is_reference_blas(
            "/usr/lib/x86_64-linux-gnu/blis-openmp/libblas.so.3"
        ));
        // What this process loaded is recorded with every run.
        assert_ne!(blas_library(), "");
        let torch = libtorch_version();
        assert!(torch.starts_with("1.13."), "{torch}");
        if std::path::Path::new("/var/lib/dpkg/status").exists() {
            assert!(torch.contains("(Debian libtorch1.13 1.13.1"), "{torch}");
        }
    }
}

#[cfg(test)]
mod blas_core_tests {
    use super::*;

    const ZEN5: &[&str] = &[
        "sse4_2", "avx", "avx2", "fma", "avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl",
    ];
    const EPYC_AVX2: &[&str] = &["sse4_2", "avx", "avx2", "fma"];

    #[test]
    fn a_forced_core_must_be_one_openblas_knows_and_this_cpu_runs() {
        for ok in [
            "",
            "Haswell",
            "haswell",
            "ZEN",
            "SkylakeX",
            "skylakex",
            "Sandybridge",
        ] {
            assert_eq!(check_blas_core_on(ok, ZEN5), Ok(()), "{ok}");
        }
        assert_eq!(check_blas_core_on("Haswell", EPYC_AVX2), Ok(()));
        let e = check_blas_core_on("SkylakeX", EPYC_AVX2).unwrap_err();
        assert!(e.starts_with("OPENBLAS_CORETYPE=SkylakeX: "), "{e}");
        assert!(
            e.contains("(no avx512f, avx512cd, avx512bw, avx512dq, avx512vl in /proc/cpuinfo)"),
            "{e}"
        );
        assert!(e.contains("illegal instruction"), "{e}");
        // One missing flag is enough, and it is the one named.
        let no_vl: Vec<&str> = ZEN5.iter().copied().filter(|f| *f != "avx512vl").collect();
        let e = check_blas_core_on("SkylakeX", &no_vl).unwrap_err();
        assert!(e.contains("(no avx512vl in"), "{e}");
        assert!(check_blas_core_on("Piledriver", ZEN5)
            .unwrap_err()
            .contains("(no fma4 in"));
        for unknown in [
            "Cooperlake",
            "SapphireRapids",
            "Skylake",
            "Haswell ",
            "Katmai",
            "athlon",
        ] {
            let e = check_blas_core_on(unknown, ZEN5).unwrap_err();
            assert!(
                e.starts_with(&format!("OPENBLAS_CORETYPE={unknown} is not a core")),
                "{e}"
            );
            assert!(e.contains("Known: Prescott, Atom, "), "{e}");
            assert!(e.contains(", Haswell, Zen, SkylakeX;"), "{e}");
        }
        // Without a flags line nothing is refused for features, only for its name.
        assert_eq!(check_blas_core_on("SkylakeX", &[]), Ok(()));
        assert!(check_blas_core_on("Bogus", &[]).is_err());
    }

    #[test]
    fn this_cpu_flags_are_read() {
        let flags = cpu_flags();
        if cfg!(target_arch = "x86_64") && std::path::Path::new("/proc/cpuinfo").exists() {
            assert!(flags.iter().any(|f| f == "sse2"), "{flags:?}");
            assert!(!flags.iter().any(|f| f.contains(':')), "{flags:?}");
        }
    }
}

#[cfg(test)]
mod cpu_tests {
    use super::*;

    #[test]
    fn cpu_time_grows_with_work_and_the_meter_charges_it() {
        let pid = std::process::id();
        let before = process_cpu_seconds(pid).expect("/proc/self/stat is readable");
        let mut meter = CpuMeter::start(pid);
        // About 0.1 s or more of arithmetic, until the clock has moved by at least 0.05 s.
        let mut x = 1.0f64;
        while process_cpu_seconds(pid).unwrap() < before + 0.05 {
            for i in 0..100_000 {
                x = (x * 1.000_001 + f64::from(i)).sqrt();
            }
        }
        assert!(x.is_finite());
        let mut total = Some(1.0);
        meter.charge(&mut total);
        let charged = total.unwrap() - 1.0;
        assert!((0.05..60.0).contains(&charged), "charged {charged}");
        let mut unknown = None;
        meter.charge(&mut unknown);
        assert_eq!(unknown, None, "an unknown total stays unknown");
        assert_eq!(process_cpu_seconds(u32::MAX), None);
        // No such process: nothing to charge, the total as it was.
        let mut gone = CpuMeter::from_process_start(u32::MAX);
        let mut kept = Some(2.0);
        gone.charge(&mut kept);
        assert_eq!(kept, Some(2.0));
    }
}
