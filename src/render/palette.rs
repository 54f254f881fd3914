//! Fixed colours: the per-vehicle palette and the colours of lines, marks and text.

/// Cell tints, indexed by vehicle modulo the length (Tableau 10: distinct, calm hues).
pub const VEHICLE: [[u8; 3]; 10] = [
    [0x4e, 0x79, 0xa7],
    [0xf2, 0x8e, 0x2b],
    [0xe1, 0x57, 0x59],
    [0x76, 0xb7, 0xb2],
    [0x59, 0xa1, 0x4f],
    [0xed, 0xc9, 0x48],
    [0xb0, 0x7a, 0xa1],
    [0xff, 0x9d, 0xa7],
    [0x9c, 0x75, 0x5f],
    [0xba, 0xb0, 0xac],
];

/// The tint of vehicle `k`'s cell.
pub fn vehicle(k: u32) -> [u8; 3] {
    VEHICLE[k as usize % VEHICLE.len()]
}

/// Weight of the tint over the heat map, out of 256.
pub const TINT_WEIGHT: u32 = 110;

/// Outside the domain.
pub const BACKGROUND: [u8; 3] = [0xff, 0xff, 0xff];
/// Voronoi cell boundaries.
pub const CELL_EDGE: [u8; 3] = [0x26, 0x26, 0x26];
/// Domain boundary and obstacle outlines.
pub const OUTLINE: [u8; 3] = [0x1a, 0x1a, 0x1a];
/// Obstacle fill.
pub const OBSTACLE: [u8; 3] = [0x9a, 0x9a, 0x9a];
/// Vehicle dots, initial positions, text.
pub const INK: [u8; 3] = [0x10, 0x10, 0x10];
/// Final positions in `paths.png`.
pub const FINAL: [u8; 3] = [0xd6, 0x27, 0x28];
/// The cost curve.
pub const CURVE: [u8; 3] = [0x1f, 0x77, 0xb4];
/// Plot grid lines.
pub const GRID_LINE: [u8; 3] = [0xe0, 0xe0, 0xe0];
