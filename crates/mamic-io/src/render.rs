//! A headless CPU software renderer: turns a [`SceneSnapshot`] into pictures.
//!
//! No GPU, no display and no system libraries are needed, so episodes can be looked at on any
//! machine that runs the simulation (CI, a headless server, a test).
//!
//! How a frame is made, in order:
//!
//! 1. Every shape is tessellated into world-space triangles (a box is 12; cylinders, spheres and
//!    capsules are surfaces of revolution with `SEGMENTS` segments around their axis). Every
//!    primitive is convex, so a triangle's outward normal is the one pointing away from the
//!    shape's centre; that makes winding order irrelevant and lets back faces be culled.
//! 2. Opaque triangles are rasterized with a z-buffer and flat Lambert + ambient shading.
//! 3. Sky and a ground plane at z = 0 with a 0.25 m / 1 m grid fill the pixels left over, per
//!    pixel (a ray cast against the plane), so the floor is infinite, anti-aliased, and fades
//!    into haze; pixels the shapes cover are not computed at all.
//! 4. Vertical drop shadows: a top-down height map of the scene darkens every up-facing
//!    surface that has something above it. Light straight from above is not physical, but it
//!    puts each shadow exactly under its caster, which is what tells a viewer where a floating
//!    target or the gripper is over the table.
//! 5. One-pixel outlines are drawn where two shapes meet on screen, so same-coloured parts and
//!    shapes against a similar background stay distinguishable.
//! 6. Translucent triangles (alpha < 1) are sorted back to front and blended over the result.
//! 7. Overlays: a top-down inset (bottom-left, rotated so that its "up" is the main camera's
//!    viewing direction, with world X/Y arrows) and a legend (top-left) naming the colours of
//!    the object, target, receptor and gripper, plus the snapshot's time, in a built-in 5x7 font.
//!
//! Colours in a snapshot are linear RGB; shading and blending happen in linear space and the
//! result is encoded as sRGB.
//!
//! Shapes named "ground" or "floor" are skipped: the renderer draws its own floor, and a huge
//! floor box would both z-fight with it and blow up the inset's and the shadow map's extent.
//!
//! GIFs use one fixed 252-colour palette (6 red x 7 green x 6 blue levels) with 4x4 ordered
//! (Bayer) dithering: the palette cannot shift between frames, so there is no colour flicker,
//! the dither pattern is stable across frames, and quantising costs almost nothing.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use mamic_sim::snapshot::{SceneSnapshot, ShapeInstance, ShapeKind};

// =====================================================================================
// Public API
// =====================================================================================

/// A pinhole camera in Fetch world coordinates (metres, z up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    /// Where the camera is.
    pub eye: [f32; 3],
    /// The point it looks at (projected to the centre of the picture).
    pub target: [f32; 3],
    /// Which way is up in the picture (need not be exactly perpendicular to the view direction).
    pub up: [f32; 3],
    /// Vertical field of view.
    pub fov_y_degrees: f32,
}

impl Default for Camera {
    /// An oblique view from the front-right of the table (the side opposite the robot), high
    /// enough that the table top, the object on it, a target up to z = 0.9 and the arm
    /// reaching over the table are all in view and do not hide one another.
    fn default() -> Self {
        Camera {
            eye: [2.7, -0.45, 2.1],
            target: [1.25, 0.72, 0.45],
            up: [0.0, 0.0, 1.0],
            fov_y_degrees: 37.0,
        }
    }
}

impl Camera {
    /// Where `point` appears in a `width` x `height` picture taken with this camera, as pixel
    /// coordinates (x to the right, y down, (0, 0) the top-left corner of the top-left pixel),
    /// or `None` if the point is behind the camera.
    pub fn project(&self, width: u32, height: u32, point: [f32; 3]) -> Option<[f32; 2]> {
        let view = PerspectiveView::new(self, width as usize, height as usize);
        let v = view.to_view(V3::from(point));
        (v.z > NEAR_PLANE).then(|| {
            let s = view.view_to_screen(v);
            [s[0], s[1]]
        })
    }
}

/// What picture to make.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    pub camera: Camera,
}

/// The largest picture rendered: 8192 x 8192 pixels (its colour and depth buffers take
/// about 0.5 GB); a larger request is an error, not an allocation that takes the machine.
pub const MAX_PIXELS: u64 = 8192 * 8192;

impl RenderOptions {
    /// What is wrong with the picture size, if anything: a side of 0, or more than
    /// [`MAX_PIXELS`] pixels.
    pub fn size_problem(&self) -> Option<String> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return Some(format!("{w}x{h}: both sides must be at least 1 pixel"));
        }
        let pixels = u64::from(w) * u64::from(h);
        (pixels > MAX_PIXELS).then(|| {
            format!("{w}x{h} is {pixels} pixels; at most {MAX_PIXELS} (8192 x 8192) are rendered")
        })
    }
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            width: 640,
            height: 480,
            camera: Camera::default(),
        }
    }
}

/// An 8-bit RGB picture, row-major from the top-left, 3 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<u8>,
}

impl RgbImage {
    /// A `width` x `height` picture of one colour.
    pub fn filled(width: u32, height: u32, color: [u8; 3]) -> RgbImage {
        RgbImage {
            width,
            height,
            pixels: color
                .iter()
                .copied()
                .cycle()
                .take(3 * width as usize * height as usize)
                .collect(),
        }
    }

    /// The colour at (x, y); panics if the pixel is outside the picture.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside {}x{}",
            self.width,
            self.height
        );
        let i = 3 * (y as usize * self.width as usize + x as usize);
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }
}

/// Why a picture could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("no frames to write to {}", path.display())]
    NoFrames { path: PathBuf },
    #[error("cannot write a picture to {}: {why}", path.display())]
    BadSize { path: PathBuf, why: String },
    #[error("cannot write a {width}x{height} GIF to {}: GIF sides are at most 65535 pixels", path.display())]
    TooLargeForGif {
        path: PathBuf,
        width: u32,
        height: u32,
    },
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot encode PNG {}: {source}", path.display())]
    Png {
        path: PathBuf,
        source: png::EncodingError,
    },
    #[error("cannot encode GIF {}: {source}", path.display())]
    Gif {
        path: PathBuf,
        source: gif::EncodingError,
    },
}

/// Renders one snapshot.
pub fn render_rgb(snapshot: &SceneSnapshot, options: &RenderOptions) -> RgbImage {
    let (width, height) = (options.width as usize, options.height as usize);
    if width == 0 || height == 0 {
        return RgbImage {
            width: options.width,
            height: options.height,
            pixels: Vec::new(),
        };
    }
    let tris = tessellate_scene(snapshot);
    let view = PerspectiveView::new(&options.camera, width, height);

    let mut canvas = Canvas::new(width, height, 0.0);
    draw_opaque(&mut canvas, &view, &tris);
    draw_sky_and_ground(&mut canvas, &view); // after the shapes, so hidden floor costs nothing
    if let Some(shadows) = ShadowMap::build(&tris) {
        apply_shadows(&mut canvas, &view, &shadows);
    }
    draw_outlines(&mut canvas, &view);
    draw_translucent(&mut canvas, &view, &tris);

    let mut image = canvas.to_rgb();
    draw_inset(&mut image, &tris, &options.camera);
    draw_legend(&mut image, snapshot);
    image
}

/// Renders one snapshot and writes it as a PNG, atomically (a temporary file in the same
/// directory, renamed into place once complete).
pub fn write_png(
    path: &Path,
    snapshot: &SceneSnapshot,
    options: &RenderOptions,
) -> Result<(), RenderError> {
    check_size(path, options)?;
    write_png_image(path, &render_rgb(snapshot, options))
}

/// Renders `frames` and writes them as an animated GIF that loops forever, atomically.
///
/// `frame_delay_ms` is rounded to GIF's unit of 10 ms (at least 10 ms); note that most viewers
/// show delays under 20 ms as 100 ms. Colours are quantised to a fixed palette with ordered
/// dithering (see the module documentation).
pub fn write_gif(
    path: &Path,
    frames: &[SceneSnapshot],
    options: &RenderOptions,
    frame_delay_ms: u16,
) -> Result<(), RenderError> {
    check_size(path, options)?;
    let images = frames.iter().map(|snapshot| render_rgb(snapshot, options));
    write_gif_frames(path, options.width, options.height, frame_delay_ms, images)
}

/// Writes a picture drawn elsewhere (e.g. `goal_plot`) as a PNG, atomically.
pub fn write_png_image(path: &Path, image: &RgbImage) -> Result<(), RenderError> {
    write_atomically(path, |out| {
        encode_png(out, image).map_err(|source| RenderError::Png {
            path: path.into(),
            source,
        })
    })
}

/// Writes pictures drawn elsewhere, all of one size, as an animated GIF, atomically (as
/// `write_gif`).
pub fn write_gif_images(
    path: &Path,
    images: &[RgbImage],
    frame_delay_ms: u16,
) -> Result<(), RenderError> {
    let Some(first) = images.first() else {
        return Err(RenderError::NoFrames { path: path.into() });
    };
    if let Some(other) = images
        .iter()
        .find(|i| (i.width, i.height) != (first.width, first.height))
    {
        return Err(RenderError::BadSize {
            path: path.into(),
            why: format!(
                "frames of {}x{} and {}x{} in one animation",
                first.width, first.height, other.width, other.height
            ),
        });
    }
    let (width, height) = (first.width, first.height);
    write_gif_frames(path, width, height, frame_delay_ms, images.iter().cloned())
}

fn write_gif_frames(
    path: &Path,
    width: u32,
    height: u32,
    frame_delay_ms: u16,
    images: impl Iterator<Item = RgbImage>,
) -> Result<(), RenderError> {
    let mut images = images.peekable();
    if images.peek().is_none() {
        return Err(RenderError::NoFrames { path: path.into() });
    }
    let (Ok(gif_width), Ok(gif_height)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(RenderError::TooLargeForGif {
            path: path.into(),
            width,
            height,
        });
    };
    let delay_cs = (frame_delay_ms.saturating_add(5) / 10).max(1);
    let gif_error = |source| RenderError::Gif {
        path: path.into(),
        source,
    };
    write_atomically(path, |out| {
        let mut encoder =
            gif::Encoder::new(out, gif_width, gif_height, &gif_palette()).map_err(gif_error)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(gif_error)?;
        for image in images {
            let frame = gif::Frame {
                width: gif_width,
                height: gif_height,
                delay: delay_cs,
                buffer: std::borrow::Cow::Owned(quantize_for_gif(&image)),
                ..gif::Frame::default()
            };
            encoder.write_frame(&frame).map_err(gif_error)?;
        }
        // Writes the GIF trailer; dropping the encoder would too, but would swallow errors.
        encoder.into_inner().map_err(|source| RenderError::Io {
            path: path.into(),
            source,
        })?;
        Ok(())
    })
}

