//! `drcbf scenarios`: the list of built-in scenarios, or one printed as TOML.

use anyhow::{anyhow, Result};

/// Lists the built-ins (`name` absent), prints the TOML of `name`, or the schema.
pub(crate) fn cmd_scenarios(name: Option<String>, schema: bool) -> Result<()> {
    if schema {
        let page = drcbf_core::scenario::schema::schema_page()?;
        out!("{page}");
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
