//! `mamic report [INPUT...] -o DIR`: the paper's figures, a results table and a table of
//! the paper's claims, regenerated from runs' own metrics.csv (run directories, or the
//! CSVs committed under `benchmarks/results/`) and the extraction's tables.
//!
//! It writes `DIR/results.md` and `DIR/figures/<figure>.svg`, and nothing else. The page
//! depends only on the files read (no clock, no absolute path), so the same inputs give
//! the same bytes: `docs/results.md` is this command's output on the committed CSVs,
//! and a test holds it to them.
use anyhow::{bail, Context, Result};
use clap::Args;
use mamic_util::atomic::write_bytes_atomically;
use std::path::{Path, PathBuf};

mod claims;
mod extraction;
mod figure;
mod per_run;
mod runs;
mod summary;

/// The inputs when none are named: the committed results, as laid out in
/// `benchmarks/results/` (those folders that exist).
pub const DEFAULT_INPUTS: [&str; 8] = [
    "benchmarks/results/baselines",
    "benchmarks/results/baselines-old-world",
    "benchmarks/results/learning",
    "benchmarks/results/fig3",
    "benchmarks/results/fig3-long",
    "benchmarks/results/fig5",
    "benchmarks/results/fig6",
    "benchmarks/results/extraction",
];

#[derive(Args)]
pub struct ReportArgs {
    /// Run directories, folders of them or of metrics CSVs named
    /// `<scene>-<algo>[-<variant>]-seed<S>.csv`, extraction tables (default: the folders
    /// of benchmarks/results/ that exist).
    inputs: Vec<PathBuf>,
    /// Where results.md and figures/ go.
    #[arg(short, long)]
    out: PathBuf,
}

pub fn report_verb(args: ReportArgs) -> Result<()> {
    let inputs = if args.inputs.is_empty() {
        let present: Vec<PathBuf> = DEFAULT_INPUTS.iter().map(PathBuf::from).filter(|p| p.exists()).collect();
        if present.is_empty() {
            bail!(
                "no inputs named, and none of the default ones ({}) exists here: name run directories or folders of CSVs",
                DEFAULT_INPUTS.join(", ")
            );
        }
        present
    } else {
        args.inputs
    };
    let found = runs::find(&inputs)?;
    let tables = found.extraction_tables();
    if found.runs.is_empty() && tables == 0 {
        bail!(
            "no runs or extraction tables under {}",
            inputs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        );
    }
    let written = write_report(&inputs, &found, &args.out)?;
    for (path, why) in &found.ignored {
        eprintln!("report: not read: {} ({why})", path.display());
    }
    println!(
        "report: {} runs, {} extraction tables; wrote {}",
        found.runs.len(),
        tables,
        written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

/// Writes the page and its figures; returns the files written.
fn write_report(inputs: &[PathBuf], found: &runs::Found, out: &Path) -> Result<Vec<PathBuf>> {
    let tasks = summary::groups(&found.runs);
    let mut page = String::new();
    page.push_str("# Results\n\n");
    page.push_str(&format!(
        "Written by `mamic report{} -o DIR` from the runs' own metrics.csv: do not edit, rerun it.\n\
         Test success is the share of an epoch's deterministic test episodes successful at their\n\
         last step. A seed has learnt a task at the first epoch with test success >= {}, and has\n\
         failed if its final success is < {}. Spreads are the sample standard deviation over\n\
         seeds; `epochs` says `of B` where a run stopped before its budget B. A seed short of\n\
         its budget beside seeds that finished theirs is left out of its method's numbers and\n\
         verdicts (counted as unfinished, drawn dashed); a method none of whose seeds has\n\
         finished is judged on them, \"so far\".\n\n",
        inputs.iter().map(|p| format!(" {}", p.display())).collect::<String>(),
        summary::LEARNT,
        summary::FAILED_BELOW,
    ));
    let figures_dir = out.join("figures");
    std::fs::create_dir_all(&figures_dir)
        .with_context(|| format!("{}: cannot create", figures_dir.display()))?;
    let mut written = Vec::new();
    let mut drawn: Vec<(String, &str, Vec<(&str, &[summary::Group])>)> = Vec::new();
    for spec in &figure::FIGURES {
        let panels: Vec<(&str, &[summary::Group])> = spec
            .tasks
            .iter()
            .filter_map(|&t| tasks.get_key_value(t).map(|(k, v)| (k.as_str(), &v[..])))
            .collect();
        if !panels.is_empty() {
            drawn.push((spec.file.to_string(), spec.title, panels));
        }
    }
    let others: Vec<(&str, &[summary::Group])> = tasks
        .iter()
        .filter(|(t, _)| !figure::FIGURES.iter().any(|f| f.tasks.contains(&t.as_str())))
        .map(|(k, v)| (k.as_str(), &v[..]))
        .collect();
    if !others.is_empty() {
        drawn.push(("other".into(), "Other tasks and settings", others));
    }
    if !drawn.is_empty() {
        page.push_str("## Figures\n\n");
    }
    for (file, title, panels) in &drawn {
        let path = figures_dir.join(format!("{file}.svg"));
        write_bytes_atomically(&path, figure::figure_svg(title, panels).as_bytes())
            .with_context(|| format!("{}: cannot write", path.display()))?;
        page.push_str(&format!("### {title}\n\n![{title}](figures/{file}.svg)\n\n"));
        written.push(path);
    }
    if !tasks.is_empty() {
        page.push_str("## Results per task and method\n\n");
        page.push_str(&summary::results_table(&tasks));
        page.push_str("\n## Each run\n\n");
        page.push_str(&per_run::runs_table(&found.runs));
        page.push('\n');
    }
    if let Some(table) = per_run::stages_table(&found.runs) {
        page.push_str("## The stages of MaMiC runs\n\n");
        page.push_str(&table);
        page.push('\n');
    }
    if found.extraction_tables() > 0 {
        page.push_str("## Sub-goal extraction (Fig. 4)\n\n");
        if !(found.extraction.is_empty() && found.subgoal_stats.is_empty()) {
            page.push_str(&extraction::extraction_table(&found.extraction, &found.subgoal_stats));
            page.push('\n');
        }
        for signals in &found.signals {
            let file = format!("fig4-{}", signals.scene);
            let path = figures_dir.join(format!("{file}.svg"));
            write_bytes_atomically(&path, extraction::fig4_svg(signals).as_bytes())
                .with_context(|| format!("{}: cannot write", path.display()))?;
            page.push_str(&format!("![Fig. 4, {}](figures/{file}.svg)\n\n", signals.scene));
            written.push(path);
        }
    }
    page.push_str("## The paper's claims\n\n");
    page.push_str(&claims::claims_table(&claims::claims(found, &tasks)));
    page.push_str("\n## Read\n\n");
    for run in &found.runs {
        page.push_str(&format!("- {}\n", run.source.display()));
    }
    for table in &found.extraction {
        page.push_str(&format!("- {}\n", table.source.display()));
    }
    for table in &found.subgoal_stats {
        page.push_str(&format!("- {}\n", table.source.display()));
    }
    for table in &found.signals {
        page.push_str(&format!("- {}\n", table.source.display()));
    }
    for (path, why) in &found.ignored {
        page.push_str(&format!("- not read: {} ({why})\n", path.display()));
    }
    let page_path = out.join("results.md");
    write_bytes_atomically(&page_path, page.as_bytes())
        .with_context(|| format!("{}: cannot write", page_path.display()))?;
    written.insert(0, page_path);
    Ok(written)
}