// =====================================================================================
// Small vector maths
// =====================================================================================

type V3 = nalgebra::Vector3<f32>;

const fn v3(x: f32, y: f32, z: f32) -> V3 {
    V3::new(x, y, z)
}

/// Unit vectors that fall back when there is no direction to keep.
trait Direction: Sized {
    /// The unit vector along `self`, or `fallback` if `self` is (nearly) zero or not finite.
    fn normalized_or(self, fallback: V3) -> V3;
    fn normalized_or_else(self, fallback: impl FnOnce() -> V3) -> V3;
}

impl Direction for V3 {
    fn normalized_or(self, fallback: V3) -> V3 {
        let len = self.norm();
        if len > 1e-9 && len.is_finite() {
            self * (1.0 / len)
        } else {
            fallback
        }
    }
    fn normalized_or_else(self, fallback: impl FnOnce() -> V3) -> V3 {
        let n = self.normalized_or(V3::zeros());
        if n == V3::zeros() {
            fallback()
        } else {
            n
        }
    }
}

/// Rotates `v` by the unit quaternion `q` = (x, y, z, w).
fn rotate(q: [f32; 4], v: V3) -> V3 {
    let u = v3(q[0], q[1], q[2]);
    let t = u.cross(&v) * 2.0;
    v + t * q[3] + u.cross(&t)
}

/// `q` scaled to unit length; the identity if it is zero or not finite (bad input must not
/// turn a shape into garbage).
fn normalized_quaternion(q: [f32; 4]) -> [f32; 4] {
    let len = q.iter().map(|c| c * c).sum::<f32>().sqrt();
    if len > 1e-9 && len.is_finite() {
        q.map(|c| c / len)
    } else {
        [0.0, 0.0, 0.0, 1.0]
    }
}

type Rgb = [f32; 3];

fn scale_rgb(c: Rgb, k: f32) -> Rgb {
    [c[0] * k, c[1] * k, c[2] * k]
}

fn mix_rgb(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

// =====================================================================================
// Tessellation
// =====================================================================================

/// Segments around the axis of cylinders, capsules and spheres: round enough at 640x480,
/// cheap enough for ~40 shapes.
const SEGMENTS: usize = 24;
/// Latitude steps from pole to pole of a sphere (each capsule cap gets half).
const SPHERE_RINGS: usize = 12;

/// One world-space triangle of a shape.
#[derive(Clone, Copy, Debug)]
struct Tri {
    v: [V3; 3],
    /// Unit outward normal.
    normal: V3,
    /// A triangle of a zero-thickness shape has no outside; it is drawn from both sides.
    two_sided: bool,
    color: Rgb,
    alpha: f32,
    /// Which shape it belongs to: its index in the snapshot plus one (0 is sky and ground).
    id: u32,
}

impl Tri {
    fn centroid(&self) -> V3 {
        (self.v[0] + self.v[1] + self.v[2]) * (1.0 / 3.0)
    }
    fn is_opaque(&self) -> bool {
        self.alpha >= 0.999
    }
}

fn is_floor(shape: &ShapeInstance) -> bool {
    let name = shape.name.to_ascii_lowercase();
    name == "ground" || name == "floor" || name.starts_with("ground/") || name.starts_with("floor/")
}

fn tessellate_scene(snapshot: &SceneSnapshot) -> Vec<Tri> {
    let mut tris = Vec::new();
    for (index, shape) in snapshot.shapes.iter().enumerate() {
        if !is_floor(shape) {
            tessellate_shape(shape, index as u32 + 1, &mut tris);
        }
    }
    tris
}

fn tessellate_shape(shape: &ShapeInstance, id: u32, out: &mut Vec<Tri>) {
    let q = normalized_quaternion(shape.rotation);
    let centre = V3::from(shape.position);
    let [r, g, b, a] = shape.color.map(|c| {
        if c.is_finite() {
            c.clamp(0.0, 1.0)
        } else {
            0.0
        }
    });
    if a <= 0.0 {
        return; // fully transparent: nothing to draw
    }
    for [p0, p1, p2] in local_triangles(&shape.kind) {
        let v = [p0, p1, p2].map(|p| rotate(q, p) + centre);
        let n = (v[1] - v[0]).cross(&(v[2] - v[0]));
        let len = n.norm();
        if !len.is_finite() || len <= 1e-12 {
            continue; // degenerate (a pole of a sphere, a zero-size shape) or not finite
        }
        let mut normal = n * (1.0 / len);
        let centroid = (v[0] + v[1] + v[2]) * (1.0 / 3.0);
        let outwards = normal.dot(&(centroid - centre));
        if outwards < 0.0 {
            normal = -normal;
        }
        out.push(Tri {
            v,
            normal,
            two_sided: outwards.abs() < 1e-7,
            color: [r, g, b],
            alpha: a,
            id,
        });
    }
}

/// The shape's triangles in its own frame (centred on the origin, axis along z).
fn local_triangles(kind: &ShapeKind) -> Vec<[V3; 3]> {
    let pos = |x: f32| if x.is_finite() { x.max(0.0) } else { 0.0 };
    match *kind {
        ShapeKind::Box { half_extents } => box_triangles(half_extents.map(pos)),
        ShapeKind::Cylinder {
            radius,
            half_height,
        } => {
            let (r, h) = (pos(radius), pos(half_height));
            revolve(&[(0.0, -h), (r, -h), (r, h), (0.0, h)])
        }
        ShapeKind::Sphere { radius } => revolve(&arc(pos(radius), 0.0, -90.0, 90.0, SPHERE_RINGS)),
        ShapeKind::Capsule {
            radius,
            half_height,
        } => {
            let (r, h) = (pos(radius), pos(half_height));
            let mut profile = arc(r, -h, -90.0, 0.0, SPHERE_RINGS / 2);
            profile.extend(arc(r, h, 0.0, 90.0, SPHERE_RINGS / 2));
            revolve(&profile)
        }
    }
}

fn box_triangles(h: [f32; 3]) -> Vec<[V3; 3]> {
    let mut tris = Vec::with_capacity(12);
    for axis in 0..3 {
        for side in [-1.0, 1.0] {
            // The face perpendicular to `axis`, its corners in order around it.
            let quad = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)].map(|(a, b)| {
                let mut c = [0.0; 3];
                c[axis] = side * h[axis];
                c[(axis + 1) % 3] = a * h[(axis + 1) % 3];
                c[(axis + 2) % 3] = b * h[(axis + 2) % 3];
                V3::from(c)
            });
            push_quad(&mut tris, quad);
        }
    }
    tris
}

/// Points (radius, z) on a circle of `radius` centred at height `z_centre`, from latitude
/// `from_deg` to `to_deg` in `steps` steps.
fn arc(radius: f32, z_centre: f32, from_deg: f32, to_deg: f32, steps: usize) -> Vec<(f32, f32)> {
    (0..=steps)
        .map(|i| {
            let lat = (from_deg + (to_deg - from_deg) * i as f32 / steps as f32).to_radians();
            (radius * lat.cos(), z_centre + radius * lat.sin())
        })
        .collect()
}

/// The surface swept by revolving the polyline `profile` of (radius, z) points about the z axis.
fn revolve(profile: &[(f32, f32)]) -> Vec<[V3; 3]> {
    let mut tris = Vec::with_capacity(2 * SEGMENTS * profile.len());
    let angle = |s: usize| (s as f32 / SEGMENTS as f32) * std::f32::consts::TAU;
    for s in 0..SEGMENTS {
        let (sin0, cos0) = angle(s).sin_cos();
        let (sin1, cos1) = angle(s + 1).sin_cos();
        for pair in profile.windows(2) {
            let ((r0, z0), (r1, z1)) = (pair[0], pair[1]);
            push_quad(
                &mut tris,
                [
                    v3(r0 * cos0, r0 * sin0, z0),
                    v3(r0 * cos1, r0 * sin1, z0),
                    v3(r1 * cos1, r1 * sin1, z1),
                    v3(r1 * cos0, r1 * sin0, z1),
                ],
            );
        }
    }
    tris
}

/// Splits a planar quad into two triangles (degenerate halves are dropped later).
fn push_quad(tris: &mut Vec<[V3; 3]>, q: [V3; 4]) {
    tris.push([q[0], q[1], q[2]]);
    tris.push([q[0], q[2], q[3]]);
}

// =====================================================================================
// Views: how world points land on a canvas
// =====================================================================================

/// Nothing closer to the camera than this is drawn; triangles crossing it are clipped.
const NEAR_PLANE: f32 = 0.01;

/// A screen-space polygon (a clipped triangle has at most 4 corners). Each corner is
/// (x, y, nearness), where nearness is what the z-buffer compares: larger is nearer, and it
/// interpolates linearly across the screen.
struct Polygon {
    corners: [[f32; 3]; 4],
    len: usize,
}

impl Polygon {
    fn triangles(&self) -> impl Iterator<Item = [[f32; 3]; 3]> + '_ {
        (2..self.len).map(|k| [self.corners[0], self.corners[k - 1], self.corners[k]])
    }
}

/// What the drawing passes need to know about a view.
trait Projection {
    /// The normal to shade `tri` with, facing the viewer; `None` for a back face (every shape is
    /// closed, so back faces are hidden anyway).
    fn facing_normal(&self, tri: &Tri) -> Option<V3>;
    /// Distance from the viewer, for sorting translucent triangles back to front.
    fn distance(&self, p: V3) -> f32;
    /// The part of the triangle the viewer can see, on screen.
    fn screen_polygon(&self, v: &[V3; 3]) -> Polygon;
    /// Unit vector towards the light.
    fn light(&self) -> V3;
    /// Whether surfaces at nearness `far` and `near` are far enough apart in depth that an
    /// outline between them is a silhouette rather than where two shapes meet.
    fn is_depth_step(&self, far: f32, near: f32) -> bool;
    /// `nearness` moved `metres` towards the viewer.
    fn nudge_nearer(&self, nearness: f32, metres: f32) -> f32;
}

