//! Random numbers of a scenario: the generator and its seeding, the duration laws of the
//! sweep file, and the disturbances (departure jitter, dwell scatter, primary delays)
//! turned into the study's delay injections.
//!
//! Seeding: the generator is ChaCha20 (`rand_chacha::ChaCha20Rng`, a portable, counter-based
//! generator whose output is specified bit for bit). Its 256-bit key is the master seed as
//! 8 little-endian bytes followed by 24 zero bytes; its 64-bit stream number is the
//! scenario index (or the repetition index with `common_random_numbers`). Nothing else
//! enters: not the thread, the order of execution, the shard or the time.

use crate::model::{DelayInjection, Distribution, Disturbance, Timetable};
use rand::{Rng, RngExt, SeedableRng};
use rand_chacha::ChaCha20Rng;
use rand_distr::{Exp, LogNormal, Normal, Uniform};

/// The generator of one scenario (see the module documentation).
pub fn scenario_rng(master_seed: u64, stream: u64) -> ChaCha20Rng {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&master_seed.to_le_bytes());
    let mut rng = ChaCha20Rng::from_seed(key);
    rng.set_stream(stream);
    rng
}

/// A [`Distribution`] ready to draw from.
#[derive(Debug, Clone)]
pub enum Sampler {
    Fixed(f64),
    Normal(Normal<f64>),
    LogNormal(LogNormal<f64>),
    Exp(Exp<f64>),
    Uniform(Uniform<f64>),
    Empirical(Vec<f64>),
}

/// Parameters the file validation lets through but a law cannot take.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid {kind} distribution: {reason}")]
pub struct SamplerError {
    pub kind: &'static str,
    pub reason: String,
}

impl Sampler {
    pub fn new(d: &Distribution) -> Result<Self, SamplerError> {
        let fail = |reason: String| SamplerError {
            kind: d.kind(),
            reason,
        };
        Ok(match d {
            Distribution::Fixed { value_s } => Sampler::Fixed(*value_s),
            Distribution::Normal { mean_s, std_s } => {
                Sampler::Normal(Normal::new(*mean_s, *std_s).map_err(|e| fail(e.to_string()))?)
            }
            Distribution::Lognormal { mean_s, std_s } => {
                if *std_s == 0.0 {
                    Sampler::Fixed(*mean_s)
                } else {
                    let (mu, sigma) = lognormal_parameters(*mean_s, *std_s);
                    Sampler::LogNormal(LogNormal::new(mu, sigma).map_err(|e| fail(e.to_string()))?)
                }
            }
            Distribution::Exponential { mean_s } => {
                Sampler::Exp(Exp::new(1.0 / mean_s).map_err(|e| fail(e.to_string()))?)
            }
            Distribution::Uniform { min_s, max_s } => Sampler::Uniform(
                Uniform::new_inclusive(*min_s, *max_s).map_err(|e| fail(e.to_string()))?,
            ),
            Distribution::Empirical { values_s } => {
                if values_s.is_empty() {
                    return Err(fail("no values".into()));
                }
                Sampler::Empirical(values_s.clone())
            }
        })
    }

    /// One draw (s).
    pub fn draw<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match self {
            Sampler::Fixed(v) => *v,
            Sampler::Normal(d) => rng.sample(d),
            Sampler::LogNormal(d) => rng.sample(d),
            Sampler::Exp(d) => rng.sample(d),
            Sampler::Uniform(d) => rng.sample(d),
            Sampler::Empirical(v) => v[rng.random_range(0..v.len())],
        }
    }

    /// One draw, with negative values counted as 0 (a train is never early).
    pub fn draw_late<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        let x = self.draw(rng);
        if x > 0.0 { x } else { 0.0 }
    }
}

/// `(mu, sigma)` of ln X for a log-normal X with the given mean and standard deviation.
pub fn lognormal_parameters(mean: f64, std: f64) -> (f64, f64) {
    let s2 = (1.0 + (std / mean).powi(2)).ln();
    (mean.ln() - 0.5 * s2, s2.sqrt())
}

/// A disturbance model with its laws built and its stations resolved.
#[derive(Debug, Clone)]
pub struct DisturbanceModel {
    jitter: Option<Sampler>,
    /// (stations, law) per class.
    dwell: Vec<(Vec<String>, Sampler)>,
    primary: Option<(f64, Sampler, Vec<String>)>,
}

impl DisturbanceModel {
    pub fn new(d: &Disturbance) -> Result<Self, SamplerError> {
        Ok(DisturbanceModel {
            jitter: d
                .departure_jitter_s
                .as_ref()
                .map(Sampler::new)
                .transpose()?,
            dwell: d
                .dwell
                .iter()
                .map(|c| Ok((c.stations.clone(), Sampler::new(&c.extra_dwell_s)?)))
                .collect::<Result<_, SamplerError>>()?,
            primary: d
                .primary_delays
                .as_ref()
                .map(|p| Ok((p.probability, Sampler::new(&p.delay_s)?, p.stations.clone())))
                .transpose()?,
        })
    }

