//! Wind at the vehicle: a mean vector, discrete gusts and Dryden turbulence.
//!
//! Turbulence follows the Dryden form of MIL-F-8785C (also in MIL-HDBK-1797) at low
//! altitude (below 1000 ft), with h the altitude and W₂₀ the wind speed at 20 ft (6 m):
//! - length scales `L_w = h`, `L_u = L_v = h / (0.177 + 0.000823 h)^1.2` (ft);
//! - intensities `σ_w = 0.1 W₂₀`, `σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4`;
//! - W₂₀ of 15, 30 and 45 knots for light, moderate and severe turbulence;
//! - spectra over spatial frequency Ω: `Φ_u = σ_u² (2L_u/π) / (1 + (L_u Ω)²)` and
//!   `Φ_{v,w} = σ² (L/π) (1 + 3(LΩ)²) / (1 + (LΩ)²)²`, whose correlations are
//!   `σ² e^{−ξ/L}` and `σ² (1 − ξ/2L) e^{−ξ/L}` at separation ξ.
//!
//! The field is carried past the vehicle at speed V (Taylor's frozen turbulence), so in
//! time `ξ = Vτ` with V the mean wind speed, at least [`MIN_ADVECTION_MPS`]. The
//! altitude is fixed per flight and clamped to the model's range, 10–1000 ft.
//!
//! Each component is a shaping filter driven by white noise and discretised exactly at
//! the physics step: the sampled process has the Dryden correlation at every lag, and
//! the filters start in their stationary distribution. u is the first-order
//! Gauss–Markov process; v and w are `σ√a (√3 z₁ + a(1 − √3) z₂)` with
//! `ż₁ = −a z₁ + ξ(t)`, `ż₂ = −a z₂ + z₁`, `a = V/L`, which has transfer function
//! `∝ (1 + √3 s/a)/(1 + s/a)²`, the Dryden form. u lies along the mean wind's horizontal
//! direction (world x when there is none), v across it to the left, w up.
//!
//! Deterministic: the noise is a ChaCha8 stream of its own, seeded by the spec's seed,
//! turned into normal deviates by the ziggurat method ([`super::Ziggurat`]), five a
//! physics step.

use super::Ziggurat as Normals;
use crate::math::Vec3;

/// Slowest speed at which the turbulence field is carried past the vehicle (m/s): the
/// correlation time is L/V, unbounded in still air.
pub const MIN_ADVECTION_MPS: f64 = 1.0;

const FT: f64 = 0.3048;
const KNOT: f64 = 0.514444;

/// How strong the turbulence is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Turbulence {
    /// Still air around the mean wind and gusts.
    None,
    /// W₂₀ = 15 knots (7.7 m/s).
    Light,
    /// W₂₀ = 30 knots (15.4 m/s).
    Moderate,
    /// W₂₀ = 45 knots (23.2 m/s).
    Severe,
    /// A given wind speed at 20 ft (6 m), W₂₀ (m/s).
    Wind20(f64),
    /// Given intensities σ_u, σ_v, σ_w (m/s).
    Sigma(Vec3),
}

/// A discrete gust in the world frame: it rises as a half cosine over `rise_s`, holds
/// for `hold_s` and falls the same way (`hold_s = 0` is the classic 1 − cos gust of
/// length 2·`rise_s`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gust {
    /// Start time (s).
    pub start_s: f64,
    /// Peak wind added (m/s, world frame).
    pub amplitude: Vec3,
    /// Rise (and fall) time (s), > 0.
    pub rise_s: f64,
    /// Time at the peak (s), >= 0.
    pub hold_s: f64,
}

impl Gust {
    /// The gust's wind at time `t` (m/s).
    pub fn at(&self, t: f64) -> Vec3 {
        let x = t - self.start_s;
        let (r, h) = (self.rise_s, self.hold_s);
        let f = if x.is_nan() || x <= 0.0 || x >= 2.0 * r + h {
            0.0
        } else if x < r {
            0.5 * (1.0 - (std::f64::consts::PI * x / r).cos())
        } else if x <= r + h {
            1.0
        } else {
            0.5 * (1.0 + (std::f64::consts::PI * (x - r - h) / r).cos())
        };
        self.amplitude * f
    }
}

