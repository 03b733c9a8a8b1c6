//! The one piece of bus glue in this library, shared by every node that follows the map
//! (planning, tracking): read `map` and `map_update` once per cycle into the node's
//! [`MapCopy`], say what was refused, and hand back the map when it changed.

use merlin_bus::{Node, Sub};
use merlin_interfaces::{BusStatus, Grid, Level};

use crate::MapCopy;

/// The newest map, then each update in turn, written into `copy`; the map as it stands when
/// anything was taken, `None` when nothing new came (or all of it was refused, each said).
pub fn follow_map<'a>(node: &mut Node, copy: &'a mut MapCopy, maps: &mut Sub<Grid>, updates: &mut Sub<Grid>) -> Option<&'a Grid> {
    let mut changed = false;
    let (m, errors) = maps.latest();
    errors.iter().for_each(|e| node.report(e));
    if let Some(m) = m {
        match copy.on_map(m) {
            Ok(_) => changed = true,
            Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("map rejected: {e}")),
        }
    }
    let (us, errors) = updates.drain();
    errors.iter().for_each(|e| node.report(e));
    for u in us {
        match copy.on_update(&u) {
            Ok(_) => changed = true,
            Err(e) => node.status_always(Level::Warn, BusStatus::BadMessage, &format!("map update rejected: {e}")),
        }
    }
    if changed { copy.get() } else { None }
}
