//! Input file types: serde structures with their validation, nothing else.

mod electrical;
mod kind;
mod network;
mod rolling_stock;
mod study;
mod sweep;
mod timetable;
mod track;

pub use electrical::*;
pub use kind::InputKind;
pub use network::*;
pub use rolling_stock::*;
pub use study::*;
pub use sweep::*;
pub use timetable::*;
pub use track::*;

use crate::input::{InputError, load_file};
use std::path::Path;

impl RollingStock {
    /// Reads and validates a rolling stock file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}

impl TrackProfile {
    /// Reads and validates a track profile file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}

impl Network {
    /// Reads and validates a network file.
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}

impl Timetable {
    /// Reads and validates a timetable file (without checks against a network).
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}

impl Sweep {
    /// Reads and validates a sweep file (without loading the study it names).
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}

impl Study {
    /// Reads and validates a study file (without loading the files it names).
    pub fn load(path: &Path) -> Result<Self, InputError> {
        load_file(path)
    }
}
