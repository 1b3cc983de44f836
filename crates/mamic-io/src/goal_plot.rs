//! Pictures of a curriculum's goals: the task's desired goals, the goals the policy
//! achieved and the goals a generator proposed, over the table from above (x-y) and from
//! the side (x-z). A run draws one per epoch and, at the end, an animation of them: the
//! curriculum moving from the achieved goals towards the desired ones.
use crate::render::{
    blend_rect, draw_line, draw_text, fill_rect, text_scale, RgbImage, INK, PAPER,
};
use std::path::Path;

/// The world box a picture shows (m); both views keep one scale on both axes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlotArea {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl PlotArea {
    /// A goal region with room around it: `margin` on every side, and at least
    /// `min_height` from its bottom up, so that a flat region (the table height of push
    /// and slide) still shows what lies above it in the side view.
    pub fn around(lo: [f64; 3], hi: [f64; 3], margin: f64, min_height: f64) -> Self {
        let mut area = PlotArea {
            lo: lo.map(|v| v - margin),
            hi: hi.map(|v| v + margin),
        };
        area.hi[2] = area.hi[2].max(lo[2] + min_height);
        area
    }
}

/// Reads a picture written by [`crate::render::write_png_image`] (8-bit RGB) back, e.g.
/// an epoch's picture into an animation of a run that was resumed.
pub fn read_png_image(path: &Path) -> std::io::Result<RgbImage> {
    let bad = |why: String| std::io::Error::other(format!("{}: {why}", path.display()));
    let file = std::io::BufReader::new(std::fs::File::open(path)?);
    let mut reader = png::Decoder::new(file)
        .read_info()
        .map_err(|e| bad(e.to_string()))?;
    let mut pixels = vec![0; reader.output_buffer_size()];
    let info = reader
        .next_frame(&mut pixels)
        .map_err(|e| bad(e.to_string()))?;
    if (info.color_type, info.bit_depth) != (png::ColorType::Rgb, png::BitDepth::Eight) {
        return Err(bad(format!(
            "a {:?} {:?} PNG, not 8-bit RGB",
            info.bit_depth, info.color_type
        )));
    }
    pixels.truncate(info.buffer_size());
    Ok(RgbImage {
        width: info.width,
        height: info.height,
        pixels,
    })
}

/// What one picture shows.
#[derive(Clone, Copy, Debug, Default)]
pub struct GoalSets<'a> {
    pub desired: &'a [[f64; 3]],
    pub achieved: &'a [[f64; 3]],
    pub generated: &'a [[f64; 3]],
    /// The box the task's goals come from (outlined), if known.
    pub region: Option<([f64; 3], [f64; 3])>,
    /// The table's top height (a line in the side view), if known.
    pub table_top: Option<f64>,
}

pub const DESIRED_COLOR: [u8; 3] = [214, 40, 40];
pub const ACHIEVED_COLOR: [u8; 3] = [30, 100, 220];
pub const GENERATED_COLOR: [u8; 3] = [20, 150, 60];
const REGION_COLOR: [u8; 3] = [140, 140, 140];
const PANEL_COLOR: [u8; 3] = [236, 236, 230];

/// A panel of the picture: the pixel rectangle it fills and the two world axes it shows.
struct Panel {
    left: f64,
    top: f64,
    width: f64,
    height: f64,
    /// World axes shown across and up (0 = x, 1 = y, 2 = z).
    axes: (usize, usize),
    lo: [f64; 2],
    /// Pixels per metre, the same across and up.
    scale: f64,
}

impl Panel {
    fn new(area: &PlotArea, axes: (usize, usize), rect: [f64; 4]) -> Self {
        let [left, top, width, height] = rect;
        let span = |a: usize| (area.hi[a] - area.lo[a]).max(1e-9);
        let scale = (width / span(axes.0)).min(height / span(axes.1));
        // Centre the area in the panel.
        let lo = [
            area.lo[axes.0] - (width / scale - span(axes.0)) / 2.0,
            area.lo[axes.1] - (height / scale - span(axes.1)) / 2.0,
        ];
        Panel {
            left,
            top,
            width,
            height,
            axes,
            lo,
            scale,
        }
    }

    /// Pixel position of a world point (its two shown coordinates); None outside the panel.
    fn pixel(&self, p: &[f64; 3]) -> Option<[f64; 2]> {
        let x = self.left + (p[self.axes.0] - self.lo[0]) * self.scale;
        let y = self.top + self.height - (p[self.axes.1] - self.lo[1]) * self.scale;
        let inside = x >= self.left
            && x < self.left + self.width
            && y >= self.top
            && y < self.top + self.height;
        (inside && x.is_finite() && y.is_finite()).then_some([x, y])
    }

