//! Closed-form pieces of the model, one function per formula (spec §3; paper §III).
//! Constants that do not change within an episode are folded once into [`Derived`].

use crate::config::{Interference, NUM_CUS, WorldConfig};

/// Constants derived from a [`WorldConfig`], computed once per environment.
#[derive(Debug, Clone, Copy)]
pub struct Derived {
    /// κ (paper, below eq. (pfly)).
    pub kappa: f64,
    /// V_eco (paper eq. (veco)).
    pub v_eco: f64,
    /// (4π f_c / c)², so FSPL (linear) = this · d².
    pub fspl_per_m2: f64,
    /// 10^(η_LoS/10).
    pub eta_los_lin: f64,
    /// 10^(η_NLoS/10).
    pub eta_nlos_lin: f64,
    /// G_t G_r λ² σ_k / ((4π)³ σ_n²): echo SNR = s_sens · P_sens · this / d⁴.
    pub radar_snr_coeff: f64,
    /// 10^L_sens: ε/Γ at and above which the sensing penalty saturates at 1.
    pub pen_sens_saturation_ratio: f64,
}

impl Derived {
    pub fn new(cfg: &WorldConfig) -> Self {
        let four_pi = 4.0 * std::f64::consts::PI;
        let lambda = cfg.wavelength_m();
        let s = &cfg.sensing;
        Self {
            kappa: cfg.kappa(),
            v_eco: cfg.v_eco_mps(),
            fspl_per_m2: (four_pi * cfg.channel.carrier_hz / cfg.channel.speed_of_light_mps)
                .powi(2),
            eta_los_lin: 10f64.powf(cfg.channel.eta_los_db / 10.0),
            eta_nlos_lin: 10f64.powf(cfg.channel.eta_nlos_db / 10.0),
            radar_snr_coeff: s.gain_tx * s.gain_rx * lambda * lambda * s.rcs_m2
                / (four_pi.powi(3) * s.radar_noise_w),
            pen_sens_saturation_ratio: 10f64.powf(cfg.reward.l_sens),
        }
    }
}

/// Propulsion power, paper eq. (pfly): P_hover + κ‖v_xy‖³ + κ_z·max(v_z, 0).
#[inline]
pub fn propulsion_power(cfg: &WorldConfig, d: &Derived, v: [f64; 3]) -> f64 {
    let speed_xy = (v[0] * v[0] + v[1] * v[1]).sqrt();
    cfg.power.p_hover_w
        + d.kappa * speed_xy * speed_xy * speed_xy
        + cfg.power.kappa_z_w_per_mps * v[2].max(0.0)
}

/// Total power, paper eq. (ptotal): P_fly + P_max + P_elec (the RF budget is always counted in full).
#[inline]
pub fn total_power(cfg: &WorldConfig, p_fly: f64) -> f64 {
    p_fly + cfg.power.p_max_w + cfg.power.p_elec_w
}

/// Sigmoid LoS probability (spec §3.5), angle in degrees.
#[inline]
pub fn los_probability(cfg: &WorldConfig, elevation_deg: f64) -> f64 {
    let a = cfg.channel.los_alpha;
    1.0 / (1.0 + a * (-cfg.channel.los_beta * (elevation_deg - a)).exp())
}

/// Channel power gain g = 1 / L with L = P_LoS·FSPL·η_LoS + (1 − P_LoS)·FSPL·η_NLoS
/// (spec §3.5; FSPL_dB + η_dB in linear form, no logarithms needed).
#[inline]
pub fn channel_gain(d: &Derived, distance_m: f64, p_los: f64) -> f64 {
    let fspl = d.fspl_per_m2 * distance_m * distance_m;
    1.0 / (fspl * (p_los * d.eta_los_lin + (1.0 - p_los) * d.eta_nlos_lin))
}

/// Downlink SINR of every CU (spec §3.5) for allocated powers `p` and gains `g`.
#[inline]
pub fn sinr(cfg: &WorldConfig, p: &[f64; NUM_CUS], g: &[f64; NUM_CUS]) -> [f64; NUM_CUS] {
    let noise = cfg.channel.noise_w;
    let mut out = [0.0; NUM_CUS];
    match cfg.channel.interference {
        Interference::Paper => {
            let total: f64 = (0..NUM_CUS).map(|j| p[j] * g[j]).sum();
            for m in 0..NUM_CUS {
                let own = p[m] * g[m];
                // Σ_{j≠m} p_j g_j, clamped so rounding never makes it negative.
                out[m] = own / ((total - own).max(0.0) + noise);
            }
        }
        Interference::Broadcast => {
            let total: f64 = p.iter().sum();
            for m in 0..NUM_CUS {
                out[m] = p[m] * g[m] / (g[m] * (total - p[m]).max(0.0) + noise);
            }
        }
    }
    out
}

/// Shannon rate R = B log₂(1 + SINR) in bit/s.
#[inline]
pub fn shannon_rate(cfg: &WorldConfig, sinr: f64) -> f64 {
    cfg.channel.bandwidth_hz * (1.0 + sinr).log2()
}

