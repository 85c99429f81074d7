//! Reading serde configuration files: JSON when the name ends in `.json`, TOML otherwise.

use serde::de::DeserializeOwned;
use std::path::Path;

/// Why a configuration file could not be read.
#[derive(Debug, Clone, PartialEq)]
pub enum FileError {
    /// The file could not be read (OS error text).
    Io(String),
    /// The text does not match the schema (the parser's message names the field).
    Parse(String),
}

impl std::fmt::Display for FileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io(m) | Self::Parse(m) => f.write_str(m),
        }
    }
}

/// Reads and parses `path` as JSON (`.json`) or TOML (any other extension).
pub fn read<T: DeserializeOwned>(path: &Path) -> Result<T, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::Io(e.to_string()))?;
    if path.extension().is_some_and(|e| e == "json") {
        serde_json::from_str(&text).map_err(|e| FileError::Parse(e.to_string()))
    } else {
        toml::from_str(&text).map_err(|e| FileError::Parse(e.to_string()))
    }
}
