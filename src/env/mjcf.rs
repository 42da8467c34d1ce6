//! Which MJCF files a scene is made of: the scene file and everything it includes, followed
//! through `<include file="..."/>` (relative to the including file), each with a hash. A run
//! records them in `versions.json` so that a resume or a replay can tell the model changed.

use std::path::Path;

/// Hashes of the MJCF files a scene uses (the scene and everything it includes).
pub fn mjcf_hashes(scene: &str) -> Vec<(String, String)> {
    let dir = super::mjcf_dir();
    let mut out: Vec<(String, String)> = Vec::new();
    let mut todo = vec![scene.to_string()];
    while let Some(f) = todo.pop() {
        if out.iter().any(|(n, _)| *n == f) {
            continue;
        }
        let path = dir.join(&f);
        let Ok(bytes) = std::fs::read(&path) else {
            out.push((f, "missing".into()));
            continue;
        };
        let text = String::from_utf8_lossy(&bytes);
        for part in text.split("<include").skip(1) {
            if let Some(rest) = part.split("file=\"").nth(1) {
                if let Some(name) = rest.split('"').next() {
                    let base = Path::new(&f).parent().unwrap_or(Path::new(""));
                    todo.push(base.join(name).to_string_lossy().into_owned());
                }
            }
        }
        out.push((
            f,
            format!("{:016x}", crate::store::codec::hash_bytes(&bytes)),
        ));
    }
    out.sort();
    out
}

/// "file (hash -> hash), ..." for the files whose hashes differ.
pub fn describe_mjcf_change(was: &[(String, String)], now: &[(String, String)]) -> String {
    let mut out = Vec::new();
    for (f, h) in was {
        let current = now
            .iter()
            .find(|(n, _)| n == f)
            .map_or("missing", |(_, h)| h.as_str());
        if current != h {
            out.push(format!("{f}: {h} -> {current}"));
        }
    }
    for (f, h) in now {
        if !was.iter().any(|(n, _)| n == f) {
            out.push(format!("{f}: new, {h}"));
        }
    }
    out.join(", ")
}
