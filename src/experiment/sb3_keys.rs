//! The hyperparameters of an `implementation: sb3` variant: stable-baselines3 2.4.1's own
//! constructor arguments of TD3, SAC and PPO, checked here so that a sweep with a bad key fails
//! while it is parsed (no Python needed), with every default written out into `run.yaml`.
//!
//! Values SB3 takes as Python objects have plain spellings: `replay_buffer_class:
//! HerReplayBuffer` (its `replay_buffer_kwargs`: `n_sampled_goal`, `goal_selection_strategy`
//! in our strategy names `future`, `final`, `episode`, `copy_info_dict`), `action_noise:
//! {type: normal, sigma: 0.1}` (or `ornstein_uhlenbeck`), `policy_kwargs.activation_fn: relu`
//! and `train_freq: [1, episode]`. `normalize: true` (rl-zoo's name) wraps the env in SB3's
//! `VecNormalize` (observations only, clip 10). `python -m panda_rl.sb3_train --check` lists the
//! installed SB3's arguments; a test compares them with this table.

use crate::agent::hyperparameters::HyperError;
use crate::agent::RunLength;
use serde_yaml::{Mapping, Value};

/// The stable-baselines3 release these keys are SB3's arguments of (setup pins it).
pub const SB3_VERSION: &str = "2.4.1";

/// Algorithms SB3 trains here.
pub const ALGORITHMS: &[&str] = &["td3", "sac", "ppo"];

/// Constructor arguments the runner sets itself (not hyperparameters).
pub const RUNNER_SET: &[&str] = &[
    "policy",
    "env",
    "seed",
    "device",
    "verbose",
    "tensorboard_log",
    "_init_setup_model",
    "rollout_buffer_class",
    "rollout_buffer_kwargs",
];

/// Keys that are not SB3 constructor arguments.
pub const EXTRAS: &[&str] = &["normalize"];

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    /// A finite number > 0.
    Positive,
    /// A number in [0, 1].
    Unit,
    /// Any finite number.
    Number,
    /// An integer >= the bound.
    Int(i64),
    Bool,
    /// A finite number > 0, or null.
    PositiveOrNull,
    /// An integer >= 1, or [n, step|episode].
    TrainFreq,
    /// SAC's `ent_coef`: "auto", "auto_<initial>" or a number > 0.
    EntCoef,
    /// SAC's `target_entropy`: "auto" or a number.
    AutoOrNumber,
    PolicyKwargs,
    BufferClass,
    BufferKwargs,
    Noise,
}

struct Key {
    name: &'static str,
    kind: Kind,
    default: &'static str,
}

const fn key(name: &'static str, kind: Kind, default: &'static str) -> Key {
    Key {
        name,
        kind,
        default,
    }
}

const TD3: &[Key] = &[
    key("learning_rate", Kind::Positive, "0.001"),
    key("buffer_size", Kind::Int(1), "1000000"),
    key("learning_starts", Kind::Int(0), "100"),
    key("batch_size", Kind::Int(1), "256"),
    key("tau", Kind::Unit, "0.005"),
    key("gamma", Kind::Unit, "0.99"),
    key("train_freq", Kind::TrainFreq, "1"),
    key("gradient_steps", Kind::Int(-1), "1"),
    key("action_noise", Kind::Noise, "null"),
    key("replay_buffer_class", Kind::BufferClass, "null"),
    key("replay_buffer_kwargs", Kind::BufferKwargs, "{}"),
    key("optimize_memory_usage", Kind::Bool, "false"),
    key("policy_delay", Kind::Int(1), "2"),
    key("target_policy_noise", Kind::Number, "0.2"),
    key("target_noise_clip", Kind::Number, "0.5"),
    key("stats_window_size", Kind::Int(1), "100"),
    key("policy_kwargs", Kind::PolicyKwargs, "{}"),
    key("normalize", Kind::Bool, "false"),
];