    /// The delay injections of one scenario: for every service of `timetable` in its
    /// order (departure, then pattern), in this order: the departure jitter at the origin;
    /// for each intermediate stop in running order whose station is in a dwell class, the
    /// extra dwell; then one uniform draw against the primary-delay probability and, on a
    /// hit, the stop (uniform among the eligible ones) and the delay. Zero extras are left
    /// out.
    pub fn draw<R: Rng + ?Sized>(&self, timetable: &Timetable, rng: &mut R) -> Vec<DelayInjection> {
        let mut out = Vec::new();
        let mut push = |service: &str, station: &str, extra: f64| {
            if extra > 0.0 {
                out.push(DelayInjection {
                    service: service.to_owned(),
                    station: station.to_owned(),
                    extra_dwell_s: extra,
                });
            }
        };
        let mut eligible: Vec<usize> = Vec::new();
        for service in timetable.services() {
            let stops = &timetable.patterns[service.pattern].stops;
            let Some(last) = stops.len().checked_sub(1) else {
                continue;
            };
            if let Some(j) = &self.jitter {
                push(&service.id, &stops[0].station, j.draw_late(rng));
            }
            if !self.dwell.is_empty() {
                for stop in stops.iter().take(last).skip(1) {
                    if let Some((_, law)) = self
                        .dwell
                        .iter()
                        .find(|(stations, _)| stations.contains(&stop.station))
                    {
                        push(&service.id, &stop.station, law.draw_late(rng));
                    }
                }
            }
            if let Some((probability, law, stations)) = &self.primary {
                let hit = rng.random::<f64>() < *probability;
                eligible.clear();
                eligible.extend(
                    (0..last)
                        .filter(|&i| stations.is_empty() || stations.contains(&stops[i].station)),
                );
                if hit && !eligible.is_empty() {
                    let i = eligible[rng.random_range(0..eligible.len())];
                    push(&service.id, &stops[i].station, law.draw_late(rng));
                }
            }
        }
        out
    }

    /// Whether any draw can vary.
    pub fn is_random(d: &Disturbance) -> bool {
        d.departure_jitter_s
            .as_ref()
            .is_some_and(Distribution::is_random)
            || d.dwell.iter().any(|c| c.extra_dwell_s.is_random())
            || d.primary_delays.as_ref().is_some_and(|p| {
                (p.probability > 0.0 && p.probability < 1.0) || p.delay_s.is_random()
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draws(d: Distribution, n: usize, stream: u64) -> Vec<f64> {
        let s = Sampler::new(&d).unwrap();
        let mut rng = scenario_rng(7, stream);
        (0..n).map(|_| s.draw(&mut rng)).collect()
    }

    fn mean_std(x: &[f64]) -> (f64, f64) {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        let v = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
        (m, v.sqrt())
    }

    #[test]
    fn the_stream_depends_on_seed_and_index_only() {
        let a: Vec<u64> = {
            let mut r = scenario_rng(42, 5);
            (0..4).map(|_| r.random::<u64>()).collect()
        };
        let b: Vec<u64> = {
            let mut r = scenario_rng(42, 5);
            (0..4).map(|_| r.random::<u64>()).collect()
        };
        assert_eq!(a, b);
        let mut other = scenario_rng(42, 6);
        assert_ne!(a[0], other.random::<u64>());
        let mut other_seed = scenario_rng(43, 5);
        assert_ne!(a[0], other_seed.random::<u64>());
    }

    #[test]
    fn the_generator_is_the_documented_chacha20() {
        // ChaCha20 with an all-zero key, stream 0: the first 32-bit word of the keystream
        // (RFC 7539 section 2.3.2 style, counter 0) is 0xade0b876.
        let mut r = scenario_rng(0, 0);
        assert_eq!(r.random::<u32>(), 0xade0_b876);
    }

    #[test]
    fn laws_have_their_moments() {
        let n = 20_000;
        let (m, s) = mean_std(&draws(
            Distribution::Normal {
                mean_s: 10.0,
                std_s: 3.0,
            },
            n,
            1,
        ));
        assert!((m - 10.0).abs() < 0.1 && (s - 3.0).abs() < 0.1, "{m} {s}");
        let (m, s) = mean_std(&draws(
            Distribution::Lognormal {
                mean_s: 20.0,
                std_s: 10.0,
            },
            n,
            2,
        ));
        assert!((m - 20.0).abs() < 0.4 && (s - 10.0).abs() < 0.6, "{m} {s}");
        let (m, s) = mean_std(&draws(Distribution::Exponential { mean_s: 30.0 }, n, 3));
        assert!((m - 30.0).abs() < 1.0 && (s - 30.0).abs() < 1.5, "{m} {s}");
        let u = draws(
            Distribution::Uniform {
                min_s: 5.0,
                max_s: 9.0,
            },
            n,
            4,
        );
        assert!(u.iter().all(|v| (5.0..=9.0).contains(v)));
        let (m, _) = mean_std(&u);
        assert!((m - 7.0).abs() < 0.05, "{m}");
        let e = draws(
            Distribution::Empirical {
                values_s: vec![1.0, 2.0, 4.0],
            },
            n,
            5,
        );
        assert!(e.iter().all(|v| [1.0, 2.0, 4.0].contains(v)));
        let share = e.iter().filter(|v| **v == 4.0).count() as f64 / n as f64;
        assert!((share - 1.0 / 3.0).abs() < 0.02, "{share}");
        assert_eq!(draws(Distribution::Fixed { value_s: 3.0 }, 3, 6), [3.0; 3]);
    }

    #[test]
    fn lognormal_parameters_give_the_mean_and_std() {
        let (mu, sigma) = lognormal_parameters(20.0, 10.0);
        let mean = (mu + sigma * sigma / 2.0).exp();
        let var = ((sigma * sigma).exp() - 1.0) * (2.0 * mu + sigma * sigma).exp();
        assert!((mean - 20.0).abs() < 1e-9 && (var.sqrt() - 10.0).abs() < 1e-9);
    }

    #[test]
    fn late_draws_are_never_negative() {
        let s = Sampler::new(&Distribution::Normal {
            mean_s: 0.0,
            std_s: 5.0,
        })
        .unwrap();
        let mut rng = scenario_rng(1, 1);
        assert!((0..1000).all(|_| s.draw_late(&mut rng) >= 0.0));
    }
}
