//! A train's physical parameters in SI units and the seed paper's force laws.

use crate::model::{CarKind, RollingStock};

/// Newtons per kilogram-force as the seed paper converts (`x 9.8e-3 kN` per kgf/t per t).
pub const NEWTON_PER_KGF: f64 = 9.8;
/// Gravitational acceleration consistent with [`NEWTON_PER_KGF`] (m/s^2).
pub const GRAVITY_M_PER_S2: f64 = NEWTON_PER_KGF;
/// Curve resistance constant: 700 / r kgf per tonne (seed paper eq. 9).
pub const CURVE_RESISTANCE_KGF_T_M: f64 = 700.0;

pub const KMH_PER_MS: f64 = 3.6;

pub fn kmh_to_ms(v_kmh: f64) -> f64 {
    v_kmh / KMH_PER_MS
}
pub fn ms_to_kmh(v_ms: f64) -> f64 {
    v_ms * KMH_PER_MS
}

/// Piecewise linear function of speed, constant outside its points.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedTable {
    /// (speed m/s, value), speeds strictly increasing.
    points: Vec<(f64, f64)>,
}

impl SpeedTable {
    pub fn constant(value: f64) -> Self {
        Self {
            points: vec![(0.0, value)],
        }
    }

    pub fn from_kmh_points(points: &[[f64; 2]]) -> Self {
        Self {
            points: points.iter().map(|p| (kmh_to_ms(p[0]), p[1])).collect(),
        }
    }

    pub fn at(&self, v_ms: f64) -> f64 {
        let p = &self.points;
        match p.iter().position(|&(vx, _)| vx > v_ms) {
            Some(0) => p[0].1,
            None => p[p.len() - 1].1,
            Some(i) => {
                let (v0, y0) = p[i - 1];
                let (v1, y1) = p[i];
                y0 + (y1 - y0) * (v_ms - v0) / (v1 - v0)
            }
        }
    }

    /// Speeds where the table has a kink (events for the integrator).
    pub fn kinks_ms(&self) -> impl Iterator<Item = f64> + '_ {
        self.points.iter().skip(1).map(|p| p.0)
    }
}

/// R_run (seed paper eq. 10) in N at `v_ms` from the SI coefficients of
/// [`TrainParams::running_resistance_si`], by Horner's rule.
#[inline]
pub(crate) fn running_resistance_n(r: &[f64; 3], v_ms: f64) -> f64 {
    r[0] + v_ms * (r[1] + v_ms * r[2])
}

/// Everything the motion model needs to know about one train, in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainParams {
    pub name: String,
    pub length_m: f64,
    /// W_full: tare plus passenger load of all cars (kg).
    pub mass_full_kg: f64,
    /// M_dyn = 0.14 M_motor + 0.06 M_trailer (seed paper eq. 6), factors from the stock file (kg).
    pub mass_rotating_kg: f64,
    /// Davis coefficients per tonne of W_full, V in km/h (kgf/t).
    pub davis_kgf_per_t: [f64; 3],
    pub max_tractive_force_n: f64,
    pub traction_base_speed_ms: f64,
    pub constant_power_end_ms: Option<f64>,
    pub max_speed_ms: f64,
    pub service_deceleration_ms2: f64,
    pub brake_build_up_s: f64,
    pub electric_brake_max_force_n: f64,
    pub electric_brake_base_speed_ms: f64,
    pub electric_fade_start_ms: f64,
    pub electric_fade_end_ms: f64,
    pub motoring_efficiency: SpeedTable,
    pub regenerating_efficiency: SpeedTable,
    pub auxiliary_power_w: f64,
    pub nominal_voltage_v: f64,
    pub line_limits: crate::model::LineLimits,
}

