//! Per-epoch metrics: the CSV row format and the learning-curve picture (SVG).
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// One of a curriculum's own metrics columns (`curriculum::Curriculum::end_epoch`):
/// None where the epoch gave it nothing to measure (written `nan`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricValue {
    pub name: String,
    pub value: Option<f64>,
}

impl MetricValue {
    pub fn new(name: &str, value: Option<f64>) -> Self {
        MetricValue {
            name: name.into(),
            value,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricsRow {
    pub epoch: usize,
    pub env_steps: u64,
    pub updates: u64,
    /// Share of the epoch's deterministic test episodes successful at their last step.
    pub test_success: f64,
    /// The same over the epoch's training (exploring) episodes, against their behaviour goals.
    pub train_success: f64,
    /// Mean Q of the actions of the test episodes.
    pub mean_q: f64,
    pub actor_loss: f64,
    pub critic_loss: f64,
    /// Wall-clock seconds of this epoch, and since the run began (across resumes).
    pub epoch_seconds: f64,
    pub wall_seconds: f64,
    /// The curriculum's columns, after the others (none for HER and DDPG).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub curriculum: Vec<MetricValue>,
}

pub const CSV_HEADER: &str = "epoch,env_steps,updates,test_success,train_success,mean_q,actor_loss,critic_loss,epoch_seconds,wall_seconds";

impl MetricsRow {
    pub fn csv_line(&self) -> String {
        let mut line = format!(
            "{},{},{},{},{},{},{},{},{:.3},{:.3}",
            self.epoch,
            self.env_steps,
            self.updates,
            self.test_success,
            self.train_success,
            self.mean_q,
            self.actor_loss,
            self.critic_loss,
            self.epoch_seconds,
            self.wall_seconds
        );
        for column in &self.curriculum {
            let _ = write!(line, ",{}", column.value.unwrap_or(f64::NAN));
        }
        line
    }
}

/// The CSV: `CSV_HEADER`, then the curriculum's column names (those of the first row:
/// a run's rows all have the same), then one line per row.
pub fn csv(rows: &[MetricsRow]) -> String {
    let mut s = String::from(CSV_HEADER);
    for column in rows.first().map_or(&[][..], |r| &r.curriculum[..]) {
        s.push(',');
        s.push_str(&column.name);
    }
    s.push('\n');
    for r in rows {
        s.push_str(&r.csv_line());
        s.push('\n');
    }
    s
}

/// The test and training success rates against epochs, as a small standalone SVG.
pub fn learning_curve_svg(rows: &[MetricsRow], title: &str) -> String {
    let (w, h, left, right, top, bottom) = (640.0, 400.0, 60.0, 20.0, 40.0, 50.0);
    let plot_w = w - left - right;
    let plot_h = h - top - bottom;
    let max_epoch = rows.iter().map(|r| r.epoch).max().unwrap_or(1).max(1) as f64;
    let x = |epoch: f64| left + plot_w * epoch / max_epoch;
    let y = |rate: f64| top + plot_h * (1.0 - rate.clamp(0.0, 1.0));
    let mut s = svg_begin(w, h, title);
    for i in 0..=5 {
        let rate = i as f64 / 5.0;
        let _ = write!(
            s,
            r##"<line x1="{left}" y1="{0}" x2="{1}" y2="{0}" stroke="#ddd"/><text x="{2}" y="{3}" text-anchor="end">{rate:.1}</text>"##,
            y(rate),
            w - right,
            left - 6.0,
            y(rate) + 4.0
        );
    }
    let ticks = 5.min(max_epoch as usize).max(1);
    for i in 0..=ticks {
        let epoch = (max_epoch * i as f64 / ticks as f64).round();
        let _ = write!(
            s,
            r#"<text x="{}" y="{}" text-anchor="middle">{epoch}</text>"#,
            x(epoch),
            h - bottom + 18.0
        );
    }
    let _ = write!(
        s,
        r##"<rect x="{left}" y="{top}" width="{plot_w}" height="{plot_h}" fill="none" stroke="#333"/>"##
    );
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">epoch</text>"#,
        left + plot_w / 2.0,
        h - 12.0
    );
    let _ = write!(
        s,
        r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">success rate</text>"#,
        top + plot_h / 2.0,
        top + plot_h / 2.0
    );
    for (field, colour, label, row) in [(0, "#1f77b4", "test", 0.0), (1, "#ff7f0e", "train", 1.0)] {
        let points: Vec<String> = rows
            .iter()
            .map(|r| {
                format!(
                    "{:.1},{:.1}",
                    x(r.epoch as f64),
                    y(if field == 0 {
                        r.test_success
                    } else {
                        r.train_success
                    })
                )
            })
            .collect();
        let _ = write!(
            s,
            r#"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"/>"#,
            points.join(" ")
        );
        let ly = top + 14.0 + 16.0 * row;
        let _ = write!(
            s,
            r#"<line x1="{}" y1="{ly}" x2="{}" y2="{ly}" stroke="{colour}" stroke-width="2"/><text x="{}" y="{}">{label}</text>"#,
            left + 10.0,
            left + 30.0,
            left + 36.0,
            ly + 4.0
        );
    }
    s.push_str("</svg>\n");
    s
}

/// The start of a standalone SVG of `w` x `h`: white, 12-point sans-serif, `title`
/// centred at the top; the caller adds the rest and `</svg>`.
pub fn svg_begin(w: f64, h: f64, title: &str) -> String {
    let mut s = String::new();
    let _ = write!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = write!(s, r#"<rect width="{w}" height="{h}" fill="white"/>"#);
    let _ = write!(
        s,
        r#"<text x="{}" y="22" text-anchor="middle" font-size="14">{}</text>"#,
        w / 2.0,
        xml_escape(title)
    );
    s
}

/// Text for SVG/XML: `&`, `<` and `>` escaped.
pub fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