    fn outline(&self, image: &mut RgbImage, lo: &[f64; 3], hi: &[f64; 3], color: [u8; 3]) {
        let (a, b) = self.axes;
        let corner = |u: f64, v: f64| {
            let mut p = *lo;
            p[a] = u;
            p[b] = v;
            let x = self.left + (p[a] - self.lo[0]) * self.scale;
            let y = self.top + self.height - (p[b] - self.lo[1]) * self.scale;
            [x as f32, y as f32]
        };
        let c = [
            corner(lo[a], lo[b]),
            corner(hi[a], lo[b]),
            corner(hi[a], hi[b]),
            corner(lo[a], hi[b]),
        ];
        for k in 0..4 {
            draw_clipped_line(image, self, c[k], c[(k + 1) % 4], color);
        }
    }
}

/// A one-pixel line, clipped to the panel.
fn draw_clipped_line(
    image: &mut RgbImage,
    panel: &Panel,
    a: [f32; 2],
    b: [f32; 2],
    color: [u8; 3],
) {
    let clamp = |p: [f32; 2]| {
        [
            p[0].clamp(panel.left as f32, (panel.left + panel.width - 1.0) as f32),
            p[1].clamp(panel.top as f32, (panel.top + panel.height - 1.0) as f32),
        ]
    };
    draw_line(image, clamp(a), clamp(b), 1, color);
}

/// Draws the goals: a caption line and a legend at the top, the top view on the left and
/// the side view on the right. Points outside `area` are not drawn.
pub fn draw_goals(
    area: &PlotArea,
    sets: &GoalSets,
    caption: &str,
    width: u32,
    height: u32,
) -> RgbImage {
    let mut image = RgbImage::filled(width, height, PAPER);
    let scale = text_scale(&image);
    let band = (22 * scale) as f64;
    let gap = (8 * scale) as f64;
    let panel_w = (width as f64 - 3.0 * gap) / 2.0;
    let panel_h = height as f64 - band - 2.0 * gap;
    if panel_w < 8.0 || panel_h < 8.0 {
        return image; // too small to draw into
    }
    draw_text(&mut image, gap as usize, 3 * scale, caption, scale, INK);
    let mut x = gap as usize;
    let legend_y = 12 * scale;
    for (label, color) in [
        ("DESIRED", DESIRED_COLOR),
        ("ACHIEVED", ACHIEVED_COLOR),
        ("GENERATED", GENERATED_COLOR),
    ] {
        fill_rect(&mut image, x, legend_y, 6 * scale, 6 * scale, color);
        draw_text(&mut image, x + 8 * scale, legend_y, label, scale, INK);
        x += (8 + 6 * (label.len() + 2)) * scale;
    }
    let top = band + gap;
    let panels = [
        (
            Panel::new(area, (0, 1), [gap, top, panel_w, panel_h]),
            "TOP (X-Y)",
        ),
        (
            Panel::new(area, (0, 2), [2.0 * gap + panel_w, top, panel_w, panel_h]),
            "SIDE (X-Z)",
        ),
    ];
    let dot = 2 * scale;
    for (panel, title) in &panels {
        blend_rect(
            &mut image,
            panel.left as usize,
            panel.top as usize,
            panel.width as usize,
            panel.height as usize,
            PANEL_COLOR,
            1.0,
        );
        if let Some((lo, hi)) = &sets.region {
            panel.outline(&mut image, lo, hi, REGION_COLOR);
        }
        if let (Some(z), 2) = (sets.table_top, panel.axes.1) {
            let mut lo = area.lo;
            let mut hi = area.hi;
            lo[2] = z;
            hi[2] = z;
            panel.outline(&mut image, &lo, &hi, INK);
        }
        for (points, color) in [
            (sets.desired, DESIRED_COLOR),
            (sets.achieved, ACHIEVED_COLOR),
            (sets.generated, GENERATED_COLOR),
        ] {
            for p in points {
                if let Some([px, py]) = panel.pixel(p) {
                    let (px, py) = (px as usize, py as usize);
                    let corner = |v: usize| v.saturating_sub(dot / 2);
                    blend_rect(&mut image, corner(px), corner(py), dot, dot, color, 0.8);
                }
            }
        }
        draw_text(
            &mut image,
            panel.left as usize + 2 * scale,
            panel.top as usize + 2 * scale,
            title,
            scale,
            INK,
        );
    }
    image
}

#[cfg(test)]
mod tests {
    use super::*;

    const AREA: PlotArea = PlotArea {
        lo: [1.0, 0.4, 0.4],
        hi: [1.6, 1.1, 0.9],
    };

