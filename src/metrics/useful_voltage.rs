//! EN 50388 mean useful voltage, per train and per zone (domain.md section 4).
//!
//! For one train: `U_mean_useful = integral U |I| dt / integral |I| dt`.
//! For a zone (the line between adjacent substations) with trains `j`:
//! `U_mean_useful = sum_j (1/T_j) integral U |I| dt / sum_j (1/T_j) integral |I| dt`,
//! where `T_j` is the time train `j` draws current in the zone. Only samples in which a
//! train draws traction current (`I > 0`) count; regenerating and coasting samples are
//! left out.

use std::borrow::Borrow;
use std::collections::BTreeMap;

use serde::Serialize;

use super::MetricsError;
use super::sum::Dd;

/// Integrals of one train in one zone over its traction samples.
#[derive(Debug, Clone, Copy, Default)]
struct Cell {
    /// `integral U I dt` (J).
    ui: Dd,
    /// `integral I dt` (A s).
    i: Dd,
    /// Time drawing current (s).
    t: Dd,
}

/// Accumulates pantograph voltage and current samples by train and zone.
///
/// Train and zone ids are any ordered, cloneable keys (`String` by default, or indices);
/// results come sorted by id.
#[derive(Debug, Clone)]
pub struct MeanUsefulVoltage<T = String, Z = String> {
    /// Index of each (train, zone) cell in `cells`.
    index: BTreeMap<T, BTreeMap<Z, usize>>,
    cells: Vec<Slot<T, Z>>,
    /// The cell of the previous counted sample (`NONE` before the first).
    last: usize,
}

const NONE: usize = usize::MAX;

/// A cell with its keys and the cell that came next after it last time.
#[derive(Debug, Clone)]
struct Slot<T, Z> {
    train: T,
    zone: Z,
    cell: Cell,
    /// The cell of the sample that followed this one's last time (`NONE` if none yet):
    /// a simulation books its trains in the same order every step, so this predicts
    /// the next cell without a search most of the time.
    next: usize,
}

/// EN 50388 mean useful voltage of one train over all zones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainUsefulVoltage<T> {
    pub train: T,
    /// `integral U I dt / integral I dt` over its traction samples (V); `None` if the
    /// current integral is zero (only possible for subnormal currents).
    pub mean_useful_voltage_v: Option<f64>,
    /// Time drawing traction current (s).
    pub traction_time_s: f64,
    /// `integral I dt / traction_time_s` (A).
    pub mean_traction_current_a: f64,
}

/// EN 50388 mean useful voltage of one zone over the trains that drew current in it.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ZoneUsefulVoltage<Z> {
    pub zone: Z,
    /// `sum_j (1/T_j) integral U I dt / sum_j (1/T_j) integral I dt` (V); `None` if no
    /// train contributes a non-zero current integral.
    pub mean_useful_voltage_v: Option<f64>,
    /// Trains that drew traction current in the zone.
    pub trains: usize,
    /// Sum of their `T_j` (train-seconds).
    pub traction_time_s: f64,
}

impl<T: Ord + Clone, Z: Ord + Clone> Default for MeanUsefulVoltage<T, Z> {
    fn default() -> Self {
        MeanUsefulVoltage {
            index: BTreeMap::new(),
            cells: Vec::new(),
            last: NONE,
        }
    }
}

