//! Statistics of a two-alternative preference: Wilson score interval and exact binomial test.
//!
//! # Conventions
//! Proportions in [0, 1]; the null hypothesis of [`binomial_two_sided_p`] is no preference
//! (p = 0.5).

/// z of a two-sided 95 % normal interval: Φ⁻¹(0.975).
pub const Z_95: f64 = 1.959_963_984_540_054;

/// Wilson score interval of `k` successes in `n` trials (Wilson 1927); `(0, 1)` when `n = 0`.
pub fn wilson_interval(k: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n = n as f64;
    let p = k as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// ln C(n, i) for i = 0..=n.
fn ln_binomial_coefficients(n: u64) -> Vec<f64> {
    let mut out = Vec::with_capacity(n as usize + 1);
    let mut c = 0.0f64;
    out.push(c);
    for i in 1..=n {
        c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        out.push(c);
    }
    out
}

/// Two-sided exact binomial test of `k` of `n` against p = 0.5: the probability of an outcome
/// at least as far from n/2 as `k` (for p = 0.5 the "as likely or less" and "doubled tail"
/// definitions agree). 1 when `n = 0`.
pub fn binomial_two_sided_p(k: u64, n: u64) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let k = k.min(n);
    let lo = k.min(n - k);
    let ln_half_n = n as f64 * 0.5f64.ln();
    let lc = ln_binomial_coefficients(n);
    let tail: f64 = (0..=lo).map(|i| (lc[i as usize] + ln_half_n).exp()).sum();
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_published_values() {
        // Newcombe (1998), Table I, method 3 (Wilson): 81/263 → 0.2553–0.3662; 15/148 →
        // 0.0624–0.1605; 0/20 → 0–0.1611; 1/29 → 0.0061–0.1718.
        let cases = [
            (81, 263, 0.2553, 0.3662),
            (15, 148, 0.0624, 0.1605),
            (0, 20, 0.0, 0.1611),
            (1, 29, 0.0061, 0.1718),
        ];
        for (k, n, lo, hi) in cases {
            let (a, b) = wilson_interval(k, n, Z_95);
            assert!(
                (a - lo).abs() < 6e-5 && (b - hi).abs() < 6e-5,
                "{k}/{n}: {a} {b}"
            );
        }
        assert_eq!(wilson_interval(0, 0, Z_95), (0.0, 1.0));
    }

    #[test]
    fn binomial_p_values() {
        // Exact: 2 · P(X ≤ 2 | n = 10) = 2 · 56/1024 = 0.109375; 2 · P(X ≤ 0 | 5) = 0.0625.
        assert!((binomial_two_sided_p(8, 10) - 0.109_375).abs() < 1e-12);
        assert!((binomial_two_sided_p(2, 10) - 0.109_375).abs() < 1e-12);
        assert!((binomial_two_sided_p(0, 5) - 0.0625).abs() < 1e-12);
        assert_eq!(binomial_two_sided_p(5, 10), 1.0);
        assert_eq!(binomial_two_sided_p(0, 0), 1.0);
        // 60 of 100: 0.056887933… (R: binom.test(60, 100)$p.value).
        assert!((binomial_two_sided_p(60, 100) - 0.056_887_933_640_258_2).abs() < 1e-9);
    }
}
