//! Fits of a sweep: the residual modulus G′_res(P̂) as the small-amplitude
//! plateau, G′_res = G′_1 + a P̂^{1/2} by least squares with standard errors,
//! the scaling exponent β of the collapse of G(γ0)/G′_res against γ0/P̂^β
//! with a bootstrap uncertainty, the bending point of G′ and the peak of G″.

use serde::Serialize;

use super::rng::Rng;

/// One curve of a modulus against γ0 at fixed P̂ (sorted by γ0).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Curve {
    /// P̂.
    pub pressure: f64,
    /// (γ0, modulus) pairs, γ0 ascending.
    pub points: Vec<(f64, f64)>,
}

/// y = c0 + c1 x by least squares, with standard errors.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LinearFit {
    /// Intercept.
    pub intercept: f64,
    /// Its standard error.
    pub intercept_error: f64,
    /// Slope.
    pub slope: f64,
    /// Its standard error.
    pub slope_error: f64,
}

/// Ordinary least squares of y on x; errors from the residual variance
/// (NaN with fewer than three points).
pub fn linear_fit(xs: &[f64], ys: &[f64]) -> Option<LinearFit> {
    let n = xs.len();
    if n < 2 || ys.len() != n {
        return None;
    }
    let nf = n as f64;
    let mx = xs.iter().sum::<f64>() / nf;
    let my = ys.iter().sum::<f64>() / nf;
    let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
    if sxx <= 0.0 {
        return None;
    }
    let sxy: f64 = xs.iter().zip(ys).map(|(x, y)| (x - mx) * (y - my)).sum();
    let slope = sxy / sxx;
    let intercept = my - slope * mx;
    let (se_slope, se_int) = if n > 2 {
        let rss: f64 = xs
            .iter()
            .zip(ys)
            .map(|(x, y)| (y - intercept - slope * x).powi(2))
            .sum();
        let s2 = rss / (nf - 2.0);
        ((s2 / sxx).sqrt(), (s2 * (1.0 / nf + mx * mx / sxx)).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    Some(LinearFit {
        intercept,
        intercept_error: se_int,
        slope,
        slope_error: se_slope,
    })
}

/// G′_res = G′_1 + a P̂^{1/2}: intercept G′_1, slope a.
pub fn residual_modulus_fit(pressures: &[f64], g_res: &[f64]) -> Option<LinearFit> {
    let xs: Vec<f64> = pressures.iter().map(|p| p.sqrt()).collect();
    linear_fit(&xs, g_res)
}

/// The plateau: the mean modulus over points with γ0/P̂ at most
/// `max_ratio`, or the smallest-γ0 point if none is that small.
pub fn plateau(curve: &Curve, max_ratio: f64) -> f64 {
    let small: Vec<f64> = curve
        .points
        .iter()
        .filter(|(g, _)| g / curve.pressure <= max_ratio)
        .map(|&(_, y)| y)
        .collect();
    if small.is_empty() {
        curve.points.first().map_or(f64::NAN, |p| p.1)
    } else {
        small.iter().sum::<f64>() / small.len() as f64
    }
}

/// log y at log x by linear interpolation in log–log, if x is in range.
fn interp_log(points: &[(f64, f64)], x: f64) -> Option<f64> {
    let lx = x.ln();
    points.windows(2).find_map(|w| {
        let (x0, y0) = (w[0].0.ln(), w[0].1.ln());
        let (x1, y1) = (w[1].0.ln(), w[1].1.ln());
        (lx >= x0 && lx <= x1 && x1 > x0).then(|| y0 + (y1 - y0) * (lx - x0) / (x1 - x0))
    })
}

/// Collapse quality of normalised curves against x = γ0/P̂^β: the mean
/// squared difference of log y between every point of one curve and every
/// other curve interpolated (log–log) at the same x, over the overlaps
/// (lower is better; NaN when no two curves overlap).
pub fn collapse_residual(curves: &[Curve], beta: f64) -> f64 {
    let scaled: Vec<Vec<(f64, f64)>> = curves
        .iter()
        .map(|c| {
            let s = c.pressure.powf(beta);
            c.points
                .iter()
                .filter(|(_, y)| *y > 0.0)
                .map(|&(g, y)| (g / s, y))
                .collect()
        })
        .collect();
    let (mut sum, mut count) = (0.0, 0usize);
    for (a, ca) in scaled.iter().enumerate() {
        for (b, cb) in scaled.iter().enumerate() {
            if a == b {
                continue;
            }
            for &(x, y) in ca {
                if let Some(ly) = interp_log(cb, x) {
                    sum += (y.ln() - ly).powi(2);
                    count += 1;
                }
            }
        }
    }
    if count == 0 {
        f64::NAN
    } else {
        sum / count as f64
    }
}

/// β minimising [`collapse_residual`] over [lo, hi]: a grid of 201 values,
/// then golden-section refinement around the best.
pub fn best_collapse(curves: &[Curve], lo: f64, hi: f64) -> Option<f64> {
    let f = |b: f64| {
        let r = collapse_residual(curves, b);
        if r.is_nan() { f64::INFINITY } else { r }
    };
    let n = 200;
    let step = (hi - lo) / n as f64;
    let (mut best, mut best_v) = (lo, f64::INFINITY);
    for k in 0..=n {
        let b = lo + step * k as f64;
        let v = f(b);
        if v < best_v {
            best = b;
            best_v = v;
        }
    }
    if !best_v.is_finite() {
        return None;
    }
    let (mut a, mut c) = ((best - step).max(lo), (best + step).min(hi));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let x1 = c - g * (c - a);
        let x2 = a + g * (c - a);
        if f(x1) <= f(x2) {
            c = x2;
        } else {
            a = x1;
        }
    }
    Some(0.5 * (a + c))
}

/// β and its bootstrap standard error: `resamples` times, every curve's
/// points are drawn with replacement (seeded, so reproducible).
pub fn collapse_with_bootstrap(
    curves: &[Curve],
    lo: f64,
    hi: f64,
    resamples: usize,
    seed: u64,
) -> Option<(f64, f64)> {
    let beta = best_collapse(curves, lo, hi)?;
    let mut rng = Rng::seed_from_u64(seed);
    let mut betas = Vec::with_capacity(resamples);
    for _ in 0..resamples {
        let sample: Vec<Curve> = curves
            .iter()
            .map(|c| {
                let n = c.points.len() as u64;
                let mut pts: Vec<(f64, f64)> =
                    (0..n).map(|_| c.points[rng.below(n) as usize]).collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                pts.dedup_by(|a, b| a.0 == b.0);
                Curve {
                    pressure: c.pressure,
                    points: pts,
                }
            })
            .collect();
        if let Some(b) = best_collapse(&sample, lo, hi) {
            betas.push(b);
        }
    }
    let (_, spread) = super::moduli::mean_and_spread(&betas);
    Some((beta, spread))
}

/// γ0/P̂ at which y (normalised to its plateau) first falls to `level`,
/// interpolated in log–log.
pub fn crossing(curve: &Curve, level: f64) -> Option<f64> {
    curve.points.windows(2).find_map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        (y0 >= level && y1 < level && y0 > 0.0 && y1 > 0.0).then(|| {
            let t = (level.ln() - y0.ln()) / (y1.ln() - y0.ln());
            (x0.ln() + t * (x1.ln() - x0.ln())).exp() / curve.pressure
        })
    })
}

