//! Rolling stock files (`rolling_stock/*.json`): a consist of motor and trailer cars, its
//! resistance, tractive and braking effort and its drive efficiency, in the units engineers
//! write (t, kN, km/h, kgf/t, kW). [`crate::dynamics::TrainParams`] converts them to SI.

use crate::input::{Problems, Validate};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// One rolling stock type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RollingStock {
    /// Editor hint: the JSON Schema this file follows.
    #[serde(rename = "$schema", default, skip_serializing_if = "Option::is_none")]
    pub schema: Option<String>,
    pub name: String,
    /// Free text: where the data come from, what is made up.
    #[serde(default)]
    pub description: String,
    /// Nominal line voltage the train is built for (V), e.g. 750 or 1500.
    pub nominal_voltage_v: f64,
    /// Length over couplers (m).
    pub length_m: f64,
    /// Car groups of the consist; a group is `count` identical cars.
    pub cars: Vec<CarGroup>,
    /// Rotating-mass factor of motor cars (seed paper eq. 6: 0.14).
    #[serde(default = "default_inertia_motor")]
    pub inertia_factor_motor: f64,
    /// Rotating-mass factor of trailer cars (seed paper eq. 6: 0.06).
    #[serde(default = "default_inertia_trailer")]
    pub inertia_factor_trailer: f64,
    /// Davis running resistance per tonne of W_full (seed paper eq. 10).
    #[serde(default)]
    pub running_resistance: RunningResistance,
    pub traction: Traction,
    pub braking: Braking,
    pub drive: Drive,
    /// How the traction equipment reacts to the line voltage; missing members take
    /// their defaults from EN 50163 for `nominal_voltage_v`.
    #[serde(default, skip_serializing_if = "LineLimits::is_default")]
    pub line_limits: LineLimits,
}

/// Line-voltage limits of a train (V, A). Defaults (EN 50163, domain.md section 4):
/// traction falls linearly from full at `traction_full_v` (halfway between Umin1 and
/// nominal) to zero at `traction_zero_v` (Umin1); regeneration is curtailed linearly
/// from `regen_curtail_start_v` (Umax1) to zero at `regen_curtail_end_v` (Umax2), the
/// rest burned in the on-board resistor; no line current limit.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LineLimits {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traction_full_v: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub traction_zero_v: Option<f64>,
    /// Largest current drawn while motoring (A).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_line_current_a: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regen_curtail_start_v: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub regen_curtail_end_v: Option<f64>,
}

