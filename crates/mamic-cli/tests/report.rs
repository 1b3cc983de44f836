//! `mamic report` on a fixture of small runs: the table's values against the same
//! statistics computed here from the fixture's numbers, the claims' verdicts, pictures
//! that parse as XML with a curve per method and seed, refusals of bad input, and the
//! committed docs/results.md being this command's output on the committed CSVs.
mod common;
use common::{mamic, ok, refused, scratch};
use std::path::{Path, PathBuf};

/// metrics.csv with the learner's header (a curriculum column too) for these successes,
/// epoch seconds `seconds` each.
fn metrics_csv(success: &[f64], seconds: f64) -> String {
    let mut s = String::from(
        "epoch,env_steps,updates,test_success,train_success,mean_q,actor_loss,critic_loss,epoch_seconds,wall_seconds,alpha\n",
    );
    for (i, v) in success.iter().enumerate() {
        s.push_str(&format!(
            "{},{},{},{v},0.5,-1.5,0.3,0.01,{seconds:.3},{:.3},nan\n",
            i + 1,
            4000 * (i + 1),
            200 * (i + 1),
            seconds * (i + 1) as f64
        ));
    }
    s
}

/// metrics.csv of a MaMiC run with K = 2: the stage column and the test episodes' share
/// reaching each sub-goal, beside the curriculum's alpha and the training success.
fn mamic_metrics_csv(rows: &[MamicEpoch]) -> String {
    let mut s = String::from(
        "epoch,env_steps,updates,test_success,train_success,mean_q,actor_loss,critic_loss,epoch_seconds,wall_seconds,alpha,gen_success,stage,subgoal_1,subgoal_2\n",
    );
    for (i, r) in rows.iter().enumerate() {
        s.push_str(&format!(
            "{},{},{},{},{},-1.5,0.3,0.01,60.000,{:.3},{},0.5,{},{},{}\n",
            i + 1,
            4000 * (i + 1),
            200 * (i + 1),
            r.test,
            r.train,
            60.0 * (i + 1) as f64,
            r.alpha,
            r.stage,
            r.reached[0],
            r.reached[1]
        ));
    }
    s
}

struct MamicEpoch {
    test: f64,
    train: f64,
    alpha: f64,
    stage: usize,
    reached: [f64; 2],
}

fn config_toml(scene: &str, algo: &str, seed: u64, epochs: usize) -> String {
    format!("algo = \"{algo}\"\n\n[scene]\nname = \"{scene}\"\nair_goals = \"half\"\n\n[schedule]\nepochs = {epochs}\n\n[run]\nseed = {seed}\n")
}

/// A run directory as `mamic train` leaves one (the files a report reads).
fn run_dir(root: &Path, name: &str, success: &[f64], budget: usize) {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let parts: Vec<&str> = name.split('-').collect();
    let seed = parts.last().unwrap().trim_start_matches("seed").parse().unwrap();
    std::fs::write(dir.join("metrics.csv"), metrics_csv(success, 60.0)).unwrap();
    std::fs::write(dir.join("config.toml"), config_toml(parts[0], parts[1], seed, budget)).unwrap();
    std::fs::write(dir.join("learning_curve.svg"), "<svg/>").unwrap();
}

const RECEPTOR_HER: [[f64; 5]; 2] = [[0.0, 0.05, 0.1, 0.15, 0.1], [0.0, 0.0, 0.05, 0.05, 0.0]];
/// A third her seed at 2 of its 5 epochs: its last success (0.6) is no final one, so it
/// is set aside rather than counted as a seed that did not fail.
const RECEPTOR_HER_UNFINISHED: [f64; 2] = [0.0, 0.6];
const RECEPTOR_MAMIC: [f64; 4] = [0.0, 0.1, 0.3, 0.45];
/// receptor-mamic-seed0's stages by epoch, its training success, alpha and the test
/// episodes' share reaching sub-goals 1 and 2.
const MAMIC_STAGES: [usize; 4] = [1, 2, 2, 3];
const MAMIC_TRAIN: [f64; 4] = [0.4, 0.1, 0.7, 0.2];
const MAMIC_ALPHA: [f64; 4] = [0.0, 0.0, 0.1, 0.0];
/// NaN: the first epoch's test measured no sub-goal 1 (as the learner writes it).
const MAMIC_REACHED: [[f64; 2]; 4] = [[f64::NAN, 0.0], [1.0, 0.2], [1.0, 0.6], [1.0, 0.9]];
const PUSH_FAR_HER: [[f64; 6]; 2] = [[0.1, 0.3, 0.6, 0.7, 0.5, 0.8], [0.0, 0.1, 0.2, 0.3, 0.4, 0.55]];
const PUSH_FAR_MAMIC: [[f64; 6]; 2] = [[0.2, 0.5, 0.7, 0.8, 0.9, 0.9], [0.3, 0.6, 0.8, 0.9, 0.85, 0.95]];

