//! Voltage envelope along the line: the lowest and highest voltage seen in fixed-width
//! chainage bins of each track.

use std::borrow::Borrow;
use std::collections::BTreeMap;

use serde::Serialize;

use super::MetricsError;

/// Largest |chainage / bin width| accepted, so bin indices stay exact integers.
const MAX_BIN_INDEX: f64 = 9.007_199_254_740_992e15; // 2^53

#[derive(Debug, Clone, Copy)]
struct Bin {
    min_v: f64,
    max_v: f64,
    samples: u64,
}

/// Accumulates (track, chainage, voltage) samples into bins
/// `[k w, (k + 1) w)` of width `w` on each track's own chainage.
#[derive(Debug, Clone)]
pub struct VoltageEnvelope<T = String> {
    bin_width_m: f64,
    bins: BTreeMap<T, BTreeMap<i64, Bin>>,
}

/// One bin of the envelope.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopeRow<T> {
    pub track: T,
    /// Bin `[chainage_start_m, chainage_end_m)` (m).
    pub chainage_start_m: f64,
    pub chainage_end_m: f64,
    pub min_voltage_v: f64,
    pub max_voltage_v: f64,
    pub samples: u64,
}

impl<T: Ord + Clone> VoltageEnvelope<T> {
    /// An empty envelope with bins `bin_width_m` wide (finite, > 0).
    pub fn new(bin_width_m: f64) -> Result<Self, MetricsError> {
        if !(bin_width_m.is_finite() && bin_width_m > 0.0) {
            return Err(MetricsError::InvalidValue {
                what: "bin_width_m",
                value: bin_width_m,
            });
        }
        Ok(VoltageEnvelope {
            bin_width_m,
            bins: BTreeMap::new(),
        })
    }

    pub fn bin_width_m(&self) -> f64 {
        self.bin_width_m
    }

    /// Adds a voltage (V) seen at `chainage_m` (m) on `track`. Non-finite values, and
    /// chainages more than 2^53 bins from zero, are errors and leave the envelope unchanged.
    pub fn add<Q>(&mut self, track: &Q, chainage_m: f64, voltage_v: f64) -> Result<(), MetricsError>
    where
        T: Borrow<Q>,
        Q: Ord + ToOwned<Owned = T> + ?Sized,
    {
        if !voltage_v.is_finite() {
            return Err(MetricsError::InvalidValue {
                what: "voltage_v",
                value: voltage_v,
            });
        }
        let k = (chainage_m / self.bin_width_m).floor();
        if !(k.abs() < MAX_BIN_INDEX) {
            return Err(MetricsError::InvalidValue {
                what: "chainage_m",
                value: chainage_m,
            });
        }
        let bins = match self.bins.get_mut(track) {
            Some(b) => b,
            None => self.bins.entry(track.to_owned()).or_default(),
        };
        bins.entry(k as i64)
            .and_modify(|b| {
                b.min_v = b.min_v.min(voltage_v);
                b.max_v = b.max_v.max(voltage_v);
                b.samples += 1;
            })
            .or_insert(Bin {
                min_v: voltage_v,
                max_v: voltage_v,
                samples: 1,
            });
        Ok(())
    }

    /// The bins that saw samples, sorted by track, then chainage.
    pub fn rows(&self) -> Vec<EnvelopeRow<T>> {
        self.bins
            .iter()
            .flat_map(|(track, bins)| {
                bins.iter().map(move |(&k, b)| EnvelopeRow {
                    track: track.clone(),
                    chainage_start_m: k as f64 * self.bin_width_m,
                    chainage_end_m: (k + 1) as f64 * self.bin_width_m,
                    min_voltage_v: b.min_v,
                    max_voltage_v: b.max_v,
                    samples: b.samples,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_by_track_and_chainage() {
        let mut e: VoltageEnvelope = VoltageEnvelope::new(100.0).unwrap();
        e.add("up", 250.0, 1500.0).unwrap();
        e.add("up", 299.9, 1400.0).unwrap();
        e.add("up", 200.0, 1600.0).unwrap();
        e.add("up", 50.0, 1550.0).unwrap();
        e.add("down", 120.0, 1450.0).unwrap();
        e.add("up", -0.5, 1700.0).unwrap();
        let rows = e.rows();
        let got: Vec<(&str, f64, f64, f64, f64, u64)> = rows
            .iter()
            .map(|r| {
                (
                    r.track.as_str(),
                    r.chainage_start_m,
                    r.chainage_end_m,
                    r.min_voltage_v,
                    r.max_voltage_v,
                    r.samples,
                )
            })
            .collect();
        assert_eq!(
            got,
            [
                ("down", 100.0, 200.0, 1450.0, 1450.0, 1),
                ("up", -100.0, 0.0, 1700.0, 1700.0, 1),
                ("up", 0.0, 100.0, 1550.0, 1550.0, 1),
                ("up", 200.0, 300.0, 1400.0, 1600.0, 3),
            ]
        );
        let v = serde_json::to_value(&rows[0]).unwrap();
        assert_eq!(v["min_voltage_v"], serde_json::json!(1450.0));
        assert_eq!(v["chainage_start_m"], serde_json::json!(100.0));
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(VoltageEnvelope::<String>::new(0.0).is_err());
        assert!(VoltageEnvelope::<String>::new(f64::NAN).is_err());
        let mut e: VoltageEnvelope<u32> = VoltageEnvelope::new(1.0).unwrap();
        assert!(e.add(&1, f64::NAN, 1500.0).is_err());
        assert!(e.add(&1, 1e300, 1500.0).is_err());
        assert!(e.add(&1, 10.0, f64::INFINITY).is_err());
        assert!(e.rows().is_empty());
        e.add(&1, 9.007e15, 1.0).unwrap();
        assert_eq!(e.rows()[0].chainage_start_m, 9.007e15);
    }
}