const SAC: &[Key] = &[
    key("learning_rate", Kind::Positive, "0.0003"),
    key("buffer_size", Kind::Int(1), "1000000"),
    key("learning_starts", Kind::Int(0), "100"),
    key("batch_size", Kind::Int(1), "256"),
    key("tau", Kind::Unit, "0.005"),
    key("gamma", Kind::Unit, "0.99"),
    key("train_freq", Kind::TrainFreq, "1"),
    key("gradient_steps", Kind::Int(-1), "1"),
    key("action_noise", Kind::Noise, "null"),
    key("replay_buffer_class", Kind::BufferClass, "null"),
    key("replay_buffer_kwargs", Kind::BufferKwargs, "{}"),
    key("optimize_memory_usage", Kind::Bool, "false"),
    key("ent_coef", Kind::EntCoef, "auto"),
    key("target_update_interval", Kind::Int(1), "1"),
    key("target_entropy", Kind::AutoOrNumber, "auto"),
    key("use_sde", Kind::Bool, "false"),
    key("sde_sample_freq", Kind::Int(-1), "-1"),
    key("use_sde_at_warmup", Kind::Bool, "false"),
    key("stats_window_size", Kind::Int(1), "100"),
    key("policy_kwargs", Kind::PolicyKwargs, "{}"),
    key("normalize", Kind::Bool, "false"),
];

const PPO: &[Key] = &[
    key("learning_rate", Kind::Positive, "0.0003"),
    key("n_steps", Kind::Int(2), "2048"),
    key("batch_size", Kind::Int(2), "64"),
    key("n_epochs", Kind::Int(1), "10"),
    key("gamma", Kind::Unit, "0.99"),
    key("gae_lambda", Kind::Unit, "0.95"),
    key("clip_range", Kind::Positive, "0.2"),
    key("clip_range_vf", Kind::PositiveOrNull, "null"),
    key("normalize_advantage", Kind::Bool, "true"),
    key("ent_coef", Kind::Number, "0.0"),
    key("vf_coef", Kind::Number, "0.5"),
    key("max_grad_norm", Kind::Positive, "0.5"),
    key("use_sde", Kind::Bool, "false"),
    key("sde_sample_freq", Kind::Int(-1), "-1"),
    key("target_kl", Kind::PositiveOrNull, "null"),
    key("stats_window_size", Kind::Int(1), "100"),
    key("policy_kwargs", Kind::PolicyKwargs, "{}"),
    key("normalize", Kind::Bool, "false"),
];

fn table(algorithm: &str) -> Option<&'static [Key]> {
    match algorithm {
        "td3" => Some(TD3),
        "sac" => Some(SAC),
        "ppo" => Some(PPO),
        _ => None,
    }
}

/// Every key an SB3 `algorithm` variant takes (SB3's arguments in its order, then
/// [`EXTRAS`]); empty for an algorithm SB3 does not train here.
pub fn valid_keys(algorithm: &str) -> Vec<&'static str> {
    table(algorithm).map_or_else(Vec::new, |t| t.iter().map(|k| k.name).collect())
}

/// SB3's defaults as this table has them (`--check` compares them with the installed SB3).
pub fn defaults(algorithm: &str) -> Vec<(&'static str, Value)> {
    table(algorithm).map_or_else(Vec::new, |t| {
        t.iter()
            .map(|k| {
                (
                    k.name,
                    serde_yaml::from_str(k.default).expect("valid default"),
                )
            })
            .collect()
    })
}

/// The HER strategies SB3's `HerReplayBuffer` has, in our names (the same words).
pub const HER_STRATEGIES: &[&str] = &["future", "final", "episode"];

const HER_KWARGS: &[(&str, &str)] = &[
    ("n_sampled_goal", "4"),
    ("goal_selection_strategy", "future"),
    ("copy_info_dict", "false"),
];

/// `policy_kwargs` keys the runner passes on (SB3's policy arguments that take plain values).
const POLICY_KWARGS: &[&str] = &[
    "net_arch",
    "activation_fn",
    "n_critics",
    "share_features_extractor",
    "log_std_init",
    "ortho_init",
    "use_expln",
    "clip_mean",
    "squash_output",
    "full_std",
    "optimizer_kwargs",
];