/// The main, perspective view.
struct PerspectiveView {
    eye: V3,
    right: V3,
    up: V3,
    forward: V3,
    /// Focal length in pixels.
    focal: f32,
    cx: f32,
    cy: f32,
    light: V3,
}

impl PerspectiveView {
    fn new(camera: &Camera, width: usize, height: usize) -> Self {
        let eye = V3::from(camera.eye);
        let forward = (V3::from(camera.target) - eye).normalized_or(v3(1.0, 0.0, 0.0));
        // If `up` is parallel to the view direction, any perpendicular will do.
        let right = forward.cross(&V3::from(camera.up)).normalized_or_else(|| {
            forward
                .cross(&v3(0.0, 1.0, 0.0))
                .normalized_or(v3(0.0, -1.0, 0.0))
        });
        let up = right.cross(&forward);
        let fov = if camera.fov_y_degrees.is_finite() {
            camera.fov_y_degrees.clamp(1.0, 170.0)
        } else {
            45.0
        };
        let focal = 0.5 * height as f32 / (0.5 * fov.to_radians()).tan();
        // Key light from above, behind the camera and to its left: faces turned to the camera
        // are lit, and the top, left and right faces of a box all get different shades.
        let backwards = v3(-forward.x, -forward.y, 0.0).normalized_or(v3(0.0, 0.0, 0.0));
        let light =
            (v3(0.0, 0.0, 1.0) + backwards * 0.55 - right * 0.45).normalized_or(v3(0.0, 0.0, 1.0));
        PerspectiveView {
            eye,
            right,
            up,
            forward,
            focal,
            cx: 0.5 * width as f32,
            cy: 0.5 * height as f32,
            light,
        }
    }

    /// Camera coordinates: x right, y up, z the depth along the viewing direction.
    fn to_view(&self, p: V3) -> V3 {
        let d = p - self.eye;
        v3(d.dot(&self.right), d.dot(&self.up), d.dot(&self.forward))
    }

    /// Screen position of a camera-space point in front of the camera, with 1/depth as nearness.
    fn view_to_screen(&self, v: V3) -> [f32; 3] {
        let inv_z = 1.0 / v.z;
        [
            self.cx + v.x * inv_z * self.focal,
            self.cy - v.y * inv_z * self.focal,
            inv_z,
        ]
    }

    /// The world direction through screen point (sx, sy), scaled so that its depth component is
    /// 1: `eye + ray * depth` is the point at that depth.
    fn ray(&self, sx: f32, sy: f32) -> V3 {
        self.forward
            + self.right * ((sx - self.cx) / self.focal)
            + self.up * ((self.cy - sy) / self.focal)
    }
}

impl Projection for PerspectiveView {
    fn facing_normal(&self, tri: &Tri) -> Option<V3> {
        let towards_eye = self.eye - tri.centroid();
        if tri.normal.dot(&towards_eye) > 0.0 {
            Some(tri.normal)
        } else if tri.two_sided {
            Some(-tri.normal)
        } else {
            None
        }
    }

    fn distance(&self, p: V3) -> f32 {
        self.to_view(p).z
    }

    fn screen_polygon(&self, v: &[V3; 3]) -> Polygon {
        let clipped = clip_near(v.map(|p| self.to_view(p)));
        let mut polygon = Polygon {
            corners: [[0.0; 3]; 4],
            len: clipped.len,
        };
        for k in 0..clipped.len {
            polygon.corners[k] = self.view_to_screen(clipped.corners[k]);
        }
        polygon
    }

    fn light(&self) -> V3 {
        self.light
    }

    fn is_depth_step(&self, far: f32, near: f32) -> bool {
        // Nearness is 1 / depth; the sky's 0 is infinitely far. A step must exceed 1.5 cm, or
        // 0.6 % of the depth where a pixel covers more than that of a sloping surface.
        let (far, near) = (1.0 / far, 1.0 / near);
        far - near > (0.006 * near).max(0.015)
    }

    fn nudge_nearer(&self, nearness: f32, metres: f32) -> f32 {
        let depth = 1.0 / nearness;
        1.0 / (depth - metres).max(0.5 * depth)
    }
}

struct ViewPolygon {
    corners: [V3; 4],
    len: usize,
}

/// The part of a camera-space triangle in front of the near plane (Sutherland-Hodgman against
/// one plane: 0, 3 or 4 corners). Without it, a triangle reaching behind the camera would
/// project to nonsense.
fn clip_near(v: [V3; 3]) -> ViewPolygon {
    let mut out = ViewPolygon {
        corners: [V3::zeros(); 4],
        len: 0,
    };
    for k in 0..3 {
        let (a, b) = (v[k], v[(k + 1) % 3]);
        let (a_in, b_in) = (a.z >= NEAR_PLANE, b.z >= NEAR_PLANE);
        if a_in {
            out.corners[out.len] = a;
            out.len += 1;
        }
        if a_in != b_in {
            let t = (NEAR_PLANE - a.z) / (b.z - a.z);
            out.corners[out.len] = a + (b - a) * t;
            out.corners[out.len].z = NEAR_PLANE;
            out.len += 1;
        }
    }
    out
}

/// An orthographic view straight down, used for the inset and the shadow height map.
/// Nearness is the world height z.
struct TopView {
    /// World (x, y) at the canvas centre.
    centre: [f32; 2],
    /// World horizontal directions (unit, perpendicular) of canvas right and canvas up.
    right: [f32; 2],
    up: [f32; 2],
    pixels_per_metre: f32,
    cx: f32,
    cy: f32,
    light: V3,
}

impl TopView {
    fn screen(&self, p: V3) -> [f32; 3] {
        let (dx, dy) = (p.x - self.centre[0], p.y - self.centre[1]);
        let a = dx * self.right[0] + dy * self.right[1];
        let b = dx * self.up[0] + dy * self.up[1];
        [
            self.cx + a * self.pixels_per_metre,
            self.cy - b * self.pixels_per_metre,
            p.z,
        ]
    }

    /// The world (x, y) under screen point (sx, sy).
    fn world_xy(&self, sx: f32, sy: f32) -> [f32; 2] {
        let a = (sx - self.cx) / self.pixels_per_metre;
        let b = (self.cy - sy) / self.pixels_per_metre;
        [
            self.centre[0] + a * self.right[0] + b * self.up[0],
            self.centre[1] + a * self.right[1] + b * self.up[1],
        ]
    }
}

impl Projection for TopView {
    fn facing_normal(&self, tri: &Tri) -> Option<V3> {
        if tri.normal.z > 1e-6 {
            Some(tri.normal)
        } else if tri.two_sided && tri.normal.z < -1e-6 {
            Some(-tri.normal)
        } else {
            None
        }
    }

    fn distance(&self, p: V3) -> f32 {
        -p.z
    }

    fn screen_polygon(&self, v: &[V3; 3]) -> Polygon {
        let s = v.map(|p| self.screen(p));
        Polygon {
            corners: [s[0], s[1], s[2], [0.0; 3]],
            len: 3,
        }
    }

    fn light(&self) -> V3 {
        self.light
    }

    fn is_depth_step(&self, far: f32, near: f32) -> bool {
        near - far > 0.004 // heights; a receptor ring stands about 1 cm proud of the table
    }

    fn nudge_nearer(&self, nearness: f32, metres: f32) -> f32 {
        nearness + metres
    }
}

// =====================================================================================
// Canvas and rasterizer
// =====================================================================================

/// A linear-colour frame buffer with a z-buffer and the per-pixel facts later passes need.
struct Canvas {
    width: usize,
    height: usize,
    color: Vec<Rgb>,
    /// Nearness (see [`Polygon`]) of what each pixel shows.
    depth: Vec<f32>,
    /// Which shape each pixel shows (0: sky or ground).
    id: Vec<u32>,
    /// Whether the surface shown faces up enough to receive a drop shadow.
    faces_up: Vec<bool>,
}

impl Canvas {
    fn new(width: usize, height: usize, empty_depth: f32) -> Self {
        let n = width * height;
        Canvas {
            width,
            height,
            color: vec![[0.0; 3]; n],
            depth: vec![empty_depth; n],
            id: vec![0; n],
            faces_up: vec![false; n],
        }
    }

    fn to_rgb(&self) -> RgbImage {
        let table = srgb_table();
        let mut pixels = vec![0; 3 * self.color.len()];
        for (out, c) in pixels.chunks_exact_mut(3).zip(&self.color) {
            for k in 0..3 {
                out[k] = srgb_from_table(table, c[k]);
            }
        }
        RgbImage {
            width: self.width as u32,
            height: self.height as u32,
            pixels,
        }
    }
}

/// Calls `plot(pixel_index, nearness)` for every pixel of a `width` x `height` canvas whose
/// centre lies inside the screen-space triangle `s` (either winding), with nearness
/// interpolated linearly across it.
fn rasterize(width: usize, height: usize, s: [[f32; 3]; 3], mut plot: impl FnMut(usize, f32)) {
    let [a, b, c] = s;
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if !area.is_finite() || area.abs() <= 1e-9 {
        return;
    }
    let min_x = a[0].min(b[0]).min(c[0]).floor().max(0.0);
    let max_x = a[0].max(b[0]).max(c[0]).ceil().min(width as f32);
    let min_y = a[1].min(b[1]).min(c[1]).floor().max(0.0);
    let max_y = a[1].max(b[1]).max(c[1]).ceil().min(height as f32);
    if !(min_x < max_x && min_y < max_y) {
        return; // off screen
    }
    let (x0, x1, y0, y1) = (
        min_x as usize,
        max_x as usize,
        min_y as usize,
        max_y as usize,
    );

    // Barycentric weights are edge functions divided by the area (dividing by a signed area
    // makes them positive inside for either winding). They change by a constant per pixel
    // step, so each row only adds.
    let inv = 1.0 / area;
    let edge = |p: [f32; 3], q: [f32; 3], x: f32, y: f32| {
        ((q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0])) * inv
    };
    let step = |p: [f32; 3], q: [f32; 3]| -(q[1] - p[1]) * inv;
    let (step_a, step_b, step_c) = (step(b, c), step(c, a), step(a, b));
    let first_x = x0 as f32 + 0.5;
    for y in y0..y1 {
        let py = y as f32 + 0.5;
        let (mut wa, mut wb, mut wc) = (
            edge(b, c, first_x, py),
            edge(c, a, first_x, py),
            edge(a, b, first_x, py),
        );
        let row = y * width;
        for x in x0..x1 {
            if wa >= 0.0 && wb >= 0.0 && wc >= 0.0 {
                plot(row + x, wa * a[2] + wb * b[2] + wc * c[2]);
            }
            wa += step_a;
            wb += step_b;
            wc += step_c;
        }
    }
}

