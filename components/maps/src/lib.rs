//! Loaders for the map formats merlin plans on. Each parser takes bytes (no I/O) and names the
//! file and field of any error; [`load`] reads a file by its extension:
//!
//! - `.json`: a merlin scene (`merlin-scene/1`: bounds, rectangles, circles, robot, start, goal);
//! - `.yaml`/`.yml`: a ROS map_server map (YAML + PGM or PNG; `trinary`, `scale` and `raw` modes,
//!   `negate`, thresholds, `origin`); unknown cells are obstacles unless asked otherwise;
//! - `.map`: a MovingAI grid, with the cell size given by the caller;
//! - `.scen`: MovingAI scenario files (problems on those grids), read by [`scen::parse`].

#![warn(missing_docs)]

pub mod fuzz;
pub mod map_server;
pub mod movingai;
pub mod scen;
pub mod scene;

use std::path::{Path, PathBuf};

use merlin_world::World;

pub use scene::SceneFile;

/// Why a map could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The file could not be read.
    #[error("{path}: cannot read: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file's content is malformed.
    #[error("{path}: {field}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Field, line or byte range at fault.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// The extension is not one merlin reads.
    #[error("{path}: unknown map format (expected .json scene, .yaml map_server map or .map MovingAI grid)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
}

impl MapError {
    /// Shorthand for [`MapError::Invalid`].
    pub fn invalid(path: &Path, field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_path_buf(), field: field.into(), reason: reason.into() }
    }

    pub(crate) fn world(path: &Path, e: merlin_world::WorldError) -> Self {
        match e {
            merlin_world::WorldError::Invalid { field, reason } => Self::invalid(path, field, reason),
        }
    }
}

/// How to interpret grids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadOptions {
    /// Treat unknown cells as obstacles (the default, as Nav2's global costmap does).
    pub unknown_is_obstacle: bool,
    /// Cell size [m] of a MovingAI grid, which has no scale of its own.
    pub cell_size: Option<f64>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self { unknown_is_obstacle: true, cell_size: None }
    }
}

/// A loaded map: the world to plan in, and the scene file when the map was one.
#[derive(Debug, Clone)]
pub struct LoadedMap {
    /// The world.
    pub world: World,
    /// The scene's own start, goal, robot and planning settings, for a `.json` scene.
    pub scene: Option<SceneFile>,
}

fn read(path: &Path) -> Result<Vec<u8>, MapError> {
    std::fs::read(path).map_err(|source| MapError::Io { path: path.to_path_buf(), source })
}

/// Loads a map file, choosing the format by its extension.
pub fn load(path: &Path, opts: LoadOptions) -> Result<LoadedMap, MapError> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    match ext.as_str() {
        "json" => {
            let scene = scene::parse(path, &read(path)?)?;
            let world = World::from_scene(&scene.scene(), None).map_err(|e| MapError::world(path, e))?;
            Ok(LoadedMap { world, scene: Some(scene) })
        }
        "yaml" | "yml" => {
            let meta = map_server::parse_yaml(path, &read(path)?)?;
            let image_path = path.parent().unwrap_or(Path::new(".")).join(&meta.image);
            let image = map_server::decode_image(&image_path, &read(&image_path)?)?;
            let grid = map_server::to_grid(path, &meta, &image)?;
            let world = World::from_grid(grid, opts.unknown_is_obstacle).map_err(|e| MapError::world(path, e))?;
            Ok(LoadedMap { world, scene: None })
        }
        "map" => {
            let Some(cell) = opts.cell_size else {
                return Err(MapError::invalid(path, "cell size", "a MovingAI map has no scale: pass --cell-size M"));
            };
            let grid = movingai::parse(path, &read(path)?, cell)?;
            let world = World::from_grid(grid, opts.unknown_is_obstacle).map_err(|e| MapError::world(path, e))?;
            Ok(LoadedMap { world, scene: None })
        }
        _ => Err(MapError::UnknownFormat { path: path.to_path_buf() }),
    }
}
