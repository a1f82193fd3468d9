//! Input file types: serde structures with their validation, nothing else.

mod kind;
mod rolling_stock;
mod track;

pub use kind::InputKind;
pub use rolling_stock::*;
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
