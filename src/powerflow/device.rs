//! Piecewise-smooth current-voltage characteristics of substations and trains.
//!
//! Each device sits between a positive and a negative node with voltage
//! `u = V_pos - V_neg`. `eval(u)` returns the current leaving the positive node into the
//! device (`i`), its derivative `di/du` (`g`) and the active piece. Every
//! characteristic is continuous in `u`, so the KCL residual is continuous; only its
//! derivative jumps at the kinks.

use super::network::{Converter, SubstationKind, TrainElectricalLimits};

/// Smooth piece of a characteristic that is active at a given voltage.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Piece {
    SubConducting,
    SubBlocked,
    SubInverting,
    SubAtLimit,
    TrIdle,
    TrFull,
    TrDerated,
    TrCutOff,
    TrCurrentLimited,
    RgFull,
    RgCurtailed,
    RgZero,
    CvFeed,
    CvFeedLimit,
    CvReturn,
    CvReturnLimit,
}

/// Current, slope and piece at one voltage.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Point {
    pub i: f64,
    pub g: f64,
    pub piece: Piece,
}

/// Substation model (domain.md section 3). A diode is a reversible substation with an
/// infinite inversion threshold; a bidirectional source one with the threshold at E,
/// no power limit and efficiency 1.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SubModel {
    pub e: f64,
    pub rs: f64,
    /// Inversion threshold (infinite for a diode).
    pub uth: f64,
    /// DC power limit behind Rs, `max_inversion_power_w / efficiency` (may be infinite).
    pub pdc_max: f64,
    pub eta: f64,
    /// Terminal voltage at which the inverter reaches its power limit:
    /// `uth + rs * pdc_max / uth`.
    pub u_limit: f64,
}

impl SubModel {
    pub fn new(kind: &SubstationKind) -> Self {
        match *kind {
            SubstationKind::Diode {
                no_load_v,
                internal_resistance_ohm,
            } => Self {
                e: no_load_v,
                rs: internal_resistance_ohm,
                uth: f64::INFINITY,
                pdc_max: f64::INFINITY,
                eta: 1.0,
                u_limit: f64::INFINITY,
            },
            SubstationKind::Bidirectional {
                no_load_v,
                internal_resistance_ohm,
            } => Self {
                e: no_load_v,
                rs: internal_resistance_ohm,
                uth: no_load_v,
                pdc_max: f64::INFINITY,
                eta: 1.0,
                u_limit: f64::INFINITY,
            },
            SubstationKind::Reversible {
                no_load_v,
                internal_resistance_ohm,
                inversion_threshold_v,
                max_inversion_power_w,
                inversion_efficiency,
            } => {
                let pdc_max = max_inversion_power_w / inversion_efficiency;
                Self {
                    e: no_load_v,
                    rs: internal_resistance_ohm,
                    uth: inversion_threshold_v,
                    pdc_max,
                    eta: inversion_efficiency,
                    u_limit: inversion_threshold_v
                        + internal_resistance_ohm * pdc_max / inversion_threshold_v,
                }
            }
        }
    }

    /// Current leaving the positive node into the substation (negative while rectifying).
    #[inline]
    pub fn eval(&self, u: f64) -> Point {
        // The pieces of `piece_eval`, selected once.
        if u < self.e {
            Point {
                i: (u - self.e) / self.rs,
                g: 1.0 / self.rs,
                piece: Piece::SubConducting,
            }
        } else if u <= self.uth {
            Point {
                i: 0.0,
                g: 0.0,
                piece: Piece::SubBlocked,
            }
        } else if u <= self.u_limit {
            Point {
                i: (u - self.uth) / self.rs,
                g: 1.0 / self.rs,
                piece: Piece::SubInverting,
            }
        } else {
            let (i, g) = self.piece_eval(Piece::SubAtLimit, u);
            Point {
                i,
                g,
                piece: Piece::SubAtLimit,
            }
        }
    }

