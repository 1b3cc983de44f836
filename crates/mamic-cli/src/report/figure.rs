//! The report's figures: test success against epochs, a panel per task, a colour per
//! method, each method's mean over seeds (thick), the band between its lowest and
//! highest seed, every seed faint, and dashed the seeds short of their budget that the
//! mean leaves out (`summary::Group`). Standalone SVG, so that a markdown page shows it
//! and a diff of the page's sources is readable.
use super::runs::Run;
use super::summary::Group;
use mamic_core::metrics::{svg_begin, xml_escape as escape};
use mamic_core::Algo;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A figure of the paper (or of our baselines) and the tasks its panels show.
pub struct FigureSpec {
    /// The file name (without `.svg`).
    pub file: &'static str,
    pub title: &'static str,
    pub tasks: &'static [&'static str],
}

/// The figures a report draws where it has runs of their tasks; runs of any other task
/// go into `other.svg`.
pub const FIGURES: [FigureSpec; 6] = [
    FigureSpec {
        file: "baselines",
        title: "Our HER baselines",
        tasks: &["push", "pick_and_place", "slide"],
    },
    FigureSpec {
        file: "baselines-old-world",
        title: "Our HER baselines on the world before issue 13's corrections",
        tasks: &["push-old_world", "pick_and_place-old_world", "slide-old_world"],
    },
    FigureSpec {
        file: "fig3",
        title: "Fig. 3: the micro curriculum against HER on the hard tasks",
        tasks: &["push_hard", "slide_hard", "pick_and_place-air"],
    },
    FigureSpec {
        file: "fig3-long",
        title: "Fig. 3 at 100 epochs: pick_and_place with every goal in the air",
        tasks: &["pick_and_place-air100", "pick_and_place-air100-margin"],
    },
    FigureSpec {
        file: "fig5",
        title: "Fig. 5: Receptor-PickAndPlace",
        // receptor-noprobes: MaMiC with alpha judged on the training episodes, as before
        // the receptor preset judged it on noise-free probes.
        tasks: &["receptor", "receptor-noprobes"],
    },
    FigureSpec {
        file: "fig6",
        title: "Fig. 6: push_far and slide_far",
        tasks: &["push_far", "slide_far"],
    },
];

pub fn colour(algo: Algo) -> &'static str {
    match algo {
        Algo::Her => "#1f77b4",
        Algo::Ddpg => "#7f7f7f",
        Algo::MicroG => "#ff7f0e",
        Algo::MicroSg => "#2ca02c",
        Algo::AlphaMix => "#9467bd",
        Algo::Mamic => "#d62728",
    }
}

const PANEL_W: f64 = 420.0;
const PANEL_H: f64 = 320.0;
const LEFT: f64 = 50.0;
const RIGHT: f64 = 16.0;
const TOP: f64 = 34.0;
const BOTTOM: f64 = 44.0;
/// Above the panels: the title, the legend and what the lines mean.
const HEADER: f64 = 70.0;

/// The mean and the lowest and highest seed at each epoch that any seed reached (over
/// the seeds that reached it).
fn per_epoch(group: &Group) -> Vec<(usize, f64, f64, f64)> {
    let longest = group.runs.iter().map(|r| r.rows.len()).max().unwrap_or(0);
    (0..longest)
        .map(|i| {
            let values: Vec<f64> =
                group.runs.iter().filter_map(|r| r.rows.get(i)).map(|row| row.test_success).collect();
            let mean = values.iter().sum::<f64>() / values.len() as f64;
            let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (i + 1, mean, lo, hi)
        })
        .collect()
}

/// The most panels side by side; more go on further rows (a page shows about three
/// panels at a readable size).
const PANELS_PER_ROW: usize = 3;

/// One figure: a panel for each of `tasks` that has runs, side by side, in rows of
/// [`PANELS_PER_ROW`].
pub fn figure_svg(title: &str, tasks: &[(&str, &[Group])]) -> String {
    let columns = tasks.len().clamp(1, PANELS_PER_ROW);
    let rows = tasks.len().max(1).div_ceil(PANELS_PER_ROW);
    let width = PANEL_W * columns as f64;
    let height = HEADER + PANEL_H * rows as f64;
    let mut s = svg_begin(width, height, title);
    // The legend: every method of the figure, with its seed count per task.
    let mut methods: BTreeMap<Algo, Vec<usize>> = BTreeMap::new();
    for (_, groups) in tasks {
        for g in *groups {
            methods.entry(g.algo).or_default().push(g.seeds());
        }
    }
    let mut x = 12.0;
    for (algo, seeds) in &methods {
        let (lo, hi) = (seeds.iter().min().unwrap(), seeds.iter().max().unwrap());
        let count = if lo == hi { format!("{lo}") } else { format!("{lo}-{hi}") };
        let label = format!("{} ({count} seed{})", algo.name(), if *hi == 1 { "" } else { "s" });
        let _ = write!(
            s,
            r#"<line x1="{x}" y1="40" x2="{}" y2="40" stroke="{}" stroke-width="3"/><text x="{}" y="44">{}</text>"#,
            x + 22.0,
            colour(*algo),
            x + 28.0,
            escape(&label)
        );
        x += 40.0 + 7.0 * label.len() as f64;
    }
    let _ = write!(
        s,
        r##"<text x="12" y="62" font-size="10" fill="#555">thick: the mean over seeds; band: lowest to highest seed; faint: each seed; dashed: a seed short of its budget, not in the mean</text>"##
    );
    for (k, (task, groups)) in tasks.iter().enumerate() {
        let (row, column) = (k / PANELS_PER_ROW, k % PANELS_PER_ROW);
        panel(&mut s, column as f64 * PANEL_W, HEADER + row as f64 * PANEL_H, task, groups);
    }
    s.push_str("</svg>\n");
    s
}

