//! Small numerical helpers shared by the filter and the model crates.

/// The median of a slice (the mean of the two middle values for even lengths), found by selection; the slice is
/// reordered. NaN of an empty slice. NaNs order after every number ([`f64::total_cmp`]); filter them out first when
/// they mean "missing".
pub fn median_in_place(v: &mut [f64]) -> f64 {
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    let (_, &mut hi, _) = v.select_nth_unstable_by(n / 2, f64::total_cmp);
    if n % 2 == 1 {
        return hi;
    }
    let lo = v[..n / 2].iter().copied().fold(f64::NEG_INFINITY, f64::max);
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians_of_odd_even_and_empty_slices() {
        assert_eq!(median_in_place(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median_in_place(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median_in_place(&mut [-1.0]), -1.0);
        assert!(median_in_place(&mut []).is_nan());
        // Against sorting, on a scrambled sequence with repeats.
        let mut v: Vec<f64> = (0..101).map(|i| ((i * 37) % 17) as f64).collect();
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(median_in_place(&mut v), sorted[50]);
    }
}
