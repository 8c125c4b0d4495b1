//! The memory an allocation planned from user input may take, checked before it is
//! made: a raised cap (`limits.max_steps`, `limits.max_samples`, `max_jobs`) ends
//! in an error naming the setting, not in an abort of the whole process
//! ("memory allocation of … bytes failed") or a "capacity overflow" panic.

/// Bytes this process may still allocate: `MemAvailable` plus `SwapFree` of
/// `/proc/meminfo`; `None` where that cannot be read (not Linux).
pub fn available_bytes() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let field = |name: &str| -> Option<u64> {
        let line = text.lines().find(|l| l.starts_with(name))?;
        let kib: u64 = line[name.len()..]
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .ok()?;
        kib.checked_mul(1024)
    };
    let avail = field("MemAvailable:")?;
    Some(avail.saturating_add(field("SwapFree:").unwrap_or(0)))
}

/// The budget where the available memory is unknown: 2⁴⁷ bytes (128 TiB), past
/// any address space in use, so an estimate above it is a typo on every machine.
pub const UNKNOWN_BUDGET: u64 = 1 << 47;

/// `Ok` when `bytes` fit in the memory available (or in [`UNKNOWN_BUDGET`]);
/// otherwise `Err` with that budget.
pub fn check(bytes: u64) -> Result<(), u64> {
    let budget = available_bytes().unwrap_or(UNKNOWN_BUDGET);
    if bytes <= budget {
        Ok(())
    } else {
        Err(budget)
    }
}

/// `bytes` for a message: `3.2 GB`, `512 MB`, `8.0e5 GB`.
pub fn human(bytes: u64) -> String {
    let gb = bytes as f64 / 1e9;
    if gb >= 1e4 {
        format!("{gb:.1e} GB")
    } else if gb >= 1.0 {
        format!("{gb:.1} GB")
    } else {
        format!("{:.0} MB", bytes as f64 / 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_budget_is_read_and_bounds_huge_requests() {
        // On Linux the budget is this machine's; anywhere it is finite.
        if std::path::Path::new("/proc/meminfo").exists() {
            let b = available_bytes().expect("meminfo parses");
            assert!(b > 1 << 20, "{b}");
        }
        assert!(check(u64::MAX).is_err());
        assert!(check(1024).is_ok());
        assert_eq!(human(3_200_000_000), "3.2 GB");
        assert_eq!(human(512_000_000), "512 MB");
    }
}