/// Everything that sets the wind of one flight.
#[derive(Clone, Debug, PartialEq)]
pub struct WindSpec {
    /// Mean wind (m/s, world frame). Default zero.
    pub mean: Vec3,
    /// Discrete gusts. Default none.
    pub gusts: Vec<Gust>,
    /// Turbulence intensity. Default none.
    pub turbulence: Turbulence,
    /// Altitude the Dryden scales and intensities are taken at (m). Default 1; the
    /// model clamps it to 10–1000 ft (3.05–305 m).
    pub altitude_m: f64,
    /// Length scales L_u, L_v, L_w (m) instead of the altitude's. Default none.
    pub length_scales_m: Option<Vec3>,
    /// Seed of the turbulence's random stream. Default 0.
    pub seed: u64,
}

impl Default for WindSpec {
    fn default() -> Self {
        WindSpec {
            mean: Vec3::zeros(),
            gusts: Vec::new(),
            turbulence: Turbulence::None,
            altitude_m: 1.0,
            length_scales_m: None,
            seed: 0,
        }
    }
}

/// Dryden intensities σ (u, v, w) (m/s) and length scales L (u, v, w) (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dryden {
    /// σ_u, σ_v, σ_w (m/s).
    pub sigma: Vec3,
    /// L_u, L_v, L_w (m).
    pub length: Vec3,
}

/// The low-altitude Dryden scales and intensities at `altitude_m` for a wind of
/// `w20_mps` at 20 ft (MIL-F-8785C).
pub fn dryden_low_altitude(altitude_m: f64, w20_mps: f64) -> Dryden {
    let h = (altitude_m / FT).clamp(10.0, 1000.0);
    let k = 0.177 + 0.000823 * h;
    let l_uv = h / k.powf(1.2) * FT;
    let sigma_w = 0.1 * w20_mps;
    let sigma_uv = sigma_w / k.powf(0.4);
    Dryden {
        sigma: Vec3::new(sigma_uv, sigma_uv, sigma_w),
        length: Vec3::new(l_uv, l_uv, h * FT),
    }
}

impl WindSpec {
    /// The turbulence's intensities and length scales; `None` without turbulence.
    pub fn dryden(&self) -> Option<Dryden> {
        let w20 = match self.turbulence {
            Turbulence::None => return None,
            Turbulence::Light => 15.0 * KNOT,
            Turbulence::Moderate => 30.0 * KNOT,
            Turbulence::Severe => 45.0 * KNOT,
            Turbulence::Wind20(w) => w,
            Turbulence::Sigma(_) => 0.0,
        };
        let mut d = dryden_low_altitude(self.altitude_m, w20);
        if let Turbulence::Sigma(s) = self.turbulence {
            d.sigma = s;
        }
        if let Some(l) = self.length_scales_m {
            d.length = l;
        }
        if d.sigma.iter().all(|s| *s == 0.0) {
            return None;
        }
        Some(d)
    }

    /// Speed the turbulence is carried past the vehicle (m/s).
    pub fn advection_speed(&self) -> f64 {
        self.mean.norm().max(MIN_ADVECTION_MPS)
    }

    /// Check the spec is physically meaningful. Returns the offending field name.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        if !finite(&self.mean) {
            return Err(("sim.wind.mean", "must be finite".to_string()));
        }
        match self.turbulence {
            Turbulence::Wind20(w) if !(w.is_finite() && w >= 0.0) => {
                return Err((
                    "sim.wind.turbulence",
                    format!("wind speed at 20 ft must be a finite number >= 0, got {w}"),
                ));
            }
            Turbulence::Sigma(s) if !s.iter().all(|x| x.is_finite() && *x >= 0.0) => {
                return Err((
                    "sim.wind.turbulence",
                    "intensities must be finite numbers >= 0".to_string(),
                ));
            }
            _ => {}
        }
        if !(self.altitude_m.is_finite() && self.altitude_m >= 0.0) {
            return Err((
                "sim.wind.altitude_m",
                format!("must be a finite number >= 0, got {}", self.altitude_m),
            ));
        }
        if let Some(l) = self.length_scales_m
            && !l.iter().all(|x| x.is_finite() && *x > 0.0)
        {
            return Err((
                "sim.wind.length_scales_m",
                "must be finite numbers > 0".to_string(),
            ));
        }
        for g in &self.gusts {
            if !(finite(&g.amplitude)
                && g.start_s.is_finite()
                && g.rise_s.is_finite()
                && g.rise_s > 0.0
                && g.hold_s.is_finite()
                && g.hold_s >= 0.0)
            {
                return Err((
                    "sim.wind.gusts",
                    "a gust needs a finite start, amplitude, rise > 0 and hold >= 0".to_string(),
                ));
            }
        }
        Ok(())
    }
}