/// pick-and-place with air goals: micro-g ahead of HER at the last epoch by 0.5 but at
/// its best by 0.05 only, so it does not "beat" HER by the claim's margin of 0.1.
const MICRO_AIR: [f64; 2] = [0.1, 0.6];
const HER_AIR: [f64; 2] = [0.55, 0.1];

/// The fixture: run directories of receptor (her with a third seed unfinished beside two
/// finished, mamic's one seed unfinished), CSVs of push_far and of
/// pick-and-place with air goals, extraction tables, and a CSV whose name is no run's.
fn fixture(root: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let runs = root.join("runs");
    for (seed, s) in RECEPTOR_HER.iter().enumerate() {
        run_dir(&runs, &format!("receptor-her-seed{seed}"), s, 5);
    }
    run_dir(&runs, "receptor-her-seed2", &RECEPTOR_HER_UNFINISHED, 5);
    run_dir(&runs, "receptor-mamic-seed0", &RECEPTOR_MAMIC, 8);
    let epochs: Vec<MamicEpoch> = (0..4)
        .map(|i| MamicEpoch {
            test: RECEPTOR_MAMIC[i],
            train: MAMIC_TRAIN[i],
            alpha: MAMIC_ALPHA[i],
            stage: MAMIC_STAGES[i],
            reached: MAMIC_REACHED[i],
        })
        .collect();
    std::fs::write(runs.join("receptor-mamic-seed0/metrics.csv"), mamic_metrics_csv(&epochs)).unwrap();
    let csvs = root.join("csvs");
    std::fs::create_dir_all(&csvs).unwrap();
    for (seed, (her, mamic)) in PUSH_FAR_HER.iter().zip(&PUSH_FAR_MAMIC).enumerate() {
        std::fs::write(csvs.join(format!("push_far-her-seed{seed}.csv")), metrics_csv(her, 30.0)).unwrap();
        std::fs::write(csvs.join(format!("push_far-mamic-seed{seed}.csv")), metrics_csv(mamic, 90.0)).unwrap();
    }
    std::fs::write(csvs.join("pick_and_place-micro-g-air-seed0.csv"), metrics_csv(&MICRO_AIR, 30.0)).unwrap();
    std::fs::write(csvs.join("pick_and_place-her-air-seed0.csv"), metrics_csv(&HER_AIR, 30.0)).unwrap();
    std::fs::write(csvs.join("push-her-seed0-hostB.csv"), metrics_csv(&[0.1], 30.0)).unwrap();
    let extraction = root.join("extraction");
    std::fs::create_dir_all(&extraction).unwrap();
    std::fs::write(
        extraction.join("push-f_error.csv"),
        "train_demos,held_out_demos,mean_error_m,subgoal_1_error_m\n50,200,0.05,0.05\n200,200,0.0230,0.0230\n1000,200,0.0200,0.0200\n",
    )
    .unwrap();
    std::fs::write(
        extraction.join("receptor-subgoal_stats.csv"),
        "subgoal,f_space,found_share,gripper_share,object_share,receptor_5cm_share\n\
         1,gripper,1.0,0.9,0.1,0.0\n2,object,0.95,0.25,0.75,0.93\nany,,1.0,,,0.93\n",
    )
    .unwrap();
    std::fs::write(
        extraction.join("receptor-f_error.csv"),
        "train_demos,held_out_demos,mean_error_m,subgoal_1_error_m,subgoal_2_error_m\n\
         50,100,0.05,0.04,0.06\n200,100,0.03,0.02,0.04\n980,100,0.02,0.015,0.025\n",
    )
    .unwrap();
    // Fig. 4's signals of two demonstrations (seeds 4 and 5), with peaks at states 1 and
    // 2 of the first and 3 of the second.
    let mut signals = String::from("demo_seed,state,dense_reward,reward_gradient,gradient_ratio,chosen_peak\n");
    for (seed, peaks) in [(4, &[1, 2][..]), (5, &[3][..])] {
        for state in 0..5 {
            let peak = u8::from(peaks.contains(&state));
            signals.push_str(&format!("{seed},{state},{},{},{},{peak}\n", -0.1 / (1.0 + state as f64), 0.01 * state as f64, 0.25 * state as f64));
        }
    }
    std::fs::write(extraction.join("receptor-fig4_signals.csv"), signals).unwrap();
    (runs, csvs, extraction)
}