    /// Current and slope of one piece's formula at `u` (also outside its range).
    pub fn piece_eval(&self, piece: Piece, u: f64) -> (f64, f64) {
        match piece {
            // Rectifier: I_out = (E - u) / Rs.
            Piece::SubConducting => ((u - self.e) / self.rs, 1.0 / self.rs),
            // Inverter below its limit: I_in = (u - U_th) / Rs.
            Piece::SubInverting => ((u - self.uth) / self.rs, 1.0 / self.rs),
            // Inverter at its limit: (u - I Rs) I = P_dc, smaller root, written
            // I = 2 P / (u + sqrt(u^2 - 4 Rs P)) (no cancellation); dI/du = -I / sqrt(disc).
            Piece::SubAtLimit => {
                let p = self.pdc_max;
                let root = (u * u - 4.0 * self.rs * p).max(0.0).sqrt();
                let i = 2.0 * p / (u + root);
                let g = if root > 0.0 { -i / root } else { 0.0 };
                (i, g)
            }
            _ => (0.0, 0.0),
        }
    }
    /// Step limiter like [`TrainModel::dead_zone_cap`] for the inverter power limit:
    /// a step entering the constant-power piece (negative slope; with too little
    /// regenerated power behind it, Newton chases a spurious root at infinite voltage)
    /// stops just short of the switch voltage `u_limit`, unless it starts within
    /// `tol_v` of it.
    pub fn limit_entry_cap(&self, u: f64, du: f64, alpha: f64, tol_v: f64) -> f64 {
        const LAND: f64 = 1.0 - 1e-4;
        let ul = self.u_limit;
        if ul.is_finite() && du > 0.0 && u < ul - tol_v && u + alpha * du > ul {
            return LAND * (ul - u) / du;
        }
        alpha
    }
}

/// DC/DC converter model (see [`Converter`]). The output characteristic is the
/// current leaving the output positive node into the converter, `i = -I_out`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ConvModel {
    pub vs: f64,
    pub rd: f64,
    pub pmax: f64,
    pub eta: f64,
    /// Output voltage where feeding reaches the limit: upper root of
    /// u (V_set - u) / R_d = P_max, u = (V_set + sqrt(V_set^2 - 4 R_d P_max)) / 2
    /// (minus infinity without a limit).
    pub u_lo: f64,
    /// Output voltage where returning reaches the limit: root of
    /// u (u - V_set) / R_d = P_max, u = (V_set + sqrt(V_set^2 + 4 R_d P_max)) / 2.
    pub u_hi: f64,
}

impl ConvModel {
    pub fn new(c: &Converter) -> Self {
        let (vs, rd, pmax) = (c.set_point_v, c.droop_ohm, c.max_power_w);
        let (u_lo, u_hi) = if pmax.is_finite() {
            (
                0.5 * (vs + (vs * vs - 4.0 * rd * pmax).max(0.0).sqrt()),
                0.5 * (vs + (vs * vs + 4.0 * rd * pmax).sqrt()),
            )
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        Self {
            vs,
            rd,
            pmax,
            eta: c.efficiency,
            u_lo,
            u_hi,
        }
    }

    /// Output side at voltage `u`; `None` on a constant-power piece at `u <= u_min`.
    #[inline]
    pub fn eval(&self, u: f64, u_min: f64) -> Option<Point> {
        // The pieces of `piece_eval`, selected once.
        let (i, g, piece) = if u < self.u_lo {
            if u <= u_min {
                return None;
            }
            (-self.pmax / u, self.pmax / (u * u), Piece::CvFeedLimit)
        } else if u <= self.vs {
            ((u - self.vs) / self.rd, 1.0 / self.rd, Piece::CvFeed)
        } else if u <= self.u_hi {
            ((u - self.vs) / self.rd, 1.0 / self.rd, Piece::CvReturn)
        } else {
            if u <= u_min {
                return None;
            }
            (self.pmax / u, -self.pmax / (u * u), Piece::CvReturnLimit)
        };
        Some(Point { i, g, piece })
    }

    /// Output current (into the converter) and slope of one piece's formula at `u`.
    pub fn piece_eval(&self, piece: Piece, u: f64) -> (f64, f64) {
        match piece {
            // Droop line: u = V_set - R_d I_out, i = -I_out = (u - V_set) / R_d.
            Piece::CvFeed | Piece::CvReturn => ((u - self.vs) / self.rd, 1.0 / self.rd),
            // Constant-power source: I_out = P_max / u.
            Piece::CvFeedLimit => (-self.pmax / u, self.pmax / (u * u)),
            // Constant-power sink: I_out = -P_max / u.
            Piece::CvReturnLimit => (self.pmax / u, -self.pmax / (u * u)),
            _ => (0.0, 0.0),
        }
    }

    /// Power drawn from the MVDC side and its derivative in the output voltage, for
    /// output piece `piece` at `u`: P_in = P_out / eta while feeding, P_out * eta while
    /// returning (P_out = -u i < 0), so dP_in/du = k dP_out/du, dP_out/du = -(i + u g).
    pub fn input_power(&self, piece: Piece, u: f64) -> (f64, f64) {
        let (i, g) = self.piece_eval(piece, u);
        let k = match piece {
            Piece::CvFeed | Piece::CvFeedLimit => 1.0 / self.eta,
            _ => self.eta,
        };
        (-k * u * i, -k * (i + u * g))
    }

    /// Step limiter like [`SubModel::limit_entry_cap`] for the returning power limit
    /// (a constant-power sink, negative slope).
    pub fn limit_entry_cap(&self, u: f64, du: f64, alpha: f64, tol_rel: f64) -> f64 {
        const LAND: f64 = 1.0 - 1e-4;
        let ul = self.u_hi;
        let tol_v = tol_rel * (ul - self.vs).max(1.0);
        if ul.is_finite() && du > 0.0 && u < ul - tol_v && u + alpha * du > ul {
            return LAND * (ul - u) / du;
        }
        alpha
    }
}

/// A motoring train at its current limit `imax`.
#[inline]
fn current_limited(imax: f64) -> Point {
    Point {
        i: imax,
        g: 0.0,
        piece: Piece::TrCurrentLimited,
    }
}

/// Train model with the (possibly scaled) requested power.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TrainModel {
    /// Requested power: positive motoring, negative regenerating.
    pub p: f64,
    pub limits: TrainElectricalLimits,
}

