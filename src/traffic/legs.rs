//! Leg plans (each leg's coasting point and scheduled running time) and a cache of them
//! that the scenarios of a sweep share, so that each distinct plan is computed once.

use std::collections::HashMap;
use std::sync::{Mutex, MutexGuard};

use crate::dynamics::{RunSpec, TrackLookup, TrainParams};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LegPlan {
    pub(crate) coast_from_m: Option<f64>,
    /// Scheduled running time (s): the timetable's, else the flat-out time.
    pub(crate) scheduled_s: f64,
}

/// Patterns kept at most; beyond this, plans are computed and not kept.
pub const LEG_PLAN_CACHE_ENTRIES: usize = 256;

/// The leg plans of patterns, by everything they are computed from: the train, the
/// route's track and the run of every leg. Safe to share between threads; a plan is
/// computed with no lock held (a rayon worker waiting on a lock could steal a job that
/// waits on the same lock), so two threads may compute the same plan, and the first
/// kept is as good as the other.
#[derive(Debug, Default)]
pub struct LegPlanCache {
    patterns: Mutex<HashMap<String, Vec<LegPlan>>>,
}

impl LegPlanCache {
    pub fn new() -> Self {
        Self::default()
    }

    /// Patterns kept.
    pub fn len(&self) -> usize {
        self.locked().len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The plans of the legs `specs` of a route, kept from an earlier call or made by
    /// `plan` now (and kept if it succeeds and there is room).
    pub(crate) fn legs<E>(
        &self,
        params: &TrainParams,
        lookup: &TrackLookup,
        specs: &[RunSpec],
        plan: impl FnOnce() -> Result<Vec<LegPlan>, E>,
    ) -> Result<Vec<LegPlan>, E> {
        let Some(key) = exact_key(params, lookup, specs) else {
            return plan();
        };
        if let Some(legs) = self.locked().get(&key) {
            return Ok(legs.clone());
        }
        let legs = plan()?;
        let mut patterns = self.locked();
        if patterns.len() < LEG_PLAN_CACHE_ENTRIES {
            patterns.entry(key).or_insert_with(|| legs.clone());
        }
        Ok(legs)
    }

    fn locked(&self) -> MutexGuard<'_, HashMap<String, Vec<LegPlan>>> {
        self.patterns.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The inputs of a plan as their `{:?}` text, which tells every two inputs apart that
/// could plan differently: floats print the shortest text that reads back to the same
/// bits (-0.0 as "-0.0", unlike the derived `PartialEq`, for which 0.0 == -0.0).
/// Only NaNs print alike whatever their bits, so inputs with one are not kept (`None`).
fn exact_key(params: &TrainParams, lookup: &TrackLookup, specs: &[RunSpec]) -> Option<String> {
    let key = format!("{:?}", (params, lookup, specs));
    (!key.contains("NaN")).then_some(key)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{CoastPolicy, simulate_run};
    use std::cell::Cell;

    fn emu() -> TrainParams {
        let stock = include_str!("../../rolling_stock/krri_emu_8car_1500v.json");
        TrainParams::from_stock(&serde_json::from_str(stock).unwrap())
    }

    fn seed_track() -> TrackLookup {
        let profile = include_str!("../../networks/seed_section.json");
        TrackLookup::new(&serde_json::from_str(profile).unwrap())
    }

    fn legs_of(params: &TrainParams, lookup: &TrackLookup, specs: &[RunSpec]) -> Vec<LegPlan> {
        specs
            .iter()
            .map(|spec| {
                let run = simulate_run(params, lookup, spec).unwrap();
                LegPlan {
                    coast_from_m: run.coast_from_m,
                    scheduled_s: run.running_time_s,
                }
            })
            .collect()
    }

    fn bits(legs: &[LegPlan]) -> Vec<(Option<u64>, u64)> {
        legs.iter()
            .map(|l| (l.coast_from_m.map(f64::to_bits), l.scheduled_s.to_bits()))
            .collect()
    }

    /// Plans `specs` through `cache`, counting in `computed` the times it had to.
    fn cached(
        cache: &LegPlanCache,
        params: &TrainParams,
        specs: &[RunSpec],
        computed: &Cell<u32>,
    ) -> Vec<LegPlan> {
        let legs = cache.legs(params, &seed_track(), specs, || {
            computed.set(computed.get() + 1);
            Ok::<_, ()>(vec![LegPlan {
                coast_from_m: None,
                scheduled_s: specs[0].stop_m,
            }])
        });
        legs.unwrap()
    }

    #[test]
    fn a_hit_gives_exactly_a_fresh_computation() {
        let (params, lookup) = (emu(), seed_track());
        let mut coasting = RunSpec::new(250.0, 3750.0);
        coasting.coast = CoastPolicy::MeetRunningTime(200.0);
        let specs = [RunSpec::new(250.0, 3750.0), coasting];
        let cache = LegPlanCache::new();
        let plan = || Ok::<_, ()>(legs_of(&params, &lookup, &specs));
        let first = cache.legs(&params, &lookup, &specs, plan).unwrap();
        let hit = cache
            .legs(&params, &lookup, &specs, || -> Result<_, ()> {
                panic!("planned again")
            })
            .unwrap();
        let fresh = legs_of(&params, &lookup, &specs);
        assert!(first[1].coast_from_m.is_some());
        assert_eq!(bits(&hit), bits(&fresh));
        assert_eq!(bits(&first), bits(&fresh));
        assert_eq!(cache.len(), 1);
    }

    #[test]
    fn inputs_differing_in_one_float_miss() {
        let cache = LegPlanCache::new();
        let computed = Cell::new(0);
        let params = emu();
        let mut heavier = emu();
        heavier.mass_full_kg = f64::from_bits(heavier.mass_full_kg.to_bits() + 1);
        let zero = [RunSpec::new(0.0, 1000.0)];
        let negative_zero = [RunSpec::new(-0.0, 1000.0)];
        cached(&cache, &params, &zero, &computed);
        cached(&cache, &params, &negative_zero, &computed);
        cached(&cache, &heavier, &zero, &computed);
        assert_eq!(computed.get(), 3);
        cached(&cache, &params, &zero, &computed);
        cached(&cache, &params, &negative_zero, &computed);
        cached(&cache, &heavier, &zero, &computed);
        assert_eq!((computed.get(), cache.len()), (3, 3));
    }

    #[test]
    fn keeps_at_most_its_bound_and_no_errors_nor_nans() {
        let cache = LegPlanCache::new();
        let computed = Cell::new(0);
        let params = emu();
        let spec = |stop_m| [RunSpec::new(0.0, stop_m)];
        for k in 0..LEG_PLAN_CACHE_ENTRIES + 10 {
            cached(&cache, &params, &spec(1000.0 + k as f64), &computed);
        }
        assert_eq!(cache.len(), LEG_PLAN_CACHE_ENTRIES);
        let beyond = spec(1000.0 + LEG_PLAN_CACHE_ENTRIES as f64);
        let legs = cached(&cache, &params, &beyond, &computed);
        assert_eq!(legs[0].scheduled_s, beyond[0].stop_m);
        assert_eq!(computed.get(), LEG_PLAN_CACHE_ENTRIES as u32 + 11);

        let cache = LegPlanCache::new();
        let failing = || Err::<Vec<LegPlan>, _>("no plan");
        let lookup = seed_track();
        assert_eq!(
            cache.legs(&params, &lookup, &spec(500.0), failing),
            Err("no plan")
        );
        cached(&cache, &params, &spec(f64::NAN), &computed);
        assert!(cache.is_empty());
    }
}