/// Flat Lambert shading plus a hemispheric ambient term (up-facing surfaces catch more sky), so
/// faces turned away from the light still show their form.
fn shade(color: Rgb, normal: V3, light: V3) -> Rgb {
    let diffuse = normal.dot(&light).max(0.0);
    let sky = 0.5 + 0.5 * normal.z;
    scale_rgb(color, 0.18 + 0.17 * sky + 0.68 * diffuse)
}

fn draw_opaque(canvas: &mut Canvas, view: &impl Projection, tris: &[Tri]) {
    let (width, height) = (canvas.width, canvas.height);
    for tri in tris.iter().filter(|t| t.is_opaque()) {
        let Some(normal) = view.facing_normal(tri) else {
            continue;
        };
        let color = shade(tri.color, normal, view.light());
        let faces_up = normal.z > 0.5;
        let mut polygon = view.screen_polygon(&tri.v);
        if tri.id % 2 == 1 {
            // Where two shapes share a surface (the coinciding spherical caps of consecutive
            // arm links), their differently tessellated facets would interleave into speckle.
            // Every other shape is drawn a hair (2 mm) nearer, so one of them wins throughout.
            for corner in &mut polygon.corners[..polygon.len] {
                corner[2] = view.nudge_nearer(corner[2], 0.002);
            }
        }
        for screen_tri in polygon.triangles() {
            rasterize(width, height, screen_tri, |i, nearness| {
                if nearness > canvas.depth[i] {
                    canvas.depth[i] = nearness;
                    canvas.color[i] = color;
                    canvas.id[i] = tri.id;
                    canvas.faces_up[i] = faces_up;
                }
            });
        }
    }
}

/// Blends translucent triangles, farthest first, over what is already drawn. Back faces are
/// culled so a translucent sphere is one layer of glass, not two.
fn draw_translucent(canvas: &mut Canvas, view: &impl Projection, tris: &[Tri]) {
    let mut glass: Vec<(f32, &Tri, V3)> = tris
        .iter()
        .filter(|t| !t.is_opaque())
        .filter_map(|t| {
            view.facing_normal(t)
                .map(|n| (view.distance(t.centroid()), t, n))
        })
        .collect();
    if glass.is_empty() {
        return;
    }
    glass.sort_by(|a, b| b.0.total_cmp(&a.0));
    let (width, height) = (canvas.width, canvas.height);
    let mut glass_id = vec![0u32; width * height];
    for (_, tri, normal) in glass {
        let color = shade(tri.color, normal, view.light());
        for screen_tri in view.screen_polygon(&tri.v).triangles() {
            rasterize(width, height, screen_tri, |i, nearness| {
                if nearness > canvas.depth[i] {
                    canvas.color[i] = mix_rgb(canvas.color[i], color, tri.alpha);
                    glass_id[i] = tri.id;
                }
            });
        }
    }
    // A rim on each translucent shape, drawn on its inside so the glass stays see-through.
    let rim = outline_pixels(width, height, &glass_id, |i, j| {
        Some(if glass_id[i] != 0 { i } else { j })
    });
    for i in rim {
        if glass_id[i] != 0 {
            canvas.color[i] = scale_rgb(canvas.color[i], 0.6);
        }
    }
}

/// Darkens the farther pixel wherever two neighbouring pixels show different shapes at clearly
/// different depths: a thin outline just outside each shape's silhouette. Where two shapes
/// merely intersect (overlapping arm links, a cube resting on the table) depth is continuous
/// and no line is drawn, so faceted intersections do not turn into dotted seams.
fn draw_outlines(canvas: &mut Canvas, view: &impl Projection) {
    let depth = &canvas.depth;
    let marked = outline_pixels(canvas.width, canvas.height, &canvas.id, |i, j| {
        let (far, near) = if depth[i] < depth[j] { (i, j) } else { (j, i) };
        view.is_depth_step(depth[far], depth[near]).then_some(far)
    });
    for i in marked {
        canvas.color[i] = scale_rgb(canvas.color[i], 0.45);
    }
}

/// The pixels to darken for an outline: for each pair of horizontally or vertically adjacent
/// pixels with different `ids`, the one `pick(i, j)` chooses, if any (each listed once).
fn outline_pixels(
    width: usize,
    height: usize,
    ids: &[u32],
    pick: impl Fn(usize, usize) -> Option<usize>,
) -> Vec<usize> {
    let mut marked = vec![false; width * height];
    for y in 0..height {
        for x in 0..width {
            let i = y * width + x;
            for j in [i + 1, i + width] {
                let neighbour = if j == i + 1 {
                    x + 1 < width
                } else {
                    y + 1 < height
                };
                if neighbour && ids[i] != ids[j] {
                    if let Some(k) = pick(i, j) {
                        marked[k] = true;
                    }
                }
            }
        }
    }
    marked
        .iter()
        .enumerate()
        .filter_map(|(i, &m)| m.then_some(i))
        .collect()
}

// =====================================================================================
// Sky, ground and drop shadows
// =====================================================================================

const SKY_ZENITH: Rgb = [0.36, 0.50, 0.72];
const HAZE: Rgb = [0.78, 0.81, 0.85];
const GROUND: Rgb = [0.50, 0.49, 0.46];
const GRID_MINOR: f32 = 0.25;
const GRID_MAJOR: f32 = 1.0;

fn draw_sky_and_ground(canvas: &mut Canvas, view: &PerspectiveView) {
    let width = canvas.width;
    // Where the pixel centres of this row and of the row below meet the ground (and at what
    // depth), so each pixel can see how fast the ground coordinates change towards its right
    // and lower neighbours: the grid's anti-aliasing (the shader trick `fwidth`).
    let ground_row = |y: usize, row: &mut Vec<Option<(V3, f32)>>| {
        row.clear();
        row.extend((0..=width).map(|x| {
            let ray = view.ray(x as f32 + 0.5, y as f32 + 0.5);
            ground_hit(view, ray).map(|t| (view.eye + ray * t, t))
        }));
    };
    let (mut here, mut below) = (Vec::with_capacity(width + 1), Vec::with_capacity(width + 1));
    ground_row(0, &mut below);
    for y in 0..canvas.height {
        std::mem::swap(&mut here, &mut below);
        ground_row(y + 1, &mut below);
        for x in 0..width {
            let i = y * width + x;
            if canvas.depth[i] > 0.0 && here[x].is_none_or(|(_, t)| 1.0 / t <= canvas.depth[i]) {
                continue; // a shape in front: no need to work out the floor behind it
            }
            let Some((hit, t)) = here[x] else {
                let ray = view.ray(x as f32 + 0.5, y as f32 + 0.5);
                let elevation = ray.z / ray.norm();
                canvas.color[i] = mix_rgb(HAZE, SKY_ZENITH, elevation.clamp(0.0, 1.0).sqrt());
                continue;
            };
            let right = here[x + 1].map_or(hit, |(p, _)| p);
            let down = below[x].map_or(hit, |(p, _)| p);
            let fw = [
                (right.x - hit.x).abs() + (down.x - hit.x).abs(),
                (right.y - hit.y).abs() + (down.y - hit.y).abs(),
            ];
            let haze = ((t - 3.0) * (1.0 / 12.0)).clamp(0.0, 0.85);
            canvas.color[i] = mix_rgb(ground_color([hit.x, hit.y], fw), HAZE, haze);
            canvas.depth[i] = 1.0 / t;
            canvas.faces_up[i] = true;
        }
    }
}

/// Depth along `ray` (see [`PerspectiveView::ray`]) at which it meets the plane z = 0.
fn ground_hit(view: &PerspectiveView, ray: V3) -> Option<f32> {
    let t = -view.eye.z / ray.z;
    (t > NEAR_PLANE && t.is_finite()).then_some(t)
}

/// The floor colour at world (x, y), with grid lines about a pixel wide; `fw` is how much x
/// and y change per pixel there. Lines fade out where they would be denser than the pixels.
fn ground_color(p: [f32; 2], fw: [f32; 2]) -> Rgb {
    let color = GROUND;
    let mut light = 1.0;
    for axis in 0..2 {
        let fw = fw[axis].max(1e-6);
        let inv_fw = 1.0 / fw;
        for (spacing, darkness) in [(GRID_MINOR, 0.25), (GRID_MAJOR, 0.45)] {
            let u = p[axis] * (1.0 / spacing);
            let distance = (u - round_fast(u)).abs() * spacing;
            let coverage = (1.0 - distance * inv_fw).clamp(0.0, 1.0);
            let fade = (1.5 - 5.0 * fw * (1.0 / spacing)).clamp(0.0, 1.0);
            light *= 1.0 - darkness * coverage * fade;
        }
    }
    scale_rgb(color, light)
}

/// `x` rounded to the nearest integer, for |x| < 2^31 (else unchanged). `f32::round` can be a
/// library call, and the grid needs four roundings for each of the frame's pixels.
fn round_fast(x: f32) -> f32 {
    if x.abs() < 2.0e9 {
        let t = x + 0.5;
        let i = t as i32 as f32; // truncates towards zero
        if i > t {
            i - 1.0
        } else {
            i
        }
    } else {
        x
    }
}

/// A top-down height map of the scene: for each cell, the highest opaque surface and the
/// highest translucent surface above it.
struct ShadowMap {
    view: TopView,
    width: usize,
    height: usize,
    opaque_top: Vec<f32>,
    glass_top: Vec<f32>,
}

/// Light left on a surface under an opaque / a translucent shape.
const OPAQUE_SHADOW: f32 = 0.55;
const GLASS_SHADOW: f32 = 0.8;
/// A surface casts no shadow on itself: the height map must be this much above a point.
const SHADOW_BIAS: f32 = 0.01;