impl TrainModel {
    /// Current leaving the positive node into the train (positive motoring, negative
    /// regenerating). `None` when `u` is outside the domain of a constant-power piece
    /// (`u <= u_min`), where `P / u` is meaningless.
    #[inline]
    pub fn eval(&self, u: f64, u_min: f64) -> Option<Point> {
        // The piece of the characteristic at `u` and its `piece_eval` formula, selected
        // once.
        let l = &self.limits;
        let p = self.p;
        if p > 0.0 {
            let imax = l.max_traction_current_a;
            if l.has_traction_derating() {
                let uz = l.traction_zero_v;
                if u <= uz {
                    return Some(Point {
                        i: 0.0,
                        g: 0.0,
                        piece: Piece::TrCutOff,
                    });
                }
                if u < l.traction_full_v {
                    let k = p / (l.traction_full_v - uz);
                    let i = k * (1.0 - uz / u);
                    if i > imax {
                        return Some(current_limited(imax));
                    }
                    return Some(Point {
                        i,
                        g: k * uz / (u * u),
                        piece: Piece::TrDerated,
                    });
                }
            }
            let i = p / u;
            if i > imax {
                return Some(current_limited(imax));
            }
            if u <= u_min {
                return None;
            }
            return Some(Point {
                i,
                g: -p / (u * u),
                piece: Piece::TrFull,
            });
        }
        if p < 0.0 {
            if l.has_regen_curtailment() {
                let (us, ue) = (l.regen_curtail_start_v, l.regen_curtail_end_v);
                if u >= ue {
                    return Some(Point {
                        i: 0.0,
                        g: 0.0,
                        piece: Piece::RgZero,
                    });
                }
                if u > us {
                    let k = -p / (ue - us);
                    return Some(Point {
                        i: -k * (ue / u - 1.0),
                        g: k * ue / (u * u),
                        piece: Piece::RgCurtailed,
                    });
                }
            }
            if u <= u_min {
                return None;
            }
            return Some(Point {
                i: p / u,
                g: -p / (u * u),
                piece: Piece::RgFull,
            });
        }
        Some(Point {
            i: 0.0,
            g: 0.0,
            piece: Piece::TrIdle,
        })
    }

    /// Current and slope of one piece's formula at `u`.
    pub fn piece_eval(&self, piece: Piece, u: f64) -> (f64, f64) {
        let l = &self.limits;
        let p = self.p;
        match piece {
            // Constant power: I = P / u (P < 0 regenerating at full power).
            Piece::TrFull | Piece::RgFull => (p / u, -p / (u * u)),
            // Linear power derating between Uz and Uf:
            // P(u) = P (u - Uz) / (Uf - Uz), I = k (1 - Uz / u), k = P / (Uf - Uz).
            Piece::TrDerated => {
                let k = p / (l.traction_full_v - l.traction_zero_v);
                let uz = l.traction_zero_v;
                (k * (1.0 - uz / u), k * uz / (u * u))
            }
            Piece::TrCurrentLimited => (l.max_traction_current_a, 0.0),
            // Curtailment between Us and Ue: fed-in power Pr (Ue - u) / (Ue - Us),
            // Pr = -P; leaving current I = -k (Ue / u - 1), k = Pr / (Ue - Us).
            Piece::RgCurtailed => {
                let k = -p / (l.regen_curtail_end_v - l.regen_curtail_start_v);
                let ue = l.regen_curtail_end_v;
                (-k * (ue / u - 1.0), k * ue / (u * u))
            }
            _ => (0.0, 0.0),
        }
    }

