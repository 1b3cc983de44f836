//! The paper's claims, each judged by a stated rule on what the runs and the extraction
//! measured here. A claim whose runs are missing is "not measured"; one judged on runs
//! that stopped before their budget (a method none of whose seeds has finished) says
//! "so far". Unfinished seeds beside finished ones are named, not judged (`Group`).
use super::runs::Found;
use super::summary::{share_text, Group, Spread, FAILED_BELOW, LEARNT};
use mamic_core::Algo;
use std::collections::BTreeMap;

/// How close to 1000 demonstrations' error 200 must come to be "nearly as accurate"
/// (issue 15's reading of the paper).
const NEARLY_AS_ACCURATE: f64 = 1.2;
/// The share of receptor demonstrations whose sub-goal must lie within 5 cm of the
/// receptor (`MAMIC_SPEC.md`'s target for "a sub-goal at the receptor").
const AT_THE_RECEPTOR: f64 = 0.9;
/// The paper's "1000 demonstrations": an extraction's largest training set (all the
/// demonstrations in which every sub-goal was found) counts from this many.
const ABOUT_1000: usize = 900;
/// The success at which Fig. 6's "faster" is judged on push_far (issue 15; slide_far's is
/// [`LEARNT`]).
const FAST_ON_PUSH_FAR: f64 = 0.8;
/// DDPG alone "about 0": its best test success stays below this.
const ABOUT_ZERO: f64 = 0.1;
/// "micro beats HER": by at least this much in mean test success, 8 of an epoch's 80
/// test episodes; less is within one seed's epoch-to-epoch noise on these tasks.
const CLEARLY_AHEAD: f64 = 0.1;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Holds,
    DoesNotHold,
    NotMeasured,
}

#[derive(Clone, Debug)]
pub struct Claim {
    pub figure: &'static str,
    /// The paper's claim, in our words.
    pub claim: String,
    /// The rule it is judged by.
    pub rule: String,
    pub measured: String,
    pub verdict: Verdict,
    /// Judged on runs that stopped before their budget.
    pub partial: bool,
}

impl Claim {
    pub fn verdict_text(&self) -> &'static str {
        match (self.verdict, self.partial) {
            (Verdict::NotMeasured, _) => "not measured",
            (Verdict::Holds, false) => "**holds**",
            (Verdict::DoesNotHold, false) => "**does not hold**",
            (Verdict::Holds, true) => "holds so far",
            (Verdict::DoesNotHold, true) => "does not hold so far",
        }
    }
}

type Tasks<'a> = BTreeMap<String, Vec<Group<'a>>>;

fn group<'t, 'a>(tasks: &'t Tasks<'a>, task: &str, algo: Algo) -> Option<&'t Group<'a>> {
    tasks.get(task)?.iter().find(|g| g.algo == algo)
}

/// `; not judged: seed 2 at 12 of 40 epochs` where a group set seeds aside, else empty.
fn not_judged(g: &Group) -> String {
    g.unfinished_text().map_or(String::new(), |text| format!("; not judged: {text}"))
}

/// `micro-g: final 0.03 ± 0.02, best 0.14 ± 0.01 (2 seeds, 29 of 50 epochs)`.
fn measured(g: &Group) -> String {
    format!(
        "{}: final {}, best {} ({} seed{}, {} epochs{})",
        g.algo.name(),
        share_text(Spread::of(&g.last())),
        share_text(Spread::of(&g.best())),
        g.seeds(),
        if g.seeds() == 1 { "" } else { "s" },
        g.epochs_text(),
        not_judged(g)
    )
}

fn verdict(holds: bool) -> Verdict {
    if holds {
        Verdict::Holds
    } else {
        Verdict::DoesNotHold
    }
}

fn not_measured(figure: &'static str, claim: String, rule: String) -> Claim {
    Claim {
        figure,
        claim,
        rule,
        measured: "no runs".into(),
        verdict: Verdict::NotMeasured,
        partial: false,
    }
}

/// "`algo` fails `task`": every seed ends below [`FAILED_BELOW`].
fn fails(figure: &'static str, tasks: &Tasks, task: &str, algo: Algo) -> Claim {
    let claim = format!("{} fails {task}", algo.name());
    let rule = format!("every seed's final success < {FAILED_BELOW}");
    let Some(g) = group(tasks, task, algo) else {
        return not_measured(figure, claim, rule);
    };
    Claim {
        figure,
        claim,
        rule,
        measured: measured(g),
        verdict: verdict(g.failed_share() == 1.0),
        partial: g.any_partial(),
    }
}

