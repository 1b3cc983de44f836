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

impl ShapeKind {
    /// The shape's lengths (m) with their names, in a fixed order: a box's three
    /// half-extents, a sphere's radius, a cylinder's or capsule's radius and half height.
    /// The one place that takes a shape's sizes apart (validation, recorders).
    pub fn lengths(&self) -> Vec<(&'static str, f32)> {
        match *self {
            ShapeKind::Box {
                half_extents: [x, y, z],
            } => {
                vec![
                    ("half_extent_x", x),
                    ("half_extent_y", y),
                    ("half_extent_z", z),
                ]
            }
            ShapeKind::Sphere { radius } => vec![("radius", radius)],
            ShapeKind::Cylinder {
                radius,
                half_height,
            }
            | ShapeKind::Capsule {
                radius,
                half_height,
            } => vec![("radius", radius), ("half_height", half_height)],
        }
    }

    /// True if every length is positive (a capsule's or cylinder's half height may be 0).
    pub fn has_valid_lengths(&self) -> bool {
        self.lengths().iter().all(|&(name, value)| {
            if name == "half_height" {
                value >= 0.0
            } else {
                value > 0.0
            }
        })
    }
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
