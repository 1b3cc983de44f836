//! Line plots of signals over time in a grid of panels, with marked time steps: the
//! paper's Fig. 4 (a demonstration's dense reward, its gradient and the gradient ratio,
//! the chosen peaks marked). Plain pixels with the renderer's drawing primitives and
//! font; each panel says its value range and its first and last step in text.
use crate::render::{blend_rect, draw_line, draw_text, fill_rect, RgbImage, INK, PAPER};

/// One panel: a title, one value per time step, and the steps to mark.
#[derive(Clone, Copy, Debug)]
pub struct SignalPanel<'a> {
    pub title: &'a str,
    pub values: &'a [f64],
    pub marks: &'a [usize],
}

pub const LINE_COLOR: [u8; 3] = [30, 100, 220];
pub const MARK_COLOR: [u8; 3] = [214, 40, 40];
const ZERO_COLOR: [u8; 3] = [150, 150, 150];
const PANEL_COLOR: [u8; 3] = [236, 236, 230];

/// A number in at most about 8 characters: 3 significant digits, exponent form outside
/// 0.01..10000.
fn short_number(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let magnitude = v.abs();
    if (0.01..10_000.0).contains(&magnitude) {
        let decimals = (2 - magnitude.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.2e}")
    }
}

/// The value range a panel shows: the finite values' minimum and maximum, widened where
/// they are equal so that a constant signal is drawn as a line across the middle.
fn value_range(values: &[f64]) -> (f64, f64) {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, f64::min);
    let hi = finite.fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi > lo {
        (lo, hi)
    } else {
        let pad = if lo == 0.0 { 1.0 } else { lo.abs() * 0.5 };
        (lo - pad, hi + pad)
    }
}

/// Draws `panels` row by row in `columns` columns under a caption line. Panels too small
/// to draw into are left blank; non-finite values are gaps in the line.
pub fn draw_signal_grid(
    panels: &[SignalPanel],
    columns: usize,
    caption: &str,
    width: u32,
    height: u32,
) -> RgbImage {
    let mut image = RgbImage::filled(width, height, PAPER);
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    // Text 2x from about 600 pixels up: legible, and a 40-character title fits a
    // 400-pixel panel.
    let scale = (height as usize / 300).clamp(1, 2);
    let line_h = 10 * scale;
    let caption_h = 2 * line_h;
    draw_text(&mut image, 4 * scale, 4 * scale, caption, scale, INK);
    let cell_w = width as usize / columns;
    let cell_h = (height as usize).saturating_sub(caption_h) / rows;
    for (k, panel) in panels.iter().enumerate() {
        let (x0, y0) = ((k % columns) * cell_w, caption_h + (k / columns) * cell_h);
        draw_panel(&mut image, panel, [x0, y0, cell_w, cell_h], scale);
    }
    image
}