/// The cells of the table line that starts with `| task | method |`.
fn row(page: &str, task: &str, method: &str) -> Vec<String> {
    line_cells(page, &format!("| {task} | {method} |"))
}

/// The cells of the first table line that starts with `start`.
fn line_cells(page: &str, start: &str) -> Vec<String> {
    let line = page
        .lines()
        .find(|l| l.starts_with(start))
        .unwrap_or_else(|| panic!("no line starting {start:?} in\n{page}"));
    line.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect()
}

fn claim<'a>(page: &'a str, text: &str) -> &'a str {
    let line = page
        .lines()
        .find(|l| l.contains(&format!("| {text} |")))
        .unwrap_or_else(|| panic!("no claim {text:?} in\n{page}"));
    line.trim_end_matches('|').rsplit('|').next().unwrap().trim()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn sd(v: &[f64]) -> f64 {
    let m = mean(v);
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

fn first_at_half(v: &[f64]) -> Option<usize> {
    v.iter().position(|&x| x >= 0.5).map(|i| i + 1)
}

/// Every element of an SVG, in order, as (name, attributes); panics if it is not
/// well-formed XML.
fn svg_elements(path: &Path) -> Vec<(String, Vec<(String, String)>)> {
    use quick_xml::events::Event;
    let text = std::fs::read_to_string(path).unwrap();
    let mut reader = quick_xml::Reader::from_str(&text);
    let mut elements = Vec::new();
    loop {
        match reader.read_event().unwrap_or_else(|e| panic!("{}: not XML: {e}", path.display())) {
            Event::Start(e) | Event::Empty(e) => {
                let name = String::from_utf8(e.name().as_ref().to_vec()).unwrap();
                let attributes = e
                    .attributes()
                    .map(|a| {
                        let a = a.unwrap();
                        (
                            String::from_utf8(a.key.as_ref().to_vec()).unwrap(),
                            a.unescape_value().unwrap().into_owned(),
                        )
                    })
                    .collect();
                elements.push((name, attributes));
            }
            Event::Eof => break,
            _ => {}
        }
    }
    assert!(elements.first().is_some_and(|(n, _)| n == "svg"), "{}: not an svg", path.display());
    elements
}

fn with(elements: &[(String, Vec<(String, String)>)], name: &str, attribute: (&str, &str)) -> usize {
    elements
        .iter()
        .filter(|(n, attrs)| n == name && attrs.iter().any(|(k, v)| k == attribute.0 && v == attribute.1))
        .count()
}

#[test]
fn the_report_of_a_fixture_has_the_values_computed_from_its_numbers() {
    let root = scratch("mamic-report", "fixture");
    let (runs, csvs, extraction) = fixture(&root);
    let out = root.join("out");
    let text = ok(&mamic(&[
        "report",
        runs.to_str().unwrap(),
        csvs.to_str().unwrap(),
        extraction.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]));
    assert!(text.contains("10 runs, 4 extraction tables"), "{text}");
    assert!(text.contains("push-her-seed0-hostB.csv"), "the unread file is named: {text}");
    let page = std::fs::read_to_string(out.join("results.md")).unwrap();

    // receptor, her: 2 seeds, 5 epochs, never at 0.5, every seed failed; the third seed,
    // 2 epochs into its 5, is counted apart and in none of the numbers.
    let her: Vec<&[f64]> = RECEPTOR_HER.iter().map(|s| &s[..]).collect();
    let best: Vec<f64> = her.iter().map(|s| s.iter().copied().fold(0.0, f64::max)).collect();
    let last: Vec<f64> = her.iter().map(|s| *s.last().unwrap()).collect();
    let cells = row(&page, "receptor", "her");
    assert_eq!(cells[2], "2 (+1 unfinished)");
    assert_eq!(cells[3], "5");
    assert_eq!(cells[4], "never (0 of 2)");
    assert_eq!(cells[5], format!("{:.2} ± {:.2}", mean(&best), sd(&best)));
    assert_eq!(cells[6], format!("{:.2} ± {:.2}", mean(&last), sd(&last)));
    assert_eq!(cells[7], "100 %");
    assert_eq!(cells[8], "5 min", "5 epochs of 60 s");

    // receptor, mamic: one seed stopped at 4 of its 8 epochs.
    let cells = row(&page, "receptor", "mamic");
    assert_eq!(cells[3], "4 of 8");
    assert_eq!(cells[5], format!("{:.2}", 0.45));
    assert_eq!(cells[7], "0 %");

    // push_far, both methods, from CSVs without configs.
    for (method, seeds, seconds) in [("her", &PUSH_FAR_HER, 30.0), ("mamic", &PUSH_FAR_MAMIC, 90.0)] {
        let firsts: Vec<f64> = seeds.iter().map(|s| first_at_half(s).unwrap() as f64).collect();
        let last: Vec<f64> = seeds.iter().map(|s| *s.last().unwrap()).collect();
        let failed = last.iter().filter(|&&v| v < 0.2).count() as f64 / 2.0;
        let cells = row(&page, "push_far", method);
        assert_eq!(cells[3], "6");
        assert_eq!(cells[4], format!("{:.1} (2 of 2)", mean(&firsts)));
        assert_eq!(cells[6], format!("{:.2} ± {:.2}", mean(&last), sd(&last)));
        assert_eq!(cells[7], format!("{:.0} %", 100.0 * failed));
        assert_eq!(cells[8], format!("{} min", (6.0 * seconds / 60.0_f64).round()));
    }
    // Each run: its first epochs at 0.5 and 0.9 with the wall-clock there, its best, the
    // range of its last epochs (all six here), its wall-clock.
    let minutes = |s: f64| format!("{} min", (s / 60.0).round());
    for (name, success, seconds) in [
        ("push_far-her-seed0", &PUSH_FAR_HER[0], 30.0),
        ("push_far-mamic-seed1", &PUSH_FAR_MAMIC[1], 90.0),
    ] {
        let cells = line_cells(&page, &format!("| {name} |"));
        let at = |level: f64| match success.iter().position(|&x| x >= level) {
            Some(i) => format!("{} ({})", i + 1, minutes(seconds * (i + 1) as f64)),
            None => "never".into(),
        };
        let top = success.iter().copied().fold(0.0, f64::max);
        let top_at = success.iter().position(|&x| x == top).unwrap() + 1;
        let lo = success.iter().copied().fold(1.0, f64::min);
        assert_eq!(cells[1], "6", "{name}");
        assert_eq!(cells[2], at(0.5), "{name}");
        assert_eq!(cells[3], at(0.9), "{name}");
        assert_eq!(cells[4], format!("{top:.2} (epoch {top_at})"), "{name}");
        assert_eq!(cells[5], format!("{lo:.2}-{top:.2}"), "{name}");
        assert_eq!(cells[6], minutes(6.0 * seconds), "{name}");
    }
    assert_eq!(line_cells(&page, "| receptor-mamic-seed0 |")[1], "4 of 8");

    // The stages of the MaMiC run: each a line with its epochs, its goal's share of test
    // episodes at the stage's first and last epoch, and training success and alpha at its
    // last epoch.
    // Only the MaMiC run has stages: the section's lines are its three.
    let section = page.split("## The stages of MaMiC runs\n\n").nth(1).unwrap().split("\n## ").next().unwrap();
    let stage_lines: Vec<Vec<String>> = section
        .lines()
        .skip(2)
        .map(|l| l.trim_matches('|').split('|').map(|c| c.trim().to_string()).collect())
        .collect();
    assert_eq!(stage_lines.len(), 3, "{section}");
    assert!(stage_lines.iter().all(|cells| cells[0] == "receptor-mamic-seed0"), "{section}");
    let share = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.2}") };
    for (stage, (first, last)) in [(1usize, (0, 0)), (2, (1, 2)), (3, (3, 3))] {
        let cells = &stage_lines[stage - 1];
        let reached = |i: usize| if stage <= 2 { MAMIC_REACHED[i][stage - 1] } else { RECEPTOR_MAMIC[i] };
        assert_eq!(cells[1], stage.to_string());
        assert_eq!(cells[2], if stage <= 2 { format!("sub-goal {stage}") } else { "the task's goal".into() });
        let epochs = if first == last { format!("{}", first + 1) } else { format!("{}-{}", first + 1, last + 1) };
        assert_eq!(cells[3], epochs);
        assert_eq!(cells[4], format!("{} / {}", share(reached(first)), share(reached(last))));
        assert_eq!(cells[5], format!("{:.2}", MAMIC_TRAIN[last]));
        assert_eq!(cells[6], format!("{:.1}", MAMIC_ALPHA[last]));
    }

    // The variant is its own task.
    assert_eq!(row(&page, "pick_and_place-air", "micro-g")[4], "2.0 (1 of 1)");

    // The claims, by their rules.
    // Judged on the two finished seeds (the unfinished one's 0.6 would have broken it).
    assert_eq!(claim(&page, "her fails receptor"), "**holds**");
    assert!(page.contains("(2 seeds, 5 epochs; not judged: seed 2 at 2 of 5 epochs)"), "{page}");
    assert_eq!(claim(&page, "mamic solves receptor"), "does not hold so far");
    assert_eq!(claim(&page, "micro-g fails receptor"), "not measured");
    assert_eq!(claim(&page, "micro-g beats her on pick_and_place-air"), "**does not hold**");
    // Where HER's best is 0.1 too, micro-g is ahead by 0.5 at both: it holds.
    let ahead = root.join("ahead");
    std::fs::create_dir_all(&ahead).unwrap();
    std::fs::write(ahead.join("pick_and_place-micro-g-air-seed0.csv"), metrics_csv(&MICRO_AIR, 30.0)).unwrap();
    std::fs::write(ahead.join("pick_and_place-her-air-seed0.csv"), metrics_csv(&[0.0, 0.1], 30.0)).unwrap();
    // The same runs continued to a longer budget are a task of their own, with its own
    // claims and figure (fig3-long), judged apart from the 40-epoch ones.
    std::fs::write(ahead.join("pick_and_place-micro-g-air100-seed0.csv"), metrics_csv(&[0.1, 0.2], 30.0)).unwrap();
    std::fs::write(ahead.join("pick_and_place-her-air100-seed0.csv"), metrics_csv(&[0.6, 0.5], 30.0)).unwrap();
    ok(&mamic(&["report", ahead.to_str().unwrap(), "-o", root.join("ahead-out").to_str().unwrap()]));
    let ahead_page = std::fs::read_to_string(root.join("ahead-out/results.md")).unwrap();
    assert_eq!(claim(&ahead_page, "micro-g beats her on pick_and_place-air"), "**holds**");
    assert_eq!(claim(&ahead_page, "micro-g beats her on pick_and_place-air100"), "**does not hold**");
    assert_eq!(claim(&ahead_page, "her fails pick_and_place-air100"), "**does not hold**");
    assert_eq!(claim(&ahead_page, "micro-g learns pick_and_place-air100"), "**does not hold**");
    assert!(ahead_page.contains("(figures/fig3-long.svg)"), "{ahead_page}");
    let long = svg_elements(&root.join("ahead-out/figures/fig3-long.svg"));
    assert_eq!(with(&long, "polyline", ("class", "mean")), 2, "her and micro-g on air100");
    assert_eq!(claim(&page, "micro-g beats her on pick_and_place-air100"), "not measured");
    assert!(!out.join("figures/fig3-long.svg").exists(), "no long runs, no fig3-long");
    assert_eq!(claim(&page, "her and mamic both learn push_far"), "**holds**");
    // Judged at 0.8 on push_far (issue 15): every mamic seed gets there, her's second
    // never does (so counts as later).
    let at = |seeds: &[[f64; 6]; 2]| -> Vec<Option<usize>> {
        seeds.iter().map(|s| s.iter().position(|&x| x >= 0.8).map(|i| i + 1)).collect()
    };
    let (mamic_at, her_at) = (at(&PUSH_FAR_MAMIC), at(&PUSH_FAR_HER));
    assert!(mamic_at.iter().all(Option::is_some) && her_at.iter().any(Option::is_none));
    let mamic_mean = mamic_at.iter().flatten().sum::<usize>() as f64 / 2.0;
    let her_reached: Vec<usize> = her_at.iter().flatten().copied().collect();
    assert!(page.contains(&format!(
        "mamic: 0.8 first at epoch {mamic_mean:.1} (2 of 2 seeds); her: 0.8 first at epoch {:.1} (1 of 2 seeds)",
        her_reached[0] as f64
    )), "{page}");
    assert_eq!(claim(&page, "mamic learns push_far faster than her"), "**holds**");
    let (h, m): (Vec<f64>, Vec<f64>) =
        PUSH_FAR_HER.iter().zip(&PUSH_FAR_MAMIC).map(|(h, m)| (h[5], m[5])).unzip();
    let steadier = if sd(&m) < sd(&h) { "**holds**" } else { "**does not hold**" };
    assert_eq!(claim(&page, "her varies across seeds on push_far much more than mamic"), steadier);
    assert_eq!(claim(&page, "her and mamic both learn slide_far"), "not measured");
    // push: 2.30 / 2.00 cm = 1.15x; receptor: 3.00 / 2.00 = 1.50x > 1.2x; 93 % >= 90 %.
    assert_eq!(
        claim(&page, "about 200 demonstrations give an F nearly as accurate as 1000"),
        "**does not hold**"
    );
    assert!(page.contains("push 2.30 / 2.00 cm (1000) = 1.15x; receptor 3.00 / 2.00 cm (980) = 1.50x"), "{page}");

    // The extraction table: a line per scene with what its files hold.
    let cells = line_cells(&page, "| receptor | 2 |");
    assert_eq!(cells[2], "1: 100.0 %, gripper (90 %); 2: 95.0 %, object (75 %)");
    assert_eq!(cells[3], "93.0 %");
    assert_eq!(cells[4], "3.00 / 2.00 (980 trained, 100 held out; 1: 2.00 / 1.50, 2: 4.00 / 2.50)");
    assert_eq!(cells[5], "1.50x");
    let cells = line_cells(&page, "| push | 1 |");
    assert_eq!((cells[2].as_str(), cells[4].as_str(), cells[5].as_str()), ("-", "2.30 / 2.00 (1000 trained, 200 held out)", "1.15x"));
    // Fig. 4 drawn from the signals: a panel per demonstration and signal, a red line per
    // chosen peak in each of its demonstration's three panels.
    assert!(page.contains("(figures/fig4-receptor.svg)"));
    let fig4 = svg_elements(&out.join("figures/fig4-receptor.svg"));
    assert_eq!(with(&fig4, "polyline", ("class", "signal")), 2 * 3);
    assert_eq!(fig4.iter().filter(|(n, a)| n == "line" && a.iter().any(|(k, v)| k == "class" && v == "peak")).count(), (2 + 1) * 3);
    assert_eq!(claim(&page, "the receptor task's sub-goal is found at the receptor"), "**holds**");

    // The pictures: fig5 (receptor) and fig6 (push_far) are linked and drawn; the variant
    // goes into fig3; every method has its mean, every seed of a method with two its curve.
    for file in ["fig3", "fig5", "fig6"] {
        assert!(page.contains(&format!("(figures/{file}.svg)")), "{file} linked");
    }
    assert!(!out.join("figures/baselines.svg").exists(), "no baseline runs, no baseline figure");
    let fig5 = svg_elements(&out.join("figures/fig5.svg"));
    assert_eq!(with(&fig5, "polyline", ("class", "mean")), 2);
    assert_eq!(with(&fig5, "polyline", ("data-method", "mamic")), 1);
    assert_eq!(with(&fig5, "polyline", ("class", "seed")), 2, "her's two seeds; mamic has one");
    assert_eq!(with(&fig5, "polyline", ("class", "unfinished")), 1, "her's third seed, dashed");
    assert_eq!(with(&fig5, "polygon", ("class", "band")), 1);
    let fig6 = svg_elements(&out.join("figures/fig6.svg"));
    assert_eq!(with(&fig6, "polyline", ("class", "seed")), 4);
    // her's mean curve at its last epoch: the mean of the seeds' last values.
    let her_mean = fig6
        .iter()
        .find(|(n, a)| n == "polyline" && a.iter().any(|(k, v)| k == "data-method" && v == "her"))
        .unwrap();
    let points = &her_mean.1.iter().find(|(k, _)| k == "points").unwrap().1;
    assert_eq!(points.split(' ').count(), 6);

    // The same inputs give the same bytes.
    let again = root.join("again");
    ok(&mamic(&[
        "report",
        runs.to_str().unwrap(),
        csvs.to_str().unwrap(),
        extraction.to_str().unwrap(),
        "-o",
        again.to_str().unwrap(),
    ]));
    for file in ["results.md", "figures/fig3.svg", "figures/fig5.svg", "figures/fig6.svg"] {
        assert_eq!(
            std::fs::read(out.join(file)).unwrap(),
            std::fs::read(again.join(file)).unwrap(),
            "{file}"
        );
    }
}

