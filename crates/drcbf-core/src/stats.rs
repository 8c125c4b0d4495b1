//! The one quantile convention of the crate: nearest rank.

/// The `q`-quantile of an ascending slice by nearest rank: the element of rank
/// `⌈q n⌉` (clamped to `1..=n`), so `q = 0.5` is the lower middle of an even count
/// and every value returned is a sample. NaN for an empty slice.
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

/// The [`quantile`] of the finite values among `values` (sorted here).
pub fn quantile_of_finite(mut values: Vec<f64>, q: f64) -> f64 {
    values.retain(|x| x.is_finite());
    values.sort_by(f64::total_cmp);
    quantile(&values, q)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&v, 0.5), 2.0);
        assert_eq!(quantile(&v, 0.51), 3.0);
        assert_eq!(quantile(&v, 0.99), 4.0);
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&[1.0, 2.0, 3.0], 0.5), 2.0);
        assert!(quantile(&[], 0.5).is_nan());
        assert_eq!(
            quantile_of_finite(vec![f64::NAN, 3.0, 1.0, f64::INFINITY], 1.0),
            3.0
        );
    }
}
