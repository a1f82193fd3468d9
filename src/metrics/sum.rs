//! Compensated summation, so that sums over a day of samples (and differences of such
//! sums) keep the accuracy of the individual samples.

/// Error-free transformation of a sum: `a + b == s + e` exactly (Knuth's TwoSum; Higham,
/// *Accuracy and Stability of Numerical Algorithms*, 2nd ed., Algorithm 4.4).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    let e = (a - (s - bb)) + (b - bb);
    (s, e)
}

/// A running sum kept as an unevaluated pair `hi + lo` ("double-double"): each addition
/// is TwoSum of `hi` with the term, its rounding error added to `lo` (Neumaier's
/// improvement of Kahan summation; Higham, section 4.3). Differences of two such sums
/// ([`Dd::minus`]) stay accurate even when the sums are far larger than their difference,
/// which is what trailing-window sums from prefix sums need.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    pub(crate) fn add(self, x: f64) -> Self {
        let (s, e) = two_sum(self.hi, x);
        let (hi, lo) = two_sum(s, self.lo + e);
        Dd { hi, lo }
    }

    /// The sum rounded to `f64`.
    pub(crate) fn value(self) -> f64 {
        self.hi + self.lo
    }

    /// The leading part: the sum to within `|lo|`.
    pub(crate) fn hi(self) -> f64 {
        self.hi
    }

    /// The trailing part (the accumulated rounding errors).
    pub(crate) fn lo(self) -> f64 {
        self.lo
    }

    /// `self - other`, rounded to `f64` once: the difference of the `hi` parts is exact
    /// (TwoSum), so only the final rounding is lost.
    pub(crate) fn minus(self, other: Dd) -> f64 {
        let (s, e) = two_sum(self.hi, -other.hi);
        s + (e + (self.lo - other.lo))
    }
}

/// Compensated sum of an iterator of terms.
pub(crate) fn sum(terms: impl IntoIterator<Item = f64>) -> f64 {
    terms.into_iter().fold(Dd::default(), Dd::add).value()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_small_terms_next_to_large_ones() {
        // Naive: 1e16 + 1 + 1 - 1e16 = 0 (each 1 is below half an ulp of 1e16 = 2).
        let terms = [1e16, 1.0, 1.0, -1e16];
        assert_eq!(terms.iter().sum::<f64>(), 0.0);
        assert_eq!(sum(terms), 2.0);
    }

    #[test]
    fn difference_of_large_prefix_sums_is_exact() {
        let a = Dd::default().add(1e18);
        let b = a.add(3.0).add(0.25);
        assert_eq!(b.minus(a), 3.25);
        // Naive f64 prefix sums lose it entirely: ulp(1e18) = 128.
        assert_eq!((1e18 + 3.0 + 0.25) - 1e18, 0.0);
    }
}