/// Activation names `policy_kwargs.activation_fn` takes (torch.nn's classes).
pub const ACTIVATIONS: &[&str] = &["relu", "tanh", "elu", "leaky_relu", "silu", "gelu"];

fn err(key: &str, message: impl Into<String>) -> HyperError {
    HyperError::new(format!("hyperparameters.{key}"), message)
}

fn as_number(v: &Value) -> Option<f64> {
    v.as_f64().filter(|x| x.is_finite())
}

fn check(key: &Key, v: &Value, algorithm: &str) -> Result<Value, HyperError> {
    let name = key.name;
    let bad = |what: &str| err(name, format!("must be {what}, got {}", show(v)));
    match key.kind {
        Kind::Positive => as_number(v)
            .filter(|x| *x > 0.0)
            .map(|_| v.clone())
            .ok_or_else(|| bad("a number > 0")),
        Kind::Unit => as_number(v)
            .filter(|x| (0.0..=1.0).contains(x))
            .map(|_| v.clone())
            .ok_or_else(|| bad("a number in [0, 1]")),
        Kind::Number => as_number(v)
            .map(|_| v.clone())
            .ok_or_else(|| bad("a number")),
        Kind::Int(min) => v
            .as_i64()
            .filter(|x| *x >= min)
            .map(|_| v.clone())
            .ok_or_else(|| bad(&format!("an integer >= {min}"))),
        Kind::Bool => v
            .as_bool()
            .map(|_| v.clone())
            .ok_or_else(|| bad("true or false")),
        Kind::PositiveOrNull => match v {
            Value::Null => Ok(Value::Null),
            _ => as_number(v)
                .filter(|x| *x > 0.0)
                .map(|_| v.clone())
                .ok_or_else(|| bad("a number > 0 or null")),
        },
        Kind::TrainFreq => {
            let ok = match v {
                Value::Sequence(s) => {
                    s.len() == 2
                        && s[0].as_i64().is_some_and(|n| n >= 1)
                        && matches!(s[1].as_str(), Some("step" | "episode"))
                }
                _ => v.as_i64().is_some_and(|n| n >= 1),
            };
            ok.then(|| v.clone())
                .ok_or_else(|| bad("an integer >= 1 or [n, step] or [n, episode]"))
        }
        Kind::EntCoef => {
            let ok = match v.as_str() {
                Some("auto") => true,
                Some(s) => s
                    .strip_prefix("auto_")
                    .and_then(|x| x.parse::<f64>().ok())
                    .is_some_and(|x| x.is_finite() && x > 0.0),
                None => as_number(v).is_some_and(|x| x > 0.0),
            };
            ok.then(|| v.clone()).ok_or_else(|| {
                bad("'auto', 'auto_<initial value>' (e.g. 'auto_0.1') or a number > 0")
            })
        }
        Kind::AutoOrNumber => {
            let ok = v.as_str() == Some("auto") || as_number(v).is_some();
            ok.then(|| v.clone())
                .ok_or_else(|| bad("'auto' or a number"))
        }
        Kind::BufferClass => match v {
            Value::Null => Ok(Value::Null),
            Value::String(s) if s == "HerReplayBuffer" => Ok(v.clone()),
            _ => Err(bad("HerReplayBuffer or null (SB3's ReplayBuffer)")),
        },
        // Checked with the buffer class, in `resolve`.
        Kind::BufferKwargs => Ok(v.clone()),
        Kind::Noise => check_noise(v),
        Kind::PolicyKwargs => check_policy_kwargs(v, algorithm),
    }
}

fn show(v: &Value) -> String {
    serde_yaml::to_string(v)
        .unwrap_or_default()
        .trim()
        .replace('\n', " ")
}