/// The epoch axis's tick spacing: the first of 1, 2, 5, 10, 20, 50, ... that gives at
/// most 6 intervals.
fn tick_step(max_epoch: usize) -> usize {
    let mut scale = 1;
    loop {
        for step in [scale, 2 * scale, 5 * scale] {
            if max_epoch <= 6 * step {
                return step;
            }
        }
        scale *= 10;
    }
}

fn panel(s: &mut String, x0: f64, y0: f64, task: &str, groups: &[Group]) {
    let plot_w = PANEL_W - LEFT - RIGHT;
    let plot_h = PANEL_H - TOP - BOTTOM;
    let every_run = || groups.iter().flat_map(|g| g.runs.iter().chain(&g.unfinished));
    let budget = every_run().filter_map(|r| r.budget).max();
    let longest = every_run().map(|r| r.epochs()).max().unwrap_or(1);
    let max_epoch = budget.unwrap_or(0).max(longest).max(1) as f64;
    let x = |epoch: f64| x0 + LEFT + plot_w * epoch / max_epoch;
    let y = |rate: f64| y0 + TOP + plot_h * (1.0 - rate.clamp(0.0, 1.0));
    let _ = write!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle" font-size="13">{}</text>"#,
        x0 + LEFT + plot_w / 2.0,
        y0 + 20.0,
        escape(task)
    );
    for i in 0..=5 {
        let rate = i as f64 / 5.0;
        let _ = write!(
            s,
            r##"<line x1="{x1}" y1="{y:.1}" x2="{x2}" y2="{y:.1}" stroke="#e4e4e4"/><text x="{tx}" y="{ty:.1}" text-anchor="end">{rate:.1}</text>"##,
            x1 = x0 + LEFT,
            y = y(rate),
            x2 = x0 + LEFT + plot_w,
            tx = x0 + LEFT - 6.0,
            ty = y(rate) + 4.0
        );
    }
    let step = tick_step(max_epoch as usize);
    for epoch in (0..=max_epoch as usize).step_by(step) {
        let epoch = epoch as f64;
        let _ = write!(
            s,
            r#"<text x="{:.1}" y="{}" text-anchor="middle">{epoch}</text>"#,
            x(epoch),
            y0 + PANEL_H - BOTTOM + 16.0
        );
    }
    let _ = write!(
        s,
        r##"<rect x="{}" y="{}" width="{plot_w}" height="{plot_h}" fill="none" stroke="#333"/>"##,
        x0 + LEFT,
        y0 + TOP
    );
    let _ = write!(
        s,
        r#"<text x="{ex}" y="{ey}" text-anchor="middle">epoch</text><text x="{sx}" y="{sy}" text-anchor="middle" transform="rotate(-90 {sx} {sy})">test success</text>"#,
        ex = x0 + LEFT + plot_w / 2.0,
        ey = y0 + PANEL_H - 10.0,
        sx = x0 + 14.0,
        sy = y0 + TOP + plot_h / 2.0
    );
    let curve = |run: &Run| -> String {
        let points: Vec<String> =
            run.rows.iter().map(|r| format!("{:.1},{:.1}", x(r.epoch as f64), y(r.test_success))).collect();
        points.join(" ")
    };
    for g in groups {
        let c = colour(g.algo);
        let stats = per_epoch(g);
        if g.seeds() > 1 {
            let upper = stats.iter().map(|&(e, _, _, hi)| format!("{:.1},{:.1}", x(e as f64), y(hi)));
            let lower = stats.iter().rev().map(|&(e, _, lo, _)| format!("{:.1},{:.1}", x(e as f64), y(lo)));
            let points: Vec<String> = upper.chain(lower).collect();
            let _ = write!(
                s,
                r#"<polygon class="band" fill="{c}" fill-opacity="0.15" stroke="none" points="{}"/>"#,
                points.join(" ")
            );
            for run in &g.runs {
                let _ = write!(
                    s,
                    r#"<polyline class="seed" fill="none" stroke="{c}" stroke-opacity="0.35" stroke-width="1" points="{}"/>"#,
                    curve(run)
                );
            }
        }
        for run in &g.unfinished {
            let _ = write!(
                s,
                r#"<polyline class="unfinished" fill="none" stroke="{c}" stroke-opacity="0.5" stroke-width="1" stroke-dasharray="4 3" points="{}"/>"#,
                curve(run)
            );
        }
        let points: Vec<String> =
            stats.iter().map(|&(e, mean, _, _)| format!("{:.1},{:.1}", x(e as f64), y(mean))).collect();
        let _ = write!(
            s,
            r#"<polyline class="mean" data-method="{}" fill="none" stroke="{c}" stroke-width="2.5" points="{}"/>"#,
            g.algo.name(),
            points.join(" ")
        );
    }
}