/// `1 − e^{−x} Σ_{k<n} x^k/k!` for x ≥ 0 without cancellation (the regularised lower
/// incomplete gamma function P(n, x)).
fn gamma_p(n: u32, x: f64) -> f64 {
    if x > 1.0 {
        let mut term = 1.0;
        let mut sum = 1.0;
        for k in 1..n {
            term *= x / k as f64;
            sum += term;
        }
        return 1.0 - (-x).exp() * sum;
    }
    // e^{−x} Σ_{k≥n} x^k/k!: positive terms, 30 of them are exact to double precision
    let mut term = 1.0;
    for k in 1..=n {
        term *= x / k as f64;
    }
    let mut sum = 0.0;
    for k in (n + 1)..(n + 31) {
        sum += term;
        term *= x / k as f64;
    }
    (-x).exp() * sum
}

/// One exactly discretised first-order Dryden (u) filter, unit intensity.
#[derive(Clone, Copy, Debug)]
struct FirstOrder {
    phi: f64,
    gain: f64,
    y: f64,
}

/// One exactly discretised second-order Dryden (v, w) filter, unit intensity.
#[derive(Clone, Copy, Debug)]
struct SecondOrder {
    /// e^{−ah} and h e^{−ah}: Φ = e^{−ah} [[1, 0], [h, 1]].
    e: f64,
    he: f64,
    /// Cholesky factor of the step's noise covariance.
    l11: f64,
    l21: f64,
    l22: f64,
    /// Output weights σ√a (√3, a(1 − √3)) with σ = 1.
    c1: f64,
    c2: f64,
    z1: f64,
    z2: f64,
}

impl FirstOrder {
    fn new(a: f64, h: f64, n: &mut Normals) -> Self {
        let phi = (-a * h).exp();
        FirstOrder {
            phi,
            gain: gamma_p(1, 2.0 * a * h).sqrt(),
            y: n.normal(),
        }
    }

    fn output(&self) -> f64 {
        self.y
    }

    fn advance(&mut self, n: &mut Normals) {
        self.y = self.phi * self.y + self.gain * n.normal();
    }
}

impl SecondOrder {
    fn new(a: f64, h: f64, n: &mut Normals) -> Self {
        let x = 2.0 * a * h;
        let q11 = gamma_p(1, x) / (2.0 * a);
        let q12 = gamma_p(2, x) / (4.0 * a * a);
        let q22 = gamma_p(3, x) / (4.0 * a * a * a);
        let l11 = q11.sqrt();
        let l21 = if l11 > 0.0 { q12 / l11 } else { 0.0 };
        let l22 = (q22 - l21 * l21).max(0.0).sqrt();
        let e = (-a * h).exp();
        // stationary covariance [[1/2a, 1/4a²], [1/4a², 1/4a³]]
        let s11 = (0.5 / a).sqrt();
        let s21 = 1.0 / (4.0 * a * a) / s11;
        let s22 = (1.0 / (4.0 * a * a * a) - s21 * s21).max(0.0).sqrt();
        let (n1, n2) = (n.normal(), n.normal());
        let sqrt3 = 3f64.sqrt();
        SecondOrder {
            e,
            he: h * e,
            l11,
            l21,
            l22,
            c1: a.sqrt() * sqrt3,
            c2: a.sqrt() * a * (1.0 - sqrt3),
            z1: s11 * n1,
            z2: s21 * n1 + s22 * n2,
        }
    }

    fn output(&self) -> f64 {
        self.c1 * self.z1 + self.c2 * self.z2
    }

    fn advance(&mut self, n: &mut Normals) {
        let (n1, n2) = (n.normal(), n.normal());
        let z1 = self.e * self.z1 + self.l11 * n1;
        let z2 = self.he * self.z1 + self.e * self.z2 + self.l21 * n1 + self.l22 * n2;
        self.z1 = z1;
        self.z2 = z2;
    }
}

/// The turbulence filters and their noise.
#[derive(Clone, Debug)]
struct Filters {
    noise: Normals,
    sigma: Vec3,
    u: FirstOrder,
    v: SecondOrder,
    w: SecondOrder,
    /// World directions of u, v, w.
    axes: [Vec3; 3],
}

/// The wind of one flight, advanced one physics step at a time.
#[derive(Clone, Debug)]
pub struct Wind {
    mean: Vec3,
    gusts: Vec<Gust>,
    filters: Option<Filters>,
}

