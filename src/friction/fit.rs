//! Levenberg-Marquardt least squares with standard errors and a stop reason.
//!
//! Minimises RSS(p) = sum_i (y_i - f_i(p))^2 with Marquardt's scaling
//! (the damping term is lambda * diag(J^T J)). The Jacobian is taken by
//! central differences with steps relative to a per-parameter `scale`, so the
//! model may be any piecewise-smooth function (the decay models have kinks at
//! the release and the stop). Standard errors come from the covariance
//! s^2 (J^T J)^-1 at the minimum with s^2 = RSS / (n - p), the usual
//! asymptotic estimate for independent Gaussian errors.

use nalgebra::{DMatrix, DVector};

/// Why the minimiser stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StopReason {
    /// The relative decrease of the RSS fell below `cost_tol`.
    CostTolerance,
    /// The scaled step fell below `step_tol`.
    StepTolerance,
    /// The residual is zero to rounding.
    ExactFit,
    /// The Gauss-Newton step would lower the RSS by less than `cost_tol` of it:
    /// the gradient vanishes to the precision of the data.
    GradientTolerance,
    /// No step decreased the RSS even with very strong damping.
    NoImprovement,
    /// `max_iterations` reached.
    MaxIterations,
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StopReason::CostTolerance => "cost-tolerance",
            StopReason::StepTolerance => "step-tolerance",
            StopReason::ExactFit => "exact-fit",
            StopReason::GradientTolerance => "gradient-tolerance",
            StopReason::NoImprovement => "no-improvement",
            StopReason::MaxIterations => "max-iterations",
        })
    }
}

/// Options of [`levenberg_marquardt`].
#[derive(Debug, Clone)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the RSS by less than this fraction.
    pub cost_tol: f64,
    /// Stop when every |step_j| / scale_j is below this.
    pub step_tol: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        LmOptions {
            max_iterations: 200,
            cost_tol: 1e-10,
            step_tol: 1e-11,
        }
    }
}

/// Result of a least-squares fit.
#[derive(Debug, Clone)]
pub struct LmResult {
    /// Best parameters.
    pub params: Vec<f64>,
    /// Standard errors (NaN where the normal matrix is singular).
    pub stderr: Vec<f64>,
    /// Residual sum of squares at `params`.
    pub rss: f64,
    /// Accepted steps.
    pub iterations: usize,
    /// Why it stopped.
    pub reason: StopReason,
}

/// Minimises the squared residuals of `model` against `y`.
///
/// `model(p, out)` writes f(p) for every sample into `out` and returns false
/// when `p` is outside the model's domain (such steps are rejected).
/// `scale[j]` is a typical size of parameter j (sets difference steps and the
/// step tolerance). Returns `None` when `p0` itself is outside the domain.
pub fn levenberg_marquardt<F>(
    model: F,
    y: &[f64],
    p0: &[f64],
    scale: &[f64],
    opts: &LmOptions,
) -> Option<LmResult>
where
    F: Fn(&[f64], &mut [f64]) -> bool,
{
    let n = y.len();
    let np = p0.len();
    let mut p = p0.to_vec();
    let mut f = vec![0.0; n];
    if !model(&p, &mut f) {
        return None;
    }
    let rss_of = |f: &[f64]| y.iter().zip(f).map(|(a, b)| (a - b) * (a - b)).sum::<f64>();
    let mut rss = rss_of(&f);
    let y_scale = y.iter().map(|v| v * v).sum::<f64>().max(1e-300);
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut reason = StopReason::MaxIterations;
    let mut jac = DMatrix::<f64>::zeros(n, np);
    let mut work = vec![0.0; n];
    let mut work2 = vec![0.0; n];
    let mut need_jac = true;
    let mut ata = DMatrix::<f64>::zeros(np, np);
    let mut atr = DVector::<f64>::zeros(np);
    for _ in 0..opts.max_iterations {
        if rss <= 1e-28 * y_scale {
            reason = StopReason::ExactFit;
            break;
        }
        if need_jac {
            if !jacobian(&model, &p, scale, &mut jac, &mut work, &mut work2) {
                reason = StopReason::NoImprovement;
                break;
            }
            ata = jac.transpose() * &jac;
            let r = DVector::from_iterator(n, y.iter().zip(&f).map(|(a, b)| a - b));
            atr = jac.transpose() * r;
            need_jac = false;
            // Predicted decrease of a full Gauss-Newton step.
            if let Some(c) = ata.clone().cholesky() {
                let predicted = atr.dot(&c.solve(&atr));
                if predicted <= opts.cost_tol * rss {
                    reason = StopReason::GradientTolerance;
                    break;
                }
            }
        }
        let mut improved = false;
        while lambda < 1e16 {
            let mut a = ata.clone();
            for j in 0..np {
                let d = ata[(j, j)].max(1e-30);
                a[(j, j)] += lambda * d;
            }
            let Some(step) = a.cholesky().map(|c| c.solve(&atr)) else {
                lambda *= 10.0;
                continue;
            };
            let trial: Vec<f64> = p.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            if model(&trial, &mut work) {
                let rss_t = rss_of(&work);
                if rss_t < rss {
                    let rel = (rss - rss_t) / rss;
                    let small_step = step
                        .iter()
                        .zip(scale)
                        .all(|(s, sc)| (s / sc).abs() < opts.step_tol);
                    p = trial;
                    std::mem::swap(&mut f, &mut work);
                    rss = rss_t;
                    lambda = (lambda / 5.0).max(1e-12);
                    iterations += 1;
                    improved = true;
                    need_jac = true;
                    if rel < opts.cost_tol {
                        reason = StopReason::CostTolerance;
                    } else if small_step {
                        reason = StopReason::StepTolerance;
                    }
                    break;
                }
            }
            lambda *= 4.0;
        }
        if !improved {
            reason = StopReason::NoImprovement;
            break;
        }
        if reason != StopReason::MaxIterations {
            break;
        }
    }
    // Covariance at the minimum, with columns scaled for conditioning.
    let mut stderr = vec![f64::NAN; np];
    if jacobian(&model, &p, scale, &mut jac, &mut work, &mut work2) && n > np {
        let s2 = rss / (n - np) as f64;
        let mut js = jac.clone();
        for (j, &sc) in scale.iter().enumerate() {
            js.column_mut(j).scale_mut(sc);
        }
        if let Some(inv) = (js.transpose() * &js).try_inverse() {
            for j in 0..np {
                let v = inv[(j, j)] * s2;
                if v >= 0.0 {
                    stderr[j] = v.sqrt() * scale[j];
                }
            }
        }
    }
    Some(LmResult {
        params: p,
        stderr,
        rss,
        iterations,
        reason,
    })
}

