//! Checking hyperparameters: the one error type (the key as data beside the message), the one
//! trait every learner's config implements, and the range checks they share.

/// A bad hyperparameter: its key and what is wrong with it. A learner's own checks name keys
/// relative to its section (`beta`); [`HyperError::within`] places them (`hyperparameters.beta`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct HyperError {
    pub key: String,
    pub message: String,
}

impl HyperError {
    pub fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        HyperError {
            key: key.into(),
            message: message.into(),
        }
    }
    pub fn key(&self) -> &str {
        &self.key
    }
    pub fn message(&self) -> String {
        self.message.clone()
    }
    /// The same error with its key under `section`: `beta` within `hyperparameters` is
    /// `hyperparameters.beta`.
    pub fn within(self, section: &str) -> Self {
        HyperError {
            key: format!("{section}.{}", self.key),
            message: self.message,
        }
    }
}

/// A learner's hyperparameter struct: serde defaults plus range checks.
pub trait Hyperparameters: serde::Serialize + serde::de::DeserializeOwned {
    /// The first value out of range, its key relative to the struct.
    fn validate(&self) -> Result<(), HyperError>;
}

/// Deserialises the hyperparameter section `section` (e.g. "hyperparameters.buffer"); an error
/// names the key that failed, e.g. `hyperparameters.buffer.per.alpha`.
pub fn from_section<T: serde::de::DeserializeOwned>(
    value: serde_yaml::Value,
    section: &str,
) -> Result<T, HyperError> {
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let key = if path.is_empty() || path == "." {
            section.to_string()
        } else {
            format!("{section}.{path}")
        };
        HyperError::new(key, e.into_inner().to_string())
    })
}

/// Reads and checks the mapping of `hyperparameters` (empty when absent) as `T`.
pub fn parse_as<T: Hyperparameters>(value: &serde_yaml::Value) -> Result<T, HyperError> {
    let value = match value {
        serde_yaml::Value::Null => serde_yaml::Value::Mapping(Default::default()),
        v => v.clone(),
    };
    let cfg: T = from_section(value, "hyperparameters")?;
    cfg.validate().map_err(|e| e.within("hyperparameters"))?;
    Ok(cfg)
}

/// [`parse_as`] with every default written out.
pub fn resolve_as<T: Hyperparameters>(
    value: &serde_yaml::Value,
) -> Result<serde_yaml::Value, HyperError> {
    let cfg: T = parse_as(value)?;
    Ok(serde_yaml::to_value(&cfg).expect("hyperparameters serialise"))
}

pub fn bad(key: &str, reason: String) -> HyperError {
    HyperError::new(key, reason)
}

pub fn check_positive(key: &str, v: f64) -> Result<(), HyperError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a finite number > 0, got {v}")))
    }
}

pub fn check_non_negative(key: &str, v: f64) -> Result<(), HyperError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be a finite number >= 0, got {v}")))
    }
}

/// v in (0, 1].
pub fn check_fraction(key: &str, v: f64) -> Result<(), HyperError> {
    if v > 0.0 && v <= 1.0 {
        Ok(())
    } else {
        Err(bad(key, format!("must be in (0, 1], got {v}")))
    }
}

/// v in [0, 1].
pub fn check_unit(key: &str, v: f64) -> Result<(), HyperError> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(bad(key, format!("must be in [0, 1], got {v}")))
    }
}

pub fn check_at_least(key: &str, v: usize, min: usize) -> Result<(), HyperError> {
    if v >= min {
        Ok(())
    } else {
        Err(bad(key, format!("must be at least {min}, got {v}")))
    }
}

pub fn check_widths(key: &str, widths: &[usize]) -> Result<(), HyperError> {
    if widths.is_empty() {
        return Err(bad(key, "needs at least one hidden layer".into()));
    }
    match widths.iter().position(|&h| h == 0) {
        Some(i) => Err(bad(
            key,
            format!("layer {i} has width 0; widths must be >= 1"),
        )),
        None => Ok(()),
    }
}
