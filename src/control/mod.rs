//! Controllers as plain structs: `new(config)` → `update(t, dt, &input, &mut output)`. No I/O.

pub mod blend;
pub mod damper;
pub mod guard;
pub mod shoulder;
pub mod snake;
