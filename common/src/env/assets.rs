//! Where the MJCF files are: `deploy/setup.sh` unpacks Gymnasium's assets into the repo.

use std::path::PathBuf;

use super::EnvError;

/// The folder holding Gymnasium 1.4.0's MJCF assets.
///
/// `REWSAC_MUJOCO_ASSETS` at run time wins; otherwise the path `.cargo/config.toml` gave the
/// build (the repo's `.deps/mujoco/assets`), which makes binaries work without any export.
pub fn assets_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("REWSAC_MUJOCO_ASSETS") {
        return PathBuf::from(dir);
    }
    match option_env!("REWSAC_MUJOCO_ASSETS") {
        Some(dir) => PathBuf::from(dir),
        None => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.deps/mujoco/assets")),
    }
}

/// The full path of one MJCF file, or [`EnvError::MissingAsset`] naming the fix.
pub(crate) fn asset_path(file: &str) -> Result<PathBuf, EnvError> {
    let path = assets_dir().join(file);
    if path.is_file() { Ok(path) } else { Err(EnvError::MissingAsset { path }) }
}