impl TrainParams {
    /// Converts a validated rolling stock file to SI.
    pub fn from_stock(stock: &RollingStock) -> Self {
        let mut motor_kg = 0.0;
        let mut trailer_kg = 0.0;
        for group in &stock.cars {
            let kg = f64::from(group.count) * (group.tare_mass_t + group.passenger_load_t) * 1e3;
            match group.kind {
                CarKind::Motor => motor_kg += kg,
                CarKind::Trailer => trailer_kg += kg,
            }
        }
        let efficiency = |table: &[[f64; 2]], constant: f64| {
            if table.is_empty() {
                SpeedTable::constant(constant)
            } else {
                SpeedTable::from_kmh_points(table)
            }
        };
        let rr = stock.running_resistance;
        let b = &stock.braking;
        Self {
            name: stock.name.clone(),
            length_m: stock.length_m,
            mass_full_kg: motor_kg + trailer_kg,
            mass_rotating_kg: stock.inertia_factor_motor * motor_kg
                + stock.inertia_factor_trailer * trailer_kg,
            davis_kgf_per_t: [
                rr.a_kgf_per_t,
                rr.b_kgf_per_t_per_kmh,
                rr.c_kgf_per_t_per_kmh2,
            ],
            max_tractive_force_n: stock.traction.max_force_kn * 1e3,
            traction_base_speed_ms: kmh_to_ms(stock.traction.base_speed_kmh),
            constant_power_end_ms: stock.traction.constant_power_end_kmh.map(kmh_to_ms),
            max_speed_ms: kmh_to_ms(stock.traction.max_speed_kmh),
            service_deceleration_ms2: kmh_to_ms(b.service_deceleration_kmh_per_s),
            brake_build_up_s: b.build_up_s,
            electric_brake_max_force_n: b.electric_max_force_kn * 1e3,
            electric_brake_base_speed_ms: kmh_to_ms(b.electric_base_speed_kmh),
            electric_fade_start_ms: kmh_to_ms(b.electric_fade_start_kmh),
            electric_fade_end_ms: kmh_to_ms(b.electric_fade_end_kmh),
            motoring_efficiency: efficiency(
                &stock.drive.motoring_efficiency_by_speed,
                stock.drive.motoring_efficiency,
            ),
            regenerating_efficiency: efficiency(
                &stock.drive.regenerating_efficiency_by_speed,
                stock.drive.regenerating_efficiency,
            ),
            auxiliary_power_w: stock.drive.auxiliary_power_kw * 1e3,
            nominal_voltage_v: stock.nominal_voltage_v,
            line_limits: stock.line_limits,
        }
    }

    /// M = W_full + M_dyn (seed paper eq. 12), the mass that accelerates (kg).
    pub fn mass_effective_kg(&self) -> f64 {
        self.mass_full_kg + self.mass_rotating_kg
    }

    /// W_full in tonnes.
    pub(crate) fn weight_t(&self) -> f64 {
        self.mass_full_kg / 1e3
    }

    /// R_run = (A + B V + C V^2) kgf/t x W_full (seed paper eq. 10), in N.
    pub fn running_resistance_n(&self, v_ms: f64) -> f64 {
        running_resistance_n(&self.running_resistance_si(), v_ms)
    }

    /// The coefficients of eq. 10 for this train in SI, `[r0, r1, r2]` in N, N s/m and
    /// N s^2/m^2, so that `R_run = r0 + r1 v + r2 v^2` with `v` in m/s
    /// ([`running_resistance_n`]): `V = 3.6 v` km/h and `x W_full x 9.8` N per kgf/t
    /// folded in once, which takes a division by 3.6 off every force evaluation (on
    /// the serial chain from one RK4 stage to the next).
    pub(crate) fn running_resistance_si(&self) -> [f64; 3] {
        let n_per_kgf_t = self.weight_t() * NEWTON_PER_KGF;
        let [a, b, c] = self.davis_kgf_per_t;
        [
            a * n_per_kgf_t,
            b * KMH_PER_MS * n_per_kgf_t,
            c * (KMH_PER_MS * KMH_PER_MS) * n_per_kgf_t,
        ]
    }

    /// R_curve = 700 / r kgf/t x W_full (seed paper eq. 9), in N; zero on straight track.
    pub fn curve_resistance_n(&self, radius_m: Option<f64>) -> f64 {
        radius_m.map_or(0.0, |r| {
            CURVE_RESISTANCE_KGF_T_M / r * self.weight_t() * NEWTON_PER_KGF
        })
    }

    /// R_gradient = G kgf/t x W_full (seed paper eq. 11), G in per mille, positive uphill, in N.
    pub fn gradient_resistance_n(&self, per_mille: f64) -> f64 {
        per_mille * self.weight_t() * NEWTON_PER_KGF
    }