impl ShadowMap {
    fn build(tris: &[Tri]) -> Option<Self> {
        const MAX_CELLS: f32 = 512.0;
        const FINEST_CELL: f32 = 0.003;
        let (min, max) = xy_bounds(tris.iter().flat_map(|t| t.v), [1.0, 0.0], [0.0, 1.0])?;
        let cell = ((max[0] - min[0]).max(max[1] - min[1]) / MAX_CELLS).max(FINEST_CELL);
        let width = ((max[0] - min[0]) / cell).ceil() as usize + 2;
        let height = ((max[1] - min[1]) / cell).ceil() as usize + 2;
        let view = TopView {
            centre: [0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1])],
            right: [1.0, 0.0],
            up: [0.0, 1.0],
            pixels_per_metre: 1.0 / cell,
            cx: 0.5 * width as f32,
            cy: 0.5 * height as f32,
            light: v3(0.0, 0.0, 1.0),
        };
        let mut map = ShadowMap {
            view,
            width,
            height,
            opaque_top: vec![f32::NEG_INFINITY; width * height],
            glass_top: vec![f32::NEG_INFINITY; width * height],
        };
        for tri in tris {
            if map.view.facing_normal(tri).is_none() {
                continue; // the top of a closed shape is made of its up-facing triangles
            }
            let top = if tri.is_opaque() {
                &mut map.opaque_top
            } else {
                &mut map.glass_top
            };
            for screen_tri in map.view.screen_polygon(&tri.v).triangles() {
                rasterize(width, height, screen_tri, |i, z| top[i] = top[i].max(z));
            }
        }
        Some(map)
    }

    /// How much of the vertical light reaches world point `p` (1: all of it).
    fn light_at(&self, p: V3) -> f32 {
        let [sx, sy, _] = self.view.screen(p);
        if !(sx >= 0.0 && sy >= 0.0 && sx < self.width as f32 && sy < self.height as f32) {
            return 1.0;
        }
        let i = sy as usize * self.width + sx as usize;
        if self.opaque_top[i] > p.z + SHADOW_BIAS {
            OPAQUE_SHADOW
        } else if self.glass_top[i] > p.z + SHADOW_BIAS {
            GLASS_SHADOW
        } else {
            1.0
        }
    }
}

/// Bounds of `points` in the horizontal frame spanned by unit vectors `a` and `b`: the
/// (min, max) of their coordinates along a and b; `None` if there are no finite points.
fn xy_bounds(
    points: impl Iterator<Item = V3>,
    a: [f32; 2],
    b: [f32; 2],
) -> Option<([f32; 2], [f32; 2])> {
    let mut bounds: Option<([f32; 2], [f32; 2])> = None;
    for p in points {
        let c = [p.x * a[0] + p.y * a[1], p.x * b[0] + p.y * b[1]];
        if !(c[0].is_finite() && c[1].is_finite()) {
            continue;
        }
        let (min, max) = bounds.get_or_insert((c, c));
        for k in 0..2 {
            min[k] = min[k].min(c[k]);
            max[k] = max[k].max(c[k]);
        }
    }
    bounds
}

fn apply_shadows(canvas: &mut Canvas, view: &PerspectiveView, shadows: &ShadowMap) {
    for y in 0..canvas.height {
        for x in 0..canvas.width {
            let i = y * canvas.width + x;
            if !canvas.faces_up[i] || canvas.depth[i] <= 0.0 {
                continue;
            }
            // Back from the z-buffer to the world point this pixel shows.
            let p = view.eye + view.ray(x as f32 + 0.5, y as f32 + 0.5) * (1.0 / canvas.depth[i]);
            let light = shadows.light_at(p);
            if light < 1.0 {
                canvas.color[i] = scale_rgb(canvas.color[i], light);
            }
        }
    }
}

// =====================================================================================
// Overlays: the top-down inset and the legend
// =====================================================================================

pub(crate) const INK: [u8; 3] = [20, 20, 24];
pub(crate) const PAPER: [u8; 3] = [250, 250, 246];

/// Text scale: 5x7 glyphs are legible at 2x on a 480-pixel-high picture.
pub(crate) fn text_scale(image: &RgbImage) -> usize {
    (image.height as usize / 240).clamp(1, 4)
}

/// A small orthographic view from straight above in the bottom-left corner. It is rotated so
/// that its "up" is the direction the main camera looks in (left and right agree with the main
/// view), and world X/Y arrows say how it sits in the world.
fn draw_inset(image: &mut RgbImage, tris: &[Tri], camera: &Camera) {
    let (width, height) = (image.width as usize, image.height as usize);
    if width < 160 || height < 120 || tris.is_empty() {
        return;
    }
    let look = v3(
        camera.target[0] - camera.eye[0],
        camera.target[1] - camera.eye[1],
        0.0,
    );
    // Looking straight down, the main view's "up" is the camera's up vector.
    let look =
        look.normalized_or(v3(camera.up[0], camera.up[1], 0.0).normalized_or(v3(1.0, 0.0, 0.0)));
    let up = [look.x, look.y];
    let right = [look.y, -look.x];
    let Some((min, max)) = xy_bounds(tris.iter().flat_map(|t| t.v), right, up) else {
        return;
    };

    // Size: a quarter of the picture's width, its height following the scene's footprint.
    let margin = 0.1 * (max[0] - min[0]).max(max[1] - min[1]).max(0.1);
    let (extent_a, extent_b) = (
        max[0] - min[0] + 2.0 * margin,
        max[1] - min[1] + 2.0 * margin,
    );
    let inset_w = (0.25 * width as f32).round() as usize;
    let inset_h = ((inset_w as f32 * extent_b / extent_a).round() as usize)
        .clamp(inset_w / 2, (0.32 * height as f32) as usize);
    let pixels_per_metre = (inset_w as f32 / extent_a).min(inset_h as f32 / extent_b);
    let (ca, cb) = (0.5 * (min[0] + max[0]), 0.5 * (min[1] + max[1]));
    let view = TopView {
        centre: [ca * right[0] + cb * up[0], ca * right[1] + cb * up[1]],
        right,
        up,
        pixels_per_metre,
        cx: 0.5 * inset_w as f32,
        cy: 0.5 * inset_h as f32,
        light: (v3(0.0, 0.0, 1.0) - v3(right[0], right[1], 0.0) * 0.35
            + v3(up[0], up[1], 0.0) * 0.35)
            .normalized_or(v3(0.0, 0.0, 1.0)),
    };

    let mut canvas = Canvas::new(inset_w, inset_h, 0.0);
    for y in 0..inset_h {
        for x in 0..inset_w {
            let p = view.world_xy(x as f32 + 0.5, y as f32 + 0.5);
            let fw = 1.0 / pixels_per_metre * 1.2;
            canvas.color[y * inset_w + x] = ground_color(p, [fw, fw]);
        }
    }
    draw_opaque(&mut canvas, &view, tris);
    draw_outlines(&mut canvas, &view);
    draw_translucent(&mut canvas, &view, tris);
    let inset = canvas.to_rgb();

    // Framed, with a title strip above it so the title hides none of the view.
    let scale = text_scale(image);
    let pad = 4 * scale;
    let title_h = 10 * scale;
    let (left, top) = (pad, height - inset_h - pad);
    fill_rect(
        image,
        left - 1,
        top - title_h - 1,
        inset_w + 2,
        inset_h + title_h + 2,
        INK,
    );
    fill_rect(image, left, top - title_h, inset_w, title_h - 1, PAPER);
    draw_text(
        image,
        left + 2 * scale,
        top - title_h + (3 * scale) / 2,
        "TOP VIEW",
        scale,
        INK,
    );
    for y in 0..inset_h {
        let src = &inset.pixels[3 * y * inset_w..3 * (y + 1) * inset_w];
        let start = 3 * ((top + y) * width + left);
        image.pixels[start..start + 3 * inset_w].copy_from_slice(src);
    }
    draw_axis_arrows(image, &view, left + inset_w, top + inset_h, scale);
}

/// World +X and +Y arrows in the bottom-right corner of the inset, whose bottom-right corner is
/// at (right, bottom) in the picture. They are drawn in ink on a light halo, so they stay
/// legible over whatever is under them while hiding little of it.
fn draw_axis_arrows(
    image: &mut RgbImage,
    view: &TopView,
    right: usize,
    bottom: usize,
    scale: usize,
) {
    let s = scale as f32;
    let length = 9.0 * s;
    let offset = length + 8.0 * s; // room for an arrow and its label in any direction
    let origin = [right as f32 - offset, bottom as f32 - offset];
    for (pen, color) in [(3, PAPER), (1, INK)] {
        for (axis, name) in [([1.0, 0.0], "X"), ([0.0, 1.0], "Y")] {
            // Screen direction of the world axis (screen y grows downwards).
            let d = [
                axis[0] * view.right[0] + axis[1] * view.right[1],
                -(axis[0] * view.up[0] + axis[1] * view.up[1]),
            ];
            let tip = [origin[0] + d[0] * length, origin[1] + d[1] * length];
            draw_line(image, origin, tip, pen, color);
            for side in [-1.0, 1.0] {
                let barb = [
                    tip[0] - (d[0] + side * d[1] * 0.6) * 3.0 * s,
                    tip[1] - (d[1] - side * d[0] * 0.6) * 3.0 * s,
                ];
                draw_line(image, tip, barb, pen, color);
            }
            let label = [
                tip[0] + d[0] * 4.0 * s - 2.5 * s,
                tip[1] + d[1] * 5.0 * s - 3.5 * s,
            ];
            let (x, y) = (label[0].max(1.0) as usize, label[1].max(1.0) as usize);
            if pen == 1 {
                draw_text(image, x, y, name, scale, color);
            } else {
                for (dx, dy) in [(0, 1), (2, 1), (1, 0), (1, 2)] {
                    draw_text(image, x + dx - 1, y + dy - 1, name, scale, color);
                }
            }
        }
    }
}

/// Legend entries: the label and the name fragments of the shapes it stands for.
const LEGEND: [(&str, &[&str]); 4] = [
    ("OBJECT", &["object"]),
    ("TARGET", &["target", "goal"]),
    ("RECEPTOR", &["receptor"]),
    ("GRIPPER", &["gripper", "finger"]),
];

/// The shape a legend entry stands for: preferably one whose name starts with a fragment
/// ("gripper/palm/0"), else one whose name contains it. Arm links can be named after the
/// gripper too (Fetch's "gripper_link"), but "arm/gripper_link/0" is painted like the arm.
fn legend_shape<'a>(snapshot: &'a SceneSnapshot, fragments: &[&str]) -> Option<&'a ShapeInstance> {
    let find = |matches: &dyn Fn(&str, &str) -> bool| {
        snapshot.shapes.iter().find(|s| {
            let name = s.name.to_ascii_lowercase();
            fragments.iter().any(|f| matches(&name, f))
        })
    };
    find(&|name, f| name.starts_with(f)).or_else(|| find(&|name, f| name.contains(f)))
}