impl LineLimits {
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

impl Validate for LineLimits {
    fn validate(&self, p: &mut Problems) {
        let fields = [
            ("traction_full_v", self.traction_full_v),
            ("traction_zero_v", self.traction_zero_v),
            ("max_line_current_a", self.max_line_current_a),
            ("regen_curtail_start_v", self.regen_curtail_start_v),
            ("regen_curtail_end_v", self.regen_curtail_end_v),
        ];
        for (name, v) in fields {
            if let Some(v) = v {
                p.positive(name, v);
            }
        }
        if let (Some(zero), Some(full)) = (self.traction_zero_v, self.traction_full_v)
            && !(zero < full)
        {
            p.error(
                "traction_zero_v",
                zero,
                format!("must be below traction_full_v ({full} V)"),
            );
        }
        if let (Some(start), Some(end)) = (self.regen_curtail_start_v, self.regen_curtail_end_v)
            && !(start < end)
        {
            p.error(
                "regen_curtail_end_v",
                end,
                format!("must be above regen_curtail_start_v ({start} V)"),
            );
        }
    }
}

fn default_inertia_motor() -> f64 {
    0.14
}
fn default_inertia_trailer() -> f64 {
    0.06
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CarKind {
    Motor,
    Trailer,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CarGroup {
    pub kind: CarKind,
    /// Number of identical cars in this group.
    pub count: u32,
    /// Empty mass of one car (t).
    pub tare_mass_t: f64,
    /// Passenger load of one car (t); tare + load is the car's share of W_full.
    #[serde(default)]
    pub passenger_load_t: f64,
}

/// R_run = A + B V + C V^2 in kgf per tonne, V in km/h (seed paper eq. 10).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunningResistance {
    pub a_kgf_per_t: f64,
    pub b_kgf_per_t_per_kmh: f64,
    pub c_kgf_per_t_per_kmh2: f64,
}

impl Default for RunningResistance {
    /// The seed paper's coefficients: 1.867 + 0.0359 V + 0.000745 V^2 kgf/t.
    fn default() -> Self {
        Self {
            a_kgf_per_t: 1.867,
            b_kgf_per_t_per_kmh: 0.0359,
            c_kgf_per_t_per_kmh2: 0.000745,
        }
    }
}

/// Tractive effort envelope at the wheel: constant force up to `base_speed_kmh`, then
/// constant power (force ~ 1/V), then optionally force ~ 1/V^2 above
/// `constant_power_end_kmh` (the motors' commutation limit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Traction {
    /// Maximum tractive effort at the wheel (kN), held from standstill to the base speed.
    pub max_force_kn: f64,
    /// End of the constant-force region (km/h): 35 km/h for the seed's KRRI EMU.
    pub base_speed_kmh: f64,
    /// Start of the 1/V^2 region (km/h); omit for constant power up to top speed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constant_power_end_kmh: Option<f64>,
    /// Design top speed (km/h).
    pub max_speed_kmh: f64,
}

/// Braking: a service deceleration commanded by the driver, built up over
/// `build_up_s`, supplied by the electric brake as far as its effort curve allows and by the
/// friction brake for the rest (blending).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Braking {
    /// Service deceleration (km/h/s), e.g. 3.5 for Korean 1500 V EMUs.
    pub service_deceleration_kmh_per_s: f64,
    /// Time for the brake command to rise from zero to the service deceleration (s):
    /// 14 s for the seed's EMU (its electric brake peaks 14 s after braking starts).
    pub build_up_s: f64,
    /// Maximum electric braking effort (kN), held up to `electric_base_speed_kmh`.
    pub electric_max_force_kn: f64,
    /// Above this speed (km/h) the electric brake is power-limited (force ~ 1/V).
    pub electric_base_speed_kmh: f64,
    /// Below this speed (km/h) the electric brake fades out linearly and the friction brake
    /// takes over (blending).
    pub electric_fade_start_kmh: f64,
    /// Speed (km/h) at which the electric brake has faded to zero.
    pub electric_fade_end_kmh: f64,
}

/// Drive chain efficiency and auxiliaries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// Pantograph-to-wheel efficiency when motoring (0..1], used when no table is given.
    pub motoring_efficiency: f64,
    /// Wheel-to-pantograph efficiency when regenerating (0..1], used when no table is given.
    pub regenerating_efficiency: f64,
    /// Optional motoring efficiency against speed: `[[speed_kmh, efficiency], ...]`,
    /// interpolated linearly, held constant outside the table.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub motoring_efficiency_by_speed: Vec<[f64; 2]>,
    /// Optional regenerating efficiency against speed, as above.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub regenerating_efficiency_by_speed: Vec<[f64; 2]>,
    /// Auxiliary power (kW): HVAC, compressors, lighting; drawn at all times.
    pub auxiliary_power_kw: f64,
}

impl Validate for RollingStock {
    fn validate(&self, p: &mut Problems) {
        p.check(!self.name.trim().is_empty(), "name", "must not be empty");
        p.positive("nominal_voltage_v", self.nominal_voltage_v);
        p.positive("length_m", self.length_m);
        if p.non_empty("cars", &self.cars) {
            p.validate_field("cars", &self.cars);
        }
        p.in_range("inertia_factor_motor", self.inertia_factor_motor, 0.0, 1.0);
        p.in_range(
            "inertia_factor_trailer",
            self.inertia_factor_trailer,
            0.0,
            1.0,
        );
        p.validate_field("running_resistance", &self.running_resistance);
        p.validate_field("traction", &self.traction);
        p.validate_field("braking", &self.braking);
        p.validate_field("drive", &self.drive);
        p.validate_field("line_limits", &self.line_limits);
    }
}