    /// Step limiter (Katzenelson-like kink stepping): the largest step fraction, at most
    /// `alpha`, that does not carry the train from a live piece into its dead zone
    /// (regeneration above `regen_curtail_end_v`, traction below `traction_zero_v`,
    /// where the current is 0 and the Jacobian sees nothing). The step then stops just
    /// short of the kink. A train already within `tol_rel` of the band width from the
    /// kink may cross, so a solution inside the dead zone stays reachable.
    pub fn dead_zone_cap(&self, u: f64, du: f64, alpha: f64, tol_rel: f64) -> f64 {
        const LAND: f64 = 1.0 - 1e-4;
        let l = &self.limits;
        // Both tests in full, combined without branches: the step's direction at each
        // train is as good as random, and branching on it mispredicted about every other
        // train (a quarter of the Newton loop's own time at 200 trains). Only the rare
        // crossing branches.
        let ue = l.regen_curtail_end_v;
        let eps_regen = tol_rel * (ue - l.regen_curtail_start_v);
        let regen_crosses = (self.p < 0.0)
            & l.has_regen_curtailment()
            & (du > 0.0)
            & (u < ue - eps_regen)
            & (u + alpha * du > ue);
        let uz = l.traction_zero_v;
        let eps_traction = tol_rel * (l.traction_full_v - uz);
        let traction_crosses = (self.p > 0.0)
            & l.has_traction_derating()
            & (du < 0.0)
            & (u > uz + eps_traction)
            & (u + alpha * du < uz);
        if regen_crosses {
            LAND * (ue - u) / du
        } else if traction_crosses {
            LAND * (u - uz) / -du
        } else {
            alpha
        }
    }