/// A panel in the top-left corner: a colour swatch and a name for each of the object, target,
/// receptor and gripper present in the scene, then the snapshot's time.
fn draw_legend(image: &mut RgbImage, snapshot: &SceneSnapshot) {
    let scale = text_scale(image);
    let mut lines: Vec<(Option<[f32; 4]>, String)> = Vec::new();
    for (label, fragments) in LEGEND {
        if let Some(shape) = legend_shape(snapshot, fragments) {
            lines.push((Some(shape.color), label.to_string()));
        }
    }
    lines.push((None, format!("T = {:.2} S", snapshot.time)));

    let (glyph_w, line_h, pad) = (6 * scale, 10 * scale, 3 * scale);
    let swatch = 7 * scale;
    let chars = lines.iter().map(|(_, text)| text.len()).max().unwrap_or(0);
    let panel_w = pad + swatch + 2 * scale + chars * glyph_w + pad;
    let panel_h = pad + lines.len() * line_h + pad - 3 * scale;
    if panel_w + 2 * pad > image.width as usize || panel_h + 2 * pad > image.height as usize {
        return; // too small a picture for a legend
    }
    let (left, top) = (pad, pad);
    fill_rect(image, left - 1, top - 1, panel_w + 2, panel_h + 2, INK);
    blend_rect(image, left, top, panel_w, panel_h, PAPER, 0.85);
    for (k, (color, text)) in lines.iter().enumerate() {
        let y = top + pad + k * line_h;
        let text_x = left + pad + swatch + 2 * scale;
        if let Some([r, g, b, a]) = *color {
            fill_rect(image, left + pad - 1, y - 1, swatch + 2, swatch + 2, INK);
            fill_rect(image, left + pad, y, swatch, swatch, PAPER); // what a translucent colour is seen over
            blend_rect(
                image,
                left + pad,
                y,
                swatch,
                swatch,
                [r, g, b].map(linear_to_srgb),
                a.clamp(0.0, 1.0),
            );
            draw_text(image, text_x, y, text, scale, INK);
        } else {
            draw_text(image, left + pad, y, text, scale, INK);
        }
    }
}

pub(crate) fn fill_rect(
    image: &mut RgbImage,
    x: usize,
    y: usize,
    w: usize,
    h: usize,
    color: [u8; 3],
) {
    blend_rect(image, x, y, w, h, color, 1.0);
}

/// Blends `color` with opacity `alpha` over a rectangle (clipped to the picture).
pub(crate) fn blend_rect(
    image: &mut RgbImage,
    x: usize,
    y: usize,
    w: usize,
    h: usize,
    color: [u8; 3],
    alpha: f32,
) {
    let (width, height) = (image.width as usize, image.height as usize);
    for py in y..(y + h).min(height) {
        for px in x..(x + w).min(width) {
            let i = 3 * (py * width + px);
            for (channel, &new) in image.pixels[i..i + 3].iter_mut().zip(&color) {
                let old = *channel as f32;
                *channel = (old + (new as f32 - old) * alpha).round() as u8;
            }
        }
    }
}

/// Draws a line with a square pen `pen` pixels wide, by stepping along it half a pixel at a time.
pub(crate) fn draw_line(
    image: &mut RgbImage,
    a: [f32; 2],
    b: [f32; 2],
    pen: usize,
    color: [u8; 3],
) {
    let steps = (2.0 * (b[0] - a[0]).abs().max((b[1] - a[1]).abs()))
        .ceil()
        .max(1.0) as usize;
    let half = (pen / 2) as f32;
    for k in 0..=steps {
        let t = k as f32 / steps as f32;
        let (x, y) = (
            a[0] + (b[0] - a[0]) * t - half,
            a[1] + (b[1] - a[1]) * t - half,
        );
        if x >= 0.0 && y >= 0.0 {
            fill_rect(image, x as usize, y as usize, pen, pen, color);
        }
    }
}

/// Draws `text` with the built-in 5x7 font, each font pixel a `scale` x `scale` square, with its
/// top-left corner at (x, y). Letters are drawn as capitals.
pub(crate) fn draw_text(
    image: &mut RgbImage,
    x: usize,
    y: usize,
    text: &str,
    scale: usize,
    color: [u8; 3],
) {
    for (k, ch) in text.chars().enumerate() {
        let rows = glyph(ch);
        for (row, bits) in rows.iter().enumerate() {
            for col in 0..5 {
                if bits & (0x10 >> col) != 0 {
                    fill_rect(
                        image,
                        x + (6 * k + col) * scale,
                        y + row * scale,
                        scale,
                        scale,
                        color,
                    );
                }
            }
        }
    }
}

/// The 5x7 bitmap of a character: seven rows, the five low bits of each the pixels from left
/// to right. Unknown characters come out as '?'.
fn glyph(ch: char) -> [u8; 7] {
    match ch.to_ascii_uppercase() {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        ' ' => [0; 7],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x00, 0x04],
    }
}

// =====================================================================================
// Colour encoding and files
// =====================================================================================

/// Linear [0, 1] to an 8-bit sRGB value.
fn linear_to_srgb(v: f32) -> u8 {
    srgb_from_table(srgb_table(), v)
}

const SRGB_TABLE_SIZE: usize = 4096;

/// The linear-to-sRGB lookup table: a powf per channel per pixel would cost more than the rest
/// of the frame.
fn srgb_table() -> &'static [u8; SRGB_TABLE_SIZE] {
    static TABLE: OnceLock<[u8; SRGB_TABLE_SIZE]> = OnceLock::new();
    TABLE.get_or_init(|| {
        std::array::from_fn(|i| {
            let l = i as f32 / (SRGB_TABLE_SIZE - 1) as f32;
            let s = if l <= 0.003_130_8 {
                12.92 * l
            } else {
                1.055 * l.powf(1.0 / 2.4) - 0.055
            };
            (s * 255.0).round() as u8
        })
    })
}

fn srgb_from_table(table: &[u8; SRGB_TABLE_SIZE], v: f32) -> u8 {
    // `as usize` maps NaN to 0.
    table[((v.clamp(0.0, 1.0) * (SRGB_TABLE_SIZE - 1) as f32 + 0.5) as usize)
        .min(SRGB_TABLE_SIZE - 1)]
}

/// Levels per channel of the fixed GIF palette: 6 x 7 x 6 = 252 colours (green gets the extra
/// level because the eye is most sensitive to it).
const GIF_LEVELS: [usize; 3] = [6, 7, 6];

/// The fixed GIF palette, RGB triples; index = (r * 7 + g) * 6 + b, the last 4 entries unused.
fn gif_palette() -> Vec<u8> {
    let level = |l: usize, levels: usize| (l * 255 / (levels - 1)) as u8;
    let mut palette = Vec::with_capacity(3 * 256);
    for r in 0..GIF_LEVELS[0] {
        for g in 0..GIF_LEVELS[1] {
            for b in 0..GIF_LEVELS[2] {
                palette.extend([
                    level(r, GIF_LEVELS[0]),
                    level(g, GIF_LEVELS[1]),
                    level(b, GIF_LEVELS[2]),
                ]);
            }
        }
    }
    palette.resize(3 * 256, 0);
    palette
}

/// Palette indices for `image`, with 4x4 ordered dithering so that smooth shading does not
/// band into the palette's few levels.
fn quantize_for_gif(image: &RgbImage) -> Vec<u8> {
    const BAYER: [[u8; 4]; 4] = [[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]];
    let width = image.width as usize;
    image
        .pixels
        .chunks_exact(3)
        .enumerate()
        .map(|(i, rgb)| {
            let threshold = (BAYER[(i / width) % 4][(i % width) % 4] as f32 + 0.5) / 16.0;
            let q = |c: usize| {
                let top = (GIF_LEVELS[c] - 1) as f32;
                ((rgb[c] as f32 / 255.0 * top + threshold) as usize).min(GIF_LEVELS[c] - 1)
            };
            ((q(0) * GIF_LEVELS[1] + q(1)) * GIF_LEVELS[2] + q(2)) as u8
        })
        .collect()
}

fn encode_png(out: &mut BufWriter<File>, image: &RgbImage) -> Result<(), png::EncodingError> {
    let mut encoder = png::Encoder::new(out, image.width, image.height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&image.pixels)?;
    writer.finish()
}

fn check_size(path: &Path, options: &RenderOptions) -> Result<(), RenderError> {
    match options.size_problem() {
        Some(why) => Err(RenderError::BadSize {
            path: path.into(),
            why,
        }),
        None => Ok(()),
    }
}

/// Writes a file through `write`, so that `path` either keeps its old contents or gets the
/// complete new ones, never half a picture (`crate::atomic`), keeping `write`'s own error.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), RenderError>,
) -> Result<(), RenderError> {
    let mut failure = None;
    let result = mamic_util::atomic::write_atomically(path, |out| {
        write(out).map_err(|e| {
            failure = Some(e);
            std::io::Error::other("rendering failed")
        })
    });
    match (result, failure) {
        (_, Some(e)) => Err(e),
        (Err(source), None) => Err(RenderError::Io {
            path: path.into(),
            source,
        }),
        (Ok(()), None) => Ok(()),
    }
}