    /// Maximum tractive effort at the wheel (N): constant force to the base speed, then
    /// constant power, then force ~ 1/V^2 above `constant_power_end_ms`; zero above top speed.
    pub fn max_tractive_force_n(&self, v_ms: f64) -> f64 {
        let f = self.max_tractive_force_n;
        let vb = self.traction_base_speed_ms;
        if v_ms <= vb {
            return f;
        }
        let power = f * vb;
        match self.constant_power_end_ms {
            Some(v3) if v_ms > v3 => power / v3 * (v3 / v_ms).powi(2),
            _ => power / v_ms,
        }
    }

    /// Power at the wheel in the constant-power region (W).
    pub fn max_traction_power_w(&self) -> f64 {
        self.max_tractive_force_n * self.traction_base_speed_ms
    }

    /// Electric braking effort available (N): constant to its base speed, constant power
    /// above, faded linearly to zero between the fade start and end speeds (blending).
    pub fn max_electric_brake_force_n(&self, v_ms: f64) -> f64 {
        let f = self.electric_brake_max_force_n;
        let vb = self.electric_brake_base_speed_ms;
        let envelope = if v_ms > vb { f * vb / v_ms } else { f };
        let (hi, lo) = (self.electric_fade_start_ms, self.electric_fade_end_ms);
        let fade = if v_ms >= hi {
            1.0
        } else if v_ms <= lo {
            0.0
        } else {
            (v_ms - lo) / (hi - lo)
        };
        envelope * fade
    }

    /// Speeds where the traction laws have a kink: the effort curve's base speed and the
    /// end of its constant-power region, the motoring efficiency table's points.
    pub fn traction_kinks_ms(&self) -> Vec<f64> {
        let mut kinks = vec![self.traction_base_speed_ms];
        kinks.extend(self.constant_power_end_ms);
        kinks.extend(self.motoring_efficiency.kinks_ms());
        sorted_kinks(kinks)
    }

    /// Speeds where the braking laws have a kink: the electric brake's base speed, the
    /// start and end of its fade, the regenerating efficiency table's points.
    pub fn braking_kinks_ms(&self) -> Vec<f64> {
        let mut kinks = vec![
            self.electric_brake_base_speed_ms,
            self.electric_fade_start_ms,
            self.electric_fade_end_ms,
        ];
        kinks.extend(self.regenerating_efficiency.kinks_ms());
        sorted_kinks(kinks)
    }
}

/// Speeds where any force or efficiency law has a kink: the kinks of either list
/// ([`TrainParams::traction_kinks_ms`], [`TrainParams::braking_kinks_ms`]), sorted,
/// without repeats.
pub(crate) fn all_kinks(traction: &[f64], braking: &[f64]) -> Vec<f64> {
    sorted_kinks([traction, braking].concat())
}