/// Central-difference Jacobian of the model at `p`.
fn jacobian<F>(
    model: &F,
    p: &[f64],
    scale: &[f64],
    jac: &mut DMatrix<f64>,
    a: &mut [f64],
    b: &mut [f64],
) -> bool
where
    F: Fn(&[f64], &mut [f64]) -> bool,
{
    let mut q = p.to_vec();
    for j in 0..p.len() {
        let h = 1e-6 * scale[j].abs().max(1e-6 * p[j].abs()).max(1e-300);
        q[j] = p[j] + h;
        let ok1 = model(&q, a);
        q[j] = p[j] - h;
        let ok2 = model(&q, b);
        q[j] = p[j];
        match (ok1, ok2) {
            (true, true) => {
                for i in 0..a.len() {
                    jac[(i, j)] = (a[i] - b[i]) / (2.0 * h);
                }
            }
            // One-sided at the edge of the domain.
            (true, false) | (false, true) => {
                let mut c = vec![0.0; a.len()];
                if !model(p, &mut c) {
                    return false;
                }
                let (side, sign) = if ok1 { (&*a, 1.0) } else { (&*b, -1.0) };
                for i in 0..a.len() {
                    jac[(i, j)] = sign * (side[i] - c[i]) / h;
                }
            }
            (false, false) => return false,
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn fits_an_exponential_with_honest_errors() {
        // y = a exp(-b t) + noise; compare with the truth and the linearised error.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let noise = Normal::new(0.0, 0.01).unwrap();
        let mut inside = 0;
        let trials = 200;
        for _ in 0..trials {
            let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.02).collect();
            let y: Vec<f64> = t
                .iter()
                .map(|t| 2.0 * (-0.7 * t).exp() + noise.sample(&mut rng))
                .collect();
            let model = |p: &[f64], out: &mut [f64]| {
                for (o, t) in out.iter_mut().zip(&t) {
                    *o = p[0] * (-p[1] * t).exp();
                }
                true
            };
            let r = levenberg_marquardt(model, &y, &[1.0, 1.0], &[1.0, 1.0], &LmOptions::default())
                .unwrap();
            assert!(
                matches!(
                    r.reason,
                    StopReason::CostTolerance
                        | StopReason::StepTolerance
                        | StopReason::GradientTolerance
                ),
                "{:?}",
                r.reason
            );
            assert!((r.params[1] - 0.7).abs() < 6.0 * r.stderr[1]);
            if (r.params[1] - 0.7).abs() < 2.0 * r.stderr[1] {
                inside += 1;
            }
        }
        let frac = inside as f64 / trials as f64;
        assert!((0.90..=0.99).contains(&frac), "2-sigma coverage {frac}");
    }
}