impl Validate for CarGroup {
    fn validate(&self, p: &mut Problems) {
        p.check(self.count > 0, "count", "must be at least 1 car");
        p.positive("tare_mass_t", self.tare_mass_t);
        p.non_negative("passenger_load_t", self.passenger_load_t);
    }
}

impl Validate for RunningResistance {
    fn validate(&self, p: &mut Problems) {
        p.non_negative("a_kgf_per_t", self.a_kgf_per_t);
        p.non_negative("b_kgf_per_t_per_kmh", self.b_kgf_per_t_per_kmh);
        p.non_negative("c_kgf_per_t_per_kmh2", self.c_kgf_per_t_per_kmh2);
    }
}

impl Validate for Traction {
    fn validate(&self, p: &mut Problems) {
        p.positive("max_force_kn", self.max_force_kn);
        p.positive("base_speed_kmh", self.base_speed_kmh);
        p.positive("max_speed_kmh", self.max_speed_kmh);
        if let Some(end) = self.constant_power_end_kmh
            && !(end > self.base_speed_kmh)
        {
            p.error(
                "constant_power_end_kmh",
                end,
                format!(
                    "must be above base_speed_kmh ({} km/h)",
                    self.base_speed_kmh
                ),
            );
        }
    }
}

impl Validate for Braking {
    fn validate(&self, p: &mut Problems) {
        p.in_range(
            "service_deceleration_kmh_per_s",
            self.service_deceleration_kmh_per_s,
            0.1,
            20.0,
        );
        p.in_range("build_up_s", self.build_up_s, 0.0, 60.0);
        p.non_negative("electric_max_force_kn", self.electric_max_force_kn);
        p.positive("electric_base_speed_kmh", self.electric_base_speed_kmh);
        p.non_negative("electric_fade_end_kmh", self.electric_fade_end_kmh);
        if !(self.electric_fade_start_kmh >= self.electric_fade_end_kmh) {
            p.error(
                "electric_fade_start_kmh",
                self.electric_fade_start_kmh,
                format!(
                    "must be at least electric_fade_end_kmh ({} km/h)",
                    self.electric_fade_end_kmh
                ),
            );
        }
    }
}

/// Efficiencies are fractions in (0, 1].
fn efficiency_ok(p: &mut Problems, name: &str, value: f64) {
    if !(value > 0.0 && value <= 1.0) {
        p.error(name, value, "must be an efficiency in (0, 1]");
    }
}

fn efficiency_table_ok(p: &mut Problems, name: &str, table: &[[f64; 2]]) {
    let speeds: Vec<f64> = table.iter().map(|row| row[0]).collect();
    p.field(name, |p| {
        for (i, row) in table.iter().enumerate() {
            p.index(i, |p| {
                if !(row[0].is_finite() && row[0] >= 0.0) {
                    p.index(0, |p| p.error_here(row[0], "speed_kmh must be >= 0"));
                }
                if !(row[1] > 0.0 && row[1] <= 1.0) {
                    p.index(1, |p| {
                        p.error_here(row[1], "must be an efficiency in (0, 1]")
                    });
                }
            });
        }
    });
    // Speeds are the first column: report a non-increasing one at [i][0].
    let mut previous = f64::NEG_INFINITY;
    for (i, &v) in speeds.iter().enumerate() {
        if v.is_finite() && v <= previous {
            p.field(name, |p| {
                p.index(i, |p| {
                    p.index(0, |p| {
                        p.error_here(
                            v,
                            format!("speed_kmh must be above the previous {previous}"),
                        )
                    })
                })
            });
        }
        previous = previous.max(v);
    }
}

impl Validate for Drive {
    fn validate(&self, p: &mut Problems) {
        efficiency_ok(p, "motoring_efficiency", self.motoring_efficiency);
        efficiency_ok(p, "regenerating_efficiency", self.regenerating_efficiency);
        efficiency_table_ok(
            p,
            "motoring_efficiency_by_speed",
            &self.motoring_efficiency_by_speed,
        );
        efficiency_table_ok(
            p,
            "regenerating_efficiency_by_speed",
            &self.regenerating_efficiency_by_speed,
        );
        p.non_negative("auxiliary_power_kw", self.auxiliary_power_kw);
    }
}
