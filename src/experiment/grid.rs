//! Hyperparameter grids in sweep files: a variant's `grid: {lr: [1e-4, 3e-4], beta: [0.5, 1]}`
//! expands into one variant per combination, named `<variant>__lr_1e-4__beta_0.5` and so on.
//!
//! Keys are hyperparameter keys; a dotted key (`buffer.her.k`) sets a nested key, creating the
//! mappings on its way. Values are numbers, strings, booleans or lists of those (a list names
//! itself by its items joined with 'x', e.g. `256x256`). Combinations run in file order with the
//! last key varying fastest. A grid key may not also be set in the variant's `hyperparameters`
//! (one place per value).

use super::spec::is_safe_name;
use serde_yaml::{Mapping, Value};

/// The most combinations one variant's grid may expand into.
pub const MAX_COMBINATIONS: usize = 10_000;

/// One expanded combination.
#[derive(Debug, Clone, PartialEq)]
pub struct Combination {
    pub name: String,
    pub hyperparameters: Value,
    /// (grid key, value) of this combination, in grid order.
    pub values: Vec<(String, Value)>,
}

fn number_name(x: f64) -> String {
    let a = x.abs();
    if x != 0.0 && !(1e-3..1e6).contains(&a) {
        // 0.0001 -> 1e-4, 3e-5 -> 3e-5
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn scalar_name(v: &Value) -> Option<String> {
    match v {
        Value::Bool(b) => Some(b.to_string()),
        Value::Number(n) if n.is_f64() => n.as_f64().map(number_name),
        Value::Number(n) => Some(n.to_string()),
        Value::String(s) => Some(s.clone()),
        _ => None,
    }
}

/// The name part of one grid value, if it has one.
pub fn value_name(v: &Value) -> Option<String> {
    match v {
        Value::Sequence(items) if !items.is_empty() => {
            let parts: Option<Vec<String>> = items.iter().map(scalar_name).collect();
            parts.map(|p| p.join("x"))
        }
        v => scalar_name(v),
    }
}

/// Sets `path` (dotted) in `map`, creating mappings; errors if a step is not a mapping or the
/// key is already set.
fn set_path(map: &mut Mapping, path: &[&str], value: Value) -> Result<(), String> {
    let key = Value::String(path[0].to_string());
    if path.len() == 1 {
        if map.contains_key(&key) {
            return Err(
                "is also set in this variant's hyperparameters: set it in one place".into(),
            );
        }
        map.insert(key, value);
        return Ok(());
    }
    let entry = map
        .entry(key)
        .or_insert_with(|| Value::Mapping(Mapping::new()));
    match entry {
        Value::Mapping(m) => set_path(m, &path[1..], value),
        _ => Err(format!(
            "'{}' is set to a value that is not a mapping in this variant's hyperparameters",
            path[0]
        )),
    }
}

/// Expands `grid` over the base `hyperparameters` of variant `variant`. Errors are
/// (key under the variant, message), e.g. ("grid.lr", "give at least one value").
pub fn expand(
    variant: &str,
    hyperparameters: Option<&Value>,
    grid: &Mapping,
) -> Result<Vec<Combination>, (String, String)> {
    if grid.is_empty() {
        return Err(("grid".into(), "give at least one key".into()));
    }
    let base = match hyperparameters {
        None | Some(Value::Null) => Mapping::new(),
        Some(Value::Mapping(m)) => m.clone(),
        Some(_) => {
            return Err((
                "hyperparameters".into(),
                "must be a mapping when the variant has a grid".into(),
            ))
        }
    };
    let mut axes: Vec<(String, Vec<(Value, String)>)> = Vec::new();
    let mut total = 1usize;
    for (k, vs) in grid {
        let Some(key) = k.as_str() else {
            return Err(("grid".into(), "keys must be strings".into()));
        };
        let at = format!("grid.{key}");
        if key.split('.').any(str::is_empty) {
            return Err((at, "is not a key (empty part between dots)".into()));
        }
        let Value::Sequence(values) = vs else {
            return Err((at, "give a list of values, e.g. [1e-4, 3e-4]".into()));
        };
        if values.is_empty() {
            return Err((at, "give at least one value".into()));
        }
        let mut named = Vec::new();
        for (i, v) in values.iter().enumerate() {
            let Some(n) = value_name(v) else {
                return Err((
                    format!("{at}[{i}]"),
                    "grid values must be numbers, strings, booleans or lists of them".into(),
                ));
            };
            if !is_safe_name(&n) {
                return Err((
                    format!("{at}[{i}]"),
                    format!(
                        "'{n}' names a folder: use letters, digits, '_', '-' or '.' in grid values"
                    ),
                ));
            }
            if named.iter().any(|(_, m)| m == &n) {
                return Err((format!("{at}[{i}]"), format!("'{n}' is listed twice")));
            }
            named.push((v.clone(), n));
        }
        total = total.saturating_mul(named.len());
        axes.push((key.to_string(), named));
    }
    if total > MAX_COMBINATIONS {
        return Err((
            "grid".into(),
            format!("{total} combinations is more than {MAX_COMBINATIONS}"),
        ));
    }
    let mut out = Vec::with_capacity(total);
    for index in 0..total {
        // Mixed radix, last axis fastest.
        let mut rest = index;
        let mut picks = vec![0usize; axes.len()];
        for (a, (_, vals)) in axes.iter().enumerate().rev() {
            picks[a] = rest % vals.len();
            rest /= vals.len();
        }
        let mut hp = base.clone();
        let mut name = variant.to_string();
        let mut values = Vec::new();
        for ((key, vals), &p) in axes.iter().zip(&picks) {
            let (v, n) = &vals[p];
            let path: Vec<&str> = key.split('.').collect();
            set_path(&mut hp, &path, v.clone()).map_err(|m| (format!("grid.{key}"), m))?;
            name.push_str(&format!("__{key}_{n}"));
            values.push((key.clone(), v.clone()));
        }
        out.push(Combination {
            name,
            hyperparameters: Value::Mapping(hp),
            values,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn yaml(s: &str) -> Value {
        serde_yaml::from_str(s).unwrap()
    }

    #[test]
    fn expands_in_order_with_nested_keys_and_readable_names() {
        let grid = yaml("{lr: [1.0e-4, 3.0e-4], buffer.her.k: [2, 4], loss: [huber]}");
        let base = yaml("{beta: 1.0, buffer: {capacity: 100}}");
        let c = expand("v", Some(&base), grid.as_mapping().unwrap()).unwrap();
        let names: Vec<&str> = c.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "v__lr_1e-4__buffer.her.k_2__loss_huber",
                "v__lr_1e-4__buffer.her.k_4__loss_huber",
                "v__lr_3e-4__buffer.her.k_2__loss_huber",
                "v__lr_3e-4__buffer.her.k_4__loss_huber",
            ]
        );
        assert_eq!(
            c[3].hyperparameters,
            yaml("{beta: 1.0, buffer: {capacity: 100, her: {k: 4}}, lr: 3.0e-4, loss: huber}")
        );
        assert_eq!(value_name(&yaml("[256, 256]")).unwrap(), "256x256");
        assert_eq!(value_name(&yaml("0.5")).unwrap(), "0.5");
        assert_eq!(value_name(&yaml("10.0")).unwrap(), "10");
    }

    #[test]
    fn bad_grids_name_the_key() {
        let e = |g: &str, base: Option<&str>| {
            let b = base.map(yaml);
            expand("v", b.as_ref(), yaml(g).as_mapping().unwrap()).unwrap_err()
        };
        assert_eq!(e("{lr: []}", None).0, "grid.lr");
        assert_eq!(e("{lr: 0.1}", None).0, "grid.lr");
        assert_eq!(e("{lr: [{a: 1}]}", None).0, "grid.lr[0]");
        assert_eq!(e("{tag: [a/b]}", None).0, "grid.tag[0]");
        assert_eq!(e("{lr: [0.1, 0.1]}", None).0, "grid.lr[1]");
        let (k, m) = e("{lr: [0.1]}", Some("{lr: 0.2}"));
        assert_eq!(k, "grid.lr");
        assert!(m.contains("also set"), "{m}");
        assert_eq!(e("{buffer.k: [1]}", Some("{buffer: 3}")).0, "grid.buffer.k");
        assert_eq!(e("{a..b: [1]}", None).0, "grid.a..b");
    }
}
