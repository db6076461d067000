//! Small statistics: the chi-square survival function and a 2x2 covariance.

/// ln Gamma(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error ~1e-15).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// Regularised upper incomplete gamma Q(a, x) (series below a + 1,
/// continued fraction above; Numerical Recipes' gser / gcf).
fn gamma_q(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut sum = 1.0 / a;
        let mut del = sum;
        for _ in 0..1000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if del.abs() < sum.abs() * 1e-15 {
                break;
            }
        }
        1.0 - sum * (-x + a * x.ln() - gln).exp()
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-15 {
                break;
            }
        }
        (-x + a * x.ln() - gln).exp() * h
    }
}

/// P(X > x) for X chi-square with `dof` degrees of freedom.
pub fn chi2_sf(x: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 1.0;
    }
    gamma_q(0.5 * dof as f64, 0.5 * x).clamp(0.0, 1.0)
}

/// P(T > t) for T = d' C^-1 d of a 2-vector whose covariance C is estimated
/// with `nu` degrees of freedom: T/2 ~ F(2, nu), whose tail is
/// (1 + t / nu)^(-nu / 2); nu = inf gives the chi-square(2) tail e^{-t/2}.
pub fn t2_sf(t: f64, nu: f64) -> f64 {
    if !nu.is_finite() {
        return (-0.5 * t).exp();
    }
    (1.0 + t.max(0.0) / nu).powf(-0.5 * nu)
}

/// A symmetric 2x2 matrix [[xx, xy], [xy, yy]].
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize)]
pub struct Cov2 {
    /// Entry `[0][0]` (for a complex coefficient: the real part's variance).
    pub xx: f64,
    /// Entries `[0][1]` = `[1][0]` (the real and imaginary parts' covariance).
    pub xy: f64,
    /// Entry `[1][1]` (the imaginary part's variance).
    pub yy: f64,
}

impl Cov2 {
    /// s I.
    pub fn iso(s: f64) -> Self {
        Cov2 {
            xx: s,
            xy: 0.0,
            yy: s,
        }
    }

    /// Sample covariance (divisor n - 1) of points.
    pub fn sample(p: &[(f64, f64)]) -> Self {
        let n = p.len() as f64;
        if p.len() < 2 {
            return Cov2::default();
        }
        let (mx, my) = p
            .iter()
            .fold((0.0, 0.0), |(a, b), q| (a + q.0 / n, b + q.1 / n));
        let mut c = Cov2::default();
        for q in p {
            let (dx, dy) = (q.0 - mx, q.1 - my);
            c.xx += dx * dx / (n - 1.0);
            c.xy += dx * dy / (n - 1.0);
            c.yy += dy * dy / (n - 1.0);
        }
        c
    }

    /// R C R' for the rotation by `angle` rad.
    pub fn rotated(&self, angle: f64) -> Self {
        let (s, c) = angle.sin_cos();
        // R = [[c, -s], [s, c]]
        let a = [[c, -s], [s, c]];
        let m = [[self.xx, self.xy], [self.xy, self.yy]];
        let mut r = [[0.0; 2]; 2];
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    for l in 0..2 {
                        r[i][j] += a[i][k] * m[k][l] * a[j][l];
                    }
                }
            }
        }
        Cov2 {
            xx: r[0][0],
            xy: 0.5 * (r[0][1] + r[1][0]),
            yy: r[1][1],
        }
    }

    /// s C + t D.
    pub fn combine(&self, s: f64, other: &Cov2, t: f64) -> Self {
        Cov2 {
            xx: s * self.xx + t * other.xx,
            xy: s * self.xy + t * other.xy,
            yy: s * self.yy + t * other.yy,
        }
    }

    /// The whitening W with W' W = C^-1 (Cholesky of the inverse), as rows;
    /// a singular matrix is regularised by a tiny floor.
    pub fn whitener(&self) -> [[f64; 2]; 2] {
        let floor = 1e-30 + 1e-12 * (self.xx + self.yy);
        let (xx, yy, xy) = (self.xx.max(floor), self.yy.max(floor), self.xy);
        // C = L L', L = [[l11, 0], [l21, l22]]; W = L^-1.
        let l11 = xx.sqrt();
        let l21 = xy / l11;
        let l22 = (yy - l21 * l21).max(floor).sqrt();
        [[1.0 / l11, 0.0], [-l21 / (l11 * l22), 1.0 / l22]]
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;

    #[test]
    fn chi2_tail_matches_known_values() {
        // chi-square(2): e^{-x/2}; chi-square(1) at 3.841: 0.05; (10) at 18.307: 0.05.
        assert!((chi2_sf(4.0, 2) - (-2.0f64).exp()).abs() < 1e-12);
        assert!((chi2_sf(3.841_458_820_694_124, 1) - 0.05).abs() < 1e-9);
        assert!((chi2_sf(18.307_038_053_275_146, 10) - 0.05).abs() < 1e-9);
        assert!((chi2_sf(40.0, 40) - 0.470_1).abs() < 1e-3);
    }

    #[test]
    fn whitener_inverts_the_covariance() {
        let c = Cov2 {
            xx: 2.0,
            xy: 0.7,
            yy: 1.0,
        };
        let w = c.whitener();
        // (W' W) C = I
        let wtw = [
            [
                w[0][0] * w[0][0] + w[1][0] * w[1][0],
                w[0][0] * w[0][1] + w[1][0] * w[1][1],
            ],
            [
                w[0][1] * w[0][0] + w[1][1] * w[1][0],
                w[0][1] * w[0][1] + w[1][1] * w[1][1],
            ],
        ];
        let m = [[c.xx, c.xy], [c.xy, c.yy]];
        for i in 0..2 {
            for j in 0..2 {
                let v: f64 = (0..2).map(|k| wtw[i][k] * m[k][j]).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
