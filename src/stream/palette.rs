//! The colours of the packing, shared by the desktop panel and the Rerun
//! recordings so that a user sees the same picture in both: dark, like a
//! photoelastic image, bright chains over dim grains.

/// An sRGB colour.
pub type Rgb = [u8; 3];

/// Grains smaller than the mean diameter.
pub const SMALL_GRAIN: Rgb = [92, 110, 142];
/// Grains at least the mean diameter.
pub const LARGE_GRAIN: Rgb = [64, 82, 116];
/// Wall disks.
pub const WALL_DISK: Rgb = [135, 135, 135];
/// Force chains (sticking contacts).
pub const CHAIN: Rgb = [255, 190, 60];
/// Sliding contacts.
pub const SLIDING: Rgb = [80, 200, 255];
/// Rattlers (grains with fewer than two contacts).
pub const RATTLER: Rgb = [50, 50, 50];