fn draw_panel(image: &mut RgbImage, panel: &SignalPanel, cell: [usize; 4], scale: usize) {
    let [x0, y0, cell_w, cell_h] = cell;
    let (glyph_w, line_h, pad) = (6 * scale, 10 * scale, 4 * scale);
    let label_w = 9 * glyph_w;
    let (left, top) = (x0 + label_w, y0 + line_h + pad);
    let (right, bottom) = (
        (x0 + cell_w).saturating_sub(pad),
        (y0 + cell_h).saturating_sub(line_h + pad),
    );
    if right < left + 8 || bottom < top + 8 {
        return;
    }
    let (w, h) = (right - left, bottom - top);
    draw_text(image, x0 + pad, y0 + pad / 2, panel.title, scale, INK);
    blend_rect(image, left, top, w, h, PANEL_COLOR, 1.0);

    let (lo, hi) = value_range(panel.values);
    let n = panel.values.len();
    let px = |i: usize| -> f32 {
        if n <= 1 {
            (left + w / 2) as f32
        } else {
            left as f32 + (i as f32 / (n - 1) as f32) * (w - 1) as f32
        }
    };
    let py = |v: f64| -> f32 { top as f32 + ((hi - v) / (hi - lo)) as f32 * (h - 1) as f32 };
    if lo < 0.0 && hi > 0.0 {
        let y = py(0.0);
        draw_line(
            image,
            [left as f32, y],
            [(right - 1) as f32, y],
            1,
            ZERO_COLOR,
        );
    }
    for &step in panel.marks.iter().filter(|&&s| s < n) {
        let x = px(step);
        draw_line(
            image,
            [x, top as f32],
            [x, (bottom - 1) as f32],
            1,
            MARK_COLOR,
        );
    }
    let pen = scale;
    for i in 1..n {
        let (a, b) = (panel.values[i - 1], panel.values[i]);
        if a.is_finite() && b.is_finite() {
            draw_line(image, [px(i - 1), py(a)], [px(i), py(b)], pen, LINE_COLOR);
        }
    }
    if n == 1 && panel.values[0].is_finite() {
        let (x, y) = (px(0), py(panel.values[0]));
        fill_rect(image, x as usize, y as usize, pen, pen, LINE_COLOR);
    }
    let dot = 3 * scale;
    for (j, &step) in panel.marks.iter().filter(|&&s| s < n).enumerate() {
        let (x, v) = (px(step), panel.values[step]);
        if v.is_finite() {
            let y = py(v);
            let half = (dot / 2) as f32;
            fill_rect(
                image,
                (x - half).max(0.0) as usize,
                (y - half).max(0.0) as usize,
                dot,
                dot,
                MARK_COLOR,
            );
        }
        // The step's number beside its line, staggered so that close marks stay legible.
        let text = format!("T={step}");
        let tx = (x as usize + 2 * scale).min(right.saturating_sub(text.len() * glyph_w));
        draw_text(
            image,
            tx,
            top + 2 * scale + j * line_h,
            &text,
            scale,
            MARK_COLOR,
        );
    }
    frame(image, left, top, w, h);
    // The value range at the left, the first and last step below.
    let hi_text = short_number(hi);
    let lo_text = short_number(lo);
    for (text, y) in [(&hi_text, top), (&lo_text, bottom - 7 * scale)] {
        let tx = left.saturating_sub(text.len() * glyph_w + scale);
        draw_text(image, tx.max(x0), y, text, scale, INK);
    }
    let last = n.saturating_sub(1).to_string();
    draw_text(image, left, bottom + scale, "0", scale, INK);
    draw_text(
        image,
        right.saturating_sub(last.len() * glyph_w),
        bottom + scale,
        &last,
        scale,
        INK,
    );
}

fn frame(image: &mut RgbImage, left: usize, top: usize, w: usize, h: usize) {
    fill_rect(image, left, top, w, 1, INK);
    fill_rect(image, left, top + h - 1, w, 1, INK);
    fill_rect(image, left, top, 1, h, INK);
    fill_rect(image, left + w - 1, top, 1, h, INK);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(image: &RgbImage, color: [u8; 3], columns: std::ops::Range<u32>) -> usize {
        let mut n = 0;
        for y in 0..image.height {
            for x in columns.clone() {
                if image.pixel(x, y) == color {
                    n += 1;
                }
            }
        }
        n
    }

    #[test]
    fn the_line_and_the_marks_are_drawn_where_they_belong() {
        // A kink at step 10 of 21: the mark's vertical line lies half way across.
        let values: Vec<f64> = (0..21).map(|t| (t as f64 - 10.0).abs()).collect();
        let panel = SignalPanel {
            title: "KINK",
            values: &values,
            marks: &[10],
        };
        let image = draw_signal_grid(&[panel], 1, "TEST", 400, 300);
        assert!(count(&image, LINE_COLOR, 0..400) > 100);
        // The plot spans x = 54 .. 396 at scale 1 (labels 9 glyphs wide, 4 px pad):
        // step 10 of 20 is at 54 + 0.5 * 341 = 224.
        let at_mark = count(&image, MARK_COLOR, 222..227);
        let elsewhere = count(&image, MARK_COLOR, 60..200);
        assert!(at_mark > 150, "{at_mark}");
        assert_eq!(elsewhere, 0);
    }

    #[test]
    fn constant_empty_and_non_finite_signals_draw_without_panicking() {
        let nan = [f64::NAN, 1.0, f64::INFINITY, 2.0];
        let panels = [
            SignalPanel {
                title: "CONSTANT",
                values: &[3.0; 5],
                marks: &[2, 99],
            },
            SignalPanel {
                title: "EMPTY",
                values: &[],
                marks: &[0],
            },
            SignalPanel {
                title: "GAPS",
                values: &nan,
                marks: &[0],
            },
        ];
        for (w, h) in [(600, 400), (20, 20), (1, 1)] {
            let image = draw_signal_grid(&panels, 2, "SMALL", w, h);
            assert_eq!(image.pixels.len(), 3 * (w * h) as usize);
        }
    }

    #[test]
    fn numbers_are_short() {
        assert_eq!(short_number(0.0), "0");
        assert_eq!(short_number(0.1234), "0.123");
        assert_eq!(short_number(-12.345), "-12.3");
        assert_eq!(short_number(2500.0), "2500");
        assert_eq!(short_number(1.5e-5), "1.50e-5");
        assert_eq!(short_number(3.0e6), "3.00e6");
    }
}