    #[test]
    fn each_goal_lands_in_its_colour_where_its_coordinates_say() {
        let (desired, achieved, generated) =
            ([[1.5, 1.0, 0.85]], [[1.1, 0.5, 0.45]], [[1.3, 0.75, 0.6]]);
        let sets = GoalSets {
            desired: &desired,
            achieved: &achieved,
            generated: &generated,
            ..GoalSets::default()
        };
        let image = draw_goals(&AREA, &sets, "EPOCH 3", 640, 320);
        let scale = text_scale(&image) as f64;
        let (band, gap) = (22.0 * scale, 8.0 * scale);
        let panel_w = (640.0 - 3.0 * gap) / 2.0;
        let panel_h = 320.0 - band - 2.0 * gap;
        for (axes, left) in [((0, 1), gap), ((0, 2), 2.0 * gap + panel_w)] {
            let panel = Panel::new(&AREA, axes, [left, band + gap, panel_w, panel_h]);
            for (p, color) in [
                (desired[0], DESIRED_COLOR),
                (achieved[0], ACHIEVED_COLOR),
                (generated[0], GENERATED_COLOR),
            ] {
                let [x, y] = panel.pixel(&p).expect("inside the area");
                let got = image.pixel(x as u32, y as u32);
                // Blended at 0.8 over the panel's colour: nearest to its own colour.
                let distance = |c: [u8; 3]| {
                    (0..3)
                        .map(|i| (got[i] as f64 - c[i] as f64).powi(2))
                        .sum::<f64>()
                };
                for other in [DESIRED_COLOR, ACHIEVED_COLOR, GENERATED_COLOR, PANEL_COLOR] {
                    if other != color {
                        assert!(
                            distance(color) < distance(other),
                            "{p:?} in {axes:?}: {got:?}"
                        );
                    }
                }
            }
            // The far end of the area is further right than the near end.
            let near = panel.pixel(&[1.05, 0.75, 0.5]).unwrap();
            let far = panel.pixel(&[1.55, 0.75, 0.5]).unwrap();
            assert!(far[0] > near[0]);
        }
    }

    #[test]
    fn the_area_around_a_flat_region_has_room_above_it() {
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-12);
        let flat = PlotArea::around([1.0, 0.4, 0.42], [1.5, 1.1, 0.42], 0.1, 0.3);
        assert!(close(flat.lo, [0.9, 0.3, 0.32]), "{flat:?}");
        assert!(close(flat.hi, [1.6, 1.2, 0.72]), "{flat:?}");
        let tall = PlotArea::around([1.0, 0.4, 0.42], [1.5, 1.1, 0.87], 0.1, 0.3);
        assert!(close(tall.hi, [1.6, 1.2, 0.97]), "{tall:?}");
    }

    #[test]
    fn points_outside_the_area_are_left_out_and_a_tiny_picture_is_blank() {
        let outside = [[5.0, 5.0, 5.0], [f64::NAN, 0.7, 0.5]];
        let sets = GoalSets {
            generated: &outside,
            ..GoalSets::default()
        };
        let image = draw_goals(&AREA, &sets, "", 200, 100);
        let empty = draw_goals(&AREA, &GoalSets::default(), "", 200, 100);
        assert!(image == empty, "a point outside the area was drawn");
        let tiny = draw_goals(&AREA, &sets, "X", 4, 4);
        assert!(tiny.pixels.chunks_exact(3).all(|c| c == PAPER));
    }

    #[test]
    fn pictures_and_the_animation_are_written_as_png_and_gif() {
        let dir = std::env::temp_dir().join(format!("mamic-goal-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let frames: Vec<RgbImage> = (0..3)
            .map(|k| {
                let g = [[1.1 + 0.1 * k as f64, 0.75, 0.5]];
                let sets = GoalSets {
                    generated: &g,
                    ..GoalSets::default()
                };
                draw_goals(&AREA, &sets, &format!("EPOCH {k}"), 320, 160)
            })
            .collect();
        let png = dir.join("goals_epoch_001.png");
        crate::render::write_png_image(&png, &frames[0]).unwrap();
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
        let reader = decoder.read_info().unwrap();
        assert_eq!((reader.info().width, reader.info().height), (320, 160));
        drop(reader);
        let back = read_png_image(&png).unwrap();
        assert!(back == frames[0], "a picture reads back as written");
        std::fs::write(&png, b"not a png").unwrap();
        let error = read_png_image(&png).unwrap_err().to_string();
        assert!(error.contains("goals_epoch_001.png"), "{error}");
        let gif_path = dir.join("goals.gif");
        crate::render::write_gif_images(&gif_path, &frames, 500).unwrap();
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = options
            .read_info(std::fs::File::open(&gif_path).unwrap())
            .unwrap();
        let mut n = 0;
        while decoder.read_next_frame().unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, 3);
        let odd = draw_goals(&AREA, &GoalSets::default(), "", 100, 50);
        let error = crate::render::write_gif_images(&gif_path, &[frames[0].clone(), odd], 500)
            .unwrap_err()
            .to_string();
        assert!(error.contains("320x160 and 100x50"), "{error}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
