//! Voltage envelope along the line: the lowest and highest voltage seen in fixed-width
//! chainage bins of each track.

use std::borrow::Borrow;
use std::collections::BTreeMap;

use serde::Serialize;

use super::MetricsError;

/// Largest |chainage / bin width| accepted, so bin indices stay exact integers.
const MAX_BIN_INDEX: f64 = 9.007_199_254_740_992e15; // 2^53

/// Largest number of bins of a track held in its dense array (1638 km at 100 m bins);
/// bins beyond it go to the track's sparse map.
const MAX_DENSE_BINS: i64 = 1 << 14;

#[derive(Debug, Clone, Copy)]
struct Bin {
    min_v: f64,
    max_v: f64,
    /// 0 for a bin of the dense array that saw no sample yet.
    samples: u64,
}

const EMPTY: Bin = Bin {
    min_v: 0.0,
    max_v: 0.0,
    samples: 0,
};

/// The bins of one track: a dense array for bins `lo .. lo + dense.len()` (a direct
/// index instead of a tree search per sample), and a map for the bins outside it (only
/// when the track's bins span more than [`MAX_DENSE_BINS`]).
#[derive(Debug, Clone, Default)]
struct TrackBins {
    lo: i64,
    dense: Vec<Bin>,
    /// Bins outside `lo .. lo + dense.len()` only.
    sparse: BTreeMap<i64, Bin>,
}

impl TrackBins {
    fn hi(&self) -> i64 {
        self.lo + self.dense.len() as i64
    }

    /// The bin `k` (`EMPTY` if it saw no sample yet).
    #[inline]
    fn bin_mut(&mut self, k: i64) -> &mut Bin {
        if (self.lo..self.hi()).contains(&k) {
            return &mut self.dense[(k - self.lo) as usize];
        }
        self.bin_mut_outside(k)
    }

    /// [`Self::bin_mut`] for a bin outside the dense range: grows it or uses the map.
    #[cold]
    fn bin_mut_outside(&mut self, k: i64) -> &mut Bin {
        if self.dense.is_empty() {
            self.lo = k;
            self.dense.push(EMPTY);
        }
        let (lo, hi) = (self.lo, self.hi());
        if !(lo..hi).contains(&k) {
            // Grow towards k, at least doubling (so growth costs O(1) per bin), within
            // MAX_DENSE_BINS; bins still outside go to the sparse map.
            let len = hi - lo;
            let (new_lo, new_hi) = if k < lo {
                ((k.min(lo - len)).max(hi - MAX_DENSE_BINS), hi)
            } else {
                (lo, (k + 1).max(hi + len).min(lo + MAX_DENSE_BINS))
            };
            if !(new_lo..new_hi).contains(&k) {
                return self.sparse.entry(k).or_insert(EMPTY);
            }
            let mut dense = vec![EMPTY; (new_hi - new_lo) as usize];
            dense[(lo - new_lo) as usize..(hi - new_lo) as usize].copy_from_slice(&self.dense);
            // Keep the sparse map outside the dense range.
            let moved: Vec<i64> = self.sparse.range(new_lo..new_hi).map(|(&j, _)| j).collect();
            for j in moved {
                dense[(j - new_lo) as usize] = self.sparse.remove(&j).expect("listed");
            }
            self.lo = new_lo;
            self.dense = dense;
        }
        &mut self.dense[(k - self.lo) as usize]
    }

    /// The bins that saw samples, by chainage.
    fn iter(&self) -> impl Iterator<Item = (i64, &Bin)> {
        let (lo, hi) = (self.lo, self.hi());
        let below = self.sparse.range(..lo).map(|(&k, b)| (k, b));
        let above = self.sparse.range(hi..).map(|(&k, b)| (k, b));
        below
            .chain(
                self.dense
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| b.samples > 0)
                    .map(move |(i, b)| (lo + i as i64, b)),
            )
            .chain(above)
    }
}

/// Accumulates (track, chainage, voltage) samples into bins
/// `[k w, (k + 1) w)` of width `w` on each track's own chainage.
#[derive(Debug, Clone)]
pub struct VoltageEnvelope<T = String> {
    bin_width_m: f64,
    bins: BTreeMap<T, TrackBins>,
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
        let b = bins.bin_mut(k as i64);
        if b.samples == 0 {
            *b = Bin {
                min_v: voltage_v,
                max_v: voltage_v,
                samples: 1,
            };
        } else {
            b.min_v = b.min_v.min(voltage_v);
            b.max_v = b.max_v.max(voltage_v);
            b.samples += 1;
        }
        Ok(())
    }

    /// The bins that saw samples, sorted by track, then chainage.
    pub fn rows(&self) -> Vec<EnvelopeRow<T>> {
        self.bins
            .iter()
            .flat_map(|(track, bins)| {
                bins.iter().map(move |(k, b)| EnvelopeRow {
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
    use crate::test_rng::Rng;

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

    /// The dense arrays with their sparse overflow give the rows of a plain map of bins,
    /// bit for bit, for samples wandering along tracks with jumps far beyond the dense
    /// span in both directions.
    #[test]
    fn dense_bins_match_a_plain_map() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        let mut e: VoltageEnvelope<u32> = VoltageEnvelope::new(100.0).unwrap();
        let mut plain: BTreeMap<(u32, i64), (f64, f64, u64)> = BTreeMap::new();
        let mut pos = [0.0f64; 3];
        for _ in 0..20_000 {
            let r = rng.next();
            let track = (r % 3) as u32;
            let x = &mut pos[track as usize];
            *x += match (r >> 8) % 100 {
                0 => 3e6,
                1 => -5e6,
                2 => 2e8,
                3 => -2e8,
                _ => ((r >> 16) % 2001) as f64 - 1000.0,
            };
            let v = 1000.0 + ((r >> 32) % 1000) as f64 * 0.7;
            e.add(&track, *x, v).unwrap();
            let k = (*x / 100.0).floor() as i64;
            plain
                .entry((track, k))
                .and_modify(|b| {
                    b.0 = b.0.min(v);
                    b.1 = b.1.max(v);
                    b.2 += 1;
                })
                .or_insert((v, v, 1));
        }
        let rows = e.rows();
        assert!(rows.len() > 1000);
        let want: Vec<EnvelopeRow<u32>> = plain
            .iter()
            .map(|(&(track, k), &(min_v, max_v, samples))| EnvelopeRow {
                track,
                chainage_start_m: k as f64 * 100.0,
                chainage_end_m: (k + 1) as f64 * 100.0,
                min_voltage_v: min_v,
                max_voltage_v: max_v,
                samples,
            })
            .collect();
        assert_eq!(rows, want);
        assert!(e.bins.values().any(|b| !b.sparse.is_empty()));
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