/// "`algo` learns `task`": every seed reaches [`LEARNT`].
fn learns(figure: &'static str, tasks: &Tasks, task: &str, algos: &[Algo], word: &str) -> Claim {
    let names: Vec<&str> = algos.iter().map(|a| a.name()).collect();
    let claim = format!("{} {word} {task}", names.join(" and "));
    let rule = format!("every seed reaches test success {LEARNT}");
    let found: Option<Vec<&Group>> = algos.iter().map(|&a| group(tasks, task, a)).collect();
    let Some(found) = found else {
        return not_measured(figure, claim, rule);
    };
    Claim {
        figure,
        claim,
        rule,
        measured: found.iter().map(|g| measured(g)).collect::<Vec<_>>().join("; "),
        verdict: verdict(found.iter().all(|g| g.all_learnt())),
        partial: found.iter().any(|g| g.any_partial()),
    }
}

/// Fig. 3: micro-g beats HER on `task`, ahead both at its best epoch and at the last.
fn beats(tasks: &Tasks, task: &str) -> Claim {
    let claim = format!("micro-g beats her on {task}");
    let rule = format!("micro-g's mean best and mean final success each >= her's + {CLEARLY_AHEAD}");
    let (Some(her), Some(micro)) = (group(tasks, task, Algo::Her), group(tasks, task, Algo::MicroG)) else {
        return not_measured("Fig. 3", claim, rule);
    };
    let mean = |v: Vec<f64>| Spread::of(&v).map_or(0.0, |s| s.mean);
    let ahead = |curriculum: Vec<f64>, baseline: Vec<f64>| {
        mean(curriculum) >= mean(baseline) + CLEARLY_AHEAD
    };
    Claim {
        figure: "Fig. 3",
        claim,
        rule,
        measured: format!("{}; {}", measured(micro), measured(her)),
        verdict: verdict(ahead(micro.best(), her.best()) && ahead(micro.last(), her.last())),
        partial: her.any_partial() || micro.any_partial(),
    }
}

/// `her: first at 0.5 in epoch 12.5 (2 of 3 seeds)`.
fn first_reaching_text(g: &Group, level: f64) -> String {
    let reached = g.seeds_reaching(level);
    match g.first_reaching_mean(level) {
        Some(mean) => format!(
            "{}: {level} first at epoch {mean:.1} ({reached} of {} seeds{})",
            g.algo.name(),
            g.seeds(),
            not_judged(g)
        ),
        None => format!("{}: never at {level} ({} seeds{})", g.algo.name(), g.seeds(), not_judged(g)),
    }
}

/// Fig. 6: MaMiC learns `task` sooner than HER, judged at `level` (issue 15: the first
/// epoch at 0.8 on push_far, 0.5 on slide_far).
fn faster(tasks: &Tasks, task: &str, level: f64) -> Claim {
    let claim = format!("mamic learns {task} faster than her");
    let rule = format!(
        "every mamic seed reaches {level}, and sooner on average than her's (a her seed that never does counts as later)"
    );
    let (Some(her), Some(mamic)) = (group(tasks, task, Algo::Her), group(tasks, task, Algo::Mamic)) else {
        return not_measured("Fig. 6", claim, rule);
    };
    let all = |g: &Group| g.seeds_reaching(level) == g.seeds();
    let holds = all(mamic)
        && match (all(her), her.first_reaching_mean(level), mamic.first_reaching_mean(level)) {
            (true, Some(h), Some(m)) => m < h,
            _ => true,
        };
    Claim {
        figure: "Fig. 6",
        claim,
        rule,
        measured: format!("{}; {}", first_reaching_text(mamic, level), first_reaching_text(her, level)),
        verdict: verdict(holds),
        partial: her.any_partial() || mamic.any_partial(),
    }
}

/// Fig. 6: HER's final success varies across seeds much more than MaMiC's.
fn steadier(tasks: &Tasks, task: &str) -> Claim {
    let claim = format!("her varies across seeds on {task} much more than mamic");
    let rule = "the spread (sd) of the final success over >= 2 seeds: mamic's below her's".to_string();
    let pair = (group(tasks, task, Algo::Her), group(tasks, task, Algo::Mamic));
    let (Some(her), Some(mamic)) = pair else {
        return not_measured("Fig. 6", claim, rule);
    };
    let (Some(h), Some(m)) = (
        Spread::of(&her.last()).and_then(|s| s.sd),
        Spread::of(&mamic.last()).and_then(|s| s.sd),
    ) else {
        return Claim {
            measured: "fewer than 2 seeds".into(),
            ..not_measured("Fig. 6", claim, rule)
        };
    };
    Claim {
        figure: "Fig. 6",
        claim,
        rule,
        measured: format!("sd of final success: mamic {m:.2}, her {h:.2}"),
        verdict: verdict(m < h),
        partial: her.any_partial() || mamic.any_partial(),
    }
}