    /// Power the train wanted but the network did not take (curtailed regeneration,
    /// burned on board), for a fed-in current `-i` at voltage `u`.
    pub fn curtailed_w(&self, piece: Piece, u: f64, i: f64) -> f64 {
        match piece {
            Piece::RgCurtailed | Piece::RgZero => (-self.p - (-i * u)).max(0.0),
            _ => 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lim() -> TrainElectricalLimits {
        TrainElectricalLimits::for_nominal(1500.0).with_max_traction_current_a(3000.0)
    }

    /// A 1700 V, 2.5 MW converter with 0.02 ohm droop and 96 % efficiency.
    fn converter() -> ConvModel {
        ConvModel::new(&Converter {
            id: "C".into(),
            input_pos_node: 1,
            input_neg_node: 0,
            output_pos_node: 2,
            output_neg_node: 0,
            set_point_v: 1700.0,
            droop_ohm: 0.02,
            max_power_w: 2.5e6,
            efficiency: 0.96,
        })
    }

    /// Every characteristic is continuous at its kinks and its slope matches a finite
    /// difference inside each piece.
    #[test]
    fn characteristics_continuous_and_slopes_match() {
        let sub = SubModel::new(&SubstationKind::Reversible {
            no_load_v: 1650.0,
            internal_resistance_ohm: 0.03,
            inversion_threshold_v: 1700.0,
            max_inversion_power_w: 2e6,
            inversion_efficiency: 0.95,
        });
        let trains = [
            TrainModel {
                p: 4e6,
                limits: lim(),
            },
            TrainModel {
                p: -3e6,
                limits: lim(),
            },
        ];
        let mut u = 900.0;
        while u < 2100.0 {
            let h = 1e-4;
            let a = sub.eval(u);
            let b = sub.eval(u + h);
            assert!(
                (a.i - b.i).abs() < 1.0 / 0.03 * h * 2.0 + 1e-6,
                "sub jump at {u}"
            );
            if a.piece == b.piece {
                let fd = (b.i - a.i) / h;
                assert!(
                    (fd - a.g).abs() <= 1e-4 * (1.0 + a.g.abs()),
                    "sub slope at {u}"
                );
            }
            for t in &trains {
                let a = t.eval(u, 1.0).unwrap();
                let b = t.eval(u + h, 1.0).unwrap();
                assert!((a.i - b.i).abs() < 1.0, "train jump at {u}");
                if a.piece == b.piece {
                    let fd = (b.i - a.i) / h;
                    assert!(
                        (fd - a.g).abs() <= 1e-3 * (1.0 + a.g.abs()),
                        "train slope at {u}"
                    );
                }
            }
            u += 0.37;
        }
        // Continuity exactly at every kink (a scan with a finite step can miss a jump).
        let l = lim();
        let kinks = [
            l.traction_zero_v,
            l.traction_full_v,
            l.regen_curtail_start_v,
            l.regen_curtail_end_v,
            1650.0,
            1700.0,
            sub.u_limit,
        ];
        for &k in &kinks {
            let (lo, hi) = (k * (1.0 - 1e-12), k * (1.0 + 1e-12));
            assert!(
                (sub.eval(lo).i - sub.eval(hi).i).abs() < 1e-6,
                "sub kink {k}"
            );
            for t in &trains {
                let (a, b) = (t.eval(lo, 1.0).unwrap(), t.eval(hi, 1.0).unwrap());
                assert!(
                    (a.i - b.i).abs() < 1e-6,
                    "train kink {k}: {} vs {}",
                    a.i,
                    b.i
                );
            }
        }
        // The current limit kink of the 4 MW train: P/u = 3000 A at u = 1333.3 V.
        let t = trains[0];
        let k = 4e6 / 3000.0;
        let (a, b) = (
            t.eval(k - 1e-9, 1.0).unwrap(),
            t.eval(k + 1e-9, 1.0).unwrap(),
        );
        assert_eq!(a.piece, Piece::TrCurrentLimited);
        assert_eq!(b.piece, Piece::TrFull);
        assert!((a.i - b.i).abs() < 1e-6);
        // Inverter at its limit returns exactly the max power: with P_dc = 2e6/0.95,
        // (u - I Rs) I = P_dc.
        let p = sub.eval(2000.0);
        assert_eq!(p.piece, Piece::SubAtLimit);
        let pdc = (2000.0 - p.i * 0.03) * p.i;
        assert!((pdc * 0.95 - 2e6).abs() < 1e-6);
    }

    /// The branch-free `dead_zone_cap` gives exactly what the form that branches on the
    /// step's direction first gives, on a grid around both kinks, both directions and
    /// step fractions, for trains with and without derating and curtailment.
    #[test]
    fn dead_zone_cap_equals_the_branching_form() {
        fn branching(t: &TrainModel, u: f64, du: f64, alpha: f64, tol_rel: f64) -> f64 {
            const LAND: f64 = 1.0 - 1e-4;
            let l = &t.limits;
            if t.p < 0.0 && l.has_regen_curtailment() && du > 0.0 {
                let ue = l.regen_curtail_end_v;
                let eps = tol_rel * (ue - l.regen_curtail_start_v);
                if u < ue - eps && u + alpha * du > ue {
                    return LAND * (ue - u) / du;
                }
            } else if t.p > 0.0 && l.has_traction_derating() && du < 0.0 {
                let uz = l.traction_zero_v;
                let eps = tol_rel * (l.traction_full_v - uz);
                if u > uz + eps && u + alpha * du < uz {
                    return LAND * (u - uz) / -du;
                }
            }
            alpha
        }
        let flat = TrainElectricalLimits {
            traction_full_v: 0.0,
            regen_curtail_start_v: f64::INFINITY,
            ..lim()
        };
        let (uz, ue) = (lim().traction_zero_v, lim().regen_curtail_end_v);
        let mut crossings = [0; 2];
        for limits in [lim(), flat] {
            for p in [3e6, 0.0, -2e6] {
                let t = TrainModel { p, limits };
                for kink in [uz, ue] {
                    for du in [-400.0, -30.0, -1e-3, 0.0, 1e-3, 30.0, 400.0] {
                        for off in [-200.0, -10.0, -1e-2, 0.0, 1e-2, 10.0, 200.0] {
                            for alpha in [1.0, 0.5, 1.0 / 1024.0] {
                                let (u, tol) = (kink + off, 1e-3);
                                let got = t.dead_zone_cap(u, du, alpha, tol);
                                let want = branching(&t, u, du, alpha, tol);
                                assert_eq!(got.to_bits(), want.to_bits(), "{p} {u} {du} {alpha}");
                                if got != alpha {
                                    crossings[usize::from(p > 0.0)] += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        // Regenerating trains meet the curtailment end, motoring ones the derating zero.
        assert!(crossings[0] > 0 && crossings[1] > 0, "{crossings:?}");
    }

    /// `eval` selects a piece and applies its formula inline (it is the residual's hot
    /// path): the result must be exactly that of `piece_eval` for the selected piece, for
    /// every device kind, at voltages across all the kinks.
    #[test]
    fn eval_is_piece_eval_of_its_piece() {
        let subs = [
            SubModel::new(&SubstationKind::Reversible {
                no_load_v: 1650.0,
                internal_resistance_ohm: 0.03,
                inversion_threshold_v: 1700.0,
                max_inversion_power_w: 2e6,
                inversion_efficiency: 0.95,
            }),
            SubModel::new(&SubstationKind::Diode {
                no_load_v: 1650.0,
                internal_resistance_ohm: 0.03,
            }),
        ];
        // No derating (`traction_full_v` 0), no curtailment (infinite start).
        let flat = TrainElectricalLimits {
            traction_full_v: 0.0,
            regen_curtail_start_v: f64::INFINITY,
            ..lim()
        };
        assert!(!flat.has_traction_derating() && !flat.has_regen_curtailment());
        assert!(lim().has_traction_derating() && lim().has_regen_curtailment());
        let trains: Vec<TrainModel> = [4e6, 1e6, 0.0, -1e6, -3e6]
            .iter()
            .flat_map(|&p| [lim(), flat].map(|limits| TrainModel { p, limits }))
            .collect();
        let conv = converter();
        let same = |a: (f64, f64), b: (f64, f64)| {
            a.0.to_bits() == b.0.to_bits() && a.1.to_bits() == b.1.to_bits()
        };
        let mut u = 0.5;
        while u < 2500.0 {
            for s in &subs {
                let p = s.eval(u);
                assert!(same((p.i, p.g), s.piece_eval(p.piece, u)), "sub at {u}");
            }
            for t in &trains {
                if let Some(p) = t.eval(u, 1.0) {
                    assert!(
                        same((p.i, p.g), t.piece_eval(p.piece, u)),
                        "train {} at {u}: {:?}",
                        t.p,
                        p.piece
                    );
                }
            }
            if let Some(p) = conv.eval(u, 1.0) {
                assert!(
                    same((p.i, p.g), conv.piece_eval(p.piece, u)),
                    "converter at {u}"
                );
            }
            u += 0.73;
        }
    }

    /// The converter's output characteristic is continuous at its kinks (the limit
    /// voltages and V_set), the slopes match finite differences, the power at the limit
    /// voltages equals the limit, and the input power follows the efficiency law.
    #[test]
    fn converter_characteristic() {
        let c = converter();
        for &k in &[c.u_lo, c.vs, c.u_hi] {
            let (a, b) = (
                c.eval(k - 1e-9, 1.0).unwrap(),
                c.eval(k + 1e-9, 1.0).unwrap(),
            );
            assert!((a.i - b.i).abs() < 1e-5, "kink {k}");
            let (pa, pb) = (c.input_power(a.piece, k), c.input_power(b.piece, k));
            assert!((pa.0 - pb.0).abs() < 1e-3, "input kink {k}");
        }
        assert!((c.u_lo * c.eval(c.u_lo, 1.0).unwrap().i + 2.5e6).abs() < 1e-3);
        assert!((c.u_hi * c.eval(c.u_hi, 1.0).unwrap().i - 2.5e6).abs() < 1e-3);
        let mut u = 1000.0;
        while u < 2100.0 {
            let h = 1e-4;
            let (a, b) = (c.eval(u, 1.0).unwrap(), c.eval(u + h, 1.0).unwrap());
            if a.piece == b.piece {
                assert!(((b.i - a.i) / h - a.g).abs() <= 1e-4 * (1.0 + a.g.abs()));
                let (pa, pb) = (c.input_power(a.piece, u), c.input_power(b.piece, u + h));
                assert!(((pb.0 - pa.0) / h - pa.1).abs() <= 1e-4 * (1.0 + pa.1.abs()));
            }
            let p_out = -u * a.i;
            let p_in = c.input_power(a.piece, u).0;
            let want = if p_out >= 0.0 {
                p_out / 0.96
            } else {
                p_out * 0.96
            };
            assert!((p_in - want).abs() <= 1e-9 * (1.0 + want.abs()));
            assert!(p_out.abs() <= 2.5e6 * (1.0 + 1e-12));
            u += 0.37;
        }
    }
}
