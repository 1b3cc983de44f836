//! A plain description of what is where in a scene at one instant.
//!
//! The renderer and the Foxglove recorder both draw from this, so neither needs to
//! know about Rapier. All coordinates are Fetch world coordinates (metres, z up).

/// The geometric primitive of one drawn body part.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShapeKind {
    /// An axis-aligned (in the body frame) box with these half-extents.
    Box { half_extents: [f32; 3] },
    /// A cylinder along the body's z axis.
    Cylinder { radius: f32, half_height: f32 },
    /// A sphere.
    Sphere { radius: f32 },
    /// A capsule along the body's z axis (half_height excludes the caps).
    Capsule { radius: f32, half_height: f32 },
}

/// One coloured primitive placed in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct ShapeInstance {
    /// Stable name across frames, e.g. "table", "arm/shoulder_pan_link/0", "object", "target".
    pub name: String,
    pub kind: ShapeKind,
    /// World position of the shape's centre.
    pub position: [f32; 3],
    /// World orientation as a unit quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    /// Linear RGBA in [0, 1]; alpha < 1 means translucent (e.g. the target marker).
    pub color: [f32; 4],
}

/// Everything drawn at one instant.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneSnapshot {
    /// Simulated time since the episode's reset, in seconds.
    pub time: f64,
    pub shapes: Vec<ShapeInstance>,
}