impl Wind {
    /// The wind of `spec` sampled every `dt` seconds (the physics step).
    pub fn new(spec: &WindSpec, dt: f64) -> Self {
        let filters = spec.dryden().map(|d| {
            let mut noise = Normals::new(spec.seed, 1);
            let v = spec.advection_speed();
            let a = d.length.map(|l| v / l);
            let horizontal = Vec3::new(spec.mean.x, spec.mean.y, 0.0);
            let along = if horizontal.norm() > 1e-9 {
                horizontal.normalize()
            } else {
                Vec3::x()
            };
            let up = Vec3::z();
            Filters {
                sigma: d.sigma,
                u: FirstOrder::new(a.x, dt, &mut noise),
                v: SecondOrder::new(a.y, dt, &mut noise),
                w: SecondOrder::new(a.z, dt, &mut noise),
                axes: [along, up.cross(&along), up],
                noise,
            }
        });
        Wind {
            mean: spec.mean,
            gusts: spec.gusts.clone(),
            filters,
        }
    }

    /// The turbulence (u, v, w) of the current step, in its own axes (m/s).
    pub fn turbulence_components(&self) -> Vec3 {
        match &self.filters {
            Some(f) => Vec3::new(f.u.output(), f.v.output(), f.w.output()).component_mul(&f.sigma),
            None => Vec3::zeros(),
        }
    }