/// γ0/P̂ of the maximum of y, refined by a parabola through the three
/// points around it in log γ0; `None` when the largest value is at either
/// end (the peak, if any, lies outside the measured amplitudes).
pub fn peak(curve: &Curve) -> Option<f64> {
    let p = &curve.points;
    let k = (0..p.len()).max_by(|&a, &b| p[a].1.total_cmp(&p[b].1))?;
    if k == 0 || k + 1 == p.len() {
        return None;
    }
    let (x0, x1, x2) = (p[k - 1].0.ln(), p[k].0.ln(), p[k + 1].0.ln());
    let (y0, y1, y2) = (p[k - 1].1, p[k].1, p[k + 1].1);
    let denom = (x0 - x1) * (x0 - x2) * (x1 - x2);
    let a = (x2 * (y1 - y0) + x1 * (y0 - y2) + x0 * (y2 - y1)) / denom;
    let b = (x2 * x2 * (y0 - y1) + x1 * x1 * (y2 - y0) + x0 * x0 * (y1 - y2)) / denom;
    let x = if a < 0.0 {
        (-b / (2.0 * a)).clamp(x0, x2)
    } else {
        x1
    };
    Some(x.exp() / curve.pressure)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn synthetic(beta: f64, noise: f64, seed: u64) -> Vec<Curve> {
        // y = 1/(1 + (γ0/P^β / x*)^2): a master curve, sampled per pressure.
        let mut rng = Rng::seed_from_u64(seed);
        [1e-4, 3e-4, 1e-3, 3e-3]
            .iter()
            .map(|&p: &f64| {
                let points = (0..14)
                    .map(|k| {
                        let g = 1e-6 * 10f64.powf(k as f64 * 0.4);
                        let x = g / p.powf(beta) / 0.05;
                        let y = 1.0 / (1.0 + x * x) * (1.0 + noise * (rng.uniform() - 0.5));
                        (g, y)
                    })
                    .collect();
                Curve {
                    pressure: p,
                    points,
                }
            })
            .collect()
    }

    #[test]
    fn linear_fit_recovers_a_line_and_its_errors_vanish_without_noise() {
        let xs = [0.0, 1.0, 2.0, 3.0];
        let ys = [1.0, 3.0, 5.0, 7.0];
        let f = linear_fit(&xs, &ys).unwrap();
        assert!((f.slope - 2.0).abs() < 1e-14 && (f.intercept - 1.0).abs() < 1e-14);
        assert!(f.slope_error < 1e-12);
    }

    #[test]
    fn residual_modulus_fit_recovers_g1_and_a_within_their_errors() {
        let ps = [2e-5, 1e-4, 5e-4, 1e-3, 3e-3, 6e-3];
        let mut rng = Rng::seed_from_u64(4);
        let (g1, a) = (0.012, 2.3);
        let g: Vec<f64> = ps
            .iter()
            .map(|p: &f64| g1 + a * p.sqrt() + 2e-3 * (rng.uniform() - 0.5))
            .collect();
        let f = residual_modulus_fit(&ps, &g).unwrap();
        assert!((f.intercept - g1).abs() < 3.0 * f.intercept_error, "{f:?}");
        assert!((f.slope - a).abs() < 3.0 * f.slope_error, "{f:?}");
        assert!(f.slope_error > 0.0);
    }

    #[test]
    fn collapse_recovers_a_known_beta_within_its_bootstrap_error() {
        for beta in [0.5, 1.0] {
            let curves = synthetic(beta, 0.05, 7);
            let (b, err) = collapse_with_bootstrap(&curves, 0.0, 2.0, 40, 1).unwrap();
            assert!(err > 0.0 && err < 0.1, "bootstrap error {err}");
            assert!(
                (b - beta).abs() < 3.0 * err + 0.01,
                "β = {b} ± {err}, true {beta}"
            );
        }
        // Without noise the collapse is sharp.
        let b = best_collapse(&synthetic(0.7, 0.0, 1), 0.0, 2.0).unwrap();
        assert!((b - 0.7).abs() < 1e-3, "{b}");
    }

    #[test]
    fn plateau_crossing_and_peak() {
        let c = Curve {
            pressure: 1e-3,
            points: vec![(1e-5, 1.0), (1e-4, 0.98), (1e-3, 0.7), (1e-2, 0.2)],
        };
        assert!((plateau(&c, 0.1) - 0.99).abs() < 1e-12);
        let x = crossing(&c, 0.5).unwrap();
        assert!(x > 1.0 && x < 10.0, "{x}");
        let h = Curve {
            pressure: 1e-3,
            points: vec![(1e-4, 0.1), (1e-3, 0.4), (1e-2, 0.1)],
        };
        assert!(
            (peak(&h).unwrap() - 1.0).abs() < 1e-9,
            "symmetric peak at γ0 = P"
        );
        let rising = Curve {
            pressure: 1.0,
            points: vec![(0.1, 1.0), (1.0, 2.0), (10.0, 3.0)],
        };
        assert_eq!(peak(&rising), None, "the maximum at an end is no peak");
    }
}