#[test]
fn bad_inputs_are_refused_naming_the_file_the_line_and_the_field() {
    let root = scratch("mamic-report", "refusals");
    let out = root.join("out");
    let report = |input: &Path| mamic(&["report", input.to_str().unwrap(), "-o", out.to_str().unwrap()]);

    let bad = root.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    let mut text = metrics_csv(&[0.1, 0.2, 0.3], 10.0);
    text = text.replace("\n2,8000,400,0.2,", "\n2,8000,400,zero point two,");
    std::fs::write(bad.join("push-her-seed0.csv"), text).unwrap();
    let err = refused(&report(&bad));
    assert!(err.contains("push-her-seed0.csv: line 3: `test_success` is \"zero point two\""), "{err}");

    std::fs::write(bad.join("push-her-seed0.csv"), metrics_csv(&[0.1, 1.5], 10.0)).unwrap();
    let err = refused(&report(&bad));
    assert!(err.contains("line 3: test_success 1.5 is not a share"), "{err}");

    std::fs::write(bad.join("push-her-seed0.csv"), "epoch,wall_seconds\n1,3.0\n").unwrap();
    let err = refused(&report(&bad));
    assert!(err.contains("line 1: no column `test_success`"), "{err}");

    // A config that is another run's.
    std::fs::write(bad.join("push-her-seed0.csv"), metrics_csv(&[0.1], 10.0)).unwrap();
    std::fs::write(bad.join("push-her-seed0.toml"), config_toml("push", "her", 3, 10)).unwrap();
    let err = refused(&report(&bad));
    assert!(err.contains("push-her-seed0.toml: `run.seed` is Some(3)"), "{err}");
    std::fs::remove_file(bad.join("push-her-seed0.toml")).unwrap();

    // The same run twice.
    let twice = root.join("twice");
    run_dir(&twice, "push-her-seed0", &[0.1], 1);
    let err = refused(&mamic(&[
        "report",
        bad.to_str().unwrap(),
        twice.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]));
    assert!(err.contains("two runs named push-her-seed0"), "{err}");

    // A stage that is no stage number.
    let stage0 = "epoch,test_success,stage\n1,0.1,0\n";
    std::fs::write(bad.join("push-her-seed0.csv"), stage0).unwrap();
    let err = refused(&report(&bad));
    assert!(err.contains("push-her-seed0.csv: line 2: stage 0 is not a stage number"), "{err}");
    std::fs::write(bad.join("push-her-seed0.csv"), metrics_csv(&[0.1], 10.0)).unwrap();

    // Extraction tables: a peak flag that is neither 0 nor 1, a state out of order, a
    // space that is none of F's, two tables of one kind for one scene.
    let tables = root.join("tables");
    std::fs::create_dir_all(&tables).unwrap();
    std::fs::write(
        tables.join("push-fig4_signals.csv"),
        "demo_seed,state,dense_reward,reward_gradient,gradient_ratio,chosen_peak\n0,0,-0.1,0,0,0\n0,2,-0.1,0,0,0\n",
    )
    .unwrap();
    let err = refused(&report(&tables));
    assert!(err.contains("push-fig4_signals.csv: line 3: state 2 of demonstration 0 where 1 was due"), "{err}");
    std::fs::write(
        tables.join("push-fig4_signals.csv"),
        "demo_seed,state,dense_reward,reward_gradient,gradient_ratio,chosen_peak\n0,0,-0.1,0,0,2\n",
    )
    .unwrap();
    let err = refused(&report(&tables));
    assert!(err.contains("push-fig4_signals.csv: line 2: `chosen_peak` is 2, not 0 or 1"), "{err}");
    std::fs::remove_file(tables.join("push-fig4_signals.csv")).unwrap();
    std::fs::write(
        tables.join("push-subgoal_stats.csv"),
        "subgoal,f_space,found_share,gripper_share,object_share\n1,elbow,1.0,0.5,0.5\n",
    )
    .unwrap();
    let err = refused(&report(&tables));
    assert!(err.contains("push-subgoal_stats.csv: line 2: f_space \"elbow\" is neither gripper nor object"), "{err}");
    let stats = "subgoal,f_space,found_share,gripper_share,object_share\n1,gripper,1.0,0.5,0.5\n";
    std::fs::write(tables.join("push-subgoal_stats.csv"), stats).unwrap();
    let elsewhere = root.join("elsewhere");
    std::fs::create_dir_all(&elsewhere).unwrap();
    std::fs::write(elsewhere.join("push-subgoal_stats.csv"), stats).unwrap();
    let err = refused(&mamic(&["report", tables.to_str().unwrap(), elsewhere.to_str().unwrap(), "-o", out.to_str().unwrap()]));
    assert!(err.contains("two tables of this kind for scene push"), "{err}");

    let err = refused(&report(&root.join("nowhere")));
    assert!(err.contains("nowhere: no such file or folder"), "{err}");
    assert!(!out.join("results.md").exists(), "nothing written on refusal");
}

/// docs/results.md and its figures are `mamic report`'s output on the committed CSVs of
/// benchmarks/results/ (the default inputs): a run's CSV committed without the page
/// regenerated, or a page edited by hand, fails here.
#[test]
fn the_committed_results_page_is_the_reports_output_on_the_committed_csvs() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = scratch("mamic-report", "committed");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_mamic"))
        .current_dir(&repo)
        .args(["report", "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    ok(&run);
    let fresh = std::fs::read_to_string(out.join("results.md")).unwrap();
    let committed = std::fs::read_to_string(repo.join("docs/results.md")).unwrap();
    assert_eq!(committed, fresh, "docs/results.md is stale: rerun `mamic report -o docs`");
    for entry in std::fs::read_dir(out.join("figures")).unwrap() {
        let name = entry.unwrap().file_name();
        // Compared without printing the bytes of a stale picture.
        let same = std::fs::read(repo.join("docs/figures").join(&name)).ok()
            == Some(std::fs::read(out.join("figures").join(&name)).unwrap());
        assert!(same, "docs/figures/{name:?} is stale: rerun `mamic report -o docs`");
    }
}