/// Fig. 3: DDPG alone stays about 0 on every hard task it was run on.
fn ddpg_about_zero(tasks: &Tasks, hard: &[&str]) -> Claim {
    let claim = "ddpg alone stays at about 0 on the hard tasks".to_string();
    let rule = format!("every ddpg run's best success < {ABOUT_ZERO}");
    let found: Vec<&Group> = hard.iter().filter_map(|t| group(tasks, t, Algo::Ddpg)).collect();
    if found.is_empty() {
        return not_measured("Fig. 3", claim, rule);
    }
    Claim {
        figure: "Fig. 3",
        claim,
        rule,
        measured: found
            .iter()
            .map(|g| format!("{} {}", g.task, measured(g)))
            .collect::<Vec<_>>()
            .join("; "),
        verdict: verdict(found.iter().all(|g| g.best().iter().all(|&b| b < ABOUT_ZERO))),
        partial: found.iter().any(|g| g.any_partial()),
    }
}

fn extraction_claims(found: &Found) -> Vec<Claim> {
    let mut claims = Vec::new();
    let rule = format!(
        "F's held-out error trained on 200 demonstrations <= {NEARLY_AS_ACCURATE}x that on all (>= {ABOUT_1000}; scenes with both)"
    );
    let claim = "about 200 demonstrations give an F nearly as accurate as 1000".to_string();
    // (scene, error with 200, error with all, how many "all" is).
    let measured: Vec<(String, f64, f64, usize)> = found
        .extraction
        .iter()
        .filter_map(|table| {
            let (_, at_200, _) = table.at(200)?;
            let (all, at_all, _) = table.most()?;
            (*all >= ABOUT_1000).then(|| (table.scene.clone(), *at_200, *at_all, *all))
        })
        .collect();
    if measured.is_empty() {
        claims.push(not_measured("Fig. 4", claim, rule));
    } else {
        claims.push(Claim {
            figure: "Fig. 4",
            claim,
            rule,
            measured: measured
                .iter()
                .map(|(s, a, b, n)| format!("{s} {:.2} / {:.2} cm ({n}) = {:.2}x", 100.0 * a, 100.0 * b, a / b))
                .collect::<Vec<_>>()
                .join("; "),
            verdict: verdict(measured.iter().all(|(_, a, b, _)| a / b <= NEARLY_AS_ACCURATE)),
            partial: false,
        });
    }
    let claim = "the receptor task's sub-goal is found at the receptor".to_string();
    let rule = format!("a sub-goal within 5 cm of the receptor in >= {:.0} % of demonstrations", 100.0 * AT_THE_RECEPTOR);
    let receptor = found.subgoal_stats.iter().find(|s| s.scene == "receptor").and_then(|s| s.receptor_share);
    claims.push(match receptor {
        None => not_measured("Fig. 4", claim, rule),
        Some(share) => Claim {
            figure: "Fig. 4",
            claim,
            rule,
            measured: format!("{:.1} % of demonstrations", 100.0 * share),
            verdict: verdict(share >= AT_THE_RECEPTOR),
            partial: false,
        },
    });
    claims
}

/// Every claim, in the paper's order of figures.
pub fn claims(found: &Found, tasks: &Tasks) -> Vec<Claim> {
    let hard = ["push_hard", "slide_hard", "pick_and_place-air"];
    let mut claims = Vec::new();
    for task in hard {
        claims.push(fails("Fig. 3", tasks, task, Algo::Her));
        claims.push(learns("Fig. 3", tasks, task, &[Algo::MicroG], "learns"));
    }
    claims.push(beats(tasks, "pick_and_place-air"));
    // The same runs continued to 100 epochs (the paper ran 150; 40 let alpha rise only to
    // 0.2 there): the claims of the task judged again at the longer budget.
    claims.push(fails("Fig. 3", tasks, "pick_and_place-air100", Algo::Her));
    claims.push(learns("Fig. 3", tasks, "pick_and_place-air100", &[Algo::MicroG], "learns"));
    claims.push(beats(tasks, "pick_and_place-air100"));
    claims.push(ddpg_about_zero(tasks, &hard));
    claims.extend(extraction_claims(found));
    claims.push(fails("Fig. 5", tasks, "receptor", Algo::Her));
    claims.push(fails("Fig. 5", tasks, "receptor", Algo::MicroG));
    claims.push(learns("Fig. 5", tasks, "receptor", &[Algo::Mamic], "solves"));
    for (task, level) in [("push_far", FAST_ON_PUSH_FAR), ("slide_far", LEARNT)] {
        claims.push(learns("Fig. 6", tasks, task, &[Algo::Her, Algo::Mamic], "both learn"));
        claims.push(faster(tasks, task, level));
        claims.push(steadier(tasks, task));
    }
    claims
}

/// The claims table (markdown).
pub fn claims_table(claims: &[Claim]) -> String {
    let mut s = String::from("| figure | the paper says | judged by | measured here | verdict |\n|---|---|---|---|---|\n");
    for c in claims {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            c.figure,
            c.claim,
            c.rule,
            c.measured,
            c.verdict_text()
        ));
    }
    s
}