    /// The wind at time `t` (m/s, world frame), then one step on: call once per physics
    /// step, in order.
    pub fn sample(&mut self, t: f64) -> Vec3 {
        let mut w = self.mean;
        for g in &self.gusts {
            w += g.at(t);
        }
        let c = self.turbulence_components();
        if let Some(f) = &mut self.filters {
            w += f.axes[0] * c.x + f.axes[1] * c.y + f.axes[2] * c.z;
            f.u.advance(&mut f.noise);
            f.v.advance(&mut f.noise);
            f.w.advance(&mut f.noise);
        }
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mil_spec_scales_at_low_altitude() {
        // at 10 ft: k = 0.18523, L_u = 10 / k^1.2 ft, σ_u / σ_w = k^−0.4
        let d = dryden_low_altitude(0.5, 15.0 * KNOT);
        let k: f64 = 0.177 + 0.00823;
        assert!((d.length.z - 10.0 * FT).abs() < 1e-12);
        assert!((d.length.x - 10.0 / k.powf(1.2) * FT).abs() < 1e-9);
        assert!((d.length.x - 23.07).abs() < 0.05, "{}", d.length.x);
        assert!((d.sigma.z - 0.1 * 15.0 * KNOT).abs() < 1e-12);
        assert!(
            (d.sigma.x / d.sigma.z - 1.964).abs() < 0.005,
            "{:?}",
            d.sigma
        );
        // the same at 1000 ft and above: L_u = L_w = 1000 ft, σ_u = σ_w
        let hi = dryden_low_altitude(2000.0, 10.0);
        assert!((hi.length.x - 1000.0 * FT).abs() < 1.0);
        assert!((hi.sigma.x - hi.sigma.z).abs() < 1e-3);
    }

    #[test]
    fn gust_is_one_minus_cosine() {
        let g = Gust {
            start_s: 1.0,
            amplitude: Vec3::new(0.0, 2.0, 0.0),
            rise_s: 0.5,
            hold_s: 0.25,
        };
        assert_eq!(g.at(0.9), Vec3::zeros());
        assert!((g.at(1.25).y - 1.0).abs() < 1e-12);
        assert_eq!(g.at(1.6).y, 2.0);
        assert!((g.at(2.0).y - 1.0).abs() < 1e-12);
        assert_eq!(g.at(2.25), Vec3::zeros());
        assert!(g.at(1.1).y > 0.0 && g.at(1.1).y < g.at(1.2).y);
    }

    #[test]
    fn no_turbulence_is_exactly_the_mean() {
        let spec = WindSpec {
            mean: Vec3::new(0.3, -3.0, 0.1),
            seed: 5,
            turbulence: Turbulence::Sigma(Vec3::zeros()),
            ..WindSpec::default()
        };
        let mut w = Wind::new(&spec, 1e-3);
        for k in 0..1000 {
            assert_eq!(w.sample(k as f64 * 1e-3), spec.mean);
        }
    }

    #[test]
    fn seeded_and_deterministic() {
        let spec = WindSpec {
            mean: Vec3::new(0.0, 3.0, 0.0),
            turbulence: Turbulence::Moderate,
            seed: 11,
            ..WindSpec::default()
        };
        let run = |s: &WindSpec| {
            let mut w = Wind::new(s, 1e-3);
            (0..5000)
                .map(|k| w.sample(k as f64 * 1e-3))
                .collect::<Vec<_>>()
        };
        let (a, b) = (run(&spec), run(&spec));
        assert_eq!(a, b);
        let other = run(&WindSpec {
            seed: 12,
            ..spec.clone()
        });
        assert_ne!(a, other);
        // u lies along the mean wind (+y), v to its left (−x)
        let w = Wind::new(&spec, 1e-3);
        let f = w.filters.as_ref().expect("turbulent");
        assert!((f.axes[0] - Vec3::y()).norm() < 1e-15);
        assert!((f.axes[1] + Vec3::x()).norm() < 1e-15);
    }

    #[test]
    fn small_step_noise_covariance_has_no_cancellation() {
        // P(n, x) ~ xⁿ/n! for small x; both branches agree near x = 1
        for n in 1..=3 {
            let x: f64 = 1e-6;
            let lead = x.powi(n as i32) / (1..=n).product::<u32>() as f64;
            assert!((gamma_p(n, x) / lead - 1.0).abs() < 1e-5);
            let below = gamma_p(n, 1.0);
            let above = gamma_p(n, 1.0 + 1e-12);
            assert!((below - above).abs() < 1e-10);
        }
    }

    /// Sample variance and autocorrelation of each component over a long run.
    fn statistics(spec: &WindSpec, dt: f64, n: usize, lags: &[usize]) -> (Vec3, Vec<Vec3>) {
        let mut w = Wind::new(spec, dt);
        let mut xs = Vec::with_capacity(n);
        for k in 0..n {
            w.sample(k as f64 * dt);
            xs.push(w.turbulence_components());
        }
        let mean = xs.iter().sum::<Vec3>() / n as f64;
        let var = xs
            .iter()
            .map(|x| (x - mean).component_mul(&(x - mean)))
            .sum::<Vec3>()
            / n as f64;
        let acf = lags
            .iter()
            .map(|&lag| {
                let c = (0..n - lag)
                    .map(|k| (xs[k] - mean).component_mul(&(xs[k + lag] - mean)))
                    .sum::<Vec3>()
                    / (n - lag) as f64;
                c.component_div(&var)
            })
            .collect();
        (var, acf)
    }

    #[test]
    fn variance_and_correlation_match_the_dryden_spectrum() {
        // short explicit length scales keep the run to many correlation times
        let spec = WindSpec {
            mean: Vec3::new(4.0, 0.0, 0.0),
            turbulence: Turbulence::Moderate,
            length_scales_m: Some(Vec3::new(2.0, 2.0, 1.0)),
            seed: 3,
            ..WindSpec::default()
        };
        let d = spec.dryden().expect("turbulent");
        let v = spec.advection_speed();
        let dt = 0.01;
        // lags of one length scale L/V for each axis: 50, 50, 25 steps
        let lag_u = (d.length.x / v / dt).round() as usize;
        let lag_w = (d.length.z / v / dt).round() as usize;
        let (var, acf) = statistics(&spec, dt, 400_000, &[lag_u, lag_w, 2 * lag_u]);
        for i in 0..3 {
            let want = d.sigma[i] * d.sigma[i];
            assert!(
                (var[i] / want - 1.0).abs() < 0.06,
                "axis {i}: {} vs {want}",
                var[i]
            );
        }
        let e1 = (-1.0f64).exp();
        // u: e^{−ξ/L}; v, w: (1 − ξ/2L) e^{−ξ/L}, zero at ξ = 2L
        assert!((acf[0].x - e1).abs() < 0.04, "{:?}", acf[0]);
        assert!((acf[0].y - 0.5 * e1).abs() < 0.04, "{:?}", acf[0]);
        assert!((acf[1].z - 0.5 * e1).abs() < 0.04, "{:?}", acf[1]);
        assert!(acf[2].y.abs() < 0.04, "{:?}", acf[2]);
        assert!((acf[2].x - e1 * e1).abs() < 0.04, "{:?}", acf[2]);
    }

    #[test]
    fn validate_names_the_field() {
        let bad = WindSpec {
            gusts: vec![Gust {
                start_s: 0.0,
                amplitude: Vec3::x(),
                rise_s: 0.0,
                hold_s: 0.0,
            }],
            ..WindSpec::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "sim.wind.gusts");
        let bad = WindSpec {
            turbulence: Turbulence::Wind20(-1.0),
            ..WindSpec::default()
        };
        assert_eq!(bad.validate().unwrap_err().0, "sim.wind.turbulence");
        assert!(WindSpec::default().validate().is_ok());
    }
}