fn check_noise(v: &Value) -> Result<Value, HyperError> {
    let m = match v {
        Value::Null => return Ok(Value::Null),
        Value::Mapping(m) => m,
        _ => {
            return Err(err(
                "action_noise",
                "must be null or {type: normal|ornstein_uhlenbeck, sigma: <number>}",
            ))
        }
    };
    for k in m.keys() {
        if !matches!(k.as_str(), Some("type" | "sigma")) {
            return Err(err(
                &format!("action_noise.{}", show(k)),
                "unknown key (valid: type, sigma)",
            ));
        }
    }
    match m.get("type").and_then(Value::as_str) {
        Some("normal" | "ornstein_uhlenbeck") => {}
        _ => {
            return Err(err(
                "action_noise.type",
                "must be normal or ornstein_uhlenbeck",
            ))
        }
    }
    match m.get("sigma").and_then(as_number) {
        Some(s) if s >= 0.0 => Ok(v.clone()),
        _ => Err(err("action_noise.sigma", "must be a number >= 0")),
    }
}

fn is_widths(v: &Value) -> bool {
    v.as_sequence()
        .is_some_and(|s| s.iter().all(|w| w.as_u64().is_some_and(|w| w >= 1)))
}

fn check_policy_kwargs(v: &Value, algorithm: &str) -> Result<Value, HyperError> {
    let m = match v {
        Value::Null => return Ok(Value::Mapping(Mapping::new())),
        Value::Mapping(m) => m,
        _ => return Err(err("policy_kwargs", "must be a mapping")),
    };
    for (k, x) in m {
        let name = k.as_str().unwrap_or("?");
        let at = format!("policy_kwargs.{name}");
        if !POLICY_KWARGS.contains(&name) {
            return Err(err(
                &at,
                format!("unknown key (valid: {})", POLICY_KWARGS.join(", ")),
            ));
        }
        let heads: &[&str] = if algorithm == "ppo" {
            &["pi", "vf"]
        } else {
            &["pi", "qf"]
        };
        let ok = match name {
            "net_arch" => {
                is_widths(x)
                    || x.as_mapping().is_some_and(|h| {
                        h.iter().all(|(hk, hv)| {
                            hk.as_str().is_some_and(|s| heads.contains(&s)) && is_widths(hv)
                        })
                    })
            }
            "activation_fn" => x.as_str().is_some_and(|s| ACTIVATIONS.contains(&s)),
            "n_critics" => x.as_u64().is_some_and(|n| n >= 1),
            "log_std_init" | "clip_mean" => as_number(x).is_some(),
            "optimizer_kwargs" => x.is_mapping(),
            _ => x.is_bool(),
        };
        if !ok {
            let what = match name {
                "net_arch" => format!(
                    "a list of layer widths, or {{{}: [..], {}: [..]}}",
                    heads[0], heads[1]
                ),
                "activation_fn" => format!("one of {}", ACTIVATIONS.join(", ")),
                "n_critics" => "an integer >= 1".into(),
                "log_std_init" | "clip_mean" => "a number".into(),
                "optimizer_kwargs" => "a mapping".into(),
                _ => "true or false".into(),
            };
            return Err(err(&at, format!("must be {what}, got {}", show(x))));
        }
    }
    Ok(v.clone())
}

