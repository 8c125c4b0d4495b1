//! Reading the user's noise samples (a file or standard input) and a `LO,HI`
//! support: shared by `drcbf risk` and `drcbf calibrate --samples`.

use std::io::BufRead;

use anyhow::{anyhow, bail, Context, Result};

pub(crate) fn parse_support(s: &str) -> Result<[f64; 2]> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| anyhow!("--support `{s}`: expected LO,HI"))?;
    let lo: f64 = a
        .trim()
        .parse()
        .map_err(|_| anyhow!("--support: LO `{a}` is not a number"))?;
    let hi: f64 = b
        .trim()
        .parse()
        .map_err(|_| anyhow!("--support: HI `{b}` is not a number"))?;
    Ok([lo, hi])
}

/// The longest line a samples file may have: a number needs a few dozen bytes.
const MAX_SAMPLE_LINE_BYTES: u64 = 4096;

/// At most `max` characters of `s`, with an ellipsis when cut (error messages
/// quote user input; a 2 GB token must not be echoed).
fn clip(s: &str, max: usize) -> String {
    match s.char_indices().nth(max) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s.to_owned(),
    }
}

pub(crate) fn read_samples(src: &str) -> Result<Vec<f64>> {
    use std::io::Read;
    let mut reader: Box<dyn BufRead> = if src == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        let f =
            std::fs::File::open(src).with_context(|| format!("cannot read samples file {src}"))?;
        Box::new(std::io::BufReader::new(f))
    };
    let mut out = Vec::new();
    let mut buf = Vec::new();
    for i in 1.. {
        buf.clear();
        // Bounded: a line longer than any number is an error, not an allocation.
        let n = (&mut reader)
            .take(MAX_SAMPLE_LINE_BYTES + 1)
            .read_until(b'\n', &mut buf)
            .with_context(|| format!("reading {src}"))?;
        if n == 0 {
            break;
        }
        if buf.len() as u64 > MAX_SAMPLE_LINE_BYTES && buf.last() != Some(&b'\n') {
            bail!("{src}:{i}: line longer than {MAX_SAMPLE_LINE_BYTES} bytes, not a number");
        }
        let line = String::from_utf8_lossy(&buf);
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let v: f64 = t
            .parse()
            .map_err(|_| anyhow!("{src}:{i}: `{}` is not a number", clip(t, 40)))?;
        out.push(v);
    }
    if out.is_empty() {
        bail!("{src}: no samples (N = 0)");
    }
    Ok(out)
}
