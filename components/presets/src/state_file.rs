//! A process's state saved across its restarts (the sim rover's physical state, the
//! localisation's last estimate): JSON written whole or not at all, read back with errors that
//! name the file and the field.

use std::path::Path;

use anyhow::{Context, Result, anyhow};

/// Reads the state saved in `path`, checked by `validate`; a malformed file is an error naming it.
pub fn read<T: serde::de::DeserializeOwned>(path: &Path, validate: impl FnOnce(&T) -> Result<(), String>) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}: cannot read the state file", path.display()))?;
    let de = &mut serde_json::Deserializer::from_str(&text);
    let state: T = serde_path_to_error::deserialize(de).map_err(|e| anyhow!("{}: {}: {}", path.display(), e.path(), e.inner()))?;
    validate(&state).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(state)
}

/// Saves `state` whole or not at all: written beside, then renamed over the file.
pub fn write<T: serde::Serialize>(path: &Path, state: &T) -> std::io::Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    std::fs::write(&tmp, serde_json::to_vec(state)?)?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_reads_back_and_a_bad_one_names_the_file() {
        let dir = std::env::temp_dir().join(format!("merlin-state-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.json");
        write(&path, &[1.5f64, 2.0]).unwrap();
        assert_eq!(read::<[f64; 2]>(&path, |_| Ok(())).unwrap(), [1.5, 2.0]);
        let e = read::<[f64; 2]>(&path, |v| if v[0] > 1.0 { Err("too far".into()) } else { Ok(()) }).unwrap_err().to_string();
        assert!(e.contains("s.json: too far"), "{e}");
        std::fs::write(&path, "{").unwrap();
        assert!(read::<[f64; 2]>(&path, |_| Ok(())).unwrap_err().to_string().contains("s.json"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