fn check_buffer_kwargs(her: bool, v: &Value) -> Result<Value, HyperError> {
    let given = match v {
        Value::Null => Mapping::new(),
        Value::Mapping(m) => m.clone(),
        _ => return Err(err("replay_buffer_kwargs", "must be a mapping")),
    };
    if !her {
        if let Some(k) = given.keys().next() {
            return Err(err(
                &format!("replay_buffer_kwargs.{}", show(k)),
                "SB3's ReplayBuffer takes no settings here; replay_buffer_kwargs are \
                 HerReplayBuffer's (set replay_buffer_class: HerReplayBuffer)",
            ));
        }
        return Ok(Value::Mapping(given));
    }
    let valid: Vec<&str> = HER_KWARGS.iter().map(|(k, _)| *k).collect();
    for k in given.keys() {
        let name = k.as_str().unwrap_or("?");
        if !valid.contains(&name) {
            return Err(err(
                &format!("replay_buffer_kwargs.{name}"),
                format!(
                    "unknown key of HerReplayBuffer (valid: {})",
                    valid.join(", ")
                ),
            ));
        }
    }
    let mut out = Mapping::new();
    for (k, default) in HER_KWARGS {
        let v = given
            .get(*k)
            .cloned()
            .unwrap_or_else(|| serde_yaml::from_str(default).expect("valid default"));
        let at = format!("replay_buffer_kwargs.{k}");
        let ok = match *k {
            "n_sampled_goal" => v.as_u64().is_some_and(|n| n >= 1),
            "goal_selection_strategy" => v.as_str().is_some_and(|s| HER_STRATEGIES.contains(&s)),
            _ => v.is_bool(),
        };
        if !ok {
            let msg = match *k {
                "n_sampled_goal" => format!("must be an integer >= 1, got {}", show(&v)),
                "goal_selection_strategy" => {
                    let why = match v.as_str() {
                        Some("final_future") => {
                            " (final_future is ours only: SB3's HerReplayBuffer has no mixture)"
                        }
                        Some("none") => " (for no HER, leave replay_buffer_class null)",
                        _ => "",
                    };
                    format!(
                        "'{}' is not a strategy of SB3's HerReplayBuffer (valid: {}){why}",
                        show(&v),
                        HER_STRATEGIES.join(", ")
                    )
                }
                _ => format!("must be true or false, got {}", show(&v)),
            };
            return Err(err(&at, msg));
        }
        out.insert(Value::String(k.to_string()), v);
    }
    Ok(Value::Mapping(out))
}

/// Checks an SB3 variant's hyperparameters and writes out every default. Errors name the key
/// (`hyperparameters.<key>`) and, for an unknown one, the valid keys.
pub fn resolve(algorithm: &str, value: &Value, run: RunLength) -> Result<Value, HyperError> {
    let Some(keys) = table(algorithm) else {
        return Err(HyperError::new(
            "algorithm",
            format!(
                "'{algorithm}' is not an algorithm stable-baselines3 trains here \
                 (implementation: sb3 takes {})",
                ALGORITHMS.join(", ")
            ),
        ));
    };
    let given = match value {
        Value::Null => Mapping::new(),
        Value::Mapping(m) => m.clone(),
        _ => return Err(HyperError::new("hyperparameters", "must be a mapping")),
    };
    for k in given.keys() {
        let name = k.as_str().unwrap_or("?");
        if keys.iter().any(|x| x.name == name) {
            continue;
        }
        let why = if RUNNER_SET.contains(&name) {
            "is set by the runner, not by the sweep file".to_string()
        } else {
            format!(
                "unknown key for SB3 {} {SB3_VERSION} (valid: {})",
                algorithm.to_uppercase(),
                valid_keys(algorithm).join(", ")
            )
        };
        return Err(err(name, why));
    }
    let mut out = Mapping::new();
    for k in keys {
        let v = given
            .get(k.name)
            .cloned()
            .unwrap_or_else(|| serde_yaml::from_str(k.default).expect("valid default"));
        out.insert(Value::String(k.name.to_string()), check(k, &v, algorithm)?);
    }
    if let Some(class) = out.get("replay_buffer_class").cloned() {
        let her = !class.is_null();
        let kwargs = out.get("replay_buffer_kwargs").cloned().unwrap_or_default();
        let kwargs = check_buffer_kwargs(her, &kwargs)?;
        out.insert("replay_buffer_kwargs".into(), kwargs);
        let starts = out
            .get("learning_starts")
            .and_then(Value::as_u64)
            .unwrap_or(0);
        if her && starts < run.max_steps as u64 {
            return Err(err(
                "learning_starts",
                format!(
                    "is {starts}, below max_steps {}: SB3's HerReplayBuffer samples only from \
                     finished episodes, so updates must wait for one (set learning_starts >= {})",
                    run.max_steps, run.max_steps
                ),
            ));
        }
    }
    if algorithm == "ppo" {
        let n = out.get("n_steps").and_then(Value::as_u64).unwrap_or(0);
        let b = out.get("batch_size").and_then(Value::as_u64).unwrap_or(0);
        if b > n {
            return Err(err(
                "batch_size",
                format!("is {b}, more than n_steps {n} (one rollout holds n_steps transitions)"),
            ));
        }
    }
    Ok(Value::Mapping(out))
}