impl<T: Ord + Clone, Z: Ord + Clone> MeanUsefulVoltage<T, Z> {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one sample of `train` in `zone`: pantograph voltage (V), current drawn from
    /// the line (A, positive when motoring) and the step length (s). Returns whether the
    /// sample counted (`current_a > 0`). Non-finite values and `dt_s <= 0` are errors and
    /// leave the accumulator unchanged.
    pub fn add<QT, QZ>(
        &mut self,
        train: &QT,
        zone: &QZ,
        voltage_v: f64,
        current_a: f64,
        dt_s: f64,
    ) -> Result<bool, MetricsError>
    where
        T: Borrow<QT>,
        Z: Borrow<QZ>,
        QT: Ord + ToOwned<Owned = T> + ?Sized,
        QZ: Ord + ToOwned<Owned = Z> + ?Sized,
    {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(MetricsError::InvalidTimeStep { dt_s });
        }
        for (what, value) in [("voltage_v", voltage_v), ("current_a", current_a)] {
            if !value.is_finite() {
                return Err(MetricsError::InvalidValue { what, value });
            }
        }
        if !(current_a > 0.0) {
            return Ok(false);
        }
        let predicted = self.cells.get(self.last).map_or(NONE, |s| s.next);
        let slot = match self.cells.get(predicted) {
            Some(s)
                if <T as Borrow<QT>>::borrow(&s.train) == train
                    && <Z as Borrow<QZ>>::borrow(&s.zone) == zone =>
            {
                predicted
            }
            _ => {
                let slot = self.find_or_insert(train, zone);
                if let Some(prev) = self.cells.get_mut(self.last) {
                    prev.next = slot;
                }
                slot
            }
        };
        self.last = slot;
        let cell = &mut self.cells[slot].cell;
        // EN 50388: integrands U |I| and |I|, with |I| = I for traction samples.
        cell.ui = cell.ui.add(voltage_v * current_a * dt_s);
        cell.i = cell.i.add(current_a * dt_s);
        cell.t = cell.t.add(dt_s);
        Ok(true)
    }

    /// The index in `cells` of the cell of (`train`, `zone`), a new one if none.
    fn find_or_insert<QT, QZ>(&mut self, train: &QT, zone: &QZ) -> usize
    where
        T: Borrow<QT>,
        Z: Borrow<QZ>,
        QT: Ord + ToOwned<Owned = T> + ?Sized,
        QZ: Ord + ToOwned<Owned = Z> + ?Sized,
    {
        let zones = match self.index.get_mut(train) {
            Some(z) => z,
            None => self.index.entry(train.to_owned()).or_default(),
        };
        if let Some(&slot) = zones.get(zone) {
            return slot;
        }
        let slot = self.cells.len();
        zones.insert(zone.to_owned(), slot);
        self.cells.push(Slot {
            train: train.to_owned(),
            zone: zone.to_owned(),
            cell: Cell::default(),
            next: NONE,
        });
        slot
    }

    /// Per train, over all zones: `integral U I dt / integral I dt`, sorted by train.
    pub fn per_train(&self) -> Vec<TrainUsefulVoltage<T>> {
        self.index
            .iter()
            .map(|(train, zones)| {
                let (mut ui, mut i, mut t) = (Dd::default(), Dd::default(), Dd::default());
                for c in zones.values().map(|&slot| &self.cells[slot].cell) {
                    ui = ui.add(c.ui.value());
                    i = i.add(c.i.value());
                    t = t.add(c.t.value());
                }
                let (ui, i, t) = (ui.value(), i.value(), t.value());
                TrainUsefulVoltage {
                    train: train.clone(),
                    mean_useful_voltage_v: (i > 0.0).then(|| ui / i),
                    traction_time_s: t,
                    mean_traction_current_a: if t > 0.0 { i / t } else { 0.0 },
                }
            })
            .collect()
    }

    /// Per zone, over the trains that drew current in it:
    /// `sum_j (ui_j / T_j) / sum_j (i_j / T_j)` (EN 50388), sorted by zone.
    pub fn per_zone(&self) -> Vec<ZoneUsefulVoltage<Z>> {
        #[derive(Default)]
        struct Acc {
            num: Dd,
            den: Dd,
            trains: usize,
            t: Dd,
        }
        let mut zones: BTreeMap<&Z, Acc> = BTreeMap::new();
        for train_zones in self.index.values() {
            for (zone, &slot) in train_zones {
                let c = &self.cells[slot].cell;
                let acc = zones.entry(zone).or_default();
                let t = c.t.value();
                acc.trains += 1;
                acc.t = acc.t.add(t);
                if t > 0.0 {
                    acc.num = acc.num.add(c.ui.value() / t);
                    acc.den = acc.den.add(c.i.value() / t);
                }
            }
        }
        zones
            .into_iter()
            .map(|(zone, a)| {
                let den = a.den.value();
                ZoneUsefulVoltage {
                    zone: zone.clone(),
                    mean_useful_voltage_v: (den > 0.0).then(|| a.num.value() / den),
                    trains: a.trains,
                    traction_time_s: a.t.value(),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::Rng;

    /// Two trains in zone "Z", dt = 1 s.
    /// Train A: (1400 V, 1000 A), (1300 V, 2000 A) -> int UI = 4.0e6 J, int I = 3000 A s,
    /// T = 2 s, so UI/T = 2.0e6 and I/T = 1500.
    /// Train B: (1200 V, 500 A), plus a regenerating (-800 A) and a coasting (0 A) sample
    /// that do not count -> UI/T = 6e5, I/T = 500.
    /// Zone: (2.0e6 + 6e5) / (1500 + 500) = 1300 V (a pooled ratio would give
    /// 4.6e6 / 3500 = 1314.3 V). Train A alone: 4.0e6 / 3000 = 1333.33 V; B: 1200 V.
    /// Train A also draws (1500 V, 1000 A) for 2 s in zone "Y": its whole-run value is
    /// (4.0e6 + 3.0e6) / (3000 + 2000) = 1400 V; zone Y is 1500 V.
    #[test]
    fn two_trains_by_hand() {
        let mut m: MeanUsefulVoltage = MeanUsefulVoltage::new();
        assert!(m.add("A", "Z", 1400.0, 1000.0, 1.0).unwrap());
        assert!(m.add("A", "Z", 1300.0, 2000.0, 1.0).unwrap());
        assert!(m.add("B", "Z", 1200.0, 500.0, 1.0).unwrap());
        assert!(!m.add("B", "Z", 1700.0, -800.0, 1.0).unwrap());
        assert!(!m.add("B", "Z", 1650.0, 0.0, 1.0).unwrap());

        let z = m.per_zone();
        assert_eq!(z.len(), 1);
        assert_eq!(z[0].zone, "Z");
        assert!((z[0].mean_useful_voltage_v.unwrap() - 1300.0).abs() < 1e-9);
        assert_eq!((z[0].trains, z[0].traction_time_s), (2, 3.0));
        let t = m.per_train();
        assert!((t[0].mean_useful_voltage_v.unwrap() - 4.0e6 / 3000.0).abs() < 1e-9);
        assert_eq!(
            (t[0].traction_time_s, t[0].mean_traction_current_a),
            (2.0, 1500.0)
        );
        assert_eq!(t[1].train, "B");
        assert_eq!(t[1].mean_useful_voltage_v, Some(1200.0));
        assert_eq!(t[1].traction_time_s, 1.0);

        assert!(m.add("A", "Y", 1500.0, 1000.0, 2.0).unwrap());
        let t = m.per_train();
        assert!((t[0].mean_useful_voltage_v.unwrap() - 1400.0).abs() < 1e-9);
        let z = m.per_zone();
        let names: Vec<&str> = z.iter().map(|z| z.zone.as_str()).collect();
        assert_eq!(names, ["Y", "Z"]);
        assert_eq!(z[0].mean_useful_voltage_v, Some(1500.0));
        assert!((z[1].mean_useful_voltage_v.unwrap() - 1300.0).abs() < 1e-9);
    }

    /// The predicted-cell lookup gives, bit for bit, what accumulating into a plain map
    /// of maps gives: trains booked in a repeating order that changes now and then
    /// (trains entering, leaving, changing zone), with coasting samples in between.
    #[test]
    fn predicted_cells_match_a_plain_map() {
        let mut rng = Rng(0x2545_F491_4F6C_DD1D);
        let mut m: MeanUsefulVoltage<usize, usize> = MeanUsefulVoltage::new();
        let mut plain: BTreeMap<usize, BTreeMap<usize, Cell>> = BTreeMap::new();
        let mut on_line: Vec<(usize, usize)> = (0..8).map(|t| (t, t % 3)).collect();
        for _ in 0..3000 {
            let r = rng.next();
            match r % 20 {
                0 => on_line.push(((r >> 8) as usize % 40, 0)),
                1 if on_line.len() > 1 => {
                    on_line.remove((r >> 8) as usize % on_line.len());
                }
                2 => {
                    let k = (r >> 8) as usize % on_line.len();
                    on_line[k].1 = (r >> 16) as usize % 5;
                }
                _ => {}
            }
            for &(train, zone) in &on_line {
                let r = rng.next();
                let v = 1200.0 + (r % 600) as f64 * 0.37;
                let i = ((r >> 16) % 4000) as f64 * 1.3 - 800.0;
                let dt = 0.5 + ((r >> 40) % 3) as f64 * 0.25;
                let counted = m.add(&train, &zone, v, i, dt).unwrap();
                assert_eq!(counted, i > 0.0);
                if i > 0.0 {
                    let c = plain.entry(train).or_default().entry(zone).or_default();
                    c.ui = c.ui.add(v * i * dt);
                    c.i = c.i.add(i * dt);
                    c.t = c.t.add(dt);
                }
            }
        }
        let mut reference: MeanUsefulVoltage<usize, usize> = MeanUsefulVoltage::new();
        for (&train, zones) in &plain {
            for (&zone, c) in zones {
                let slot = reference.find_or_insert(&train, &zone);
                reference.cells[slot].cell = *c;
            }
        }
        assert!(m.per_train().len() > 10 && m.per_zone().len() == 5);
        assert_eq!(m.per_train(), reference.per_train());
        assert_eq!(m.per_zone(), reference.per_zone());
    }

    #[test]
    fn bad_samples_are_errors_and_change_nothing() {
        let mut m: MeanUsefulVoltage<usize, usize> = MeanUsefulVoltage::new();
        assert_eq!(
            m.add(&0, &0, 1500.0, 100.0, 0.0),
            Err(MetricsError::InvalidTimeStep { dt_s: 0.0 })
        );
        assert!(matches!(
            m.add(&0, &0, f64::NAN, 100.0, 1.0),
            Err(MetricsError::InvalidValue {
                what: "voltage_v",
                ..
            })
        ));
        assert!(matches!(
            m.add(&0, &0, 1500.0, f64::INFINITY, 1.0),
            Err(MetricsError::InvalidValue {
                what: "current_a",
                ..
            })
        ));
        assert!(m.per_train().is_empty() && m.per_zone().is_empty());
        // Subnormal current: counted, but its integral underflows to zero -> undefined.
        assert!(m.add(&1, &2, 1500.0, 5e-324, 0.1).unwrap());
        assert_eq!(m.per_train()[0].mean_useful_voltage_v, None);
        assert_eq!(m.per_zone()[0].mean_useful_voltage_v, None);
    }
}
