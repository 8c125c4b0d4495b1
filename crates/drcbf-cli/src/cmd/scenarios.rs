//! `drcbf scenarios`: the list of built-in scenarios, or one printed as TOML.

use anyhow::{anyhow, Result};

/// The heading of `drcbf scenarios --schema` (and of docs/scenario-keys.md).
const SCHEMA_HEAD: &str = "# Scenario keys\n\nEvery key of a scenario file, as `drcbf scenarios --schema` prints it (this page is\nthat output; `tests/cli/` checks they agree). A key of a tagged table names the\nkinds it belongs to; `[]` marks an array of tables. `--set KEY=VALUE` takes any of\nthem (`--set 'filter.epsilon={confidence=0.95}'`, `--set true_noise.kind=laplace\n--set true_noise.scale=0.07`). \"as h\" is the unit of the safety constraint's value.\n\n";

/// Lists the built-ins (`name` absent), prints the TOML of `name`, or the schema.
pub(crate) fn cmd_scenarios(name: Option<String>, schema: bool) -> Result<()> {
    if schema {
        out!(
            "{SCHEMA_HEAD}{}",
            drcbf_core::scenario::schema::schema_markdown()
        );
        return Ok(());
    }
    match name {
        None => {
            for (n, text) in drcbf_core::scenario::BUILTINS {
                let first = text
                    .lines()
                    .find(|l| l.starts_with('#'))
                    .unwrap_or("")
                    .trim_start_matches('#')
                    .trim();
                outln!("{n:<12} {first}");
            }
            Ok(())
        }
        Some(n) => {
            let (_, text) = drcbf_core::scenario::BUILTINS
                .iter()
                .find(|(b, _)| *b == n)
                .ok_or_else(|| {
                    anyhow!("unknown scenario `{n}` (built-ins: dubins, quadcopter, quadcopter-path, diffdrive)")
                })?;
            out!("{text}");
            Ok(())
        }
    }
}