/// The positive speeds of `kinks`, sorted, without repeats.
fn sorted_kinks(mut kinks: Vec<f64>) -> Vec<f64> {
    kinks.retain(|v| *v > 0.0);
    kinks.sort_by(f64::total_cmp);
    kinks.dedup();
    kinks
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::model::{Braking, CarGroup, Drive, RunningResistance, Traction};

    /// A 1 t "train" with the seed's Davis coefficients: forces in N equal kgf/t x 9.8.
    pub(crate) fn one_tonne() -> RollingStock {
        RollingStock {
            schema: None,
            name: "one tonne".into(),
            description: String::new(),
            nominal_voltage_v: 1500.0,
            length_m: 20.0,
            cars: vec![CarGroup {
                kind: CarKind::Motor,
                count: 1,
                tare_mass_t: 1.0,
                passenger_load_t: 0.0,
            }],
            inertia_factor_motor: 0.14,
            inertia_factor_trailer: 0.06,
            running_resistance: RunningResistance::default(),
            traction: Traction {
                max_force_kn: 1.0,
                base_speed_kmh: 35.0,
                constant_power_end_kmh: Some(70.0),
                max_speed_kmh: 110.0,
            },
            braking: Braking {
                service_deceleration_kmh_per_s: 3.5,
                build_up_s: 14.0,
                electric_max_force_kn: 1.2,
                electric_base_speed_kmh: 50.0,
                electric_fade_start_kmh: 8.0,
                electric_fade_end_kmh: 3.0,
            },
            drive: Drive {
                motoring_efficiency: 0.9,
                regenerating_efficiency: 0.85,
                motoring_efficiency_by_speed: vec![],
                regenerating_efficiency_by_speed: vec![],
                auxiliary_power_kw: 0.0,
            },
            line_limits: Default::default(),
        }
    }

    fn close(a: f64, b: f64, rel: f64) -> bool {
        (a - b).abs() <= rel * b.abs().max(1e-12)
    }

    #[test]
    fn running_resistance_matches_domain_md_values() {
        // domain.md §1: 1.867, 4.036, 9.507, 14.83 kgf/t at 0, 35, 80, 110 km/h.
        let p = TrainParams::from_stock(&one_tonne());
        for (kmh, kgf_t) in [
            (0.0, 1.867),
            (35.0, 4.036_125),
            (80.0, 9.507),
            (110.0, 14.830_5),
        ] {
            let n = p.running_resistance_n(kmh_to_ms(kmh));
            assert!(close(n, kgf_t * 9.8, 1e-12), "{kmh} km/h: {n} N");
        }
    }

    #[test]
    fn running_resistance_si_coefficients_are_eq_10_in_km_h() {
        // The SI polynomial in m/s against (A + B V + C V^2) W 9.8 with V = 3.6 v km/h,
        // for a train of realistic weight (the seed EMU's).
        let p = crate::dynamics::run::tests::emu();
        let [a, b, c] = p.davis_kgf_per_t;
        for v_ms in [0.0, 0.5, 3.0, 9.72, 19.44, 30.56, 45.0] {
            let v_kmh = ms_to_kmh(v_ms);
            let kgf_form = (a + b * v_kmh + c * v_kmh * v_kmh) * p.weight_t() * NEWTON_PER_KGF;
            let si = p.running_resistance_n(v_ms);
            assert!(
                close(si, kgf_form, 1e-14),
                "{v_ms} m/s: {si} against {kgf_form} N"
            );
        }
    }

    #[test]
    fn curve_and_gradient_resistance_per_seed_equations() {
        let p = TrainParams::from_stock(&one_tonne());
        // 700 / 350 m = 2 kgf/t -> 19.6 N for 1 t.
        assert!(close(p.curve_resistance_n(Some(350.0)), 19.6, 1e-12));
        assert_eq!(p.curve_resistance_n(None), 0.0);
        // 25 per mille = 25 kgf/t -> 245 N; downhill negative.
        assert!(close(p.gradient_resistance_n(25.0), 245.0, 1e-12));
        assert!(close(p.gradient_resistance_n(-10.0), -98.0, 1e-12));
    }

    #[test]
    fn tractive_effort_regions() {
        let p = TrainParams::from_stock(&one_tonne());
        assert_eq!(p.max_tractive_force_n(kmh_to_ms(20.0)), 1000.0);
        // Constant power: F(70) = F(35) x 35 / 70.
        assert!(close(p.max_tractive_force_n(kmh_to_ms(70.0)), 500.0, 1e-12));
        // 1/V^2 above 70 km/h: F(105) = 500 x (70/105)^2.
        let expect = 500.0 * (70.0_f64 / 105.0).powi(2);
        assert!(close(
            p.max_tractive_force_n(kmh_to_ms(105.0)),
            expect,
            1e-12
        ));
    }

    #[test]
    fn electric_brake_envelope_and_fade() {
        let p = TrainParams::from_stock(&one_tonne());
        assert!(close(
            p.max_electric_brake_force_n(kmh_to_ms(100.0)),
            600.0,
            1e-12
        ));
        assert_eq!(p.max_electric_brake_force_n(kmh_to_ms(30.0)), 1200.0);
        // Halfway through the 8 -> 3 km/h fade: half the force.
        assert!(close(
            p.max_electric_brake_force_n(kmh_to_ms(5.5)),
            600.0,
            1e-12
        ));
        assert_eq!(p.max_electric_brake_force_n(kmh_to_ms(2.0)), 0.0);
    }

    #[test]
    fn speed_table_interpolates_and_clamps() {
        let t = SpeedTable::from_kmh_points(&[[0.0, 0.8], [36.0, 0.9]]);
        assert_eq!(t.at(-1.0), 0.8);
        assert!(close(t.at(5.0), 0.85, 1e-12));
        assert_eq!(t.at(50.0), 0.9);
    }
}
