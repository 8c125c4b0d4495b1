//! `drcbf falsify`: the falsifier's search (`drcbf_lab::falsify`), its log on
//! standard output and the `drcbf run` command that reproduces the worst case.

use std::io::Write;

use anyhow::Result;

use drcbf_lab::falsify::{self, Objective, Search};

use crate::args::{FalsifyArgs, FalsifyObjective};

impl From<FalsifyObjective> for Objective {
    fn from(o: FalsifyObjective) -> Self {
        match o {
            FalsifyObjective::MaxP => Self::MaxP,
            FalsifyObjective::MinClearance => Self::MinClearance,
            FalsifyObjective::CvarGap => Self::CvarGap,
            FalsifyObjective::Violations => Self::Violations,
            FalsifyObjective::MaxPHeld => Self::MaxPHeld,
        }
    }
}

/// Shell quoting for the printed command.
fn quote(s: &str) -> String {
    if s.chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./=,:".contains(c))
    {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

pub(crate) fn cmd_falsify(a: FalsifyArgs) -> Result<()> {
    let search = Search {
        scenario: a.scenario,
        config: a.config,
        set: a.set,
        filter: a.filter,
        objective: a.objective.into(),
        radius: a.radius,
        start_box: a.start_box,
        budget: a.budget,
        rounds: a.rounds,
        seed: a.seed,
        jobs: a.jobs,
    };
    let out = std::io::stdout();
    let mut out = out.lock();
    let worst = falsify::falsify(&search, &mut |l| writeln!(out, "{l}"))?;
    let shown: Vec<String> = worst.command.iter().map(|s| quote(s)).collect();
    // The premise the filter's measure has: a baseline's own, else the ball's.
    let held = match &worst.summary.baseline {
        Some(b) => format!("{}'s premise held on {} obstacle-steps", b.measure, b.held),
        None => format!(
            "premise held on {} obstacle-steps",
            worst.summary.premise_held
        ),
    };
    writeln!(
        out,
        "worst of {} episodes: {} · outcome {} · {held}",
        worst.evaluated,
        worst.description,
        worst.summary.outcome.as_str(),
    )?;
    writeln!(out, "reproduce: {}", shown.join(" "))?;
    Ok(())
}