// =====================================================================================
// Tests
// =====================================================================================

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(name: &str, kind: ShapeKind, position: [f32; 3], color: [f32; 4]) -> ShapeInstance {
        ShapeInstance {
            name: name.into(),
            kind,
            position,
            rotation: [0.0, 0.0, 0.0, 1.0],
            color,
        }
    }

    fn cube(name: &str, centre: [f32; 3], half: f32, color: [f32; 4]) -> ShapeInstance {
        shape(
            name,
            ShapeKind::Box {
                half_extents: [half; 3],
            },
            centre,
            color,
        )
    }

    /// A capsule from `a` to `b`: its z axis rotated onto b - a.
    fn capsule_between(
        name: &str,
        a: [f32; 3],
        b: [f32; 3],
        radius: f32,
        color: [f32; 4],
    ) -> ShapeInstance {
        let (a, b) = (V3::from(a), V3::from(b));
        let d = b - a;
        let length = d.norm();
        let dir = d * (1.0 / length);
        let axis = v3(0.0, 0.0, 1.0)
            .cross(&dir)
            .normalized_or(v3(1.0, 0.0, 0.0));
        let half_angle = 0.5 * dir.z.clamp(-1.0, 1.0).acos();
        let (s, c) = half_angle.sin_cos();
        let centre = (a + b) * 0.5;
        ShapeInstance {
            name: name.into(),
            kind: ShapeKind::Capsule {
                radius,
                half_height: 0.5 * length,
            },
            position: [centre.x, centre.y, centre.z],
            rotation: [axis.x * s, axis.y * s, axis.z * s, c],
            color,
        }
    }

    const RED: [f32; 4] = [0.9, 0.05, 0.05, 1.0];
    const BLUE: [f32; 4] = [0.05, 0.1, 0.9, 1.0];

    /// A camera 2 m behind the origin along -x, looking at (0, 0, 0.5) horizontally.
    fn straight_on() -> RenderOptions {
        RenderOptions {
            width: 320,
            height: 240,
            camera: Camera {
                eye: [-2.0, 0.0, 0.5],
                target: [0.0, 0.0, 0.5],
                up: [0.0, 0.0, 1.0],
                fov_y_degrees: 40.0,
            },
        }
    }

    fn is_red(p: [u8; 3]) -> bool {
        p[0] > 100 && p[1] < 60 && p[2] < 60
    }

    fn is_blue(p: [u8; 3]) -> bool {
        p[2] > 100 && p[0] < 60 && p[1] < 80
    }

    fn pixel_at(image: &RgbImage, options: &RenderOptions, point: [f32; 3]) -> [u8; 3] {
        let [x, y] = options
            .camera
            .project(options.width, options.height, point)
            .expect("point in front of the camera");
        image.pixel(x as u32, y as u32)
    }

    fn scene(shapes: Vec<ShapeInstance>) -> SceneSnapshot {
        SceneSnapshot { time: 0.0, shapes }
    }

    fn temp_path(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("mamic-render-test-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn red_box_renders_red_at_its_projected_centre_and_background_elsewhere() {
        let options = straight_on();
        let centre = [0.0, 0.0, 0.5];
        let image = render_rgb(&scene(vec![cube("box", centre, 0.1, RED)]), &options);
        let empty = render_rgb(&scene(vec![]), &options);
        assert_eq!(
            (image.width, image.height, image.pixels.len()),
            (320, 240, 320 * 240 * 3)
        );

        assert!(
            is_red(pixel_at(&image, &options, centre)),
            "centre is {:?}",
            pixel_at(&image, &options, centre)
        );
        assert!(!is_red(pixel_at(&empty, &options, centre)));
        // Away from the box (left, right and above it) the picture is the empty scene's.
        for (x, y) in [(20, 120), (300, 120), (160, 30), (60, 90)] {
            assert_eq!(image.pixel(x, y), empty.pixel(x, y), "pixel ({x}, {y})");
        }
        // And red appears nowhere outside the box's projected outline.
        let [x0, y0] = options.camera.project(320, 240, [-0.1, 0.1, 0.6]).unwrap();
        let [x1, y1] = options.camera.project(320, 240, [-0.1, -0.1, 0.4]).unwrap();
        for y in 0..240 {
            for x in 0..200 {
                // (x < 200 leaves out the top-down inset in the bottom-right corner)
                let inside = (x as f32) >= x0 - 1.0
                    && (x as f32) <= x1 + 1.0
                    && (y as f32) >= y0 - 1.0
                    && (y as f32) <= y1 + 1.0;
                assert!(
                    inside || !is_red(image.pixel(x, y)),
                    "red at ({x}, {y}) outside the box"
                );
            }
        }
    }

    #[test]
    fn nearer_box_occludes_farther_box_whatever_the_drawing_order() {
        let options = straight_on();
        let near = cube("near", [0.0, 0.0, 0.5], 0.1, BLUE);
        let far = cube("far", [1.0, 0.0, 0.5], 0.3, RED);
        for shapes in [vec![near.clone(), far.clone()], vec![far, near]] {
            let image = render_rgb(&scene(shapes), &options);
            assert!(
                is_blue(pixel_at(&image, &options, [0.0, 0.0, 0.5])),
                "the nearer box must win at the centre"
            );
            assert!(
                is_red(pixel_at(&image, &options, [0.7, 0.0, 0.75])),
                "the farther box shows around the nearer one"
            );
        }
    }

    #[test]
    fn translucent_sphere_blends_over_what_is_behind_it() {
        let options = straight_on();
        let glass = shape(
            "target",
            ShapeKind::Sphere { radius: 0.1 },
            [-0.5, 0.0, 0.5],
            [1.0, 0.0, 0.0, 0.5],
        );
        let wall = cube("wall", [0.5, 0.0, 0.5], 0.4, [0.0, 0.0, 1.0, 1.0]);
        // The translucent shape comes first in the list: drawing it last is the renderer's job.
        let image = render_rgb(&scene(vec![glass, wall]), &options);
        let p = pixel_at(&image, &options, [-0.5, 0.0, 0.5]);
        assert!(
            p[0] > 80 && p[2] > 80 && p[1] < 40,
            "red glass over a blue wall should be purple, got {p:?}"
        );
    }

    #[test]
    fn default_camera_shows_object_target_receptor_and_gripper() {
        let options = RenderOptions::default();
        let snapshot = sample_scene();
        let image = render_rgb(&snapshot, &options);
        let dominant = |p: [u8; 3]| (0..3).max_by_key(|&c| p[c]).unwrap();
        for (name, channel) in [("object", 2), ("target", 0), ("receptor", 1)] {
            let s = snapshot.shapes.iter().find(|s| s.name == name).unwrap();
            let p = pixel_at(&image, &options, s.position);
            assert_eq!(
                dominant(p),
                channel,
                "{name} at its projected centre shows {p:?}"
            );
        }
        // The target's red must come from the target, not from the table behind it.
        let without_target = scene(
            snapshot
                .shapes
                .iter()
                .filter(|s| s.name != "target")
                .cloned()
                .collect(),
        );
        let target = snapshot
            .shapes
            .iter()
            .find(|s| s.name == "target")
            .unwrap()
            .position;
        assert_ne!(
            pixel_at(&image, &options, target),
            pixel_at(&render_rgb(&without_target, &options), &options, target)
        );
        // The gripper is dark grey; what is at its centre must be the gripper itself.
        let gripper = snapshot
            .shapes
            .iter()
            .find(|s| s.name == "gripper/palm")
            .unwrap()
            .position;
        let p = pixel_at(&image, &options, gripper);
        assert!(p.iter().all(|&c| c < 140), "gripper shows {p:?}");
    }

    #[test]
    fn default_camera_shows_targets_anywhere_in_the_goal_region_clear_of_the_overlays() {
        let options = RenderOptions::default();
        let without_target = scene(
            sample_scene()
                .shapes
                .into_iter()
                .filter(|s| s.name != "target")
                .collect(),
        );
        let background = render_rgb(&without_target, &options);
        // Corners of where goals are drawn from: above the table, up to z = 0.9.
        for x in [1.05, 1.55] {
            for y in [0.4, 1.1] {
                for z in [0.43, 0.9] {
                    let mut with_target = without_target.clone();
                    let target = [1.0, 0.0, 0.0, 0.5];
                    with_target.shapes.push(shape(
                        "target",
                        ShapeKind::Sphere { radius: 0.03 },
                        [x, y, z],
                        target,
                    ));
                    let image = render_rgb(&with_target, &options);
                    let [px, py] = options.camera.project(640, 480, [x, y, z]).unwrap();
                    assert!(
                        (10.0..630.0).contains(&px) && (10.0..470.0).contains(&py),
                        "({x}, {y}, {z}) at ({px}, {py})"
                    );
                    // The inset (bottom-left) changes with the target, so the pixel test below
                    // cannot tell whether it hides the target: keep out of its corner outright.
                    assert!(
                        px > 180.0 || py < 280.0,
                        "({x}, {y}, {z}) at ({px}, {py}) is under the inset"
                    );
                    let (px, py) = (px as u32, py as u32);
                    assert_ne!(
                        image.pixel(px, py),
                        background.pixel(px, py),
                        "target at ({x}, {y}, {z}) is hidden"
                    );
                }
            }
        }
        // The slide scenes' bigger table fits in the picture too.
        for corner in [
            [0.70, 0.30, 0.4],
            [0.70, 1.20, 0.4],
            [1.95, 0.30, 0.4],
            [1.95, 1.20, 0.4],
        ] {
            let [px, py] = options.camera.project(640, 480, corner).unwrap();
            assert!(
                (0.0..640.0).contains(&px) && (0.0..480.0).contains(&py),
                "{corner:?} at ({px}, {py})"
            );
        }
    }

    #[test]
    fn legend_prefers_shapes_named_after_the_entry_over_arm_links_that_mention_it() {
        let link = cube("arm/gripper_link/0", [0.0; 3], 0.1, BLUE);
        let palm = cube("gripper/palm/0", [0.0; 3], 0.1, RED);
        let finger = cube("r_finger", [0.0; 3], 0.1, RED);
        let snapshot = scene(vec![link.clone(), palm]);
        let fragments = LEGEND[3].1;
        assert_eq!(
            legend_shape(&snapshot, fragments).unwrap().name,
            "gripper/palm/0"
        );
        let snapshot = scene(vec![link, finger]);
        assert_eq!(
            legend_shape(&snapshot, fragments).unwrap().name,
            "arm/gripper_link/0"
        );
        assert!(legend_shape(&scene(vec![]), fragments).is_none());
    }

    #[test]
    fn odd_sizes_and_bad_numbers_do_not_panic() {
        let mut snapshot = sample_scene();
        snapshot
            .shapes
            .push(cube("nan", [f32::NAN, 0.0, 0.0], 0.1, RED));
        snapshot.shapes.push(shape(
            "flat",
            ShapeKind::Box {
                half_extents: [0.1, 0.1, 0.0],
            },
            [1.0, 0.5, 0.2],
            RED,
        ));
        snapshot.shapes.push(shape(
            "huge",
            ShapeKind::Sphere { radius: 1e6 },
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5, 0.3],
        ));
        for (width, height) in [(0, 0), (1, 1), (3, 500), (640, 480)] {
            let options = RenderOptions {
                width,
                height,
                ..RenderOptions::default()
            };
            let image = render_rgb(&snapshot, &options);
            assert_eq!(image.pixels.len(), 3 * width as usize * height as usize);
        }
        // A camera inside the scene, looking straight down its up vector.
        let camera = Camera {
            eye: [1.3, 0.75, 0.5],
            target: [1.3, 0.75, 0.0],
            up: [0.0, 0.0, 1.0],
            fov_y_degrees: 90.0,
        };
        render_rgb(
            &snapshot,
            &RenderOptions {
                camera,
                ..RenderOptions::default()
            },
        );
    }

    #[test]
    fn write_png_writes_a_decodable_png_of_the_requested_size_and_no_temp_file() {
        let path = temp_path("frame.png");
        let options = RenderOptions {
            width: 200,
            height: 150,
            ..RenderOptions::default()
        };
        write_png(&path, &sample_scene(), &options).unwrap();

        let decoder = png::Decoder::new(File::open(&path).unwrap());
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(
            (info.width, info.height, info.color_type),
            (200, 150, png::ColorType::Rgb)
        );
        assert_eq!(
            &buf[..info.buffer_size()],
            &render_rgb(&sample_scene(), &options).pixels[..]
        );

        let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(leftovers, vec![std::ffi::OsString::from("frame.png")]);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn write_png_names_the_path_when_the_directory_does_not_exist() {
        let path = std::env::temp_dir().join("mamic-no-such-dir-for-render-test/frame.png");
        let err = write_png(&path, &sample_scene(), &RenderOptions::default()).unwrap_err();
        assert!(matches!(err, RenderError::Io { .. }), "{err:?}");
        assert!(
            err.to_string()
                .contains("mamic-no-such-dir-for-render-test/frame.png"),
            "{err}"
        );
    }

    #[test]
    fn write_gif_writes_one_frame_per_snapshot_and_loops() {
        let path = temp_path("episode.gif");
        let options = RenderOptions {
            width: 160,
            height: 120,
            ..RenderOptions::default()
        };
        let frames: Vec<SceneSnapshot> = (0..3)
            .map(|k| {
                let mut s = sample_scene();
                s.time = k as f64 * 0.04;
                s.shapes
                    .iter_mut()
                    .filter(|s| s.name == "object")
                    .for_each(|s| s.position[1] += 0.05 * k as f32);
                s
            })
            .collect();
        write_gif(&path, &frames, &options, 40).unwrap();

        let mut decoder = gif::DecodeOptions::new()
            .read_info(File::open(&path).unwrap())
            .unwrap();
        assert_eq!((decoder.width(), decoder.height()), (160, 120));
        let mut count = 0;
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!((frame.width, frame.height, frame.delay), (160, 120, 4));
            count += 1;
        }
        assert_eq!(count, 3);
        assert_eq!(decoder.repeat(), gif::Repeat::Infinite);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn write_gif_with_no_frames_is_an_error_and_writes_nothing() {
        let path = temp_path("empty.gif");
        let err = write_gif(&path, &[], &RenderOptions::default(), 40).unwrap_err();
        assert!(matches!(err, RenderError::NoFrames { .. }), "{err:?}");
        assert!(!path.exists());
        let err = write_png(
            &path,
            &sample_scene(),
            &RenderOptions {
                width: 0,
                ..RenderOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(err, RenderError::BadSize { .. }), "{err:?}");
        // Too large is refused before anything is allocated (100000^2 pixels: 40 GB).
        let huge = RenderOptions {
            width: 100_000,
            height: 100_000,
            ..RenderOptions::default()
        };
        let err = write_png(&path, &sample_scene(), &huge)
            .unwrap_err()
            .to_string();
        assert!(err.contains("at most 67108864"), "{err}");
        assert!(!path.exists());
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    }

    #[test]
    fn gif_quantisation_keeps_pure_colours_and_dithers_in_between() {
        let palette = gif_palette();
        let image = RgbImage {
            width: 4,
            height: 4,
            pixels: [[255u8, 0, 0]; 16].concat(),
        };
        for index in quantize_for_gif(&image) {
            assert_eq!(
                &palette[3 * index as usize..3 * index as usize + 3],
                &[255, 0, 0]
            );
        }
        // Mid grey lies between palette levels: a 4x4 tile must mix neighbouring levels so
        // that its average is close to the original.
        let image = RgbImage {
            width: 4,
            height: 4,
            pixels: vec![128; 48],
        };
        let average: f32 = quantize_for_gif(&image)
            .iter()
            .map(|&i| palette[3 * i as usize] as f32)
            .sum::<f32>()
            / 16.0;
        assert!((average - 128.0).abs() < 8.0, "average {average}");
    }

    /// The representative scene the brief describes: a table, a robot torso, a 7-link arm
    /// reaching from (0.7, 0.75, 0.8) to a gripper at (1.3, 0.75, 0.5), a cube, a translucent
    /// target and a receptor.
    fn sample_scene() -> SceneSnapshot {
        let grey = [0.55, 0.56, 0.58, 1.0];
        let mut shapes = vec![
            shape(
                "table",
                ShapeKind::Box {
                    half_extents: [0.25, 0.35, 0.2],
                },
                [1.3, 0.75, 0.2],
                [0.40, 0.24, 0.12, 1.0],
            ),
            shape(
                "robot/base",
                ShapeKind::Cylinder {
                    radius: 0.28,
                    half_height: 0.15,
                },
                [0.45, 0.75, 0.15],
                grey,
            ),
            shape(
                "robot/torso",
                ShapeKind::Box {
                    half_extents: [0.12, 0.15, 0.35],
                },
                [0.45, 0.75, 0.65],
                [0.8, 0.8, 0.8, 1.0],
            ),
            shape(
                "object",
                ShapeKind::Box {
                    half_extents: [0.025; 3],
                },
                [1.25, 0.6, 0.425],
                [0.05, 0.25, 0.95, 1.0],
            ),
            shape(
                "target",
                ShapeKind::Sphere { radius: 0.03 },
                [1.4, 0.9, 0.6],
                [1.0, 0.0, 0.0, 0.5],
            ),
            shape(
                "receptor",
                ShapeKind::Cylinder {
                    radius: 0.06,
                    half_height: 0.006,
                },
                [1.42, 0.5, 0.406],
                [0.1, 0.75, 0.15, 1.0],
            ),
        ];
        // The last link ends on top of the palm (centre z 0.5, 2 cm half height).
        let joints: Vec<[f32; 3]> = (0..=7)
            .map(|k| {
                let t = k as f32 / 7.0;
                let lift = 0.18 * (std::f32::consts::PI * t).sin();
                [
                    0.7 + 0.6 * t,
                    0.75 + 0.06 * (std::f32::consts::TAU * t).sin(),
                    0.8 - 0.25 * t + lift,
                ]
            })
            .collect();
        for (k, pair) in joints.windows(2).enumerate() {
            let color = if k % 2 == 0 {
                [0.8, 0.8, 0.82, 1.0]
            } else {
                [0.15, 0.3, 0.65, 1.0]
            };
            shapes.push(capsule_between(
                &format!("arm/link_{k}/0"),
                pair[0],
                pair[1],
                0.045 - 0.003 * k as f32,
                color,
            ));
        }
        let dark = [0.12, 0.12, 0.13, 1.0];
        shapes.push(shape(
            "gripper/palm",
            ShapeKind::Box {
                half_extents: [0.03, 0.06, 0.02],
            },
            [1.3, 0.75, 0.5],
            dark,
        ));
        shapes.push(shape(
            "gripper/l_finger",
            ShapeKind::Box {
                half_extents: [0.01, 0.008, 0.035],
            },
            [1.3, 0.80, 0.45],
            dark,
        ));
        shapes.push(shape(
            "gripper/r_finger",
            ShapeKind::Box {
                half_extents: [0.01, 0.008, 0.035],
            },
            [1.3, 0.70, 0.45],
            dark,
        ));
        SceneSnapshot { time: 1.25, shapes }
    }

    /// Writes the sample scene to /tmp/render_check.png (and a short GIF beside it) and prints
    /// the time per frame. Run with
    /// `cargo test -p mamic-io --release render_check -- --ignored --nocapture`.
    #[test]
    #[ignore = "writes /tmp/render_check.png for a person to look at"]
    fn render_check_picture() {
        let options = RenderOptions::default();
        let snapshot = sample_scene();
        // The same scene padded to 40 shapes with small capsules and spheres about the robot,
        // the size of a full Fetch model.
        let mut busy = snapshot.clone();
        for k in 0..(40 - snapshot.shapes.len()) {
            let (x, y) = (0.35 + 0.02 * k as f32, 0.6 + 0.01 * k as f32);
            let kind = if k % 2 == 0 {
                ShapeKind::Capsule {
                    radius: 0.03,
                    half_height: 0.05,
                }
            } else {
                ShapeKind::Sphere { radius: 0.04 }
            };
            busy.shapes.push(shape(
                &format!("extra/{k}"),
                kind,
                [x, y, 1.0],
                [0.6, 0.6, 0.6, 1.0],
            ));
        }
        for scene in [&snapshot, &busy] {
            let runs = 20;
            let start = std::time::Instant::now();
            for _ in 0..runs {
                std::hint::black_box(render_rgb(scene, &options));
            }
            let per_frame = start.elapsed() / runs;
            let (n, w, h) = (scene.shapes.len(), options.width, options.height);
            println!("{n} shapes, {w}x{h}: {per_frame:?} per frame");
        }
        write_png(Path::new("/tmp/render_check.png"), &snapshot, &options).unwrap();
        let mut slide = snapshot.clone();
        for s in &mut slide.shapes {
            match s.name.as_str() {
                "table" => {
                    s.kind = ShapeKind::Box {
                        half_extents: [0.625, 0.45, 0.2],
                    };
                    s.position = [1.325, 0.75, 0.2];
                }
                "target" => s.position = [1.55, 1.1, 0.9],
                _ => {}
            }
        }
        slide.shapes.retain(|s| s.name != "receptor");
        write_png(Path::new("/tmp/render_check_slide.png"), &slide, &options).unwrap();
        let frames: Vec<_> = (0..10)
            .map(|k| {
                let mut s = snapshot.clone();
                s.time += k as f64 * 0.1;
                s.shapes
                    .iter_mut()
                    .filter(|s| s.name == "object")
                    .for_each(|s| s.position[0] += 0.01 * k as f32);
                s
            })
            .collect();
        write_gif(Path::new("/tmp/render_check.gif"), &frames, &options, 100).unwrap();
    }
}