/// Sensing-error surrogate ε = ξ / SNR_echo (spec §3.6; paper eq. (sensing_error));
/// +∞ when no power reaches the target.
#[inline]
pub fn sensing_error(
    cfg: &WorldConfig,
    d: &Derived,
    sensing_scale: f64,
    p_sens_w: f64,
    distance_m: f64,
) -> f64 {
    let d2 = distance_m * distance_m;
    let snr = sensing_scale * p_sens_w * d.radar_snr_coeff / (d2 * d2);
    if snr > 0.0 {
        cfg.sensing.error_scale / snr
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_gain_matches_db_formula() {
        // Hand computation at d = 100 m, θ = 90° (straight above):
        //   FSPL_dB = 20 log10(4π · 2e9 · 100 / 3e8) = 20 log10(8377.58) = 78.4624 dB
        //   P_LoS = 1 / (1 + 9.61 exp(−0.16 (90 − 9.61))) = 1 / (1 + 9.61 · 2.6e-6) ≈ 0.999975
        //   L = P·10^(7.94624) + (1−P)·10^(9.84624)
        let cfg = WorldConfig::default();
        let d = Derived::new(&cfg);
        let p = los_probability(&cfg, 90.0);
        assert!((p - 1.0 / (1.0 + 9.61 * (-0.16f64 * 80.39).exp())).abs() < 1e-15);
        assert!((p - 0.999_975).abs() < 1e-6, "{p}");
        let fspl_db = 20.0 * (4.0 * std::f64::consts::PI * 2e9 * 100.0 / 3e8f64).log10();
        assert!((fspl_db - 78.4624).abs() < 1e-4, "{fspl_db}");
        let l = p * 10f64.powf((fspl_db + 1.0) / 10.0)
            + (1.0 - p) * 10f64.powf((fspl_db + 20.0) / 10.0);
        let g = channel_gain(&d, 100.0, p);
        assert!((g * l - 1.0).abs() < 1e-12, "g·L = {}", g * l);
    }

    #[test]
    fn sensing_reference_point() {
        // Spec §1: ξ = 1e8 makes ε = 1e10 near 58 m at 1 W.
        //   SNR = 1 · 1 · 0.15² · 0.1 / ((4π)³ · 58⁴ · 1e-11)
        //       = 0.00225 / (1984.40 · 11 316 496 · 1e-11) = 0.010019
        //   ε = 1e8 / 0.010019 = 9.981e9
        let cfg = WorldConfig::default();
        let d = Derived::new(&cfg);
        let eps = sensing_error(&cfg, &d, 1.0, 1.0, 58.0);
        let snr = 0.00225 / ((4.0 * std::f64::consts::PI).powi(3) * 58f64.powi(4) * 1e-11);
        assert!((eps - 1e8 / snr).abs() / eps < 1e-12);
        assert!((eps / 1e10 - 0.998).abs() < 1e-3, "{eps}");
        assert_eq!(sensing_error(&cfg, &d, 1.0, 0.0, 58.0), f64::INFINITY);
        // s_sens scales the SNR: doubling it halves ε.
        assert!((sensing_error(&cfg, &d, 2.0, 1.0, 58.0) * 2.0 - eps).abs() / eps < 1e-12);
    }

    #[test]
    fn sinr_paper_and_broadcast() {
        // Two users with power, one silent; hand values:
        //   p = [1, 1, 0], g = [2e-9, 1e-9, 5e-10], σ² = 1e-11
        //   paper:     SINR_0 = 2e-9 / (1e-9 + 1e-11) = 1.980198..., SINR_1 = 1e-9 / (2e-9 + 1e-11)
        //   broadcast: SINR_0 = 2e-9 / (2e-9·1 + 1e-11),   SINR_1 = 1e-9 / (1e-9·1 + 1e-11)
        let mut cfg = WorldConfig::default();
        let p = [1.0, 1.0, 0.0];
        let g = [2e-9, 1e-9, 5e-10];
        let s = sinr(&cfg, &p, &g);
        assert!((s[0] - 2e-9 / (1e-9 + 1e-11)).abs() < 1e-12);
        assert!((s[1] - 1e-9 / (2e-9 + 1e-11)).abs() < 1e-12);
        assert_eq!(s[2], 0.0);
        cfg.channel.interference = Interference::Broadcast;
        let s = sinr(&cfg, &p, &g);
        assert!((s[0] - 2e-9 / (2e-9 + 1e-11)).abs() < 1e-12);
        assert!((s[1] - 1e-9 / (1e-9 + 1e-11)).abs() < 1e-12);
        // Rate: B log2(1 + 1) = 10 Mbit/s at SINR 1.
        assert!((shannon_rate(&cfg, 1.0) - 10e6).abs() < 1e-6);
    }

    #[test]
    fn propulsion_closed_forms() {
        let cfg = WorldConfig::default();
        let d = Derived::new(&cfg);
        assert_eq!(propulsion_power(&cfg, &d, [0.0, 0.0, 0.0]), 80.0);
        assert!((propulsion_power(&cfg, &d, [40.0, 0.0, 0.0]) - 250.0).abs() < 1e-9);
        // climbing 5 m/s adds 60 W; descending costs nothing extra
        assert!((propulsion_power(&cfg, &d, [0.0, 0.0, 5.0]) - 140.0).abs() < 1e-12);
        assert_eq!(propulsion_power(&cfg, &d, [0.0, 0.0, -5.0]), 80.0);
        assert!((total_power(&cfg, 250.0) - 265.0).abs() < 1e-12);
        // V_eco minimises energy per metre P_fly / v
        let epm = |v: f64| propulsion_power(&cfg, &d, [v, 0.0, 0.0]) / v;
        assert!(epm(d.v_eco) < epm(d.v_eco - 0.1) && epm(d.v_eco) < epm(d.v_eco + 0.1));
    }
}
